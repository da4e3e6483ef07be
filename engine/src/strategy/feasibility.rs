//! Constraint handling shared by the strategies (docs/design.md, "Constrained search").
//!
//! A trial's constraint values (`Evaluated::g`, in the order of the problem's constraints) are
//! feasible when each lies within its bounds. What the strategies use:
//!
//! - **Deb's feasibility rules** (Deb 2000, "An efficient constraint handling method for
//!   genetic algorithms", CMAME 186): a feasible point beats an infeasible one, two feasible
//!   points compare by objective, two infeasible ones by their summed violation. [`merit`]
//!   turns that order into one number per population (`f_max + violation` for infeasible
//!   points, f_max the worst feasible objective), which is exactly what a rank-based GA needs.
//! - **One kriging model per constraint** ([`ConstraintModels`]), fitted on the successful
//!   trials with the objective's surrogate settings (no output transform: capping a
//!   constraint's values at their median would move its boundary) and its theta-refit
//!   schedule (each model remembers its own theta and searches again when the data has grown
//!   by the same factor). From each model's mean μ and MSE s² the probability of feasibility
//!   is `Φ((u − μ)/s) − Φ((l − μ)/s)` (Schonlau, Welch & Jones 1998, "Global versus local
//!   search in constrained optimization of computer models"), multiplied over the
//!   constraints; the predicted violation is the violation of the means.

use super::surrogate::{Surrogate, SurrogateSettings, ThetaMemory, YTransform};
use super::Evaluated;
use crate::kriging::PredictWorkspace;
use krigopt_evaluators::roles::Constraint;

/// The summed violation of constraint values `g` (the constraints' order; 0: feasible).
pub fn violation(constraints: &[Constraint], g: &[f64]) -> f64 {
    constraints
        .iter()
        .enumerate()
        .map(|(k, c)| c.violation(g.get(k).copied().unwrap_or(f64::NAN)))
        .sum()
}

/// Whether an evaluated trial is feasible (every successful trial is when unconstrained).
pub fn feasible(constraints: &[Constraint], e: &Evaluated) -> bool {
    e.y.is_some() && (constraints.is_empty() || violation(constraints, &e.g) == 0.0)
}

/// The best trial by Deb's rules: the lowest objective among feasible trials, else the
/// lowest violation (earliest on ties).
pub fn deb_best<'a>(
    constraints: &[Constraint],
    evaluated: &'a [Evaluated],
) -> Option<&'a Evaluated> {
    let mut best: Option<(&Evaluated, bool, f64)> = None;
    for e in evaluated {
        let Some(y) = e.y else { continue };
        let v = violation(constraints, &e.g);
        let (ok, key) = if v == 0.0 { (true, y) } else { (false, v) };
        let better = match best {
            None => true,
            Some((_, bok, bkey)) => (ok && !bok) || (ok == bok && key < bkey),
        };
        if better {
            best = Some((e, ok, key));
        }
    }
    best.map(|b| b.0)
}

/// Deb's order as one number per member: `y` when feasible, `f_max + violation` when not
/// (f_max the worst feasible `y` among `members`, 0 when none is feasible); `None` (a failure)
/// stays `None` and ranks last.
pub fn merit(members: &[(Option<f64>, f64)]) -> Vec<Option<f64>> {
    let f_max = members
        .iter()
        .filter(|(y, v)| y.is_some() && *v == 0.0)
        .filter_map(|(y, _)| *y)
        .fold(None, |m: Option<f64>, y| Some(m.map_or(y, |m| m.max(y))))
        .unwrap_or(0.0);
    members
        .iter()
        .map(|&(y, v)| match y {
            Some(y) if v == 0.0 => Some(y),
            Some(_) => Some(f_max + v),
            None => None,
        })
        .collect()
}

/// Each constraint's theta memory (checkpointed with the strategy that fits the models).
pub type Memories = Vec<Option<ThetaMemory>>;

/// One fitted kriging model per constraint.
pub struct ConstraintModels<'c> {
    constraints: &'c [Constraint],
    models: Vec<Surrogate>,
    ws: PredictWorkspace,
}

/// The surrogate settings for a constraint: the objective's, without an output transform.
fn settings_for_constraints(objective: &SurrogateSettings) -> SurrogateSettings {
    SurrogateSettings {
        y_transform: YTransform::None,
        ..objective.clone()
    }
}

/// A prediction of feasibility at one point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Feasibility {
    /// The probability that every constraint holds.
    pub probability: f64,
    /// The summed violation of the constraints' predicted means (0: predicted feasible).
    pub violation: f64,
}

impl<'c> ConstraintModels<'c> {
    /// Fits one model per constraint on the successful trials of `evaluated` (those with
    /// constraint values); `None` when unconstrained or when any model cannot be fitted (too
    /// few points). `seed` seeds the theta searches; `memories` keeps each model's theta.
    pub fn fit(
        settings: &SurrogateSettings,
        constraints: &'c [Constraint],
        evaluated: &[Evaluated],
        seed: u64,
        memories: &mut Memories,
    ) -> Option<ConstraintModels<'c>> {
        if constraints.is_empty() {
            return None;
        }
        let settings = settings_for_constraints(settings);
        let rows: Vec<&Evaluated> = evaluated
            .iter()
            .filter(|e| e.y.is_some() && e.g.len() == constraints.len())
            .collect();
        let xs: Vec<Vec<f64>> = rows.iter().map(|e| e.x.clone()).collect();
        memories.resize(constraints.len(), None);
        let mut models = Vec::with_capacity(constraints.len());
        for (k, memory) in memories.iter_mut().enumerate() {
            let ys: Vec<f64> = rows.iter().map(|e| e.g[k]).collect();
            let seed_k = seed ^ (k as u64 + 1).wrapping_mul(0x9E37_79B9_7F4A_7C15);
            let m = settings
                .fit_with_memory(&xs, &ys, seed_k, memory)
                .ok()
                .flatten()?;
            models.push(m);
        }
        Some(ConstraintModels {
            constraints,
            models,
            ws: PredictWorkspace::default(),
        })
    }

    /// The summed violation of the predicted means at one point (0: predicted feasible).
    pub fn violation_at(&self, x: &[f64]) -> f64 {
        self.constraints
            .iter()
            .zip(&self.models)
            .map(|(c, m)| c.violation(m.model.predict(x)))
            .sum()
    }

    /// Feasibility at each of `points` (unit cube).
    pub fn predict(&mut self, points: &[Vec<f64>]) -> Vec<Feasibility> {
        let n = points.len();
        let flat: Vec<f64> = points.iter().flatten().copied().collect();
        let mut out = vec![
            Feasibility {
                probability: 1.0,
                violation: 0.0,
            };
            n
        ];
        let (mut mean, mut mse) = (vec![0.0; n], vec![0.0; n]);
        for (c, m) in self.constraints.iter().zip(&self.models) {
            m.model
                .predict_batch(&flat, &mut mean, Some(&mut mse), &mut self.ws);
            for i in 0..n {
                out[i].probability *= probability_within(c, mean[i], mse[i]);
                out[i].violation += c.violation(mean[i]);
            }
        }
        out
    }
}

/// `P(lower ≤ G ≤ upper)` for G ~ N(mean, mse).
pub fn probability_within(c: &Constraint, mean: f64, mse: f64) -> f64 {
    let s = mse.max(0.0).sqrt();
    let cdf = |b: f64| {
        if s < 1e-12 {
            if mean <= b {
                1.0
            } else {
                0.0
            }
        } else {
            super::ei::normal_cdf((b - mean) / s)
        }
    };
    let upper = c.upper.map_or(1.0, cdf);
    let lower = c.lower.map_or(0.0, cdf);
    (upper - lower).clamp(0.0, 1.0)
}

/// Indices of the candidates to score: those predicted feasible (every constraint's mean
/// within its bounds), or, when none is, the one with the least predicted violation.
pub fn feasible_pool(pool: &[usize], predicted: &[Feasibility]) -> Vec<usize> {
    let ok: Vec<usize> = pool
        .iter()
        .copied()
        .filter(|&i| predicted[i].violation == 0.0)
        .collect();
    if !ok.is_empty() {
        return ok;
    }
    pool.iter()
        .copied()
        .min_by(|&a, &b| predicted[a].violation.total_cmp(&predicted[b].violation))
        .into_iter()
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c(lower: Option<f64>, upper: Option<f64>) -> Constraint {
        Constraint {
            output: "g".into(),
            index: 1,
            lower,
            upper,
        }
    }

    fn ev(trial: u64, y: Option<f64>, g: f64) -> Evaluated {
        Evaluated {
            trial,
            x: vec![trial as f64 / 10.0],
            y,
            g: vec![g],
            y_var: None,
        }
    }

    #[test]
    fn debs_rules_order_feasible_first_then_by_violation() {
        let cs = [c(None, Some(0.0))];
        let e = [
            ev(0, Some(-5.0), 2.0),
            ev(1, Some(3.0), -1.0),
            ev(2, Some(1.0), 0.0),
            ev(3, None, 0.0),
            ev(4, Some(-9.0), 0.5),
        ];
        assert_eq!(deb_best(&cs, &e).map(|e| e.trial), Some(2));
        assert_eq!(
            deb_best(&cs, &[e[0].clone(), e[4].clone()]).map(|e| e.trial),
            Some(4)
        );
        let m = merit(&[
            (Some(-5.0), 2.0),
            (Some(3.0), 0.0),
            (Some(1.0), 0.0),
            (None, 0.0),
        ]);
        assert_eq!(m, vec![Some(5.0), Some(3.0), Some(1.0), None]);
    }

    #[test]
    fn probability_of_feasibility_is_the_normal_mass_inside_the_bounds() {
        // Φ(1) − Φ(−1) = 0.682689 for a two-sided bound one standard deviation either side.
        let p = probability_within(&c(Some(-1.0), Some(1.0)), 0.0, 1.0);
        assert!((p - 0.682_689_49).abs() < 1e-6, "{p}");
        // One-sided: Φ(2) = 0.977250.
        let p = probability_within(&c(None, Some(2.0)), 0.0, 1.0);
        assert!((p - 0.977_249_87).abs() < 1e-6, "{p}");
        assert_eq!(probability_within(&c(None, Some(0.0)), 0.5, 0.0), 0.0);
        assert_eq!(probability_within(&c(Some(0.0), None), 0.5, 0.0), 1.0);
    }
}
