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

use crate::kriging::Nugget;
use crate::optimizer::{Optimizer, Status, Trial};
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

/// The feasible evaluated point with the lowest kriging mean (in the run's direction); `None`
/// with fewer than [`MIN_TRIALS`] successful trials, when no model can be fitted, when no
/// trial is feasible, or with several objectives (a front has no single recommendation).
pub fn best_predicted(opt: &Optimizer) -> Option<BestPredicted> {
    if opt.multi_objective().is_some() {
        return None;
    }
    let sign = opt.config().direction.sign();
    let ok: Vec<(&Trial, f64)> = opt
        .trials()
        .iter()
        .filter_map(|t| match t.status {
            Status::Ok { y } => Some((t, y)),
            _ => None,
        })
        .collect();
    if ok.len() < MIN_TRIALS {
        return None;
    }
    let xs: Vec<Vec<f64>> = ok.iter().map(|(t, _)| t.u.clone()).collect();
    let ys: Vec<f64> = ok.iter().map(|(_, y)| sign * y).collect();
    // Each trial's measured noise (replicates: s²/k); a trial without one is taken as exact,
    // with the fitted nugget as the floor.
    let y_var: Option<Vec<f64>> = ok
        .iter()
        .any(|(t, _)| t.y_var.is_some())
        .then(|| ok.iter().map(|(t, _)| t.y_var.unwrap_or(0.0)).collect());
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
        replicate_noise: true,
        ..SurrogateSettings::default()
    };
    let fitted = settings
        .fit_with_memory_and_noise(&xs, &ys, y_var.as_deref(), opt.config().seed, &mut None)
        .ok()
        .flatten()?;
    let means = fitted.mean_at(&xs);
    // Only trials whose value the capping kept: a capped value is the median, not the trial's
    // own, so the mean there says nothing about the trial (measured on the microgrid: a trial
    // whose replicates were half unstable, observed J 0.80, capped, with a huge replicate
    // variance the model discounted, was predicted at 0.0008 from its neighbours and
    // recommended; its 100 fresh evaluations averaged 0.65).
    let capped = YTransform::MedianCap.apply(&ys);
    let (k, m) = means
        .iter()
        .enumerate()
        // The model is fitted to every success (an infeasible point still says where the
        // objective is low); only a feasible one may be recommended, as `best` is.
        .filter(|&(i, m)| m.is_finite() && capped[i] == ys[i] && opt.is_feasible(ok[i].0.id))
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let (t, y) = ok[k];
    let names: Vec<&str> = opt.space().dims().iter().map(|d| d.name.as_str()).collect();
    Some(BestPredicted {
        trial: t.id,
        x: t.x.clone(),
        params: Params::zip(&names, &t.x),
        y_observed: y,
        y_predicted: sign * m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::optimizer::{OptimizerConfig, Outcome, StrategyConfig};
    use crate::space::Space;
    use rand::{Rng, SeedableRng};

    fn optimizer() -> Optimizer {
        let space = Space::from_bounds(&[(0.0, 1.0)]).unwrap();
        let config = OptimizerConfig::new(StrategyConfig::Random, 0, None, 1);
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
        let p = best_predicted(&opt).expect("a recommendation");
        assert!((p.x[0] - 0.5).abs() <= 0.15, "recommended x = {}", p.x[0]);
        // Its predicted value is near the truth there, not at the draw.
        assert!(
            (p.y_predicted - (p.x[0] - 0.5).powi(2)).abs() < 0.05,
            "{p:?}"
        );
    }

    /// A trial above the median (capped) is never recommended, however low the model's mean
    /// there: its observation is the cap, not its own. Here one trial near the optimum is
    /// told a terrible value with a huge variance (half its replicates diverged): the model
    /// discounts it and predicts it from its neighbours, lower than any other point, but the
    /// recommendation is a trial whose own value the model saw.
    #[test]
    fn a_capped_trial_is_not_recommended() {
        let mut opt = optimizer();
        for i in 0..=20 {
            let x = i as f64 / 20.0;
            let (y, var) = if i == 10 {
                (1e3, 1e6)
            } else {
                ((x - 0.52).powi(2), 1e-4)
            };
            opt.tell_new_with_variance(&[x], Outcome::Value(y), Some(var))
                .unwrap();
        }
        let p = best_predicted(&opt).unwrap();
        assert_ne!(p.x, vec![0.5], "{p:?}");
        assert!(p.y_observed < 1.0, "{p:?}");
    }

    /// With a constraint the recommendation is feasible: f(x) = (x − 0.5)² with g = 0.4 − x
    /// (feasible for x ≥ 0.4) and a little noise; the lowest means lie on both sides of 0.5
    /// but every trial below 0.4 is excluded, however low its mean.
    #[test]
    fn the_recommendation_is_feasible() {
        use krigopt_evaluators::roles::{ConstraintSpec, OutputRoles};
        let outputs: Vec<String> = ["f", "g"].map(String::from).to_vec();
        let c = ConstraintSpec {
            output: "g".into(),
            lower: None,
            upper: Some(0.0),
        };
        let space = Space::from_bounds(&[(0.0, 1.0)]).unwrap();
        let config = OptimizerConfig {
            roles: OutputRoles::resolve(&outputs, &[], &[c], "test").unwrap(),
            ..optimizer().config().clone()
        };
        let mut opt = Optimizer::new(space, config).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        for i in 0..=40 {
            let x = i as f64 / 40.0;
            let noise: f64 = (0..12).map(|_| rng.random::<f64>()).sum::<f64>() - 6.0;
            // Lowest (and lucky) where infeasible.
            let y = if x < 0.4 {
                -1.0 + 0.01 * noise
            } else {
                (x - 0.5).powi(2) + 0.01 * noise
            };
            opt.tell_new_with_variance(&[x], Outcome::Outputs(vec![y, 0.4 - x]), Some(1e-4))
                .unwrap();
        }
        let p = best_predicted(&opt).expect("a recommendation");
        assert!(p.x[0] >= 0.4, "infeasible recommendation {p:?}");
        assert!((p.x[0] - 0.5).abs() <= 0.1, "{p:?}");
        // No feasible trial at all: no recommendation.
        let mut none = Optimizer::new(
            Space::from_bounds(&[(0.0, 1.0)]).unwrap(),
            opt.config().clone(),
        )
        .unwrap();
        for i in 0..10 {
            let x = i as f64 / 40.0;
            none.tell_new(&[x], Outcome::Outputs(vec![x, 0.4 - x]))
                .unwrap();
        }
        assert!(best_predicted(&none).is_none());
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
        let p = best_predicted(&opt).unwrap();
        assert_eq!(p.x, vec![0.3]);
        // Up to the small nugget the search keeps: within 0.1 % of the values' span (0.49).
        assert!((p.y_predicted - p.y_observed).abs() < 1e-3 * 0.49, "{p:?}");
        assert!(best_predicted(&optimizer()).is_none());
    }
}
