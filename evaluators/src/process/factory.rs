//! The public face of `--exec`: [`ExecFactory`] starts the pool and settles the problem;
//! [`ExecEvaluator`]s are cheap handles onto it, one per engine thread.

use super::child::lock;
use super::config::{ExecConfig, ExecError, Reporter};
use super::pool::{shutdown_workers, Pool, PoolState, Slot};
use super::problem::{check_same_inputs, resolve_problem};
use super::worker::{spawn_worker, SpawnSpec, Worker};
use crate::protocol::{Capabilities, ExecInitializeResult, Software};
use crate::{EvalContext, EvalError, Evaluator, EvaluatorFactory, Job, Problem, Trace};

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::thread;

/// The `--exec` evaluator: a pool of long-lived workers shared by every instance it creates.
pub struct ExecFactory {
    pool: Arc<Pool>,
    evaluator: Option<Software>,
}

impl ExecFactory {
    /// Starts `config.workers` workers, performs the handshake with each, and settles the
    /// problem. Any failure here (command not found, a worker that does not answer, a problem
    /// disagreement) is returned before a single evaluation.
    pub fn start(config: ExecConfig) -> Result<Self, ExecError> {
        if config.command.trim().is_empty() {
            return Err(ExecError::Config("the command is empty".into()));
        }
        if config.workers == 0 {
            return Err(ExecError::Config("need at least one worker".into()));
        }
        if let Some(d) = &config.log_dir {
            std::fs::create_dir_all(d)
                .map_err(|e| ExecError::Config(format!("cannot create {}: {e}", d.display())))?;
        }
        let reporter: Reporter = config
            .reporter
            .clone()
            .unwrap_or_else(|| Arc::new(|m: &str| eprintln!("{m}")));
        let spec = SpawnSpec {
            command: config.command.clone(),
            options: config.options.clone(),
            init_timeout: config.init_timeout,
            log_dir: config.log_dir.clone(),
            working_dir: config.working_dir.clone(),
            reporter,
        };
        let started: Vec<Result<(Arc<Worker>, ExecInitializeResult), String>> =
            thread::scope(|s| {
                let handles: Vec<_> = (0..config.workers)
                    .map(|i| {
                        s.spawn({
                            let spec = &spec;
                            move || spawn_worker(spec, i, 1)
                        })
                    })
                    .collect();
                handles
                    .into_iter()
                    .map(|h| {
                        h.join()
                            .unwrap_or_else(|_| Err("worker start-up panicked".into()))
                    })
                    .collect()
            });
        let mut workers = Vec::new();
        let mut errors = Vec::new();
        for r in started {
            match r {
                Ok(w) => workers.push(w),
                Err(e) => errors.push(e),
            }
        }
        let grace = config.shutdown_grace;
        let abort = |workers: Vec<(Arc<Worker>, ExecInitializeResult)>| {
            shutdown_workers(workers.into_iter().map(|(w, _)| w).collect(), grace);
        };
        if let Some(e) = errors.into_iter().next() {
            abort(workers);
            return Err(ExecError::Start(e));
        }
        let first = workers.first().and_then(|(_, i)| i.problem.as_ref());
        let problem = match resolve_problem(
            config.inputs.as_deref(),
            config.outputs.as_deref(),
            first,
            &config.options,
        ) {
            Ok(p) => p,
            Err(e) => {
                abort(workers);
                return Err(ExecError::Problem(e));
            }
        };
        for (w, init) in workers.iter().skip(1) {
            if let Err(e) = check_same_inputs(&problem.inputs, init.problem.as_ref()) {
                let msg = format!("worker {} disagrees with worker 0: {e}", w.slot);
                abort(workers);
                return Err(ExecError::Problem(msg));
            }
        }
        let caps = workers
            .first()
            .and_then(|(_, i)| i.capabilities.clone())
            .unwrap_or_default();
        let (batch, traces) = match optional_methods(&problem, &caps) {
            Ok(m) => m,
            Err(e) => {
                abort(workers);
                return Err(ExecError::Problem(e));
            }
        };
        let cap = config.max_concurrency.unwrap_or(usize::MAX).max(1);
        let evaluator = workers.first().and_then(|(_, i)| i.evaluator.clone());
        let slots = workers
            .into_iter()
            .map(|(w, init)| Slot {
                worker: Some(w),
                inflight: 0,
                failed_starts: 0,
                retry_at: None,
                capacity: init
                    .capabilities
                    .and_then(|c| c.max_concurrency)
                    .unwrap_or(1)
                    .clamp(1, cap),
                starting: false,
                generation: 1,
            })
            .collect();
        let pool = Pool {
            spec,
            problem: Arc::new(problem),
            batch,
            traces,
            eval_timeout: config.eval_timeout,
            grace,
            cap,
            state: Mutex::new(PoolState {
                slots,
                shut_down: false,
                exclusive_waiting: 0,
            }),
            cond: Condvar::new(),
            auto_trial: AtomicU64::new(0),
        };
        Ok(ExecFactory {
            pool: Arc::new(pool),
            evaluator,
        })
    }

    /// Evaluates through the pool from any thread (the factory is `Sync`); blocks until a
    /// worker has room, then until the result, the timeout or the worker's death.
    pub fn evaluate(&self, x: &[f64], seed: u64, ctx: &EvalContext) -> Result<Vec<f64>, EvalError> {
        self.pool.evaluate(x, seed, *ctx)
    }

    /// The worker's self-description from `initialize`, if it gave one.
    pub fn evaluator_info(&self) -> Option<&Software> {
        self.evaluator.as_ref()
    }

    /// Total requests the pool keeps in flight: the sum of the workers' `max_concurrency`.
    pub fn capacity(&self) -> usize {
        lock(&self.pool.state)
            .slots
            .iter()
            .map(|s| s.capacity)
            .sum()
    }

    /// The process id of each live worker (`None` for a dead one not yet restarted).
    pub fn worker_pids(&self) -> Vec<Option<u32>> {
        self.pool.pids()
    }

    /// Stops every worker (`shutdown`, close stdin, grace, SIGTERM, SIGKILL to the process
    /// group). Later evaluations fail with [`EvalError::Fatal`]. Also done on drop.
    pub fn shutdown(&self) {
        self.pool.shutdown();
    }
}

/// Which optional methods the worker answers (`evaluate_batch`, `trace`), from its
/// capabilities; traces need both `capabilities.traces` and `problem.traces`.
fn optional_methods(problem: &Problem, caps: &Capabilities) -> Result<(bool, bool), String> {
    let batch = caps.batch == Some(true);
    let traces = caps.traces == Some(true);
    match (traces, problem.traces.is_empty()) {
        (true, true) => Err(
            "the worker declares \"capabilities\":{\"traces\":true} but no problem.traces \
             (the names of its columns)"
                .into(),
        ),
        (false, false) => Err(format!(
            "the worker declares problem.traces ({}) but not \"capabilities\":{{\"traces\":true}}",
            problem
                .traces
                .iter()
                .map(|t| t.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )),
        _ => Ok((batch, traces)),
    }
}

impl Drop for ExecFactory {
    fn drop(&mut self) {
        self.pool.shutdown();
    }
}

impl EvaluatorFactory for ExecFactory {
    fn problem(&self) -> &Problem {
        &self.pool.problem
    }

    fn interrupt(&self) {
        self.pool.shutdown();
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        Ok(Box::new(ExecEvaluator {
            pool: self.pool.clone(),
        }))
    }

    fn max_parallel(&self) -> usize {
        self.capacity()
    }

    fn native_batch(&self) -> bool {
        self.pool.batch
    }
}

/// A handle onto an [`ExecFactory`]'s pool; as many as there are engine threads.
pub struct ExecEvaluator {
    pool: Arc<Pool>,
}

impl Evaluator for ExecEvaluator {
    fn problem(&self) -> &Problem {
        &self.pool.problem
    }

    /// Without a context, trials are numbered by the pool in call order, replicate 0.
    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let trial = self.pool.auto_trial.fetch_add(1, Ordering::Relaxed);
        self.pool.evaluate(
            x,
            seed,
            EvalContext {
                trial,
                replicate: 0,
            },
        )
    }

    fn evaluate_ctx(
        &mut self,
        x: &[f64],
        seed: u64,
        ctx: &EvalContext,
    ) -> Result<Vec<f64>, EvalError> {
        self.pool.evaluate(x, seed, *ctx)
    }

    /// One `evaluate_batch` request when the worker declares `capabilities.batch`, else one
    /// `evaluate` per job.
    fn evaluate_batch(&mut self, jobs: &[Job<'_>]) -> Vec<Result<Vec<f64>, EvalError>> {
        self.pool.evaluate_batch(jobs)
    }

    fn native_batch(&self) -> bool {
        self.pool.batch
    }

    /// A `trace` request when the worker declares `capabilities.traces`.
    fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        self.pool.trace(x, seed, every)
    }
}
