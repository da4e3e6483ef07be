//! The likelihood objective ψ(θ) and the GLS solution at one theta.
//!
//! Notation follows the DACE report (Lophaven, Nielsen & Søndergaard 2002, eqs. 3.9–3.11 and
//! section 5): with the correlation matrix `R = C Cᵀ` (Cholesky, C lower), `F̃ = C⁻¹F = QG`
//! (economy QR), `β = G⁻¹Qᵀ C⁻¹Y`, `ρ = C⁻¹Y − F̃β`, `σ² = ‖ρ‖²/m`, and the objective
//! `ψ(θ) = σ²·det(R)^(1/m)`, which is a monotone transform of the profile likelihood.
//!
//! The [`Likelihood`] workspace holds every buffer the objective needs, allocated once per
//! training set, so the ~50 evaluations of a theta search allocate nothing.

use super::data::TrainingSet;
use super::linalg::{det_root, householder_qr, rcond_upper};
use super::spec::{dace_nugget, KrigingSpec, Nugget};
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
}
