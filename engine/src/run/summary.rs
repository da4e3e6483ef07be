//! `summary.json`: what a finished (or stopped) run found.

use super::state::RunState;
use crate::optimizer::{Optimizer, Status};
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// The summary written to `summary.json` and stdout.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub best: Option<BestPoint>,
    pub evaluations: usize,
    pub failures: usize,
    pub budget: Option<usize>,
    pub strategy: String,
    pub seed: u64,
    pub repeats: usize,
    pub wall_time: f64,
    pub out_dir: String,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BestPoint {
    pub trial: u64,
    pub x: Vec<f64>,
    pub y: f64,
}

/// Best-so-far after each told trial, in trial order (failed trials repeat the previous best).
pub fn best_so_far(opt: &Optimizer) -> Vec<Option<f64>> {
    let mut best: Option<f64> = None;
    opt.trials()
        .iter()
        .filter(|t| t.status != Status::Pending)
        .map(|t| {
            if let Status::Ok { y } = t.status {
                if best.is_none_or(|b| y < b) {
                    best = Some(y);
                }
            }
            best
        })
        .collect()
}

/// Writes `summary.json` (pretty-printed, newline-terminated).
pub fn write_summary(summary: &Summary, path: &Path) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(summary).map_err(std::io::Error::other)?;
    std::fs::write(path, text + "\n")
}

/// The run's summary (also after a resume: wall time accumulates).
pub fn summary(state: &RunState, started: Instant, out_dir: &Path) -> Summary {
    let opt = &state.optimizer;
    Summary {
        best: opt.best().and_then(|t| match t.status {
            Status::Ok { y } => Some(BestPoint {
                trial: t.id,
                x: t.x.clone(),
                y,
            }),
            _ => None,
        }),
        evaluations: opt.evaluations(),
        failures: opt.failures(),
        budget: opt.config().budget,
        strategy: opt.config().strategy.name().into(),
        seed: opt.config().seed,
        repeats: state.repeats,
        wall_time: state.elapsed_before + started.elapsed().as_secs_f64(),
        out_dir: out_dir.display().to_string(),
    }
}

/// The best objective so far.
pub fn best_y(opt: &Optimizer) -> Option<f64> {
    opt.best().and_then(|t| match t.status {
        Status::Ok { y } => Some(y),
        _ => None,
    })
}
