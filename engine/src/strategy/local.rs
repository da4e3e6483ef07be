//! The local phase of the candidate strategy: a trust region on a local kriging model of the
//! incumbent's neighbourhood.
//!
//! The candidate steps explore well but cannot reach high precision: their candidates keep
//! `min_distance` (1e-3 of the unit cube) from every known point and their steps are a few
//! fixed fractions of the box, so on a smooth basin the incumbent stalls at about that
//! resolution. At the pure-exploitation weight the strategy instead fits a kriging model to
//! the evaluated points nearest the incumbent (DACE normalises their coordinates and values,
//! so the model has the resolution of the neighbourhood, whatever its size; with a quadratic
//! trend, see [`LocalTrend`]) and
//! proposes the minimiser of its mean within a box of half-width `radius` around the
//! incumbent, found by projected BFGS. The radius follows the classical trust-region rule
//! (Conn, Gould & Toint 2000, *Trust-Region Methods*, alg. 6.1.1; Powell's UOBYQA and
//! BOBYQA use the same with interpolation models): with ρ the actual over the predicted
//! decrease, the radius doubles when ρ ≥ `expand_ratio` and the step reached the boundary,
//! halves when ρ < `shrink_ratio` or the step failed. The proposal only has to keep
//! `min_distance_fraction·radius` from known points, so the reachable precision shrinks with
//! the radius instead of stopping at a fixed floor.

use super::distance::min_distance;
use super::surrogate::{Surrogate, SurrogateSettings, YTransform};
use super::Evaluated;
use crate::kriging::quasi_newton::{minimize_in_box, Stopping};
use crate::kriging::Regression;
use serde::{Deserialize, Serialize};

/// Settings of the local phase (see the module documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocalSettings {
    /// Points of the local model: `neighbors_per_input·(d + 1)` nearest the incumbent (with
    /// the global model's trend), unless `trend` applies.
    pub neighbors_per_input: usize,
    /// The first radius of a cycle, as a fraction of the neighbourhood's half-width (the
    /// largest coordinate distance of a neighbour from the incumbent).
    pub initial_radius: f64,
    /// The radius never exceeds this (unit cube).
    pub max_radius: f64,
    /// Below this radius (unit cube) the local phase has converged and stops proposing.
    pub min_radius: f64,
    pub expand_ratio: f64,
    pub shrink_ratio: f64,
    /// A local proposal keeps this fraction of the radius from every known point.
    pub min_distance_fraction: f64,
    /// Objective evaluations of the BFGS minimisation of the local mean.
    pub max_evaluations: usize,
    /// Whether an improvement of the cycle's best by a local step postpones the restart
    /// (resets the count of halvings without success): a basin that is still being refined
    /// keeps its cycle.
    pub defer_restart: bool,
    /// The local phase runs only while the candidate steps' scale is at most this (1: always):
    /// while the steps are wide the run is still choosing its basin, and the polished
    /// candidate, which may move far along a valley, serves the w = 1 step better.
    pub max_step_scale: f64,
    /// A trend of the local model's own, on a neighbourhood of its own size, large enough to
    /// determine it (None: the global model's trend on `neighbors_per_input·(d + 1)` points).
    /// Absent from checkpoints written before it: None.
    #[serde(default)]
    pub trend: Option<LocalTrend>,
}

/// The local model's trend (see `LocalSettings::trend`). A quadratic trend is the model of
/// classical trust-region methods (Conn, Gould & Toint 2000, ch. 6; Powell's UOBYQA): it
/// carries the curvature of a curved or ill-conditioned valley, which the constant-trend
/// kriging mean of a small neighbourhood flattens between its points; the kriging part then
/// models what the quadratic misses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LocalTrend {
    pub regression: Regression,
    /// Points of the local model with this trend: at least `neighbors_per_input·(d + 1)`.
    pub neighbors_per_input: usize,
    /// ... and at least this many per term of the trend ([`Regression::n_terms`]): where
    /// `neighbors_per_input·(d + 1)` points cannot determine the trend, the neighbourhood
    /// grows until it can. A quadratic has (d + 1)(d + 2)/2 terms, so with 8·(d + 1) points
    /// and 1.5 points per term the neighbourhood is 8·(d + 1) up to d = 8 and grows from
    /// d = 9 (at d = 10: 99 points for the 66 terms instead of 88). Until the run has that many
    /// points the local phase waits. The price is a theta search on that model at every local
    /// step: at d = 20 (347 points, 231 terms) a BBOB run of 600 evaluations took about 3 times
    /// the CPU of the constant-trend model's (docs/benchmarks.md). (Checkpoint formats 7–10
    /// stored a `redundancy` here, the points per term below which the trend was not used; a
    /// resumed payload reads it as this field.)
    pub min_points_per_term: f64,
}

impl LocalSettings {
    /// The local model's points and trend in dimension `d`, given the global model's trend.
    pub fn model_shape(&self, d: usize, global: Regression) -> (usize, Regression) {
        match &self.trend {
            Some(t) => {
                let per_term = (t.min_points_per_term * t.regression.n_terms(d) as f64).ceil();
                // A non-finite or negative setting asks for no minimum.
                let per_term = if per_term.is_finite() && per_term > 0.0 {
                    per_term as usize
                } else {
                    0
                };
                (
                    (t.neighbors_per_input * (d + 1)).max(per_term),
                    t.regression,
                )
            }
            None => (self.neighbors_per_input * (d + 1), global),
        }
    }
}

impl Default for LocalSettings {
    /// The default preset's, chosen with `bench/bbob/run.py --only krigopt --dims 2,5` (the
    /// egobox subset: f1–f24, instances 3–7, d = 2, 5, budget 30·d; ECDF at the budget, the
    /// engine without the local phase 0.234, egobox 0.258) and `krigopt bench strategies
    /// --seeds 100` (medians; without the phase: ackley 0.0171, rastrigin 5.97, rosenbrock
    /// 2.83, hartmann6 −3.3223 [q75 −3.266]):
    ///
    /// - the phase at every w = 1 step, radius floor 1e-9: BBOB 0.257 (f1 sphere 0.61 → 1.00),
    ///   ackley 0.0072, but rosenbrock 6.75 and hartmann6's q75 −3.203;
    /// - only once the candidate scale is ≤ 1/4 (`max_step_scale`): BBOB 0.261, ackley 0.0110,
    ///   rosenbrock 3.20 (on 30 seeds, 1/8: rosenbrock 3.34; 1/2: 4.84);
    /// - and a radius floor of 1e-3 (`min_radius`; the phase then stops instead of crowding
    ///   the global model with near-duplicates): BBOB 0.259 (f1 0.96), rosenbrock 2.97; a
    ///   floor of 1e-2: rosenbrock 2.79 but BBOB 0.252 (f1 0.83).
    ///
    /// Not kept: no restart deferral (BBOB 0.246, f1 0.69: with BBOB's offset optima the
    /// success test `1e-3·|best|` counts the refinement as failures and restarts the basin;
    /// hartmann6's q75 back to −3.266); deferral only in the second half of the budget (BBOB
    /// 0.248, hartmann6 q75 still −3.203); skipping the next local step after a poor one
    /// (BBOB 0.248); the local step only when its prediction is below the polished
    /// candidate's (rosenbrock 3.97); 8·(d + 1) neighbours (with the phase at every w = 1
    /// step; on 30 seeds rosenbrock 5.35, without the phase 2.79); a restart as soon as the
    /// phase has converged (radius below `min_radius`) instead of after the step schedule's
    /// halvings (BBOB 0.254; hartmann6 still 65 and 66 of 100 runs in the global basin, seeds
    /// 1–100 and 101–200, the same as without it).
    ///
    /// The local model's trend and neighbourhood (`trend`; BBOB here is the egobox subset,
    /// then its smooth group f1, f2, f5, f8–f12, 80 problems; before: 0.259, smooth 0.372,
    /// d = 2 0.298, d = 5 0.221, egobox 0.258 / 0.424 / 0.319 / 0.198). A quadratic trend on
    /// k·(d + 1) points at every d: k = 4: 0.256 / 0.374; 5: 0.262 / 0.372; 6: 0.259 / 0.379;
    /// 7: 0.264 / 0.394; 8: 0.271 / 0.399 (d = 2 0.319, d = 5 0.224); 10: 0.261 / 0.381; 12:
    /// 0.255 / 0.372. The gain is at d = 2 (and 3); at d = 5 every k stays within 0.221–0.229,
    /// and `bench strategies --seeds 100` is worse on rosenbrock5 (k = 8: 4.00, k = 4: 4.02,
    /// against 2.97; k = 4 also ackley5 0.0226 against 0.0137), so the trend was used only where
    /// its neighbourhood had ≥ 3 points per term (d ≤ 3) and d ≥ 4 kept the constant-trend
    /// model. On fresh instances 8–15 at d = 2 (192 problems, krigopt alone): constant
    /// trend on 4(d + 1) 0.293 / smooth 0.434; quadratic on 7(d + 1) 0.300 / 0.457, 8(d + 1)
    /// 0.306 / 0.474, 10(d + 1) 0.305 / 0.458. At d = 3 (instances 3–7, 120 problems): 0.269 /
    /// 0.375 → 0.276 / 0.386. The default: BBOB 0.270, smooth 0.391, d = 2 0.319 (f7 0.29 →
    /// 0.40, f8 0.21 → 0.25, f9 0.22 → 0.26, f12 0.10 → 0.22; lost: f2 0.31 → 0.28, f16 0.25 →
    /// 0.20, f10 0.084 → 0.069). Not kept: a linear trend on 8(d + 1) (0.263 / 0.381, f2 −0.05);
    /// the local theta by the gradient search with θ ≥ 1e-6 (constant trend 0.261 / 0.382 but
    /// f10 0.059; with the quadratic on 8(d + 1) 0.271 / 0.403, f10 0.053); with the quadratic
    /// on 8(d + 1), `max_step_scale` 1/2 (0.274 / 0.398; 1/2 had cost rosenbrock5 before) or
    /// `min_radius` 1e-4 (0.271 / 0.398).
    ///
    /// The quadratic trend at every d (`min_points_per_term`; third round, engine 582bc3e,
    /// when the late phase, its early start and the 10-point design at d = 2 had changed the
    /// runs around the local steps). At d = 10 the constant-trend model of 44 points failed
    /// every local step of a sphere run (f1, instance 3: seven steps, each worse than the
    /// incumbent, each halving the radius) and f1 reached 0.77 of its targets; the quadratic
    /// on 99 points hit the optimum to the last bit at its first step. BBOB ECDF at the budget,
    /// d = 5 / d = 10, instances 3–7 and unseen 8–12 (`bench/bbob/run.py --methods krigopt
    /// --dims 5 --instances 8-12`): constant trend (before) 0.245 / 0.187 and 0.226 / 0.187;
    /// quadratic with ≥ 1.5 points per term (48 points at d = 5, 99 at d = 10) 0.251 / 0.194
    /// and 0.235 / 0.198; ≥ 2 per term (d = 10: 132 points) – / 0.194; ≥ 3 per term (63, 198
    /// points) 0.248 / 0.196 and 0.239 / 0.194 at 1.4 times the CPU of 1.5 at d = 10. The gain
    /// is f1 (d = 10 0.77 → 1.00 on both blocks), f2 at d = 5 (0.455 → 0.529, 0.396 → 0.463)
    /// and f8, f9 at d = 5 8–12; f14 at d = 10 loses 0.02–0.03. d ≤ 3 are unchanged (their
    /// 8·(d + 1) points already exceed 3 per term). `bench strategies --seeds 100` (medians)
    /// at 1.5: ackley5 0.0101, rastrigin5 5.9700, rosenbrock5 1.87 against 0.0114, 5.9700,
    /// 1.91; hartmann6 (d = 6, 56 points of 28 terms) in its global basin in 75 and 74 of
    /// seeds 1–100 and 101–200 against 76 and 77 (at 3 per term: 73 and 77).
    fn default() -> Self {
        LocalSettings {
            neighbors_per_input: 4,
            initial_radius: 0.5,
            max_radius: 0.2,
            min_radius: 1e-3,
            expand_ratio: 0.75,
            shrink_ratio: 0.25,
            min_distance_fraction: 1e-3,
            max_evaluations: 60,
            defer_restart: true,
            max_step_scale: 0.25,
            trend: Some(LocalTrend {
                regression: Regression::Quadratic,
                neighbors_per_input: 8,
                min_points_per_term: 1.5,
            }),
        }
    }
}

/// A local proposal waiting for its value.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Step {
    trial: u64,
    best_before: f64,
    predicted: f64,
    /// Whether the step reached the trust region's boundary.
    on_boundary: bool,
}

/// The state of the local phase (part of the strategy state, so it is checkpointed).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrustRegion {
    /// None until the first local step of the cycle.
    radius: Option<f64>,
    pending: Vec<Step>,
}

/// What a local proposal found: the point, the local mean there, and whether it lies on the
/// trust region's boundary.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalProposal {
    pub x: Vec<f64>,
    pub predicted: f64,
    pub on_boundary: bool,
}

impl TrustRegion {
    pub fn radius(&self) -> Option<f64> {
        self.radius
    }

    /// Forgets the radius (a new cycle starts from its own neighbourhood).
    pub fn reset(&mut self) {
        *self = TrustRegion::default();
    }

    /// Whether the local phase has converged (the radius fell below `min_radius`).
    pub fn converged(&self, s: &LocalSettings) -> bool {
        self.radius.is_some_and(|r| r < s.min_radius)
    }

    /// Proposes the minimiser of a local kriging mean around `center` (the incumbent, value
    /// `best`), or None when there are too few neighbours, the model cannot be fitted, the
    /// phase has converged, or the model predicts no decrease at the allowed distance from the
    /// known points (the radius then halves). `data` are the evaluated points the model may
    /// use; `avoid` every known point.
    #[allow(clippy::too_many_arguments)]
    pub fn propose(
        &mut self,
        s: &LocalSettings,
        surrogate: &SurrogateSettings,
        center: &[f64],
        best: f64,
        data: &[Evaluated],
        avoid: &[Vec<f64>],
        seed: u64,
    ) -> Option<LocalProposal> {
        if self.converged(s) {
            return None;
        }
        let d = center.len();
        let (k, regression) = s.model_shape(d, surrogate.regression);
        let mut near: Vec<(f64, &[f64], f64)> = data
            .iter()
            .filter_map(|e| {
                let y = e.y?;
                let dist =
                    e.x.iter()
                        .zip(center)
                        .map(|(a, b)| (a - b).abs())
                        .fold(0.0, f64::max);
                Some((dist, e.x.as_slice(), y))
            })
            .collect();
        if near.len() < k {
            return None;
        }
        near.sort_by(|a, b| a.0.total_cmp(&b.0));
        near.truncate(k);
        let spread = near.last().map_or(0.0, |n| n.0);
        if spread <= 0.0 {
            return None;
        }
        let radius = *self
            .radius
            .get_or_insert((s.initial_radius * spread).min(s.max_radius));
        let xs: Vec<Vec<f64>> = near.iter().map(|n| n.1.to_vec()).collect();
        let ys: Vec<f64> = near.iter().map(|n| n.2).collect();
        // The neighbourhood is one basin: no capping, one search at every step.
        let local = SurrogateSettings {
            y_transform: YTransform::None,
            theta_refit_growth: 0.0,
            regression,
            ..surrogate.clone()
        };
        let model = local.fit(&xs, &ys, seed).ok().flatten()?;
        let found = minimise_mean(&model, center, radius, s.max_evaluations);
        let clear = min_distance(&found.x, avoid) >= s.min_distance_fraction * radius;
        if !(clear && found.predicted < best && found.predicted.is_finite()) {
            self.radius = Some(radius * 0.5);
            return None;
        }
        Some(found)
    }

    /// Remembers a local proposal that became `trial`.
    pub fn record(&mut self, trial: u64, best_before: f64, p: &LocalProposal) {
        self.pending.push(Step {
            trial,
            best_before,
            predicted: p.predicted,
            on_boundary: p.on_boundary,
        });
    }

    /// A told result; returns whether it was a local step that improved on the best value
    /// it started from. Updates the radius by the trust-region rule.
    pub fn observe(&mut self, s: &LocalSettings, trial: u64, y: Option<f64>) -> bool {
        let Some(i) = self.pending.iter().position(|p| p.trial == trial) else {
            return false;
        };
        let step = self.pending.swap_remove(i);
        let Some(radius) = self.radius else {
            return false;
        };
        let predicted_decrease = step.best_before - step.predicted;
        let (rho, improved) = match y {
            Some(v) if predicted_decrease > 0.0 => (
                (step.best_before - v) / predicted_decrease,
                v < step.best_before,
            ),
            Some(v) => (0.0, v < step.best_before),
            None => (f64::NEG_INFINITY, false),
        };
        let r = if rho >= s.expand_ratio && step.on_boundary {
            (radius * 2.0).min(s.max_radius)
        } else if rho < s.shrink_ratio {
            radius * 0.5
        } else {
            radius
        };
        self.radius = Some(r);
        improved
    }
}

/// The minimiser of the model's mean over the box `center ± radius` (clipped to the unit
/// cube) by projected BFGS from `center`, in box coordinates z ∈ [−1, 1]^d (x = center +
/// radius·z) so that the minimiser's tolerances do not depend on the radius.
fn minimise_mean(
    model: &Surrogate,
    center: &[f64],
    radius: f64,
    max_evaluations: usize,
) -> LocalProposal {
    let d = center.len();
    let lower: Vec<f64> = center
        .iter()
        .map(|c| ((c - radius).max(0.0) - c) / radius)
        .collect();
    let upper: Vec<f64> = center
        .iter()
        .map(|c| ((c + radius).min(1.0) - c) / radius)
        .collect();
    let to_x = |z: &[f64]| -> Vec<f64> {
        z.iter()
            .zip(center)
            .map(|(zi, c)| (c + radius * zi).clamp(0.0, 1.0))
            .collect()
    };
    // Values relative to the centre's, scaled by the model's own spread, so that the
    // tolerances are relative.
    let m0 = model.model.predict(center);
    let scale = model.model.std_y.max(f64::MIN_POSITIVE);
    let mut objective = |z: &[f64], g: &mut [f64]| -> f64 {
        let p = model.model.predict_with_gradients(&to_x(z));
        for (gi, dy) in g.iter_mut().zip(&p.dy) {
            *gi = dy * radius / scale;
        }
        (p.y - m0) / scale
    };
    let min = minimize_in_box(
        &vec![0.0; d],
        &lower,
        &upper,
        &mut objective,
        Stopping {
            max_evaluations,
            gradient_tolerance: 1e-10,
            value_tolerance: 0.0,
        },
    );
    let on_boundary = min
        .x
        .iter()
        .zip(lower.iter().zip(&upper))
        .any(|(z, (lo, hi))| (z - lo).abs() < 1e-6 || (hi - z).abs() < 1e-6);
    let x = to_x(&min.x);
    LocalProposal {
        predicted: model.model.predict(&x),
        x,
        on_boundary,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quadratic_data(center: &[f64], n: usize) -> Vec<Evaluated> {
        (0..n)
            .map(|i| {
                let t = i as f64;
                let x = vec![(t * 0.618_034 + 0.05) % 1.0, (t * 0.414_214 + 0.1) % 1.0];
                let y = 3.0 * (x[0] - center[0]).powi(2) + (x[1] - center[1]).powi(2) + 7.0;
                Evaluated {
                    trial: i as u64,
                    x,
                    y: Some(y),
                    g: Vec::new(),
                    y_var: None,
                }
            })
            .collect()
    }

    /// Every known point (what a proposal must keep clear of), and the best value and point.
    fn known_and_best(data: &[Evaluated]) -> (Vec<Vec<f64>>, f64, Vec<f64>) {
        let avoid = data.iter().map(|e| e.x.clone()).collect();
        let (best, center) = data
            .iter()
            .filter_map(|e| e.y.map(|y| (y, e.x.clone())))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        (avoid, best, center)
    }

    /// The largest coordinate distance (the trust region's norm).
    fn max_norm_distance(a: &[f64], b: &[f64]) -> f64 {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    }

    /// On a quadratic whose minimiser lies inside the box, the minimisation lands on the
    /// analytic minimiser of the model's mean: the mean's gradient vanishes there, and the
    /// point is where the true quadratic's minimum is (the gauss model of a quadratic from 30
    /// points reproduces it closely).
    #[test]
    fn the_minimiser_of_the_mean_is_found_to_high_precision() {
        let truth = [0.37, 0.61];
        let data = quadratic_data(&truth, 30);
        let xs: Vec<Vec<f64>> = data.iter().map(|e| e.x.clone()).collect();
        let ys: Vec<f64> = data.iter().map(|e| e.y.unwrap_or(f64::NAN)).collect();
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            alternative_correlations: Vec::new(),
            ..SurrogateSettings::default()
        };
        let m = settings.fit(&xs, &ys, 1).unwrap().unwrap();
        let p = minimise_mean(&m, &[0.3, 0.5], 0.2, 200);
        let g = m.model.predict_with_gradients(&p.x).dy;
        let gnorm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!(gnorm < 1e-5, "gradient {g:?} at {:?}", p.x);
        assert!(!p.on_boundary);
        assert!(
            (p.x[0] - truth[0]).abs() < 1e-3 && (p.x[1] - truth[1]).abs() < 1e-3,
            "{:?}",
            p.x
        );
        // Any small move from it raises the mean.
        for dz in [[1e-4, 0.0], [0.0, 1e-4], [-1e-4, 0.0], [0.0, -1e-4]] {
            let q = [p.x[0] + dz[0], p.x[1] + dz[1]];
            assert!(m.model.predict(&q) > p.predicted);
        }
        // A box that excludes the minimiser: the solution is on its boundary, the nearest
        // edge in the direction of the minimiser.
        let p = minimise_mean(&m, &[0.1, 0.61], 0.05, 200);
        assert!(p.on_boundary);
        assert!((p.x[0] - 0.15).abs() < 1e-9, "{:?}", p.x);
        assert!((p.x[1] - 0.61).abs() < 0.01, "{:?}", p.x);
    }

    /// The radius rule: it starts at `initial_radius` of the neighbourhood, doubles after a
    /// step to the boundary that delivered the predicted decrease, stays after a good interior
    /// step, halves after a poor step or a failure, and is capped at `max_radius`.
    #[test]
    fn the_radius_expands_and_shrinks_by_the_ratio_of_actual_to_predicted_decrease() {
        let s = LocalSettings::default();
        let truth = [0.37, 0.61];
        let data = quadratic_data(&truth, 30);
        let avoid: Vec<Vec<f64>> = data.iter().map(|e| e.x.clone()).collect();
        let best = data
            .iter()
            .filter_map(|e| e.y.map(|y| (y, e.x.clone())))
            .min_by(|a, b| a.0.total_cmp(&b.0))
            .unwrap();
        let mut tr = TrustRegion::default();
        let p = tr
            .propose(
                &s,
                &SurrogateSettings::default(),
                &best.1,
                best.0,
                &data,
                &avoid,
                1,
            )
            .expect("a local step");
        // The 24 nearest of 30 points (8·(d + 1) with the quadratic trend at d = 2, see
        // `the_local_neighbourhood_grows_until_it_determines_the_quadratic`): the radius is half
        // their spread, capped at 0.2.
        let k = 24;
        let mut dist: Vec<f64> = avoid
            .iter()
            .map(|x| (x[0] - best.1[0]).abs().max((x[1] - best.1[1]).abs()))
            .collect();
        dist.sort_by(f64::total_cmp);
        let r0 = (0.5 * dist[k - 1]).min(0.2);
        assert_eq!(tr.radius(), Some(r0));
        assert!(p.predicted < best.0);
        let step = |tr: &mut TrustRegion, trial: u64, predicted: f64, edge: bool, y: f64| {
            let q = LocalProposal {
                x: vec![0.5, 0.5],
                predicted,
                on_boundary: edge,
            };
            tr.record(trial, 10.0, &q);
            tr.observe(&s, trial, Some(y))
        };
        // Predicted decrease 1, actual 0.9 on the boundary: doubles.
        assert!(step(&mut tr, 100, 9.0, true, 9.1));
        assert_eq!(tr.radius(), Some((2.0 * r0).min(0.2)));
        let r1 = tr.radius().unwrap();
        // The same inside the region: unchanged.
        assert!(step(&mut tr, 101, 9.0, false, 9.1));
        assert_eq!(tr.radius(), Some(r1));
        // Actual 0.1 of the predicted 1 (an improvement still): halves.
        assert!(step(&mut tr, 102, 9.0, false, 9.9));
        assert_eq!(tr.radius(), Some(r1 / 2.0));
        // Worse than the start: halves, not an improvement.
        assert!(!step(&mut tr, 103, 9.0, true, 10.5));
        assert_eq!(tr.radius(), Some(r1 / 4.0));
        // A failed evaluation halves.
        tr.record(104, 10.0, &p);
        assert!(!tr.observe(&s, 104, None));
        assert_eq!(tr.radius(), Some(r1 / 8.0));
        // Trials that are not local steps leave it alone.
        assert!(!tr.observe(&s, 7, Some(0.0)));
        assert_eq!(tr.radius(), Some(r1 / 8.0));
        // Expansion stops at max_radius.
        for t in 200..220 {
            step(&mut tr, t, 9.0, true, 9.0);
        }
        assert_eq!(tr.radius(), Some(s.max_radius));
        // Below min_radius the phase has converged and proposes nothing.
        tr.radius = Some(s.min_radius / 2.0);
        assert!(tr.converged(&s));
        assert!(tr
            .propose(
                &s,
                &SurrogateSettings::default(),
                &best.1,
                best.0,
                &data,
                &avoid,
                1
            )
            .is_none());
    }

    /// When every point of the box is too close to a known point to be proposed (here the
    /// distance floor, 3 radii, exceeds the box's half-diagonal √2 radii from the incumbent),
    /// nothing is proposed and the radius halves, so the next attempt looks closer.
    #[test]
    fn no_room_for_a_step_halves_the_radius() {
        let s = LocalSettings {
            min_distance_fraction: 3.0,
            ..LocalSettings::default()
        };
        let data = quadratic_data(&[0.37, 0.61], 30);
        let (avoid, best, center) = known_and_best(&data);
        let mut tr = TrustRegion::default();
        let sur = SurrogateSettings::default();
        assert!(tr
            .propose(&s, &sur, &center, best, &data, &avoid, 1)
            .is_none());
        let r0 = tr.radius().unwrap();
        assert!(tr
            .propose(&s, &sur, &center, best, &data, &avoid, 1)
            .is_none());
        assert_eq!(tr.radius(), Some(r0 / 2.0));
        // With the usual floor there is room, and the step is predicted to improve.
        let mut tr = TrustRegion::default();
        let p = tr
            .propose(
                &LocalSettings::default(),
                &sur,
                &center,
                best,
                &data,
                &avoid,
                1,
            )
            .expect("a step");
        assert!(p.predicted < best);
    }

    /// The quadratic trend is used at every d, on 8·(d + 1) points or 1.5 per term of its
    /// (d + 1)(d + 2)/2 terms, whichever is more: 8·(d + 1) up to d = 8, more from d = 9.
    /// Without a trend the local model has 4·(d + 1) points and the global model's trend.
    #[test]
    fn the_local_neighbourhood_grows_until_it_determines_the_quadratic() {
        let s = LocalSettings::default();
        let c = Regression::Constant;
        let q = Regression::Quadratic;
        assert_eq!(s.model_shape(1, c), (16, q));
        assert_eq!(s.model_shape(2, c), (24, q));
        assert_eq!(s.model_shape(3, c), (32, q));
        assert_eq!(s.model_shape(4, c), (40, q));
        assert_eq!(s.model_shape(5, c), (48, q));
        // 28 terms: 8·7 = 56 ≥ 42.
        assert_eq!(s.model_shape(6, c), (56, q));
        // 45 terms: 8·9 = 72 ≥ 67.5.
        assert_eq!(s.model_shape(8, c), (72, q));
        // 55 terms: 1.5·55 = 82.5 → 83 > 80.
        assert_eq!(s.model_shape(9, c), (83, q));
        // 66 terms: 99 > 88.
        assert_eq!(s.model_shape(10, Regression::Linear), (99, q));
        // 231 terms at d = 20: 347.
        assert_eq!(s.model_shape(20, c), (347, q));
        let plain = LocalSettings {
            trend: None,
            ..LocalSettings::default()
        };
        assert_eq!(plain.model_shape(2, c), (12, c));
        assert_eq!(
            plain.model_shape(10, Regression::Linear),
            (44, Regression::Linear)
        );
    }

    /// At d = 10 the default local model is the quadratic on 99 points: on a rotated quadratic
    /// of condition 100 (axes turned by a Householder reflection), sampled at 120 scattered
    /// points none of which is within 0.03 of its minimiser, one local step from the best point
    /// lands on the analytic minimiser (the BBOB sphere at d = 10 did so to the last bit; the
    /// constant-trend model of 44 points it replaced failed every step there). With 98 points
    /// the phase waits.
    #[test]
    fn a_ten_dimensional_quadratic_is_solved_in_one_local_step() {
        let d = 10;
        let truth: Vec<f64> = (0..d).map(|j| 0.45 + 0.01 * j as f64).collect();
        let v: Vec<f64> = (0..d).map(|j| 1.0 + j as f64).collect();
        let vv: f64 = v.iter().map(|a| a * a).sum();
        let f = |x: &[f64]| {
            let u: Vec<f64> = x.iter().zip(&truth).map(|(a, b)| a - b).collect();
            let vu: f64 = v.iter().zip(&u).map(|(a, b)| a * b).sum();
            (0..d)
                .map(|j| {
                    let hu = u[j] - 2.0 * v[j] * vu / vv;
                    10f64.powf(2.0 * j as f64 / 9.0) * hu * hu
                })
                .sum::<f64>()
                + 3.0
        };
        // Weyl sequences with the square roots of the first ten primes.
        let primes = [2.0, 3.0, 5.0, 7.0, 11.0, 13.0, 17.0, 19.0, 23.0, 29.0f64];
        let data: Vec<Evaluated> = (1..=120)
            .map(|i| {
                (0..d)
                    .map(|j| truth[j] - 0.3 + 0.6 * ((i as f64 * primes[j].sqrt()) % 1.0))
                    .collect::<Vec<f64>>()
            })
            .filter(|x| x.iter().zip(&truth).any(|(a, b)| (a - b).abs() > 0.03))
            .enumerate()
            .map(|(i, x)| Evaluated {
                trial: i as u64,
                y: Some(f(&x)),
                x,
                g: Vec::new(),
                y_var: None,
            })
            .collect();
        assert!(data.len() >= 99);
        let (avoid, best, center) = known_and_best(&data);
        let s = LocalSettings::default();
        let mut tr = TrustRegion::default();
        // With one point fewer than the 99 the quadratic needs, the phase waits: no proposal,
        // and no radius is set, so the first real step starts from the full radius.
        let sur = SurrogateSettings::default();
        assert!(tr
            .propose(&s, &sur, &center, best, &data[..98], &avoid, 1)
            .is_none());
        assert_eq!(tr.radius(), None);
        let p = tr
            .propose(&s, &sur, &center, best, &data, &avoid, 1)
            .expect("a local step");
        let radius = tr.radius().unwrap();
        let reach = max_norm_distance(&center, &truth);
        assert!(
            reach < radius,
            "the minimiser {reach} outside the radius {radius}"
        );
        let err = max_norm_distance(&p.x, &truth);
        assert!(
            err < 1e-4,
            "error {err:e}, best {best}, step's value {}",
            f(&p.x)
        );
        assert!(
            f(&p.x) - 3.0 < 1e-6 * (best - 3.0),
            "{} from {best}",
            f(&p.x)
        );
    }

    /// With the quadratic trend, the local mean of a rotated, ill-conditioned quadratic
    /// (condition 100, axes at 30°) is the quadratic itself: its minimiser is the analytic one
    /// to high precision, from 24 scattered points of which none is near it (with the constant
    /// trend the same fit misses it by about 2e-2).
    #[test]
    fn the_quadratic_trend_recovers_an_ill_conditioned_valley() {
        let truth = [0.52, 0.47];
        let (c, sn) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
        let f = |x: &[f64]| {
            let (u, v) = (x[0] - truth[0], x[1] - truth[1]);
            let (a, b) = (c * u + sn * v, -sn * u + c * v);
            100.0 * a * a + b * b + 3.0
        };
        let xs: Vec<Vec<f64>> = (0..24)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034 + 0.05) % 1.0, (t * 0.414_214 + 0.1) % 1.0]
            })
            .filter(|x| (x[0] - truth[0]).abs().max((x[1] - truth[1]).abs()) > 0.02)
            .collect();
        let ys: Vec<f64> = xs.iter().map(|x| f(x)).collect();
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            regression: Regression::Quadratic,
            ..SurrogateSettings::default()
        };
        let m = settings.fit(&xs, &ys, 1).unwrap().unwrap();
        let p = minimise_mean(&m, &[0.4, 0.4], 0.3, 200);
        assert!(!p.on_boundary);
        let err = (p.x[0] - truth[0]).abs().max((p.x[1] - truth[1]).abs());
        assert!(err < 1e-5, "{:?}, error {err:e}", p.x);
        assert!((p.predicted - 3.0).abs() < 1e-6, "{}", p.predicted);
    }
}
