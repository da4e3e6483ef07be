//! Fitting a DACE kriging model: normalisation, generalised least squares, the likelihood
//! objective ψ(θ) and its minimisation.
//!
//! Notation follows the DACE report (Lophaven, Nielsen & Søndergaard 2002, eqs. 3.9–3.11 and
//! section 5): with the correlation matrix `R = C Cᵀ` (Cholesky, C lower), `F̃ = C⁻¹F = QG`
//! (economy QR), `β = G⁻¹Qᵀ C⁻¹Y`, `ρ = C⁻¹Y − F̃β`, `σ² = ‖ρ‖²/m`, and the objective
//! `ψ(θ) = σ²·det(R)^(1/m)`, which is a monotone transform of the profile likelihood.
//!
//! The [`Likelihood`] workspace holds every buffer the objective needs, allocated once per
//! training set, so the ~50 evaluations of a theta search allocate nothing.

use super::boxmin::{boxmin, Objective, Step};
use super::concurrent::with_paired_psi;
use super::correlation::Correlation;
use super::model::KrigingModel;
use super::regression::Regression;
use super::KrigingError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{MatMut, MatRef, Par};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// The diagonal regularisation of DACE: `R + (10 + m)·eps·I`.
pub fn dace_nugget(m: usize) -> f64 {
    (10.0 + m as f64) * f64::EPSILON
}

/// How the diagonal of R is regularised beyond DACE's `(10+m)·eps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Nugget {
    /// Exactly DACE: interpolation, `(10+m)·eps` only.
    Dace,
    /// A fixed extra nugget (in units of the normalised process variance), for noisy data.
    Fixed { value: f64 },
    /// The nugget is a parameter of the likelihood, searched with theta within the bounds.
    /// With `scan`, 13 log-spaced values are tried first and boxmin starts from the best (for
    /// noisy data, where the nugget may be anywhere in the range); without it boxmin refines
    /// `initial` locally (a small jitter the likelihood adjusts, as the strategies use).
    Fitted {
        initial: f64,
        lower: f64,
        upper: f64,
        scan: bool,
    },
}

/// Which model to fit: trend, correlation family and nugget.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KrigingSpec {
    pub regression: Regression,
    pub correlation: Correlation,
    pub nugget: Nugget,
}

impl Default for KrigingSpec {
    fn default() -> Self {
        KrigingSpec {
            regression: Regression::Constant,
            correlation: Correlation::Gauss,
            nugget: Nugget::Dace,
        }
    }
}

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

/// Training data after DACE's normalisation (zero mean, unit n−1 standard deviation; a zero
/// spread is replaced by 1), with the validation DACE performs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainingSet {
    pub n: usize,
    pub dim: usize,
    /// Normalised sites, row-major n×dim.
    pub s: Vec<f64>,
    /// Normalised responses.
    pub y: Vec<f64>,
    pub mean_x: Vec<f64>,
    pub std_x: Vec<f64>,
    pub mean_y: f64,
    pub std_y: f64,
}

impl TrainingSet {
    /// `x` is row-major n×dim in user units, `y` has n values.
    pub fn new(x: &[f64], y: &[f64], dim: usize) -> Result<Self, KrigingError> {
        let n = y.len();
        if dim == 0 {
            return Err(KrigingError::Input("the sites have no coordinates".into()));
        }
        if x.len() != n * dim {
            return Err(KrigingError::Input(format!(
                "{} coordinates given for {n} sites of dimension {dim}",
                x.len()
            )));
        }
        if n < 2 {
            return Err(KrigingError::TooFewSites { n, needed: 2 });
        }
        for (i, v) in x.iter().enumerate() {
            if !v.is_finite() {
                return Err(KrigingError::NonFinite {
                    row: i / dim,
                    column: Some(i % dim),
                });
            }
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(KrigingError::NonFinite {
                row: i,
                column: None,
            });
        }
        let mut mean_x = Vec::with_capacity(dim);
        let mut std_x = Vec::with_capacity(dim);
        for k in 0..dim {
            let (m, sd) = mean_std((0..n).map(|i| x[i * dim + k]))
                .ok_or(KrigingError::Overflow { column: Some(k) })?;
            mean_x.push(m);
            std_x.push(sd);
        }
        let (mean_y, std_y) =
            mean_std(y.iter().copied()).ok_or(KrigingError::Overflow { column: None })?;
        let mut s = vec![0.0; n * dim];
        for i in 0..n {
            for k in 0..dim {
                s[i * dim + k] = (x[i * dim + k] - mean_x[k]) / std_x[k];
            }
        }
        let yn = y.iter().map(|v| (v - mean_y) / std_y).collect();
        Ok(TrainingSet {
            n,
            dim,
            s,
            y: yn,
            mean_x,
            std_x,
            mean_y,
            std_y,
        })
    }

    pub fn site(&self, i: usize) -> &[f64] {
        &self.s[i * self.dim..(i + 1) * self.dim]
    }
}

/// Mean and n−1 standard deviation; a zero spread becomes 1, as in DACE. `None` when either
/// overflows (values near the largest double), which no rescaling inside the fit can repair.
fn mean_std(values: impl Iterator<Item = f64> + Clone) -> Option<(f64, f64)> {
    let n = values.clone().count() as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = values.map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    let sd = var.sqrt();
    if !(mean.is_finite() && sd.is_finite()) {
        return None;
    }
    Some((mean, if sd > 0.0 { sd } else { 1.0 }))
}

/// The pieces of a GLS fit at one theta: everything the predictor needs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct GlsFit {
    /// Cholesky factor of R, column-major n×n (lower triangle meaningful).
    pub c: Vec<f64>,
    /// `F̃ = C⁻¹F`, column-major n×p.
    pub ft: Vec<f64>,
    /// Upper-triangular G of `F̃ = QG`, column-major p×p.
    pub g: Vec<f64>,
    pub beta: Vec<f64>,
    /// `γ = R⁻¹(Y − Fβ)` (normalised units).
    pub gamma: Vec<f64>,
    /// `σ²` in normalised units.
    pub sigma2: f64,
    pub psi: f64,
    pub log_det_r: f64,
}

/// Why the objective has no value at some theta (DACE returns `+inf` there).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ObjectiveFailure {
    /// R is not positive definite (its Cholesky failed at this pivot).
    NotPositiveDefinite { pivot: usize },
    /// `F̃` is too ill-conditioned (rcond(G) < 1e-10) although F itself is fine.
    IllConditionedFt,
}

/// Workspace for evaluating ψ at many thetas on one training set without allocating.
pub struct Likelihood<'a> {
    data: &'a TrainingSet,
    spec: KrigingSpec,
    n_pairs: usize,
    /// Normalised differences of every pair (k < l), input-major: `diffs[j·n_pairs + q]` is
    /// input j of pair q, so the correlation loops run over contiguous memory. Computed at the
    /// second evaluation: a fit at a fixed theta (the optimizer's refit at every step) has one,
    /// which fills R from the sites directly and saves the n(n−1)/2·d array.
    diffs: Vec<f64>,
    /// The normalised sites input-major (`sites_t[j·n + i]`), for the first evaluation's fill.
    sites_t: Vec<f64>,
    /// F, column-major n×p.
    f: Vec<f64>,
    p: usize,
    corr: Vec<f64>,
    r: Vec<f64>,
    /// `[F̃ Ỹ]`, column-major n×(p+1).
    fy: Vec<f64>,
    qr: Vec<f64>,
    qty: Vec<f64>,
    g: Vec<f64>,
    beta: Vec<f64>,
    rho: Vec<f64>,
    chol_mem: MemBuffer,
    /// Condition of F (1-norm estimate from its QR), computed only if needed.
    f_rcond: Option<f64>,
    pub evaluations: usize,
}

impl<'a> Likelihood<'a> {
    pub fn new(data: &'a TrainingSet, spec: &KrigingSpec) -> Result<Self, KrigingError> {
        let (n, dim) = (data.n, data.dim);
        let p = spec.regression.n_terms(dim);
        if p > n {
            return Err(KrigingError::TooFewSites { n, needed: p });
        }
        if let Some((first, second)) = first_duplicate_pair(data) {
            return Err(KrigingError::DuplicateSites { first, second });
        }
        let n_pairs = n * (n - 1) / 2;
        let sites_t: Vec<f64> = (0..dim)
            .flat_map(|j| (0..n).map(move |i| data.s[i * dim + j]))
            .collect();
        let mut f = vec![0.0; n * p];
        let mut row = vec![0.0; p];
        for i in 0..n {
            spec.regression.eval(data.site(i), &mut row);
            for q in 0..p {
                f[q * n + i] = row[q];
            }
        }
        let chol_mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(
            n,
            Par::Seq,
            Default::default(),
        ));
        Ok(Likelihood {
            data,
            spec: spec.clone(),
            n_pairs,
            diffs: Vec::new(),
            f,
            p,
            corr: Vec::new(),
            sites_t,
            r: zeroed(n.checked_mul(n), n, "the correlation matrix")?,
            fy: vec![0.0; n * (p + 1)],
            qr: vec![0.0; n * p],
            qty: vec![0.0; n],
            g: vec![0.0; p * p],
            beta: vec![0.0; p],
            rho: vec![0.0; n],
            chol_mem,
            f_rcond: None,
            evaluations: 0,
        })
    }

    pub fn n_terms(&self) -> usize {
        self.p
    }

    /// The number of searched parameters: the correlation's, plus one for a fitted nugget.
    pub fn n_search_params(&self) -> usize {
        self.spec.correlation.n_params(self.data.dim)
            + usize::from(matches!(self.spec.nugget, Nugget::Fitted { .. }))
    }

    /// Splits a search vector into (theta, extra nugget).
    fn split<'b>(&self, params: &'b [f64]) -> (&'b [f64], f64) {
        match self.spec.nugget {
            Nugget::Dace => (params, 0.0),
            Nugget::Fixed { value } => (params, value),
            Nugget::Fitted { .. } => {
                let (t, nu) = params.split_at(params.len() - 1);
                (t, nu[0])
            }
        }
    }

    /// ψ at `params` (theta, then the nugget when it is fitted), or `+inf` where undefined.
    pub fn psi(&mut self, params: &[f64]) -> Result<f64, KrigingError> {
        match self.evaluate(params)? {
            Ok(psi) => Ok(psi),
            Err(_) => Ok(f64::INFINITY),
        }
    }

    /// Evaluates the GLS solution at `params`, leaving C, F̃, G, β and ρ in the workspace.
    /// The outer error is fatal (a badly conditioned F, which no theta fixes); the inner one is
    /// DACE's "objective is infinite here".
    fn evaluate(&mut self, params: &[f64]) -> Result<Result<f64, ObjectiveFailure>, KrigingError> {
        self.evaluations += 1;
        let (n, p, dim) = (self.data.n, self.p, self.data.dim);
        let (theta, extra) = self.split(params);
        let corr_model = self.spec.correlation;

        // R: pair correlations into the strict lower triangle, 1 + nugget on the diagonal.
        let mu = dace_nugget(n) + extra;
        if self.diffs.is_empty() && self.evaluations == 1 {
            // Column k straight from the sites. The fill sees x_k − x_l here and 0 − (x_k − x_l)
            // from the pair array below; every family is even in the difference, so R is the
            // same to the bit either way.
            let sites_t = &self.sites_t;
            for k in 0..n {
                let col = &mut self.r[k * n + k..(k + 1) * n];
                col[0] = 1.0 + mu;
                corr_model.fill_columns(theta, dim, &mut col[1..], |j| {
                    (sites_t[j * n + k], &sites_t[j * n + k + 1..(j + 1) * n])
                });
            }
        } else {
            // One fill over all pairs (long runs keep the fill's SIMD blocks full), then a
            // copy per column: the pairs (k, l > k) are consecutive for each k.
            if self.diffs.is_empty() {
                self.corr = zeroed(Some(self.n_pairs), n, "the pair correlations")?;
                self.diffs = zeroed(self.n_pairs.checked_mul(dim), n, "the pair differences")?;
                pair_differences(&self.sites_t, n, &mut self.diffs);
            }
            let (diffs, n_pairs) = (&self.diffs, self.n_pairs);
            corr_model.fill_columns(theta, dim, &mut self.corr, |j| {
                (0.0, &diffs[j * n_pairs..(j + 1) * n_pairs])
            });
            let mut q = 0;
            for k in 0..n {
                let len = n - k - 1;
                let col = &mut self.r[k * n + k..(k + 1) * n];
                col[0] = 1.0 + mu;
                col[1..].copy_from_slice(&self.corr[q..q + len]);
                q += len;
            }
            debug_assert_eq!(q, self.n_pairs);
        }

        let stack = MemStack::new(&mut self.chol_mem);
        let r_mat = MatMut::from_column_major_slice_mut(&mut self.r, n, n);
        if let Err(faer::linalg::cholesky::llt::factor::LltError::NonPositivePivot { index }) =
            cholesky_in_place(
                r_mat,
                Default::default(),
                Par::Seq,
                stack,
                Default::default(),
            )
        {
            return Ok(Err(ObjectiveFailure::NotPositiveDefinite { pivot: index }));
        }
        let c = MatRef::from_column_major_slice(&self.r, n, n);

        // [F̃ Ỹ] = C⁻¹[F Y], one triangular solve for both.
        self.fy[..n * p].copy_from_slice(&self.f);
        self.fy[n * p..].copy_from_slice(&self.data.y);
        solve_lower_triangular_in_place(
            c,
            MatMut::from_column_major_slice_mut(&mut self.fy, n, p + 1),
            Par::Seq,
        );
        let (ft, yt) = self.fy.split_at(n * p);

        // Economy QR of F̃ (Householder), applied to Ỹ at the same time.
        self.qr.copy_from_slice(ft);
        self.qty.copy_from_slice(yt);
        householder_qr(&mut self.qr, n, p, &mut self.qty);
        for j in 0..p {
            for i in 0..p {
                self.g[j * p + i] = if i <= j { self.qr[j * n + i] } else { 0.0 };
            }
        }
        if rcond_upper(&self.g, p) < 1e-10 {
            if self.f_rcond_value() < 1e-15 {
                return Err(KrigingError::IllConditionedRegression);
            }
            return Ok(Err(ObjectiveFailure::IllConditionedFt));
        }
        // β = G⁻¹ (QᵀỸ)[0..p]
        for i in (0..p).rev() {
            let mut s = self.qty[i];
            for j in i + 1..p {
                s -= self.g[j * p + i] * self.beta[j];
            }
            self.beta[i] = s / self.g[i * p + i];
        }
        // ρ = Ỹ − F̃β, σ² = ‖ρ‖²/m, ψ = σ²·Π diag(C)^(2/m) (DACE's own arithmetic).
        let mut ss = 0.0;
        let (ft, yt) = self.fy.split_at(n * p);
        for i in 0..n {
            let mut v = yt[i];
            for j in 0..p {
                v -= ft[j * n + i] * self.beta[j];
            }
            self.rho[i] = v;
            ss += v * v;
        }
        let sigma2 = ss / n as f64;
        Ok(Ok(sigma2 * det_root(&self.r, n)))
    }

    fn f_rcond_value(&mut self) -> f64 {
        if let Some(v) = self.f_rcond {
            return v;
        }
        let (n, p) = (self.data.n, self.p);
        let mut qr = self.f.clone();
        let mut dummy = vec![0.0; n];
        householder_qr(&mut qr, n, p, &mut dummy);
        let mut g = vec![0.0; p * p];
        for j in 0..p {
            for i in 0..=j {
                g[j * p + i] = qr[j * n + i];
            }
        }
        let v = rcond_upper(&g, p);
        self.f_rcond = Some(v);
        v
    }

    /// The full GLS fit at `params`, for the predictor. Consumes the workspace: its factor of
    /// R and its F̃ become the fit's, instead of n² + n·p values copied.
    pub fn into_gls(mut self, params: &[f64]) -> Result<GlsFit, KrigingError> {
        let psi = match self.evaluate(params)? {
            Ok(psi) => psi,
            Err(ObjectiveFailure::NotPositiveDefinite { pivot }) => {
                return Err(KrigingError::NotPositiveDefinite {
                    theta: params.to_vec(),
                    pivot,
                })
            }
            Err(ObjectiveFailure::IllConditionedFt) => {
                return Err(KrigingError::IllConditionedFt {
                    theta: params.to_vec(),
                })
            }
        };
        let n = self.data.n;
        // γ = ρᵀC⁻¹, i.e. solve Cᵀγ = ρ.
        let mut gamma = self.rho.clone();
        let c = MatRef::from_column_major_slice(&self.r, n, n);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(
            c.transpose(),
            MatMut::from_column_major_slice_mut(&mut gamma, n, 1),
            Par::Seq,
        );
        let log_det_r = 2.0 * (0..n).map(|i| self.r[i * n + i].ln()).sum::<f64>();
        let mut cmat = std::mem::take(&mut self.r);
        // Keep only the lower triangle so the stored factor is unambiguous.
        for j in 0..n {
            for i in 0..j {
                cmat[j * n + i] = 0.0;
            }
        }
        Ok(GlsFit {
            c: cmat,
            ft: {
                self.fy.truncate(n * self.p);
                self.fy
            },
            g: self.g,
            beta: self.beta,
            gamma,
            sigma2: psi_sigma2(&self.rho),
            psi,
            log_det_r,
        })
    }
}

fn psi_sigma2(rho: &[f64]) -> f64 {
    rho.iter().map(|v| v * v).sum::<f64>() / rho.len() as f64
}

/// In-place Householder QR of the column-major n×p matrix `a` (n ≥ p). On return the upper
/// triangle holds G (up to the signs of its rows, which no quantity of the model depends on);
/// `b` is overwritten by Qᵀb.
fn householder_qr(a: &mut [f64], n: usize, p: usize, b: &mut [f64]) {
    for k in 0..p {
        let col = &a[k * n..(k + 1) * n];
        let norm = col[k..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if col[k] > 0.0 { -norm } else { norm };
        // v = x − αe₁, stored in place below the diagonal; vᵀv = 2(norm² − α x_k).
        let vk = col[k] - alpha;
        let vtv = 2.0 * (norm * norm - alpha * col[k]);
        a[k * n + k] = vk;
        let apply = |target: &mut [f64], v: &[f64]| {
            let s: f64 = v[k..].iter().zip(&target[k..]).map(|(x, y)| x * y).sum();
            let scale = 2.0 * s / vtv;
            for i in k..n {
                target[i] -= scale * v[i];
            }
        };
        let (head, tail) = a.split_at_mut((k + 1) * n);
        let v = &head[k * n..];
        for j in 0..p - k - 1 {
            apply(&mut tail[j * n..(j + 1) * n], v);
        }
        apply(b, v);
        a[k * n + k] = alpha;
        for i in k + 1..n {
            a[k * n + i] = 0.0;
        }
    }
}

/// Reciprocal 1-norm condition number of an upper-triangular p×p matrix (column-major),
/// computed exactly (p is small). Stands in for Matlab's `rcond` estimate in DACE's test.
fn rcond_upper(g: &[f64], p: usize) -> f64 {
    let norm1 = |m: &[f64]| {
        (0..p)
            .map(|j| (0..p).map(|i| m[j * p + i].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    if (0..p).any(|i| g[i * p + i] == 0.0) {
        return 0.0;
    }
    // Inverse by back substitution, column by column.
    let mut inv = vec![0.0; p * p];
    for c in 0..p {
        for i in (0..=c).rev() {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for j in i + 1..=c {
                s -= g[j * p + i] * inv[c * p + j];
            }
            inv[c * p + i] = s / g[i * p + i];
        }
    }
    let v = 1.0 / (norm1(g) * norm1(&inv));
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// The largest exponent of the `expg` family, `exp(−θ|d|^p)`: for p > 2 it is not a valid
/// correlation (DACE's `correxpg` requires 0 < p ≤ 2).
pub const EXPG_MAX_POWER: f64 = 2.0;

/// The first pair (k < l, in the order k then l) of identical sites, which would make R
/// singular whatever theta is.
fn first_duplicate_pair(data: &TrainingSet) -> Option<(usize, usize)> {
    let n = data.n;
    (0..n).find_map(|k| {
        let a = data.site(k);
        (k + 1..n).find(|&l| data.site(l) == a).map(|l| (k, l))
    })
}

/// The differences of every pair of sites (k < l), input-major, from input-major sites: row j
/// of `diffs` gets `x_kj − x_lj` for the pairs in the order (0,1), (0,2), …, (1,2), ….
fn pair_differences(sites_t: &[f64], n: usize, diffs: &mut [f64]) {
    let mut q = 0;
    for col in sites_t.chunks_exact(n) {
        for (k, &a) in col.iter().enumerate() {
            for (d, &b) in diffs[q..].iter_mut().zip(&col[k + 1..]) {
                *d = a - b;
            }
            q += n - k - 1;
        }
    }
}

/// `len` zeros, or an error that says how much memory `n` sites need for `what` (instead of
/// the abort of a failed allocation: `len` grows with n², and n comes from the user's file).
fn zeroed(len: Option<usize>, n: usize, what: &str) -> Result<Vec<f64>, KrigingError> {
    let too_large = |len: Option<usize>| {
        let gb = len.map_or(f64::INFINITY, |l| l as f64 * 8.0 / 1e9);
        KrigingError::Input(format!(
            "{n} training sites need {gb:.1} GB for {what}, more memory than is available"
        ))
    };
    let l = len.ok_or_else(|| too_large(len))?;
    let mut v = Vec::new();
    v.try_reserve_exact(l).map_err(|_| too_large(len))?;
    v.resize(l, 0.0);
    Ok(v)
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

/// `det(R)^(1/m) = Π diag(C)^(2/m)` from the Cholesky factor (column-major n×n). DACE raises
/// each diagonal element to the power; here the product is formed first, with its power of two
/// taken out every 16 factors so it can neither underflow nor overflow (C's diagonal lies in
/// [√(10+m)ε, √2] for every nugget krigopt allows), and raised once: two `powf` instead of n,
/// a few per cent of a ψ evaluation, with the same value to rounding.
fn det_root(c: &[f64], n: usize) -> f64 {
    let e = 2.0 / n as f64;
    let mut mantissa = 1.0f64;
    let mut exponent = 0i64;
    for i in 0..n {
        mantissa *= c[i * n + i];
        if i % 16 == 15 || i == n - 1 {
            if !mantissa.is_normal() {
                // Outside the documented range: DACE's order of operations.
                return (0..n).map(|i| c[i * n + i].powf(e)).product();
            }
            let bits = mantissa.to_bits();
            exponent += ((bits >> 52) & 0x7ff) as i64 - 1023;
            mantissa = f64::from_bits((bits & !(0x7ff << 52)) | (1023 << 52));
        }
    }
    mantissa.powf(e) * (exponent as f64 * e).exp2()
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
    fn det_root_equals_the_product_of_powers() {
        // Diagonals across the whole range C can have, including long runs of tiny pivots
        // whose plain product would underflow.
        for (n, lo, hi) in [
            (1, 0.5f64, 0.5f64),
            (7, 0.3, 1.2),
            (150, 1e-7, 1.4),
            (400, 1e-7, 1e-6),
        ] {
            let mut c = vec![0.0f64; n * n];
            for i in 0..n {
                let t = (i as f64 * 0.618_034).fract();
                c[i * n + i] = lo * (hi / lo).powf(t);
            }
            let e = 2.0 / n as f64;
            let direct: f64 = (0..n).map(|i| c[i * n + i].powf(e)).product();
            let got = det_root(&c, n);
            assert!(
                (got - direct).abs() <= 1e-13 * direct,
                "n {n}: {got} vs {direct}"
            );
        }
    }

    #[test]
    fn householder_qr_reproduces_the_matrix() {
        let (n, p) = (5, 3);
        let a: Vec<f64> = (0..n * p)
            .map(|i| ((i * 7 + 3) % 11) as f64 - 4.5)
            .collect();
        let mut qr = a.clone();
        let mut b: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let b0 = b.clone();
        householder_qr(&mut qr, n, p, &mut b);
        // GᵀG = AᵀA (Q orthogonal), and ‖Qᵀb‖ = ‖b‖.
        for i in 0..p {
            for j in 0..p {
                let ata: f64 = (0..n).map(|k| a[i * n + k] * a[j * n + k]).sum();
                let gtg: f64 = (0..=i.min(j)).map(|k| qr[i * n + k] * qr[j * n + k]).sum();
                assert!((ata - gtg).abs() < 1e-12, "{i},{j}: {ata} vs {gtg}");
            }
        }
        let nb: f64 = b.iter().map(|v| v * v).sum();
        let nb0: f64 = b0.iter().map(|v| v * v).sum();
        assert!((nb - nb0).abs() < 1e-12);
    }

    #[test]
    fn rcond_of_identity_and_singular() {
        assert_eq!(rcond_upper(&[1.0, 0.0, 0.0, 1.0], 2), 1.0);
        assert_eq!(rcond_upper(&[1.0, 0.0, 1.0, 0.0], 2), 0.0);
        let v = rcond_upper(&[1.0, 0.0, 0.0, 1e-12], 2);
        assert!(v < 1e-10);
    }

    #[test]
    fn normalisation_uses_n_minus_one_and_unit_spread_for_constants() {
        let x = [1.0, 5.0, 2.0, 5.0, 3.0, 5.0];
        let y = [1.0, 2.0, 4.0];
        let t = TrainingSet::new(&x, &y, 2).unwrap();
        assert_eq!(t.mean_x, vec![2.0, 5.0]);
        assert_eq!(t.std_x, vec![1.0, 1.0]);
        let mean: f64 = 7.0 / 3.0;
        let var = ((1.0 - mean).powi(2) + (2.0 - mean).powi(2) + (4.0 - mean).powi(2)) / 2.0;
        assert!((t.std_y - var.sqrt()).abs() < 1e-15);
        assert!((t.mean_y - mean).abs() < 1e-15);
    }

    #[test]
    fn duplicate_sites_and_too_few_rows_are_errors() {
        let x = [0.0, 0.0, 1.0, 1.0, 0.0, 0.0];
        let t = TrainingSet::new(&x, &[1.0, 2.0, 3.0], 2).unwrap();
        let e = Likelihood::new(&t, &KrigingSpec::default()).err().unwrap();
        assert!(matches!(
            e,
            KrigingError::DuplicateSites {
                first: 0,
                second: 2
            }
        ));
        let x = [0.0, 0.0, 1.0, 1.0, 0.5, 0.2];
        let t = TrainingSet::new(&x, &[1.0, 2.0, 3.0], 2).unwrap();
        let spec = KrigingSpec {
            regression: Regression::Quadratic,
            ..Default::default()
        };
        let e = Likelihood::new(&t, &spec).err().unwrap();
        assert!(matches!(e, KrigingError::TooFewSites { n: 3, needed: 6 }));
    }

    #[test]
    fn first_and_later_evaluations_fill_the_same_r() {
        // The first evaluation fills R from the sites, later ones from the pair differences;
        // ψ must not depend on which (the optimizer's refits use the first, searches the rest).
        let dim = 3;
        let x: Vec<f64> = (0..37 * dim)
            .map(|i| ((i as f64 * 0.754_877_666).fract() - 0.3) * 4.0)
            .collect();
        let y: Vec<f64> = (0..37).map(|i| (i as f64 * 0.37).sin()).collect();
        let data = TrainingSet::new(&x, &y, dim).unwrap();
        for corr in [
            Correlation::Exp,
            Correlation::Gauss,
            Correlation::Lin,
            Correlation::Spherical,
            Correlation::Spline,
            Correlation::Cubic,
            Correlation::ExpG,
            Correlation::Matern32,
            Correlation::Matern52,
        ] {
            let spec = KrigingSpec {
                correlation: corr,
                ..Default::default()
            };
            let mut params = vec![0.2, 0.3, 0.25];
            if corr == Correlation::ExpG {
                params.push(1.6);
            }
            let mut lik = Likelihood::new(&data, &spec).unwrap();
            let first = lik.psi(&params).unwrap();
            assert!(
                lik.diffs.is_empty(),
                "{corr}: pairs computed for one evaluation"
            );
            let r_first = lik.r.clone();
            let second = lik.psi(&params).unwrap();
            assert!(
                !lik.diffs.is_empty(),
                "{corr}: second evaluation without pairs"
            );
            assert!(first.is_finite(), "{corr}");
            assert_eq!(
                first.to_bits(),
                second.to_bits(),
                "{corr}: {first} vs {second}"
            );
            let n = data.n;
            let lower_differs = (0..n)
                .flat_map(|j| (j..n).map(move |i| j * n + i))
                .any(|q| r_first[q].to_bits() != lik.r[q].to_bits());
            assert!(!lower_differs, "{corr}: the Cholesky factors differ");
        }
    }

    #[test]
    fn a_non_positive_definite_r_is_an_error_not_a_panic() {
        // The generalised exponential with exponent 3 is not a correlation: on scattered sites
        // the Cholesky factorisation fails. The search treats that as ψ = +inf; the final GLS
        // reports it. (`fit_with` rejects such an exponent before getting here.)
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
        let mut lik = Likelihood::new(&data, &spec).unwrap();
        assert_eq!(lik.psi(&params).unwrap(), f64::INFINITY);
        let e = Likelihood::new(&data, &spec)
            .unwrap()
            .into_gls(&params)
            .expect_err("not positive definite");
        assert!(matches!(e, KrigingError::NotPositiveDefinite { .. }), "{e}");
        assert!(e.to_string().contains("not positive definite"), "{e}");
        let e =
            fit(&data, &spec, &ThetaChoice::Fixed(params.to_vec())).expect_err("exponent rejected");
        assert!(e.to_string().contains("(0, 2]"), "{e}");
    }

    #[test]
    fn overflowing_values_are_an_error() {
        let x = [0.0, 1e308, 1.7e308, 1.0];
        let e = TrainingSet::new(&x, &[1.0, 2.0], 2).expect_err("overflow");
        assert!(
            matches!(e, KrigingError::Overflow { column: Some(0) }),
            "{e}"
        );
        let e = TrainingSet::new(&[0.0, 1.0], &[1e308, 1.5e308], 1).expect_err("overflow");
        assert!(matches!(e, KrigingError::Overflow { column: None }), "{e}");
    }
}
