//! Fitting a kriging model: the theta search over the [`Likelihood`] objective — DACE's boxmin
//! from one or more starts, or the gradient search of [`super::gradient_search`], each on one
//! or two threads — then the GLS solution at the best theta as a [`KrigingModel`].

use super::boxmin::{boxmin, Objective, Step};
use super::concurrent::with_paired_psi;
use super::correlation::Correlation;
use super::data::TrainingSet;
use super::gradient_search::{self, GradientSearch};
use super::likelihood::Likelihood;
use super::model::KrigingModel;
use super::spec::{KrigingSpec, Nugget, EXPG_MAX_POWER};
use super::KrigingError;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// How theta is chosen: fixed, searched by DACE's boxmin, or by the gradient search.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ThetaChoice {
    Fixed(Vec<f64>),
    /// DACE's boxmin (bit-exact with DACE for `extra_starts = 0`).
    Search(ThetaSearch),
    /// Multi-start projected BFGS on ln ψ in log θ with the analytic gradient.
    Gradient(GradientSearch),
}

/// Which theta search to use: the typed choice behind `krigopt fit --optimizer` and the
/// strategies' `[kriging] optimizer` (docs/cli.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Optimizer {
    /// DACE's pattern search from theta0 (the paper preset's, and DACE's reference tests').
    Boxmin,
    /// The gradient search ([`GradientSearch`]).
    Bfgs,
}

impl Optimizer {
    pub fn name(self) -> &'static str {
        match self {
            Optimizer::Boxmin => "boxmin",
            Optimizer::Bfgs => "bfgs",
        }
    }
}

impl std::fmt::Display for Optimizer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Optimizer {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "boxmin" => Ok(Optimizer::Boxmin),
            "bfgs" => Ok(Optimizer::Bfgs),
            _ => Err(format!("unknown optimizer '{s}', expected boxmin or bfgs")),
        }
    }
}

/// The settings of the likelihood maximisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThetaSearch {
    pub theta0: Vec<f64>,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Extra boxmin runs from log-uniform random starts (0 = DACE exactly). The best ψ wins.
    pub extra_starts: usize,
    /// Seed of the random starts (deterministic).
    pub seed: u64,
}

impl ThetaSearch {
    /// DACE's usual setting: θ0 = 1 in [1e-3, 1e2] for every parameter, no extra starts.
    pub fn dace_default(n_params: usize) -> Self {
        ThetaSearch {
            theta0: vec![1.0; n_params],
            lower: vec![1e-3; n_params],
            upper: vec![1e2; n_params],
            extra_starts: 0,
            seed: 0,
        }
    }
}

/// What the fit found, beside the model: the objective and the search history.
#[derive(Clone, Debug)]
pub struct FitReport {
    pub theta: Vec<f64>,
    pub nugget: f64,
    pub psi: f64,
    /// Number of objective evaluations (for the gradient search, each ψ with or without its
    /// gradient counts once).
    pub evaluations: usize,
    /// The boxmin history of the start that won (DACE's `perf`); empty for the gradient search.
    pub history: Vec<Step>,
}

/// A fitted nugget needs `0 < lower ≤ upper` and `initial > 0`.
fn check_nugget_bounds(initial: f64, lower: f64, upper: f64) -> Result<(), KrigingError> {
    if !(lower > 0.0 && lower <= upper && initial > 0.0) {
        return Err(KrigingError::Input(format!(
            "fitted nugget needs 0 < lower ≤ upper and initial > 0, found \
             initial {initial}, lower {lower}, upper {upper}"
        )));
    }
    Ok(())
}

/// Validates theta (or search bounds) for `n_params` parameters.
fn check_positive(name: &str, values: &[f64], n_params: usize) -> Result<(), KrigingError> {
    if values.len() != n_params {
        return Err(KrigingError::ThetaLength {
            name: name.to_string(),
            found: values.len(),
            expected: n_params,
        });
    }
    if let Some((k, v)) = values
        .iter()
        .enumerate()
        .find(|(_, v)| !(v.is_finite() && **v > 0.0))
    {
        return Err(KrigingError::Input(format!(
            "{name}[{k}] = {v}: every value must be finite and > 0"
        )));
    }
    Ok(())
}

/// How much of the machine one fit may use.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FitOptions {
    /// Threads for the theta search: 1 is sequential; 2 or more evaluates boxmin's paired
    /// points on two threads ([`super::concurrent`]), and the gradient search's screening
    /// (from 100 sites) and its local searches ([`super::gradient_search`]), with the same
    /// result. The optimizer's strategies use 1 (their workers already use the cores);
    /// `krigopt fit` uses 2 where there are two cores.
    pub threads: usize,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions { threads: 1 }
    }
}

/// Fits the model to `data`: GLS at a fixed theta, or boxmin (plus optional random starts)
/// on ψ. Sequential; see [`fit_with`].
pub fn fit(
    data: &TrainingSet,
    spec: &KrigingSpec,
    theta: &ThetaChoice,
) -> Result<(KrigingModel, FitReport), KrigingError> {
    fit_with(data, spec, theta, FitOptions::default())
}

/// [`fit`] with [`FitOptions`]. The model and report do not depend on the options.
pub fn fit_with(
    data: &TrainingSet,
    spec: &KrigingSpec,
    theta: &ThetaChoice,
    options: FitOptions,
) -> Result<(KrigingModel, FitReport), KrigingError> {
    let mut lik = Likelihood::new(data, spec)?;
    let n_theta = spec.correlation.n_params(data.dim);
    let (params, history) = match theta {
        ThetaChoice::Fixed(t) => {
            let t = spec.correlation.expand_theta(t, data.dim);
            check_positive("theta", &t, n_theta)?;
            if spec.correlation == Correlation::ExpG && t[n_theta - 1] > EXPG_MAX_POWER {
                return Err(KrigingError::Input(format!(
                    "the expg exponent (the last theta value) is {}; it must be in (0, 2], \
                     where the correlation is positive definite",
                    t[n_theta - 1]
                )));
            }
            let mut params = t;
            if let Nugget::Fitted { initial, .. } = spec.nugget {
                params.push(initial);
            }
            (params, Vec::new())
        }
        ThetaChoice::Gradient(search) => {
            let expand = |v: &[f64]| spec.correlation.expand_theta(v, data.dim);
            let (mut lo, mut up) = (expand(&search.lower), expand(&search.upper));
            check_positive("lower", &lo, n_theta)?;
            check_positive("upper", &up, n_theta)?;
            // The start of the isotropic points' other parameters: theta 1 (its value is
            // replaced), the expg exponent at 1.5 (inside (0, 2]), the nugget's start.
            let mut start = vec![1.0; n_theta];
            if spec.correlation == Correlation::ExpG {
                let k = n_theta - 1;
                if lo[k] > EXPG_MAX_POWER {
                    return Err(KrigingError::Input(format!(
                        "the lower bound of the expg exponent (the last value) is {}; the \
                         exponent must be in (0, 2]",
                        lo[k]
                    )));
                }
                up[k] = up[k].min(EXPG_MAX_POWER);
                start[k] = 1.5f64.clamp(lo[k], up[k]);
            }
            if let Some(k) = (0..n_theta).find(|&k| lo[k] > up[k]) {
                return Err(KrigingError::Input(format!(
                    "lower[{k}] = {} is greater than upper[{k}] = {}",
                    lo[k], up[k]
                )));
            }
            if let Nugget::Fitted {
                initial,
                lower,
                upper,
                ..
            } = spec.nugget
            {
                check_nugget_bounds(initial, lower, upper)?;
                lo.push(lower);
                up.push(upper);
                start.push(initial);
            }
            for w in &search.warm_starts {
                check_positive(
                    "warm start",
                    &w[..w.len().min(n_theta)],
                    w.len().min(n_theta),
                )?;
            }
            let result = gradient_search::search(
                &mut lik,
                data,
                spec,
                &lo,
                &up,
                &start,
                n_theta,
                search,
                options.threads,
            )?;
            // The helper's evaluations are not counted by `lik`: count the search's own.
            lik.evaluations = result.evaluations;
            (result.params, Vec::new())
        }
        ThetaChoice::Search(search) => {
            let expand = |v: &[f64]| spec.correlation.expand_theta(v, data.dim);
            let (mut t0, mut lo, mut up) = (
                expand(&search.theta0),
                expand(&search.lower),
                expand(&search.upper),
            );
            check_positive("theta0", &t0, n_theta)?;
            check_positive("lower", &lo, n_theta)?;
            check_positive("upper", &up, n_theta)?;
            if spec.correlation == Correlation::ExpG {
                // The exponent's domain is (0, 2]: beyond it the correlation is not positive
                // definite, so the search box ends there.
                let k = n_theta - 1;
                if lo[k] > EXPG_MAX_POWER {
                    return Err(KrigingError::Input(format!(
                        "the lower bound of the expg exponent (the last value) is {}; the \
                         exponent must be in (0, 2]",
                        lo[k]
                    )));
                }
                up[k] = up[k].min(EXPG_MAX_POWER);
            }
            if let Some(k) = (0..n_theta).find(|&k| lo[k] > up[k]) {
                return Err(KrigingError::Input(format!(
                    "lower[{k}] = {} is greater than upper[{k}] = {}",
                    lo[k], up[k]
                )));
            }
            if let Nugget::Fitted {
                initial,
                lower,
                upper,
                scan,
            } = spec.nugget
            {
                check_nugget_bounds(initial, lower, upper)?;
                // boxmin's multiplicative steps cover a factor of a few per round, too little
                // for a nugget that may sit anywhere in [lower, upper]: first scan 13
                // log-spaced values at theta0 (plus the given initial) and start from the best.
                let mut best = (f64::INFINITY, initial);
                let steps = if scan { 12 } else { 0 };
                for k in (0..=steps + 1).filter(|&k| scan || k > steps) {
                    let nu = if k > steps {
                        initial
                    } else {
                        (lower.ln() + (upper.ln() - lower.ln()) * k as f64 / steps as f64).exp()
                    };
                    let mut p = t0.clone();
                    p.push(nu);
                    let v = lik.psi(&p)?;
                    if v < best.0 {
                        best = (v, nu);
                    }
                }
                t0.push(best.1);
                lo.push(lower);
                up.push(upper);
            }
            let evaluated_before_search = lik.evaluations;
            let (params, history, searched) =
                search_params(&mut lik, data, spec, &t0, &lo, &up, search, options.threads)?;
            // With paired evaluations the helper's are not counted by `lik`: count what the
            // sequential search evaluates, so the report does not depend on the threads.
            lik.evaluations = evaluated_before_search + searched;
            (params, history)
        }
    };
    let (theta, nugget) = {
        let (t, nu) = lik.split(&params);
        (t.to_vec(), nu)
    };
    // The final GLS evaluation counts, as in DACE.
    let evaluations = lik.evaluations + 1;
    let gls = lik.into_gls(&params)?;
    let report = FitReport {
        theta: theta.clone(),
        nugget,
        psi: gls.psi,
        evaluations,
        history,
    };
    let model = KrigingModel::new(data, spec, theta, nugget, gls);
    Ok((model, report))
}

/// boxmin from `t0`, then from `extra_starts` log-uniform random points; the lowest ψ wins
/// (ties go to the earlier start, so `extra_starts = 0` is DACE exactly). Returns the best
/// parameters, their history and the number of evaluations of all starts.
fn search_params(
    lik: &mut Likelihood<'_>,
    data: &TrainingSet,
    spec: &KrigingSpec,
    t0: &[f64],
    lo: &[f64],
    up: &[f64],
    search: &ThetaSearch,
    threads: usize,
) -> Result<(Vec<f64>, Vec<Step>, usize), KrigingError> {
    let run_all = |objective: &mut dyn Objective| {
        let mut best = boxmin(t0, lo, up, objective);
        let mut evaluated = best.history.len();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(search.seed);
        for _ in 0..search.extra_starts {
            let start: Vec<f64> = lo
                .iter()
                .zip(up)
                .map(|(&l, &u)| (l.ln() + rng.random::<f64>() * (u.ln() - l.ln())).exp())
                .collect();
            let res = boxmin(&start, lo, up, objective);
            evaluated += res.history.len();
            if res.value < best.value {
                best = res;
            }
        }
        (best, evaluated)
    };
    let mut fatal = None;
    let (best, evaluated) = if threads >= 2 {
        with_paired_psi(data, spec, lik, &mut fatal, run_all)
    } else {
        let mut sequential = |t: &[f64]| match lik.psi(t) {
            Ok(v) => v,
            Err(e) => {
                fatal.get_or_insert(e);
                f64::INFINITY
            }
        };
        run_all(&mut sequential)
    };
    if let Some(e) = fatal {
        return Err(e);
    }
    if !best.value.is_finite() {
        return Err(KrigingError::BadParameterRegion { theta: best.params });
    }
    Ok((best.params, best.history, evaluated))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_expg_exponent_beyond_two_is_rejected() {
        // exp(−θ|d|^3) is not a correlation; the fit refuses the exponent before any Cholesky.
        let x: Vec<f64> = (0..80)
            .flat_map(|i| {
                let i = i as f64;
                [(i * 0.618_034) % 1.0, (i * 0.414_214) % 1.0]
            })
            .collect();
        let y: Vec<f64> = x.chunks(2).map(|p| (6.0 * p[0]).sin() + p[1]).collect();
        let data = TrainingSet::new(&x, &y, 2).unwrap();
        let spec = KrigingSpec {
            correlation: Correlation::ExpG,
            ..Default::default()
        };
        let params = [1.0, 1.0, 3.0];
        let e =
            fit(&data, &spec, &ThetaChoice::Fixed(params.to_vec())).expect_err("exponent rejected");
        assert!(e.to_string().contains("(0, 2]"), "{e}");
    }

    /// 60 scattered sites of a smooth 3-input function, with noise of known variance added.
    fn noisy_data(noise_sd: f64) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rng = crate::testdata::Lcg::new(5);
        let x: Vec<f64> = (0..60 * 3).map(|_| rng.uniform()).collect();
        let truth: Vec<f64> = x
            .chunks(3)
            .map(|r| (3.0 * r[0]).sin() + r[1] * r[1] + 0.3 * r[2])
            .collect();
        let y = truth
            .iter()
            .map(|t| t + noise_sd * 3f64.sqrt() * (2.0 * rng.uniform() - 1.0))
            .collect();
        (x, y, truth)
    }

    #[test]
    fn replicate_noise_smooths_and_the_mse_at_the_sites_is_not_negative() {
        let (x, y, truth) = noisy_data(0.1);
        let var = vec![0.01; 60];
        let data = TrainingSet::new(&x, &y, 3).unwrap();
        let noisy = data.clone().with_noise_variance(&var).unwrap();
        let spec = KrigingSpec {
            nugget: Nugget::Fitted {
                initial: 1e-6,
                lower: 1e-10,
                upper: 1.0,
                scan: false,
            },
            ..Default::default()
        };
        let choice = ThetaChoice::Gradient(GradientSearch::default_for(3));
        let (model, _) = fit(&noisy, &spec, &choice).unwrap();
        let (interp, _) = fit(&data, &KrigingSpec::default(), &choice).unwrap();
        let mut yp = vec![0.0; 60];
        let mut mse = vec![0.0; 60];
        model.predict_batch(&x, &mut yp, Some(&mut mse), &mut Default::default());
        // Not an interpolation: the predictions at the sites are nearer the truth than the data.
        let err = |a: &[f64]| {
            (a.iter()
                .zip(&truth)
                .map(|(p, t)| (p - t).powi(2))
                .sum::<f64>()
                / 60.0)
                .sqrt()
        };
        assert!(
            err(&yp) < 0.8 * err(&y),
            "at the sites {} vs the data {}",
            err(&yp),
            err(&y)
        );
        assert!(mse.iter().all(|&m| m >= 0.0), "{mse:?}");
        // The mean at the sites without a prediction per site.
        for (a, b) in model.mean_at_sites().iter().zip(&yp) {
            assert!((a - b).abs() < 1e-9 * (1.0 + b.abs()), "{a} vs {b}");
        }
        // The interpolating model returns the data there.
        for (a, b) in interp.mean_at_sites().iter().zip(&y) {
            assert!((a - b).abs() < 1e-6, "{a} vs {b}");
        }
    }

    /// Two threads (the screening split between them from 100 sites, the local searches
    /// too) give the one-thread fit to the bit.
    #[test]
    fn the_gradient_search_on_two_threads_is_the_one_thread_search() {
        let mut rng = crate::testdata::Lcg::new(29);
        let (n, dim) = (120, 3);
        let x: Vec<f64> = (0..n * dim).map(|_| rng.uniform()).collect();
        let y: Vec<f64> = x
            .chunks(dim)
            .map(|r| (5.0 * r[0]).sin() * r[1] + 0.3 * r[2])
            .collect();
        let data = TrainingSet::new(&x, &y, dim).unwrap();
        let spec = KrigingSpec::default();
        for local_searches in [1, 2] {
            let search = GradientSearch {
                local_searches,
                ..GradientSearch::default_for(dim)
            };
            let runs: Vec<FitReport> = [1, 2]
                .into_iter()
                .map(|threads| {
                    let choice = ThetaChoice::Gradient(search.clone());
                    fit_with(&data, &spec, &choice, FitOptions { threads })
                        .unwrap()
                        .1
                })
                .collect();
            let bits = |v: &[f64]| v.iter().map(|t| t.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(&runs[0].theta),
                bits(&runs[1].theta),
                "{local_searches}"
            );
            assert_eq!(runs[0].psi.to_bits(), runs[1].psi.to_bits());
            assert_eq!(runs[0].evaluations, runs[1].evaluations);
        }
    }

    /// The gradient search reaches ψ no higher than DACE's boxmin on data with inputs that do
    /// not matter (the case boxmin from θ0 = 1 in [1e-3, 1e2] handles worst).
    #[test]
    fn the_gradient_search_reaches_boxmin_psi_or_lower() {
        let mut rng = crate::testdata::Lcg::new(11);
        for (n, dim) in [(30, 2), (60, 4), (80, 6)] {
            let x: Vec<f64> = (0..n * dim).map(|_| rng.uniform()).collect();
            // Only the first two inputs matter.
            let y: Vec<f64> = x
                .chunks(dim)
                .map(|r| (4.0 * r[0]).sin() + (2.0 * r[1] - 1.0).powi(2))
                .collect();
            let data = TrainingSet::new(&x, &y, dim).unwrap();
            let spec = KrigingSpec::default();
            let (_, b) = fit(
                &data,
                &spec,
                &ThetaChoice::Search(ThetaSearch::dace_default(dim)),
            )
            .unwrap();
            for threads in [1, 2] {
                let (_, g) = fit_with(
                    &data,
                    &spec,
                    &ThetaChoice::Gradient(GradientSearch::default_for(dim)),
                    FitOptions { threads },
                )
                .unwrap();
                assert!(
                    g.psi <= b.psi,
                    "n {n}, d {dim}: ψ {} vs boxmin {}",
                    g.psi,
                    b.psi
                );
                if dim > 2 {
                    // The inputs that do not matter are switched off (θ far below the others).
                    let active = g.theta[0].min(g.theta[1]);
                    assert!(
                        g.theta[2..].iter().all(|&t| t < 1e-2 * active),
                        "{:?}",
                        g.theta
                    );
                }
            }
        }
    }
}
