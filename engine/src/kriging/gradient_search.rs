//! The default theta search: the likelihood maximised in the logarithms of the parameters with
//! its analytic gradient ([`Likelihood::log_psi_and_gradient`], computed only at the points the
//! line search accepts), by projected BFGS
//! ([`super::quasi_newton`]) from several starts.
//!
//! DACE's boxmin takes a handful of multiplicative steps from one start and so stops at the
//! first local optimum of ψ, or wherever its step factors have shrunk; on inputs that matter
//! little it cannot walk θ down by several decades to switch them off. Here:
//!
//! 1. *Screening*: ψ alone (no gradient) at a few isotropic points θ = c·1, c log-spaced over the
//!    box, and at a Latin hypercube of points in the log-box (deterministic, seeded); a start
//!    given by the caller (the previous θ when refitting) is not screened but always used.
//! 2. *Local searches*: projected BFGS from the best screened points that are not next to a
//!    better one, and from the caller's starts, each to a stationary point of ln ψ.
//! 3. The lowest ψ wins; ties go to the earlier start, so the result does not depend on how the
//!    starts were spread over threads.
//!
//! With two threads the local searches are split between the calling thread and one helper,
//! each with its own [`Likelihood`] workspace, and from [`PARALLEL_SCREENING_MIN_SITES`] sites
//! so are the screening's ψ values (taken point by point, never waited for). The result does
//! not depend on the threads.

use super::data::TrainingSet;
use super::likelihood::Likelihood;
use super::quasi_newton::{minimize_in_box_lazy, LazyGradient, Stopping};
use super::spec::KrigingSpec;
use super::KrigingError;
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, OnceLock};

/// The settings of the gradient search (theta bounds as for boxmin; a fitted nugget's bounds
/// and start come from [`super::Nugget::Fitted`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GradientSearch {
    /// Theta bounds: one value for every parameter, or one per parameter.
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// Starts given by the caller, tried besides the screened ones: full parameter vectors
    /// (theta, then the nugget when it is fitted; without it, the nugget's start is used).
    pub warm_starts: Vec<Vec<f64>>,
    /// Local searches from screened starts.
    pub local_searches: usize,
    /// Screening points: isotropic ones, and a Latin hypercube in the log-box.
    pub isotropic_points: usize,
    pub hypercube_points: usize,
    /// Seed of the hypercube (deterministic).
    pub seed: u64,
    /// Objective evaluations (ψ and its gradient) per local search at most.
    pub max_evaluations: usize,
}

impl GradientSearch {
    /// `krigopt fit`'s default (docs/cli.md): θ in [1e-6, 1e2] on the normalised inputs, wide
    /// enough that an input that does not matter can switch off (at θ = 1e-6 a gauss factor is
    /// 1 − O(1e-5) over the whole normalised range); five isotropic and four hypercube points
    /// screened, one local search from the best, at most 50 evaluations. Chosen on sinquad5
    /// (n = 50, 150, 400) and four other tuning sets (`bench kriging` prints the first): more
    /// screening points or a second local search reached the same ψ at up to twice the
    /// evaluations.
    pub fn default_for(n_params: usize) -> Self {
        GradientSearch {
            lower: vec![1e-6; n_params],
            upper: vec![1e2; n_params],
            warm_starts: Vec::new(),
            local_searches: 1,
            isotropic_points: 5,
            hypercube_points: 4,
            seed: 0,
            max_evaluations: 50,
        }
    }
}

/// ln ψ over the log-parameters, its gradient computed only where the minimiser accepts a
/// point. Fatal errors (a badly conditioned F) are kept in `fatal` and turn the value into
/// `+inf`.
struct LogPsi<'l, 'd> {
    lik: &'l mut Likelihood<'d>,
    /// The parameters of the latest value (not in logarithms).
    params: Vec<f64>,
    fatal: Option<KrigingError>,
}

impl LazyGradient for LogPsi<'_, '_> {
    fn value(&mut self, x: &[f64]) -> f64 {
        for (p, v) in self.params.iter_mut().zip(x) {
            *p = v.exp();
        }
        match self.lik.log_psi(&self.params) {
            Ok(v) => v,
            Err(e) => {
                self.fatal.get_or_insert(e);
                f64::INFINITY
            }
        }
    }

    fn gradient(&mut self, _: &[f64], gradient: &mut [f64]) {
        if let Err(e) = self.lik.last_gradient(&self.params, gradient) {
            gradient.fill(0.0);
            self.fatal.get_or_insert(e);
        }
    }
}

/// Sites from which the screening's ψ evaluations are split between two threads (with
/// `threads ≥ 2`): below it, one evaluation costs less than starting the helper and its
/// workspace (at n = 100 an evaluation is some 0.1 ms, a helper a few tens of µs).
const PARALLEL_SCREENING_MIN_SITES: usize = 100;

/// ψ at `points` on the calling thread and a helper with its own workspace, each taking the
/// next point nobody has taken. The calling thread never waits for the helper: on a loaded
/// machine a thread that waits also waits for the scheduler to run it again (milliseconds
/// when other processes hold the cores), more than a few evaluations cost. So when no point is
/// left to take, it evaluates the ones the helper is still on itself, and does not join it: a
/// late helper finishes the one evaluation it is on and stops. ψ at a point does not depend on
/// the workspace, so the values are those of one thread (the first one stored is kept), in
/// the points' order.
fn screen_on_two_threads(
    lik: &mut Likelihood<'_>,
    data: &TrainingSet,
    spec: &KrigingSpec,
    points: &[&[f64]],
) -> Vec<Result<f64, KrigingError>> {
    struct Screen {
        data: TrainingSet,
        spec: KrigingSpec,
        points: Vec<Vec<f64>>,
        next: AtomicUsize,
        values: Vec<OnceLock<Result<f64, KrigingError>>>,
    }
    impl Screen {
        fn work(&self, lik: &mut Likelihood<'_>) {
            loop {
                let i = self.next.fetch_add(1, Ordering::Relaxed);
                let Some(x) = self.points.get(i) else { break };
                if self.values[i].get().is_none() {
                    let _ = self.values[i].set(psi_at(lik, x));
                }
            }
        }
    }
    let screen = Arc::new(Screen {
        data: data.clone(),
        spec: spec.clone(),
        points: points.iter().map(|x| x.to_vec()).collect(),
        next: AtomicUsize::new(0),
        values: points.iter().map(|_| OnceLock::new()).collect(),
    });
    let theirs = Arc::clone(&screen);
    // If no thread can be started, the calling thread evaluates every point.
    let _ = std::thread::Builder::new()
        .name("screening".into())
        .spawn(move || {
            // The pair array is not needed for a few ψ values; a workspace cannot fail where
            // `lik` was built from the same data.
            if let Ok(mut second) = Likelihood::for_a_few_evaluations(&theirs.data, &theirs.spec) {
                theirs.work(&mut second);
            }
        });
    screen.work(lik);
    screen
        .points
        .iter()
        .zip(&screen.values)
        .map(|(x, value)| match value.get() {
            Some(v) => v.clone(),
            None => psi_at(lik, x),
        })
        .collect()
}

/// ψ at the log-parameters `x`.
fn psi_at(lik: &mut Likelihood<'_>, x: &[f64]) -> Result<f64, KrigingError> {
    let params: Vec<f64> = x.iter().map(|v| v.exp()).collect();
    lik.psi(&params)
}

/// One local search's end: ln ψ, the point (log-parameters) and its evaluations.
type LocalResult = (f64, Vec<f64>, usize);

/// What the search found: the best parameters (theta, then the nugget when fitted, not in
/// logarithms), their ψ, and the number of ψ evaluations (with or without gradient).
pub struct GradientResult {
    pub params: Vec<f64>,
    pub psi: f64,
    pub evaluations: usize,
}

/// Runs the search on `lik` (and, with `threads ≥ 2`, on a second workspace on a helper thread).
/// `lo`/`up` are the full parameter bounds (theta, then the nugget), `start` the parameters
/// used for the isotropic points' nugget (and the expg exponent).
pub(super) fn search(
    lik: &mut Likelihood<'_>,
    data: &TrainingSet,
    spec: &KrigingSpec,
    lo: &[f64],
    up: &[f64],
    start: &[f64],
    n_theta: usize,
    settings: &GradientSearch,
    threads: usize,
) -> Result<GradientResult, KrigingError> {
    let p = lo.len();
    let (llo, lup): (Vec<f64>, Vec<f64>) = (
        lo.iter().map(|v| v.ln()).collect(),
        up.iter().map(|v| v.ln()).collect(),
    );
    let mut evaluations = 0;

    // 1. Screening.
    let mut screened: Vec<(f64, Vec<f64>)> = Vec::new();
    let iso = settings.isotropic_points;
    for k in 0..iso {
        let t = if iso == 1 {
            0.5
        } else {
            k as f64 / (iso - 1) as f64
        };
        let mut x: Vec<f64> = start.iter().map(|v| v.ln()).collect();
        for j in 0..n_theta.min(p) {
            // The expg exponent keeps its start; every theta gets the same position in its range.
            if spec.correlation == super::Correlation::ExpG && j == n_theta - 1 {
                continue;
            }
            x[j] = llo[j] + t * (lup[j] - llo[j]);
        }
        screened.push((f64::NAN, x));
    }
    let mut rng =
        crate::testdata::Lcg::new(settings.seed.wrapping_mul(0x9e37_79b9).wrapping_add(17));
    let m = settings.hypercube_points;
    if m > 0 {
        let perms: Vec<Vec<usize>> = (0..p)
            .map(|_| {
                let mut v: Vec<usize> = (0..m).collect();
                for i in (1..m).rev() {
                    let k = (rng.uniform() * (i + 1) as f64) as usize;
                    v.swap(i, k);
                }
                v
            })
            .collect();
        for i in 0..m {
            let x = (0..p)
                .map(|j| {
                    llo[j] + (lup[j] - llo[j]) * (perms[j][i] as f64 + rng.uniform()) / m as f64
                })
                .collect();
            screened.push((f64::NAN, x));
        }
    }
    let values: Vec<Result<f64, KrigingError>> =
        if threads >= 2 && data.n >= PARALLEL_SCREENING_MIN_SITES && screened.len() >= 2 {
            let points: Vec<&[f64]> = screened.iter().map(|(_, x)| &x[..]).collect();
            screen_on_two_threads(lik, data, spec, &points)
        } else {
            screened.iter().map(|(_, x)| psi_at(lik, x)).collect()
        };
    // The first failure in the points' order, as the sequential loop would stop at.
    for ((value, _), v) in screened.iter_mut().zip(values) {
        *value = v?;
        evaluations += 1;
    }
    // Best first; NaN cannot occur (ψ is a value or +inf).
    screened.sort_by(|a, b| a.0.total_cmp(&b.0));

    // 2. The starts of the local searches: the caller's, then the best screened points that
    // are not within a quarter of the box's width (in every coordinate) of a better one.
    let mut starts: Vec<Vec<f64>> = settings
        .warm_starts
        .iter()
        .map(|w| {
            let mut x: Vec<f64> = (0..p)
                .map(|j| {
                    w.get(j)
                        .copied()
                        .unwrap_or(start[j])
                        .clamp(lo[j], up[j])
                        .ln()
                })
                .collect();
            x.truncate(p);
            x
        })
        .collect();
    let mut chosen: Vec<&Vec<f64>> = Vec::new();
    for (value, x) in &screened {
        if chosen.len() >= settings.local_searches || !value.is_finite() {
            break;
        }
        let near = chosen
            .iter()
            .any(|c| (0..p).all(|j| (c[j] - x[j]).abs() < 0.25 * (lup[j] - llo[j]).max(1e-12)));
        if !near {
            chosen.push(x);
        }
    }
    starts.extend(chosen.into_iter().cloned());
    if starts.is_empty() {
        return Err(KrigingError::BadParameterRegion {
            theta: screened
                .first()
                .map(|s| s.1.iter().map(|v| v.exp()).collect())
                .unwrap_or_default(),
        });
    }

    // 3. Local searches.
    // ln ψ is m⁻¹ times the log-likelihood: a gradient of 1e-3 in log θ and a decrease of
    // 1e-6 per iteration are far below what changes a prediction (tuned on sinquad5 and four
    // other sets, not on the benchmark panel: docs/benchmarks.md).
    let stopping = Stopping {
        max_evaluations: settings.max_evaluations.max(2),
        gradient_tolerance: 1e-3,
        value_tolerance: 1e-6,
    };
    let run =
        |lik: &mut Likelihood<'_>, x0: &[f64]| -> Result<(f64, Vec<f64>, usize), KrigingError> {
            let mut objective = LogPsi {
                lik,
                params: vec![0.0; p],
                fatal: None,
            };
            let m = minimize_in_box_lazy(x0, &llo, &lup, &mut objective, stopping);
            if let Some(e) = objective.fatal {
                return Err(e);
            }
            Ok((m.value, m.x, m.evaluations))
        };
    let results: Vec<Result<LocalResult, KrigingError>> = if threads >= 2 && starts.len() >= 2 {
        // Odd-numbered starts on the helper, with its own workspace.
        std::thread::scope(|scope| {
            let helper = scope.spawn(|| {
                let mut second = Likelihood::new(data, spec)?;
                starts
                    .iter()
                    .skip(1)
                    .step_by(2)
                    .map(|x0| run(&mut second, x0))
                    .collect::<Result<Vec<_>, KrigingError>>()
            });
            let own: Vec<_> = starts.iter().step_by(2).map(|x0| run(lik, x0)).collect();
            let theirs = helper.join().unwrap_or_else(|_| {
                Err(KrigingError::Input(
                    "the search's helper thread failed".into(),
                ))
            });
            let mut theirs = match theirs {
                Ok(v) => v.into_iter().map(Ok).collect::<Vec<_>>(),
                Err(e) => vec![Err(e)],
            }
            .into_iter();
            let mut own = own.into_iter();
            let mut merged = Vec::with_capacity(starts.len());
            for i in 0..starts.len() {
                let next = if i % 2 == 0 {
                    own.next()
                } else {
                    theirs.next()
                };
                if let Some(r) = next {
                    merged.push(r);
                }
            }
            merged.extend(theirs);
            merged
        })
    } else {
        starts.iter().map(|x0| run(lik, x0)).collect()
    };
    let mut best: Option<(f64, Vec<f64>)> = None;
    for r in results {
        let (value, x, used) = r?;
        evaluations += used;
        if value.is_finite() && best.as_ref().is_none_or(|b| value < b.0) {
            best = Some((value, x));
        }
    }
    // A screened point can beat every local search only if they all failed at once; keep it.
    let (first_value, first_x) = &screened[0];
    let (value, x) = match best {
        Some((v, x)) if v <= first_value.ln() || !first_value.is_finite() => (v.exp(), x),
        _ if first_value.is_finite() => (*first_value, first_x.clone()),
        _ => {
            return Err(KrigingError::BadParameterRegion {
                theta: first_x.iter().map(|v| v.exp()).collect(),
            })
        }
    };
    Ok(GradientResult {
        params: x.iter().map(|v| v.exp()).collect(),
        psi: value,
        evaluations,
    })
}
