//! The problem model as a user writes it (`[[problem.inputs]]` in a configuration file,
//! `serve --space`) and as an evaluator declares it, and the one [`Space`] they make together
//! (docs/design.md, "Problem model").
//!
//! An input entry has a `name` and, as needed, `lower`, `upper`, `type = "continuous" |
//! "integer" | "ordinal"` (with `levels = [...]`), `scale = "linear" | "log"` and `fixed`. When
//! the evaluator declares its inputs, the user's entries refine them by name: they may narrow
//! the bounds, make a continuous input integer or ordinal, choose a log scale and fix an input;
//! widening the bounds, or loosening an integer into a continuous input, is an error.

use super::SettingsError;
use crate::space::{Dimension, Kind, Scale, Space};
use krigopt_evaluators::Input;
use serde::{Deserialize, Serialize};

/// `type = "..."` and `scale = "..."`: the evaluators crate's names, so a user's entry and an
/// evaluator's declaration are read into the same values.
pub use krigopt_evaluators::{InputType, ScaleName};

/// One `[[problem.inputs]]` entry.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputEntry {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
    #[serde(default, rename = "type", skip_serializing_if = "Option::is_none")]
    pub kind: Option<InputType>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale: Option<ScaleName>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub levels: Option<Vec<f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fixed: Option<f64>,
}

/// The keys an input entry may have (for "did you mean" messages).
pub const INPUT_KEYS: &[&str] = &["name", "lower", "upper", "type", "scale", "levels", "fixed"];

impl InputEntry {
    /// A continuous entry with bounds.
    pub fn bounded(name: &str, lower: f64, upper: f64) -> Self {
        InputEntry {
            name: name.into(),
            lower: Some(lower),
            upper: Some(upper),
            ..InputEntry::default()
        }
    }

    /// The entry on its own (the evaluator declares no inputs).
    fn dimension(&self, at: &str) -> Result<Dimension, SettingsError> {
        let kind = self.kind(at)?;
        let (lower, upper) = match (&kind, self.lower, self.upper) {
            (Kind::Ordinal { levels }, _, _) => (
                levels.first().copied().unwrap_or(0.0),
                levels.last().copied().unwrap_or(0.0),
            ),
            (_, Some(l), Some(u)) => (l, u),
            _ => {
                return Err(SettingsError(format!(
                    "{at}: input '{}' needs lower and upper (or type = \"ordinal\" with levels)",
                    self.name
                )))
            }
        };
        Ok(Dimension {
            name: self.name.clone(),
            lower,
            upper,
            kind,
            scale: self.scale(),
            fixed: self.fixed,
        })
    }

    fn scale(&self) -> Scale {
        match self.scale {
            Some(ScaleName::Log) => Scale::Log,
            _ => Scale::Linear,
        }
    }

    fn kind(&self, at: &str) -> Result<Kind, SettingsError> {
        match (self.kind, &self.levels) {
            (Some(InputType::Categorical), _) => Err(SettingsError(format!(
                "{at}: input '{}': type = \"categorical\" (unordered levels) is not supported: \
                 kriging correlates inputs through their distances, which unordered levels do \
                 not have. If the levels have an order, use type = \"ordinal\" with levels = \
                 [...]; otherwise run one optimization per level and fix the rest",
                self.name
            ))),
            (Some(InputType::Ordinal), Some(l)) => Ok(Kind::Ordinal { levels: l.clone() }),
            (Some(InputType::Ordinal), None) => Err(SettingsError(format!(
                "{at}: input '{}': type = \"ordinal\" needs levels = [v1, v2, ...]",
                self.name
            ))),
            (None, Some(l)) => Ok(Kind::Ordinal { levels: l.clone() }),
            (Some(t), Some(_)) => Err(SettingsError(format!(
                "{at}: input '{}': levels are for type = \"ordinal\", not {t:?}",
                self.name
            ))),
            (Some(InputType::Integer), None) => Ok(Kind::Integer),
            (Some(InputType::Continuous), None) | (None, None) => Ok(Kind::Continuous),
        }
    }

    /// This entry refining a declared input: narrower bounds, a discrete type, a scale, a
    /// fixed value.
    fn refine(&self, declared: &Dimension, at: &str) -> Result<Dimension, SettingsError> {
        let name = &self.name;
        let (dl, du) = (declared.lower, declared.upper);
        let lower = self.lower.unwrap_or(dl);
        let upper = self.upper.unwrap_or(du);
        let widened = match (lower < dl, upper > du) {
            (true, _) => Some(format!("lower = {lower} (expected ≥ {dl})")),
            (false, true) => Some(format!("upper = {upper} (expected ≤ {du})")),
            (false, false) => None,
        };
        if let Some(key) = widened {
            return Err(SettingsError(format!(
                "{at}: input '{name}': {key}: [{lower}, {upper}] widens the evaluator's bounds \
                 [{dl}, {du}]; a problem file may only narrow them"
            )));
        }
        let kind = match (self.kind.is_some() || self.levels.is_some(), &declared.kind) {
            (false, k) => k.clone(),
            (true, declared_kind) => {
                let k = self.kind(at)?;
                let loosens = matches!(
                    (declared_kind, &k),
                    (Kind::Integer, Kind::Continuous)
                        | (Kind::Ordinal { .. }, Kind::Continuous | Kind::Integer)
                );
                if loosens {
                    return Err(SettingsError(format!(
                        "{at}: input '{name}': the evaluator declares it {}, a problem file \
                         cannot make it {}",
                        kind_name(declared_kind),
                        kind_name(&k)
                    )));
                }
                if let Kind::Ordinal { levels } = &k {
                    if let Some(v) = levels.iter().find(|v| **v < dl || **v > du) {
                        return Err(SettingsError(format!(
                            "{at}: input '{name}': level {v} is outside the evaluator's bounds \
                             [{dl}, {du}]"
                        )));
                    }
                    if let Kind::Ordinal { levels: dlev } = declared_kind {
                        if let Some(v) = levels.iter().find(|v| !dlev.contains(v)) {
                            return Err(SettingsError(format!(
                                "{at}: input '{name}': level {v} is not one of the evaluator's \
                                 levels {dlev:?}"
                            )));
                        }
                    }
                }
                k
            }
        };
        // An ordinal input's bounds are its extreme levels: narrowing them keeps the levels
        // inside (ignoring them would search the evaluator's whole level set).
        let kind = match kind {
            Kind::Ordinal { levels } if self.lower.is_some() || self.upper.is_some() => {
                let kept: Vec<f64> = levels
                    .iter()
                    .copied()
                    .filter(|v| (lower..=upper).contains(v))
                    .collect();
                if kept.is_empty() {
                    return Err(SettingsError(format!(
                        "{at}: input '{name}': lower = {lower}, upper = {upper}: none of its \
                         levels {levels:?} lies inside"
                    )));
                }
                Kind::Ordinal { levels: kept }
            }
            k => k,
        };
        Ok(Dimension {
            name: name.clone(),
            lower,
            upper,
            kind,
            scale: match self.scale {
                Some(_) => self.scale(),
                None => declared.scale,
            },
            fixed: self.fixed.or(declared.fixed),
        })
    }
}

fn kind_name(k: &Kind) -> &'static str {
    match k {
        Kind::Continuous => "continuous",
        Kind::Integer => "integer",
        Kind::Ordinal { .. } => "ordinal",
    }
}

/// An evaluator's declared input as a dimension: its box, and the typing it declares
/// (`type`, `scale`, `levels`, `fixed`) read as a user's entry is, so a declaration gets the
/// same checks and messages as a configuration file. An ordinal input's levels must lie in its
/// declared box (a host that ignores the typing searches that box).
pub fn declared(input: &Input, at: &str) -> Result<Dimension, SettingsError> {
    let entry = InputEntry {
        name: input.name.clone(),
        lower: Some(input.lower),
        upper: Some(input.upper),
        kind: input.kind,
        scale: input.scale,
        levels: input.levels.clone(),
        fixed: input.fixed,
    };
    if let Some(v) = input
        .levels
        .iter()
        .flatten()
        .find(|v| !(input.lower..=input.upper).contains(*v))
    {
        return Err(SettingsError(format!(
            "{at}: input '{}': level {v} is outside its bounds [{}, {}]",
            input.name, input.lower, input.upper
        )));
    }
    entry.dimension(at)
}

/// A dimension as the problem model's declaration of an input (the keys of an exec worker's
/// `initialize` inputs and of a plugin's `describe`): its box, and `type`, `scale`, `levels`,
/// `fixed` where they differ from a continuous, linear, free input. The inverse of
/// [`declared`], so a client that reads it (`serve`'s `initialize`) knows exactly the space
/// the engine searches.
pub fn as_input(d: &Dimension) -> Input {
    let (kind, levels) = match &d.kind {
        Kind::Continuous => (None, None),
        Kind::Integer => (Some(InputType::Integer), None),
        Kind::Ordinal { levels } => (Some(InputType::Ordinal), Some(levels.clone())),
    };
    Input {
        kind,
        scale: (d.scale == Scale::Log).then_some(ScaleName::Log),
        levels,
        fixed: d.fixed,
        ..Input::bounded(d.name.clone(), d.lower, d.upper)
    }
}

/// The space of a problem: the evaluator's declared inputs (if any) refined by the user's
/// entries, or the user's entries alone. `at` names where the entries come from, for messages
/// (`problem.toml: [[problem.inputs]]`).
pub fn space(
    declared_inputs: &[Input],
    user: &[InputEntry],
    at: &str,
) -> Result<Space, SettingsError> {
    let dims: Vec<Dimension> = if declared_inputs.is_empty() {
        if user.is_empty() {
            return Err(SettingsError(format!(
                "{at}: no inputs: give [[problem.inputs]] entries (name, lower, upper)"
            )));
        }
        user.iter()
            .enumerate()
            .map(|(i, e)| e.dimension(&format!("{at} #{}", i + 1)))
            .collect::<Result<_, _>>()?
    } else {
        let from = "the evaluator's declared inputs";
        let mut dims: Vec<Dimension> = declared_inputs
            .iter()
            .map(|i| declared(i, from))
            .collect::<Result<_, _>>()?;
        // Checked on their own first, so a bad declaration is blamed on the evaluator.
        if declared_inputs.iter().any(Input::is_typed) {
            Space::new(dims.clone()).map_err(|e| SettingsError(format!("{from}: {e}")))?;
        }
        for (i, e) in user.iter().enumerate() {
            let here = format!("{at} #{}", i + 1);
            let Some(k) = dims.iter().position(|d| d.name == e.name) else {
                let names: Vec<&str> = declared_inputs.iter().map(|d| d.name.as_str()).collect();
                return Err(SettingsError(format!(
                    "{here}: '{}' is not an input of the evaluator (its inputs: {})",
                    e.name,
                    names.join(", ")
                )));
            };
            dims[k] = e.refine(&dims[k], &here)?;
        }
        dims
    };
    Space::new(dims).map_err(|e| SettingsError(format!("{at}: {e}")))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input(name: &str, lower: f64, upper: f64) -> Input {
        Input::bounded(name, lower, upper)
    }

    fn declared3() -> Vec<Input> {
        vec![
            input("Kp", 0.0, 5.0),
            input("lambda", 0.0, 2.0),
            input("n", 1.0, 10.0),
        ]
    }

    #[test]
    fn user_entries_narrow_fix_and_type_declared_inputs() {
        let user = vec![
            InputEntry {
                lower: Some(1.0),
                ..InputEntry::bounded("Kp", 1.0, 4.0)
            },
            InputEntry {
                name: "lambda".into(),
                fixed: Some(1.0),
                ..InputEntry::default()
            },
            InputEntry {
                name: "n".into(),
                kind: Some(InputType::Integer),
                scale: Some(ScaleName::Log),
                ..InputEntry::default()
            },
        ];
        let s = space(&declared3(), &user, "p.toml").unwrap();
        assert_eq!(s.dim(), 2);
        assert_eq!((s.dims()[0].lower, s.dims()[0].upper), (1.0, 4.0));
        assert_eq!(s.dims()[1].fixed, Some(1.0));
        assert_eq!(
            (&s.dims()[2].kind, s.dims()[2].scale),
            (&Kind::Integer, Scale::Log)
        );
        assert_eq!(s.from_unit(&[0.0, 1.0]), vec![1.0, 1.0, 10.0]);
    }

    #[test]
    fn widening_unknown_names_and_categoricals_are_refused_by_name() {
        let err = |e: InputEntry| {
            space(&declared3(), &[e], "p.toml [[problem.inputs]]")
                .unwrap_err()
                .to_string()
        };
        let m = err(InputEntry::bounded("Kp", -1.0, 5.0));
        assert!(
            m.contains("'Kp'") && m.contains("widens") && m.contains("[0, 5]"),
            "{m}"
        );
        let m = err(InputEntry::bounded("Kq", 0.0, 1.0));
        assert!(m.contains("'Kq'") && m.contains("Kp, lambda, n"), "{m}");
        let m = err(InputEntry {
            name: "n".into(),
            kind: Some(InputType::Categorical),
            ..InputEntry::default()
        });
        assert!(
            m.contains("'n'") && m.contains("categorical") && m.contains("ordinal"),
            "{m}"
        );
        let m = err(InputEntry {
            name: "n".into(),
            fixed: Some(11.0),
            ..InputEntry::default()
        });
        assert!(m.contains("'n'") && m.contains("fixed = 11"), "{m}");
        let m = err(InputEntry {
            name: "lambda".into(),
            levels: Some(vec![0.5, 2.5]),
            ..InputEntry::default()
        });
        assert!(m.contains("level 2.5") && m.contains("[0, 2]"), "{m}");
    }

    #[test]
    fn declared_typing_gets_the_checks_and_messages_of_a_config_entry() {
        let typed = |f: &dyn Fn(&mut Input)| {
            let mut i = input("n", 1.0, 10.0);
            f(&mut i);
            space(&[i, input("a", 0.0, 1.0)], &[], "p.toml")
        };
        let s = typed(&|i| {
            i.kind = Some(InputType::Integer);
            i.scale = Some(ScaleName::Log);
        })
        .unwrap();
        assert_eq!(
            (&s.dims()[0].kind, s.dims()[0].scale),
            (&Kind::Integer, Scale::Log)
        );
        let s = typed(&|i| i.levels = Some(vec![1.0, 2.0, 5.0])).unwrap();
        assert_eq!(
            s.dims()[0].kind,
            Kind::Ordinal {
                levels: vec![1.0, 2.0, 5.0]
            }
        );
        assert_eq!(typed(&|i| i.fixed = Some(3.0)).unwrap().dim(), 1);
        // The configuration's own messages (the same checks), blamed on the evaluator.
        let err = |f: &dyn Fn(&mut Input)| typed(f).unwrap_err().to_string();
        for (m, needle) in [
            (
                err(&|i| {
                    i.kind = Some(InputType::Integer);
                    i.lower = 0.5;
                }),
                "whole-number bounds",
            ),
            (
                err(&|i| {
                    i.scale = Some(ScaleName::Log);
                    i.lower = 0.0;
                }),
                "needs a range above 0",
            ),
            (err(&|i| i.fixed = Some(11.0)), "fixed = 11"),
            (
                err(&|i| i.levels = Some(vec![2.0, 1.0])),
                "increasing order",
            ),
            (
                err(&|i| i.levels = Some(vec![1.0, 12.0])),
                "level 12 is outside its bounds [1, 10]",
            ),
            (
                err(&|i| i.kind = Some(InputType::Categorical)),
                "categorical",
            ),
        ] {
            assert!(
                m.contains("the evaluator's declared inputs") && m.contains("'n'"),
                "{m}"
            );
            assert!(m.contains(needle), "{needle}: {m}");
        }
        // A user's entry cannot loosen a declared integer.
        let declared = Input {
            kind: Some(InputType::Integer),
            ..input("n", 1.0, 10.0)
        };
        let m = space(
            &[declared],
            &[InputEntry {
                name: "n".into(),
                kind: Some(InputType::Continuous),
                ..InputEntry::default()
            }],
            "p.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(m.contains("declares it integer"), "{m}");
    }

    #[test]
    fn narrowing_names_the_key_and_keeps_discrete_inputs_valid() {
        let declared = vec![
            Input {
                kind: Some(InputType::Integer),
                ..input("order", 1.0, 8.0)
            },
            Input {
                levels: Some(vec![1.0, 2.0, 4.0, 8.0]),
                ..input("size", 1.0, 8.0)
            },
            input("x", -2.0, 2.0),
        ];
        let run = |e: InputEntry| space(&declared, &[e], "p.toml");
        // Narrowing an ordinal's bounds keeps the levels inside them.
        let s = run(InputEntry::bounded("size", 2.0, 5.0)).unwrap();
        assert_eq!(
            s.dims()[1].kind,
            Kind::Ordinal {
                levels: vec![2.0, 4.0]
            }
        );
        assert_eq!((s.dims()[1].lower, s.dims()[1].upper), (2.0, 4.0));
        let m = run(InputEntry::bounded("size", 5.0, 7.0))
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("'size'") && m.contains("none of its levels"),
            "{m}"
        );
        // A narrowed integer input keeps whole-number bounds.
        let m = run(InputEntry::bounded("order", 2.5, 8.0))
            .unwrap_err()
            .to_string();
        assert!(
            m.contains("'order'") && m.contains("whole-number bounds") && m.contains("2.5"),
            "{m}"
        );
        // Widening names the key, expected against found.
        let m = run(InputEntry {
            name: "x".into(),
            upper: Some(3.0),
            ..InputEntry::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            m.contains("'x'") && m.contains("upper = 3 (expected ≤ 2)") && m.contains("widens"),
            "{m}"
        );
        let m = run(InputEntry::bounded("order", 0.0, 8.0))
            .unwrap_err()
            .to_string();
        assert!(m.contains("lower = 0 (expected ≥ 1)"), "{m}");
    }

    #[test]
    fn a_space_reads_back_as_the_declaration_it_came_from() {
        let inputs = vec![
            Input {
                kind: Some(InputType::Integer),
                scale: Some(ScaleName::Log),
                ..input("n", 1.0, 64.0)
            },
            Input {
                kind: Some(InputType::Ordinal),
                levels: Some(vec![0.5, 1.0, 3.0]),
                ..input("k", 0.5, 3.0)
            },
            Input {
                fixed: Some(0.25),
                ..input("w", 0.0, 1.0)
            },
            input("a", -1.0, 1.0),
        ];
        let s = space(&inputs, &[], "p").unwrap();
        let back: Vec<Input> = s.dims().iter().map(as_input).collect();
        assert_eq!(back, inputs);
        // And the space it makes again is the same.
        assert_eq!(space(&back, &[], "p").unwrap(), s);
    }

    #[test]
    fn entries_alone_define_the_problem() {
        let user = vec![
            InputEntry::bounded("a", 0.0, 1.0),
            InputEntry {
                name: "k".into(),
                levels: Some(vec![1.0, 2.0, 4.0]),
                ..InputEntry::default()
            },
        ];
        let s = space(&[], &user, "space.toml").unwrap();
        assert_eq!(s.n_inputs(), 2);
        assert_eq!(s.dims()[1].upper, 4.0);
        let m = space(
            &[],
            &[InputEntry {
                name: "b".into(),
                ..InputEntry::default()
            }],
            "space.toml",
        )
        .unwrap_err()
        .to_string();
        assert!(m.contains("'b'") && m.contains("lower and upper"), "{m}");
    }
}
