//! The Table 2 runs: one optimization per (optimizer row, controller, run), executed in
//! parallel, each stored as one JSON file so a restarted reproduction reuses finished runs.
//!
//! A run is exactly what `krigopt run --plugin microgrid --seed <r+1>` with the row's strategy
//! flags would do: the same [`OptimizerConfig`] (built by the CLI's own
//! [`StrategySection::optimizer_config`]), the same ask pattern (the whole design at once, then
//! one point at a time), the same replicate seeds ([`replicate_seed`]) and the same mean over
//! replicates. The realizations go to the microgrid plugin as one `evaluate_batch` per trial
//! ([`crate::microgrid::Simulator::mean_of`]), which simulates them together in SIMD lanes,
//! bit-identical to one plugin call per seed and about 3× cheaper than ten separate calls; no
//! worker pool is needed. Each run is single-threaded with its own plugin instance;
//! parallelism is across runs, which keeps every core busy with no synchronisation inside an
//! optimization.

use crate::microgrid::{Model, Simulator};
use crate::{write_atomic, ReproduceError, Settings};
use krigopt::design::Design;
use krigopt::kriging::{Correlation, Regression};
use krigopt::optimizer::{
    replicate_seed, Direction, Optimizer, OptimizerConfig, Outcome, Phase, Status,
};
use krigopt::settings::names::{Preset, StrategyKind};
use krigopt::settings::search::{default_alternatives, SearchSettings};
use krigopt::strategy::surrogate::{SurrogateSettings, YTransform};
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

/// One optimizer row of Table 2.
#[derive(Clone, Copy, Debug)]
pub struct Row {
    /// Folder and CSV id.
    pub id: &'static str,
    /// Name printed in the tables (the paper's wording for its rows).
    pub label: &'static str,
    pub strategy: StrategyKind,
    pub preset: Preset,
    pub correlation: Correlation,
}

/// The rows: the paper's five kriging variants (`--preset paper`), its GA, and the engine's
/// defaults (what `krigopt run` does without strategy flags).
pub const ROWS: [Row; 7] = [
    Row {
        id: "exp",
        label: "Exponential",
        strategy: StrategyKind::Candidate,
        preset: Preset::RegisShoemaker,
        correlation: Correlation::Exp,
    },
    Row {
        id: "gauss",
        label: "Gaussian",
        strategy: StrategyKind::Candidate,
        preset: Preset::RegisShoemaker,
        correlation: Correlation::Gauss,
    },
    Row {
        id: "lin",
        label: "Linear",
        strategy: StrategyKind::Candidate,
        preset: Preset::RegisShoemaker,
        correlation: Correlation::Lin,
    },
    Row {
        id: "spherical",
        label: "Sphere",
        strategy: StrategyKind::Candidate,
        preset: Preset::RegisShoemaker,
        correlation: Correlation::Spherical,
    },
    Row {
        id: "spline",
        label: "Spline",
        strategy: StrategyKind::Candidate,
        preset: Preset::RegisShoemaker,
        correlation: Correlation::Spline,
    },
    Row {
        id: "ga",
        label: "GA",
        strategy: StrategyKind::Ga,
        preset: Preset::Default,
        correlation: Correlation::Gauss,
    },
    Row {
        id: "default",
        label: "krigopt default",
        strategy: StrategyKind::Candidate,
        preset: Preset::Default,
        correlation: Correlation::Gauss,
    },
];

pub const CONTROLLERS: [&str; 2] = ["pid", "fopid"];

/// The seed of run `r` (0-based) for every optimizer: r + 1, so run r of every row starts from
/// the same seed as `krigopt run --seed <r+1>`.
pub fn run_seed(run: usize) -> u64 {
    run as u64 + 1
}

/// One finished run, as stored in `runs/<row>/<controller>/seed<NNN>.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunRecord {
    /// Everything that determines the run's result; a stored run is reused only when this
    /// matches the current settings exactly.
    pub key: Value,
    pub row: String,
    pub controller: String,
    pub seed: u64,
    /// The told value of every trial in trial order (the mean J over the replicates), None for a
    /// failed trial.
    pub y: Vec<Option<f64>>,
    pub best_trial: Option<u64>,
    pub best_x: Vec<f64>,
    pub best_y: Option<f64>,
    /// Mean outputs (J, ise, isu, max_abs_df, unstable fraction) of the best trial.
    pub best_outputs: Vec<f64>,
    pub failures: usize,
    /// Trials with at least one blown-up realization.
    pub unstable_trials: usize,
    pub wall_time: f64,
}

impl RunRecord {
    /// Best J so far after each evaluation (None until the first success).
    pub fn best_so_far(&self) -> Vec<Option<f64>> {
        let mut best: Option<f64> = None;
        self.y
            .iter()
            .map(|y| {
                if let Some(v) = y {
                    if best.is_none_or(|b| *v < b) {
                        best = Some(*v);
                    }
                }
                best
            })
            .collect()
    }
}

/// The microgrid model of one controller: the user's `--set` keys plus `controller`,
/// validated by the plugin (a refused key is a usage error).
pub fn microgrid_model(settings: &Settings, controller: &str) -> Result<Model, ReproduceError> {
    settings
        .microgrid
        .controller_model(&settings.sets, controller)
        .map_err(ReproduceError::Usage)
}

/// The optimizer configuration of a row, through the same code path as `krigopt run`'s flags.
pub fn optimizer_config(
    row: &Row,
    settings: &Settings,
    seed: u64,
) -> Result<OptimizerConfig, ReproduceError> {
    SearchSettings {
        strategy: row.strategy,
        preset: row.preset,
        correlation: row.correlation,
        regression: Regression::Constant,
        y_transform: YTransform::MedianCap,
        theta_refit_growth: SurrogateSettings::default().theta_refit_growth,
        // The paper's rows fit their one family; the default row is `krigopt run` unflagged.
        alternative_correlations: default_alternatives(row.preset),
        // The preset's theta search (the paper's: boxmin).
        optimizer: None,
        // The preset's noise model (the paper's: DACE's nugget).
        nugget: None,
        initial: settings.initial,
        budget: settings.budget,
        design: Design::Slhd,
        seed,
        direction: Direction::Minimize,
    }
    .optimizer_config()
    .map_err(|f| ReproduceError::Usage(f.0))
}

/// The identity of a run's result.
fn run_key(opt: &OptimizerConfig, model: &Model, repeats: usize) -> Value {
    serde_json::json!({
        "optimizer": serde_json::to_value(opt).unwrap_or(Value::Null),
        "microgrid": Value::Object(model.config().clone()),
        "repeats": repeats,
    })
}

/// Where a run is stored.
pub fn run_path(out: &Path, row: &Row, controller: &str, seed: u64) -> PathBuf {
    out.join("runs")
        .join(row.id)
        .join(controller)
        .join(format!("seed{seed:03}.json"))
}

/// The mean J (and mean outputs) of `repeats` realizations with the replicate seeds of
/// (run seed, trial), or the reason the point cannot be simulated.
pub fn evaluate_trial(
    sim: &mut Simulator,
    x: &[f64],
    run_seed: u64,
    trial: u64,
    repeats: usize,
) -> Result<[f64; 5], String> {
    let seeds: Vec<u64> = (0..repeats as u64)
        .map(|r| replicate_seed(run_seed, trial, r))
        .collect();
    sim.mean_of(x, &seeds)
}

/// Runs one optimization to its budget.
fn optimize(
    row: &Row,
    controller: &str,
    seed: u64,
    settings: &Settings,
) -> Result<RunRecord, ReproduceError> {
    let started = Instant::now();
    let model = microgrid_model(settings, controller)?;
    let mut sim = model.simulator().map_err(ReproduceError::Run)?;
    let space = model.space()?;
    let oc = optimizer_config(row, settings, seed)?;
    let key = run_key(&oc, &model, settings.repeats);
    let mut opt = Optimizer::new(space, oc).map_err(|e| ReproduceError::Usage(e.to_string()))?;
    let mut outputs: Vec<Option<[f64; 5]>> = Vec::new();
    let mut unstable_trials = 0;
    while !opt.budget_spent() {
        let n = if opt.phase() == Phase::InitialDesign {
            opt.design_remaining().max(1)
        } else {
            1
        };
        let asked = opt.ask(n);
        if asked.is_empty() {
            break;
        }
        for a in asked {
            let (outcome, out) =
                match evaluate_trial(&mut sim, &a.x, seed, a.trial, settings.repeats) {
                    Ok(v) => (Outcome::Value(v[0]), Some(v)),
                    Err(m) => (Outcome::Failed(m), None),
                };
            if out.is_some_and(|v| v[4] > 0.0) {
                unstable_trials += 1;
            }
            let idx = a.trial as usize;
            if outputs.len() <= idx {
                outputs.resize(idx + 1, None);
            }
            outputs[idx] = out;
            opt.tell(a.trial, outcome)
                .map_err(|e| ReproduceError::Run(format!("telling trial {}: {e}", a.trial)))?;
        }
    }
    let y: Vec<Option<f64>> = opt
        .trials()
        .iter()
        .map(|t| match t.status {
            Status::Ok { y } => Some(y),
            _ => None,
        })
        .collect();
    let best = opt.best().cloned();
    let best_y = best.as_ref().and_then(|t| match t.status {
        Status::Ok { y } => Some(y),
        _ => None,
    });
    let best_outputs = best
        .as_ref()
        .and_then(|t| outputs.get(t.id as usize).copied().flatten())
        .map(|a| a.to_vec())
        .unwrap_or_default();
    Ok(RunRecord {
        key,
        row: row.id.into(),
        controller: controller.into(),
        seed,
        y,
        best_trial: best.as_ref().map(|t| t.id),
        best_x: best.map(|t| t.x).unwrap_or_default(),
        best_y,
        best_outputs,
        failures: opt.failures(),
        unstable_trials,
        wall_time: started.elapsed().as_secs_f64(),
    })
}

/// A stored run, if it exists and was made with the current settings.
fn load_valid(path: &Path, key: &Value) -> Option<RunRecord> {
    let text = std::fs::read_to_string(path).ok()?;
    let rec: RunRecord = serde_json::from_str(&text).ok()?;
    (rec.key == *key).then_some(rec)
}

/// All runs of the given rows and controllers: stored ones reused, the rest computed on
/// `settings.workers` threads (seed by seed, longest first within a seed), each saved as soon as it finishes.
/// Returns the runs in (row, controller, run) order and how many were computed.
pub fn ensure_runs(
    settings: &Settings,
    rows: &[Row],
    controllers: &[&'static str],
) -> Result<(Vec<RunRecord>, usize), ReproduceError> {
    struct Job {
        slot: usize,
        row: Row,
        controller: &'static str,
        seed: u64,
        cost: usize,
    }
    let mut slots: Vec<Option<RunRecord>> = Vec::new();
    let mut jobs = Vec::new();
    for row in rows {
        for &c in controllers {
            let model = microgrid_model(settings, c)?;
            let controller = c;
            for r in 0..settings.runs {
                let seed = run_seed(r);
                let key = run_key(
                    &optimizer_config(row, settings, seed)?,
                    &model,
                    settings.repeats,
                );
                let path = run_path(&settings.out, row, controller, seed);
                let slot = slots.len();
                match load_valid(&path, &key) {
                    Some(rec) => slots.push(Some(rec)),
                    None => {
                        slots.push(None);
                        // Kriging runs cost more than GA runs, 5-D more than 3-D.
                        let cost = (if row.strategy == StrategyKind::Ga {
                            1
                        } else {
                            10
                        }) * (if controller == "fopid" { 2 } else { 1 });
                        jobs.push(Job {
                            slot,
                            row: *row,
                            controller,
                            seed,
                            cost,
                        });
                    }
                }
            }
        }
    }
    let reused = slots.iter().filter(|s| s.is_some()).count();
    let total = slots.len();
    // Seed by seed (so an interrupted reproduction holds complete rows for the first seeds and
    // can be finished with a smaller --runs), longest jobs first within a seed.
    jobs.sort_by_key(|j| (j.seed, std::cmp::Reverse(j.cost)));
    let computed = jobs.len();
    if computed > 0 {
        eprintln!(
            "reproduce: {total} runs ({reused} reused from {}), computing {computed} on {} threads",
            settings.out.join("runs").display(),
            settings.workers
        );
    }
    let next = AtomicUsize::new(0);
    let stop = AtomicBool::new(false);
    let (tx, rx) = mpsc::channel::<(usize, Result<RunRecord, ReproduceError>)>();
    let started = Instant::now();
    let mut first_error: Option<ReproduceError> = None;
    std::thread::scope(|scope| {
        for _ in 0..settings.workers.max(1).min(computed.max(1)) {
            let tx = tx.clone();
            let (jobs, next, stop) = (&jobs, &next, &stop);
            scope.spawn(move || loop {
                if stop.load(Ordering::Relaxed) {
                    return;
                }
                let i = next.fetch_add(1, Ordering::Relaxed);
                let Some(job) = jobs.get(i) else { return };
                let result =
                    optimize(&job.row, job.controller, job.seed, settings).and_then(|rec| {
                        let path = run_path(&settings.out, &job.row, job.controller, job.seed);
                        let text = serde_json::to_string(&rec)
                            .map_err(|e| ReproduceError::Run(format!("encoding a run: {e}")))?;
                        write_atomic(&path, text.as_bytes())?;
                        Ok(rec)
                    });
                if tx.send((job.slot, result)).is_err() {
                    return;
                }
            });
        }
        drop(tx);
        let mut done = 0;
        for (slot, result) in rx {
            done += 1;
            match result {
                Ok(rec) => {
                    let elapsed = started.elapsed().as_secs_f64();
                    let eta = elapsed / done as f64 * (computed - done) as f64;
                    eprintln!(
                        "[{done}/{computed}] {} {} seed {}: best J {} ({:.1} s; elapsed {:.0} s, eta {:.0} s)",
                        rec.row,
                        rec.controller,
                        rec.seed,
                        rec.best_y.map_or("none".into(), |y| format!("{y:.6}")),
                        rec.wall_time,
                        elapsed,
                        eta
                    );
                    slots[slot] = Some(rec);
                }
                Err(e) => {
                    stop.store(true, Ordering::Relaxed);
                    first_error.get_or_insert(e);
                }
            }
        }
    });
    if let Some(e) = first_error {
        return Err(e);
    }
    let runs: Vec<RunRecord> = slots.into_iter().flatten().collect();
    if runs.len() != total {
        return Err(ReproduceError::Run("some runs did not finish".into()));
    }
    Ok((runs, computed))
}
