//! The driver loop of `krigopt run`: optimizer + evaluator, parallel workers, repeats, the
//! journal, checkpoints and progress.
//!
//! The loop asks in a fixed pattern that does not depend on the number of workers — the whole
//! initial design at once, then batches of `batch` points (1 by default) — evaluates every
//! replicate of a batch in parallel, and tells results in trial order as soon as each trial's
//! replicates are in. So the same seed and configuration give the same trials with 1 worker or
//! with 16; workers only change the wall time.
//!
//! After every ask and every told result the checkpoint is rewritten atomically (and the journal
//! gets the trial's records); a killed run resumes from the checkpoint, re-telling from the journal any result
//! the checkpoint missed and evaluating pending trials again with the same x and seeds.

use crate::checkpoint::{self, CheckpointError};
use crate::journal::{self, Journal, JournalError, Record, ReplicateRecord, ResultRecord};
use crate::optimizer::{replicate_seed, Asked, Optimizer, Origin, Outcome, Phase, Status};
use krigopt_evaluators::{EvalContext, EvalError, Evaluator, EvaluatorFactory};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Instant;

pub const JOURNAL_FILE: &str = "journal.jsonl";
pub const CHECKPOINT_FILE: &str = "checkpoint.bin";
pub const SUMMARY_FILE: &str = "summary.json";
pub const CONVERGENCE_FILE: &str = "convergence.svg";
pub const CONFIG_FILE: &str = "config.toml";

/// What is checkpointed: the optimizer and the run's own bookkeeping.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RunState {
    pub optimizer: Optimizer,
    pub repeats: usize,
    pub batch: usize,
    /// Output names of the problem (`[0]` is the objective).
    pub outputs: Vec<String>,
    /// Wall time spent before the last resume.
    pub elapsed_before: f64,
}

/// How the loop runs; none of this changes which trials are proposed.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub workers: usize,
    pub out_dir: PathBuf,
    pub progress: Progress,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Progress {
    /// A bar when stderr is a terminal.
    Auto,
    Always,
    Never,
}

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Journal(#[from] JournalError),
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("cannot create an evaluator: {0}")]
    Evaluator(String),
    #[error("{0}")]
    Inconsistent(String),
    #[error("interrupted by {}", crate::interrupt::name(*signal))]
    Interrupted { signal: i32 },
}

/// The summary written to `summary.json` and stdout.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub best: Option<BestPoint>,
    pub evaluations: usize,
    pub failures: usize,
    pub budget: Option<usize>,
    pub strategy: String,
    pub seed: u64,
    pub repeats: usize,
    pub wall_time: f64,
    pub out_dir: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BestPoint {
    pub trial: u64,
    pub x: Vec<f64>,
    pub y: f64,
}

struct Job {
    trial: u64,
    replicate: u64,
    x: Vec<f64>,
    seed: u64,
}

struct JobResult {
    trial: u64,
    replicate: u64,
    outcome: Result<Vec<f64>, EvalError>,
    wall_time: f64,
}

/// A trial whose replicates are being evaluated.
struct InFlight {
    asked: Asked,
    results: Vec<Option<JobResult>>,
}

/// Runs until the budget is spent. `state` is updated in place (and checkpointed).
pub fn run(
    state: &mut RunState,
    factory: &dyn EvaluatorFactory,
    opts: &RunOptions,
) -> Result<Summary, RunError> {
    let started = Instant::now();
    let journal_path = opts.out_dir.join(JOURNAL_FILE);
    let ckpt_path = opts.out_dir.join(CHECKPOINT_FILE);
    let mut journal = Journal::open(&journal_path)?;
    let workers = opts.workers.max(1).min(factory.max_parallel().max(1));
    let progress = ProgressBar::new(opts.progress, state.optimizer.config().budget);
    progress.set(state.optimizer.evaluations(), best_y(&state.optimizer));

    let (job_tx, job_rx) = mpsc::channel::<Job>();
    let job_rx = Arc::new(Mutex::new(job_rx));
    let (res_tx, res_rx) = mpsc::channel::<JobResult>();
    // Create every instance before the first job so a plugin that cannot start fails the run
    // before anything is evaluated.
    let mut instances = Vec::with_capacity(workers);
    for _ in 0..workers {
        instances.push(
            factory
                .create()
                .map_err(|e| RunError::Evaluator(e.to_string()))?,
        );
    }

    std::thread::scope(|scope| -> Result<Summary, RunError> {
        // Owned by this closure, so every way out of it closes the job channel and lets the
        // workers finish (the scope joins them).
        let job_tx = job_tx;
        for instance in instances {
            let rx = Arc::clone(&job_rx);
            let tx = res_tx.clone();
            scope.spawn(move || worker(instance, factory, rx, tx));
        }
        drop(res_tx);

        let mut inflight: BTreeMap<u64, InFlight> = BTreeMap::new();
        // Trials left pending by an interrupted run are evaluated again first.
        let mut queue: Vec<Asked> = state.optimizer.pending_trials();
        loop {
            if inflight.is_empty() {
                if queue.is_empty() {
                    queue = next_asks(&mut state.optimizer, state.batch);
                    // The new pending trials go into the checkpoint before they are evaluated,
                    // so a crash after their journal records still lets the resume tell them
                    // from the journal instead of evaluating them again.
                    if !queue.is_empty() {
                        checkpoint::save(&*state, &ckpt_path)?;
                    }
                }
                if queue.is_empty() {
                    break;
                }
                for asked in queue.drain(..) {
                    for r in 0..state.repeats as u64 {
                        let seed = replicate_seed(state.optimizer.config().seed, asked.trial, r);
                        let job = Job {
                            trial: asked.trial,
                            replicate: r,
                            x: asked.x.clone(),
                            seed,
                        };
                        if job_tx.send(job).is_err() {
                            return Err(RunError::Evaluator("all workers stopped".into()));
                        }
                    }
                    let results = (0..state.repeats).map(|_| None).collect();
                    inflight.insert(asked.trial, InFlight { asked, results });
                }
            }
            let res = loop {
                if let Some(signal) = crate::interrupt::received() {
                    factory.interrupt();
                    drop(job_tx);
                    tell_what_finished(state, &mut inflight, &res_rx, &mut journal, started)?;
                    checkpoint::save(&*state, &ckpt_path)?;
                    return Err(RunError::Interrupted { signal });
                }
                match res_rx.recv_timeout(std::time::Duration::from_millis(100)) {
                    Ok(r) => break r,
                    Err(mpsc::RecvTimeoutError::Timeout) => continue,
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(RunError::Evaluator("all workers stopped".into()))
                    }
                }
            };
            if let Err(EvalError::Unavailable(m)) = &res.outcome {
                // Not told: the trial stays pending in the checkpoint for a resume.
                return Err(RunError::Evaluator(format!(
                    "trial {}: {m}; the run stopped (the trials in flight are left pending)",
                    res.trial
                )));
            }
            if let Some(f) = inflight.get_mut(&res.trial) {
                let slot = res.replicate as usize;
                f.results[slot] = Some(res);
            }
            // Tell, in trial order, every trial whose replicates are all in.
            while let Some(entry) = inflight.first_entry() {
                if entry.get().results.iter().any(Option::is_none) {
                    break;
                }
                let done = entry.remove();
                tell_trial(state, done, &mut journal, started)?;
                checkpoint::save(&*state, &ckpt_path)?;
                progress.set(state.optimizer.evaluations(), best_y(&state.optimizer));
            }
        }
        drop(job_tx);
        progress.finish(state.optimizer.evaluations(), best_y(&state.optimizer));
        let summary = summary(state, started, &opts.out_dir);
        Ok(summary)
    })
}

/// After an interrupt: waits for the evaluations in progress (the workers take no new job;
/// an exec pool has been shut down, so its calls return at once) and tells, in trial order as
/// always, the trials whose replicates all succeeded. The first trial missing a replicate or
/// with a failed one (a failure may be the interrupt's own doing) and every later trial stay
/// pending for the resume.
fn tell_what_finished(
    state: &mut RunState,
    inflight: &mut BTreeMap<u64, InFlight>,
    res_rx: &mpsc::Receiver<JobResult>,
    journal: &mut Journal,
    started: Instant,
) -> Result<(), RunError> {
    // Every worker thread drops its sender when it stops, which ends this loop.
    while let Ok(res) = res_rx.recv() {
        if let Some(f) = inflight.get_mut(&res.trial) {
            let slot = res.replicate as usize;
            f.results[slot] = Some(res);
        }
    }
    while let Some(entry) = inflight.first_entry() {
        let complete = entry
            .get()
            .results
            .iter()
            .all(|r| r.as_ref().is_some_and(|r| r.outcome.is_ok()));
        if !complete {
            break;
        }
        tell_trial(state, entry.remove(), journal, started)?;
    }
    Ok(())
}

/// The next trials to evaluate: the whole remaining design at once, then batches.
fn next_asks(opt: &mut Optimizer, batch: usize) -> Vec<Asked> {
    if opt.budget_spent() {
        return Vec::new();
    }
    let n = if opt.phase() == Phase::InitialDesign {
        opt.design_remaining().max(1)
    } else {
        opt.natural_batch().unwrap_or(batch).max(1)
    };
    opt.ask(n)
}

fn worker(
    mut instance: Box<dyn Evaluator>,
    factory: &dyn EvaluatorFactory,
    jobs: Arc<Mutex<mpsc::Receiver<Job>>>,
    results: mpsc::Sender<JobResult>,
) {
    loop {
        let job = {
            let Ok(rx) = jobs.lock() else { return };
            // Interrupted: the jobs still queued are left for the resume.
            if crate::interrupt::received().is_some() {
                return;
            }
            match rx.recv() {
                Ok(j) => j,
                Err(_) => return,
            }
        };
        if crate::interrupt::received().is_some() {
            return;
        }
        let t = Instant::now();
        let ctx = EvalContext {
            trial: job.trial,
            replicate: job.replicate as u32,
        };
        // A panicking evaluator (a bug in a built-in or host) must not lose the job: the main
        // loop waits for every replicate. It becomes a failed evaluation and a fresh instance.
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            instance.evaluate_ctx(&job.x, job.seed, &ctx)
        }))
        .unwrap_or_else(|p| {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Err(EvalError::Fatal(format!("the evaluator panicked: {msg}")))
        });
        if matches!(outcome, Err(EvalError::Fatal(_))) {
            // The instance is unusable: replace it (the failed evaluation stays failed).
            if let Ok(fresh) = factory.create() {
                instance = fresh;
            }
        }
        let r = JobResult {
            trial: job.trial,
            replicate: job.replicate,
            outcome,
            wall_time: t.elapsed().as_secs_f64(),
        };
        if results.send(r).is_err() {
            return;
        }
    }
}

fn origin_name(o: Origin) -> &'static str {
    match o {
        Origin::Design => "design",
        Origin::Strategy => "strategy",
        Origin::WarmStart => "warm_start",
    }
}

/// Combines a trial's replicates, tells the optimizer and appends the journal records.
fn tell_trial(
    state: &mut RunState,
    done: InFlight,
    journal: &mut Journal,
    started: Instant,
) -> Result<(), RunError> {
    let names = &state.outputs;
    let mut records = Vec::with_capacity(done.results.len() + 1);
    let mut ys = Vec::new();
    let mut sums: BTreeMap<String, f64> = BTreeMap::new();
    let mut failure: Option<String> = None;
    let mut wall = 0.0;
    for r in done.results.into_iter().flatten() {
        wall += r.wall_time;
        let seed = replicate_seed(state.optimizer.config().seed, r.trial, r.replicate);
        let (status, y, outputs, message) = match r.outcome {
            Ok(v) if v.first().is_some_and(|y| y.is_finite()) => {
                let outputs: BTreeMap<String, f64> = names
                    .iter()
                    .skip(1)
                    .zip(v.iter().skip(1))
                    .map(|(n, x)| (n.clone(), *x))
                    .collect();
                ("ok", Some(v[0]), outputs, None)
            }
            Ok(v) => {
                let msg = match v.first() {
                    Some(y) => format!("non-finite objective ({y})"),
                    None => "the evaluator returned no values".to_string(),
                };
                ("failed", None, BTreeMap::new(), Some(msg))
            }
            Err(e) => ("failed", None, BTreeMap::new(), Some(e.to_string())),
        };
        match (&y, &message) {
            (Some(v), _) => {
                ys.push(*v);
                for (k, x) in &outputs {
                    *sums.entry(k.clone()).or_insert(0.0) += x;
                }
            }
            (None, Some(m)) => {
                failure.get_or_insert_with(|| {
                    if state.repeats > 1 {
                        format!("replicate {}: {m}", r.replicate)
                    } else {
                        m.clone()
                    }
                });
            }
            (None, None) => {}
        }
        records.push(Record::Replicate(ReplicateRecord {
            trial: r.trial,
            replicate: r.replicate,
            x: done.asked.x.clone(),
            seed,
            status: status.into(),
            y,
            outputs,
            message,
            wall_time: r.wall_time,
        }));
    }
    let trial = done.asked.trial;
    let outcome = match &failure {
        Some(m) => Outcome::Failed(m.clone()),
        None => Outcome::Value(ys.iter().sum::<f64>() / ys.len().max(1) as f64),
    };
    state
        .optimizer
        .tell(trial, outcome)
        .map_err(|e| RunError::Inconsistent(format!("telling trial {trial}: {e}")))?;
    let t = state.optimizer.trial(trial).cloned();
    let (status, y, message) = match t.as_ref().map(|t| &t.status) {
        Some(Status::Ok { y }) => ("ok", Some(*y), None),
        Some(Status::Failed { message }) => ("failed", None, Some(message.clone())),
        _ => ("pending", None, None),
    };
    let n_ok = ys.len().max(1) as f64;
    let outputs = if failure.is_none() {
        sums.into_iter().map(|(k, v)| (k, v / n_ok)).collect()
    } else {
        BTreeMap::new()
    };
    let diagnostics = t
        .as_ref()
        .and_then(|t| serde_json::from_str(&t.diagnostics).ok())
        .unwrap_or(serde_json::Value::Null);
    records.push(Record::Result(ResultRecord {
        trial,
        x: done.asked.x.clone(),
        seed: done.asked.seed,
        origin: origin_name(t.as_ref().map_or(Origin::Strategy, |t| t.origin)).into(),
        status: status.into(),
        y,
        outputs,
        message,
        replicates: state.repeats as u64,
        wall_time: wall,
        evaluations: state.optimizer.evaluations(),
        best_y: best_y(&state.optimizer),
        elapsed: state.elapsed_before + started.elapsed().as_secs_f64(),
        diagnostics,
    }));
    journal.append(&records)?;
    Ok(())
}

/// Appends a result record for every trial told without being asked (a warm start), so that
/// the journal holds every result of the run, not only the evaluated ones. Resuming skips
/// them (they are not pending).
pub fn journal_warm_start(state: &RunState, journal_path: &Path) -> Result<(), RunError> {
    let warm: Vec<u64> = state
        .optimizer
        .trials()
        .iter()
        .filter(|t| t.origin == Origin::WarmStart)
        .map(|t| t.id)
        .collect();
    append_results(&state.optimizer, journal_path, &warm, "warm start")
}

/// Appends result records, built from the optimizer's trials, for `ids` (told trials); the
/// diagnostics say where the record came from (`source`), since no evaluation produced it
/// here (no replicates, outputs or wall time).
fn append_results(
    opt: &Optimizer,
    journal_path: &Path,
    ids: &[u64],
    source: &str,
) -> Result<(), RunError> {
    let mut best: Option<f64> = None;
    let mut records = Vec::new();
    for (k, t) in opt.trials().iter().enumerate() {
        let (status, y, message) = match &t.status {
            Status::Ok { y } => ("ok", Some(*y), None),
            Status::Failed { message } => ("failed", None, Some(message.clone())),
            _ => ("pending", None, None),
        };
        if let Some(v) = y {
            best = Some(best.map_or(v, |b: f64| b.min(v)));
        }
        if !ids.contains(&t.id) {
            continue;
        }
        records.push(Record::Result(ResultRecord {
            trial: t.id,
            x: t.x.clone(),
            seed: t.seed,
            origin: origin_name(t.origin).into(),
            status: status.into(),
            y,
            outputs: BTreeMap::new(),
            message,
            replicates: 0,
            wall_time: 0.0,
            evaluations: k + 1,
            best_y: best,
            elapsed: 0.0,
            diagnostics: serde_json::json!({ "written_from": source }),
        }));
    }
    if records.is_empty() {
        return Ok(());
    }
    Journal::open(journal_path)?.append(&records)?;
    Ok(())
}

fn best_y(opt: &Optimizer) -> Option<f64> {
    opt.best().and_then(|t| match t.status {
        Status::Ok { y } => Some(y),
        _ => None,
    })
}

/// The run's summary (also after a resume: wall time accumulates).
pub fn summary(state: &RunState, started: Instant, out_dir: &Path) -> Summary {
    let opt = &state.optimizer;
    Summary {
        best: opt.best().and_then(|t| match t.status {
            Status::Ok { y } => Some(BestPoint {
                trial: t.id,
                x: t.x.clone(),
                y,
            }),
            _ => None,
        }),
        evaluations: opt.evaluations(),
        failures: opt.failures(),
        budget: opt.config().budget,
        strategy: opt.config().strategy.name().into(),
        seed: opt.config().seed,
        repeats: state.repeats,
        wall_time: state.elapsed_before + started.elapsed().as_secs_f64(),
        out_dir: out_dir.display().to_string(),
    }
}

/// What [`recover_from_journal`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recovery {
    /// Results re-told from the journal (the checkpoint missed them).
    pub recovered: usize,
    /// Results the checkpoint has and the journal lacked (a truncated or edited journal),
    /// written back to the journal from the checkpoint.
    pub restored: usize,
    /// Journal lines skipped as torn writes.
    pub skipped_lines: Vec<usize>,
}

/// Re-tells, from the journal, results the checkpoint does not have (a crash between the
/// journal write and the checkpoint write), and writes back to the journal results that only
/// the checkpoint has, so that after a resume both hold every result.
pub fn recover_from_journal(
    opt: &mut Optimizer,
    journal_path: &Path,
) -> Result<Recovery, RunError> {
    let (records, skipped_lines) = journal::read_noting_skipped(journal_path)?;
    let mut recovered = 0;
    let pending: HashMap<u64, ()> = opt.pending().into_iter().map(|t| (t, ())).collect();
    let mut journaled = std::collections::HashSet::new();
    for r in records {
        if let Record::Result(res) = r {
            journaled.insert(res.trial);
            if !pending.contains_key(&res.trial) {
                continue;
            }
            let outcome = match (res.status.as_str(), res.y) {
                ("ok", Some(y)) => Outcome::Value(y),
                _ => Outcome::Failed(res.message.unwrap_or_else(|| "failed".into())),
            };
            opt.tell(res.trial, outcome).map_err(|e| {
                RunError::Inconsistent(format!(
                    "{}: trial {}: {e}",
                    journal_path.display(),
                    res.trial
                ))
            })?;
            recovered += 1;
        }
    }
    let missing: Vec<u64> = opt
        .trials()
        .iter()
        .filter(|t| !matches!(t.status, Status::Pending) && !journaled.contains(&t.id))
        .map(|t| t.id)
        .collect();
    let restored = missing.len();
    if restored > 0 {
        append_results(opt, journal_path, &missing, "checkpoint")?;
    }
    Ok(Recovery {
        recovered,
        restored,
        skipped_lines,
    })
}

/// Progress on stderr: an indicatif bar on a terminal; with [`Progress::Always`] and stderr
/// redirected (a log file, a batch system), one plain line every [`LINE_INTERVAL`] instead,
/// since a bar redraws in place and indicatif draws nothing off a terminal.
struct ProgressBar {
    bar: Option<indicatif::ProgressBar>,
    lines: Option<ProgressLines>,
}

/// Minimum time between two progress lines off a terminal.
const LINE_INTERVAL: std::time::Duration = std::time::Duration::from_secs(5);

struct ProgressLines {
    started: Instant,
    budget: Option<usize>,
    last: std::cell::Cell<Option<(Instant, usize)>>,
}

impl ProgressBar {
    fn new(mode: Progress, budget: Option<usize>) -> Self {
        use std::io::IsTerminal;
        let terminal = std::io::stderr().is_terminal();
        let none = ProgressBar {
            bar: None,
            lines: None,
        };
        match (mode, terminal) {
            (Progress::Never, _) | (Progress::Auto, false) => return none,
            (Progress::Always, false) => {
                return ProgressBar {
                    lines: Some(ProgressLines {
                        started: Instant::now(),
                        budget,
                        last: std::cell::Cell::new(None),
                    }),
                    ..none
                }
            }
            (_, true) => {}
        }
        let bar = match budget {
            Some(b) => indicatif::ProgressBar::new(b as u64),
            None => indicatif::ProgressBar::no_length(),
        };
        bar.set_draw_target(indicatif::ProgressDrawTarget::stderr_with_hz(4));
        let style = indicatif::ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} evaluations, {msg} (eta {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar())
        .progress_chars("=> ");
        bar.set_style(style);
        ProgressBar {
            bar: Some(bar),
            ..none
        }
    }

    fn set(&self, evaluations: usize, best: Option<f64>) {
        let best = match best {
            Some(y) => format!("best {y:.6e}"),
            None => "no result yet".into(),
        };
        if let Some(b) = &self.bar {
            b.set_position(evaluations as u64);
            b.set_message(best);
        } else if let Some(l) = &self.lines {
            let now = Instant::now();
            let due = match l.last.get() {
                None => true,
                Some((at, n)) => n != evaluations && now - at >= LINE_INTERVAL,
            };
            if due {
                l.last.set(Some((now, evaluations)));
                l.print(evaluations, &best);
            }
        }
    }

    fn finish(&self, evaluations: usize, best: Option<f64>) {
        if let Some(b) = &self.bar {
            b.finish();
        } else if let Some(l) = &self.lines {
            if l.last.get().map(|(_, n)| n) != Some(evaluations) {
                let best = best.map_or("no result yet".into(), |y| format!("best {y:.6e}"));
                l.print(evaluations, &best);
            }
        }
    }
}

impl ProgressLines {
    fn print(&self, evaluations: usize, best: &str) {
        let of = self.budget.map_or(String::new(), |b| format!("/{b}"));
        eprintln!(
            "progress: {evaluations}{of} evaluations, {best}, {:.1} s",
            self.started.elapsed().as_secs_f64()
        );
    }
}
