//! The configuration file of `run` and `serve` (TOML, or JSON when the file ends in `.json`):
//! `[problem]`, `[strategy]`, `[kriging]`, `[run]` and `[evaluator]` (passed to the evaluator
//! untouched); docs/cli.md "Configuration file". Unknown keys are errors naming the key and the
//! nearest known one; a value of the wrong type names its table, key and (TOML) line. Names
//! (strategies, correlations, ...) are parsed into their enums here, so the rest of the
//! library never sees a string where a choice is meant.

use super::names::{self, opt_named, opt_named_list};
use super::SettingsError;
use crate::design::Design;
use crate::kriging::{Correlation, Optimizer, Regression};
use crate::optimizer::Direction;
use crate::strategy::surrogate::YTransform;
use krigopt_evaluators::protocol::plain_serde_message;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::Path;

pub use super::problem::InputEntry;
use super::problem::INPUT_KEYS;
use krigopt_evaluators::roles::{ConstraintSpec, CONSTRAINT_KEYS};

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ProblemTable {
    #[serde(default)]
    pub inputs: Vec<InputEntry>,
    #[serde(default)]
    pub outputs: Vec<String>,
    /// `"minimize"` (the default) or `"maximize"`: which way the objective is better.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub direction: Option<Direction>,
    /// `objectives = ["ise"]`: the objective by output name (absent: the evaluator's, else its
    /// first output); settings::outputs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objectives: Option<Vec<String>>,
    /// `[[problem.constraints]]` entries (`output`, `lower` and/or `upper`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub constraints: Vec<ConstraintSpec>,
    /// `reference = [18, 6]`: the hypervolume's reference point of a run with several
    /// objectives, one value per objective in its own units (absent: derived from the front).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<Vec<f64>>,
}

#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct StrategyTable {
    #[serde(default, deserialize_with = "opt_named")]
    pub name: Option<names::StrategyKind>,
    #[serde(default, deserialize_with = "opt_named")]
    pub preset: Option<names::Preset>,
    pub initial: Option<usize>,
    pub budget: Option<usize>,
    #[serde(default, deserialize_with = "opt_named")]
    pub design: Option<Design>,
    pub seed: Option<u64>,
}

#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct KrigingTable {
    #[serde(default, deserialize_with = "opt_named")]
    pub correlation: Option<Correlation>,
    #[serde(default, deserialize_with = "opt_named")]
    pub regression: Option<Regression>,
    #[serde(default, deserialize_with = "opt_named")]
    pub y_transform: Option<YTransform>,
    pub theta_refit_growth: Option<f64>,
    #[serde(default, deserialize_with = "opt_named_list")]
    pub alternative_correlations: Option<Vec<Correlation>>,
    /// The strategies' theta search (`boxmin`, `bfgs`); unset: the preset's.
    #[serde(default, deserialize_with = "opt_named")]
    pub optimizer: Option<Optimizer>,
    /// The strategies' noise model (`dace`, a number, `fit`, `replicates`); unset: the
    /// preset's.
    #[serde(default, deserialize_with = "super::nugget::opt_nugget")]
    pub nugget: Option<super::nugget::NuggetMode>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunTable {
    pub plugin: Option<String>,
    pub exec: Option<String>,
    pub exec_oneshot: Option<String>,
    pub builtin: Option<String>,
    pub repeats: Option<usize>,
    pub workers: Option<usize>,
    pub eval_timeout: Option<f64>,
    pub batch: Option<usize>,
    pub out: Option<String>,
    pub isolate: Option<bool>,
    pub warm_start: Option<String>,
    /// `async = true`: dispatch as results arrive (docs/cli.md, "Determinism").
    #[serde(rename = "async")]
    pub async_dispatch: Option<bool>,
    pub max_consecutive_failures: Option<usize>,
    /// At the end, evaluate the recommended trial with this many fresh seeds.
    pub reevaluate_best: Option<usize>,
    /// The folder the run was started from: external commands run there, so a resume works
    /// from anywhere.
    pub cwd: Option<String>,
    /// Stopping rules (docs/cli.md, "Stopping rules").
    pub target: Option<f64>,
    pub max_wall_time: Option<f64>,
    pub stall: Option<StallTable>,
    pub max_failures: Option<usize>,
}

/// `stall = { evaluations = 20, rel_tol = 1e-3 }`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StallTable {
    pub evaluations: usize,
    pub rel_tol: f64,
}

/// A parsed configuration file (every table optional).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FileConfig {
    pub problem: Option<ProblemTable>,
    pub strategy: StrategyTable,
    pub kriging: KrigingTable,
    pub run: RunTable,
    /// The `[evaluator]` table, as JSON.
    pub evaluator: serde_json::Map<String, Value>,
}

const TABLES: &[&str] = &["problem", "strategy", "kriging", "run", "evaluator"];
const PROBLEM_KEYS: &[&str] = &[
    "inputs",
    "outputs",
    "direction",
    "objectives",
    "constraints",
    "reference",
];
const STRATEGY_KEYS: &[&str] = &["name", "preset", "initial", "budget", "design", "seed"];
const KRIGING_KEYS: &[&str] = &[
    "correlation",
    "regression",
    "y_transform",
    "theta_refit_growth",
    "alternative_correlations",
    "optimizer",
    "nugget",
];
const RUN_KEYS: &[&str] = &[
    "plugin",
    "exec",
    "exec_oneshot",
    "builtin",
    "repeats",
    "workers",
    "eval_timeout",
    "batch",
    "out",
    "isolate",
    "warm_start",
    "async",
    "max_consecutive_failures",
    "reevaluate_best",
    "cwd",
    "target",
    "max_wall_time",
    "stall",
    "max_failures",
];

/// " (did you mean 'K'?" when `key` looks like a typo of a known key `K`, else "(".
fn did_you_mean(key: &str, known: &[&str]) -> String {
    match krigopt_evaluators::suggest::nearest(key, known) {
        Some(k) => format!(" (did you mean '{k}'? "),
        None => " (".to_string(),
    }
}

fn check_keys(
    path: &Path,
    where_: &str,
    table: &serde_json::Map<String, Value>,
    known: &[&str],
    source: Option<&str>,
) -> Result<(), SettingsError> {
    for key in table.keys() {
        if !known.contains(&key.as_str()) {
            let section = where_.trim_start_matches('[').trim_end_matches(']');
            let line = source
                .and_then(|text| toml_key_line(text, section, key))
                .map_or(String::new(), |l| format!(":{l}"));
            return Err(SettingsError(format!(
                "{}{line}: unknown key '{key}' in {where_}{}known keys: {})",
                path.display(),
                did_you_mean(key, known),
                known.join(", ")
            )));
        }
    }
    Ok(())
}

fn table<'a>(
    path: &Path,
    root: &'a serde_json::Map<String, Value>,
    name: &str,
) -> Result<Option<&'a serde_json::Map<String, Value>>, SettingsError> {
    match root.get(name) {
        None => Ok(None),
        Some(Value::Object(m)) => Ok(Some(m)),
        Some(other) => Err(SettingsError(format!(
            "{}: [{name}] must be a table, found {other}",
            path.display()
        ))),
    }
}

/// Deserialises one table. serde_json's error does not say which key failed, so on error the
/// keys are parsed one at a time (every field is optional) to name the culprit, with its line
/// when the TOML text is at hand.
fn typed<T: serde::de::DeserializeOwned + Default>(
    path: &Path,
    name: &str,
    t: Option<&serde_json::Map<String, Value>>,
    source: Option<&str>,
) -> Result<T, SettingsError> {
    let Some(m) = t else {
        return Ok(T::default());
    };
    serde_json::from_value(Value::Object(m.clone())).map_err(|e| {
        let culprit = m.iter().find_map(|(key, value)| {
            let one = Value::Object([(key.clone(), value.clone())].into_iter().collect());
            serde_json::from_value::<T>(one).err().map(|e| (key, e))
        });
        let plain = |e: &serde_json::Error| plain_serde_message(&e.to_string());
        SettingsError(match culprit {
            Some((key, e)) => {
                let line = source
                    .and_then(|text| toml_key_line(text, name, key))
                    .map_or(String::new(), |l| format!(":{l}"));
                format!("{}{line}: [{name}] {key}: {}", path.display(), plain(&e))
            }
            None => format!("{}: in [{name}]: {}", path.display(), plain(&e)),
        })
    })
}

/// The 1-based line of `key = …` inside `[table]` of a TOML text, if it is written that way.
fn toml_key_line(text: &str, table: &str, key: &str) -> Option<usize> {
    let mut current = "";
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if let Some(header) = line.strip_prefix('[') {
            current = header
                .trim_start_matches('[')
                .split(']')
                .next()
                .unwrap_or("")
                .trim();
        } else if current == table {
            let lhs = line.split('=').next().unwrap_or("").trim();
            if line.contains('=') && lhs.trim_matches('"') == key {
                return Some(i + 1);
            }
        }
    }
    None
}

impl FileConfig {
    /// Reads and checks a configuration file.
    pub fn read(path: &Path) -> Result<Self, SettingsError> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| SettingsError(format!("{}: {e}", path.display())))?;
        let root: Value = if path.extension().is_some_and(|e| e == "json") {
            serde_json::from_str(&text)
                .map_err(|e| SettingsError(format!("{}: {e}", path.display())))?
        } else {
            let t: toml::Table = toml::from_str(&text)
                .map_err(|e| SettingsError(format!("{}: {e}", path.display())))?;
            serde_json::to_value(t)
                .map_err(|e| SettingsError(format!("{}: {e}", path.display())))?
        };
        let toml_text = path
            .extension()
            .is_none_or(|e| e != "json")
            .then_some(&*text);
        Self::from_value_with_source(path, &root, toml_text)
    }

    pub fn from_value(path: &Path, root: &Value) -> Result<Self, SettingsError> {
        Self::from_value_with_source(path, root, None)
    }

    /// [`FileConfig::from_value`] with the TOML text it came from, for line numbers.
    fn from_value_with_source(
        path: &Path,
        root: &Value,
        source: Option<&str>,
    ) -> Result<Self, SettingsError> {
        let Value::Object(root) = root else {
            return Err(SettingsError(format!(
                "{}: the configuration must be a table of tables",
                path.display()
            )));
        };
        check_keys(path, "the top level", root, TABLES, None)?;
        let problem = table(path, root, "problem")?;
        if let Some(p) = problem {
            check_keys(path, "[problem]", p, PROBLEM_KEYS, source)?;
            if let Some(Value::Array(inputs)) = p.get("inputs") {
                for (i, input) in inputs.iter().enumerate() {
                    if let Value::Object(m) = input {
                        check_keys(
                            path,
                            &format!("[[problem.inputs]] #{}", i + 1),
                            m,
                            INPUT_KEYS,
                            None,
                        )?;
                    }
                    if let Err(e) = serde_json::from_value::<InputEntry>(input.clone()) {
                        return Err(SettingsError(format!(
                            "{}: [[problem.inputs]] #{}: {e}",
                            path.display(),
                            i + 1
                        )));
                    }
                }
            }
            if let Some(Value::Array(entries)) = p.get("constraints") {
                for (i, entry) in entries.iter().enumerate() {
                    let at = format!("[[problem.constraints]] #{}", i + 1);
                    if let Value::Object(m) = entry {
                        check_keys(path, &at, m, CONSTRAINT_KEYS, None)?;
                    }
                    if let Err(e) = serde_json::from_value::<ConstraintSpec>(entry.clone()) {
                        return Err(SettingsError(format!("{}: {at}: {e}", path.display())));
                    }
                }
            }
        }
        let strategy = table(path, root, "strategy")?;
        if let Some(t) = strategy {
            check_keys(path, "[strategy]", t, STRATEGY_KEYS, source)?;
        }
        let kriging = table(path, root, "kriging")?;
        if let Some(t) = kriging {
            check_keys(path, "[kriging]", t, KRIGING_KEYS, source)?;
        }
        let run = table(path, root, "run")?;
        if let Some(t) = run {
            check_keys(path, "[run]", t, RUN_KEYS, source)?;
        }
        Ok(FileConfig {
            problem: match problem {
                Some(_) => Some(typed(path, "problem", problem, source)?),
                None => None,
            },
            strategy: typed(path, "strategy", strategy, source)?,
            kriging: typed(path, "kriging", kriging, source)?,
            run: typed(path, "run", run, source)?,
            evaluator: table(path, root, "evaluator")?.cloned().unwrap_or_default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_keys_name_the_nearest_known_key() {
        let p = Path::new("cfg.toml");
        let v = serde_json::json!({"strategy": {"budgett": 3}});
        let e = FileConfig::from_value(p, &v).unwrap_err();
        let m = e.to_string();
        assert!(
            m.contains("cfg.toml") && m.contains("'budgett'") && m.contains("'budget'"),
            "{m}"
        );
        let v = serde_json::json!({"krigin": {}});
        assert!(FileConfig::from_value(p, &v)
            .unwrap_err()
            .to_string()
            .contains("'kriging'"));
        let v = serde_json::json!({"strategy": {"budget": "many"}});
        assert!(FileConfig::from_value(p, &v)
            .unwrap_err()
            .to_string()
            .contains("[strategy] budget: invalid type"));
    }

    #[test]
    fn a_value_of_the_wrong_type_names_its_key_and_line() {
        let dir = std::env::temp_dir().join(format!("krigopt-config-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.toml");
        let cases = [
            ("[strategy]\nseed = 3\nbudget = \"ten\"\n", ":3: [strategy] budget:"),
            ("[run]\n\n  workers = -1\n", ":3: [run] workers:"),
            ("[strategy]\nbudget = 5\n[kriging]\ntheta_refit_growth = \"x\"\n", ":4: [kriging] theta_refit_growth:"),
            ("[strategy]\nbudgt = 5\n", ":2: unknown key 'budgt'"),
            (
                "[[problem.inputs]]\nname = \"a\"\nlower = 0\nupper = 1\n[[problem.inputs]]\nname = \"b\"\nlower = \"x\"\nupper = 1\n",
                "[[problem.inputs]] #2: invalid type",
            ),
        ];
        for (text, expected) in cases {
            std::fs::write(&path, text).unwrap();
            let m = FileConfig::read(&path).unwrap_err().to_string();
            assert!(
                m.contains("bad.toml") && m.contains(expected),
                "{text:?}: {m}"
            );
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn tables_parse_and_evaluator_passes_through() {
        let p = Path::new("c.toml");
        let v = serde_json::json!({
            "problem": {"inputs": [{"name": "a", "lower": 0.0, "upper": 1.0}]},
            "strategy": {"budget": 40, "name": "ei"},
            "evaluator": {"anything": {"goes": [1, 2]}}
        });
        let c = FileConfig::from_value(p, &v).unwrap();
        assert_eq!(c.strategy.budget, Some(40));
        assert_eq!(c.problem.unwrap().inputs[0].name, "a");
        assert_eq!(c.evaluator["anything"]["goes"][1], 2);
    }

    #[test]
    fn constraints_and_objectives_parse_and_a_typo_is_named() {
        let dir = std::env::temp_dir().join(format!("krigopt-cstr-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("c.toml");
        std::fs::write(
            &path,
            "[problem]\noutputs = [\"f\", \"g1\", \"g2\"]\nobjectives = [\"f\"]\n\
             [[problem.constraints]]\noutput = \"g1\"\nupper = 0\n\
             [[problem.constraints]]\noutput = \"g2\"\nlower = -1\nupper = 1\n",
        )
        .unwrap();
        let p = FileConfig::read(&path).unwrap().problem.unwrap();
        assert_eq!(p.objectives, Some(vec!["f".to_string()]));
        assert_eq!(
            p.constraints[1],
            ConstraintSpec {
                output: "g2".into(),
                lower: Some(-1.0),
                upper: Some(1.0)
            }
        );
        std::fs::write(
            &path,
            "[[problem.constraints]]\noutput = \"g1\"\nuper = 0\n",
        )
        .unwrap();
        let m = FileConfig::read(&path).unwrap_err().to_string();
        assert!(
            m.contains("[[problem.constraints]] #1")
                && m.contains("'uper'")
                && m.contains("'upper'"),
            "{m}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
