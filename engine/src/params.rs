//! Values by name, in the problem's order: `{"Kp": 3.7, "Ki": 1.4, "Kd": 0.33}`. A point is
//! an array for the engine, but a user reads names; JSON objects written from here keep the
//! inputs in the order the problem declares them (a `BTreeMap` would sort them).

use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// Named values in a fixed order, serialised as a JSON object.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Params(pub Vec<(String, f64)>);

impl Params {
    /// Pairs `names` with `values` (the shorter decides the length).
    pub fn zip<S: AsRef<str>>(names: &[S], values: &[f64]) -> Self {
        Params(
            names
                .iter()
                .zip(values)
                .map(|(n, v)| (n.as_ref().to_string(), *v))
                .collect(),
        )
    }

    pub fn get(&self, name: &str) -> Option<f64> {
        self.0.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
    }

    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

impl Serialize for Params {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut map = s.serialize_map(Some(self.0.len()))?;
        for (k, v) in &self.0 {
            // Non-finite values are written null (docs/protocol.md "Numbers").
            match v.is_finite() {
                true => map.serialize_entry(k, v)?,
                false => map.serialize_entry(k, &Option::<f64>::None)?,
            }
        }
        map.end()
    }
}

impl<'de> Deserialize<'de> for Params {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Params;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an object of numbers")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Params, A::Error> {
                let mut out = Vec::new();
                while let Some((k, v)) = m.next_entry::<String, Option<f64>>()? {
                    out.push((k, v.unwrap_or(f64::NAN)));
                }
                Ok(Params(out))
            }
        }
        d.deserialize_map(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_problem_order_through_json() {
        let p = Params::zip(&["z", "a", "m"], &[1.5, -2.0, f64::NAN]);
        let text = serde_json::to_string(&p).unwrap();
        assert_eq!(text, r#"{"z":1.5,"a":-2.0,"m":null}"#);
        let back: Params = serde_json::from_str(&text).unwrap();
        assert_eq!(back.0[0], ("z".to_string(), 1.5));
        assert_eq!(back.0[1], ("a".to_string(), -2.0));
        assert!(back.0[2].1.is_nan());
        assert_eq!(back.get("a"), Some(-2.0));
    }
}
