//! Non-finite numbers on the wire: a JSON parse that tolerates Python's `NaN` / `Infinity` and
//! overflowing literals, and serde adapters that write non-finite values as `null` and read them
//! from `null`, `"nan"`, `"inf"`, `"-inf"`.

use serde::de::{self, Deserializer, Visitor};
use serde::ser::{SerializeMap, SerializeSeq, Serializer};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::collections::BTreeMap;
use std::fmt;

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
