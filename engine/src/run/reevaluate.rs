//! `[run] reevaluate_best = K` (issue 16): at the end of a run, the recommended trial
//! (`best_predicted` where there is one, else the best observed) is evaluated again with K
//! fresh seeds, so the value reported for it is an unbiased estimate, not the draw (or the
//! mean of the few draws) that made it win.
//!
//! Seeds: the k-th candidate is [`reevaluation_seed`]`(run seed, k)`, a stream of its own
//! (another domain constant than the trial and replicate seeds); a candidate equal to a seed
//! the run's trials used, or to an earlier candidate, is skipped, so the K seeds are fresh by
//! construction, not only with high probability.
//!
//! Resumable: each evaluation is appended to the journal as it finishes (`"kind":
//! "reevaluation"`, with its index), and a resumed run evaluates only the indices the journal
//! lacks for the same trial (a recommendation that changed, after `--budget` extended the run,
//! starts its own set).

use super::driver::RunError;
use super::state::RunState;
use crate::journal::{Journal, Record, ReevaluationRecord};
use crate::optimizer::{replicate_seed, Optimizer};
use crate::params::Params;
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashSet};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::Instant;

/// What the summary records about the re-evaluation.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Reevaluation {
    pub trial: u64,
    pub x: Vec<f64>,
    pub params: Params,
    /// `best_predicted` (the model's recommendation) or `best_observed`.
    pub recommended_by: String,
    /// Evaluations asked for (K) and how many failed.
    pub count: usize,
    pub failures: usize,
    /// Mean and sample standard deviation (n − 1) of the successful evaluations' objective.
    pub mean: Option<f64>,
    pub std: Option<f64>,
    /// The seeds, in index order.
    pub seeds: Vec<u64>,
}

/// SplitMix64's finaliser (Steele, Lea & Flood 2014).
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The domain of the re-evaluation stream: the bytes of "REEVALUA" (another stream than the
/// trial seeds').
const STREAM: u64 = 0x5245_4556_414C_5541;

/// The k-th candidate seed of the re-evaluation stream of a run with seed `run_seed`.
pub fn reevaluation_seed(run_seed: u64, k: u64) -> u64 {
    mix64(mix64(run_seed ^ STREAM) ^ k.wrapping_mul(0xD1B5_4A32_D192_ED03))
}

/// The K seeds: candidates of the stream in order, without any seed a trial's replicate of
/// `opt` used (`repeats` per trial) and without repeats.
pub fn fresh_seeds(opt: &Optimizer, repeats: usize, k: usize) -> Vec<u64> {
    let run_seed = opt.config().seed;
    let mut used: HashSet<u64> = HashSet::new();
    for t in opt.trials() {
        used.insert(t.seed);
        for r in 0..repeats.max(1) as u64 {
            used.insert(replicate_seed(run_seed, t.id, r));
        }
    }
    seeds_avoiding(run_seed, used, k)
}

/// The first `k` candidates of the stream that are not in `used` (nor repeated).
fn seeds_avoiding(run_seed: u64, mut used: HashSet<u64>, k: usize) -> Vec<u64> {
    let mut out = Vec::with_capacity(k);
    let mut j = 0u64;
    while out.len() < k {
        let s = reevaluation_seed(run_seed, j);
        j += 1;
        if used.insert(s) {
            out.push(s);
        }
    }
    out
}

/// Re-evaluates `trial` (at `x`) with `k` fresh seeds on up to `workers` instances, skipping
/// the indices `journal` already holds for it; returns the summary record. Stops with
/// [`RunError::Interrupted`] on a signal (what finished is in the journal).
pub fn reevaluate(
    state: &RunState,
    factory: &dyn EvaluatorFactory,
    journal: &mut Journal,
    done: &[ReevaluationRecord],
    target: (u64, &[f64], &str),
    k: usize,
    workers: usize,
) -> Result<Reevaluation, RunError> {
    let (trial, x, recommended_by) = target;
    let seeds = fresh_seeds(&state.optimizer, state.repeats, k);
    let mut results: BTreeMap<usize, ReevaluationRecord> = done
        .iter()
        .filter(|r| r.trial == trial && r.index < k && seeds.get(r.index) == Some(&r.seed))
        .map(|r| (r.index, r.clone()))
        .collect();
    let todo: Vec<usize> = (0..k).filter(|i| !results.contains_key(i)).collect();
    if !todo.is_empty() {
        let workers = workers.clamp(1, todo.len());
        let mut instances = Vec::with_capacity(workers);
        for _ in 0..workers {
            instances.push(
                factory
                    .create()
                    .map_err(|e| RunError::Evaluator(e.to_string()))?,
            );
        }
        let next = AtomicUsize::new(0);
        let (tx, rx) = mpsc::channel::<ReevaluationRecord>();
        let outputs = &state.outputs;
        let written = std::thread::scope(|scope| -> Result<(), RunError> {
            for mut instance in instances {
                let tx = tx.clone();
                let (next, todo, seeds) = (&next, &todo, &seeds);
                scope.spawn(move || loop {
                    if crate::interrupt::received().is_some() {
                        return;
                    }
                    let Some(&index) = todo.get(next.fetch_add(1, Ordering::SeqCst)) else {
                        return;
                    };
                    let seed = seeds[index];
                    let ctx = EvalContext {
                        trial,
                        replicate: 0,
                    };
                    let started = Instant::now();
                    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                        instance.evaluate_ctx(x, seed, &ctx)
                    }))
                    .unwrap_or_else(|_| Err(EvalError::Fatal("the evaluator panicked".into())));
                    if matches!(outcome, Err(EvalError::Fatal(_))) {
                        if let Ok(fresh) = factory.create() {
                            instance = fresh;
                        }
                    }
                    let record = record_of(trial, index, seed, outcome, outputs, started);
                    if tx.send(record).is_err() {
                        return;
                    }
                });
            }
            drop(tx);
            for record in rx {
                journal.append(&[Record::Reevaluation(record.clone())])?;
                results.insert(record.index, record);
            }
            Ok(())
        });
        written?;
        if let Some(signal) = crate::interrupt::received() {
            return Err(RunError::Interrupted { signal });
        }
    }
    let values: Vec<f64> = results.values().filter_map(|r| r.y).collect();
    let n = values.len();
    let mean = (n > 0).then(|| values.iter().sum::<f64>() / n as f64);
    let std = mean
        .filter(|_| n > 1)
        .map(|m| (values.iter().map(|v| (v - m) * (v - m)).sum::<f64>() / (n - 1) as f64).sqrt());
    let names: Vec<&str> = state
        .optimizer
        .space()
        .dims()
        .iter()
        .map(|d| d.name.as_str())
        .collect();
    Ok(Reevaluation {
        trial,
        x: x.to_vec(),
        params: Params::zip(&names, x),
        recommended_by: recommended_by.to_string(),
        count: k,
        failures: k - n,
        mean,
        std,
        seeds,
    })
}

fn record_of(
    trial: u64,
    index: usize,
    seed: u64,
    outcome: Result<Vec<f64>, EvalError>,
    outputs: &[String],
    started: Instant,
) -> ReevaluationRecord {
    let wall_time = started.elapsed().as_secs_f64();
    let (status, y, values, message) = match outcome {
        Ok(v) => match v.first() {
            Some(y) if y.is_finite() => {
                let named = outputs
                    .iter()
                    .skip(1)
                    .zip(v.iter().skip(1))
                    .map(|(n, x)| (n.clone(), *x))
                    .collect();
                ("ok", Some(*y), named, None)
            }
            Some(y) => (
                "failed",
                None,
                BTreeMap::new(),
                Some(format!("non-finite objective ({y})")),
            ),
            None => (
                "failed",
                None,
                BTreeMap::new(),
                Some("the evaluator returned no values".into()),
            ),
        },
        Err(e) => ("failed", None, BTreeMap::new(), Some(e.to_string())),
    };
    ReevaluationRecord {
        trial,
        index,
        seed,
        status: status.into(),
        y,
        outputs: values,
        message,
        wall_time,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimizer::{OptimizerConfig, StrategyConfig};
    use crate::space::Space;

    /// The seeds avoid every seed the run's trials used, are distinct, and do not depend on K
    /// beyond their count (the first K of a longer list).
    #[test]
    fn fresh_seeds_avoid_the_runs_seeds() {
        let space = Space::from_bounds(&[(0.0, 1.0)]).unwrap();
        let config = OptimizerConfig::new(StrategyConfig::Random, 5, Some(40), 3);
        let mut opt = Optimizer::new(space, config).unwrap();
        let asked = opt.ask(40);
        let seeds = fresh_seeds(&opt, 4, 100);
        assert_eq!(seeds.len(), 100);
        let distinct: HashSet<u64> = seeds.iter().copied().collect();
        assert_eq!(distinct.len(), 100);
        for a in &asked {
            for r in 0..4 {
                assert!(!distinct.contains(&replicate_seed(3, a.trial, r)));
            }
        }
        assert_eq!(fresh_seeds(&opt, 4, 30), seeds[..30].to_vec());
        // A candidate that was used is skipped, and the next one taken.
        let (c0, c1, c2) = (
            reevaluation_seed(3, 0),
            reevaluation_seed(3, 1),
            reevaluation_seed(3, 2),
        );
        assert_eq!(seeds_avoiding(3, HashSet::from([c1]), 2), vec![c0, c2]);
        assert_eq!(seeds_avoiding(3, HashSet::new(), 2), vec![c0, c1]);
    }
}
