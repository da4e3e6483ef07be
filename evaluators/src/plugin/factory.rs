//! The [`Evaluator`] face of a plugin: [`PluginFactory`] for one library and config, and
//! [`PluginEvaluator`], which recreates its instance after a fatal error.

use super::backend::{Backend, SendInstance, ThreadInstance};
use super::batch::{owned_jobs, JobOutcome};
use super::error::PluginError;
use super::info::PluginInfo;
use super::instance::RawInstance;
use super::library::{open, PluginLibrary};
use crate::{EvalError, Evaluator, EvaluatorFactory, Job, Problem, Trace};
use serde_json::Value;
use std::ffi::CString;
use std::fmt;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// Opens `spec` (NAME or PATH) and makes a factory for `config` (JSON object text, "" →
/// defaults): what `--plugin SPEC` with an `[evaluator]` config needs.
pub fn factory(spec: &str, config: &str) -> Result<PluginFactory, PluginError> {
    open(spec)?.factory(config)
}

impl PluginLibrary {
    /// A factory of evaluator instances for `config`. Describes the problem and creates a first
    /// instance right away, so config errors surface here with the plugin's message.
    pub fn factory(&'static self, config: &str) -> Result<PluginFactory, PluginError> {
        let described = self.describe(config)?;
        let c_config = Arc::new(self.config_cstring(config)?);
        let problem = Arc::new(described.problem);
        let factory = PluginFactory {
            lib: self,
            config: c_config,
            json: described.json,
            problem,
            next_seed: AtomicU64::new(0),
            spare: Mutex::new(None),
        };
        let first = factory.new_evaluator()?;
        *factory.spare.lock().unwrap_or_else(|p| p.into_inner()) = Some(first);
        Ok(factory)
    }
}

/// Builds [`PluginEvaluator`]s for one library and config.
pub struct PluginFactory {
    lib: &'static PluginLibrary,
    config: Arc<CString>,
    json: Value,
    problem: Arc<Problem>,
    /// Seeds passed to `create`: 0, 1, 2, ... in creation order (instances draw evaluation
    /// randomness from evaluate's seed, so this only matters for per-instance set-up).
    next_seed: AtomicU64,
    /// The instance made by [`PluginLibrary::factory`] to check the config, handed out first.
    spare: Mutex<Option<PluginEvaluator>>,
}

impl fmt::Debug for PluginFactory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("PluginFactory")
            .field("plugin", &self.lib.info)
            .finish_non_exhaustive()
    }
}

impl PluginFactory {
    pub fn library(&self) -> &'static PluginLibrary {
        self.lib
    }

    pub fn info(&self) -> &PluginInfo {
        &self.lib.info
    }

    /// The description JSON as the plugin wrote it (for the run record and `plugin info`).
    pub fn description_json(&self) -> &Value {
        &self.json
    }

    /// A new concrete evaluator (the spare one first).
    pub fn new_evaluator(&self) -> Result<PluginEvaluator, PluginError> {
        if let Some(e) = self.spare.lock().unwrap_or_else(|p| p.into_inner()).take() {
            return Ok(e);
        }
        let mut e = PluginEvaluator {
            lib: self.lib,
            config: Arc::clone(&self.config),
            problem: Arc::clone(&self.problem),
            seed: self.next_seed.fetch_add(1, Ordering::Relaxed),
            backend: None,
            recreations: 0,
        };
        e.backend = Some(e.make_backend()?);
        Ok(e)
    }
}

impl EvaluatorFactory for PluginFactory {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError> {
        self.new_evaluator()
            .map(|e| Box::new(e) as Box<dyn Evaluator>)
            .map_err(|e| EvalError::Fatal(e.to_string()))
    }

    fn max_parallel(&self) -> usize {
        if self.lib.info.parallel() {
            usize::MAX
        } else {
            1
        }
    }

    fn native_batch(&self) -> bool {
        self.lib.info.batch
    }
}

/// One plugin instance behind the [`Evaluator`] trait. After a `KRIGOPT_FATAL` (a caught panic
/// or exception in the plugin) it destroys the instance and creates a new one on the next call,
/// so the caller sees [`EvalError::Fatal`] once and can keep evaluating.
pub struct PluginEvaluator {
    lib: &'static PluginLibrary,
    config: Arc<CString>,
    problem: Arc<Problem>,
    seed: u64,
    backend: Option<Backend>,
    recreations: u64,
}

impl PluginEvaluator {
    fn make_backend(&self) -> Result<Backend, PluginError> {
        if self.lib.info.instance_send() {
            let raw = RawInstance::create(self.lib, &self.config, self.seed, &self.problem)?;
            Ok(Backend::Direct(SendInstance(raw)))
        } else {
            let t = ThreadInstance::spawn(
                self.lib,
                Arc::clone(&self.config),
                self.seed,
                Arc::clone(&self.problem),
            )?;
            Ok(Backend::Thread(t))
        }
    }

    /// How many times the instance was recreated after a fatal error.
    pub fn recreations(&self) -> u64 {
        self.recreations
    }
}

impl PluginEvaluator {
    /// The live instance, recreated first if a fatal error destroyed it.
    fn backend(&mut self) -> Result<&mut Backend, EvalError> {
        if self.backend.is_none() {
            let b = self.make_backend().map_err(|e| {
                EvalError::Fatal(format!(
                    "cannot recreate the instance after a fatal error: {e}"
                ))
            })?;
            self.recreations += 1;
            self.backend = Some(b);
        }
        self.backend
            .as_mut()
            .ok_or_else(|| EvalError::Fatal("no instance".into()))
    }
}

impl Evaluator for PluginEvaluator {
    fn problem(&self) -> &Problem {
        &self.problem
    }

    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let r = self.backend()?.evaluate(x, seed);
        if matches!(r, Err(EvalError::Fatal(_))) {
            // Destroy now (the plugin said the instance is unusable); recreate lazily so the
            // cost falls on the next call and a failing create is reported there.
            self.backend = None;
        }
        r
    }

    /// One `evaluate_batch` call where the negotiated table offers it, else the loop of single
    /// calls; either way each result equals [`Evaluator::evaluate`]'s. Jobs with the wrong
    /// number of inputs fail on their own without reaching the plugin, and the jobs the batch
    /// could not settle (those after a fatal job, or all of a refused call) are evaluated again
    /// singly, recreating the instance first where it was lost (src/plugin/batch.rs).
    fn evaluate_batch(&mut self, jobs: &[Job<'_>]) -> Vec<Result<Vec<f64>, EvalError>> {
        let n_in = self.problem.dim();
        if !self.lib.info.batch {
            return jobs.iter().map(|j| self.evaluate(j.x, j.seed)).collect();
        }
        let (good, bad): (Vec<usize>, Vec<usize>) =
            (0..jobs.len()).partition(|&k| jobs[k].x.len() == n_in);
        let mut results: Vec<Option<Result<Vec<f64>, EvalError>>> =
            (0..jobs.len()).map(|_| None).collect();
        for k in bad {
            results[k] = Some(Err(EvalError::Failed(format!(
                "plugin {} expects {n_in} inputs, got {}",
                self.lib.info.name,
                jobs[k].x.len()
            ))));
        }
        let batch: Vec<Job<'_>> = good.iter().map(|&k| jobs[k]).collect();
        let outcome = match self.backend() {
            Ok(b) => b.evaluate_batch(owned_jobs(&batch)),
            Err(e) => {
                return results
                    .into_iter()
                    .map(|r| r.unwrap_or_else(|| Err(e.clone())))
                    .collect()
            }
        };
        if outcome.instance_lost {
            self.backend = None;
        }
        for (&k, o) in good.iter().zip(outcome.jobs) {
            results[k] = Some(match o {
                JobOutcome::Done(r) => r,
                JobOutcome::Rerun => self.evaluate(jobs[k].x, jobs[k].seed),
            });
        }
        results
            .into_iter()
            .map(|r| r.unwrap_or_else(|| Err(EvalError::Fatal("a batch job got no result".into()))))
            .collect()
    }

    fn native_batch(&self) -> bool {
        self.lib.info.batch
    }

    /// The plugin's `trace` entry (ABI 1.1) for the traces its description declares; `every`
    /// counts the plugin's own samples (the microgrid: accepted 0.01 s steps).
    fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        if self.problem.traces.is_empty() {
            return Err(EvalError::Failed(format!(
                "plugin {} records no traces (its description declares none{})",
                self.lib.info.name,
                if self.lib.info.abi_minor == 0 {
                    ", or it was loaded as ABI 1.0"
                } else {
                    ""
                }
            )));
        }
        let r = self.backend()?.trace(x, seed, every);
        if matches!(r, Err(EvalError::Fatal(_))) {
            self.backend = None;
        }
        r
    }
}
