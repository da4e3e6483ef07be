//! What a long job reports while it runs. The library never draws anything: the command line
//! turns these calls into a bar or plain lines on stderr, and a test can record them.

/// The state of a run at one moment.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    /// Trials told so far (successes and failures).
    pub evaluations: usize,
    pub budget: Option<usize>,
    /// The best objective so far.
    pub best: Option<f64>,
}

/// Receives a run's progress. Calls come from the run loop's thread, in order.
pub trait Progress: Sync {
    /// Something changed (a result was told).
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
