//! The stdio protocol of docs/protocol.md: JSON-RPC 2.0 messages, one per line.
//!
//! Both directions use this module: the `--exec` host ([`crate::process`]) is a client that
//! talks to evaluator workers, and `krigopt serve` is a server that answers drivers. It holds
//! only what both need: message types and their classification, the line reader with its
//! 1 MiB limit, lenient number handling, and the typed params/results of the exec methods.
//!
//! Numbers: serde_json (with the workspace's `float_roundtrip` feature) prints the shortest
//! representation that reads back to the same double and parses it back exactly, so finite
//! values survive a round trip bit for bit. Non-finite values have no JSON spelling; they are
//! written as `null` and read back from `null` or the strings `"nan"`, `"inf"`, `"-inf"`.
//! Python's `json.dumps` writes the non-JSON literals `NaN` / `Infinity` unless told otherwise;
//! [`parse_json_lenient`] accepts those too rather than treating a common evaluator-script
//! mistake as a corrupt stream.

use serde::de::{self, DeserializeOwned, Deserializer, Visitor};
use serde::ser::{SerializeMap, SerializeSeq, Serializer};
use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::fmt;
use std::io::{self, BufRead};

/// The `jsonrpc` member every message carries.
pub const JSONRPC: &str = "2.0";
/// The protocol version this build speaks.
pub const PROTOCOL_VERSION: u32 = 1;
/// Every protocol version this build speaks (for `initialize` negotiation).
pub const SUPPORTED_VERSIONS: &[u32] = &[PROTOCOL_VERSION];
/// Longest accepted line in bytes, not counting the `\n` / `\r\n` terminator.
pub const MAX_LINE_BYTES: usize = 1 << 20;

/// Invalid JSON (the response's `id` is then null).
pub const PARSE_ERROR: i64 = -32700;
/// Valid JSON that is not a request object.
pub const INVALID_REQUEST: i64 = -32600;
pub const METHOD_NOT_FOUND: i64 = -32601;
/// The message names the field and says what was expected vs. found.
pub const INVALID_PARAMS: i64 = -32602;
pub const INTERNAL_ERROR: i64 = -32603;
/// No common protocol version; `data` is `{"supported":[1]}`.
pub const UNSUPPORTED_VERSION: i64 = -32001;
pub const UNKNOWN_TRIAL: i64 = -32002;
pub const ALREADY_TOLD: i64 = -32003;

/// Method names of both directions.
pub mod method {
    pub const INITIALIZE: &str = "initialize";
    pub const EVALUATE: &str = "evaluate";
    pub const SHUTDOWN: &str = "shutdown";
    pub const ASK: &str = "ask";
    pub const TELL: &str = "tell";
    pub const BEST: &str = "best";
    pub const STATUS: &str = "status";
    pub const CHECKPOINT: &str = "checkpoint";
}

// ---------------------------------------------------------------------------------------------
// Ids, errors, messages
// ---------------------------------------------------------------------------------------------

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

/// Decodes `value` as `T`, prefixing serde's message with the path of the offending field.
pub fn decode_at_path<T: DeserializeOwned>(value: &Value) -> Result<T, String> {
    // Path tracking costs on every field; only a failure needs it, so decode again then.
    if let Ok(v) = T::deserialize(value) {
        return Ok(v);
    }
    serde_path_to_error::deserialize(value).map_err(|e| {
        let path = e.path().to_string();
        let message = plain_serde_message(&e.into_inner().to_string());
        if path.is_empty() || path == "." {
            message
        } else {
            format!("{path}: {message}")
        }
    })
}

/// serde's messages in the words of the protocol rather than of Rust's types: `expected u64`
/// becomes `expected a whole number ≥ 0`, `expected struct RawEvaluateResult` becomes
/// `expected an object`, and so on; the found value is kept.
pub fn plain_serde_message(message: &str) -> String {
    let mut m = message.to_string();
    for (rust, plain) in [
        ("expected u64", "expected a whole number ≥ 0"),
        ("expected u32", "expected a whole number ≥ 0"),
        ("expected usize", "expected a whole number ≥ 0"),
        ("expected i64", "expected a whole number"),
        ("expected i32", "expected a whole number"),
        ("expected f64", "expected a number"),
        ("expected a sequence", "expected an array"),
        ("expected a map", "expected an object"),
    ] {
        m = m.replace(rust, plain);
    }
    const STRUCT: &str = "expected struct ";
    if let Some(at) = m.find(STRUCT) {
        let name_len = m[at + STRUCT.len()..]
            .find(|c: char| !(c.is_alphanumeric() || c == '_'))
            .unwrap_or(m.len() - at - STRUCT.len());
        m.replace_range(at..at + STRUCT.len() + name_len, "expected an object");
    }
    m.replace("invalid type: floating point", "invalid type: the number")
        .replace("invalid type: integer", "invalid type: the number")
        .replace("invalid value: integer", "invalid value:")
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
    fn new(id: Option<Id>, error: RpcError) -> Self {
        Rejection { id, error }
    }

    pub fn into_response(self) -> Response {
        Response::from_error(self.id, self.error)
    }
}

/// Parses JSON like `serde_json::from_str`, but when that fails because of the non-standard
/// literals `NaN`, `Infinity`, `-Infinity` (Python's default), retries with them replaced by
/// `null`, `"inf"`, `"-inf"`. Strict JSON pays nothing extra.
///
/// A number too large for a double (`1e400`, valid JSON) is read as `"inf"` / `"-inf"` too,
/// so that the request keeps its id and the field gets the ordinary non-finite handling
/// instead of the whole line failing as a parse error.
pub fn parse_json_lenient(text: &str) -> Result<Value, serde_json::Error> {
    match serde_json::from_str(text) {
        Ok(v) => Ok(v),
        Err(e) => {
            let mut fixed = None;
            if text.contains("NaN") || text.contains("Infinity") {
                fixed = replace_nonstandard_literals(text);
            }
            if e.to_string().starts_with("number out of range") {
                let base = fixed.as_deref().unwrap_or(text);
                fixed = replace_overflowing_numbers(base).or(fixed);
            }
            if let Some(fixed) = fixed {
                if let Ok(v) = serde_json::from_str(&fixed) {
                    return Ok(v);
                }
            }
            Err(e)
        }
    }
}

/// Rewrites numbers outside string literals whose value overflows a double as `"inf"` or
/// `"-inf"`; `None` if there were none.
fn replace_overflowing_numbers(text: &str) -> Option<String> {
    let bytes = text.as_bytes();
    let mut out = String::with_capacity(text.len() + 8);
    let (mut i, mut start, mut changed, mut in_string, mut escaped) = (0, 0, false, false, false);
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            match (escaped, b) {
                (true, _) => escaped = false,
                (false, b'\\') => escaped = true,
                (false, b'"') => in_string = false,
                _ => {}
            }
            i += 1;
            continue;
        }
        if b == b'"' {
            in_string = true;
            i += 1;
            continue;
        }
        if b == b'-' || b.is_ascii_digit() {
            let end = bytes[i..]
                .iter()
                .position(|c| !(c.is_ascii_digit() || b"+-.eE".contains(c)))
                .map_or(bytes.len(), |k| i + k);
            let token = &text[i..end];
            if let Ok(v) = token.parse::<f64>() {
                if v.is_infinite() {
                    out.push_str(&text[start..i]);
                    out.push_str(if v < 0.0 { "\"-inf\"" } else { "\"inf\"" });
                    start = end;
                    changed = true;
                }
            }
            i = end;
            continue;
        }
        i += 1;
    }
    out.push_str(&text[start..]);
    changed.then_some(out)
}

/// Rewrites `NaN` / `Infinity` / `-Infinity` outside string literals; `None` if there were none.
fn replace_nonstandard_literals(text: &str) -> Option<String> {
    let mut out = String::with_capacity(text.len() + 8);
    let mut changed = false;
    let mut in_string = false;
    let mut escaped = false;
    let mut rest = text;
    while let Some(c) = rest.chars().next() {
        if in_string {
            if escaped {
                escaped = false;
            } else if c == '\\' {
                escaped = true;
            } else if c == '"' {
                in_string = false;
            }
            out.push(c);
            rest = &rest[c.len_utf8()..];
            continue;
        }
        if c == '"' {
            in_string = true;
        } else if rest.starts_with("NaN") {
            if out.ends_with('-') || out.ends_with('+') {
                out.pop();
            }
            out.push_str("null");
            rest = &rest[3..];
            changed = true;
            continue;
        } else if rest.starts_with("Infinity") {
            let neg = out.ends_with('-');
            if neg || out.ends_with('+') {
                out.pop();
            }
            out.push_str(if neg { "\"-inf\"" } else { "\"inf\"" });
            rest = &rest["Infinity".len()..];
            changed = true;
            continue;
        }
        out.push(c);
        rest = &rest[c.len_utf8()..];
    }
    changed.then_some(out)
}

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

// ---------------------------------------------------------------------------------------------
// Line reader
// ---------------------------------------------------------------------------------------------

/// Why a line could not be used; the stream itself is still good and reading goes on.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum LineError {
    #[error("line of {bytes} bytes exceeds the limit of {limit} bytes")]
    TooLong { bytes: usize, limit: usize },
    #[error("line is not valid UTF-8 (at byte {valid_up_to})")]
    NotUtf8 { valid_up_to: usize },
}

impl LineError {
    /// The error a server answers such a line with: it could not be parsed, so id null.
    pub fn to_rpc_error(&self) -> RpcError {
        RpcError::parse_error(self)
    }
}

/// Reads `\n`-terminated lines, tolerating `\r\n`, skipping blank lines, and rejecting lines
/// over the limit without ever buffering more than the limit: an over-long line is consumed
/// to its end and reported, so one bad message does not end the session.
pub struct LineReader<R> {
    inner: R,
    limit: usize,
    buf: Vec<u8>,
}

impl<R: BufRead> LineReader<R> {
    pub fn new(inner: R) -> Self {
        Self::with_limit(inner, MAX_LINE_BYTES)
    }

    pub fn with_limit(inner: R, limit: usize) -> Self {
        LineReader {
            inner,
            limit,
            buf: Vec::new(),
        }
    }

    pub fn get_mut(&mut self) -> &mut R {
        &mut self.inner
    }

    /// The next non-blank line without its terminator; `Ok(None)` at end of stream (a last
    /// line without `\n` is still returned).
    pub fn next_line(&mut self) -> io::Result<Option<Result<&str, LineError>>> {
        loop {
            self.buf.clear();
            let mut total = 0usize;
            let mut overflow = false;
            let mut saw_any = false;
            loop {
                let chunk = match self.inner.fill_buf() {
                    Ok(c) => c,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
                    Err(e) => return Err(e),
                };
                if chunk.is_empty() {
                    break;
                }
                saw_any = true;
                let (take, used, done) = match chunk.iter().position(|&b| b == b'\n') {
                    Some(p) => (p, p + 1, true),
                    None => (chunk.len(), chunk.len(), false),
                };
                total += take;
                // One extra byte for a trailing '\r', stripped below.
                if !overflow && self.buf.len() + take <= self.limit + 1 {
                    self.buf.extend_from_slice(&chunk[..take]);
                } else {
                    overflow = true;
                    self.buf.clear();
                }
                self.inner.consume(used);
                if done {
                    break;
                }
            }
            if !saw_any {
                return Ok(None);
            }
            if !overflow && self.buf.last() == Some(&b'\r') {
                self.buf.pop();
                total -= 1;
            }
            if overflow || self.buf.len() > self.limit {
                return Ok(Some(Err(LineError::TooLong {
                    bytes: total,
                    limit: self.limit,
                })));
            }
            if self.buf.iter().all(|b| b.is_ascii_whitespace()) {
                continue;
            }
            return Ok(Some(std::str::from_utf8(&self.buf).map_err(|e| {
                LineError::NotUtf8 {
                    valid_up_to: e.valid_up_to(),
                }
            })));
        }
    }
}

/// The server half of the framing rules, for `krigopt serve` and for workers written in Rust:
/// reads requests from `input` until EOF, answers each with `handler`'s result, and answers
/// every bad line (over-long, not UTF-8, not JSON, not a request) with the matching error
/// instead of stopping. Each response is flushed at once: the peer waits for it.
///
/// Returns at EOF (the clean end of a session, with or without a prior `shutdown`) or when
/// writing fails (the peer is gone). Requests are answered in order; a server that wants to
/// answer out of order runs its own loop with [`LineReader`] and [`parse_request`].
pub fn run_server<R: BufRead, W: io::Write>(
    input: R,
    mut output: W,
    mut handler: impl FnMut(&Request) -> Result<Value, RpcError>,
) -> io::Result<()> {
    let mut lines = LineReader::new(input);
    while let Some(line) = lines.next_line()? {
        let response = match line {
            Err(e) => Response::from_error(None, e.to_rpc_error()),
            Ok(text) => match parse_request(text) {
                Err(rejection) => rejection.into_response(),
                Ok(req) => Response {
                    id: Some(req.id.clone()),
                    outcome: handler(&req),
                },
            },
        };
        output.write_all(response.to_line().as_bytes())?;
        output.flush()?;
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// Lenient numbers
// ---------------------------------------------------------------------------------------------

/// Reads the spellings of a non-finite value that docs/protocol.md allows (case-insensitively, plus
/// `infinity` and a `+` sign, which cost nothing to accept).
pub fn parse_special_float(s: &str) -> Option<f64> {
    match s.trim().to_ascii_lowercase().as_str() {
        "nan" | "+nan" | "-nan" => Some(f64::NAN),
        "inf" | "+inf" | "infinity" | "+infinity" => Some(f64::INFINITY),
        "-inf" | "-infinity" => Some(f64::NEG_INFINITY),
        _ => None,
    }
}

struct LenientVisitor;

impl<'de> Visitor<'de> for LenientVisitor {
    type Value = f64;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a number, null, or one of the strings \"nan\", \"inf\", \"-inf\"")
    }

    fn visit_f64<E: de::Error>(self, v: f64) -> Result<f64, E> {
        Ok(v)
    }

    fn visit_i64<E: de::Error>(self, v: i64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_u64<E: de::Error>(self, v: u64) -> Result<f64, E> {
        Ok(v as f64)
    }

    fn visit_unit<E: de::Error>(self) -> Result<f64, E> {
        Ok(f64::NAN)
    }

    fn visit_none<E: de::Error>(self) -> Result<f64, E> {
        Ok(f64::NAN)
    }

    fn visit_some<D: Deserializer<'de>>(self, d: D) -> Result<f64, D::Error> {
        d.deserialize_any(LenientVisitor)
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<f64, E> {
        parse_special_float(v).ok_or_else(|| E::invalid_value(de::Unexpected::Str(v), &self))
    }
}

/// An f64 with the protocol's number rules: written as a round-tripping number or `null` when
/// not finite; read from a number, `null` (NaN) or `"nan"` / `"inf"` / `"-inf"`.
#[derive(Clone, Copy, Debug, Default, PartialEq, PartialOrd)]
pub struct Num(pub f64);

impl Serialize for Num {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        lenient_f64::serialize(&self.0, s)
    }
}

impl<'de> Deserialize<'de> for Num {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        lenient_f64::deserialize(d).map(Num)
    }
}

/// `#[serde(with = "lenient_f64")]` for an `f64` field (see [`Num`]).
pub mod lenient_f64 {
    use super::*;

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        d.deserialize_any(LenientVisitor)
    }
}

/// `#[serde(default, with = "lenient_f64_option")]` for an `Option<f64>` field: absent is
/// `None`, present is `Some` (a present `null` is `Some(NaN)`, not `None`, so "no value" and
/// "a non-finite value" stay distinct).
pub mod lenient_f64_option {
    use super::*;

    pub fn serialize<S: Serializer>(v: &Option<f64>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => lenient_f64::serialize(x, s),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Option<f64>, D::Error> {
        lenient_f64::deserialize(d).map(Some)
    }
}

/// `#[serde(with = "lenient_f64_vec")]` for a `Vec<f64>` field.
pub mod lenient_f64_vec {
    use super::*;

    pub fn serialize<S: Serializer>(v: &[f64], s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(v.len()))?;
        for x in v {
            seq.serialize_element(&Num(*x))?;
        }
        seq.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<f64>, D::Error> {
        let v: Vec<Num> = Vec::deserialize(d)?;
        Ok(v.into_iter().map(|n| n.0).collect())
    }
}

/// `#[serde(with = "lenient_f64_map")]` for a `BTreeMap<String, f64>` field.
pub mod lenient_f64_map {
    use super::*;

    pub fn serialize<S: Serializer>(v: &BTreeMap<String, f64>, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(v.len()))?;
        for (k, x) in v {
            map.serialize_entry(k, &Num(*x))?;
        }
        map.end()
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<BTreeMap<String, f64>, D::Error> {
        let v: BTreeMap<String, Num> = BTreeMap::deserialize(d)?;
        Ok(v.into_iter().map(|(k, n)| (k, n.0)).collect())
    }
}

// ---------------------------------------------------------------------------------------------
// Typed params and results
// ---------------------------------------------------------------------------------------------

/// `{"versions":[1]}`: the versions a peer offers in `initialize`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VersionOffer {
    pub versions: Vec<u32>,
}

/// `{"version":1}`: the version chosen in the `initialize` result.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VersionChoice {
    pub version: u32,
}

/// The highest version both sides speak; no offer means version 1 (docs/protocol.md: a driver that
/// skips `initialize` gets version 1).
pub fn negotiate_version(offer: Option<&VersionOffer>) -> Result<u32, RpcError> {
    match offer {
        None => Ok(PROTOCOL_VERSION),
        Some(o) => o
            .versions
            .iter()
            .copied()
            .filter(|v| SUPPORTED_VERSIONS.contains(v))
            .max()
            .ok_or_else(|| RpcError::unsupported_version(&o.versions)),
    }
}

/// A program's name and version (`engine`, `client`, `evaluator`).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Software {
    pub name: String,
    #[serde(default)]
    pub version: String,
}

impl Software {
    /// This engine, as announced to workers and drivers.
    pub fn krigopt() -> Self {
        Software {
            name: "krigopt".into(),
            version: env!("CARGO_PKG_VERSION").into(),
        }
    }
}

/// `initialize` params of both directions: the engine sends `engine` and `options` to an exec
/// worker; a serve driver sends `client`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InitializeParams {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<VersionOffer>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<Software>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub client: Option<Software>,
    /// The user's evaluator configuration, passed through untouched.
    #[serde(default, skip_serializing_if = "Value::is_null")]
    pub options: Value,
}

/// One input as declared on the wire (bounds read leniently so a typo'd `"inf"` bound reaches
/// the bounds check with a clear message instead of failing to parse).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputDecl {
    pub name: String,
    #[serde(with = "lenient_f64")]
    pub lower: f64,
    #[serde(with = "lenient_f64")]
    pub upper: f64,
}

impl From<&crate::Input> for InputDecl {
    fn from(i: &crate::Input) -> Self {
        InputDecl {
            name: i.name.clone(),
            lower: i.lower,
            upper: i.upper,
        }
    }
}

impl From<InputDecl> for crate::Input {
    fn from(i: InputDecl) -> Self {
        crate::Input {
            name: i.name,
            lower: i.lower,
            upper: i.upper,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputDecl {
    pub name: String,
}

/// A problem as declared on the wire: `{"inputs":[...], "outputs":[{"name":"J"}, ...]}`.
/// `stochastic` is an optional extension (absent: the engine assumes seed-dependent results).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProblemDecl {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub inputs: Option<Vec<InputDecl>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outputs: Option<Vec<OutputDecl>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stochastic: Option<bool>,
}

/// `{"max_concurrency":N}`: how many `evaluate` requests a worker accepts at once.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Capabilities {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_concurrency: Option<usize>,
}

/// An exec worker's `initialize` result; every field is optional.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ExecInitializeResult {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub protocol: Option<VersionChoice>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub evaluator: Option<Software>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub problem: Option<ProblemDecl>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub capabilities: Option<Capabilities>,
}

/// `evaluate` params (also the one-shot stdin object).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvaluateParams {
    pub trial: u64,
    #[serde(default)]
    pub replicate: u32,
    #[serde(with = "lenient_f64_vec")]
    pub x: Vec<f64>,
    #[serde(default)]
    pub seed: u64,
}

/// `evaluate` result. A model failure is data (`Failed`), not a JSON-RPC error.
#[derive(Clone, Debug, PartialEq)]
pub enum EvaluateResult {
    Ok {
        y: f64,
        outputs: BTreeMap<String, f64>,
    },
    Failed {
        message: String,
    },
}

#[derive(Serialize, Deserialize)]
struct RawEvaluateResult {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    status: Option<String>,
    #[serde(
        default,
        with = "lenient_f64_option",
        skip_serializing_if = "Option::is_none"
    )]
    y: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    outputs: Option<BTreeMap<String, Num>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    message: Option<String>,
}

impl Serialize for EvaluateResult {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let raw = match self {
            EvaluateResult::Ok { y, outputs } => RawEvaluateResult {
                status: Some("ok".into()),
                y: Some(*y),
                outputs: (!outputs.is_empty())
                    .then(|| outputs.iter().map(|(k, v)| (k.clone(), Num(*v))).collect()),
                message: None,
            },
            EvaluateResult::Failed { message } => RawEvaluateResult {
                status: Some("failed".into()),
                y: None,
                outputs: None,
                message: Some(message.clone()),
            },
        };
        raw.serialize(s)
    }
}

impl<'de> Deserialize<'de> for EvaluateResult {
    /// `status` may be omitted when `y` is given (then it is a success); a failure's message
    /// defaults to "failed".
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawEvaluateResult::deserialize(d)?;
        match raw.status.as_deref() {
            Some("ok") | None => {
                let y = raw.y.ok_or_else(|| de::Error::missing_field("y"))?;
                let outputs = raw
                    .outputs
                    .unwrap_or_default()
                    .into_iter()
                    .map(|(k, v)| (k, v.0))
                    .collect();
                Ok(EvaluateResult::Ok { y, outputs })
            }
            Some("failed") => Ok(EvaluateResult::Failed {
                message: raw.message.unwrap_or_else(|| "failed".into()),
            }),
            Some(other) => Err(de::Error::custom(format!(
                "status must be \"ok\" or \"failed\", found {other:?}"
            ))),
        }
    }
}
