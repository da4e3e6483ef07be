//! Fitting a kriging model: the theta search (boxmin from one or more starts, on one or two
//! threads) over the [`Likelihood`] objective, then the GLS solution at the best theta as a
//! [`KrigingModel`].

use super::boxmin::{boxmin, Objective, Step};
use super::concurrent::with_paired_psi;
use super::correlation::Correlation;
use super::data::TrainingSet;
use super::likelihood::Likelihood;
use super::model::KrigingModel;
use super::spec::{KrigingSpec, Nugget, EXPG_MAX_POWER};
use super::KrigingError;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// How theta is chosen: fixed, or searched by boxmin inside bounds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum ThetaChoice {
    Fixed(Vec<f64>),
    Search(ThetaSearch),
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
    /// Number of objective evaluations.
    pub evaluations: usize,
    /// The boxmin history of the start that won (DACE's `perf`).
    pub history: Vec<Step>,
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
    /// points on two threads ([`super::concurrent`]), with the same result. The optimizer's
    /// strategies use 1 (their workers already use the cores); `krigopt fit` uses 2 where
    /// there are two cores.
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
                if !(lower > 0.0 && lower <= upper && initial > 0.0) {
                    return Err(KrigingError::Input(format!(
                        "fitted nugget needs 0 < lower ≤ upper and initial > 0, found \
                         initial {initial}, lower {lower}, upper {upper}"
                    )));
                }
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
}
