//! Everything `config.toml` records about a run: what it searches ([`SearchSettings`]), with
//! which evaluator, and how (repeats, batch, workers, timeout, isolation, warm start). Written
//! when a run starts; `--resume` reads the folder's `config.toml` back through the ordinary
//! configuration-file reader, so a resumed run is rebuilt exactly as it was started.

use super::files::CONFIG_FILE;
use super::state::Dispatch;
use crate::optimizer::{Direction, StopRules};
use crate::settings::evaluator::EvaluatorChoice;
use crate::settings::file::ProblemTable;
use crate::settings::search::SearchSettings;
use crate::settings::stop::run_keys;
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};

/// The effective configuration of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSettings {
    pub choice: EvaluatorChoice,
    pub search: SearchSettings,
    /// Evaluations per trial (their mean is told).
    pub repeats: usize,
    /// Points asked per adaptive step.
    pub batch: usize,
    /// Parallel evaluations (does not change the results).
    pub workers: usize,
    pub eval_timeout: Option<f64>,
    pub isolate: bool,
    /// Absolute, so the file reruns from anywhere.
    pub warm_start: Option<PathBuf>,
    /// The user's `[problem]` table, when there is one.
    pub problem: Option<ProblemTable>,
    /// The `[evaluator]` table with `--set` applied.
    pub options: Map<String, Value>,
    pub dispatch: Dispatch,
    /// Stop after this many trials in a row failed with the same message (0: never).
    pub max_consecutive_failures: usize,
    /// Where the run was started (absolute): external commands run there.
    pub cwd: Option<PathBuf>,
    /// When the run stops before its budget.
    pub stop: StopRules,
    /// At the end, evaluate the recommended trial with this many fresh seeds (0: not).
    pub reevaluate_best: usize,
}

/// The default of `max_consecutive_failures`: enough that a few bad points in a row (a region
/// where the simulator diverges) do not stop a run, few enough that a broken evaluator costs
/// five evaluations, not the budget.
pub const DEFAULT_MAX_CONSECUTIVE_FAILURES: usize = 5;

impl RunSettings {
    /// The text of `config.toml` for a run in `out`.
    pub fn to_toml(&self, out: &Path) -> Result<String, String> {
        let (key, value) = match &self.choice {
            EvaluatorChoice::Plugin(p) => ("plugin", p),
            EvaluatorChoice::Exec(c) => ("exec", c),
            EvaluatorChoice::ExecOneshot(c) => ("exec_oneshot", c),
            EvaluatorChoice::Builtin(b) => ("builtin", b),
        };
        let mut run = json!({
            key: value,
            "repeats": self.repeats,
            "workers": self.workers,
            "batch": self.batch,
            "out": out.display().to_string(),
        });
        if let Some(t) = self.eval_timeout {
            run["eval_timeout"] = json!(t);
        }
        if self.isolate {
            run["isolate"] = json!(true);
        }
        if let Some(w) = &self.warm_start {
            run["warm_start"] = json!(w.display().to_string());
        }
        if self.dispatch == Dispatch::Async {
            run["async"] = json!(true);
        }
        run["max_consecutive_failures"] = json!(self.max_consecutive_failures);
        if let Some(c) = &self.cwd {
            run["cwd"] = json!(c.display().to_string());
        }
        if self.reevaluate_best > 0 {
            run["reevaluate_best"] = json!(self.reevaluate_best);
        }
        for (k, v) in run_keys(&self.stop) {
            run[k] = v;
        }
        let (strategy, kriging) = self.search.tables();
        let mut doc = json!({
            "run": run,
            "strategy": strategy,
            "kriging": kriging,
            "evaluator": Value::Object(self.options.clone()),
        });
        if let Some(p) = &self.problem {
            doc["problem"] = serde_json::to_value(p).map_err(|x| x.to_string())?;
        }
        if self.search.direction == Direction::Maximize {
            doc["problem"]["direction"] = json!(Direction::Maximize.name());
        }
        let table: toml::Table = serde_json::from_value(doc).map_err(|x| x.to_string())?;
        let body = toml::to_string(&table).map_err(|x| x.to_string())?;
        Ok(format!(
            "# The effective configuration of this run (krigopt {}).\n# Resume: krigopt run --resume {}\n# Rerun elsewhere: krigopt run --config {} --out NEW_DIR\n\n{body}",
            env!("CARGO_PKG_VERSION"),
            out.display(),
            out.join(CONFIG_FILE).display()
        ))
    }
}

/// `runs/<UTC timestamp>`, the default output folder.
pub fn default_out_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // UTC timestamp without a date library: days since the epoch → civil date (Hinnant).
    let days = (secs / 86_400) as i64;
    let tod = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    PathBuf::from("runs").join(format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        tod / 3600,
        (tod / 60) % 60,
        tod % 60
    ))
}
