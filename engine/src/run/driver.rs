//! The driver loop of `krigopt run`: optimizer + evaluator, parallel workers, repeats, the
//! journal, `trials.csv`, checkpoints and progress.
//!
//! **Dispatch** (docs/cli.md, "Determinism"):
//!
//! - [`Dispatch::Batch`] (the default) asks in a fixed pattern that does not depend on timing:
//!   the whole initial design at once, then batches of `batch` points (by default as many as
//!   there are evaluations in flight, so every worker is busy), the next batch asked when the
//!   last one is told. Results are told in trial order. So the same seed and the same
//!   `config.toml` give the same trials whatever the machine's speed; workers only change the
//!   wall time.
//! - [`Dispatch::Async`] keeps every worker busy: when a trial's replicates are all in, it is
//!   told at once and one new point is asked (the pending points repel it and enter the kriging
//!   believer). Throughput over bit-reproducibility: which results are in when a point is asked
//!   depends on timing.
//!
//! **Replicates**: each replicate is one job for the next free worker, except when the evaluator
//! has a native batch ([`EvaluatorFactory::native_batch`]: a plugin with the ABI 1.1 batch entry,
//! an exec worker with `capabilities.batch`) and a trial has several replicates: then the trial's
//! replicates go to one worker as one [`Evaluator::evaluate_batch`] call (the microgrid runs
//! them in SIMD lanes). The seeds are the same `replicate_seed(run seed, trial, r)` and each
//! result equals the single call's, so the journal's values are the same either way; only the
//! replicates' `wall_time` differs (a batch's time is split evenly over its replicates). In
//! async dispatch one trial then fills one evaluation slot, not `repeats` of them.
//!
//! **Failing fast**: a run stops (exit status 1) after `max_consecutive_failures` trials in a
//! row failed with the same message (a broken worker, a missing input file), instead of
//! spending the budget on failures; the trials in flight are left pending for `--resume`.
//!
//! After every ask and every told result the checkpoint is rewritten atomically (and the journal
//! gets the trial's records); a killed run resumes from the checkpoint, re-telling from the
//! journal any result the checkpoint missed and evaluating pending trials again with the same x
//! and seeds.

use super::files::{CHECKPOINT_FILE, JOURNAL_FILE};
use super::state::{Dispatch, RunState};
use super::summary::{best_y, feasibility, summary, Summary};
use super::trial::{Combined, ReplicateOutcome};
use super::trials_csv::TrialsCsv;
use crate::checkpoint::{self, CheckpointError};
use crate::journal::{
    Journal, JournalError, RecommendationRecord, Record, ReevaluationRecord, ReplicateRecord,
    ResultRecord,
};
use crate::optimizer::{replicate_seed, Asked, Optimizer, Origin, Outcome, Phase, Status};
use crate::params::Params;
use crate::progress::{Progress, Snapshot, Waiting};
use krigopt_evaluators::{EvalContext, EvalError, Evaluator, EvaluatorFactory, Job as BatchJob};
use std::collections::{BTreeMap, VecDeque};
use std::path::PathBuf;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// How the loop runs; none of this changes which trials are proposed.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Evaluations in flight at most (one per worker, or what an exec pool takes).
    pub workers: usize,
    pub out_dir: PathBuf,
    /// Where exec workers' stderr goes, named in failure messages.
    pub log_dir: Option<PathBuf>,
    /// At the end, evaluate the recommended trial again with this many fresh seeds
    /// ([`super::reevaluate`]; 0: not).
    pub reevaluate_best: usize,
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
    /// The evaluator can no longer run or broke its protocol: the run stopped at once.
    #[error("{0}")]
    EvaluatorStopped(String),
    #[error("{0}")]
    Inconsistent(String),
    #[error("interrupted by {}", crate::interrupt::name(*signal))]
    Interrupted { signal: i32 },
    /// Trials kept failing the same way: the evaluator is broken, not the points.
    #[error("{count} trials in a row failed with the same error; the run stopped (trials in flight are left pending):\n  trial {first_trial}: {message}{}{}", advice.map_or(String::new(), |a| format!("\n  {a}")), hint(logs))]
    RepeatedFailure {
        count: usize,
        first_trial: u64,
        message: String,
        /// What the failure usually means, when it is a known trap.
        advice: Option<&'static str>,
        logs: Option<PathBuf>,
    },
}

/// The known trap behind a streak of failures. Timeouts of a line-protocol worker (an exec
/// worker: the run has a workers' log folder) are most often a reply that was written but
/// never flushed, which looks exactly like a slow evaluation from the outside.
fn advice(timed_out: bool, line_worker: bool) -> Option<&'static str> {
    (timed_out && line_worker).then_some(
        "if the worker had finished, its reply may be stuck in its output buffer: flush stdout \
         after every line (Python: print(..., flush=True); C: fflush(stdout))",
    )
}

/// The workers' log folder, when the run has one and it exists (only exec workers write there).
fn log_folder(opts: &RunOptions) -> Option<PathBuf> {
    opts.log_dir.clone().filter(|d| d.is_dir())
}

fn hint(logs: &Option<PathBuf>) -> String {
    match logs {
        Some(dir) => format!("\n  the evaluator's stderr is in {}", dir.display()),
        None => String::new(),
    }
}

/// Work for one worker: one replicate of a trial, or (native batch) all of a trial's
/// replicates as (replicate, seed) pairs, evaluated in one call.
struct Job {
    trial: u64,
    replicates: Vec<(u64, u64)>,
    x: Vec<f64>,
}

struct JobResult {
    trial: u64,
    outcome: ReplicateOutcome,
}

/// A trial whose replicates are being evaluated.
struct InFlight {
    asked: Asked,
    results: Vec<Option<ReplicateOutcome>>,
    started: Instant,
}

impl InFlight {
    fn complete(&self) -> bool {
        self.results.iter().all(Option::is_some)
    }
}

/// Consecutive failed trials with the same message (digits ignored, so "worker 3 died" and
/// "worker 4 died" count as one cause): the sign of a broken evaluator rather than of bad
/// points. Failures of design points after the evaluator has worked once do not count: a
/// design is ordered (a Latin hypercube's rows by their first input), so a simulator that
/// fails in one region of the box fails several design points in a row, and that is the data
/// the run exists to find, not a broken worker.
#[derive(Default)]
struct Streak {
    count: usize,
    first_trial: u64,
    message: String,
    key: String,
    /// Whether any trial has succeeded.
    worked: bool,
    /// Whether the streak's first trial failed by a timeout.
    timed_out: bool,
}

fn failure_key(m: &str) -> String {
    let mut out = String::with_capacity(m.len());
    let mut in_digits = false;
    for c in m.chars() {
        if c.is_ascii_digit() {
            if !in_digits {
                out.push('#');
            }
            in_digits = true;
        } else {
            out.push(c);
            in_digits = false;
        }
    }
    out
}

impl Streak {
    /// The streak at the end of the trials told so far (a resumed run continues it).
    fn of(opt: &Optimizer) -> Streak {
        let mut s = Streak::default();
        for t in opt.trials() {
            s.observe(t.id, &t.status, t.origin);
        }
        s
    }

    fn observe(&mut self, trial: u64, status: &Status, origin: Origin) {
        match status {
            Status::Failed { .. } if self.worked && origin.is_design() => {}
            Status::Failed { message } => {
                let key = failure_key(message);
                if self.count > 0 && key == self.key {
                    self.count += 1;
                } else {
                    *self = Streak {
                        count: 1,
                        first_trial: trial,
                        message: message.clone(),
                        key,
                        worked: self.worked,
                        timed_out: false,
                    };
                }
            }
            Status::Ok { .. } => {
                *self = Streak {
                    worked: true,
                    ..Streak::default()
                }
            }
            Status::Pending => {}
        }
    }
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
    let problem = factory.problem();
    let input_names: Vec<String> = problem.inputs.iter().map(|i| i.name.clone()).collect();
    let csv = TrialsCsv::new(&opts.out_dir, &input_names, &state.outputs)
        .objective(state.optimizer.config().roles.objective())
        .constrained(state.optimizer.constrained());
    let workers = opts.workers.max(1).min(factory.max_parallel().max(1));
    // A trial's replicates as one batch call when the evaluator does better than a loop.
    let batch_replicates = factory.native_batch() && state.repeats > 1;
    let mut streak = Streak::of(&state.optimizer);
    let budget = state.optimizer.config().budget;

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
    let ctx = Ctx {
        csv: &csv,
        input_names: &input_names,
        started,
    };

    let finished = std::thread::scope(|scope| -> Result<Summary, RunError> {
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
        let mut queue: VecDeque<Asked> = state.optimizer.pending_trials().into();
        let snapshot = |opt: &Optimizer, inflight: &BTreeMap<u64, InFlight>| Snapshot {
            evaluations: opt.evaluations(),
            budget,
            best: best_y(opt),
            in_flight: inflight.len(),
            waiting: inflight.values().next().map(|f| Waiting {
                trial: f.asked.trial,
                seconds: f.started.elapsed().as_secs_f64(),
            }),
            restarts: opt.restarts(),
            phase: opt.phase(),
        };
        progress.update(&snapshot(&state.optimizer, &inflight));
        loop {
            if queue.is_empty() {
                let elapsed = state.elapsed_before + started.elapsed().as_secs_f64();
                let asked = next_asks(state, &inflight, workers, batch_replicates, elapsed);
                if !asked.is_empty() {
                    // The new pending trials go into the checkpoint before they are evaluated,
                    // so a crash after their journal records still lets the resume tell them
                    // from the journal instead of evaluating them again.
                    checkpoint::save(&*state, &ckpt_path)?;
                    queue.extend(asked);
                }
            }
            for asked in queue.drain(..) {
                let run_seed = state.optimizer.config().seed;
                let replicates: Vec<(u64, u64)> = (0..state.repeats as u64)
                    .map(|r| (r, replicate_seed(run_seed, asked.trial, r)))
                    .collect();
                let jobs: Vec<Job> = if batch_replicates {
                    vec![Job {
                        trial: asked.trial,
                        replicates,
                        x: asked.x.clone(),
                    }]
                } else {
                    replicates
                        .into_iter()
                        .map(|rs| Job {
                            trial: asked.trial,
                            replicates: vec![rs],
                            x: asked.x.clone(),
                        })
                        .collect()
                };
                for job in jobs {
                    if job_tx.send(job).is_err() {
                        return Err(RunError::Evaluator("all workers stopped".into()));
                    }
                }
                let results = (0..state.repeats).map(|_| None).collect();
                inflight.insert(
                    asked.trial,
                    InFlight {
                        asked,
                        results,
                        started: Instant::now(),
                    },
                );
            }
            if inflight.is_empty() {
                break;
            }
            let res = loop {
                if let Some(signal) = crate::interrupt::received() {
                    factory.interrupt();
                    drop(job_tx);
                    tell_what_finished(state, &mut inflight, &res_rx, &mut journal, &ctx)?;
                    checkpoint::save(&*state, &ckpt_path)?;
                    return Err(RunError::Interrupted { signal });
                }
                match res_rx.recv_timeout(Duration::from_millis(100)) {
                    Ok(r) => break r,
                    Err(mpsc::RecvTimeoutError::Timeout) => {
                        progress.update(&snapshot(&state.optimizer, &inflight));
                    }
                    Err(mpsc::RecvTimeoutError::Disconnected) => {
                        return Err(RunError::Evaluator("all workers stopped".into()))
                    }
                }
            };
            match &res.outcome.outcome {
                // Not told: the trial stays pending in the checkpoint for a resume.
                Err(EvalError::Unavailable(m)) => {
                    return Err(RunError::EvaluatorStopped(format!(
                        "trial {}: {m}; the run stopped (the trials in flight are left \
                         pending){}",
                        res.trial,
                        hint(&log_folder(opts))
                    )))
                }
                Err(EvalError::Protocol(m)) => {
                    return Err(RunError::EvaluatorStopped(format!(
                        "trial {}: {m}\n  a malformed result is a bug in the evaluator: the \
                         run stopped at once (the trials in flight are left pending; fix the \
                         evaluator, then `--resume`){}",
                        res.trial,
                        hint(&log_folder(opts))
                    )))
                }
                _ => {}
            }
            if let Some(f) = inflight.get_mut(&res.trial) {
                let slot = res.outcome.replicate as usize;
                f.results[slot] = Some(res.outcome);
            }
            // Batch: tell, in trial order, every trial whose replicates are all in. Async: tell
            // every complete trial at once.
            let ready: Vec<u64> = match state.dispatch {
                Dispatch::Batch => inflight
                    .iter()
                    .take_while(|(_, f)| f.complete())
                    .map(|(t, _)| *t)
                    .collect(),
                Dispatch::Async => inflight
                    .iter()
                    .filter(|(_, f)| f.complete())
                    .map(|(t, _)| *t)
                    .collect(),
            };
            for trial in ready {
                let Some(done) = inflight.remove(&trial) else {
                    continue;
                };
                let timed_out = done
                    .results
                    .iter()
                    .flatten()
                    .any(|r| matches!(r.outcome, Err(EvalError::Timeout(_))));
                tell_trial(state, done, &mut journal, &ctx)?;
                checkpoint::save(&*state, &ckpt_path)?;
                if let Some(t) = state.optimizer.trial(trial) {
                    streak.observe(trial, &t.status, t.origin);
                    if streak.count == 1 {
                        streak.timed_out = timed_out;
                    }
                }
                let limit = state.max_consecutive_failures;
                if limit > 0 && streak.count >= limit {
                    factory.interrupt();
                    let logs = log_folder(opts);
                    return Err(RunError::RepeatedFailure {
                        count: streak.count,
                        first_trial: streak.first_trial,
                        message: streak.message.clone(),
                        advice: advice(streak.timed_out, logs.is_some()),
                        logs,
                    });
                }
                progress.update(&snapshot(&state.optimizer, &inflight));
            }
        }
        drop(job_tx);
        progress.finish(&snapshot(&state.optimizer, &inflight));
        let records = result_records(&journal_path)?;
        Ok(summary(state, started, &opts.out_dir, problem, &records))
    })?;
    finish(state, factory, opts, &mut journal, finished, workers)
}

/// What follows the last trial: the recommendation goes into the journal (when the model
/// gives one), and `[run] reevaluate_best` evaluates it again once the run has stopped.
fn finish(
    state: &RunState,
    factory: &dyn EvaluatorFactory,
    opts: &RunOptions,
    journal: &mut Journal,
    mut summary: Summary,
    workers: usize,
) -> Result<Summary, RunError> {
    let opt = &state.optimizer;
    if summary.best_predicted.is_some() {
        journal.append(&[Record::Recommendation(RecommendationRecord {
            evaluations: opt.evaluations(),
            best_observed: summary.best.as_ref().map(|b| b.trial),
            best_observed_y: summary.best.as_ref().map(|b| b.y),
            best_predicted: summary.best_predicted.clone(),
        })])?;
    }
    let stopped = summary.stop_reason.is_some() && opt.pending().is_empty();
    if opts.reevaluate_best == 0 || !stopped {
        return Ok(summary);
    }
    let target = match (&summary.best_predicted, &summary.best) {
        (Some(p), _) => (p.trial, p.x.clone(), "best_predicted"),
        (None, Some(b)) => (b.trial, b.x.clone(), "best_observed"),
        (None, None) => return Ok(summary),
    };
    let done: Vec<ReevaluationRecord> =
        crate::journal::read_noting_skipped(&opts.out_dir.join(JOURNAL_FILE))?
            .0
            .into_iter()
            .filter_map(|r| match r {
                Record::Reevaluation(r) => Some(r),
                _ => None,
            })
            .collect();
    summary.reevaluation = Some(super::reevaluate::reevaluate(
        state,
        factory,
        journal,
        &done,
        (target.0, &target.1, target.2),
        opts.reevaluate_best,
        workers,
    )?);
    Ok(summary)
}

/// The journal's result records, in the order they were written.
pub fn result_records(path: &std::path::Path) -> Result<Vec<ResultRecord>, RunError> {
    Ok(crate::journal::read_noting_skipped(path)?
        .0
        .into_iter()
        .filter_map(|r| match r {
            Record::Result(r) => Some(r),
            _ => None,
        })
        .collect())
}

/// What `tell_trial` needs besides the state.
struct Ctx<'a> {
    csv: &'a TrialsCsv,
    input_names: &'a [String],
    started: Instant,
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
    ctx: &Ctx<'_>,
) -> Result<(), RunError> {
    // Every worker thread drops its sender when it stops, which ends this loop.
    while let Ok(res) = res_rx.recv() {
        if let Some(f) = inflight.get_mut(&res.trial) {
            let slot = res.outcome.replicate as usize;
            f.results[slot] = Some(res.outcome);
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
        tell_trial(state, entry.remove(), journal, ctx)?;
    }
    Ok(())
}

/// The next trials to evaluate. Batch: the whole remaining design at once, then `batch`
/// points, each time the previous batch is told. Async: the design at once, then one point for
/// every free slot (a trial takes `repeats` slots, or one when its replicates go as one batch).
fn next_asks(
    state: &mut RunState,
    inflight: &BTreeMap<u64, InFlight>,
    capacity: usize,
    batch_replicates: bool,
    elapsed: f64,
) -> Vec<Asked> {
    let opt = &mut state.optimizer;
    // The budget or a stopping rule: no new trial (those in flight still finish).
    if opt.stopped(elapsed) {
        return Vec::new();
    }
    let design = opt.phase() == Phase::InitialDesign || opt.design_remaining() > 0;
    if design {
        // A restart's design waits until the trials before it are told (its points do not
        // depend on them, but the asks after it do).
        if !inflight.is_empty() && opt.design_remaining() == 0 {
            return Vec::new();
        }
        return opt.ask(opt.design_remaining().max(1));
    }
    match state.dispatch {
        Dispatch::Batch => {
            if !inflight.is_empty() {
                return Vec::new();
            }
            let n = opt.natural_batch().unwrap_or(state.batch).max(1);
            opt.ask(n)
        }
        Dispatch::Async => {
            // Enough trials that every evaluation slot is busy.
            let per_trial = if batch_replicates {
                1
            } else {
                state.repeats.max(1)
            };
            let slots = capacity.div_ceil(per_trial).max(1);
            let want = match opt.natural_batch() {
                Some(g) if inflight.is_empty() => g,
                Some(_) => 0,
                None => slots.saturating_sub(inflight.len()),
            };
            if want == 0 {
                return Vec::new();
            }
            opt.ask(want)
        }
    }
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
        let outcomes = evaluate_job(instance.as_mut(), &job);
        if outcomes
            .iter()
            .any(|o| matches!(o, Err(EvalError::Fatal(_))))
        {
            // The instance is unusable: replace it (the failed evaluations stay failed).
            if let Ok(fresh) = factory.create() {
                instance = fresh;
            }
        }
        // A batch's time, split evenly over its replicates.
        let wall_time = t.elapsed().as_secs_f64() / job.replicates.len().max(1) as f64;
        for (&(replicate, seed), outcome) in job.replicates.iter().zip(outcomes) {
            let r = JobResult {
                trial: job.trial,
                outcome: ReplicateOutcome {
                    replicate,
                    seed,
                    outcome,
                    wall_time,
                },
            };
            if results.send(r).is_err() {
                return;
            }
        }
    }
}

/// The outcomes of a job's replicates, in order: one `evaluate_ctx`, or one `evaluate_batch`
/// for several. A panicking evaluator (a bug in a built-in or host) must not lose the job (the
/// main loop waits for every replicate): each replicate becomes a failed evaluation, and the
/// worker makes a fresh instance.
fn evaluate_job(instance: &mut dyn Evaluator, job: &Job) -> Vec<Result<Vec<f64>, EvalError>> {
    let n = job.replicates.len();
    let ctx = |replicate: u64| EvalContext {
        trial: job.trial,
        replicate: replicate as u32,
    };
    let run = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match job.replicates[..] {
        [(r, seed)] => vec![instance.evaluate_ctx(&job.x, seed, &ctx(r))],
        _ => {
            let batch: Vec<BatchJob<'_>> = job
                .replicates
                .iter()
                .map(|&(r, seed)| BatchJob {
                    x: &job.x,
                    seed,
                    ctx: ctx(r),
                })
                .collect();
            instance.evaluate_batch(&batch)
        }
    }));
    match run {
        Ok(v) if v.len() == n => v,
        Ok(v) => (0..n)
            .map(|_| {
                Err(EvalError::Fatal(format!(
                    "the evaluator returned {} results for a batch of {n}",
                    v.len()
                )))
            })
            .collect(),
        Err(p) => {
            let msg = p
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            (0..n)
                .map(|_| Err(EvalError::Fatal(format!("the evaluator panicked: {msg}"))))
                .collect()
        }
    }
}

/// Combines a trial's replicates, tells the optimizer and appends the journal records and the
/// `trials.csv` row.
fn tell_trial(
    state: &mut RunState,
    done: InFlight,
    journal: &mut Journal,
    ctx: &Ctx<'_>,
) -> Result<(), RunError> {
    let replicates: Vec<ReplicateOutcome> = done.results.into_iter().flatten().collect();
    let objective = state.optimizer.config().roles.objective();
    let combined = Combined::of(&replicates, &state.outputs, objective);
    let mut records = Vec::with_capacity(replicates.len() + 1);
    for r in &replicates {
        let (status, y, outputs, message) = match r.value(&state.outputs, objective) {
            Ok((y, o)) => ("ok", Some(y), o.0.into_iter().collect(), None),
            Err(m) => ("failed", None, BTreeMap::new(), Some(m)),
        };
        records.push(Record::Replicate(ReplicateRecord {
            trial: done.asked.trial,
            replicate: r.replicate,
            x: done.asked.x.clone(),
            seed: r.seed,
            status: status.into(),
            y,
            outputs,
            message,
            wall_time: r.wall_time,
        }));
    }
    let trial = done.asked.trial;
    // Every output goes to the optimizer (the constraints' values among them); the
    // objective's value is the same mean as `combined.y`.
    let outcome = match (
        &combined.failure,
        combined.values(&state.outputs, objective),
    ) {
        (Some(m), _) => Outcome::Failed(m.clone()),
        (None, Some(values)) => Outcome::Outputs(values),
        (None, None) => Outcome::Failed("no replicate was evaluated".into()),
    };
    // The mean of k replicates has the variance s²/k: measured noise, for the nugget mode
    // `replicates` and best_predicted. One replicate measures nothing.
    let y_var = combined
        .y
        .filter(|_| replicates.len() > 1)
        .map(|s| s.std * s.std / replicates.len() as f64);
    state
        .optimizer
        .tell_with_variance(trial, outcome, y_var)
        .map_err(|e| RunError::Inconsistent(format!("telling trial {trial}: {e}")))?;
    let t = state.optimizer.trial(trial).cloned();
    let (status, y, message) = match t.as_ref().map(|t| &t.status) {
        Some(Status::Ok { y }) => ("ok", Some(*y), None),
        Some(Status::Failed { message }) => ("failed", None, Some(message.clone())),
        _ => ("pending", None, None),
    };
    let outputs = match y {
        Some(_) => combined.output_means().0.into_iter().collect(),
        None => BTreeMap::new(),
    };
    let diagnostics = t
        .as_ref()
        .and_then(|t| serde_json::from_str(&t.diagnostics).ok())
        .unwrap_or(serde_json::Value::Null);
    let result = ResultRecord {
        trial,
        x: done.asked.x.clone(),
        params: Params::zip(ctx.input_names, &done.asked.x),
        seed: done.asked.seed,
        origin: t
            .as_ref()
            .map_or(Origin::Strategy, |t| t.origin)
            .name()
            .into(),
        status: status.into(),
        y,
        y_std: y.and(combined.y.map(|s| s.std)),
        y_var: t.as_ref().and_then(|t| t.y_var),
        outputs,
        message,
        replicates: state.repeats as u64,
        wall_time: combined.wall_time,
        evaluations: state.optimizer.evaluations(),
        best_y: best_y(&state.optimizer),
        feasible: feasibility(&state.optimizer, trial),
        elapsed: state.elapsed_before + ctx.started.elapsed().as_secs_f64(),
        diagnostics,
    };
    records.push(Record::Result(result.clone()));
    journal.append(&records)?;
    ctx.csv.append(&result).map_err(|source| RunError::Io {
        path: ctx.csv.path().to_path_buf(),
        source,
    })?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A worker that never works stops the run however the failures fall; once it has worked,
    /// failures in a row count only among the strategy's points (a design is ordered, so a
    /// region where the simulator fails fails design points in a row).
    #[test]
    fn streaks_count_a_broken_evaluator_not_a_failing_region() {
        let fail = |m: &str| Status::Failed {
            message: m.to_string(),
        };
        let mut s = Streak::default();
        for t in 0..5 {
            s.observe(t, &fail(&format!("worker {t} died")), Origin::Design);
        }
        assert_eq!((s.count, s.first_trial), (5, 0));
        let mut s = Streak::default();
        s.observe(0, &Status::Ok { y: 1.0 }, Origin::Design);
        for t in 1..8 {
            s.observe(t, &fail("diverged"), Origin::Design);
        }
        assert_eq!(s.count, 0, "design failures after a success do not count");
        for t in 8..11 {
            s.observe(t, &fail("diverged"), Origin::Strategy);
        }
        s.observe(11, &fail("another cause"), Origin::Strategy);
        assert_eq!((s.count, s.first_trial), (1, 11));
        s.observe(12, &Status::Ok { y: 0.5 }, Origin::Strategy);
        assert_eq!(s.count, 0);
    }

    #[test]
    fn failure_keys_ignore_numbers_but_not_words() {
        assert_eq!(
            failure_key("worker 3 died after 12.5 s"),
            failure_key("worker 10 died after 0.25 s")
        );
        assert_ne!(failure_key("worker died"), failure_key("solver diverged"));
    }
}
