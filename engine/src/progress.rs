//! What a long job reports while it runs. The library never draws anything: the command line
//! turns these calls into a bar or plain lines on stderr, and a test can record them.

use crate::optimizer::Phase;

/// The trial a run has waited for longest.
#[derive(Clone, Debug, PartialEq)]
pub struct Waiting {
    pub trial: u64,
    /// Seconds since its evaluations were handed out.
    pub seconds: f64,
}

/// The state of a run at one moment.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Trials told so far (successes and failures).
    pub evaluations: usize,
    pub budget: Option<usize>,
    /// The best objective so far.
    pub best: Option<f64>,
    /// Trials being evaluated.
    pub in_flight: usize,
    /// The oldest of them.
    pub waiting: Option<Waiting>,
    /// Restarts so far.
    pub restarts: usize,
    pub phase: Phase,
}

/// Receives a run's progress. Calls come from the run loop's thread, in order: after every told
/// result, and about ten times a second while the loop waits (so a display can keep ticking).
pub trait Progress: Sync {
    fn update(&self, snapshot: &Snapshot) {
        let _ = snapshot;
    }
    /// The run ended (its budget is spent).
    fn finish(&self, snapshot: &Snapshot) {
        let _ = snapshot;
    }
}

/// Reports nothing.
pub struct Silent;

impl Progress for Silent {}
