//! What a run checkpoints: the optimizer and the run's own bookkeeping.

use crate::optimizer::Optimizer;
use serde::{Deserialize, Serialize};

/// How the run loop hands out work (docs/cli.md, "Determinism").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Dispatch {
    /// A fixed pattern of asks (the design, then batches): the same trials whatever the timing.
    #[default]
    Batch,
    /// A new point as soon as a trial is told: every worker busy, timing-dependent.
    Async,
}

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
    pub dispatch: Dispatch,
    /// Stop after this many trials in a row failed with the same message (0: never).
    pub max_consecutive_failures: usize,
}
