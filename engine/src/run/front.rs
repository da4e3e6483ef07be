//! The Pareto front of a run with several objectives as the summary and `serve` report it:
//! the front's trials by name, and its hypervolume with the configured or derived reference
//! point (docs/design.md, "Several objectives").

use crate::optimizer::Optimizer;
use crate::params::Params;
use crate::pareto::{derived_reference, hypervolume};
use serde::{Deserialize, Serialize};

/// One trial of the front.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct FrontPoint {
    pub trial: u64,
    pub x: Vec<f64>,
    /// `x` by input name.
    pub params: Params,
    /// The objectives by name, as the evaluator returned them.
    pub objectives: Params,
}

/// The front's hypervolume.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Hypervolume {
    pub value: f64,
    /// In the objectives' own units.
    pub reference: Vec<f64>,
    /// Whether the reference point was derived from the front (nadir + 0.1·extent) rather
    /// than given as `[problem] reference`.
    pub derived: bool,
}

/// The front's trials in trial order (empty with one objective).
pub fn front(opt: &Optimizer) -> Vec<FrontPoint> {
    let Some(m) = opt.multi_objective() else {
        return Vec::new();
    };
    let roles = &opt.config().roles;
    let names: Vec<String> = m.indices().iter().map(|&k| roles.name(k)).collect();
    m.archive()
        .members()
        .iter()
        .filter_map(|member| {
            let t = opt.trial(member.trial)?;
            let values = opt.objective_values(member.trial)?;
            Some(FrontPoint {
                trial: t.id,
                x: t.x.clone(),
                params: opt.space().params(&t.x),
                objectives: Params::zip(&names, &values),
            })
        })
        .collect()
}

/// The front's hypervolume (None with one objective or an empty front).
pub fn front_hypervolume(opt: &Optimizer) -> Option<Hypervolume> {
    let m = opt.multi_objective()?;
    let sign = opt.config().direction.sign();
    let points = m.archive().points();
    let (reference, derived) = match &opt.config().reference {
        Some(r) => (r.iter().map(|v| sign * v).collect::<Vec<f64>>(), false),
        None => (derived_reference(&points)?, true),
    };
    let value = hypervolume(&points, &reference).ok()?;
    Some(Hypervolume {
        value,
        reference: reference.iter().map(|v| sign * v).collect(),
        derived,
    })
}
