//! The calibration search: krigopt's own run loop ([`krigopt::run::run`]) on the knob space,
//! with an evaluator whose objective is the mismatch of [`super::objective`]. The run lives in
//! an ordinary run folder (`checkpoint.bin`, `journal.jsonl`, `trials.csv`), so a stopped or
//! killed calibration resumes exactly where it was, and the same seed gives the same trials.
//!
//! - The evaluator is deterministic: every knob vector is simulated on the same calibration
//!   seeds (common random numbers), so the problem is declared non-stochastic and each trial is
//!   one evaluation; the seeds the run loop passes are not used.
//! - Trials are evaluated one at a time (batch 1, as the candidate-point method proposes them);
//!   each evaluation shares its twelve points over the calibration's threads.
//! - The literal reconstruction is told first, as a warm start, so the search knows where it
//!   starts from and the fit "before" is a trial of the run.
//! - `calibration.json` holds the run's identity (knobs, targets, seeds, search settings); a
//!   folder made with other settings is refused rather than resumed, except that a larger budget
//!   extends the run.

use super::knobs::{self, KNOBS};
use super::objective::{calibration_seeds, fit, Target};
use crate::{write_atomic, Microgrid, ReproduceError};
use krigopt::checkpoint;
use krigopt::optimizer::{Optimizer, Outcome, Status};
use krigopt::progress::{Progress, Snapshot};
use krigopt::run::{
    journal_warm_start, recover_from_journal, result_records, Dispatch, RunOptions, RunState,
    TrialsCsv, CHECKPOINT_FILE, JOURNAL_FILE, TRIALS_FILE,
};
use krigopt::settings::search::SearchOverrides;
use krigopt_evaluators::{EvalError, Evaluator, EvaluatorFactory, Input, Problem, RunDefaults};
use serde_json::{json, Map, Value};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The identity file of a calibration folder.
pub const IDENTITY_FILE: &str = "calibration.json";

/// How the calibration searches.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchSpec {
    /// Trials, the literal warm start included.
    pub budget: usize,
    /// Points of the initial space-filling design.
    pub initial: usize,
    /// Calibration seeds per J.
    pub realizations: usize,
    pub seed: u64,
    /// Threads sharing each evaluation's twelve points.
    pub threads: usize,
    /// The user's `--set` keys, under the knobs.
    pub base: Map<String, Value>,
    pub targets: Vec<Target>,
    /// The plugin every J is simulated with.
    pub microgrid: Microgrid,
}

/// The output names: the mismatch, then each target's log-ratio, then the number of targets
/// with an unstable realization.
pub fn output_names(targets: &[Target]) -> Vec<String> {
    let mut names = vec!["mismatch".to_string()];
    names.extend(
        targets
            .iter()
            .map(|t| format!("logr_{}_{}", t.controller, t.row)),
    );
    names.push("unstable_points".into());
    names
}

/// The calibration problem as the run loop sees it.
fn problem(spec: &SearchSpec) -> Problem {
    Problem {
        inputs: KNOBS
            .iter()
            .map(|k| {
                let (lower, upper) = match k.range {
                    knobs::Range::Levels(l) => (0.0, (l.len() - 1) as f64),
                    knobs::Range::Continuous { lower, upper, .. } => (lower, upper),
                };
                Input {
                    name: k.name.into(),
                    lower,
                    upper,
                    ..Default::default()
                }
            })
            .collect(),
        outputs: output_names(&spec.targets),
        stochastic: false,
        run_defaults: RunDefaults::default(),
        config: Value::Object(spec.base.clone()),
        traces: Vec::new(),
        objectives: Vec::new(),
        constraints: Vec::new(),
    }
}

/// One evaluator instance: the mismatch of a knob vector.
#[derive(Clone)]
pub struct MismatchEvaluator {
    problem: Problem,
    base: Map<String, Value>,
    targets: Vec<Target>,
    seeds: Vec<u64>,
    threads: usize,
    microgrid: Microgrid,
}

impl MismatchEvaluator {
    pub fn new(spec: &SearchSpec) -> Self {
        MismatchEvaluator {
            problem: problem(spec),
            base: spec.base.clone(),
            targets: spec.targets.clone(),
            seeds: calibration_seeds(spec.realizations),
            threads: spec.threads,
            microgrid: spec.microgrid.clone(),
        }
    }

    /// The outputs of a knob vector (see [`output_names`]).
    pub fn outputs(&self, x: &[f64]) -> Result<Vec<f64>, String> {
        let map = knobs::config_map(self.microgrid.defaults(), &self.base, x)?;
        let f = fit(
            &self.microgrid,
            &map,
            &self.targets,
            &self.seeds,
            self.threads,
        )?;
        let mut y = vec![f.mismatch];
        y.extend(&f.log_ratios);
        y.push(f.unstable.iter().filter(|u| **u > 0.0).count() as f64);
        Ok(y)
    }
}

impl Evaluator for MismatchEvaluator {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn evaluate(&mut self, x: &[f64], _seed: u64) -> Result<Vec<f64>, EvalError> {
        self.outputs(x).map_err(EvalError::Failed)
    }
}

impl EvaluatorFactory for MismatchEvaluator {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(Box::new(self.clone()))
    }
}

/// One line on stderr per told trial.
struct Lines {
    last: Mutex<usize>,
}

impl Progress for Lines {
    fn update(&self, s: &Snapshot) {
        let Ok(mut last) = self.last.lock() else {
            return;
        };
        if s.evaluations != *last {
            *last = s.evaluations;
            eprintln!(
                "calibrate: [{}/{}] best mismatch {}",
                s.evaluations,
                s.budget.map_or("?".into(), |b| b.to_string()),
                s.best.map_or("–".into(), crate::fmt_sig)
            );
        }
    }
}

/// What a finished search found.
#[derive(Clone, Debug)]
pub struct SearchResult {
    /// The best trial's knob vector and mismatch.
    pub best_x: Vec<f64>,
    pub best: f64,
    pub best_trial: u64,
    /// The literal warm start's mismatch.
    pub literal: f64,
    /// Trials told (the warm start included) and how many were computed by this invocation.
    pub trials: usize,
    pub computed: usize,
    /// Wall time of this invocation's search, and of the whole search over all invocations.
    pub wall: f64,
    pub wall_total: f64,
    /// Best mismatch after each trial, in trial order.
    pub best_so_far: Vec<f64>,
}

fn identity(spec: &SearchSpec, optimizer: &Value) -> Value {
    json!({
        "what": "krigopt reproduce calibrate: the mismatch with Table 3 of Pan & Das 2015",
        "knobs": KNOBS.iter().map(|k| json!({"name": k.name, "range": k.range_text()})).collect::<Vec<_>>(),
        "targets": spec.targets.iter().map(|t| json!([t.row, t.controller, t.x, t.j])).collect::<Vec<_>>(),
        "realizations": spec.realizations,
        "base": spec.base,
        "optimizer": optimizer,
    })
}

fn run_err(e: impl std::fmt::Display) -> ReproduceError {
    ReproduceError::Run(e.to_string())
}

/// Runs (or resumes) the calibration search in `dir` to its budget.
pub fn search(spec: &SearchSpec, dir: &Path) -> Result<SearchResult, ReproduceError> {
    let usage = ReproduceError::Usage;
    let started = std::time::Instant::now();
    let space = knobs::space().map_err(usage)?;
    let settings = SearchOverrides {
        budget: Some(spec.budget),
        initial: Some(spec.initial),
        seed: Some(spec.seed),
        ..SearchOverrides::default()
    }
    .resolve(space.dim(), &RunDefaults::default())
    .map_err(|e| usage(format!("calibration search: {e}")))?;
    let config = settings
        .optimizer_config()
        .map_err(|e| usage(format!("calibration search: {e}")))?;
    // The identity leaves the budget out: a larger one extends the run.
    let mut id_config = serde_json::to_value(&config).map_err(run_err)?;
    id_config["budget"] = Value::Null;
    let id = identity(spec, &id_config);
    let factory = MismatchEvaluator::new(spec);
    let ckpt = dir.join(CHECKPOINT_FILE);
    let id_path = dir.join(IDENTITY_FILE);
    let mut state: RunState = if ckpt.exists() {
        let saved: Value = std::fs::read_to_string(&id_path)
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok())
            .ok_or_else(|| {
                usage(format!(
                    "{}: a checkpoint without a readable {IDENTITY_FILE}; not a calibration \
                     folder, or a damaged one",
                    dir.display()
                ))
            })?;
        if saved != id {
            return Err(usage(format!(
                "{}: this folder holds a calibration made with other settings (knobs, \
                 targets, --calib-realizations, --calib-initial, --calib-seed or --set differ); \
                 use another --out or remove it",
                dir.display()
            )));
        }
        let mut state: RunState = checkpoint::load(&ckpt).map_err(run_err)?;
        recover_from_journal(&mut state.optimizer, &dir.join(JOURNAL_FILE)).map_err(run_err)?;
        let used = state.optimizer.used();
        if spec.budget < used {
            return Err(usage(format!(
                "--calib-budget {}: the calibration in {} has used {used} trials already",
                spec.budget,
                dir.display()
            )));
        }
        state.optimizer.set_budget(Some(spec.budget));
        eprintln!(
            "calibrate: resuming {} ({} trials told, {} pending)",
            dir.display(),
            state.optimizer.evaluations(),
            state.optimizer.pending().len()
        );
        state
    } else {
        // Refused settings leave no folder behind.
        let mut optimizer =
            Optimizer::new(space, config).map_err(|e| usage(format!("calibration search: {e}")))?;
        std::fs::create_dir_all(dir).map_err(|e| run_err(format!("{}: {e}", dir.display())))?;
        // A start killed before its first checkpoint may have left a journal: start afresh.
        for stale in [JOURNAL_FILE, TRIALS_FILE] {
            let _ = std::fs::remove_file(dir.join(stale));
        }
        write_atomic(
            &id_path,
            serde_json::to_string_pretty(&id)
                .map_err(run_err)?
                .as_bytes(),
        )?;
        let literal = knobs::literal();
        let outcome = match factory.outputs(&literal) {
            Ok(y) => Outcome::Value(y[0]),
            Err(m) => Outcome::Failed(m),
        };
        optimizer
            .tell_new(&literal, outcome)
            .map_err(|e| run_err(format!("telling the literal model: {e}")))?;
        let state = RunState {
            optimizer,
            repeats: 1,
            batch: 1,
            outputs: factory.problem.outputs.clone(),
            elapsed_before: 0.0,
            dispatch: Dispatch::Batch,
            max_consecutive_failures: 5,
        };
        journal_warm_start(&state, &dir.join(JOURNAL_FILE)).map_err(run_err)?;
        checkpoint::save(&state, &ckpt).map_err(run_err)?;
        state
    };
    // trials.csv follows the journal (the run loop appends to it), as `krigopt run` keeps it.
    let records = result_records(&dir.join(JOURNAL_FILE)).map_err(run_err)?;
    let names: Vec<String> = KNOBS.iter().map(|k| k.name.to_string()).collect();
    TrialsCsv::new(dir, &names, &factory.problem.outputs)
        .rewrite(&records)
        .map_err(|e| run_err(format!("{}: {e}", dir.join(TRIALS_FILE).display())))?;
    let before = state.optimizer.evaluations();
    let elapsed_before = state.elapsed_before;
    let opts = RunOptions {
        workers: 1,
        out_dir: dir.to_path_buf(),
        log_dir: None,
        reevaluate_best: 0,
    };
    let progress = Lines {
        last: Mutex::new(before),
    };
    krigopt::run::run(&mut state, &factory, &opts, &progress).map_err(|e| {
        ReproduceError::Run(format!(
            "calibration search: {e} (rerun the same command to resume from {})",
            dir.display()
        ))
    })?;
    let wall = started.elapsed().as_secs_f64();
    state.elapsed_before = elapsed_before + wall;
    checkpoint::save(&state, &ckpt).map_err(run_err)?;
    let opt = &state.optimizer;
    let best = opt
        .best()
        .cloned()
        .ok_or_else(|| run_err("the calibration has no successful trial"))?;
    let value = |t: &krigopt::optimizer::Trial| match t.status {
        Status::Ok { y } => Some(y),
        _ => None,
    };
    let literal = opt
        .trials()
        .first()
        .and_then(value)
        .unwrap_or(f64::INFINITY);
    let mut b = f64::INFINITY;
    let best_so_far = opt
        .trials()
        .iter()
        .map(|t| {
            if let Some(y) = value(t) {
                b = b.min(y);
            }
            b
        })
        .collect();
    Ok(SearchResult {
        best: value(&best).unwrap_or(f64::INFINITY),
        best_x: best.x.clone(),
        best_trial: best.id,
        literal,
        trials: opt.evaluations(),
        computed: opt.evaluations() - before,
        wall,
        wall_total: state.elapsed_before,
        best_so_far,
    })
}

/// The run folder of the search inside a calibration's output folder.
pub fn search_dir(out: &Path) -> PathBuf {
    out.join("search")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::objective::paper_targets;

    fn spec(seed: u64, realizations: usize) -> SearchSpec {
        SearchSpec {
            budget: 30,
            initial: 26,
            realizations,
            seed,
            threads: 2,
            base: Map::new(),
            // Two points keep the test quick.
            targets: paper_targets()
                .into_iter()
                .filter(|t| t.row == "spline")
                .collect(),
            microgrid: crate::microgrid::test_plugin(),
        }
    }

    fn journal_values(dir: &Path) -> Vec<(Vec<u64>, Option<u64>)> {
        result_records(&dir.join(JOURNAL_FILE))
            .unwrap()
            .iter()
            .map(|r| {
                (
                    r.x.iter().map(|v| v.to_bits()).collect(),
                    r.y.map(f64::to_bits),
                )
            })
            .collect()
    }

    fn scratch(tag: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("krigopt-calib-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    /// Same seed, same trials and values; another seed, other trials; the literal model is
    /// trial 0 with the mismatch the evaluator computes; a finished search rerun computes
    /// nothing; a folder of other settings is refused, not resumed.
    #[test]
    fn a_search_is_reproducible_from_its_seed_and_refuses_foreign_folders() {
        let (a, b, c) = (scratch("a"), scratch("b"), scratch("c"));
        let ra = search(&spec(5, 2), &a).unwrap();
        let rb = search(&spec(5, 2), &b).unwrap();
        assert_eq!(ra.trials, 30);
        let (ja, jb) = (journal_values(&a), journal_values(&b));
        assert_eq!(ja.len(), 30);
        assert_eq!(ja, jb);
        assert_eq!(ra.best_x, rb.best_x);
        let lit = MismatchEvaluator::new(&spec(5, 2))
            .outputs(&knobs::literal())
            .unwrap()[0];
        assert_eq!(ra.literal, lit);
        assert_eq!(ja[0].1, Some(lit.to_bits()));
        assert!(ra.best <= lit);
        search(&spec(6, 2), &c).unwrap();
        assert_ne!(journal_values(&c)[1], ja[1]);
        let again = search(&spec(5, 2), &a).unwrap();
        assert_eq!((again.computed, again.best_x), (0, ra.best_x));
        assert_eq!(journal_values(&a), ja);
        let err = search(&spec(5, 3), &a).unwrap_err().to_string();
        assert!(err.contains("other settings"), "{err}");
        for d in [a, b, c] {
            let _ = std::fs::remove_dir_all(d);
        }
    }
}
