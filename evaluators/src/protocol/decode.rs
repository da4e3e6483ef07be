//! Typed decoding whose errors name the offending field by its path and speak the protocol's
//! words (`expected a whole number ≥ 0`) rather than Rust's (`expected u64`).

use serde::de::DeserializeOwned;
use serde_json::Value;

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
        ("invalid type: sequence", "invalid type: an array"),
        ("invalid type: map", "invalid type: an object"),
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
