//! `best_predicted`: the evaluated point with the lowest kriging mean, beside the best observed
//! value (issue 16). With a noisy objective the lowest observed value is partly the luckiest
//! draw; a model that smooths the noise ranks the evaluated points by their estimated true
//! value instead.
//!
//! The model is fitted once, at the end, to every successful trial (unit cube, the engine's
//! minimised sign), with a noise model: when the trials are means of replicates, each site's
//! noise variance is its replicates' variance over their count (nugget mode `replicates`, a
//! fitted nugget as the floor); otherwise a fitted nugget. A deterministic objective gets a
//! nugget near zero, and `best_predicted` is then the best observed point.

use crate::journal::ResultRecord;
use crate::kriging::Nugget;
use crate::optimizer::{Optimizer, Status};
use crate::params::Params;
use crate::strategy::surrogate::{SurrogateSettings, YTransform};
use serde::{Deserialize, Serialize};

/// The recommendation by the model.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BestPredicted {
    pub trial: u64,
    pub x: Vec<f64>,
    pub params: Params,
    /// The trial's observed objective (the mean of its replicates).
    pub y_observed: f64,
    /// The kriging mean there, in the objective's units.
    pub y_predicted: f64,
}

/// The fewest successful trials a recommendation is fitted to.
const MIN_TRIALS: usize = 4;

/// The evaluated point with the lowest kriging mean (in the run's direction); `None` with
/// fewer than [`MIN_TRIALS`] successful trials or when no model can be fitted.
pub fn best_predicted(
    opt: &Optimizer,
    records: &[ResultRecord],
    repeats: usize,
) -> Option<BestPredicted> {
    let sign = opt.config().direction.sign();
    let ok: Vec<(u64, &[f64], &[f64], f64)> = opt
        .trials()
        .iter()
        .filter_map(|t| match t.status {
            Status::Ok { y } => Some((t.id, t.u.as_slice(), t.x.as_slice(), y)),
            _ => None,
        })
        .collect();
    if ok.len() < MIN_TRIALS {
        return None;
    }
    let xs: Vec<Vec<f64>> = ok.iter().map(|t| t.1.to_vec()).collect();
    let ys: Vec<f64> = ok.iter().map(|t| sign * t.3).collect();
    // Replicate spread per trial, when every trial has one: var of the mean = s² / R.
    let y_var: Option<Vec<f64>> = (repeats > 1)
        .then(|| {
            ok.iter()
                .map(|t| {
                    records
                        .iter()
                        .rev()
                        .find(|r| r.trial == t.0)
                        .and_then(|r| r.y_std)
                        .map(|s| s * s / repeats as f64)
                })
                .collect::<Option<Vec<f64>>>()
        })
        .flatten();
    // Median capping (the strategies' default): values above the median are capped, so a
    // diverged simulation (the microgrid's penalty of 1e3 beside J ~ 1e-3) does not bend
    // the model; below the median, where the recommendation lies, the mean is in the
    // objective's own units.
    let settings = SurrogateSettings {
        y_transform: YTransform::MedianCap,
        // Fitted with theta, scanned first (the noise may be anywhere in the range); with
        // per-site variances it is their floor.
        nugget: Nugget::Fitted {
            initial: 1e-6,
            lower: 1e-10,
            upper: 1.0,
            scan: true,
        },
        ..SurrogateSettings::default()
    };
    let fitted = settings
        .fit_with_memory_and_noise(&xs, &ys, y_var.as_deref(), opt.config().seed, &mut None)
        .ok()
        .flatten()?;
    let means = fitted.mean_at(&xs);
    let (k, m) = means
        .iter()
        .enumerate()
        .filter(|(_, m)| m.is_finite())
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let (trial, _, x, y) = ok[k];
    let names: Vec<&str> = opt.space().dims().iter().map(|d| d.name.as_str()).collect();
    Some(BestPredicted {
        trial,
        x: x.to_vec(),
        params: Params::zip(&names, x),
        y_observed: y,
        y_predicted: sign * m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::design::Design;
    use crate::optimizer::{OptimizerConfig, Outcome, StrategyConfig};
    use crate::space::Space;
    use rand::{Rng, SeedableRng};

    fn optimizer() -> Optimizer {
        let space = Space::from_bounds(&[(0.0, 1.0)]).unwrap();
        let config = OptimizerConfig {
            initial: 0,
            budget: None,
            design: Design::Slhd,
            design_best_of: 1,
            strategy: StrategyConfig::Random,
            seed: 1,
            direction: Default::default(),
            roles: Default::default(),
            reference: None,
        };
        Optimizer::new(space, config).unwrap()
    }

    /// f(x) = (x − 0.5)² seen through noise of sd 0.05 on a grid of 41 points, one of them, far
    /// from the optimum, a lucky draw 0.5 below its truth: the lowest observation is that
    /// draw, and the model, smoothing the noise, recommends a point near 0.5 instead.
    #[test]
    fn the_model_sees_through_a_lucky_draw() {
        let mut opt = optimizer();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for i in 0..=40 {
            let x = i as f64 / 40.0;
            let noise: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
            let mut y = (x - 0.5).powi(2) + 0.05 * noise;
            if i == 4 {
                y = (x - 0.5).powi(2) - 0.5;
            }
            opt.tell_new(&[x], Outcome::Value(y)).unwrap();
        }
        let observed = opt.best().unwrap();
        assert_eq!(
            observed.x,
            vec![0.1],
            "the lucky draw is the best observation"
        );
        let p = best_predicted(&opt, &[], 1).expect("a recommendation");
        assert!((p.x[0] - 0.5).abs() <= 0.15, "recommended x = {}", p.x[0]);
        // Its predicted value is near the truth there, not at the draw.
        assert!(
            (p.y_predicted - (p.x[0] - 0.5).powi(2)).abs() < 0.05,
            "{p:?}"
        );
    }

    /// Without noise the model interpolates, and the recommendation is the best observation.
    #[test]
    fn a_deterministic_objective_recommends_its_best_point() {
        let mut opt = optimizer();
        for i in 0..=20 {
            let x = i as f64 / 20.0;
            opt.tell_new(&[x], Outcome::Value((x - 0.3).powi(2)))
                .unwrap();
        }
        let p = best_predicted(&opt, &[], 1).unwrap();
        assert_eq!(p.x, vec![0.3]);
        // Up to the small nugget the search keeps: within 0.1 % of the values' span (0.49).
        assert!((p.y_predicted - p.y_observed).abs() < 1e-3 * 0.49, "{p:?}");
        assert!(best_predicted(&optimizer(), &[], 1).is_none());
    }
}
