//! Output roles (docs/design.md, "Problem model"): which of a problem's named outputs are the
//! objectives and which are constraints with bounds.
//!
//! An evaluator may declare them (the plugin `describe` JSON, an exec worker's `initialize`
//! problem), a user may declare them (`[[problem.constraints]]` and `objectives = [...]` in a
//! configuration file), and [`OutputRoles::resolve`] checks them against the declared outputs
//! into indices the optimizer uses. One objective (the first output) and no constraints is
//! the default and today's behaviour; more than one objective is refused until the
//! multi-objective strategies give it a meaning.

use serde::{Deserialize, Serialize};

/// One constraint as written: `{output = "g1", upper = 0}`. A result is feasible for it when
/// `lower <= value <= upper` (a missing bound is no bound).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    pub output: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lower: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub upper: Option<f64>,
}

/// The keys a constraint entry may have (for "did you mean" messages).
pub const CONSTRAINT_KEYS: &[&str] = &["output", "lower", "upper"];

/// A checked constraint: the output's position among the problem's outputs and its bounds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Constraint {
    pub output: String,
    /// Index into the problem's outputs (and into a trial's output values).
    pub index: usize,
    pub lower: Option<f64>,
    pub upper: Option<f64>,
}

impl Constraint {
    /// How far `value` lies outside the bounds (0 inside them; +inf for a non-finite value).
    pub fn violation(&self, value: f64) -> f64 {
        if !value.is_finite() {
            return f64::INFINITY;
        }
        let below = self.lower.map_or(0.0, |l| (l - value).max(0.0));
        let above = self.upper.map_or(0.0, |u| (value - u).max(0.0));
        below + above
    }

    /// The bounds as people write them: `g1 <= 0`, `0 <= g1 <= 1`.
    pub fn describe(&self) -> String {
        match (self.lower, self.upper) {
            (Some(l), Some(u)) => format!("{l} <= {} <= {u}", self.output),
            (Some(l), None) => format!("{} >= {l}", self.output),
            (None, Some(u)) => format!("{} <= {u}", self.output),
            (None, None) => format!("{} (unbounded)", self.output),
        }
    }
}

/// The roles of a problem's outputs, checked against its output names.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OutputRoles {
    /// The problem's outputs in declared order (empty when nothing is known but the
    /// objective, e.g. a `serve` session without declared outputs).
    pub outputs: Vec<String>,
    /// Indices of the objectives into `outputs` (`[0]`: the first output, the default).
    pub objectives: Vec<usize>,
    pub constraints: Vec<Constraint>,
}

impl Default for OutputRoles {
    /// One objective, the first output; no constraints.
    fn default() -> Self {
        OutputRoles {
            outputs: Vec::new(),
            objectives: vec![0],
            constraints: Vec::new(),
        }
    }
}

/// The most objectives a run may have: the engine's exact hypervolume and ParEGO's weight
/// lattices are sized for two and three (Knowles 2006 tested 2–3; docs/design.md, "Several
/// objectives").
pub const MAX_OBJECTIVES: usize = 3;

impl OutputRoles {
    /// Checks `objectives` (empty: the first output) and `constraints` against `outputs`.
    /// `at` names where they come from (`config.toml: [problem]`, `the worker's problem`), and
    /// every message names the output and the key.
    pub fn resolve(
        outputs: &[String],
        objectives: &[String],
        constraints: &[ConstraintSpec],
        at: &str,
    ) -> Result<OutputRoles, String> {
        let known = || {
            if outputs.is_empty() {
                "it declares none; give the outputs (outputs = [...])".to_string()
            } else {
                format!("its outputs: {}", outputs.join(", "))
            }
        };
        let position = |name: &str, key: &str| {
            outputs.iter().position(|o| o == name).ok_or_else(|| {
                format!(
                    "{at}: {key}: '{name}' is not an output of the evaluator ({})",
                    known()
                )
            })
        };
        let mut obj = Vec::with_capacity(objectives.len().max(1));
        for (k, name) in objectives.iter().enumerate() {
            if objectives[..k].contains(name) {
                return Err(format!(
                    "{at}: objectives: '{name}' is named twice; list each objective once"
                ));
            }
            obj.push(position(name, "objectives")?);
        }
        if obj.is_empty() {
            obj.push(0);
        }
        if obj.len() > MAX_OBJECTIVES {
            return Err(format!(
                "{at}: objectives: {} objectives ({}) given; krigopt optimizes one to \
                 {MAX_OBJECTIVES} objectives at a time (drop some, or combine them into one)",
                objectives.len(),
                objectives.join(", ")
            ));
        }
        let mut cons: Vec<Constraint> = Vec::with_capacity(constraints.len());
        for (k, c) in constraints.iter().enumerate() {
            let key = format!("constraints #{} (output '{}')", k + 1, c.output);
            let index = position(&c.output, &format!("constraints #{}: output", k + 1))?;
            if cons.iter().any(|d| d.index == index) {
                return Err(format!(
                    "{at}: {key}: the output already has a constraint; give one entry with \
                     both lower and upper"
                ));
            }
            if obj.contains(&index) {
                return Err(format!(
                    "{at}: {key}: '{}' is an objective and cannot also be a constraint",
                    c.output
                ));
            }
            for (name, b) in [("lower", c.lower), ("upper", c.upper)] {
                if b.is_some_and(|b| !b.is_finite()) {
                    return Err(format!(
                        "{at}: {key}: {name}: expected a finite number, found {}",
                        b.unwrap_or(f64::NAN)
                    ));
                }
            }
            match (c.lower, c.upper) {
                (None, None) => {
                    return Err(format!(
                        "{at}: {key}: give lower and/or upper (a constraint without bounds \
                         constrains nothing)"
                    ))
                }
                (Some(l), Some(u)) if u < l => {
                    return Err(format!(
                        "{at}: {key}: upper = {u} is below lower = {l}; nothing is feasible"
                    ))
                }
                _ => {}
            }
            cons.push(Constraint {
                output: c.output.clone(),
                index,
                lower: c.lower,
                upper: c.upper,
            });
        }
        Ok(OutputRoles {
            outputs: outputs.to_vec(),
            objectives: obj,
            constraints: cons,
        })
    }

    /// Whether any constraint is declared.
    pub fn constrained(&self) -> bool {
        !self.constraints.is_empty()
    }

    /// The (single) objective's index into the outputs.
    pub fn objective(&self) -> usize {
        self.objectives.first().copied().unwrap_or(0)
    }

    /// The name of output `index` (`output #k` when the outputs are not named).
    pub fn name(&self, index: usize) -> String {
        self.outputs
            .get(index)
            .cloned()
            .unwrap_or_else(|| format!("output #{index}"))
    }

    /// Why a result with these output values (declared order) cannot be told as a success:
    /// a missing or non-finite objective or constraint output, named. `None` when it can.
    pub fn missing(&self, values: &[f64]) -> Option<String> {
        for &k in &self.objectives {
            match values.get(k) {
                Some(v) if v.is_finite() => {}
                Some(v) if k == 0 && self.objectives.len() == 1 => {
                    // Today's message for the default objective.
                    return Some(format!("non-finite objective ({v})"));
                }
                _ => {
                    return Some(format!(
                        "the result has no finite value for the objective output '{}'",
                        self.name(k)
                    ))
                }
            }
        }
        for c in &self.constraints {
            if !values.get(c.index).is_some_and(|v| v.is_finite()) {
                return Some(format!(
                    "the result has no finite value for the constraint output '{}' ({})",
                    c.output,
                    c.describe()
                ));
            }
        }
        None
    }

    /// The summed violation of every constraint by these output values (0: feasible).
    pub fn violation(&self, values: &[f64]) -> f64 {
        self.constraints
            .iter()
            .map(|c| c.violation(values.get(c.index).copied().unwrap_or(f64::NAN)))
            .sum()
    }
}

/// `objectives` and `constraints` of a declaration (the plugin description JSON, an exec
/// worker's problem), both optional: `"objectives":["ise"]`,
/// `"constraints":[{"output":"g1","upper":0}]`. Checked against the outputs by
/// [`OutputRoles::resolve`] afterwards.
pub fn parse_declared(
    doc: &serde_json::Map<String, serde_json::Value>,
) -> Result<(Vec<String>, Vec<ConstraintSpec>), String> {
    use serde_json::Value;
    let objectives = match doc.get("objectives") {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => serde_json::from_value::<Vec<String>>(v.clone()).map_err(|e| {
            format!("`objectives`: expected an array of output names ({e}), found {v}")
        })?,
    };
    let constraints = match doc.get("constraints") {
        None | Some(Value::Null) => Vec::new(),
        Some(Value::Array(items)) => items
            .iter()
            .enumerate()
            .map(|(i, c)| {
                serde_json::from_value::<ConstraintSpec>(c.clone()).map_err(|e| {
                    format!(
                        "constraints[{i}]: {e} (expected {{\"output\":NAME, \"lower\":.., \
                         \"upper\":..}})"
                    )
                })
            })
            .collect::<Result<_, _>>()?,
        Some(v) => return Err(format!("`constraints`: expected an array, found {v}")),
    };
    Ok((objectives, constraints))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(v: &[&str]) -> Vec<String> {
        v.iter().map(|s| s.to_string()).collect()
    }

    fn upper(output: &str, u: f64) -> ConstraintSpec {
        ConstraintSpec {
            output: output.into(),
            upper: Some(u),
            ..ConstraintSpec::default()
        }
    }

    #[test]
    fn defaults_and_indices() {
        let outs = names(&["J", "ise", "g1"]);
        let r = OutputRoles::resolve(&outs, &[], &[upper("g1", 0.0)], "p.toml").unwrap();
        assert_eq!(r.objectives, vec![0]);
        assert_eq!(r.constraints[0].index, 2);
        let r = OutputRoles::resolve(&outs, &names(&["ise"]), &[], "p.toml").unwrap();
        assert_eq!(r.objective(), 1);
        assert!(!r.constrained());
    }

    #[test]
    fn bad_input_is_named() {
        let outs = names(&["J", "ise", "isu"]);
        let err = |o: &[&str], c: &[ConstraintSpec]| {
            OutputRoles::resolve(&outs, &names(o), c, "p.toml [problem]").unwrap_err()
        };
        let m = err(&[], &[upper("g9", 0.0)]);
        assert!(
            m.contains("'g9'") && m.contains("output") && m.contains("J, ise, isu"),
            "{m}"
        );
        let m = err(
            &[],
            &[ConstraintSpec {
                output: "ise".into(),
                lower: Some(2.0),
                upper: Some(1.0),
            }],
        );
        assert!(
            m.contains("'ise'") && m.contains("upper = 1") && m.contains("lower = 2"),
            "{m}"
        );
        let m = err(&["ise", "ise"], &[]);
        assert!(m.contains("'ise'") && m.contains("objectives"), "{m}");
        let m = err(&["ise"], &[upper("ise", 1.0)]);
        assert!(
            m.contains("'ise'") && m.contains("objective") && m.contains("constraint"),
            "{m}"
        );
        // Two or three objectives are a multi-objective run; four are refused.
        let r = OutputRoles::resolve(&outs, &names(&["isu", "ise"]), &[], "t").unwrap();
        assert_eq!(r.objectives, vec![2, 1]);
        let four = names(&["a", "b", "c", "d"]);
        let m = OutputRoles::resolve(&four, &four, &[], "p.toml [problem]").unwrap_err();
        assert!(
            m.contains("4 objectives (a, b, c, d)") && m.contains("one to 3"),
            "{m}"
        );
        let m = err(
            &[],
            &[ConstraintSpec {
                output: "isu".into(),
                ..ConstraintSpec::default()
            }],
        );
        assert!(
            m.contains("'isu'") && m.contains("lower and/or upper"),
            "{m}"
        );
    }

    #[test]
    fn violation_and_missing_outputs() {
        let outs = names(&["y", "g1", "g2"]);
        let cons = [
            upper("g1", 0.0),
            ConstraintSpec {
                output: "g2".into(),
                lower: Some(-1.0),
                upper: Some(1.0),
            },
        ];
        let r = OutputRoles::resolve(&outs, &[], &cons, "t").unwrap();
        assert_eq!(r.violation(&[5.0, -0.5, 0.0]), 0.0);
        assert_eq!(r.violation(&[5.0, 0.25, -1.5]), 0.75);
        assert_eq!(r.missing(&[1.0, 0.0, 0.0]), None);
        let m = r.missing(&[1.0, f64::NAN, 0.0]).unwrap();
        assert!(m.contains("'g1'") && m.contains("g1 <= 0"), "{m}");
        let m = r.missing(&[1.0, 0.0]).unwrap();
        assert!(m.contains("'g2'"), "{m}");
        assert_eq!(
            r.missing(&[f64::INFINITY, 0.0, 0.0]).unwrap(),
            "non-finite objective (inf)"
        );
    }
}
