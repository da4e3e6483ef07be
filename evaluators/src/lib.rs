//! The evaluator side of krigopt: what the engine optimizes, behind one trait.
//!
//! The engine never knows what it optimizes. It sees a [`Problem`] (named, bounded inputs and
//! named outputs) and calls [`Evaluator::evaluate`] with a point in user units and a seed.
//! Hosts implement the trait for dynamic-library plugins (`plugin`), long-lived or one-shot
//! external processes (`process`, `oneshot`) and cheap analytic functions (`builtin`).

use serde::{Deserialize, Serialize};

pub mod builtin;
pub mod plugin;

pub mod oneshot;
pub mod process;
pub mod protocol;

/// One bounded, named input of a problem (user units).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Input {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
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

/// What an evaluator optimizes: its inputs, its outputs (`outputs[0]` is the objective, the
/// rest are observations), and whether results depend on the seed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Problem {
    pub inputs: Vec<Input>,
    /// Output names; the first is the objective to minimise.
    pub outputs: Vec<String>,
    pub stochastic: bool,
    pub run_defaults: RunDefaults,
    /// The evaluator's effective configuration (defaults filled in), kept for the record.
    pub config: serde_json::Value,
}

impl Problem {
    pub fn dim(&self) -> usize {
        self.inputs.len()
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
}

/// Which trial and replicate an evaluation belongs to. Out-of-process evaluators pass it on
/// (docs/protocol.md `evaluate` params) so a simulator can name its files or logs after the trial;
/// in-process evaluators have no use for it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct EvalContext {
    pub trial: u64,
    pub replicate: u32,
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
    /// The run is stopping (a signal): end evaluations in flight if that is possible. Exec
    /// pools shut their workers down; in-process evaluators cannot be stopped, and finish.
    fn interrupt(&self) {}
}
