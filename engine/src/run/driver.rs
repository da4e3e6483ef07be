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

use super::files::{CHECKPOINT_FILE, JOURNAL_FILE};
use super::state::RunState;
use super::summary::{best_y, summary, Summary};
use crate::checkpoint::{self, CheckpointError};
use crate::journal::{Journal, JournalError, Record, ReplicateRecord, ResultRecord};
use crate::optimizer::{replicate_seed, Asked, Optimizer, Origin, Outcome, Phase, Status};
use crate::progress::{Progress, Snapshot};
use krigopt_evaluators::{EvalContext, EvalError, Evaluator, EvaluatorFactory};
use std::collections::BTreeMap;
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// How the loop runs; none of this changes which trials are proposed.
#[derive(Clone, Debug)]
pub struct RunOptions {
    pub workers: usize,
    pub out_dir: PathBuf,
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
    progress: &dyn Progress,
) -> Result<Summary, RunError> {
    let started = Instant::now();
    let journal_path = opts.out_dir.join(JOURNAL_FILE);
    let ckpt_path = opts.out_dir.join(CHECKPOINT_FILE);
    let mut journal = Journal::open(&journal_path)?;
    let workers = opts.workers.max(1).min(factory.max_parallel().max(1));
    let budget = state.optimizer.config().budget;
    let snapshot = |opt: &Optimizer| Snapshot {
        evaluations: opt.evaluations(),
        budget,
        best: best_y(opt),
    };
    progress.update(&snapshot(&state.optimizer));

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
                progress.update(&snapshot(&state.optimizer));
            }
        }
        drop(job_tx);
        progress.finish(&snapshot(&state.optimizer));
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
        origin: t
            .as_ref()
            .map_or(Origin::Strategy, |t| t.origin)
            .name()
            .into(),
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
