//! Choosing and building the evaluator of `run`, `eval` and `serve`: `--plugin`, `--exec`,
//! `--exec-oneshot` or `--builtin`, configured by the `[evaluator]` table and `--set`.

use super::file::{FileConfig, ProblemTable};
use super::SettingsError;
use crate::space::Space;
use krigopt_evaluators::builtin::builtin;
use krigopt_evaluators::oneshot::{OneshotConfig, OneshotFactory};
use krigopt_evaluators::plugin;
use krigopt_evaluators::process::{ExecConfig, ExecFactory};
use krigopt_evaluators::{EvaluatorFactory, Input, Problem};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// The evaluator as the user chose it (flags; the configuration file's `[run]` keys fill in
/// what is not given).
#[derive(Debug, Clone, Default)]
pub struct EvaluatorOverrides {
    pub plugin: Option<String>,
    pub exec: Option<String>,
    pub exec_oneshot: Option<String>,
    pub builtin: Option<String>,
    /// The configuration file, if any.
    pub config: Option<PathBuf>,
    /// `--set key=value` overrides of the `[evaluator]` table.
    pub sets: Vec<String>,
    pub eval_timeout: Option<f64>,
    pub isolate: bool,
}

/// The evaluator a run uses, as recorded in `config.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EvaluatorChoice {
    Plugin(String),
    Exec(String),
    ExecOneshot(String),
    Builtin(String),
}

impl EvaluatorChoice {
    /// A short name for titles: the plugin's name, the built-in's, or the command.
    pub fn display_name(&self) -> String {
        match self {
            EvaluatorChoice::Plugin(p) => {
                let stem = Path::new(p)
                    .file_stem()
                    .and_then(|s| s.to_str())
                    .unwrap_or(p);
                let stem = stem.strip_prefix("lib").unwrap_or(stem);
                stem.strip_prefix("krigopt_").unwrap_or(stem).to_string()
            }
            EvaluatorChoice::Builtin(b) => b.clone(),
            EvaluatorChoice::Exec(c) | EvaluatorChoice::ExecOneshot(c) => {
                let c = c.trim();
                match c.chars().count() > 40 {
                    true => format!("{}…", c.chars().take(39).collect::<String>()),
                    false => c.to_string(),
                }
            }
        }
    }
}

impl EvaluatorOverrides {
    /// The file configuration (empty without `--config`).
    pub fn file(&self) -> Result<FileConfig, SettingsError> {
        match &self.config {
            Some(p) => FileConfig::read(p),
            None => Ok(FileConfig::default()),
        }
    }

    /// Whether the plugin runs in worker processes (`--isolate` or `[run] isolate = true`).
    pub fn isolate(&self, file: &FileConfig) -> bool {
        self.isolate || file.run.isolate.unwrap_or(false)
    }

    /// Flags over the file's `[run]` table; the microgrid plugin when nothing is chosen. A
    /// plugin given as a path is made absolute, so that `config.toml` reruns from anywhere.
    pub fn choice(&self, file: &FileConfig) -> Result<EvaluatorChoice, SettingsError> {
        if let Some(p) = &self.plugin {
            let spec = match plugin::is_path_spec(p) {
                true => plugin::resolve(p).map_or_else(|_| p.clone(), |a| a.display().to_string()),
                false => p.clone(),
            };
            return Ok(EvaluatorChoice::Plugin(spec));
        }
        if let Some(c) = &self.exec {
            return Ok(EvaluatorChoice::Exec(c.clone()));
        }
        if let Some(c) = &self.exec_oneshot {
            return Ok(EvaluatorChoice::ExecOneshot(c.clone()));
        }
        if let Some(b) = &self.builtin {
            return Ok(EvaluatorChoice::Builtin(b.clone()));
        }
        let r = &file.run;
        let given: Vec<EvaluatorChoice> = [
            r.plugin.clone().map(EvaluatorChoice::Plugin),
            r.exec.clone().map(EvaluatorChoice::Exec),
            r.exec_oneshot.clone().map(EvaluatorChoice::ExecOneshot),
            r.builtin.clone().map(EvaluatorChoice::Builtin),
        ]
        .into_iter()
        .flatten()
        .collect();
        match given.len() {
            0 => Ok(EvaluatorChoice::Plugin("microgrid".into())),
            1 => Ok(given[0].clone()),
            _ => Err(SettingsError(
                "[run] names more than one evaluator (plugin, exec, exec_oneshot, builtin): keep one"
                    .into(),
            )),
        }
    }

    /// The evaluator options: the file's `[evaluator]` table with `--set` applied.
    pub fn options(
        &self,
        file: &FileConfig,
    ) -> Result<serde_json::Map<String, Value>, SettingsError> {
        let mut t = file.evaluator.clone();
        apply_sets(&mut t, &self.sets)?;
        Ok(t)
    }

    pub fn timeout(&self, file: &FileConfig) -> Result<Option<Duration>, SettingsError> {
        match self.eval_timeout.or(file.run.eval_timeout) {
            None => Ok(None),
            Some(s) if s.is_finite() && s > 0.0 => Duration::try_from_secs_f64(s)
                .map(Some)
                .map_err(|_| SettingsError(format!("--eval-timeout {s}: too large"))),
            Some(s) => Err(SettingsError(format!(
                "--eval-timeout {s}: expected a positive number of seconds"
            ))),
        }
    }
}

/// The user's inputs as complete declarations, for an external evaluator that may not
/// declare its own (entries that only refine a declared input, without bounds, are left out:
/// the merge in [`space_of`] applies them).
fn user_inputs(problem: Option<&ProblemTable>) -> Option<Vec<Input>> {
    let p = problem?;
    let inputs: Vec<Input> = p
        .inputs
        .iter()
        .filter_map(|i| {
            let (lower, upper) = match (&i.levels, i.lower, i.upper) {
                (Some(l), _, _) => (*l.first()?, *l.last()?),
                (None, Some(l), Some(u)) => (l, u),
                _ => return None,
            };
            Some(Input {
                name: i.name.clone(),
                lower,
                upper,
                ..Default::default()
            })
        })
        .collect();
    (!inputs.is_empty() && inputs.len() == p.inputs.len()).then_some(inputs)
}

/// How the evaluator runs, beside what it is.
#[derive(Clone, Copy, Debug, Default)]
pub struct Hosting<'a> {
    /// Parallel instances wanted (exec starts that many processes).
    pub workers: usize,
    pub timeout: Option<Duration>,
    /// Receives external workers' stderr.
    pub log_dir: Option<&'a Path>,
    /// A plugin runs behind `krigopt worker` processes instead of in this one.
    pub isolate: bool,
    /// Working directory of external commands (default: this process's).
    pub working_dir: Option<&'a Path>,
}

/// Builds the evaluator factory.
pub fn build_factory(
    choice: &EvaluatorChoice,
    options: &serde_json::Map<String, Value>,
    problem: Option<&ProblemTable>,
    hosting: Hosting<'_>,
) -> Result<Box<dyn EvaluatorFactory>, SettingsError> {
    let usage = SettingsError;
    let Hosting {
        workers,
        timeout,
        log_dir,
        isolate,
        working_dir,
    } = hosting;
    if isolate && !matches!(choice, EvaluatorChoice::Plugin(_)) {
        return Err(usage(
            "--isolate applies to plugins: exec and one-shot evaluators already run in processes \
             of their own, built-ins cannot crash"
                .into(),
        ));
    }
    if let (EvaluatorChoice::Plugin(spec), true) = (choice, isolate) {
        let path = plugin::resolve(spec).map_err(|e| usage(e.to_string()))?;
        let exe = std::env::current_exe()
            .map_err(|e| usage(format!("cannot find krigopt's own executable: {e}")))?;
        let command = format!(
            "exec {} worker --plugin {}",
            shell_quote(&exe.display().to_string()),
            shell_quote(&path.display().to_string())
        );
        return build_factory(
            &EvaluatorChoice::Exec(command),
            options,
            problem,
            Hosting {
                isolate: false,
                ..hosting
            },
        );
    }
    match choice {
        EvaluatorChoice::Builtin(name) => {
            let mut dim = None;
            let mut noise_sd = 0.0;
            for (k, v) in options {
                match k.as_str() {
                    "noise_sd" => {
                        noise_sd = v
                            .as_f64()
                            .filter(|s| s.is_finite() && *s >= 0.0)
                            .ok_or_else(|| {
                                usage(format!(
                                    "builtin option noise_sd = {v}: expected a number ≥ 0"
                                ))
                            })?
                    }
                    "dim" => {
                        dim = Some(v.as_u64().filter(|d| *d >= 1).ok_or_else(|| {
                            usage(format!(
                                "builtin option dim = {v}: expected a whole number ≥ 1"
                            ))
                        })? as usize)
                    }
                    other => {
                        let hint =
                            krigopt_evaluators::suggest::nearest(other, &["dim", "noise_sd"])
                                .map_or(String::new(), |k| format!("did you mean '{k}'? "));
                        return Err(usage(format!(
                            "builtin {name}: unknown option '{other}' ({hint}known options: \
                             dim, noise_sd)"
                        )));
                    }
                }
            }
            let f = builtin(name, dim).map_err(|e| usage(format!("--builtin {name}: {e}")))?;
            Ok(Box::new(f.with_noise(noise_sd)))
        }
        EvaluatorChoice::Plugin(spec) => {
            if timeout.is_some() {
                return Err(usage(
                    "--eval-timeout cannot interrupt a plugin running in this process; add \
                     --isolate to run it in worker processes that can be stopped"
                        .into(),
                ));
            }
            let text = Value::Object(options.clone()).to_string();
            let f = plugin::factory(spec, &text).map_err(|e| usage(e.to_string()))?;
            Ok(Box::new(f))
        }
        EvaluatorChoice::Exec(cmd) => {
            let mut cfg = ExecConfig::new(cmd.clone());
            cfg.workers = workers.max(1);
            cfg.options = Value::Object(options.clone());
            cfg.inputs = user_inputs(problem);
            cfg.outputs = problem
                .filter(|p| !p.outputs.is_empty())
                .map(|p| p.outputs.clone());
            cfg.eval_timeout = timeout;
            if let Some(t) = timeout {
                cfg.init_timeout = cfg.init_timeout.max(t);
            }
            cfg.log_dir = log_dir.map(Path::to_path_buf);
            cfg.working_dir = working_dir.map(Path::to_path_buf);
            let f = ExecFactory::start(cfg).map_err(|e| usage(format!("--exec {cmd}: {e}")))?;
            Ok(Box::new(f))
        }
        EvaluatorChoice::ExecOneshot(cmd) => {
            let inputs = user_inputs(problem).ok_or_else(|| {
                usage(format!(
                    "--exec-oneshot {cmd}: a one-shot evaluator cannot declare its inputs; give them \
                     in the configuration file's [[problem.inputs]] (name, lower, upper)"
                ))
            })?;
            let mut cfg = OneshotConfig::new(cmd.clone(), inputs);
            cfg.outputs = problem
                .filter(|p| !p.outputs.is_empty())
                .map(|p| p.outputs.clone());
            cfg.options = Value::Object(options.clone());
            cfg.timeout = timeout;
            cfg.log_dir = log_dir.map(Path::to_path_buf);
            cfg.working_dir = working_dir.map(Path::to_path_buf);
            let f = OneshotFactory::new(cfg)
                .map_err(|e| usage(format!("--exec-oneshot {cmd}: {e}")))?;
            Ok(Box::new(f))
        }
    }
}

/// Applies `--set key=value` overrides to the evaluator table: the value is parsed as JSON,
/// else taken as a string (`--set controller=pid`, `--set T_fc=0.312`).
pub fn apply_sets(
    table: &mut serde_json::Map<String, Value>,
    sets: &[String],
) -> Result<(), SettingsError> {
    for s in sets {
        let Some((k, v)) = s.split_once('=') else {
            return Err(SettingsError(format!("--set '{s}': expected key=value")));
        };
        let k = k.trim();
        if k.is_empty() {
            return Err(SettingsError(format!("--set '{s}': empty key")));
        }
        let value = serde_json::from_str(v.trim()).unwrap_or_else(|_| Value::String(v.to_string()));
        if let Some(at) = null_at(&value, k) {
            return Err(SettingsError(format!(
                "--set '{s}': {at} is null, which config.toml cannot keep (TOML has no null); \
                 leave the key out or use false"
            )));
        }
        table.insert(k.to_string(), value);
    }
    Ok(())
}

/// The path of the first null in `v` (`regions.crash`, `list[2]`), `v` being at `path`. The
/// evaluator table is written to `config.toml` so a run can be resumed and rerun; a null would
/// make that write fail after the run folder exists, so it is refused where the user typed it.
fn null_at(v: &Value, path: &str) -> Option<String> {
    match v {
        Value::Null => Some(path.to_string()),
        Value::Array(a) => a
            .iter()
            .enumerate()
            .find_map(|(i, e)| null_at(e, &format!("{path}[{i}]"))),
        Value::Object(o) => o
            .iter()
            .find_map(|(k, e)| null_at(e, &format!("{path}.{k}"))),
        _ => None,
    }
}

/// `s` as one word for `sh`: single quotes, with each `'` written `'\''`.
fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// The optimizer's space for a problem: the evaluator's inputs refined by the user's
/// `[[problem.inputs]]` entries (narrower bounds, types, scales, fixed values). `source` is the
/// configuration file the entries come from, named in messages.
pub fn space_of(
    problem: &Problem,
    user: Option<&ProblemTable>,
    source: Option<&Path>,
) -> Result<Space, SettingsError> {
    let entries = user.map(|p| p.inputs.as_slice()).unwrap_or_default();
    let at = match source {
        Some(p) => format!("{}: [[problem.inputs]]", p.display()),
        None => "[[problem.inputs]]".to_string(),
    };
    super::problem::space(&problem.inputs, entries, &at)
}

/// How messages name the `[problem]` table of the configuration file `source`
/// (`run.toml: [problem]`), or `[problem]` alone when there is no file.
pub fn problem_at(source: Option<&Path>) -> String {
    match source {
        Some(p) => format!("{}: [problem]", p.display()),
        None => "[problem]".to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn set_values_are_json_else_strings() {
        let mut t = serde_json::Map::new();
        apply_sets(
            &mut t,
            &["controller=pid".into(), "T_fc=0.312".into(), "dim=3".into()],
        )
        .unwrap();
        assert_eq!(t["controller"], "pid");
        assert_eq!(t["T_fc"], 0.312);
        assert_eq!(t["dim"], 3);
        assert!(apply_sets(&mut t, &["nokey".into()]).is_err());
        let e = apply_sets(&mut t, &[r#"regions={"crash":null,"hang":[0,1]}"#.into()])
            .unwrap_err()
            .0;
        assert!(
            e.contains("regions.crash is null") && e.contains("TOML"),
            "{e}"
        );
        let e = apply_sets(&mut t, &["v=[0,null]".into()]).unwrap_err().0;
        assert!(e.contains("v[1] is null"), "{e}");
    }
}
