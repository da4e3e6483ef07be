//! The evaluator side of krigopt: what the engine optimizes, behind one trait.
//!
//! The engine never knows what it optimizes. It sees a [`Problem`] (named, bounded inputs and
//! named outputs) and calls [`Evaluator::evaluate`] with a point in user units and a seed.
//! Hosts implement the trait for dynamic-library plugins (`plugin`), long-lived or one-shot
//! external processes (`process`, `oneshot`) and cheap analytic functions (`builtin`).
//!
//! Two optional capabilities (plugin ABI 1.1, protocol `evaluate_batch` / `trace`):
//! [`Evaluator::evaluate_batch`] takes many (x, seed) jobs at once, a trial's replicates above
//! all, so an evaluator that can simulate them together (the microgrid's SIMD lanes) does; and
//! [`Evaluator::trace`] returns the named time series of one evaluation that the problem
//! declares in [`Problem::traces`]. Every host implements both: natively where the evaluator
//! offers them, else the defaults (a loop of single calls; "no traces").

use serde::{Deserialize, Serialize};

pub mod builtin;
pub mod input;
pub use input::{Input, InputType, ScaleName};
pub mod plugin;

pub mod oneshot;
pub mod process;
pub mod protocol;
pub mod roles;
/// "Did you mean" suggestions, the plugin SDK's rule (one rule for every message).
pub mod suggest {
    pub use krigopt_plugin::config::nearest;
}

/// Settings a problem's author recommends when the user gives none (docs/plugin-abi.md).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunDefaults {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub budget: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub initial: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub repeats: Option<usize>,
}

/// One named time series an evaluator can record for an evaluation (plugin ABI 1.1 `traces`,
/// protocol `problem.traces`), e.g. `{"name":"df","unit":"Hz"}`.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TraceSpec {
    pub name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub unit: Option<String>,
}

/// What an evaluator optimizes: its inputs, its outputs (`outputs[0]` is the objective, the
/// rest are observations), whether results depend on the seed, and the time series
/// [`Evaluator::trace`] can record (empty: none).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    pub inputs: Vec<Input>,
    /// Output names; the first is the objective to minimise.
    pub outputs: Vec<String>,
    pub stochastic: bool,
    pub run_defaults: RunDefaults,
    /// The evaluator's effective configuration (defaults filled in), kept for the record.
    pub config: serde_json::Value,
    /// The traces [`Evaluator::trace`] records, in column order; by convention the first is
    /// time. Empty when the evaluator records none (and absent from older JSON).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub traces: Vec<TraceSpec>,
    /// The objectives the evaluator proposes, by output name (empty: the first output). A
    /// configuration's `objectives` replaces them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<String>,
    /// The constraints the evaluator proposes on its outputs (docs/design.md, "Problem
    /// model"). A configuration's `[[problem.constraints]]` replaces them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub constraints: Vec<roles::ConstraintSpec>,
}

impl Problem {
    pub fn dim(&self) -> usize {
        self.inputs.len()
    }

    /// The declared objectives and constraints checked against the outputs; `who` names the
    /// evaluator in messages.
    pub fn roles(&self, who: &str) -> Result<roles::OutputRoles, String> {
        roles::OutputRoles::resolve(&self.outputs, &self.objectives, &self.constraints, who)
    }
}

/// Why an evaluation produced no value.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum EvalError {
    /// The model has no value at this x (divergence, NaN, a crashed simulator...). The trial is
    /// failed; the evaluator stays usable.
    #[error("{0}")]
    Failed(String),
    /// The evaluation took longer than the configured timeout.
    #[error("evaluation timed out after {0:.3} s")]
    Timeout(f64),
    /// The evaluator instance is unusable (caught panic, dead worker); the host recreates it.
    #[error("evaluator unusable: {0}")]
    Fatal(String),
    /// No evaluation can run at all any more (every exec worker is dead and cannot be
    /// restarted: a missing licence, a deleted program). Failing the rest of the budget would
    /// waste it, so the run stops, leaving the trial pending for a resume.
    #[error("evaluator unavailable: {0}")]
    Unavailable(String),
    /// The evaluator broke its protocol: a result of the wrong shape (`y` an array, a string
    /// where a number belongs). That is a bug in the evaluator, not a property of the point,
    /// and every evaluation would hit it, so a run stops at once, quoting it, and leaves the
    /// trial pending for a resume once the evaluator is fixed (docs/protocol.md).
    #[error("{0}")]
    Protocol(String),
}

/// Which trial and replicate an evaluation belongs to. Out-of-process evaluators pass it on
/// (docs/protocol.md `evaluate` params) so a simulator can name its files or logs after the trial;
/// in-process evaluators have no use for it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct EvalContext {
    pub trial: u64,
    pub replicate: u32,
}

/// One job of [`Evaluator::evaluate_batch`]: a point (user units), its seed, and the trial and
/// replicate it belongs to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Job<'a> {
    pub x: &'a [f64],
    pub seed: u64,
    pub ctx: EvalContext,
}

/// One recorded time series of a [`Trace`]: its declaration and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct TraceColumn {
    pub spec: TraceSpec,
    pub values: Vec<f64>,
}

/// The time series of one evaluation ([`Evaluator::trace`]): one column per declared trace, in
/// the order of [`Problem::traces`], all of the same length, and the evaluation's outputs when
/// the evaluator reported them (a plugin always does; an exec worker may not).
#[derive(Clone, Debug, PartialEq)]
pub struct Trace {
    pub columns: Vec<TraceColumn>,
    pub outputs: Option<Vec<f64>>,
}

impl Trace {
    /// Samples per column.
    pub fn len(&self) -> usize {
        self.columns.first().map_or(0, |c| c.values.len())
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values of the column called `name`.
    pub fn column(&self, name: &str) -> Option<&[f64]> {
        self.columns
            .iter()
            .find(|c| c.spec.name == name)
            .map(|c| c.values.as_slice())
    }

    /// Builds a trace from row-major samples (`rows.len()` a multiple of `specs.len()`), as a
    /// host receives them.
    pub fn from_rows(specs: &[TraceSpec], rows: &[f64], outputs: Option<Vec<f64>>) -> Trace {
        let width = specs.len().max(1);
        let columns = specs
            .iter()
            .enumerate()
            .map(|(k, spec)| TraceColumn {
                spec: spec.clone(),
                values: rows.iter().skip(k).step_by(width).copied().collect(),
            })
            .collect();
        Trace { columns, outputs }
    }
}

/// One evaluator instance. Instances are used from one thread at a time; parallel workers each
/// get their own from an [`EvaluatorFactory`].
pub trait Evaluator: Send {
    fn problem(&self) -> &Problem;
    /// Evaluates `x` (user units, `problem().dim()` values). Returns one value per output;
    /// `y[0]` is the objective. Every random draw must come from `seed`.
    fn evaluate(&mut self, x: &[f64], seed: u64) -> Result<Vec<f64>, EvalError>;
    /// [`Evaluator::evaluate`] with the trial and replicate it belongs to. The default ignores
    /// the context, so implementors that have no use for it need not change; the engine calls
    /// this one.
    fn evaluate_ctx(
        &mut self,
        x: &[f64],
        seed: u64,
        ctx: &EvalContext,
    ) -> Result<Vec<f64>, EvalError> {
        let _ = ctx;
        self.evaluate(x, seed)
    }

    /// Evaluates several jobs, one result per job in order, each equal to what
    /// [`Evaluator::evaluate_ctx`] gives for it (bit for bit). The default is that loop; an
    /// evaluator with a native batch ([`Evaluator::native_batch`]) runs them in one call.
    fn evaluate_batch(&mut self, jobs: &[Job<'_>]) -> Vec<Result<Vec<f64>, EvalError>> {
        jobs.iter()
            .map(|j| self.evaluate_ctx(j.x, j.seed, &j.ctx))
            .collect()
    }

    /// Whether [`Evaluator::evaluate_batch`] is more than the loop of single calls, i.e. worth
    /// handing a trial's replicates to one instance at once instead of spreading them over
    /// workers.
    fn native_batch(&self) -> bool {
        false
    }

    /// Evaluates `x` with `seed` and records the problem's [`traces`](Problem::traces) of that
    /// evaluation, keeping every `every`-th sample (≥ 1) of the evaluator's own sampling
    /// (documented by the evaluator; the microgrid: one accepted 0.01 s step). The default is an
    /// error: the evaluator records no traces.
    fn trace(&mut self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        let _ = (x, seed, every);
        Err(EvalError::Failed(
            "this evaluator records no traces (its problem declares none)".into(),
        ))
    }
}

/// Builds independent evaluator instances, one per worker.
pub trait EvaluatorFactory: Send + Sync {
    fn problem(&self) -> &Problem;
    /// A fresh instance (also used to replace one that reported [`EvalError::Fatal`]).
    fn create(&self) -> Result<Box<dyn Evaluator>, EvalError>;
    /// How many instances may evaluate concurrently (1 when the evaluator forbids parallelism).
    fn max_parallel(&self) -> usize {
        usize::MAX
    }
    /// Whether the instances have a native [`Evaluator::evaluate_batch`] (see
    /// [`Evaluator::native_batch`]); the run loop then gives a trial's replicates to one
    /// instance as one batch.
    fn native_batch(&self) -> bool {
        false
    }
    /// The run is stopping (a signal): end evaluations in flight if that is possible. Exec
    /// pools shut their workers down; in-process evaluators cannot be stopped, and finish.
    fn interrupt(&self) {}
}
