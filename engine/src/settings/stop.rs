//! The stopping rules as the user gives them (`--target`, `--max-wall-time`, `--stall`,
//! `--max-failures`, or `[run]` keys), checked and turned into the optimizer's [`StopRules`].
//! They never change which points are proposed, so a resumed run may be given new ones.

use super::file::{RunTable, StallTable};
use super::SettingsError;
use crate::optimizer::{Stall, StopRules};
use serde_json::{json, Map, Value};

/// What the user gave (`None`: not given).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StopOverrides {
    pub target: Option<f64>,
    pub max_wall_time: Option<f64>,
    pub stall: Option<Stall>,
    pub max_failures: Option<usize>,
}

impl StopOverrides {
    /// The rules a configuration file's `[run]` table gives.
    pub fn from_run_table(run: &RunTable) -> Self {
        StopOverrides {
            target: run.target,
            max_wall_time: run.max_wall_time,
            stall: run.stall.as_ref().map(|s: &StallTable| Stall {
                evaluations: s.evaluations,
                rel_tol: s.rel_tol,
            }),
            max_failures: run.max_failures,
        }
    }

    /// `self` where given, else `other`.
    pub fn or(self, other: StopOverrides) -> StopOverrides {
        StopOverrides {
            target: self.target.or(other.target),
            max_wall_time: self.max_wall_time.or(other.max_wall_time),
            stall: self.stall.or(other.stall),
            max_failures: self.max_failures.or(other.max_failures),
        }
    }

    /// Whether any rule is given.
    pub fn is_empty(&self) -> bool {
        *self == StopOverrides::default()
    }

    /// The checked rules.
    pub fn resolve(&self) -> Result<StopRules, SettingsError> {
        let bad = |what: &str, v: String| {
            Err(SettingsError(format!(
                "{what}: expected {}, found {v}",
                match what {
                    "--target / [run] target" => "a finite number",
                    "--max-wall-time / [run] max_wall_time" => "a number of seconds > 0",
                    "--max-failures / [run] max_failures" => "a whole number ≥ 1",
                    _ => "evaluations ≥ 1 and rel_tol ≥ 0 (e.g. --stall 20,1e-3)",
                }
            )))
        };
        if let Some(t) = self.target.filter(|t| !t.is_finite()) {
            return bad("--target / [run] target", t.to_string());
        }
        if let Some(t) = self.max_wall_time.filter(|t| !(t.is_finite() && *t > 0.0)) {
            return bad("--max-wall-time / [run] max_wall_time", t.to_string());
        }
        if let Some(m) = self.max_failures.filter(|m| *m == 0) {
            return bad("--max-failures / [run] max_failures", m.to_string());
        }
        if let Some(s) = self
            .stall
            .filter(|s| s.evaluations == 0 || !(s.rel_tol.is_finite() && s.rel_tol >= 0.0))
        {
            return bad(
                "--stall / [run] stall",
                format!(
                    "{{ evaluations = {}, rel_tol = {} }}",
                    s.evaluations, s.rel_tol
                ),
            );
        }
        Ok(StopRules {
            target: self.target,
            max_wall_time: self.max_wall_time,
            stall: self.stall,
            max_failures: self.max_failures,
        })
    }
}

/// The rules as `[run]` keys of `config.toml`.
pub fn run_keys(rules: &StopRules) -> Map<String, Value> {
    let mut m = Map::new();
    if let Some(t) = rules.target {
        m.insert("target".into(), json!(t));
    }
    if let Some(t) = rules.max_wall_time {
        m.insert("max_wall_time".into(), json!(t));
    }
    if let Some(s) = rules.stall {
        m.insert(
            "stall".into(),
            json!({"evaluations": s.evaluations, "rel_tol": s.rel_tol}),
        );
    }
    if let Some(f) = rules.max_failures {
        m.insert("max_failures".into(), json!(f));
    }
    m
}

/// Parses `--stall N,TOL` (N evaluations, relative tolerance TOL).
pub fn parse_stall(text: &str) -> Result<Stall, String> {
    let (n, tol) = text
        .split_once(',')
        .ok_or_else(|| format!("'{text}': expected EVALUATIONS,REL_TOL, e.g. 20,1e-3"))?;
    let evaluations = n
        .trim()
        .parse::<usize>()
        .map_err(|_| format!("'{n}': the evaluations must be a whole number"))?;
    let rel_tol = tol
        .trim()
        .parse::<f64>()
        .map_err(|_| format!("'{tol}': the tolerance must be a number"))?;
    Ok(Stall {
        evaluations,
        rel_tol,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rules_are_checked_and_name_the_flag_and_key() {
        let ok = StopOverrides {
            target: Some(0.4),
            stall: Some(Stall {
                evaluations: 20,
                rel_tol: 1e-3,
            }),
            ..StopOverrides::default()
        };
        assert_eq!(ok.resolve().unwrap().target, Some(0.4));
        let e = StopOverrides {
            max_wall_time: Some(-1.0),
            ..StopOverrides::default()
        }
        .resolve()
        .unwrap_err()
        .to_string();
        assert!(
            e.contains("--max-wall-time") && e.contains("[run] max_wall_time") && e.contains("-1"),
            "{e}"
        );
        let e = StopOverrides {
            stall: Some(Stall {
                evaluations: 0,
                rel_tol: 0.1,
            }),
            ..StopOverrides::default()
        }
        .resolve()
        .unwrap_err()
        .to_string();
        assert!(e.contains("--stall"), "{e}");
        assert_eq!(parse_stall("20, 1e-3").unwrap().evaluations, 20);
        assert!(parse_stall("20").is_err());
    }
}
