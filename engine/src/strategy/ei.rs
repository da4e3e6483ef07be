//! Expected improvement (Jones, Schonlau & Welch 1998, "Efficient global optimization of
//! expensive black-box functions") and the lower confidence bound, on the kriging MSE.
//!
//! The acquisition is maximised over a candidate set (half Gaussian perturbations of the best
//! point with σ = 0.1 of the range, half uniform), which is robust and cheap at the batch sizes
//! the engine uses; the best candidate is then polished by a few projected gradient steps on
//! the acquisition, using the predictor's analytic gradients.

use super::distance::min_distance;
use super::surrogate::{Surrogate, SurrogateSettings};
use super::{feasibility, ProposalContext};
use crate::kriging::PredictWorkspace;
use crate::sampling::standard_normal as normal;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Acquisition {
    /// Expected improvement over the best observed (transformed) value.
    Ei,
    /// Lower confidence bound `ŷ − κ·s` (minimised).
    Lcb { kappa: f64 },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EiSettings {
    pub acquisition: Acquisition,
    /// Candidates per input (half perturbed, half uniform).
    pub candidates_per_dim: usize,
    pub min_distance: f64,
    /// Projected gradient steps polishing the best candidate (0 disables).
    pub refine_steps: usize,
    pub surrogate: SurrogateSettings,
}

impl Default for EiSettings {
    fn default() -> Self {
        EiSettings {
            acquisition: Acquisition::Ei,
            candidates_per_dim: 1000,
            min_distance: 1e-3,
            refine_steps: 10,
            surrogate: SurrogateSettings::default(),
        }
    }
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct ExpectedImprovement {
    pub settings: EiSettings,
    dim: usize,
}

/// Standard normal density and distribution function. Φ uses the complementary error function
/// of Numerical Recipes (Press et al., §6.2, Chebyshev fit; relative error < 1.2e-7), ample for
/// ranking candidates.
fn phi(z: f64) -> f64 {
    (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt()
}

/// The standard normal distribution function (for the probability of feasibility).
pub fn normal_cdf(z: f64) -> f64 {
    big_phi(z)
}

fn big_phi(z: f64) -> f64 {
    0.5 * erfc(-z / std::f64::consts::SQRT_2)
}

fn erfc(x: f64) -> f64 {
    let z = x.abs();
    let t = 1.0 / (1.0 + 0.5 * z);
    let poly = -z * z - 1.265_512_23
        + t * (1.000_023_68
            + t * (0.374_091_96
                + t * (0.096_784_18
                    + t * (-0.186_288_06
                        + t * (0.278_868_07
                            + t * (-1.135_203_98
                                + t * (1.488_515_87 + t * (-0.822_152_23 + t * 0.170_872_77))))))));
    let r = t * poly.exp();
    if x >= 0.0 {
        r
    } else {
        2.0 - r
    }
}

impl Acquisition {
    /// The value to *minimise* at a site with prediction `y`, MSE `mse`, best value `fmin`.
    pub(crate) fn loss(&self, y: f64, mse: f64, fmin: f64) -> f64 {
        let s = mse.max(0.0).sqrt();
        match self {
            Acquisition::Ei => {
                if s < 1e-12 {
                    -(fmin - y).max(0.0)
                } else {
                    let z = (fmin - y) / s;
                    -((fmin - y) * big_phi(z) + s * phi(z))
                }
            }
            Acquisition::Lcb { kappa } => y - kappa * s,
        }
    }
}

impl ExpectedImprovement {
    pub fn new(settings: EiSettings, dim: usize) -> Self {
        ExpectedImprovement { settings, dim }
    }

    pub fn propose(
        &mut self,
        ctx: &ProposalContext<'_>,
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<(Vec<f64>, serde_json::Value)> {
        let d = self.dim;
        let mut xs = Vec::new();
        let mut ys = Vec::new();
        let mut vars = Vec::new();
        for e in ctx.evaluated {
            if let Some(y) = e.y {
                xs.push(e.x.clone());
                ys.push(y);
                vars.push(e.y_var.unwrap_or(0.0));
            }
        }
        let mut avoid: Vec<Vec<f64>> = ctx.evaluated.iter().map(|e| e.x.clone()).collect();
        avoid.extend(ctx.pending.iter().cloned());
        let best_x = xs
            .iter()
            .zip(&ys)
            .min_by(|a, b| a.1.total_cmp(b.1))
            .map(|(x, _)| x.clone())
            .unwrap_or_else(|| vec![0.5; d]);
        let transformed = self.settings.surrogate.y_transform.apply(&ys);
        let mut fmin = transformed.iter().copied().fold(f64::INFINITY, f64::min);
        let seed = rng.random::<u64>();
        let mut model = self
            .settings
            .surrogate
            .fit_with_noise(&xs, &ys, Some(&vars), seed)
            .ok()
            .flatten();
        // Constraints: one model each; the incumbent is the best feasible value (Schonlau et
        // al. 1998), the center of the local candidates the best point by Deb's rules.
        let mut best_x = best_x;
        let mut constraint_models = feasibility::ConstraintModels::fit(
            &self.settings.surrogate,
            ctx.constraints,
            ctx.evaluated,
            seed,
            &mut Vec::new(),
        );
        if !ctx.constraints.is_empty() {
            let ok: Vec<bool> = ctx
                .evaluated
                .iter()
                .filter(|e| e.y.is_some())
                .map(|e| feasibility::feasible(ctx.constraints, e))
                .collect();
            fmin = transformed
                .iter()
                .zip(&ok)
                .filter(|(_, ok)| **ok)
                .map(|(v, _)| *v)
                .fold(f64::INFINITY, f64::min);
            if let Some(e) = feasibility::deb_best(ctx.constraints, ctx.evaluated) {
                best_x = e.x.clone();
            }
        }
        if let Some(base) = &model {
            if !ctx.pending.is_empty() {
                for p in ctx.pending {
                    xs.push(p.clone());
                    ys.push(base.model.predict(p));
                }
                model = self
                    .settings
                    .surrogate
                    .refit_with(base, &xs, &ys)
                    .ok()
                    .or(model);
            }
        }
        let mut ws = PredictWorkspace::default();
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let cands = ctx.snap_all(self.candidates(&best_x, rng));
            let (x, loss, predicted) = match (&model, constraint_models.as_mut()) {
                (Some(m), Some(c)) => {
                    let (x, loss, predicted) =
                        self.pick_constrained(&cands, m, c, &avoid, fmin, rng, &mut ws);
                    (ctx.snap(x), loss, predicted)
                }
                (Some(m), None) => {
                    let (x, loss, predicted) = self.pick(&cands, m, &avoid, fmin, &mut ws);
                    (ctx.snap(x), loss, predicted)
                }
                (None, _) => {
                    let x: Vec<f64> = (0..d).map(|_| rng.random::<f64>()).collect();
                    (x, f64::NAN, f64::NAN)
                }
            };
            let diag = serde_json::json!({
                "correlation": model.as_ref().map(|m| m.model.correlation),
                "theta": model.as_ref().map(|m| m.theta.clone()),
                "psi": model.as_ref().map(|m| m.psi),
                "acquisition": loss,
                "predicted": predicted,
            });
            avoid.push(x.clone());
            if let Some(m) = &model {
                xs.push(x.clone());
                ys.push(predicted);
                model = self
                    .settings
                    .surrogate
                    .refit_with(m, &xs, &ys)
                    .ok()
                    .or(model);
            }
            out.push((x, diag));
        }
        out
    }

    fn candidates(&self, best: &[f64], rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
        let total = self.settings.candidates_per_dim * self.dim;
        (0..total)
            .map(|i| {
                if i % 2 == 0 {
                    best.iter()
                        .map(|b| (b + 0.1 * normal(rng)).clamp(0.0, 1.0))
                        .collect()
                } else {
                    (0..self.dim).map(|_| rng.random::<f64>()).collect()
                }
            })
            .collect()
    }

    /// The candidate maximising EI × PoF (LCB: the optimistic improvement `fmin − lcb`,
    /// floored at 0, × PoF), where PoF is the probability of feasibility. Before any feasible
    /// trial (`fmin` infinite), or when no candidate promises an improvement, the candidate
    /// most likely feasible. Instead of the gradient polish (which would need the
    /// constraints' gradients too) the choice is refined by two rounds of local candidates
    /// (Gaussian steps of 0.02 and 0.004 of the range around the best so far).
    #[allow(clippy::too_many_arguments)]
    fn pick_constrained(
        &self,
        cands: &[Vec<f64>],
        m: &Surrogate,
        c: &mut feasibility::ConstraintModels<'_>,
        avoid: &[Vec<f64>],
        fmin: f64,
        rng: &mut ChaCha8Rng,
        ws: &mut PredictWorkspace,
    ) -> (Vec<f64>, f64, f64) {
        let (mut x, mut loss, mut y) = self.score_constrained(cands, m, c, avoid, fmin, ws);
        for sigma in [0.02, 0.004] {
            let local: Vec<Vec<f64>> = (0..100 * self.dim)
                .map(|_| {
                    x.iter()
                        .map(|v| (v + sigma * normal(rng)).clamp(0.0, 1.0))
                        .collect()
                })
                .collect();
            let (lx, ll, ly) = self.score_constrained(&local, m, c, avoid, fmin, ws);
            if ll < loss {
                (x, loss, y) = (lx, ll, ly);
            }
        }
        (x, loss, y)
    }

    /// The best of `cands` by EI × PoF (see [`Self::pick_constrained`]).
    fn score_constrained(
        &self,
        cands: &[Vec<f64>],
        m: &Surrogate,
        c: &mut feasibility::ConstraintModels<'_>,
        avoid: &[Vec<f64>],
        fmin: f64,
        ws: &mut PredictWorkspace,
    ) -> (Vec<f64>, f64, f64) {
        let feas = c.predict(cands);
        let flat: Vec<f64> = cands.iter().flatten().copied().collect();
        let mut y = vec![0.0; cands.len()];
        let mut mse = vec![0.0; cands.len()];
        m.model.predict_batch(&flat, &mut y, Some(&mut mse), ws);
        let acq = &self.settings.acquisition;
        let mut best: Option<(usize, f64)> = None;
        let mut likeliest: Option<(usize, f64)> = None;
        for i in 0..cands.len() {
            if min_distance(&cands[i], avoid) < self.settings.min_distance {
                continue;
            }
            let pof = feas[i].probability;
            if likeliest.is_none_or(|(_, p)| pof > p) {
                likeliest = Some((i, pof));
            }
            if !fmin.is_finite() {
                continue;
            }
            let gain = match acq {
                Acquisition::Ei => -acq.loss(y[i], mse[i], fmin),
                Acquisition::Lcb { .. } => (fmin - acq.loss(y[i], mse[i], fmin)).max(0.0),
            };
            let l = -gain * pof;
            if l < 0.0 && best.is_none_or(|(_, bl)| l < bl) {
                best = Some((i, l));
            }
        }
        let (i, loss) = best
            .or(likeliest.map(|(i, p)| (i, -p)))
            .unwrap_or((0, f64::INFINITY));
        (cands[i].clone(), loss, y[i])
    }

    fn pick(
        &self,
        cands: &[Vec<f64>],
        m: &Surrogate,
        avoid: &[Vec<f64>],
        fmin: f64,
        ws: &mut PredictWorkspace,
    ) -> (Vec<f64>, f64, f64) {
        let flat: Vec<f64> = cands.iter().flatten().copied().collect();
        let mut y = vec![0.0; cands.len()];
        let mut mse = vec![0.0; cands.len()];
        m.model.predict_batch(&flat, &mut y, Some(&mut mse), ws);
        let acq = &self.settings.acquisition;
        let mut best = None;
        for i in 0..cands.len() {
            if min_distance(&cands[i], avoid) < self.settings.min_distance {
                continue;
            }
            let l = acq.loss(y[i], mse[i], fmin);
            if best.is_none_or(|(_, bl)| l < bl) {
                best = Some((i, l));
            }
        }
        let (i, loss) = best.unwrap_or((0, f64::INFINITY));
        // Polish with projected gradient steps (step halves when it fails to improve).
        let (x, loss) = super::polish::projected_descent(
            cands[i].clone(),
            loss,
            0.02,
            self.settings.refine_steps,
            avoid,
            self.settings.min_distance,
            |x| acquisition_gradient(acq, m, x, fmin),
            |x| {
                let (ty, tm) = m.model.predict_with_mse(x);
                acq.loss(ty, tm, fmin)
            },
        );
        let predicted = m.model.predict(&x);
        (x, loss, predicted)
    }
}

/// Gradient of the acquisition loss with respect to x, from the predictor's gradients.
fn acquisition_gradient(acq: &Acquisition, m: &Surrogate, x: &[f64], fmin: f64) -> Vec<f64> {
    let p = m.model.predict_with_gradients(x);
    let s = p.mse.max(1e-300).sqrt();
    // ds/dx = dmse / (2 s)
    let ds: Vec<f64> = p.dmse.iter().map(|v| v / (2.0 * s)).collect();
    match acq {
        Acquisition::Ei => {
            let z = (fmin - p.y) / s;
            // d EI = −Φ(z)·dy + φ(z)·ds; the loss is −EI.
            p.dy.iter()
                .zip(&ds)
                .map(|(dy, dsv)| big_phi(z) * dy - phi(z) * dsv)
                .collect()
        }
        Acquisition::Lcb { kappa } => {
            p.dy.iter()
                .zip(&ds)
                .map(|(dy, dsv)| dy - kappa * dsv)
                .collect()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_cdf_known_values() {
        assert!((big_phi(0.0) - 0.5).abs() < 1e-7);
        assert!((big_phi(1.0) - 0.841_344_746).abs() < 2e-7);
        assert!((big_phi(-1.959_963_985) - 0.025).abs() < 1e-7);
        assert!((big_phi(3.0) - 0.998_650_102).abs() < 2e-7);
    }

    #[test]
    fn ei_is_positive_and_grows_with_uncertainty() {
        let a = Acquisition::Ei;
        // loss = −EI
        let l1 = a.loss(1.0, 0.01, 0.9);
        let l2 = a.loss(1.0, 1.0, 0.9);
        assert!(l1 < 0.0 || l1 == -0.0);
        assert!(l2 < l1, "more uncertainty, more improvement expected");
        // With no uncertainty EI is the plain improvement.
        assert_eq!(a.loss(0.5, 0.0, 0.9), -0.4);
        // EI by its integral: E[max(fmin − Y, 0)], Y ~ N(1, 0.5²), fmin = 0.9.
        let (mu, s, f) = (1.0, 0.5, 0.9);
        let mut integral = 0.0;
        let h = 1e-4;
        let mut t = mu - 10.0 * s;
        while t < f {
            integral += (f - t) * phi((t - mu) / s) / s * h;
            t += h;
        }
        assert!((-a.loss(mu, s * s, f) - integral).abs() < 1e-5);
    }
}
