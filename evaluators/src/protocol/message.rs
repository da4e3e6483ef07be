//! The JSON-RPC message types: ids, error objects, requests, responses, and the rejection a
//! server answers a bad line with.

use super::codes::*;
use super::decode::decode_at_path;
use serde::de::{self, DeserializeOwned, Deserializer};
use serde::ser::Serializer;
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::fmt;

/// A request id: JSON-RPC allows an integer or a string (null only appears in error responses
/// to messages whose id could not be read, hence `Option<Id>` there).
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Id {
    Num(i64),
    Str(String),
}

impl Id {
    /// The id a JSON value denotes, if it is a valid one (an integer that fits i64, or a string).
    pub fn from_value(v: &Value) -> Option<Id> {
        match v {
            Value::Number(n) => n.as_i64().map(Id::Num),
            Value::String(s) => Some(Id::Str(s.clone())),
            _ => None,
        }
    }

    pub fn to_value(&self) -> Value {
        match self {
            Id::Num(n) => Value::from(*n),
            Id::Str(s) => Value::from(s.as_str()),
        }
    }
}

impl From<i64> for Id {
    fn from(n: i64) -> Self {
        Id::Num(n)
    }
}

impl From<u64> for Id {
    /// Ids past i64::MAX (never produced by this crate's clients) become their decimal string.
    fn from(n: u64) -> Self {
        i64::try_from(n).map_or_else(|_| Id::Str(n.to_string()), Id::Num)
    }
}

impl From<&str> for Id {
    fn from(s: &str) -> Self {
        Id::Str(s.to_owned())
    }
}

impl From<String> for Id {
    fn from(s: String) -> Self {
        Id::Str(s)
    }
}

impl fmt::Display for Id {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Id::Num(n) => write!(f, "{n}"),
            Id::Str(s) => write!(f, "{s:?}"),
        }
    }
}

impl Serialize for Id {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Id::Num(n) => s.serialize_i64(*n),
            Id::Str(v) => s.serialize_str(v),
        }
    }
}

impl<'de> Deserialize<'de> for Id {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Value::deserialize(d)?;
        Id::from_value(&v).ok_or_else(|| {
            de::Error::custom(format!("id must be an integer or a string, found {v}"))
        })
    }
}

/// A JSON-RPC error object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, thiserror::Error)]
#[error("{message} (code {code})")]
pub struct RpcError {
    pub code: i64,
    pub message: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub data: Option<Value>,
}

impl RpcError {
    pub fn new(code: i64, message: impl Into<String>) -> Self {
        RpcError {
            code,
            message: message.into(),
            data: None,
        }
    }

    pub fn with_data(mut self, data: Value) -> Self {
        self.data = Some(data);
        self
    }

    pub fn parse_error(detail: impl fmt::Display) -> Self {
        Self::new(PARSE_ERROR, format!("parse error: {detail}"))
    }

    pub fn invalid_request(detail: impl fmt::Display) -> Self {
        Self::new(INVALID_REQUEST, format!("invalid request: {detail}"))
    }

    pub fn method_not_found(method: &str) -> Self {
        Self::new(METHOD_NOT_FOUND, format!("method not found: {method:?}"))
    }

    /// `message` should name the field and say expected vs. found (docs/protocol.md).
    pub fn invalid_params(message: impl Into<String>) -> Self {
        Self::new(INVALID_PARAMS, message)
    }

    pub fn internal(message: impl Into<String>) -> Self {
        Self::new(INTERNAL_ERROR, message)
    }

    /// No version in `offered` is supported; `data` lists the supported ones.
    pub fn unsupported_version(offered: &[u32]) -> Self {
        Self::new(
            UNSUPPORTED_VERSION,
            format!(
                "unsupported protocol version: offered {offered:?}, supported {SUPPORTED_VERSIONS:?}"
            ),
        )
        .with_data(serde_json::json!({ "supported": SUPPORTED_VERSIONS }))
    }

    pub fn unknown_trial(message: impl Into<String>) -> Self {
        Self::new(UNKNOWN_TRIAL, message)
    }

    pub fn already_told(message: impl Into<String>) -> Self {
        Self::new(ALREADY_TOLD, message)
    }
}

/// A request. `params` is always an object or an array; an absent or null `params` reads as
/// an empty object so that methods with all-default params (`ask`) need no special case.
#[derive(Clone, Debug, PartialEq)]
pub struct Request {
    pub id: Id,
    pub method: String,
    pub params: Value,
}

#[derive(Serialize)]
struct RequestOut<'a> {
    jsonrpc: &'static str,
    id: &'a Id,
    method: &'a str,
    params: &'a Value,
}

impl Request {
    pub fn new(id: impl Into<Id>, method: impl Into<String>, params: Value) -> Self {
        Request {
            id: id.into(),
            method: method.into(),
            params,
        }
    }

    /// A request whose params are any serialisable value (typically one of the typed params
    /// below).
    pub fn with_params<P: Serialize>(
        id: impl Into<Id>,
        method: impl Into<String>,
        params: &P,
    ) -> Result<Self, serde_json::Error> {
        Ok(Self::new(id, method, serde_json::to_value(params)?))
    }

    /// The params as a typed value; a mismatch is an `INVALID_PARAMS` error naming the field.
    pub fn params<T: DeserializeOwned>(&self) -> Result<T, RpcError> {
        parse_params(&self.params)
    }

    /// The message as one line, `\n` included.
    pub fn to_line(&self) -> String {
        let out = RequestOut {
            jsonrpc: JSONRPC,
            id: &self.id,
            method: &self.method,
            params: &self.params,
        };
        to_line(&out)
    }
}

/// Decodes params into `T`. A mismatch is an `INVALID_PARAMS` error whose message names the
/// field (by its path, e.g. `results[2].trial`) and says expected vs. found, as docs/protocol.md
/// asks; serde alone reports the type mismatch without saying where.
pub fn parse_params<T: DeserializeOwned>(params: &Value) -> Result<T, RpcError> {
    decode_at_path(params).map_err(RpcError::invalid_params)
}

/// A response: a result or an error for the request with the same id. The id is `None` only
/// for errors about messages whose id could not be read.
#[derive(Clone, Debug, PartialEq)]
pub struct Response {
    pub id: Option<Id>,
    pub outcome: Result<Value, RpcError>,
}

impl Response {
    pub fn ok(id: impl Into<Id>, result: Value) -> Self {
        Response {
            id: Some(id.into()),
            outcome: Ok(result),
        }
    }

    /// A success whose result is any serialisable value; a value that cannot be represented in
    /// JSON (a map with non-string keys) becomes an internal error instead of a panic.
    pub fn ok_with<T: Serialize>(id: impl Into<Id>, result: &T) -> Self {
        let id = id.into();
        match serde_json::to_value(result) {
            Ok(v) => Response {
                id: Some(id),
                outcome: Ok(v),
            },
            Err(e) => Self::from_error(
                Some(id),
                RpcError::internal(format!("result not serialisable: {e}")),
            ),
        }
    }

    pub fn err(id: Option<Id>, code: i64, message: impl Into<String>, data: Option<Value>) -> Self {
        Response {
            id,
            outcome: Err(RpcError {
                code,
                message: message.into(),
                data,
            }),
        }
    }

    pub fn from_error(id: Option<Id>, error: RpcError) -> Self {
        Response {
            id,
            outcome: Err(error),
        }
    }

    /// The message as one line, `\n` included.
    pub fn to_line(&self) -> String {
        let mut m = Map::new();
        m.insert("jsonrpc".into(), Value::from(JSONRPC));
        m.insert(
            "id".into(),
            self.id.as_ref().map_or(Value::Null, Id::to_value),
        );
        match &self.outcome {
            Ok(v) => {
                m.insert("result".into(), v.clone());
            }
            Err(e) => {
                let mut eo = Map::new();
                eo.insert("code".into(), Value::from(e.code));
                eo.insert("message".into(), Value::from(e.message.as_str()));
                if let Some(d) = &e.data {
                    eo.insert("data".into(), d.clone());
                }
                m.insert("error".into(), Value::Object(eo));
            }
        }
        let mut s = Value::Object(m).to_string();
        s.push('\n');
        s
    }

    /// The result decoded as `T`. An error response is its [`RpcError`]; a result of the wrong
    /// shape is an `INTERNAL_ERROR` saying what serde expected.
    pub fn into_result<T: DeserializeOwned>(self) -> Result<T, RpcError> {
        let v = self.outcome?;
        decode_at_path(&v).map_err(|e| RpcError::internal(format!("malformed result: {e}")))
    }
}

fn to_line<T: Serialize>(v: &T) -> String {
    // Serialising plain structs of strings and `Value`s cannot fail; fall back to a valid
    // (if useless) line rather than panicking should that ever change.
    let mut s = serde_json::to_string(v).unwrap_or_else(|_| "{}".to_owned());
    s.push('\n');
    s
}

/// A message read by a peer that may receive either kind (e.g. a test harness).
#[derive(Clone, Debug, PartialEq)]
pub enum Message {
    Request(Request),
    Response(Response),
}

/// A line that is not a valid message, with the id to answer it with (null when it could not
/// be read) and the error to send. A server answers it with [`Rejection::into_response`] and
/// reads on.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{error}")]
pub struct Rejection {
    pub id: Option<Id>,
    pub error: RpcError,
}

impl Rejection {
    pub(super) fn new(id: Option<Id>, error: RpcError) -> Self {
        Rejection { id, error }
    }

    pub fn into_response(self) -> Response {
        Response::from_error(self.id, self.error)
    }
}
