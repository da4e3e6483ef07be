//! `summary.json`: what a finished (or stopped) run found, by name: the best trial's inputs and
//! outputs (with their spread over the replicates), the inputs that sit on a bound, restarts.

use super::front::{front, front_hypervolume, FrontPoint, Hypervolume};
use super::recommend::BestPredicted;
use super::state::RunState;
use crate::journal::ResultRecord;
use crate::optimizer::{Optimizer, Status, StopReason};
use crate::params::Params;
use krigopt_evaluators::Problem;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// The summary written to `summary.json` and stdout.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub best: Option<BestPoint>,
    /// The evaluated point with the lowest kriging mean, the noise smoothed
    /// ([`super::recommend`]): with a noisy objective a better recommendation than `best`,
    /// the lowest draw. Only for a stochastic evaluator run with replicates (`--repeats` > 1).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best_predicted: Option<BestPredicted>,
    /// `[run] reevaluate_best = K`: the recommended trial evaluated again with K fresh seeds
    /// at the end ([`super::reevaluate`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reevaluation: Option<super::reevaluate::Reevaluation>,
    pub evaluations: usize,
    pub failures: usize,
    pub budget: Option<usize>,
    pub strategy: String,
    pub seed: u64,
    pub repeats: usize,
    /// Fresh designs started after the candidate strategy's step collapsed.
    #[serde(default)]
    pub restarts: usize,
    /// Why the run stopped: `budget`, `target`, `wall_time`, `stall`, `max_failures`,
    /// `exhausted` (None while it goes on).
    #[serde(default)]
    pub stop_reason: Option<StopReason>,
    pub wall_time: f64,
    pub out_dir: String,
    /// Things the user should look at (an input of the best point on its bound, ...).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// Several objectives: the Pareto front's trials (`best` is its member best in the first
    /// objective).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub pareto: Vec<FrontPoint>,
    /// Several objectives: the front's hypervolume and its reference point.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub hypervolume: Option<Hypervolume>,
    /// With constraints: how many successful trials satisfy every constraint (`best` is the
    /// best of them; null when none does). Absent for an unconstrained problem.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub feasible_trials: Option<usize>,
}

/// The number of feasible trials of a constrained problem (None when unconstrained).
pub fn feasible_trials(opt: &Optimizer) -> Option<usize> {
    opt.constrained().then(|| {
        opt.trials()
            .iter()
            .filter(|t| opt.is_feasible(t.id))
            .count()
    })
}

/// The warnings of a summary: inputs of the best point on a bound, and a constrained run
/// without a feasible trial.
pub fn summary_warnings(opt: &Optimizer, best: Option<&BestPoint>) -> Vec<String> {
    let mut w = best
        .map(|b| bound_warnings(&b.on_bound))
        .unwrap_or_default();
    if opt.constrained() && best.is_none() && opt.evaluations() > 0 {
        let cs: Vec<String> = opt
            .config()
            .roles
            .constraints
            .iter()
            .map(|c| c.describe())
            .collect();
        w.push(format!(
            "no feasible trial: none of the {} evaluations satisfies every constraint ({}); \
             there is no best point",
            opt.evaluations(),
            cs.join(", ")
        ));
    }
    w
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BestPoint {
    pub trial: u64,
    pub x: Vec<f64>,
    pub y: f64,
    /// `x` by input name.
    #[serde(default)]
    pub params: Params,
    /// The objective's sample standard deviation over the replicates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y_std: Option<f64>,
    /// Every observation of the best trial (mean over its replicates).
    #[serde(default)]
    pub outputs: Params,
    /// Inputs of the best point that lie on a bound of the search box (the optimum may be
    /// outside it: widen the bound).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub on_bound: Vec<String>,
}

/// Best-so-far after each told trial, in trial order (failed and infeasible trials repeat
/// the previous best). "Best" follows the run's direction (the lowest value, the highest when
/// maximising); the values are the objective as told.
pub fn best_so_far(opt: &Optimizer) -> Vec<Option<f64>> {
    let direction = opt.config().direction;
    let mut best: Option<f64> = None;
    opt.trials()
        .iter()
        .filter(|t| t.status != Status::Pending)
        .map(|t| {
            if let (Status::Ok { y }, true) = (&t.status, opt.is_feasible(t.id)) {
                if best.is_none_or(|b| direction.improves(*y, b)) {
                    best = Some(*y);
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

/// The warnings for inputs of the best point on a bound of the search box.
pub fn bound_warnings(names: &[String]) -> Vec<String> {
    names
        .iter()
        .map(|n| {
            format!(
                "the best point has {n} on a bound of the search box: the optimum may lie \
                 outside it (widen that bound)"
            )
        })
        .collect()
}

/// The run's summary (also after a resume: wall time accumulates). `records` are the journal's
/// result records, which hold each trial's outputs and replicate spread.
pub fn summary(
    state: &RunState,
    started: Instant,
    out_dir: &Path,
    problem: &Problem,
    records: &[ResultRecord],
) -> Summary {
    let opt = &state.optimizer;
    let names: Vec<&str> = problem.inputs.iter().map(|i| i.name.as_str()).collect();
    let best = opt.best().and_then(|t| match t.status {
        Status::Ok { y } => {
            let record = records.iter().rev().find(|r| r.trial == t.id);
            Some(BestPoint {
                trial: t.id,
                x: t.x.clone(),
                y,
                params: Params::zip(&names, &t.x),
                y_std: record.and_then(|r| r.y_std),
                outputs: record.map_or_else(Params::default, |r| {
                    Params(
                        state
                            .outputs
                            .iter()
                            .filter_map(|n| r.outputs.get(n).map(|v| (n.clone(), *v)))
                            .collect(),
                    )
                }),
                on_bound: opt.space().on_bounds(&t.x),
            })
        }
        _ => None,
    });
    Summary {
        warnings: summary_warnings(opt, best.as_ref()),
        feasible_trials: feasible_trials(opt),
        best,
        // Only where the replicates measure the noise: a nugget guessed from single draws of
        // a deterministic simulator (an exec worker's problem cannot say which it is)
        // smooths the optimum away and recommends a neighbour of the best point.
        best_predicted: (problem.stochastic && state.repeats > 1)
            .then(|| super::recommend::best_predicted(opt))
            .flatten(),
        reevaluation: None,
        evaluations: opt.evaluations(),
        failures: opt.failures(),
        budget: opt.config().budget,
        strategy: opt.config().strategy.name().into(),
        seed: opt.config().seed,
        repeats: state.repeats,
        restarts: opt.restarts(),
        stop_reason: opt.stop_reason(state.elapsed_before + started.elapsed().as_secs_f64()),
        wall_time: state.elapsed_before + started.elapsed().as_secs_f64(),
        out_dir: out_dir.display().to_string(),
        pareto: front(opt),
        hypervolume: front_hypervolume(opt),
    }
}

/// A told trial's feasibility for the journal: `Some` only for a success of a constrained
/// problem.
pub fn feasibility(opt: &Optimizer, trial: u64) -> Option<bool> {
    let ok = opt
        .trial(trial)
        .is_some_and(|t| matches!(t.status, Status::Ok { .. }));
    (opt.constrained() && ok).then(|| opt.is_feasible(trial))
}

/// The best objective so far.
pub fn best_y(opt: &Optimizer) -> Option<f64> {
    opt.best().and_then(|t| match t.status {
        Status::Ok { y } => Some(y),
        _ => None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimizer::{Direction, OptimizerConfig, Outcome, StrategyConfig};
    use crate::space::Space;

    fn told(direction: Direction, ys: &[Option<f64>]) -> Optimizer {
        let config = OptimizerConfig {
            direction,
            ..OptimizerConfig::new(StrategyConfig::Random, 0, None, 1)
        };
        let mut opt = Optimizer::new(Space::from_bounds(&[(0.0, 1.0)]).unwrap(), config).unwrap();
        for (i, y) in ys.iter().enumerate() {
            let outcome = match y {
                Some(y) => Outcome::Value(*y),
                None => Outcome::Failed("diverged".into()),
            };
            opt.tell_new(&[i as f64 / 10.0], outcome).unwrap();
        }
        opt
    }

    /// The best so far follows the direction: non-increasing when minimising, non-decreasing
    /// when maximising, a failure repeating the previous best, and the last value the one
    /// `best_y` (the optimizer's best) gives.
    #[test]
    fn best_so_far_follows_the_direction() {
        let ys = [
            Some(1.0),
            Some(3.0),
            None,
            Some(2.0),
            Some(5.0),
            Some(-4.0),
            Some(4.0),
        ];
        let min = told(Direction::Minimize, &ys);
        assert_eq!(
            best_so_far(&min),
            [1.0, 1.0, 1.0, 1.0, 1.0, -4.0, -4.0].map(Some)
        );
        assert_eq!(best_y(&min), Some(-4.0));
        let max = told(Direction::Maximize, &ys);
        assert_eq!(
            best_so_far(&max),
            [1.0, 3.0, 3.0, 3.0, 5.0, 5.0, 5.0].map(Some)
        );
        assert_eq!(best_y(&max), Some(5.0));
        // A tie keeps the earliest trial, as Optimizer::best does.
        let tie = told(Direction::Maximize, &[Some(2.0), Some(2.0)]);
        assert_eq!(tie.best().map(|t| t.id), Some(0));
        assert!(!Direction::Maximize.improves(2.0, 2.0));
        let mut v = vec![3.0, -1.0, 7.0];
        v.sort_by(|a, b| Direction::Maximize.best_first(*a, *b));
        assert_eq!(v, [7.0, 3.0, -1.0]);
        v.sort_by(|a, b| Direction::Minimize.best_first(*a, *b));
        assert_eq!(v, [-1.0, 3.0, 7.0]);
    }
}
