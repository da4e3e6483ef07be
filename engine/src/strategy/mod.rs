//! Infill strategies: given what has been evaluated (and what is pending), propose new points.
//!
//! All strategies work in the unit cube. A strategy is a plain serialisable value (an enum
//! variant of [`Strategy`]), so the whole optimizer state, strategy included, goes into a
//! checkpoint and resumes bit for bit.

pub mod candidate;
pub mod distance;
pub mod ei;
pub mod feasibility;
pub mod ga;
pub mod late;
pub mod local;
pub mod log_ei;
pub mod polish;
pub mod random;
pub mod surrogate;

use serde::{Deserialize, Serialize};

/// One finished trial as a strategy sees it (unit-cube coordinates).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Evaluated {
    pub trial: u64,
    pub x: Vec<f64>,
    /// The objective, or `None` for a failed trial (which still repels new points).
    pub y: Option<f64>,
    /// The constraint values of a successful trial, in the order of
    /// [`ProposalContext::constraints`] (empty when unconstrained or failed).
    #[serde(default)]
    pub g: Vec<f64>,
    /// The value's measured noise variance (replicates), when known: the surrogate puts it on
    /// its diagonal under the nugget mode `replicates`.
    #[serde(default)]
    pub y_var: Option<f64>,
}

/// What a strategy may look at when it proposes points.
#[derive(Clone, Copy, Debug)]
pub struct ProposalContext<'a> {
    pub dim: usize,
    /// Every told trial, in the order they were told.
    pub evaluated: &'a [Evaluated],
    /// Points asked but not told yet (unit cube).
    pub pending: &'a [Vec<f64>],
    /// The trial number the first proposed point will get (points get consecutive numbers).
    pub next_trial: u64,
    /// Evaluations the budget still allows after the pending ones (None: unbounded).
    pub remaining: Option<usize>,
    /// The total budget (None: unbounded).
    pub budget: Option<usize>,
    /// The search space, when it has integer or ordinal inputs: candidates are snapped to
    /// valid points before they are scored (None: the continuous unit cube).
    pub space: Option<&'a crate::space::Space>,
    /// The problem's constraints (empty: unconstrained); [`feasibility`].
    pub constraints: &'a [krigopt_evaluators::roles::Constraint],
}

impl ProposalContext<'_> {
    /// `u` moved to the nearest valid point (unchanged on a continuous space).
    pub fn snap(&self, u: Vec<f64>) -> Vec<f64> {
        match self.space {
            Some(s) if s.is_discrete() => s.snap(&u),
            _ => u,
        }
    }

    /// Every candidate snapped (see [`ProposalContext::snap`]).
    pub fn snap_all(&self, candidates: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
        match self.space {
            Some(s) if s.is_discrete() => candidates.iter().map(|u| s.snap(u)).collect(),
            _ => candidates,
        }
    }
}
