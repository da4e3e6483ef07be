//! The [`Plugin`] trait a Rust plugin implements, and the types its methods take and return.

use crate::description::Description;
use crate::ffi::{KRIGOPT_FLAG_INSTANCES_PARALLEL, KRIGOPT_FLAG_INSTANCE_SEND};
use crate::sink::TraceSink;
use std::ffi::CStr;

/// Why [`Plugin::evaluate`] produced no value.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum EvalFailure {
    /// The model has no value at this x; becomes `KRIGOPT_EVAL_FAILED`. The instance stays in use.
    Failed(String),
    /// The instance is unusable; becomes `KRIGOPT_FATAL`. The host destroys and recreates it
    /// (the shim refuses further calls on this instance meanwhile).
    Fatal(String),
}

impl EvalFailure {
    /// The message, whichever the kind.
    pub fn message(&self) -> &str {
        match self {
            EvalFailure::Failed(m) | EvalFailure::Fatal(m) => m,
        }
    }
}

/// `?` on a `Result<_, String>` inside `evaluate` gives a [`EvalFailure::Failed`].
impl From<String> for EvalFailure {
    fn from(message: String) -> Self {
        EvalFailure::Failed(message)
    }
}

impl From<&str> for EvalFailure {
    fn from(message: &str) -> Self {
        EvalFailure::Failed(message.to_owned())
    }
}

impl std::fmt::Display for EvalFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            EvalFailure::Failed(m) => write!(f, "evaluation failed: {m}"),
            EvalFailure::Fatal(m) => write!(f, "fatal: {m}"),
        }
    }
}

impl std::error::Error for EvalFailure {}

/// One job of [`Plugin::evaluate_batch`]: a point, its seed, and where its outputs go.
///
/// `x` has `n_in` values and `y` has `n_out` (pre-filled with NaN), as for
/// [`Plugin::evaluate`]; the shim checked both.
#[derive(Debug)]
pub struct Job<'a> {
    pub x: &'a [f64],
    pub seed: u64,
    pub y: &'a mut [f64],
}

/// A krigopt evaluator plugin, implemented safely; [`export_plugin!`](crate::export_plugin)
/// turns it into the C ABI.
///
/// `Send` is required so that `KRIGOPT_FLAG_INSTANCE_SEND` is always sound. The default
/// [`FLAGS`](Plugin::FLAGS) also allow parallel instances: safe Rust cannot share mutable state
/// between instances without synchronisation, so distinct instances may run concurrently unless
/// your plugin uses `unsafe` global state or a non-reentrant C library — then set `FLAGS = 0`
/// (or just `INSTANCE_SEND`) and the host evaluates one instance at a time.
///
/// Three methods are required. The two of ABI 1.1 are optional, each with a switch that puts its
/// entry into the function table:
///
/// - [`evaluate_batch`](Plugin::evaluate_batch) with `const BATCH: bool = true`: the host then
///   hands a trial's replicates to one instance in one call. Leave `BATCH` false (the default)
///   unless the batch does better than a loop, e.g. simulates jobs together: without the entry
///   the host loops over `evaluate` itself, as with a 1.0 plugin, and can spread the replicates
///   over its workers.
/// - [`trace`](Plugin::trace) with `const TRACE: bool = true` and the series declared in
///   [`Description::traces`]. A description that declares traces without `TRACE` is refused by
///   the host.
///
/// A plugin that implements neither behaves exactly as a 1.0 plugin.
pub trait Plugin: Sized + Send + 'static {
    /// Short name, e.g. `c"microgrid"`; the library file is conventionally `libkrigopt_NAME.so`.
    const NAME: &'static CStr;
    /// Version string; [`pkg_version!`](crate::pkg_version) gives the crate's version.
    const VERSION: &'static CStr;
    /// One line for `krigopt plugin list`.
    const DESCRIPTION: &'static CStr;
    /// `KRIGOPT_FLAG_*` bits.
    const FLAGS: u32 = KRIGOPT_FLAG_INSTANCE_SEND | KRIGOPT_FLAG_INSTANCES_PARALLEL;
    /// Offer the `evaluate_batch` entry (ABI 1.1): set it when [`Plugin::evaluate_batch`] is
    /// overridden with something better than a loop.
    const BATCH: bool = false;
    /// Offer the `trace` entry (ABI 1.1): set it when [`Plugin::trace`] is implemented and the
    /// description declares [`traces`](Description::traces).
    const TRACE: bool = false;

    /// The problem for `config` (JSON object text, "" → defaults), or a message saying what is
    /// wrong with the config.
    fn describe(config: &str) -> Result<Description, String>;

    /// A new instance for `config`; `seed` is for randomness of the instance itself, if any.
    fn create(config: &str, seed: u64) -> Result<Self, String>;

    /// Evaluates `x` (`n_in` values, user units) into `y` (`n_out` values, pre-filled with NaN;
    /// `y[0]` is the objective). Every random number must come from `seed`.
    fn evaluate(&mut self, x: &[f64], seed: u64, y: &mut [f64]) -> Result<(), EvalFailure>;

    /// Evaluates several jobs in one call (ABI 1.1): one result per job, in order. Override it
    /// to simulate jobs together (the microgrid runs a trial's replicates in SIMD lanes); each
    /// job's `y` must then equal what [`evaluate`](Plugin::evaluate) writes, bit for bit.
    ///
    /// Called by the host only when [`BATCH`](Plugin::BATCH) is set. The default calls
    /// `evaluate` per job and stops at the first [`EvalFailure::Fatal`]: the jobs after it are
    /// reported `Fatal` without running (the host evaluates them again on a fresh instance),
    /// since the instance said it is unusable.
    fn evaluate_batch(&mut self, jobs: &mut [Job<'_>]) -> Vec<Result<(), EvalFailure>> {
        let mut results = Vec::with_capacity(jobs.len());
        let mut fatal_at: Option<usize> = None;
        for (k, job) in jobs.iter_mut().enumerate() {
            let r = match fatal_at {
                Some(at) => Err(EvalFailure::Fatal(format!(
                    "not run: the instance became unusable at job {at} of this batch"
                ))),
                None => self.evaluate(job.x, job.seed, job.y),
            };
            if fatal_at.is_none() && matches!(r, Err(EvalFailure::Fatal(_))) {
                fatal_at = Some(k);
            }
            results.push(r);
        }
        results
    }

    /// Evaluates `x` with `seed` as [`evaluate`](Plugin::evaluate) does, writing the same `y`,
    /// and records the [`traces`](Description::traces) of that one simulation: one
    /// [`TraceSink::row`] per kept sample, in time order, with one value per declared trace.
    /// `every` (≥ 1) keeps every `every`-th sample of the plugin's own sampling, starting with
    /// the first; document what one sample is (the microgrid: one accepted step). Propagate the
    /// error of `row` with `?`: it means the host wants the trace to stop.
    ///
    /// Called by the host only when [`TRACE`](Plugin::TRACE) is set. The default fails: the
    /// plugin records no traces.
    fn trace(
        &mut self,
        x: &[f64],
        seed: u64,
        every: usize,
        sink: &mut TraceSink<'_>,
        y: &mut [f64],
    ) -> Result<(), EvalFailure> {
        let _ = (x, seed, every, sink, y);
        Err(EvalFailure::Failed(format!(
            "plugin {} records no traces",
            Self::NAME.to_string_lossy()
        )))
    }
}
