//! Keeping the journal and the checkpoint in agreement after a crash: results the checkpoint
//! missed are re-told from the journal, results the journal lost are written back from the
//! checkpoint, and a warm start's rows are journaled like evaluated ones.

use super::driver::RunError;
use super::state::RunState;
use crate::journal::{self, Journal, Record, ResultRecord};
use crate::optimizer::{Optimizer, Origin, Outcome, Status};
use std::collections::{BTreeMap, HashMap};
use std::path::Path;

/// Appends a result record for every trial told without being asked (a warm start), so that
/// the journal holds every result of the run, not only the evaluated ones. Resuming skips
/// them (they are not pending).
pub fn journal_warm_start(state: &RunState, journal_path: &Path) -> Result<(), RunError> {
    let warm: Vec<u64> = state
        .optimizer
        .trials()
        .iter()
        .filter(|t| t.origin == Origin::WarmStart)
        .map(|t| t.id)
        .collect();
    append_results(&state.optimizer, journal_path, &warm, "warm start")
}

/// Appends result records, built from the optimizer's trials, for `ids` (told trials); the
/// diagnostics say where the record came from (`source`), since no evaluation produced it
/// here (no replicates, outputs or wall time).
fn append_results(
    opt: &Optimizer,
    journal_path: &Path,
    ids: &[u64],
    source: &str,
) -> Result<(), RunError> {
    let direction = opt.config().direction;
    let mut best: Option<f64> = None;
    let mut records = Vec::new();
    for (k, t) in opt.trials().iter().enumerate() {
        let (status, y, message) = match &t.status {
            Status::Ok { y } => ("ok", Some(*y), None),
            Status::Failed { message } => ("failed", None, Some(message.clone())),
            _ => ("pending", None, None),
        };
        if let Some(v) = y.filter(|_| opt.is_feasible(t.id)) {
            if best.is_none_or(|b| direction.improves(v, b)) {
                best = Some(v);
            }
        }
        if !ids.contains(&t.id) {
            continue;
        }
        records.push(Record::Result(ResultRecord {
            trial: t.id,
            x: t.x.clone(),
            params: opt.space().params(&t.x),
            seed: t.seed,
            origin: t.origin.name().into(),
            status: status.into(),
            y,
            y_std: None,
            y_var: t.y_var,
            outputs: BTreeMap::new(),
            message,
            replicates: 0,
            wall_time: 0.0,
            evaluations: k + 1,
            best_y: best,
            feasible: super::summary::feasibility(opt, t.id),
            elapsed: 0.0,
            diagnostics: serde_json::json!({ "written_from": source }),
        }));
    }
    if records.is_empty() {
        return Ok(());
    }
    Journal::open(journal_path)?.append(&records)?;
    Ok(())
}

/// A journaled success as it was told: every declared output in order (the objective is `y`,
/// the others are the record's `outputs` by name), or `y` alone when the outputs are not named.
pub fn told_outputs(opt: &Optimizer, y: f64, outputs: &BTreeMap<String, f64>) -> Outcome {
    let roles = &opt.config().roles;
    if roles.outputs.is_empty() {
        return Outcome::Value(y);
    }
    let objective = roles.objective();
    Outcome::Outputs(
        roles
            .outputs
            .iter()
            .enumerate()
            .map(|(k, name)| match k == objective {
                true => y,
                false => outputs.get(name).copied().unwrap_or(f64::NAN),
            })
            .collect(),
    )
}

/// What [`recover_from_journal`] did.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Recovery {
    /// Results re-told from the journal (the checkpoint missed them).
    pub recovered: usize,
    /// Results the checkpoint has and the journal lacked (a truncated or edited journal),
    /// written back to the journal from the checkpoint.
    pub restored: usize,
    /// Journal lines skipped as torn writes.
    pub skipped_lines: Vec<usize>,
}

/// Re-tells, from the journal, results the checkpoint does not have (a crash between the
/// journal write and the checkpoint write), and writes back to the journal results that only
/// the checkpoint has, so that after a resume both hold every result.
pub fn recover_from_journal(
    opt: &mut Optimizer,
    journal_path: &Path,
) -> Result<Recovery, RunError> {
    let (records, skipped_lines) = journal::read_noting_skipped(journal_path)?;
    let mut recovered = 0;
    let pending: HashMap<u64, ()> = opt.pending().into_iter().map(|t| (t, ())).collect();
    let mut journaled = std::collections::HashSet::new();
    for r in records {
        if let Record::Result(res) = r {
            journaled.insert(res.trial);
            if !pending.contains_key(&res.trial) {
                continue;
            }
            let outcome = match (res.status.as_str(), res.y) {
                ("ok", Some(y)) => told_outputs(opt, y, &res.outputs),
                _ => Outcome::Failed(res.message.unwrap_or_else(|| "failed".into())),
            };
            // As the run told it: the replicates' variance over their count.
            let y_var = res.y_var.or_else(|| {
                res.y_std
                    .filter(|_| res.replicates > 1)
                    .map(|s| s * s / res.replicates as f64)
            });
            opt.tell_with_variance(res.trial, outcome, y_var)
                .map_err(|e| {
                    RunError::Inconsistent(format!(
                        "{}: trial {}: {e}",
                        journal_path.display(),
                        res.trial
                    ))
                })?;
            recovered += 1;
        }
    }
    let missing: Vec<u64> = opt
        .trials()
        .iter()
        .filter(|t| !matches!(t.status, Status::Pending) && !journaled.contains(&t.id))
        .map(|t| t.id)
        .collect();
    let restored = missing.len();
    if restored > 0 {
        append_results(opt, journal_path, &missing, "checkpoint")?;
    }
    Ok(Recovery {
        recovered,
        restored,
        skipped_lines,
    })
}
