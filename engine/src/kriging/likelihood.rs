//! The likelihood objective ψ(θ) and the GLS solution at one theta.
//!
//! Notation follows the DACE report (Lophaven, Nielsen & Søndergaard 2002, eqs. 3.9–3.11 and
//! section 5): with the correlation matrix `R = C Cᵀ` (Cholesky, C lower), `F̃ = C⁻¹F = QG`
//! (economy QR), `β = G⁻¹Qᵀ C⁻¹Y`, `ρ = C⁻¹Y − F̃β`, `σ² = ‖ρ‖²/m`, and the objective
//! `ψ(θ) = σ²·det(R)^(1/m)`, which is a monotone transform of the profile likelihood.
//!
//! The [`Likelihood`] workspace holds every buffer the objective needs, allocated once per
//! training set, so the ~50 evaluations of a theta search allocate nothing.

use super::correlation::Correlation;
use super::data::TrainingSet;
use super::linalg::{det_root, householder_qr, rcond_upper};
use super::spec::{dace_nugget, KrigingSpec, Nugget};
use super::sums::slice_sums;
use super::KrigingError;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{cholesky_in_place, cholesky_in_place_scratch};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};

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
    /// The gradient's buffers, allocated at its first evaluation.
    gradient: Option<GradientWork>,
    /// ψ at `held_params` when the buffers hold that evaluation's factor and GLS solution
    /// (the latest evaluation, when it had a value): the gradient there and the final GLS fit
    /// need no second factorisation.
    held: Option<f64>,
    held_params: Vec<f64>,
    /// Fill R from the sites at every evaluation, never allocating the pair array (a workspace
    /// for a few evaluations, see [`Likelihood::for_a_few_evaluations`]).
    sites_only: bool,
    pub evaluations: usize,
}

/// What [`Likelihood::log_psi_and_gradient`] needs beyond ψ: `R⁻¹` (lower triangle,
/// column-major n×n), `γ = R⁻¹(Y − Fβ)`, one weight per pair, and faer's scratch space.
struct GradientWork {
    r_inv: Vec<f64>,
    gamma: Vec<f64>,
    weights: Vec<f64>,
    /// The weights times the pair correlations (scratch of [`pair_gradient`]).
    weighted: Vec<f64>,
    mem: MemBuffer,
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
            gradient: None,
            held: None,
            held_params: Vec::new(),
            sites_only: false,
            evaluations: 0,
        })
    }

    /// A workspace for a few ψ evaluations (without gradient), as the screening's helper thread
    /// does: R is filled from the sites every time, as at a first evaluation, so the n(n−1)/2·d
    /// pair differences (megabytes at n = 300) are neither allocated nor computed. The values
    /// are the same to the bit.
    pub fn for_a_few_evaluations(
        data: &'a TrainingSet,
        spec: &KrigingSpec,
    ) -> Result<Self, KrigingError> {
        let mut lik = Likelihood::new(data, spec)?;
        lik.sites_only = true;
        Ok(lik)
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
    pub(super) fn split<'b>(&self, params: &'b [f64]) -> (&'b [f64], f64) {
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
        let result = self.evaluate_here(params);
        self.held = match result {
            Ok(Ok(psi)) => {
                self.held_params.clear();
                self.held_params.extend_from_slice(params);
                Some(psi)
            }
            _ => None,
        };
        result
    }

    /// [`Likelihood::evaluate`] without the bookkeeping of what the buffers hold.
    fn evaluate_here(
        &mut self,
        params: &[f64],
    ) -> Result<Result<f64, ObjectiveFailure>, KrigingError> {
        self.evaluations += 1;
        let (n, p, dim) = (self.data.n, self.p, self.data.dim);
        let (theta, extra) = self.split(params);
        let corr_model = self.spec.correlation;

        // R: pair correlations into the strict lower triangle, 1 + nugget on the diagonal
        // (per site, when the data carry noise variances: the nugget is then their floor).
        let mu = dace_nugget(n) + extra;
        let data: &'a TrainingSet = self.data;
        let noise = &data.noise;
        let diagonal = |k: usize| match noise.get(k) {
            None => 1.0 + mu,
            Some(&v) => 1.0 + (dace_nugget(n) + extra.max(v)),
        };
        if self.diffs.is_empty() && (self.evaluations == 1 || self.sites_only) {
            // Column k straight from the sites. The fill sees x_k − x_l here and 0 − (x_k − x_l)
            // from the pair array below; every family is even in the difference, so R is the
            // same to the bit either way.
            let sites_t = &self.sites_t;
            for k in 0..n {
                let col = &mut self.r[k * n + k..(k + 1) * n];
                col[0] = diagonal(k);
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
                col[0] = diagonal(k);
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

    /// `ln ψ` at `params` and, in `gradient`, its derivatives with respect to the logarithms
    /// of the parameters (each theta, then the nugget when it is fitted); `+inf` where ψ is
    /// undefined (the gradient is then not written).
    ///
    /// With `R` the correlation matrix (nugget and noise on its diagonal), `γ = R⁻¹(Y − Fβ)`
    /// and `σ² = (Y − Fβ)ᵀγ/m`, `ln ψ = ln σ² + ln det R / m` and, for any parameter t of R,
    /// `∂ ln ψ/∂t = (tr(R⁻¹ ∂R/∂t) − γᵀ(∂R/∂t)γ/σ²)/m` (β's own derivative drops out because
    /// β minimises the generalised residual; Mardia & Marshall 1984, Rasmussen & Williams 2006
    /// eq. 5.9 for the same trace form). So the gradient is `Σ_kl W_kl ∂R_kl/∂t / m` with
    /// `W = R⁻¹ − γγᵀ/σ²`: one inverse from the Cholesky factor (about twice the cost of the
    /// factorisation), then one pass over the pairs per parameter. For the product families,
    /// with ξ_j = θ_j|d_j|, `∂R/∂ln θ_j = ξ_j φ'(ξ_j) Π_{i≠j} φ(ξ_i)`, which for the
    /// exponential-type families is `R` times −θ_j d_j² (gauss), −θ_j|d_j| (exp), −θ_j|d_j|^p
    /// (expg; its exponent: −p Σ_j θ_j|d_j|^p ln|d_j|), −a²/(1 + a) (Matérn 3/2, a = √3 ξ) and
    /// −a²(1 + a)/(3 + 3a + a²) (Matérn 5/2, a = √5 ξ). The nugget ν sits on the diagonal where it
    /// is above the site's noise: `∂R_ii/∂ln ν = ν` there.
    pub fn log_psi_and_gradient(
        &mut self,
        params: &[f64],
        gradient: &mut [f64],
    ) -> Result<f64, KrigingError> {
        let value = self.log_psi(params)?;
        if let Some(psi) = self.held {
            self.gradient_here(psi, params, gradient)?;
        }
        Ok(value)
    }

    /// `ln ψ` at `params` as [`Likelihood::log_psi_and_gradient`] gives it, without the
    /// gradient; [`Likelihood::last_gradient`] then gives the gradient there, to the bit the
    /// same, for the cost of the gradient alone. A line search that rejects a trial point
    /// needs no gradient there.
    pub fn log_psi(&mut self, params: &[f64]) -> Result<f64, KrigingError> {
        let (n, dim) = (self.data.n, self.data.dim);
        if self.diffs.is_empty() {
            // The gradient runs over the pairs: take the evaluation's pair path.
            self.corr = zeroed(Some(self.n_pairs), n, "the pair correlations")?;
            self.diffs = zeroed(self.n_pairs.checked_mul(dim), n, "the pair differences")?;
            pair_differences(&self.sites_t, n, &mut self.diffs);
        }
        Ok(match self.evaluate(params)? {
            Ok(psi) => psi.ln(),
            Err(_) => f64::INFINITY,
        })
    }

    /// The gradient of [`Likelihood::log_psi_and_gradient`] at `params`, which must be the
    /// point of the latest evaluation, by [`Likelihood::log_psi`], and have had a value.
    pub fn last_gradient(
        &mut self,
        params: &[f64],
        gradient: &mut [f64],
    ) -> Result<(), KrigingError> {
        match self.held {
            Some(psi) if self.held_params == params && !self.diffs.is_empty() => {
                self.gradient_here(psi, params, gradient)
            }
            _ => Err(KrigingError::Input(
                "the likelihood's gradient was asked for at a point other than the latest \
                 one evaluated"
                    .into(),
            )),
        }
    }

    /// The gradient at `params` from the buffers of their evaluation (ψ = `psi`), on the
    /// pair path.
    fn gradient_here(
        &mut self,
        psi: f64,
        params: &[f64],
        gradient: &mut [f64],
    ) -> Result<(), KrigingError> {
        let (n, dim) = (self.data.n, self.data.dim);
        debug_assert_eq!(gradient.len(), params.len());
        let sigma2 = psi_sigma2(&self.rho);
        if !(psi > 0.0 && psi.is_finite() && sigma2 > 0.0) {
            // A constant y (σ² = 0): every theta is as good.
            gradient.fill(0.0);
            return Ok(());
        }
        if self.gradient.is_none() {
            let mem = MemBuffer::new(
                faer::linalg::cholesky::llt::inverse::inverse_scratch::<f64>(n, Par::Seq),
            );
            self.gradient = Some(GradientWork {
                r_inv: zeroed(n.checked_mul(n), n, "the inverse correlation matrix")?,
                gamma: vec![0.0; n],
                weights: vec![0.0; self.n_pairs],
                weighted: Vec::new(),
                mem,
            });
        }
        let (theta, nugget) = self.split(params);
        let work = self.gradient.as_mut().expect("allocated above");
        let c = MatRef::from_column_major_slice(&self.r, n, n);
        work.gamma.copy_from_slice(&self.rho);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(
            c.transpose(),
            MatMut::from_column_major_slice_mut(&mut work.gamma, n, 1),
            Par::Seq,
        );
        faer::linalg::cholesky::llt::inverse::inverse(
            MatMut::from_column_major_slice_mut(&mut work.r_inv, n, n),
            c,
            Par::Seq,
            MemStack::new(&mut work.mem),
        );
        // Pair weights W_kl (∂R_kl/∂t enters twice, for kl and lk), in the pairs' order.
        let (gamma, r_inv) = (&work.gamma, &work.r_inv);
        let mut rest = &mut work.weights[..];
        for k in 0..n {
            let gk = gamma[k] / sigma2;
            let (row, tail) = rest.split_at_mut(n - k - 1);
            for ((w, &ri), &gl) in row
                .iter_mut()
                .zip(&r_inv[k * n + k + 1..(k + 1) * n])
                .zip(&gamma[k + 1..])
            {
                *w = 2.0 * (ri - gk * gl);
            }
            rest = tail;
        }
        let m = n as f64;
        let n_theta = theta.len();
        pair_gradient(
            self.spec.correlation,
            theta,
            dim,
            &self.diffs,
            &self.corr,
            &work.weights,
            &mut work.weighted,
            &mut gradient[..n_theta],
        );
        for g in gradient[..n_theta].iter_mut() {
            *g /= m;
        }
        if gradient.len() > n_theta {
            let noise = &self.data.noise;
            let trace: f64 = (0..n)
                .filter(|&i| noise.get(i).is_none_or(|&v| nugget >= v))
                .map(|i| r_inv[i * n + i] - gamma[i] * gamma[i] / sigma2)
                .sum();
            gradient[n_theta] = nugget * trace / m;
        }
        Ok(())
    }

    /// The full GLS fit at `params`, for the predictor. Consumes the workspace: its factor of
    /// R and its F̃ become the fit's, instead of n² + n·p values copied.
    pub fn into_gls(mut self, params: &[f64]) -> Result<GlsFit, KrigingError> {
        // The search usually ends on the point it evaluated last: its factor is at hand.
        let held = self.held.filter(|_| self.held_params == params);
        let evaluated = match held {
            Some(psi) => Ok(Ok(psi)),
            None => self.evaluate(params),
        };
        let psi = match evaluated? {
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

/// `Σ_q w_q ∂R_q/∂ln θ_j` over the pairs q for every parameter j of `correlation` (see
/// [`Likelihood::log_psi_and_gradient`]): `diffs` input-major as in the workspace, `corr` the
/// pairs' correlations.
fn pair_gradient(
    correlation: Correlation,
    theta: &[f64],
    dim: usize,
    diffs: &[f64],
    corr: &[f64],
    weights: &[f64],
    weighted: &mut Vec<f64>,
    out: &mut [f64],
) {
    let n_pairs = corr.len();
    let column = |j: usize| &diffs[j * n_pairs..(j + 1) * n_pairs];
    let th = |j: usize| if theta.len() == 1 { theta[0] } else { theta[j] };
    // wr_q = w_q R_q: the exponential-type families' derivative is R times a factor.
    weighted.clear();
    if !correlation.is_compact() {
        weighted.extend(weights.iter().zip(corr).map(|(w, r)| w * r));
    }
    let wr: &[f64] = weighted;
    match correlation {
        Correlation::Gauss | Correlation::Exp => {
            if correlation == Correlation::Gauss {
                slice_sums(diffs, n_pairs, &mut out[..dim], |_, q, d| wr[q] * d * d);
            } else {
                slice_sums(diffs, n_pairs, &mut out[..dim], |_, q, d| wr[q] * d.abs());
            }
            for j in 0..dim {
                out[j] *= -th(j);
            }
        }
        Correlation::ExpG => {
            let p = theta[theta.len() - 1];
            let mut exponent = 0.0;
            for j in 0..dim {
                let t = if theta.len() == 2 { theta[0] } else { theta[j] };
                let (mut s, mut sl) = (0.0, 0.0);
                for (a, d) in wr.iter().zip(column(j)) {
                    let ad = d.abs();
                    if ad > 0.0 {
                        let dp = ad.powf(p);
                        s += a * dp;
                        sl += a * dp * ad.ln();
                    }
                }
                out[j] = -t * s;
                exponent += t * sl;
            }
            out[dim] = -p * exponent;
        }
        Correlation::Matern32 | Correlation::Matern52 => {
            let five_halves = correlation == Correlation::Matern52;
            let c = if five_halves {
                5f64.sqrt()
            } else {
                3f64.sqrt()
            };
            let t: Vec<f64> = (0..dim).map(|j| c * th(j)).collect();
            slice_sums(diffs, n_pairs, &mut out[..dim], |j, q, d| {
                let w = wr[q];
                let a = t[j] * d.abs();
                let h = if five_halves {
                    -a * a * (1.0 + a) / (3.0 + a * (3.0 + a))
                } else {
                    -a * a / (1.0 + a)
                };
                w * h
            });
        }
        _ => {
            // Compact families: a factor may be exactly 0, so no division by it; the product
            // of the other factors from prefix and suffix products.
            out[..dim].fill(0.0);
            let (mut phi, mut prefix, mut dphi) =
                (vec![0.0; dim], vec![0.0; dim + 1], vec![0.0; dim]);
            for q in 0..n_pairs {
                for j in 0..dim {
                    let xi = th(j) * diffs[j * n_pairs + q].abs();
                    phi[j] = correlation.factor(xi);
                    dphi[j] = xi * correlation.factor_derivative(xi);
                }
                prefix[0] = 1.0;
                for j in 0..dim {
                    prefix[j + 1] = prefix[j] * phi[j];
                }
                let mut suffix = 1.0;
                for j in (0..dim).rev() {
                    out[j] += weights[q] * dphi[j] * prefix[j] * suffix;
                    suffix *= phi[j];
                }
            }
        }
    }
}

fn psi_sigma2(rho: &[f64]) -> f64 {
    rho.iter().map(|v| v * v).sum::<f64>() / rho.len() as f64
}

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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kriging::correlation::Correlation;
    use crate::kriging::regression::Regression;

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
    fn a_workspace_for_a_few_evaluations_gives_the_same_values_without_the_pairs() {
        let dim = 4;
        let x: Vec<f64> = (0..33 * dim)
            .map(|i| ((i as f64 * 0.381_966).fract() - 0.5) * 2.0)
            .collect();
        let y: Vec<f64> = (0..33)
            .map(|i| (i as f64 * 0.29).sin() * i as f64)
            .collect();
        let data = TrainingSet::new(&x, &y, dim).unwrap();
        for corr in [Correlation::Gauss, Correlation::Exp, Correlation::Matern32] {
            let spec = KrigingSpec {
                correlation: corr,
                ..Default::default()
            };
            let mut usual = Likelihood::new(&data, &spec).unwrap();
            let mut few = Likelihood::for_a_few_evaluations(&data, &spec).unwrap();
            for k in 0..6 {
                let params: Vec<f64> = (0..dim).map(|j| 0.05 * (1 + k + j) as f64).collect();
                let (a, b) = (usual.psi(&params).unwrap(), few.psi(&params).unwrap());
                assert!(a.is_finite(), "{corr}");
                assert_eq!(a.to_bits(), b.to_bits(), "{corr}, evaluation {k}");
            }
            assert!(!usual.diffs.is_empty() && few.diffs.is_empty(), "{corr}");
        }
    }

    #[test]
    fn the_lazy_gradient_and_the_held_gls_equal_fresh_evaluations_to_the_bit() {
        let dim = 3;
        let x: Vec<f64> = (0..41 * dim)
            .map(|i| ((i as f64 * 0.618_033_988_7).fract() - 0.5) * 3.0)
            .collect();
        let y: Vec<f64> = (0..41)
            .map(|i| (i as f64 * 0.41).cos() + 0.1 * i as f64)
            .collect();
        let data = TrainingSet::new(&x, &y, dim).unwrap();
        for (corr, nugget) in [
            (Correlation::Gauss, Nugget::Dace),
            (Correlation::Matern52, Nugget::Dace),
            (
                Correlation::Gauss,
                Nugget::Fitted {
                    initial: 1e-6,
                    lower: 1e-10,
                    upper: 1.0,
                    scan: false,
                },
            ),
        ] {
            let fitted = matches!(nugget, Nugget::Fitted { .. });
            let spec = KrigingSpec {
                correlation: corr,
                nugget,
                ..Default::default()
            };
            let mut params = vec![0.7, 0.2, 1.3];
            if fitted {
                params.push(1e-4);
            }
            let other: Vec<f64> = params.iter().map(|v| v * 1.5).collect();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            // Eager: value and gradient at once, on a fresh workspace after another point.
            let mut eager = Likelihood::new(&data, &spec).unwrap();
            let mut g_eager = vec![0.0; params.len()];
            eager.psi(&other).unwrap();
            let v_eager = eager.log_psi_and_gradient(&params, &mut g_eager).unwrap();
            // Lazy: the value, then the gradient asked for separately.
            let mut lazy = Likelihood::new(&data, &spec).unwrap();
            let mut g_lazy = vec![f64::NAN; params.len()];
            lazy.psi(&other).unwrap();
            let v_lazy = lazy.log_psi(&params).unwrap();
            lazy.last_gradient(&params, &mut g_lazy).unwrap();
            assert!(v_eager.is_finite(), "{corr}");
            assert_eq!(v_eager.to_bits(), v_lazy.to_bits(), "{corr}");
            assert_eq!(bits(&g_eager), bits(&g_lazy), "{corr}");
            // Not at a point other than the latest.
            assert!(lazy.last_gradient(&other, &mut g_lazy).is_err(), "{corr}");
            // The GLS fit from the held evaluation and from a fresh one.
            let held = lazy.into_gls(&params).unwrap();
            let mut fresh_lik = Likelihood::new(&data, &spec).unwrap();
            fresh_lik.psi(&other).unwrap();
            let fresh = fresh_lik.into_gls(&params).unwrap();
            assert_eq!(bits(&held.c), bits(&fresh.c), "{corr}");
            assert_eq!(bits(&held.ft), bits(&fresh.ft), "{corr}");
            assert_eq!(bits(&held.beta), bits(&fresh.beta), "{corr}");
            assert_eq!(bits(&held.gamma), bits(&fresh.gamma), "{corr}");
            assert_eq!(held.psi.to_bits(), fresh.psi.to_bits(), "{corr}");
            assert_eq!(held.sigma2.to_bits(), fresh.sigma2.to_bits(), "{corr}");
        }
    }

    #[test]
    fn a_non_positive_definite_r_is_an_error_not_a_panic() {
        // The generalised exponential with exponent 3 is not a correlation: on scattered sites
        // the Cholesky factorisation fails. The search treats that as ψ = +inf; the final GLS
        // reports it. (`fit::fit_with` rejects such an exponent before getting here.)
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
    }

    /// Scattered sites in `dim` inputs and a smooth function of them, normalised.
    fn scattered(n: usize, dim: usize) -> TrainingSet {
        let x: Vec<f64> = (0..n * dim)
            .map(|i| ((i as f64 * 0.754_877_666 + 0.1).fract() - 0.3) * 4.0)
            .collect();
        let y: Vec<f64> = x
            .chunks(dim)
            .map(|r| {
                r.iter()
                    .enumerate()
                    .map(|(k, v)| ((k + 1) as f64 * 0.4 * v).sin())
                    .sum()
            })
            .collect();
        TrainingSet::new(&x, &y, dim).unwrap()
    }

    /// Central finite differences of ln ψ in the log-parameters against the analytic gradient.
    fn check_gradient(data: &TrainingSet, spec: &KrigingSpec, params: &[f64], label: &str) {
        let mut lik = Likelihood::new(data, spec).unwrap();
        let mut grad = vec![0.0; params.len()];
        let f = lik.log_psi_and_gradient(params, &mut grad).unwrap();
        assert!(f.is_finite(), "{label}");
        assert!(
            (f - lik.psi(params).unwrap().ln()).abs() < 1e-12,
            "{label}: value"
        );
        for j in 0..params.len() {
            let h: f64 = 1e-5;
            let mut up = params.to_vec();
            let mut down = params.to_vec();
            up[j] *= h.exp();
            down[j] *= (-h).exp();
            let fd = (lik.psi(&up).unwrap().ln() - lik.psi(&down).unwrap().ln()) / (2.0 * h);
            assert!(
                (fd - grad[j]).abs() < 1e-5 * (1.0 + fd.abs()),
                "{label}, parameter {j}: finite differences {fd} vs analytic {}",
                grad[j]
            );
        }
    }

    #[test]
    fn gradient_of_log_psi_matches_finite_differences() {
        let data = scattered(40, 3);
        for corr in Correlation::ALL {
            for regression in [Regression::Constant, Regression::Linear] {
                for nugget in [
                    Nugget::Dace,
                    Nugget::Fitted {
                        initial: 1e-3,
                        lower: 1e-10,
                        upper: 1.0,
                        scan: false,
                    },
                ] {
                    let spec = KrigingSpec {
                        regression,
                        correlation: corr,
                        nugget: nugget.clone(),
                    };
                    // Theta large enough that R is well conditioned (finite differences of a
                    // rounding-dominated ψ mean nothing); compact families: small enough that
                    // most pairs overlap.
                    let mut params = if corr.is_compact() {
                        vec![0.8, 1.1, 0.6]
                    } else if corr == Correlation::Gauss {
                        vec![6.0, 9.0, 4.0]
                    } else {
                        vec![1.3, 2.1, 0.9]
                    };
                    if corr == Correlation::ExpG {
                        params.push(1.6);
                    }
                    if matches!(nugget, Nugget::Fitted { .. }) {
                        params.push(1e-3);
                    }
                    check_gradient(
                        &data,
                        &spec,
                        &params,
                        &format!("{corr} {regression} {nugget:?}"),
                    );
                }
            }
        }
    }

    #[test]
    fn gradient_with_per_site_noise_matches_finite_differences() {
        // Noise above the nugget at some sites and below it at others: the nugget's derivative
        // counts only the sites where it is the floor.
        let data = scattered(30, 2);
        let var: Vec<f64> = (0..30)
            .map(|i| {
                if i % 3 == 0 {
                    0.0
                } else {
                    0.02 * data.std_y.powi(2) * (i % 5) as f64
                }
            })
            .collect();
        let data = data.with_noise_variance(&var).unwrap();
        for corr in [Correlation::Gauss, Correlation::Matern52] {
            let spec = KrigingSpec {
                correlation: corr,
                nugget: Nugget::Fitted {
                    initial: 0.03,
                    lower: 1e-10,
                    upper: 1.0,
                    scan: false,
                },
                ..Default::default()
            };
            check_gradient(
                &data,
                &spec,
                &[0.4, 0.9, 0.03],
                &format!("{corr} with noise"),
            );
        }
    }

    #[test]
    fn zero_noise_is_the_homoscedastic_fit_and_huge_noise_drops_a_site() {
        let data = scattered(25, 2);
        let spec = KrigingSpec::default();
        // Theta large enough that R is well conditioned, so that a 1e-12 weight is one.
        let params = [3.0, 5.0];
        let plain = Likelihood::new(&data, &spec)
            .unwrap()
            .into_gls(&params)
            .unwrap();
        let zero = data.clone().with_noise_variance(&[0.0; 25]).unwrap();
        let same = Likelihood::new(&zero, &spec)
            .unwrap()
            .into_gls(&params)
            .unwrap();
        assert_eq!(plain.psi.to_bits(), same.psi.to_bits());
        assert_eq!(plain.beta, same.beta);
        // A variance 1e12 times y's at site 7: the GLS weights of the other sites are those of
        // the data without site 7 (β to 1e-9), and its γ vanishes.
        let mut var = vec![0.0; 25];
        var[7] = 1e12 * data.std_y.powi(2);
        let noisy = data.clone().with_noise_variance(&var).unwrap();
        let with = Likelihood::new(&noisy, &spec)
            .unwrap()
            .into_gls(&params)
            .unwrap();
        let keep: Vec<usize> = (0..25).filter(|&i| i != 7).collect();
        let x: Vec<f64> = keep
            .iter()
            .flat_map(|&i| data.site(i).iter().map(|v| v * 1.0))
            .collect();
        let y: Vec<f64> = keep.iter().map(|&i| data.y[i]).collect();
        // The same normalised sites and values, without renormalising (mean 0, spread 1 kept).
        let dropped = TrainingSet {
            n: 24,
            s: x,
            y,
            mean_x: vec![0.0; 2],
            std_x: vec![1.0; 2],
            mean_y: 0.0,
            std_y: 1.0,
            ..data.clone()
        };
        let without = Likelihood::new(&dropped, &spec)
            .unwrap()
            .into_gls(&params)
            .unwrap();
        // (1e-6: R's condition number amplifies the 1e-12 weight of the noisy site; a site
        // that still counted would move β by O(1e-2).)
        assert!(
            (with.beta[0] - without.beta[0]).abs() < 1e-6,
            "{:?} vs {:?}",
            with.beta,
            without.beta
        );
        assert!(with.gamma[7].abs() < 1e-9, "{}", with.gamma[7]);
    }
}
