//! What a run checkpoints: the optimizer and the run's own bookkeeping.

use crate::optimizer::Optimizer;
use serde::{Deserialize, Serialize};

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
