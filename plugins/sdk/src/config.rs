//! Helpers for a plugin's config text (a JSON object; "" means defaults).
//!
//! docs/plugin-abi.md requires an unknown key to be an error that names the key and lists the known
//! ones; [`reject_unknown`] produces exactly that, so every plugin words it the same way.

use serde_json::{Map, Value};

/// Parses config text into a JSON object. `""` (or only whitespace) and `"{}"` give an empty
/// object; anything that is not a JSON object is an error saying what was found.
pub fn parse_object(text: &str) -> Result<Map<String, Value>, String> {
    if text.trim().is_empty() {
        return Ok(Map::new());
    }
    match serde_json::from_str::<Value>(text) {
        Ok(Value::Object(m)) => Ok(m),
        Ok(other) => Err(format!(
            "config must be a JSON object, found {}",
            kind(&other)
        )),
        Err(e) => Err(format!("config is not valid JSON: {e}")),
    }
}

/// Errors on the first key of `config` not in `known`, naming it and listing the known keys.
pub fn reject_unknown(config: &Map<String, Value>, known: &[&str]) -> Result<(), String> {
    let mut unknown: Vec<&str> = config
        .keys()
        .map(String::as_str)
        .filter(|k| !known.contains(k))
        .collect();
    if unknown.is_empty() {
        return Ok(());
    }
    unknown.sort_unstable();
    let plural = if unknown.len() == 1 { "key" } else { "keys" };
    let hint = match unknown.as_slice() {
        [one] => nearest(one, known).map_or(String::new(), |k| format!(" (did you mean `{k}`?)")),
        _ => String::new(),
    };
    Err(format!(
        "unknown config {plural} {}{hint}; known keys: {}",
        unknown
            .iter()
            .map(|k| format!("`{k}`"))
            .collect::<Vec<_>>()
            .join(", "),
        known.join(", ")
    ))
}

/// Levenshtein distance (insertions, deletions and substitutions, by character).
fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// The known word a typo most likely meant, for "did you mean" messages: the closest by edit
/// distance, ignoring case, when it is close enough to be a typo (at most a third of the
/// word's length, and at least 1, edits away); `None` for a word unlike any known one.
pub fn nearest<'a>(word: &str, known: &[&'a str]) -> Option<&'a str> {
    let w = word.to_lowercase();
    let (best, d) = known
        .iter()
        .map(|k| (*k, edit_distance(&w, &k.to_lowercase())))
        .min_by_key(|(_, d)| *d)?;
    (d <= (word.chars().count() / 3).max(1)).then_some(best)
}

/// `config[key]` as a number, `None` if absent; an error naming the key if it is not a number.
pub fn get_f64(config: &Map<String, Value>, key: &str) -> Result<Option<f64>, String> {
    match config.get(key) {
        None => Ok(None),
        Some(v) => v
            .as_f64()
            .map(Some)
            .ok_or_else(|| format!("config key `{key}` must be a number, found {}", kind(v))),
    }
}

/// `config[key]` as a non-negative integer, `None` if absent.
pub fn get_usize(config: &Map<String, Value>, key: &str) -> Result<Option<usize>, String> {
    match config.get(key) {
        None => Ok(None),
        Some(v) => v
            .as_u64()
            .and_then(|n| usize::try_from(n).ok())
            .map(Some)
            .ok_or_else(|| format!("config key `{key}` must be a non-negative integer, found {v}")),
    }
}

/// `config[key]` as a string, `None` if absent.
pub fn get_str<'a>(config: &'a Map<String, Value>, key: &str) -> Result<Option<&'a str>, String> {
    match config.get(key) {
        None => Ok(None),
        Some(v) => v
            .as_str()
            .map(Some)
            .ok_or_else(|| format!("config key `{key}` must be a string, found {}", kind(v))),
    }
}

/// `config[key]` as a boolean, `None` if absent.
pub fn get_bool(config: &Map<String, Value>, key: &str) -> Result<Option<bool>, String> {
    match config.get(key) {
        None => Ok(None),
        Some(v) => v.as_bool().map(Some).ok_or_else(|| {
            format!(
                "config key `{key}` must be true or false, found {}",
                kind(v)
            )
        }),
    }
}

fn kind(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::Bool(b) => format!("the boolean {b}"),
        Value::Number(n) => format!("the number {n}"),
        Value::String(s) => format!("the string {s:?}"),
        Value::Array(_) => "an array".into(),
        Value::Object(_) => "an object".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_text_is_defaults() {
        assert!(parse_object("").unwrap().is_empty());
        assert!(parse_object("  {} ").unwrap().is_empty());
        assert!(parse_object("[1]").unwrap_err().contains("an array"));
        assert!(parse_object("{").unwrap_err().contains("not valid JSON"));
    }

    #[test]
    fn unknown_keys_are_named_with_the_known_ones() {
        let cfg = parse_object(r#"{"dim":2,"dimm":3}"#).unwrap();
        let e = reject_unknown(&cfg, &["function", "dim"]).unwrap_err();
        assert_eq!(
            e,
            "unknown config key `dimm` (did you mean `dim`?); known keys: function, dim"
        );
        assert!(get_usize(&cfg, "dim").unwrap() == Some(2));
        let cfg = parse_object(r#"{"dim":-1}"#).unwrap();
        assert!(get_usize(&cfg, "dim").unwrap_err().contains("`dim`"));
    }

    #[test]
    fn nearest_suggests_typos_only() {
        let known = ["T_fc", "T_g", "fess_rate", "bess_rate", "controller"];
        assert_eq!(nearest("T_fcc", &known), Some("T_fc"));
        assert_eq!(nearest("t_FC", &known), Some("T_fc"));
        assert_eq!(nearest("fess_rat", &known), Some("fess_rate"));
        assert_eq!(nearest("controler", &known), Some("controller"));
        assert_eq!(nearest("seed", &known), None);
        assert_eq!(nearest("x", &[]), None);
    }
}
