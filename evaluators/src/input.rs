//! One input of a problem as an evaluator declares it: a name and a box, and optionally the
//! same typing a user's `[[problem.inputs]]` entry has (`type`, `scale`, `levels`, `fixed`;
//! docs/design.md "Problem model"). The typing keys are an optional, backward-compatible
//! addition to the plugin `describe` JSON and the exec `initialize` problem: an evaluator that
//! gives only bounds declares a continuous, linear, free input, as before.
//!
//! This module reads the keys (names and shapes, with messages naming the input and the key);
//! whether the combination is valid (whole bounds for an integer input, a log scale above 0,
//! ordered levels, a fixed value inside the box) is the engine's problem model's check, the
//! same one a configuration file's entries get.

use serde::{Deserialize, Serialize};
use serde_json::Value;

/// What values an input takes (`type = "..."`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum InputType {
    Continuous,
    Integer,
    Ordinal,
    /// Unordered levels: read, then refused by the engine with a message saying why.
    Categorical,
}

impl InputType {
    const NAMES: [(&'static str, InputType); 4] = [
        ("continuous", InputType::Continuous),
        ("integer", InputType::Integer),
        ("ordinal", InputType::Ordinal),
        ("categorical", InputType::Categorical),
    ];

    /// The name a configuration or declaration writes (`"integer"`).
    pub fn name(self) -> &'static str {
        InputType::NAMES
            .iter()
            .find(|(_, t)| *t == self)
            .map_or("continuous", |(n, _)| n)
    }
}

/// `scale = "..."`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScaleName {
    Linear,
    Log,
}

impl ScaleName {
    /// The name a configuration or declaration writes (`"log"`).
    pub fn name(self) -> &'static str {
        match self {
            ScaleName::Linear => "linear",
            ScaleName::Log => "log",
        }
    }
}

/// One bounded, named input of a problem (user units), with its optional typing.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Input {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
    #[serde(default, rename = "type", skip_serializing_if = "Option::is_none")]
    pub kind: Option<InputType>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<ScaleName>,
    /// The ordered values of an ordinal input.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levels: Option<Vec<f64>>,
    /// Held at this value: the input leaves the search.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed: Option<f64>,
}

impl Input {
    /// A continuous, linear, free input (what an evaluator that gives only bounds declares).
    pub fn bounded(name: impl Into<String>, lower: f64, upper: f64) -> Self {
        Input {
            name: name.into(),
            lower,
            upper,
            ..Input::default()
        }
    }

    /// Whether the declaration says more than a box.
    pub fn is_typed(&self) -> bool {
        self.kind.is_some() || self.scale.is_some() || self.levels.is_some() || self.fixed.is_some()
    }
}

/// The typing keys of one declared input, as read ([`read_typing`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Typing {
    pub kind: Option<InputType>,
    pub scale: Option<ScaleName>,
    pub levels: Option<Vec<f64>>,
    pub fixed: Option<f64>,
}

impl Typing {
    /// `input` with this typing.
    pub fn apply(self, input: Input) -> Input {
        Input {
            kind: self.kind,
            scale: self.scale,
            levels: self.levels,
            fixed: self.fixed,
            ..input
        }
    }
}

/// The typing keys of one declared input, read from JSON values; `at` names the input for
/// messages (`inputs[2] (n)`). Absent or null keys are not given.
pub fn read_typing(
    at: &str,
    kind: Option<&Value>,
    scale: Option<&Value>,
    levels: Option<&Value>,
    fixed: Option<&Value>,
) -> Result<Typing, String> {
    let given = |v: Option<&Value>| v.filter(|v| !v.is_null()).cloned();
    let kind = match given(kind) {
        None => None,
        Some(Value::String(s)) => Some(
            InputType::NAMES
                .iter()
                .find(|(n, _)| *n == s)
                .map(|(_, t)| *t)
                .ok_or_else(|| {
                    format!(
                        "{at}: `type`: expected one of continuous, integer, ordinal, found {s:?}"
                    )
                })?,
        ),
        Some(other) => return Err(format!("{at}: `type`: expected a string, found {other}")),
    };
    let scale = match given(scale) {
        None => None,
        Some(Value::String(s)) if s == "linear" => Some(ScaleName::Linear),
        Some(Value::String(s)) if s == "log" => Some(ScaleName::Log),
        Some(other) => {
            return Err(format!(
                "{at}: `scale`: expected \"linear\" or \"log\", found {other}"
            ))
        }
    };
    let levels = match given(levels) {
        None => None,
        Some(Value::Array(items)) => Some(
            items
                .iter()
                .enumerate()
                .map(|(k, v)| {
                    v.as_f64()
                        .ok_or_else(|| format!("{at}: `levels[{k}]`: expected a number, found {v}"))
                })
                .collect::<Result<Vec<f64>, String>>()?,
        ),
        Some(other) => {
            return Err(format!(
                "{at}: `levels`: expected an array of numbers, found {other}"
            ))
        }
    };
    let fixed = match given(fixed) {
        None => None,
        Some(v) => Some(
            v.as_f64()
                .ok_or_else(|| format!("{at}: `fixed`: expected a number, found {v}"))?,
        ),
    };
    Ok(Typing {
        kind,
        scale,
        levels,
        fixed,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn typing_keys_are_read_and_bad_ones_name_the_input_and_key() {
        let t = read_typing(
            "inputs[0] (n)",
            Some(&json!("integer")),
            Some(&json!("log")),
            None,
            Some(&json!(4)),
        )
        .unwrap();
        assert_eq!(
            t,
            Typing {
                kind: Some(InputType::Integer),
                scale: Some(ScaleName::Log),
                levels: None,
                fixed: Some(4.0)
            }
        );
        let none = read_typing("x", None, Some(&Value::Null), None, None).unwrap();
        assert_eq!(none, Typing::default());
        for (args, needle) in [
            (
                [Some(json!("integr")), None, None, None],
                "`type`: expected one of",
            ),
            (
                [Some(json!(1)), None, None, None],
                "`type`: expected a string",
            ),
            ([None, Some(json!("ln")), None, None], "`scale`: expected"),
            ([None, None, Some(json!([1, "b"])), None], "`levels[1]`"),
            (
                [None, None, Some(json!(3)), None],
                "`levels`: expected an array",
            ),
            (
                [None, None, None, Some(json!("1"))],
                "`fixed`: expected a number",
            ),
        ] {
            let e = read_typing(
                "inputs[2] (n)",
                args[0].as_ref(),
                args[1].as_ref(),
                args[2].as_ref(),
                args[3].as_ref(),
            )
            .unwrap_err();
            assert!(
                e.starts_with("inputs[2] (n): ") && e.contains(needle),
                "{e}"
            );
        }
    }

    #[test]
    fn a_bounds_only_input_serialises_as_before() {
        let i = Input::bounded("a", 0.0, 1.0);
        assert!(!i.is_typed());
        assert_eq!(
            serde_json::to_value(&i).unwrap(),
            json!({"name": "a", "lower": 0.0, "upper": 1.0})
        );
        let old: Input =
            serde_json::from_value(json!({"name": "a", "lower": 0, "upper": 1})).unwrap();
        assert_eq!(old, i);
        let typed = Input {
            kind: Some(InputType::Integer),
            ..Input::bounded("n", 1.0, 9.0)
        };
        assert_eq!(
            serde_json::to_value(&typed).unwrap(),
            json!({"name": "n", "lower": 1.0, "upper": 9.0, "type": "integer"})
        );
    }
}
