//! Building the kriging surrogate that model-based strategies score candidates with.
//!
//! The surrogate is fitted in the unit cube on the successful trials of the current cycle,
//! after the optional output transform (median capping by default, after Regis & Shoemaker
//! 2007: values above the median are replaced by the median so that a few huge values do not
//! flatten the model where it matters). Pending points enter as a *kriging believer*
//! (Ginsbourger et al. 2010): the model's own prediction is added as a temporary observation,
//! at the same theta, so the next proposal of a batch moves away from them.

use crate::kriging::{
    fit, Correlation, GradientSearch, KrigingError, KrigingModel, KrigingSpec, Nugget, Optimizer,
    PredictWorkspace, Regression, ThetaChoice, ThetaSearch, TrainingSet,
};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// How observed values are transformed before the fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum YTransform {
    None,
    /// Values above the median are capped at the median (Regis & Shoemaker).
    MedianCap,
    /// `ln(1 + y − min y)`: compresses large values, keeps the order.
    Log,
}

impl FromStr for YTransform {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(YTransform::None),
            "median-cap" => Ok(YTransform::MedianCap),
            "log" => Ok(YTransform::Log),
            _ => Err(format!(
                "unknown y transform '{s}', expected none, median-cap or log"
            )),
        }
    }
}

impl YTransform {
    pub fn name(self) -> &'static str {
        match self {
            YTransform::None => "none",
            YTransform::MedianCap => "median-cap",
            YTransform::Log => "log",
        }
    }

    /// Applies the transform to all values at once (the median and minimum are of `y`).
    pub fn apply(self, y: &[f64]) -> Vec<f64> {
        match self {
            YTransform::None => y.to_vec(),
            YTransform::MedianCap => {
                let mut s = y.to_vec();
                s.sort_by(f64::total_cmp);
                let m = s.len();
                if m == 0 {
                    return s;
                }
                let median = if m % 2 == 1 {
                    s[m / 2]
                } else {
                    0.5 * (s[m / 2 - 1] + s[m / 2])
                };
                y.iter().map(|v| v.min(median)).collect()
            }
            YTransform::Log => {
                let lo = y.iter().cloned().fold(f64::INFINITY, f64::min);
                y.iter().map(|v| (1.0 + v - lo).ln()).collect()
            }
        }
    }
}

/// The kriging settings of a model-based strategy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurrogateSettings {
    pub regression: Regression,
    pub correlation: Correlation,
    pub nugget: Nugget,
    pub y_transform: YTransform,
    /// Start, bounds and extra starts of the theta search (one value broadcasts).
    pub theta0: f64,
    pub theta_lower: f64,
    pub theta_upper: f64,
    pub extra_starts: usize,
    /// Growth of the data (fraction of the observations at the last full theta search) that
    /// triggers a new full search; in between, the model is refitted at the last theta and
    /// nugget (one Cholesky instead of ~60 likelihood evaluations). 0 searches at every fit.
    /// Used by the candidate strategy ([`ThetaMemory`]); a single `fit` always searches.
    /// Default 0.1 (about 1 step in 5 searches in a 150-evaluation run): the mean step at
    /// n ≤ 150, d = 5 falls from 1.6 to 0.6 ms, and `bench strategies` on seeds 1–20 shows no
    /// loss against searching at every step (README, "Optimization quality"); 0.2 was no
    /// different either. (Warm-starting boxmin from the last theta, by contrast, hurt ackley5
    /// in the prototype study; here every search still starts from theta0.)
    #[serde(default = "default_theta_refit_growth")]
    pub theta_refit_growth: f64,
    /// Further correlation families fitted at every theta search beside `correlation`; the
    /// model with the highest likelihood (lowest ψ, comparable because every family is fitted
    /// to the same data with the same trend and nugget) is used, and kept with its theta until
    /// the next search. Model selection by maximum likelihood: smooth objectives keep the
    /// gauss model, rough ones (many local minima) get Matérn 5/2, which does not force
    /// the infinitely smooth interpolant gauss does through their ripples.
    #[serde(default)]
    pub alternative_correlations: Vec<Correlation>,
    /// The theta search: DACE's boxmin from `theta0`, or the gradient search
    /// ([`GradientSearch`]), which starts from the theta of the last search (same family) as
    /// well as from `gradient_local_searches` screened points.
    #[serde(default = "boxmin")]
    pub optimizer: Optimizer,
    /// The gradient search's local searches from screened starts (besides the warm start).
    #[serde(default = "default_gradient_local_searches")]
    pub gradient_local_searches: usize,
    /// Nugget mode `replicates` (Bouhlel et al. 2019's heteroscedastic kriging, SMT's
    /// `use_het_noise`): each value's measured noise variance (its replicates' variance over
    /// their count, [`crate::strategy::Evaluated::y_var`]) goes onto R's diagonal, normalised
    /// like y, with `nugget` (then a fitted one) as its floor. Off: the variances are ignored.
    #[serde(default)]
    pub replicate_noise: bool,
}

fn boxmin() -> Optimizer {
    Optimizer::Boxmin
}

fn default_gradient_local_searches() -> usize {
    SurrogateSettings::default().gradient_local_searches
}

fn default_theta_refit_growth() -> f64 {
    SurrogateSettings::default().theta_refit_growth
}

/// The theta (and nugget) of the last full search and the number of observations it saw.
/// Part of the strategy state, so it is checkpointed and a resumed run reuses the same theta.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThetaMemory {
    /// The family the search chose (see `alternative_correlations`).
    pub correlation: Correlation,
    pub n: usize,
    pub theta: Vec<f64>,
    pub nugget: f64,
}

impl Default for SurrogateSettings {
    /// docs/design.md defaults — gauss, constant trend, theta fitted by boxmin from 1 in
    /// [1e-3, 1e2] (searched again once the data has grown by 10%, see
    /// `theta_refit_growth`), median capping — plus one departure measured with
    /// `krigopt bench strategies`: a small nugget (1e-6 of the process variance) that boxmin
    /// refines with theta. DACE's `(10+m)·eps` leaves gauss correlation matrices so
    /// ill-conditioned that the likelihood, and so theta, is dominated by rounding; with the
    /// jitter, ackley5 and rastrigin5 improved markedly at no cost elsewhere.
    fn default() -> Self {
        SurrogateSettings {
            regression: Regression::Constant,
            correlation: Correlation::Gauss,
            nugget: Nugget::Fitted {
                initial: 1e-6,
                lower: 1e-10,
                upper: 1.0,
                scan: false,
            },
            y_transform: YTransform::MedianCap,
            theta0: 1.0,
            theta_lower: 1e-3,
            theta_upper: 1e2,
            extra_starts: 0,
            theta_refit_growth: 0.1,
            alternative_correlations: vec![Correlation::Matern52],
            optimizer: DEFAULT_OPTIMIZER,
            gradient_local_searches: 1,
            replicate_noise: false,
        }
    }
}

/// The strategies' theta search by default (see `SurrogateSettings::optimizer`): boxmin, by
/// measurement. `bench strategies --seeds 100` with the gradient search (warm-started from the
/// last theta, θ in [1e-6, 1e2]) beside the default, seeds 1–100 / 101–200 (README,
/// "Optimization quality"): branin and hartmann6 equal; ackley5 0.0188 / 0.0189 against 0.0171
/// / 0.0190, rastrigin5 5.99 / 6.47 against 5.97 / 6.55, rosenbrock5 3.15 / 3.62 against 2.83 /
/// 3.15 — worse on rosenbrock5 in both blocks, so not the default (`[kriging] optimizer =
/// "bfgs"` selects it). With θ in [1e-3, 1e2] it was worse still (ackley5 0.0218, rastrigin5
/// 7.96, rosenbrock5 4.02 on seeds 1–100). A higher likelihood is a better model of the data
/// seen so far, which is not the same as a better guide for the candidate search.
const DEFAULT_OPTIMIZER: Optimizer = Optimizer::Boxmin;

/// A fitted surrogate and what the journal reports about it.
pub struct Surrogate {
    pub model: KrigingModel,
    pub theta: Vec<f64>,
    pub psi: f64,
    /// Number of observations used (successful trials + believer points).
    pub n_obs: usize,
    /// Whether theta was searched for this model (false: refitted at a remembered theta).
    pub searched: bool,
    /// The noise variances the model was fitted with, one per row given to the fit (before
    /// duplicate sites were merged), when it was fitted with them: a believer refit
    /// ([`SurrogateSettings::refit_with`]) keeps them for those rows, its own points exact.
    pub y_var: Option<Vec<f64>>,
}

impl Surrogate {
    /// The kriging mean at each row of `x` (unit cube, as fitted), in the transformed scale
    /// of the fit: below the median it is y's own scale under median capping (the default),
    /// and `ln(1 + y − min y)` under the log transform. For a recommendation by the lowest
    /// predicted value among the evaluated points (`best_predicted`): with noisy values (a
    /// nugget, or per-site noise) the mean there is the model's smoothed value, not the draw.
    pub fn mean_at(&self, x: &[Vec<f64>]) -> Vec<f64> {
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let mut y = vec![0.0; x.len()];
        self.model
            .predict_batch(&flat, &mut y, None, &mut PredictWorkspace::default());
        y
    }
}

impl SurrogateSettings {
    /// The kriging data: `y` transformed, and points told more than once (a warm start given
    /// twice, a re-evaluated noisy point) merged into one site with their mean, since an
    /// interpolating model cannot pass through two values at one site (duplicate sites make R
    /// singular, and the fit would fail for the rest of the run). None when fewer distinct
    /// sites remain than the regression needs.
    ///
    /// `y_var`, when given and `replicate_noise` is on, is each value's noise variance (for a
    /// mean of k replicates: their variance over k) in y's units; it goes onto the diagonal of
    /// R ([`TrainingSet::with_noise_variance`]) with the nugget as its floor. A merged site gets the variance of
    /// the mean of its values, Σ var / k². Under the log transform the variances are not
    /// transformed (the transform's slope is not known to them), so they are left out there.
    fn training_set(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        y_var: Option<&[f64]>,
        dim: usize,
    ) -> Result<Option<TrainingSet>, KrigingError> {
        let yt = self.y_transform.apply(y);
        let (flat, ym, counts) = merge_duplicate_sites(x, &yt);
        if ym.len() < self.regression.n_terms(dim).max(2) {
            return Ok(None);
        }
        let data = TrainingSet::new(&flat, &ym, dim)?;
        match y_var {
            Some(v) if self.replicate_noise && self.y_transform != YTransform::Log => {
                let (_, merged, _) = merge_duplicate_sites(x, v);
                // merge_duplicate_sites averages: Σv/k, and the mean's variance is Σv/k².
                let var: Vec<f64> = merged
                    .iter()
                    .zip(&counts)
                    .map(|(m, &k)| m / k as f64)
                    .collect();
                data.with_noise_variance(&var).map(Some)
            }
            _ => Ok(Some(data)),
        }
    }

    fn spec_with(&self, correlation: Correlation) -> KrigingSpec {
        KrigingSpec {
            regression: self.regression,
            correlation,
            nugget: self.nugget.clone(),
        }
    }

    /// Fits on `x` (unit cube, one row each) and raw `y`, searching theta for `correlation`
    /// and each of `alternative_correlations`, and returns the most likely model; None when
    /// there are too few distinct points for the regression (the caller then explores
    /// without a model).
    pub fn fit(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        seed: u64,
    ) -> Result<Option<Surrogate>, KrigingError> {
        self.fit_with_noise(x, y, None, seed)
    }

    /// [`fit`](Self::fit) with each value's noise variance (used under `replicate_noise`).
    pub fn fit_with_noise(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        y_var: Option<&[f64]>,
        seed: u64,
    ) -> Result<Option<Surrogate>, KrigingError> {
        let dim = match x.first() {
            Some(r) => r.len(),
            None => return Ok(None),
        };
        let Some(data) = self.training_set(x, y, y_var, dim)? else {
            return Ok(None);
        };
        Ok(self
            .fit_families(&data, seed, None)?
            .map(|s| self.with_noise_of(s, y_var)))
    }

    /// The theta search of `correlation` and each of `alternative_correlations` on `data`, the
    /// most likely model; `warm` (a previous search's family, theta and nugget) is a start of
    /// the gradient search for its own family.
    fn fit_families(
        &self,
        data: &TrainingSet,
        seed: u64,
        warm: Option<&ThetaMemory>,
    ) -> Result<Option<Surrogate>, KrigingError> {
        let warm_for = |c: Correlation| warm.filter(|m| m.correlation == c);
        let mut best = self.fit_family(data, seed, self.correlation, warm_for(self.correlation))?;
        for &family in &self.alternative_correlations {
            // An alternative that cannot be fitted is skipped: the main family decides.
            if let Ok(c) = self.fit_family(data, seed, family, warm_for(family)) {
                if c.psi < best.psi {
                    best = c;
                }
            }
        }
        Ok(Some(best))
    }

    /// The theta search of one correlation family on the (transformed) data.
    fn fit_family(
        &self,
        data: &TrainingSet,
        seed: u64,
        correlation: Correlation,
        warm: Option<&ThetaMemory>,
    ) -> Result<Surrogate, KrigingError> {
        let dim = data.dim;
        let n_params = correlation.n_params(dim);
        let choice = match self.optimizer {
            Optimizer::Boxmin => ThetaChoice::Search(ThetaSearch {
                theta0: vec![self.theta0; n_params],
                lower: vec![self.theta_lower; n_params],
                upper: vec![self.theta_upper; n_params],
                extra_starts: self.extra_starts,
                seed,
            }),
            Optimizer::Bfgs => {
                let mut search = GradientSearch {
                    lower: vec![self.theta_lower; n_params],
                    upper: vec![self.theta_upper; n_params],
                    local_searches: self.gradient_local_searches,
                    seed,
                    ..GradientSearch::default_for(n_params)
                };
                if let Some(m) = warm.filter(|m| m.theta.len() == n_params) {
                    let mut start = m.theta.clone();
                    if matches!(self.nugget, Nugget::Fitted { .. }) && m.nugget > 0.0 {
                        start.push(m.nugget);
                    }
                    search.warm_starts.push(start);
                }
                ThetaChoice::Gradient(search)
            }
        };
        let spec = self.spec_with(correlation);
        let (model, report) = match fit(data, &spec, &choice) {
            Ok(r) => r,
            // A degenerate data set (all values equal after capping, nearly coincident points)
            // can leave the likelihood undefined everywhere; retry with a small nugget.
            Err(KrigingError::BadParameterRegion { .. })
            | Err(KrigingError::NotPositiveDefinite { .. }) => {
                let spec = KrigingSpec {
                    nugget: Nugget::Fixed { value: 1e-8 },
                    ..spec
                };
                let s = ThetaSearch::dace_default(n_params);
                fit(data, &spec, &ThetaChoice::Search(s))?
            }
            Err(e) => return Err(e),
        };
        Ok(Surrogate {
            theta: report.theta.clone(),
            psi: report.psi,
            n_obs: data.n,
            searched: true,
            model,
            y_var: None,
        })
    }

    /// Whether a fit on `n` observations should search theta, given the last search.
    /// A smaller data set than at the last search (a new cycle) always searches.
    pub fn needs_search(&self, memory: Option<&ThetaMemory>, n: usize) -> bool {
        match memory {
            None => true,
            Some(m) => {
                self.theta_refit_growth <= 0.0 || n < m.n || n >= m.n + self.growth_to_search(m.n)
            }
        }
    }

    /// New observations after a search on `n` that trigger the next one:
    /// `ceil(growth·n)`, at least 1.
    pub fn growth_to_search(&self, n: usize) -> usize {
        ((n as f64 * self.theta_refit_growth - 1e-9).ceil() as usize).max(1)
    }

    /// [`fit`](Self::fit) with theta reuse: searches theta only when
    /// [`needs_search`](Self::needs_search) says so (and then updates `memory`); otherwise
    /// refits at the remembered theta and nugget, falling back to a search if that fails.
    pub fn fit_with_memory(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        seed: u64,
        memory: &mut Option<ThetaMemory>,
    ) -> Result<Option<Surrogate>, KrigingError> {
        self.fit_with_memory_and_noise(x, y, None, seed, memory)
    }

    /// [`fit_with_memory`](Self::fit_with_memory) with a noise variance per value (`y_var`,
    /// in y's units; see `training_set`): for values that are means of replicates, their
    /// variance over their count, so that the model smooths them (nugget mode "replicates").
    pub fn fit_with_memory_and_noise(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        y_var: Option<&[f64]>,
        seed: u64,
        memory: &mut Option<ThetaMemory>,
    ) -> Result<Option<Surrogate>, KrigingError> {
        if let Some(m) = memory.as_ref() {
            if !self.needs_search(Some(m), x.len()) {
                if let Ok(Some(s)) = self.fit_fixed(x, y, y_var, m) {
                    return Ok(Some(s));
                }
            }
        }
        let dim = match x.first() {
            Some(r) => r.len(),
            None => return Ok(None),
        };
        let fitted = match self.training_set(x, y, y_var, dim)? {
            Some(data) => self
                .fit_families(&data, seed, memory.as_ref())?
                .map(|s| self.with_noise_of(s, y_var)),
            None => None,
        };
        if let Some(s) = &fitted {
            *memory = Some(ThetaMemory {
                correlation: s.model.correlation,
                n: x.len(),
                theta: s.theta.clone(),
                nugget: s.model.nugget,
            });
        }
        Ok(fitted)
    }

    /// The model at the remembered theta and nugget (no search).
    fn fit_fixed(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        y_var: Option<&[f64]>,
        memory: &ThetaMemory,
    ) -> Result<Option<Surrogate>, KrigingError> {
        let dim = match x.first() {
            Some(r) => r.len(),
            None => return Ok(None),
        };
        let Some(data) = self.training_set(x, y, y_var, dim)? else {
            return Ok(None);
        };
        let mut spec = self.spec_with(memory.correlation);
        spec.nugget = fixed_nugget(memory.nugget);
        let (model, report) = fit(&data, &spec, &ThetaChoice::Fixed(memory.theta.clone()))?;
        Ok(Some(self.with_noise_of(
            Surrogate {
                theta: report.theta,
                psi: report.psi,
                n_obs: x.len(),
                searched: false,
                model,
                y_var: None,
            },
            y_var,
        )))
    }

    /// `s` remembering the variances it was fitted with (when they were used).
    fn with_noise_of(&self, mut s: Surrogate, y_var: Option<&[f64]>) -> Surrogate {
        s.y_var = y_var
            .filter(|_| self.replicate_noise && self.y_transform != YTransform::Log)
            .map(<[f64]>::to_vec);
        s
    }

    /// The same model refitted at fixed theta with extra (believer) observations: `x` and `y`
    /// are the base model's rows followed by the new points. The base's noise variances stay
    /// with its rows; the new points are exact (the nugget their floor).
    pub fn refit_with(
        &self,
        base: &Surrogate,
        x: &[Vec<f64>],
        y: &[f64],
    ) -> Result<Surrogate, KrigingError> {
        let dim = base.model.dim;
        let y_var: Option<Vec<f64>> = base.y_var.as_ref().map(|v| {
            let mut v = v.clone();
            v.resize(x.len(), 0.0);
            v
        });
        let data =
            self.training_set(x, y, y_var.as_deref(), dim)?
                .ok_or(KrigingError::TooFewSites {
                    n: x.len(),
                    needed: self.regression.n_terms(dim).max(2),
                })?;
        let mut spec = self.spec_with(base.model.correlation);
        spec.nugget = fixed_nugget(base.model.nugget);
        let (model, report) = fit(&data, &spec, &ThetaChoice::Fixed(base.theta.clone()))?;
        Ok(Surrogate {
            theta: report.theta,
            psi: report.psi,
            n_obs: x.len(),
            searched: base.searched,
            model,
            y_var,
        })
    }
}

/// A fitted nugget kept fixed (0 means DACE's own regularisation only).
fn fixed_nugget(value: f64) -> Nugget {
    if value > 0.0 {
        Nugget::Fixed { value }
    } else {
        Nugget::Dace
    }
}

/// The rows of `x` flattened, and `y`, with rows that are equal merged into the first one
/// (its y the mean of theirs), and how many rows each site merges. Rows are compared by value
/// (`-0.0 == 0.0`).
fn merge_duplicate_sites(x: &[Vec<f64>], y: &[f64]) -> (Vec<f64>, Vec<f64>, Vec<usize>) {
    let key = |row: &[f64]| {
        row.iter()
            .map(|v| (v + 0.0).to_bits())
            .collect::<Vec<u64>>()
    };
    let mut first: std::collections::HashMap<Vec<u64>, usize> =
        std::collections::HashMap::with_capacity(x.len());
    let mut flat = Vec::with_capacity(x.len() * x.first().map_or(0, Vec::len));
    let (mut sum, mut count): (Vec<f64>, Vec<usize>) = (Vec::new(), Vec::new());
    for (row, &v) in x.iter().zip(y) {
        match first.entry(key(row)) {
            std::collections::hash_map::Entry::Occupied(e) => {
                sum[*e.get()] += v;
                count[*e.get()] += 1;
            }
            std::collections::hash_map::Entry::Vacant(e) => {
                e.insert(sum.len());
                flat.extend_from_slice(row);
                sum.push(v);
                count.push(1);
            }
        }
    }
    let mean = sum.iter().zip(&count).map(|(s, &c)| s / c as f64).collect();
    (flat, mean, count)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_told_twice_are_one_site_with_their_mean() {
        // 12 distinct points in 2-D, then the 4th again with another value: the fit must not
        // fail (duplicate sites make R singular) and the model passes through the mean (to the
        // default nugget).
        let mut x: Vec<Vec<f64>> = (0..12)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034).fract(), (t * 0.414_214).fract()]
            })
            .collect();
        let f = |p: &[f64]| (3.0 * p[0]).sin() + p[1] * p[1];
        let mut y: Vec<f64> = x.iter().map(|p| f(p)).collect();
        x.push(x[3].clone());
        y.push(y[3] + 1.0);
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            ..SurrogateSettings::default()
        };
        let s = settings.fit(&x, &y, 1).unwrap().expect("a model");
        let at = s.model.predict(&x[3]);
        assert!(
            (at - (y[3] + 0.5)).abs() < 1e-4,
            "{at} vs mean {}",
            y[3] + 0.5
        );
        let (flat, ym, _) = merge_duplicate_sites(&x, &y);
        assert_eq!((flat.len(), ym.len()), (24, 12));
        // -0.0 and 0.0 are one site.
        let (_, ym, _) = merge_duplicate_sites(&[vec![0.0], vec![-0.0]], &[1.0, 3.0]);
        assert_eq!(ym, vec![2.0]);
    }

    #[test]
    fn theta_is_searched_when_the_data_grows_or_shrinks() {
        let s = SurrogateSettings::default();
        assert_eq!(s.theta_refit_growth, 0.1);
        let m = ThetaMemory {
            correlation: Correlation::Gauss,
            n: 100,
            theta: vec![1.0; 2],
            nugget: 1e-6,
        };
        assert!(s.needs_search(None, 12));
        assert!(!s.needs_search(Some(&m), 100));
        assert!(!s.needs_search(Some(&m), 109));
        assert!(s.needs_search(Some(&m), 110));
        assert!(s.needs_search(Some(&m), 99), "a new cycle searches");
        let every = SurrogateSettings {
            theta_refit_growth: 0.0,
            ..s.clone()
        };
        assert!(every.needs_search(Some(&m), 100));
        // Reuse refits at the remembered theta and nugget; a search updates the memory.
        let x: Vec<Vec<f64>> = (0..12)
            .map(|i| vec![(i as f64 * 0.37) % 1.0, (i as f64 * 0.61) % 1.0])
            .collect();
        let y: Vec<f64> = x.iter().map(|r| r[0] * r[0] + 2.0 * r[1]).collect();
        let mut memory = None;
        let a = s.fit_with_memory(&x, &y, 1, &mut memory).unwrap().unwrap();
        assert!(a.searched);
        let mem = memory.clone().unwrap();
        assert_eq!((mem.n, &mem.theta), (12, &a.theta));
        let b = s
            .fit_with_memory(&x[..11], &y[..11], 1, &mut memory)
            .unwrap()
            .unwrap();
        assert!(b.searched, "fewer points than at the last search");
        let mut memory = Some(mem.clone());
        let c = s.fit_with_memory(&x, &y, 1, &mut memory).unwrap().unwrap();
        assert!(!c.searched);
        assert_eq!(c.theta, mem.theta);
        assert_eq!(c.model.correlation, mem.correlation);
        assert_eq!(memory, Some(mem));
    }

    /// The family choice is the likelihood's: the returned ψ is the lower of the two
    /// single-family fits, for a smooth function and for one with kinks, and each family
    /// wins once.
    #[test]
    fn the_most_likely_correlation_family_is_chosen() {
        // No capping: it would put a kink into the smooth function.
        let single = |c: Correlation| SurrogateSettings {
            correlation: c,
            alternative_correlations: Vec::new(),
            y_transform: YTransform::None,
            ..SurrogateSettings::default()
        };
        let both = SurrogateSettings {
            alternative_correlations: vec![Correlation::Matern52],
            ..single(Correlation::Gauss)
        };
        let x: Vec<Vec<f64>> = (0..40)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034) % 1.0, (t * 0.414_214 + 0.1) % 1.0]
            })
            .collect();
        let smooth: Vec<f64> = x.iter().map(|r| (r[0] + 0.5 * r[1]).sin()).collect();
        let rough: Vec<f64> = x
            .iter()
            .map(|r| (r[0] - 0.5).abs() + (r[1] - 0.3).abs())
            .collect();
        let mut winners = Vec::new();
        for y in [&smooth, &rough] {
            let g = single(Correlation::Gauss).fit(&x, y, 1).unwrap().unwrap();
            let m = single(Correlation::Matern52)
                .fit(&x, y, 1)
                .unwrap()
                .unwrap();
            let chosen = both.fit(&x, y, 1).unwrap().unwrap();
            assert_eq!(chosen.psi, g.psi.min(m.psi));
            let expected = if m.psi < g.psi {
                Correlation::Matern52
            } else {
                Correlation::Gauss
            };
            assert_eq!(chosen.model.correlation, expected);
            winners.push(expected);
        }
        assert_eq!(winners, [Correlation::Gauss, Correlation::Matern52]);
    }

    #[test]
    fn median_cap_and_log() {
        let y = [5.0, 1.0, 100.0, 3.0];
        assert_eq!(YTransform::MedianCap.apply(&y), vec![4.0, 1.0, 4.0, 3.0]);
        assert_eq!(
            YTransform::MedianCap.apply(&[3.0, 1.0, 2.0]),
            vec![2.0, 1.0, 2.0]
        );
        let l = YTransform::Log.apply(&y);
        assert_eq!(l[1], 0.0);
        assert!(l[2] > l[0] && l[0] > l[3]);
        assert_eq!(YTransform::None.apply(&y), y.to_vec());
    }

    /// A believer refit (pending points added at the model's own prediction, same theta) keeps
    /// the base model's noise variances on its rows: the mean at the noisy sites stays the
    /// smoothed one instead of snapping back to the noisy values; without `replicate_noise`
    /// the variances are ignored and the model interpolates.
    #[test]
    fn a_believer_refit_keeps_the_noise_of_the_observed_rows() {
        let x: Vec<Vec<f64>> = (0..30)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034) % 1.0, (t * 0.414_214 + 0.05) % 1.0]
            })
            .collect();
        let y: Vec<f64> = x
            .iter()
            .enumerate()
            .map(|(i, r)| (3.0 * r[0]).sin() + r[1] + if i % 2 == 0 { 0.2 } else { -0.2 })
            .collect();
        let var = vec![0.04; 30];
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            alternative_correlations: Vec::new(),
            replicate_noise: true,
            ..SurrogateSettings::default()
        };
        let base = settings
            .fit_with_noise(&x, &y, Some(&var), 1)
            .unwrap()
            .unwrap();
        let at_sites = base.mean_at(&x);
        let gap = |a: &[f64]| a.iter().zip(&y).map(|(p, q)| (p - q).abs()).sum::<f64>() / 30.0;
        assert!(
            gap(&at_sites) > 0.1,
            "the base model smooths: {}",
            gap(&at_sites)
        );
        let pending = vec![0.33, 0.77];
        let mut bx = x.clone();
        bx.push(pending.clone());
        let mut by = y.clone();
        by.push(base.model.predict(&pending));
        let refit = settings.refit_with(&base, &bx, &by).unwrap();
        let after = refit.mean_at(&x);
        let moved = after
            .iter()
            .zip(&at_sites)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            moved < 0.02,
            "the believer moved the smoothed means by {moved}"
        );
        let off = SurrogateSettings {
            replicate_noise: false,
            ..settings
        };
        let plain = off.fit_with_noise(&x, &y, Some(&var), 1).unwrap().unwrap();
        assert!(plain.y_var.is_none());
        assert!(
            gap(&plain.mean_at(&x)) < 1e-3,
            "{}",
            gap(&plain.mean_at(&x))
        );
    }

    /// Values with their noise variances (means of replicates): the model smooths them, and
    /// `mean_at` at the evaluated points is nearer the truth than the values; without the
    /// variances it returns the values (interpolation, to the default jitter).
    #[test]
    fn noise_variances_make_the_mean_at_the_points_smooth() {
        let x: Vec<Vec<f64>> = (0..30)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034) % 1.0, (t * 0.414_214 + 0.05) % 1.0]
            })
            .collect();
        let truth: Vec<f64> = x.iter().map(|r| (3.0 * r[0]).sin() + r[1]).collect();
        let y: Vec<f64> = truth
            .iter()
            .enumerate()
            .map(|(i, t)| t + if i % 2 == 0 { 0.2 } else { -0.2 })
            .collect();
        let settings = SurrogateSettings {
            y_transform: YTransform::None,
            alternative_correlations: Vec::new(),
            replicate_noise: true,
            ..SurrogateSettings::default()
        };
        let rmse = |a: &[f64], b: &[f64]| {
            (a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
        };
        let var = vec![0.04; 30];
        let noisy = settings
            .fit_with_memory_and_noise(&x, &y, Some(&var), 1, &mut None)
            .unwrap()
            .unwrap();
        let smoothed = noisy.mean_at(&x);
        assert!(
            rmse(&smoothed, &truth) < 0.6 * rmse(&y, &truth),
            "{}",
            rmse(&smoothed, &truth)
        );
        let plain = settings
            .fit_with_memory(&x, &y, 1, &mut None)
            .unwrap()
            .unwrap();
        assert!(rmse(&plain.mean_at(&x), &y) < 1e-3);
    }
}
