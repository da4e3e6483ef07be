//! The late phase of the candidate strategy: in the last part of the budget, the point that
//! maximises the log expected improvement ([`super::log_ei`]) of the global model.
//!
//! The candidate steps choose by a weighted sum of the prediction and the distance, whose
//! weights cycle whatever the model's uncertainty; the local phase ([`super::local`]) sees only
//! the incumbent's neighbourhood. Near the end of a run there is no budget left to find and
//! refine a new basin, and EI (Jones, Schonlau & Welch 1998) weighs the two by the model
//! itself: it exploits where the model is confident and explores only where an improvement
//! is likely. LogEI (Ament et al. 2023) keeps the maximisation well posed where EI underflows.
//! The maximiser is searched over the whole box: the candidate strategy's own perturbed
//! candidates plus uniform ones are scored, the best few start a projected BFGS ascent of
//! LogEI with the predictor's analytic gradients.

use super::distance::{min_distance, min_distances};
use super::log_ei::log_ei_with_gradient;
use super::surrogate::Surrogate;
use crate::kriging::quasi_newton::{minimize_in_box, Stopping};
use crate::kriging::{GradientWorkspace, PointPrediction, PredictWorkspace};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Which steps of the late phase take the LogEI maximiser.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LateSteps {
    /// Every step.
    Every,
    /// Every step the local phase does not take (the local phase keeps its w = 1 steps).
    BesideLocal,
}

/// An earlier start of the late phase for a model that has shown it predicts the objective:
/// from `floor` of the budget on, a step is a late-phase step when the global model's
/// leave-one-out residuals at its `last` most recent sites ([`KrigingModel::last_loo_residuals`],
/// in units of the modelled values' standard deviation) are all within `tolerance`. On a smooth
/// function the model predicts the points the search adds, and LogEI refines; on a multimodal
/// one the candidate steps' hops land where the model did not expect them, and they go on.
/// A deterministic function of the history (the model is); the strategy keeps only the last
/// step's verdict, which holds restarts (see [`LateSettings::early`]).
///
/// [`KrigingModel::last_loo_residuals`]: crate::kriging::model::KrigingModel::last_loo_residuals
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EarlyStart {
    /// The fraction of the budget before which the phase never starts.
    pub floor: f64,
    /// The most recent training sites of the model that are checked.
    pub last: usize,
    /// The largest |leave-one-out residual| that counts as predicted, in units of the modelled
    /// values' standard deviation.
    pub tolerance: f64,
    /// Whether the early phase leaves the candidate steps of weight ≤ `wide_weight` (the
    /// exploring ones) as they are; from `start` on, the phase's `steps` apply.
    pub wide_weight: Option<f64>,
}

/// Settings of the late phase (see the module documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LateSettings {
    /// The phase starts at this fraction of the budget (trial number ≥ start·budget); a run
    /// without a budget has no late phase.
    pub start: f64,
    /// An earlier, model-dependent start (None: `start` only). Restarts are held from `start`
    /// on, and before it while the last step's model was confident: a cycle converged on a
    /// smooth basin would otherwise restart when its fine LogEI steps stop counting as
    /// successes (BBOB f1 at d = 5 lost 3 of 5 runs' last targets that way).
    pub early: Option<EarlyStart>,
    pub steps: LateSteps,
    /// Whether the candidate steps may still restart from a fresh design during the phase
    /// (a fresh design at the end of the budget cannot be refined any more).
    pub restarts: bool,
    /// The strategy's perturbed candidates scored, per input: the first ones drawn, a random
    /// subset since the draws are independent. Scoring costs one triangular solve per point,
    /// the bulk of a late step beside the ascent.
    pub candidates_per_dim: usize,
    /// Uniform candidates per input scored beside the strategy's perturbed candidates.
    pub uniform_per_dim: usize,
    /// The best candidates by LogEI from which the ascent starts (the incumbent is one more).
    pub starts: usize,
    /// Evaluations of each ascent.
    pub max_evaluations: usize,
    /// The proposal keeps this distance (unit cube) from every known point.
    pub min_distance: f64,
}

impl Default for LateSettings {
    /// The default preset's, chosen with `bench/bbob/run.py --only krigopt --dims 2,5` (the
    /// egobox subset: f1–f24, instances 3–7, d = 2, 5, budget 30·d, 240 problems; ECDF at the
    /// budget / its smooth group f1, f2, f5, f8–f12 / d = 2 / d = 5; without the late phase
    /// 0.270 / 0.391 / 0.319 / 0.221, egobox 0.258 / 0.424 / 0.319 / 0.198):
    ///
    /// - every step from 0.7 of the budget (`LateSteps::Every`): 0.268 / 0.394 / 0.300 / 0.236;
    ///   from 0.6: 0.269 / 0.395 / 0.300 / 0.238. d = 5 gains on every smooth function
    ///   (f2 +0.17), d = 2 loses f7 (step ellipsoid: EI has nothing to go by on its
    ///   plateaus) and f12, whose quadratic-trend local steps it replaced;
    /// - beside the local phase (`LateSteps::BesideLocal`) from 0.85: 0.274 / 0.400 / 0.322 /
    ///   0.226 (the default); 0.7: 0.273 / 0.400 / 0.312 / 0.234 (restarts allowed in the
    ///   phase: 0.272 / 0.397, so they are held, which also saves the design of a cycle that
    ///   cannot be refined); 0.5: 0.279 / 0.426 / 0.316 / 0.241; 0.4: 0.274 / 0.418 / 0.308 /
    ///   0.240;
    ///   0.3: 0.277 / 0.446 / 0.314 / 0.241 (f1 0.98 → 1.00, f2 0.28 → 0.46, f8 0.25 →
    ///   0.30, f9 0.26 → 0.36, f12 0.22 → 0.30; f10 0.069 → 0.073, f11 0.076 → 0.076; lost f7
    ///   at d = 2, 0.64 → 0.44, and 0.04–0.09 on f4, f6, f17, f19–f21 at d = 2); 0 (every adaptive
    ///   step): 0.275 / 0.431 / 0.323 / 0.226.
    ///
    /// On unseen instances 8–12 (d = 2, 5, krigopt alone): without 0.261 / smooth 0.389, 0.5:
    /// 0.273 / 0.423, 0.3: 0.281 / 0.447, 0.85: 0.263 / 0.401. But `krigopt bench strategies
    /// --seeds 100` (without: ackley5 0.0137, rastrigin5 5.97, rosenbrock5 2.97): from 0.3
    /// rastrigin5 12.9 and ackley5's q75 2.3 (LogEI settles in a local basin that the
    /// candidate steps' wide hops would leave; allowing restarts: ackley5 q75 1.9); from 0.7
    /// rastrigin5 5.97; from 0.85 ackley5 0.0124, rastrigin5 5.97, rosenbrock5 2.42, branin and
    /// hartmann6 unchanged. So the fixed start is 0.85, the latest start measured, which keeps
    /// every median.
    ///
    /// The early start ([`EarlyStart`]) takes the smooth group's gain of a start at 0.3 where
    /// the model shows it has earned it: from 0.3 of the budget, a step is a late-phase step
    /// when the leave-one-out residuals of the model's last 5 sites are within `tolerance`
    /// (units of the modelled values' spread). Measured the same way (egobox subset all /
    /// smooth / d = 2 / d = 5 / f7 at d = 2; `bench strategies --seeds 100` medians of
    /// ackley5 / rastrigin5 / rosenbrock5, against the fixed 0.85's 0.0124 / 5.97 / 2.42):
    ///
    /// - tolerance 0.1: 0.277 / 0.407 / 0.324 / 0.231 / 0.643;
    /// - 0.2: 0.284 / 0.432 / 0.324 / 0.243 / 0.533; 0.0114 / 5.97 (q75 10.2 against 9.95) /
    ///   1.61; branin 0.3979, hartmann6 −3.3224 with its q75 −3.322 (against −3.203: fewer
    ///   runs left in the local basin); seeds 101–200 (the fixed 0.85 in brackets): ackley5
    ///   0.0119 (0.0114), rastrigin5 5.9701 (5.9698), rosenbrock5 1.84 (2.64);
    /// - **0.2 with restarts held while the model is confident (the default): 0.284 / 0.434 /
    ///   0.324 / 0.245 / 0.533** (f1 at d = 5 0.965 → 0.988, f10 0.004 → 0.016); ackley5,
    ///   rastrigin5, rosenbrock5 as without (0.0114 / 5.97 / 1.61), hartmann6 −3.3224 with
    ///   its q75 −3.288;
    /// - 0.3: 0.287 / 0.436 / 0.332 / 0.243 / 0.533; 0.0101 / 6.47 (quartiles 3.73, 10.6
    ///   against 2.99, 9.95) / 1.54: rastrigin5 worse, so not taken;
    /// - 1.0 (about always from 0.3, but restarts not held before 0.85): 0.280 / 0.433 /
    ///   0.318 / 0.242 / 0.455;
    /// - 0.3 checked on the last 10 sites: 0.281 / 0.422; leaving the candidate steps of
    ///   weight ≤ 0.25 (`wide_weight: Some(0.25)`): 0.282 / 0.421, of weight 0 only: 0.284 /
    ///   0.427; only while the likelihood chose the gauss family: 0.278 / 0.409.
    ///
    /// On unseen instances 8–12 (each rule chosen on 3–7 before it was run there), the
    /// default: 0.275 / smooth 0.423 / d = 2 0.319 / d = 5 0.231 (the fixed 0.85: 0.263 /
    /// 0.401 / 0.307 / 0.220; from 0.3: 0.281 / 0.447; tolerance 0.2 without holding
    /// restarts: 0.273 / 0.417, its f1 at d = 5 0.894); f7 at d = 2 0.302 → 0.420, f2 at
    /// d = 5 0.380 → 0.482, f1 at d = 5 0.961 → 0.996.
    ///
    /// The search's size keeps a late step under the 2 ms of an adaptive step at n = 150,
    /// d = 5 (`krigopt bench step`): scoring a point by LogEI costs one triangular solve
    /// (about 1.8 µs), an ascent evaluation with both gradients about 8 µs. The first
    /// settings (100·d of the strategy's candidates and 100·d uniform ones, 4 starts, 40
    /// evaluations each) took 4.9 ms per late step on the same code (21 ms before the
    /// gradient's single back substitution, [`crate::kriging::KrigingModel::
    /// predict_with_gradients_in`]); 20·d + 20·d, 2 starts, 25 evaluations take 1.7 ms, and
    /// measure the same (with the fixed 0.85 start, before the early one): BBOB egobox subset
    /// 0.274 / smooth 0.397 / d = 2 0.324 / d = 5 0.225 against 0.274 / 0.398 / 0.321 / 0.226
    /// with the first settings; `bench strategies`
    /// ackley5 0.0138 against 0.0124 on seeds 1–100 but 0.0113 against 0.0114 on seeds
    /// 101–200 (each of 4 starts, 100·d candidates or 100·d uniform points alone gives
    /// 0.0126–0.0128 on seeds 1–100: the medians' noise), rosenbrock5 2.29 against 2.42,
    /// the other three unchanged. With this search and the early start, the early start's
    /// floor at 0.2 of the budget gives 0.283 / smooth 0.432 / d = 2 0.326 / d = 5 0.240, at
    /// 0.1 0.280 / 0.426 / 0.322 / 0.238, against 0.283 / 0.428 / 0.322 / 0.245 at 0.3 (kept).
    fn default() -> Self {
        LateSettings {
            start: 0.85,
            early: Some(EarlyStart {
                floor: 0.3,
                last: 5,
                tolerance: 0.2,
                wide_weight: None,
            }),
            steps: LateSteps::BesideLocal,
            restarts: false,
            candidates_per_dim: 20,
            uniform_per_dim: 20,
            starts: 2,
            max_evaluations: 25,
            min_distance: 1e-7,
        }
    }
}

impl LateSettings {
    /// Whether trial number `trial` of a run with `budget` evaluations is in the late phase
    /// by its fixed start.
    pub fn active(&self, trial: u64, budget: Option<usize>) -> bool {
        budget.is_some_and(|b| trial as f64 >= self.start * b as f64)
    }

    /// Whether trial number `trial` may start the phase early ([`EarlyStart`]) by its place in
    /// the budget (whether it does depends on the model: [`confident`]).
    pub fn early_possible(&self, trial: u64, budget: Option<usize>) -> bool {
        self.early
            .as_ref()
            .zip(budget)
            .is_some_and(|(e, b)| trial as f64 >= e.floor * b as f64)
    }
}

/// Whether the model predicted its most recent sites (see [`EarlyStart`]).
pub fn confident(early: &EarlyStart, model: &Surrogate) -> bool {
    if model.model.n < early.last + 2 {
        return false;
    }
    let r = model.model.last_loo_residuals(early.last);
    r.iter().all(|v| v.abs() <= early.tolerance)
}

/// A late-phase proposal: the point, the model's mean there and ln EI.
#[derive(Clone, Debug, PartialEq)]
pub struct LateProposal {
    pub x: Vec<f64>,
    pub predicted: f64,
    pub log_ei: f64,
}

/// The standard error floor: a tiny fraction of the model's own scale, so that ln EI stays
/// finite at (and next to) the known points, where the kriging MSE vanishes.
fn s_floor(model: &Surrogate) -> f64 {
    1e-10 * model.model.std_y.max(f64::MIN_POSITIVE)
}

/// ln EI at `x` (unit cube) for incumbent `fmin` (in the model's scale), its gradient into
/// `grad`. `ws` and `p` are buffers reused over an ascent.
pub fn log_ei_at(
    model: &Surrogate,
    x: &[f64],
    fmin: f64,
    ws: &mut GradientWorkspace,
    p: &mut PointPrediction,
    grad: &mut [f64],
) -> f64 {
    model.model.predict_with_gradients_in(x, ws, p);
    let raw = p.mse.max(0.0).sqrt();
    let floor = s_floor(model);
    // ds = dmse/(2s), in place of dmse; 0 at the floor, which does not depend on x.
    let s = if raw > floor {
        p.dmse.iter_mut().for_each(|v| *v /= 2.0 * raw);
        raw
    } else {
        p.dmse.iter_mut().for_each(|v| *v = 0.0);
        floor
    };
    log_ei_with_gradient(p.y, s, fmin, &p.dy, &p.dmse, grad)
}

/// The maximiser of ln EI over the unit cube (see the module documentation), or None when no
/// point with a finite value keeps `min_distance` from `avoid`. `candidates` are the strategy's
/// own, `center` the incumbent; `fmin` is the incumbent's value in the model's scale.
pub fn propose(
    s: &LateSettings,
    model: &Surrogate,
    fmin: f64,
    candidates: &[Vec<f64>],
    center: &[f64],
    avoid: &[Vec<f64>],
    rng: &mut ChaCha8Rng,
) -> Option<LateProposal> {
    let d = center.len();
    let mut pool: Vec<Vec<f64>> = candidates
        .iter()
        .take(s.candidates_per_dim * d)
        .cloned()
        .collect();
    for _ in 0..s.uniform_per_dim * d {
        pool.push((0..d).map(|_| rng.random::<f64>()).collect());
    }
    let flat: Vec<f64> = pool.iter().flatten().copied().collect();
    let mut y = vec![0.0; pool.len()];
    let mut mse = vec![0.0; pool.len()];
    model.model.predict_batch(
        &flat,
        &mut y,
        Some(&mut mse),
        &mut PredictWorkspace::default(),
    );
    let floor = s_floor(model);
    let dist = min_distances(&pool, avoid);
    let mut scored: Vec<(f64, usize)> = (0..pool.len())
        .filter(|&i| dist[i] >= s.min_distance)
        .map(|i| {
            let se = mse[i].max(0.0).sqrt().max(floor);
            (log_ei_with_gradient(y[i], se, fmin, &[], &[], &mut []), i)
        })
        .filter(|(v, _)| v.is_finite())
        .collect();
    scored.sort_by(|a, b| b.0.total_cmp(&a.0));
    let mut starts: Vec<Vec<f64>> = vec![center.to_vec()];
    starts.extend(scored.iter().take(s.starts).map(|&(_, i)| pool[i].clone()));
    let lower = vec![0.0; d];
    let upper = vec![1.0; d];
    let mut best: Option<LateProposal> = scored.first().map(|&(v, i)| LateProposal {
        x: pool[i].clone(),
        predicted: y[i],
        log_ei: v,
    });
    let (mut ws, mut prediction) = (GradientWorkspace::default(), PointPrediction::default());
    for x0 in starts {
        let mut objective = |x: &[f64], g: &mut [f64]| -> f64 {
            let v = log_ei_at(model, x, fmin, &mut ws, &mut prediction, g);
            g.iter_mut().for_each(|gi| *gi = -*gi);
            -v
        };
        let m = minimize_in_box(
            &x0,
            &lower,
            &upper,
            &mut objective,
            Stopping {
                max_evaluations: s.max_evaluations,
                gradient_tolerance: 1e-9,
                value_tolerance: 0.0,
            },
        );
        let v = -m.value;
        if v.is_finite()
            && best.as_ref().is_none_or(|b| v > b.log_ei)
            && min_distance(&m.x, avoid) >= s.min_distance
        {
            best = Some(LateProposal {
                predicted: model.model.predict(&m.x),
                x: m.x,
                log_ei: v,
            });
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::strategy::ei::Acquisition;
    use crate::strategy::surrogate::{SurrogateSettings, YTransform};
    use rand::SeedableRng;

    fn fit(xs: &[Vec<f64>], ys: &[f64]) -> Surrogate {
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            alternative_correlations: Vec::new(),
            ..SurrogateSettings::default()
        };
        settings.fit(xs, ys, 1).unwrap().unwrap()
    }

    /// EI by Jones et al.'s closed form (the EI strategy's code, not LogEI's) on every point
    /// of a grid; returns the grid's maximiser and EI there.
    fn grid_maximum(m: &Surrogate, fmin: f64, grid: &[Vec<f64>]) -> (Vec<f64>, f64) {
        let mut best = (grid[0].clone(), f64::NEG_INFINITY);
        for x in grid {
            let (y, mse) = m.model.predict_with_mse(x);
            let ei = -Acquisition::Ei.loss(y, mse, fmin);
            if ei > best.1 {
                best = (x.clone(), ei);
            }
        }
        best
    }

    /// On a 1-d quadratic the late-phase point is the maximiser of EI found on a grid of
    /// 1e-5 spacing, and its ln EI is the logarithm of EI there.
    #[test]
    fn the_late_point_is_the_ei_maximiser_in_1d() {
        let xs: Vec<Vec<f64>> = [0.05, 0.2, 0.45, 0.7, 0.9]
            .iter()
            .map(|&x| vec![x])
            .collect();
        let ys: Vec<f64> = xs.iter().map(|x| (x[0] - 0.6).powi(2) + 2.0).collect();
        let m = fit(&xs, &ys);
        let fmin = ys.iter().copied().fold(f64::INFINITY, f64::min);
        let grid: Vec<Vec<f64>> = (0..=100_000).map(|i| vec![i as f64 * 1e-5]).collect();
        let (truth, ei) = grid_maximum(&m, fmin, &grid);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let p = propose(
            &LateSettings::default(),
            &m,
            fmin,
            &[],
            &[0.7],
            &xs,
            &mut rng,
        )
        .unwrap();
        assert!((p.x[0] - truth[0]).abs() < 1e-4, "{:?} vs {truth:?}", p.x);
        assert!(
            (p.log_ei - ei.ln()).abs() < 1e-4,
            "{} vs {}",
            p.log_ei,
            ei.ln()
        );
        // The maximiser lies between the two best points, not on the incumbent.
        assert!(p.x[0] > 0.45 && p.x[0] < 0.7, "{:?}", p.x);
    }

    /// The same in 2-d on a rotated, ill-conditioned quadratic (a grid of 1/400 spacing,
    /// then a finer 1e-4 grid around the coarse maximiser).
    #[test]
    fn the_late_point_is_the_ei_maximiser_in_2d() {
        let f = |x: &[f64]| {
            let (u, v) = (x[0] + x[1] - 1.0, x[0] - x[1] + 0.2);
            u * u + 10.0 * v * v
        };
        let xs: Vec<Vec<f64>> = (0..12)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034 + 0.11) % 1.0, (t * 0.414_214 + 0.23) % 1.0]
            })
            .collect();
        let ys: Vec<f64> = xs.iter().map(|x| f(x)).collect();
        let m = fit(&xs, &ys);
        let fmin = ys.iter().copied().fold(f64::INFINITY, f64::min);
        let coarse: Vec<Vec<f64>> = (0..=400)
            .flat_map(|i| (0..=400).map(move |j| vec![i as f64 / 400.0, j as f64 / 400.0]))
            .collect();
        let (c, _) = grid_maximum(&m, fmin, &coarse);
        let fine: Vec<Vec<f64>> = (-50..=50)
            .flat_map(|i| {
                let c = c.clone();
                (-50..=50).map(move |j| {
                    vec![
                        (c[0] + i as f64 * 1e-4).clamp(0.0, 1.0),
                        (c[1] + j as f64 * 1e-4).clamp(0.0, 1.0),
                    ]
                })
            })
            .collect();
        let (truth, ei) = grid_maximum(&m, fmin, &fine);
        let best = xs[ys
            .iter()
            .enumerate()
            .min_by(|a, b| a.1.total_cmp(b.1))
            .unwrap()
            .0]
            .clone();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let p = propose(
            &LateSettings::default(),
            &m,
            fmin,
            &[],
            &best,
            &xs,
            &mut rng,
        )
        .unwrap();
        let dist = ((p.x[0] - truth[0]).powi(2) + (p.x[1] - truth[1]).powi(2)).sqrt();
        assert!(dist < 5e-4, "{:?} vs {truth:?}", p.x);
        assert!(p.log_ei >= ei.ln() - 1e-6, "{} vs {}", p.log_ei, ei.ln());
    }

    /// The model of a smooth function predicts its most recent sites; the model of a rugged
    /// one (a cosine of period 0.1 on a sphere: Rastrigin's shape, 30 points in 2-d sample it
    /// far below its ripples) does not.
    #[test]
    fn a_model_is_confident_on_a_smooth_function_only() {
        let xs: Vec<Vec<f64>> = (0..30)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034 + 0.11) % 1.0, (t * 0.414_214 + 0.23) % 1.0]
            })
            .collect();
        use std::f64::consts::PI;
        let smooth = |x: &[f64]| (x[0] - 0.3).powi(2) + 3.0 * (x[1] - 0.6).powi(2);
        let rugged = |x: &[f64]| {
            smooth(x) + 0.2 * (2.0 - (20.0 * PI * x[0]).cos() - (20.0 * PI * x[1]).cos())
        };
        let early = EarlyStart {
            floor: 0.3,
            last: 5,
            tolerance: 0.3,
            wide_weight: None,
        };
        let fit_on =
            |f: &dyn Fn(&[f64]) -> f64| fit(&xs, &xs.iter().map(|x| f(x)).collect::<Vec<_>>());
        let m = fit_on(&smooth);
        assert!(confident(&early, &m), "{:?}", m.model.last_loo_residuals(5));
        let m = fit_on(&rugged);
        assert!(
            !confident(&early, &m),
            "{:?}",
            m.model.last_loo_residuals(5)
        );
        // Too few sites to judge: never confident.
        let m = fit(
            &xs[..6],
            &xs[..6].iter().map(|x| smooth(x)).collect::<Vec<_>>(),
        );
        assert!(!confident(&early, &m));
    }

    #[test]
    fn the_early_start_is_possible_from_its_floor_only() {
        let s = LateSettings {
            early: Some(EarlyStart {
                floor: 0.3,
                last: 5,
                tolerance: 0.3,
                wide_weight: None,
            }),
            ..LateSettings::default()
        };
        assert!(!s.early_possible(17, Some(60)));
        assert!(s.early_possible(18, Some(60)));
        assert!(!s.early_possible(1000, None));
    }

    #[test]
    fn the_phase_starts_at_its_fraction_of_the_budget() {
        let s = LateSettings {
            start: 0.5,
            ..LateSettings::default()
        };
        assert!(!s.active(29, Some(60)));
        assert!(s.active(30, Some(60)));
        assert!(!s.active(1000, None));
    }
}
