//! Classifying one line as a request or a response, with the error a peer answers a line that
//! is neither.

use super::codes::JSONRPC;
use super::message::{Id, Message, Rejection, Request, Response, RpcError};
use super::numbers::parse_json_lenient;
use serde::Deserialize;
use serde_json::{Map, Value};

/// Classifies one line as a request or a response (for peers that read both).
pub fn parse_message(line: &str) -> Result<Message, Rejection> {
    let v = parse_json_lenient(line).map_err(|e| Rejection::new(None, RpcError::parse_error(e)))?;
    let obj = match v {
        Value::Object(o) => o,
        Value::Array(_) => {
            return Err(Rejection::new(
                None,
                RpcError::invalid_request("batches (arrays) are not supported"),
            ))
        }
        other => {
            return Err(Rejection::new(
                None,
                RpcError::invalid_request(format!("expected an object, found {}", kind(&other))),
            ))
        }
    };
    if obj.contains_key("method") {
        request_from_object(obj).map(Message::Request)
    } else {
        response_from_object(obj).map(Message::Response)
    }
}

/// Parses a line a server received. A bad line yields the error to answer with: a parse error
/// (id null) for invalid JSON, an invalid request (with the id when it could be read) for JSON
/// that is not a request.
pub fn parse_request(line: &str) -> Result<Request, Rejection> {
    match parse_message(line)? {
        Message::Request(r) => Ok(r),
        Message::Response(r) => Err(Rejection::new(
            r.id,
            RpcError::invalid_request("expected a request, found a response (no \"method\")"),
        )),
    }
}

/// Parses a line a client received; the error says what is wrong with it.
pub fn parse_response(line: &str) -> Result<Response, Rejection> {
    match parse_message(line)? {
        Message::Response(r) => Ok(r),
        Message::Request(r) => Err(Rejection::new(
            Some(r.id),
            RpcError::invalid_request("expected a response, found a request"),
        )),
    }
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

fn check_version(obj: &Map<String, Value>, id: &Option<Id>) -> Result<(), Rejection> {
    match obj.get("jsonrpc") {
        Some(Value::String(s)) if s == JSONRPC => Ok(()),
        Some(other) => Err(Rejection::new(
            id.clone(),
            RpcError::invalid_request(format!("\"jsonrpc\" must be \"2.0\", found {other}")),
        )),
        None => Err(Rejection::new(
            id.clone(),
            RpcError::invalid_request("missing \"jsonrpc\":\"2.0\""),
        )),
    }
}

fn request_from_object(mut obj: Map<String, Value>) -> Result<Request, Rejection> {
    let id = match obj.get("id") {
        None => {
            return Err(Rejection::new(
                None,
                RpcError::invalid_request("missing \"id\" (notifications are not supported)"),
            ))
        }
        Some(v) => match Id::from_value(v) {
            Some(id) => Some(id),
            None => {
                return Err(Rejection::new(
                    None,
                    RpcError::invalid_request(format!(
                        "\"id\" must be an integer or a string, found {v}"
                    )),
                ))
            }
        },
    };
    check_version(&obj, &id)?;
    let method = match obj.remove("method") {
        Some(Value::String(m)) => m,
        Some(other) => {
            return Err(Rejection::new(
                id,
                RpcError::invalid_request(format!(
                    "\"method\" must be a string, found {}",
                    kind(&other)
                )),
            ))
        }
        None => {
            return Err(Rejection::new(
                id,
                RpcError::invalid_request("missing \"method\""),
            ))
        }
    };
    let params = match obj.remove("params") {
        None | Some(Value::Null) => Value::Object(Map::new()),
        Some(p @ (Value::Object(_) | Value::Array(_))) => p,
        Some(other) => {
            return Err(Rejection::new(
                id,
                RpcError::invalid_request(format!(
                    "\"params\" must be an object or an array, found {}",
                    kind(&other)
                )),
            ))
        }
    };
    let Some(id) = id else {
        return Err(Rejection::new(
            None,
            RpcError::invalid_request("missing \"id\""),
        ));
    };
    Ok(Request { id, method, params })
}

fn response_from_object(mut obj: Map<String, Value>) -> Result<Response, Rejection> {
    let id = match obj.get("id") {
        None => {
            return Err(Rejection::new(
                None,
                RpcError::invalid_request("missing \"id\""),
            ))
        }
        Some(Value::Null) => None,
        Some(v) => match Id::from_value(v) {
            Some(id) => Some(id),
            None => {
                return Err(Rejection::new(
                    None,
                    RpcError::invalid_request(format!(
                        "\"id\" must be an integer or a string, found {v}"
                    )),
                ))
            }
        },
    };
    check_version(&obj, &id)?;
    let result = obj.remove("result");
    let error = obj.remove("error");
    match (result, error) {
        (Some(r), None) => {
            if id.is_none() {
                return Err(Rejection::new(
                    None,
                    RpcError::invalid_request("a result with a null \"id\""),
                ));
            }
            Ok(Response { id, outcome: Ok(r) })
        }
        (None, Some(e)) => match RpcError::deserialize(&e) {
            Ok(err) => Ok(Response {
                id,
                outcome: Err(err),
            }),
            Err(de) => Err(Rejection::new(
                id,
                RpcError::invalid_request(format!("malformed \"error\": {de}")),
            )),
        },
        (Some(_), Some(_)) => Err(Rejection::new(
            id,
            RpcError::invalid_request("both \"result\" and \"error\""),
        )),
        (None, None) => Err(Rejection::new(
            id,
            RpcError::invalid_request("neither \"method\", \"result\" nor \"error\""),
        )),
    }
}
