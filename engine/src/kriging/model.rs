//! A fitted kriging model: the DACE predictor (eq. 3.14 of the DACE report / eq. 19 of Pan &
//! Das), its mean squared error (eq. 3.16 / eq. 20) and the gradients of both.
//!
//! For a normalised site x with correlations r to the m training sites and regressors f:
//! `ŷ = μ_Y + σ_Y·(fᵀβ + γᵀr)`, and with `r̃ = C⁻¹r`, `u = G⁻ᵀ(F̃ᵀr̃ − f)`:
//! `mse = σ²(1 + uᵀu − r̃ᵀr̃)` (original units; not clipped at 0, as in DACE).
//!
//! Batch prediction processes sites in blocks with one triangular solve per block and reusable
//! buffers ([`PredictWorkspace`]), so predicting many points allocates nothing per point.

use super::correlation::Correlation;
use super::data::TrainingSet;
use super::likelihood::GlsFit;
use super::linalg::{solve_lower, solve_upper};
use super::regression::Regression;
use super::spec::KrigingSpec;
use super::sums::slice_sums;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Sites per block in batch prediction: large enough for a level-3 triangular solve, small
/// enough that the block stays in cache at m = a few hundred.
const BLOCK: usize = 256;

/// A fitted DACE kriging model (serialisable, so it can go into checkpoints).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct KrigingModel {
    pub regression: Regression,
    pub correlation: Correlation,
    /// Correlation parameters (full length, see [`Correlation::n_params`]).
    pub theta: Vec<f64>,
    /// Nugget beyond DACE's `(10+m)·eps`, in normalised variance units.
    pub nugget: f64,
    pub n: usize,
    pub dim: usize,
    /// Normalised training sites, row-major n×dim.
    pub sites: Vec<f64>,
    /// The same sites input-major (`sites_t[k·n + i]`), for the vectorised correlation loop.
    pub sites_t: Vec<f64>,
    pub mean_x: Vec<f64>,
    pub std_x: Vec<f64>,
    pub mean_y: f64,
    pub std_y: f64,
    pub gls: GlsFit,
    /// The normalised training values, for [`KrigingModel::mean_at_sites`].
    #[serde(default)]
    pub y: Vec<f64>,
    /// The per-site noise variances on R's diagonal (normalised; empty: none), see
    /// [`TrainingSet::noise`].
    #[serde(default)]
    pub noise: Vec<f64>,
    /// C's transpose (column-major), made on the first call of
    /// [`KrigingModel::predict_with_gradients_in`]: its back substitution with Cᵀ then runs
    /// down contiguous columns. Not serialised (rebuilt when needed).
    #[serde(skip)]
    c_transposed: OnceLock<Vec<f64>>,
}

/// Reusable buffers for [`KrigingModel::predict_batch`].
#[derive(Default)]
pub struct PredictWorkspace {
    xn: Vec<f64>,
    r: Vec<f64>,
    f: Vec<f64>,
    /// Per site of a block: the trend, then the sums over the training sites (γᵀr, r̃ᵀr̃,
    /// F̃ᵀr̃), computed several sites at a time ([`slice_sums`]).
    trend: Vec<f64>,
    sums: Vec<f64>,
}

impl KrigingModel {
    pub(crate) fn new(
        data: &TrainingSet,
        spec: &KrigingSpec,
        theta: Vec<f64>,
        nugget: f64,
        gls: GlsFit,
    ) -> Self {
        KrigingModel {
            regression: spec.regression,
            correlation: spec.correlation,
            theta,
            nugget,
            n: data.n,
            dim: data.dim,
            sites: data.s.clone(),
            sites_t: (0..data.dim)
                .flat_map(|k| (0..data.n).map(move |i| data.s[i * data.dim + k]))
                .collect(),
            mean_x: data.mean_x.clone(),
            std_x: data.std_x.clone(),
            mean_y: data.mean_y,
            std_y: data.std_y,
            gls,
            y: data.y.clone(),
            noise: data.noise.clone(),
            c_transposed: OnceLock::new(),
        }
    }

    /// The kriging mean at each training site, in y's units (the predictor's value there,
    /// without evaluating n correlations per site). With `R = R₀ + D` (D the diagonal beyond the
    /// correlations: DACE's regularisation, the nugget and the noise) and `Rγ = Y − Fβ`, the
    /// predictor at site i is `fᵢᵀβ + (R₀γ)ᵢ = Yᵢ − Dᵢγᵢ`: an interpolating model returns the
    /// data (to D's rounding), a noisy one its smoothed values. This is what a recommendation
    /// by the lowest predicted value among the evaluated points needs.
    pub fn mean_at_sites(&self) -> Vec<f64> {
        let dace = super::spec::dace_nugget(self.n);
        (0..self.n)
            .map(|i| {
                let d = dace
                    + self
                        .noise
                        .get(i)
                        .map_or(self.nugget, |&v| self.nugget.max(v));
                self.mean_y + self.std_y * (self.y[i] - d * self.gls.gamma[i])
            })
            .collect()
    }

    /// Number of regression terms p.
    pub fn n_terms(&self) -> usize {
        self.gls.beta.len()
    }

    /// σ² in original units (DACE's `dmodel.sigma2`).
    pub fn sigma2(&self) -> f64 {
        self.std_y * self.std_y * self.gls.sigma2
    }

    pub fn psi(&self) -> f64 {
        self.gls.psi
    }

    /// Predictions (and, if `mse` is given, mean squared errors) at the rows of `x` (row-major,
    /// user units). `y` and `mse` have one slot per row.
    pub fn predict_batch(
        &self,
        x: &[f64],
        y: &mut [f64],
        mut mse: Option<&mut [f64]>,
        ws: &mut PredictWorkspace,
    ) {
        let (n, d, p) = (self.n, self.dim, self.n_terms());
        let rows = y.len();
        assert_eq!(x.len(), rows * d, "x must hold {rows} rows of {d} values");
        if let Some(m) = mse.as_deref() {
            assert_eq!(m.len(), rows);
        }
        ws.xn.resize(BLOCK * d, 0.0);
        ws.r.resize(n * BLOCK, 0.0);
        ws.f.resize(p * BLOCK, 0.0);
        ws.trend.resize(BLOCK, 0.0);
        ws.sums.resize(BLOCK * (p + 1), 0.0);
        let c = MatRef::from_column_major_slice(&self.gls.c, n, self.n);
        let sigma2 = self.sigma2();
        let (gamma, ft) = (&self.gls.gamma, &self.gls.ft);

        let mut start = 0;
        while start < rows {
            let b = BLOCK.min(rows - start);
            // Normalise the block, correlations to every site (column j of r), regressors.
            for j in 0..b {
                let xi = &x[(start + j) * d..(start + j + 1) * d];
                let xn = &mut ws.xn[j * d..(j + 1) * d];
                for k in 0..d {
                    xn[k] = (xi[k] - self.mean_x[k]) / self.std_x[k];
                }
                let rcol = &mut ws.r[j * n..(j + 1) * n];
                let st = &self.sites_t;
                self.correlation
                    .fill_columns(&self.theta, d, rcol, |k| (xn[k], &st[k * n..(k + 1) * n]));
                self.regression.eval(xn, &mut ws.f[j * p..(j + 1) * p]);
                ws.trend[j] = (0..p).map(|q| ws.f[j * p + q] * self.gls.beta[q]).sum();
            }
            // γᵀr per site (the sums of several sites side by side, each in its own order).
            let corr = &mut ws.sums[..b];
            slice_sums(&ws.r[..n * b], n, corr, |_, i, a| a * gamma[i]);
            for j in 0..b {
                y[start + j] = self.mean_y + self.std_y * (ws.trend[j] + corr[j]);
            }
            if let Some(m) = mse.as_deref_mut() {
                // r̃ = C⁻¹r for the whole block, then u = G⁻ᵀ(F̃ᵀr̃ − f) per site.
                solve_lower_triangular_in_place(
                    c,
                    MatMut::from_column_major_slice_mut(&mut ws.r[..n * b], n, b),
                    Par::Seq,
                );
                let rt = &ws.r[..n * b];
                let (rr, ftr) = ws.sums[..b * (p + 1)].split_at_mut(b);
                slice_sums(rt, n, rr, |_, _, v| v * v);
                for q in 0..p {
                    let ftq = &ft[q * n..(q + 1) * n];
                    slice_sums(rt, n, &mut ftr[q * b..(q + 1) * b], |_, i, v| ftq[i] * v);
                }
                for j in 0..b {
                    let f = &mut ws.f[j * p..(j + 1) * p];
                    for q in 0..p {
                        f[q] = ftr[q * b + j] - f[q];
                    }
                    self.solve_gt(f);
                    let uu: f64 = f.iter().map(|v| v * v).sum();
                    m[start + j] = sigma2 * (1.0 + uu - rr[j]);
                }
            }
            start += b;
        }
    }

    /// [`KrigingModel::predict_batch`] split over `threads` scoped threads (each with its own
    /// workspace). For large batches outside the optimizer's worker pool, e.g. `krigopt fit`.
    pub fn predict_batch_parallel(
        &self,
        x: &[f64],
        y: &mut [f64],
        mse: Option<&mut [f64]>,
        threads: usize,
    ) {
        let rows = y.len();
        let threads = threads.clamp(1, rows.div_ceil(BLOCK).max(1));
        if threads == 1 {
            self.predict_batch(x, y, mse, &mut PredictWorkspace::default());
            return;
        }
        let chunk = rows.div_ceil(threads);
        let d = self.dim;
        // The calling thread takes the first chunk itself: one thread fewer to start.
        std::thread::scope(|scope| match mse {
            Some(m) => {
                let mut parts = y
                    .chunks_mut(chunk)
                    .zip(m.chunks_mut(chunk))
                    .zip(x.chunks(chunk * d));
                let first = parts.next();
                for ((yc, mc), xc) in parts {
                    scope.spawn(move || {
                        self.predict_batch(xc, yc, Some(mc), &mut PredictWorkspace::default())
                    });
                }
                if let Some(((yc, mc), xc)) = first {
                    self.predict_batch(xc, yc, Some(mc), &mut PredictWorkspace::default());
                }
            }
            None => {
                let mut parts = y.chunks_mut(chunk).zip(x.chunks(chunk * d));
                let first = parts.next();
                for (yc, xc) in parts {
                    scope.spawn(move || {
                        self.predict_batch(xc, yc, None, &mut PredictWorkspace::default())
                    });
                }
                if let Some((yc, xc)) = first {
                    self.predict_batch(xc, yc, None, &mut PredictWorkspace::default());
                }
            }
        });
    }

    /// Overwrites `f` with `u = G⁻ᵀ(F̃ᵀr̃ − f)` (one site; [`KrigingModel::predict_batch`] does
    /// the same for a block of sites, its sums side by side).
    fn solve_u(&self, rt: &[f64], f: &mut [f64]) {
        let (n, p) = (self.n, self.n_terms());
        let ft = &self.gls.ft;
        for q in 0..p {
            let s: f64 = ft[q * n..(q + 1) * n]
                .iter()
                .zip(rt)
                .map(|(a, b)| a * b)
                .sum();
            f[q] = s - f[q];
        }
        self.solve_gt(f);
    }

    /// Overwrites `v` with `G⁻ᵀv` (forward substitution with the lower triangular Gᵀ): with
    /// `v = F̃ᵀr̃ − f`, the `u` of the MSE.
    fn solve_gt(&self, v: &mut [f64]) {
        let p = self.n_terms();
        let g = &self.gls.g;
        // (Gᵀ)_{qj} = G_{jq}.
        for q in 0..p {
            let mut s = v[q];
            for j in 0..q {
                s -= g[q * p + j] * v[j];
            }
            v[q] = s / g[q * p + q];
        }
    }

    /// Prediction at one site (user units).
    pub fn predict(&self, x: &[f64]) -> f64 {
        let mut y = [0.0];
        self.predict_batch(x, &mut y, None, &mut PredictWorkspace::default());
        y[0]
    }

    /// Prediction and MSE at one site.
    pub fn predict_with_mse(&self, x: &[f64]) -> (f64, f64) {
        let (mut y, mut m) = ([0.0], [0.0]);
        self.predict_batch(x, &mut y, Some(&mut m), &mut PredictWorkspace::default());
        (y[0], m[0])
    }

    /// Prediction, its gradient, the MSE and its gradient at one site, all with respect to the
    /// original (user-unit) coordinates — DACE's four-output `predictor` for a single site.
    pub fn predict_with_gradients(&self, x: &[f64]) -> PointPrediction {
        let mut out = PointPrediction::default();
        self.predict_with_gradients_in(x, &mut GradientWorkspace::default(), &mut out);
        out
    }

    /// [`KrigingModel::predict_with_gradients`] into `out`, with reusable buffers: the
    /// gradient ascents of the strategies (LogEI, the polish, the local phase) call it
    /// hundreds of times per step.
    ///
    /// The MSE's gradient costs one more triangular solve, not d: with `r̃ = C⁻¹r`,
    /// `u = G⁻ᵀ(F̃ᵀr̃ − f)` and `w = F̃G⁻¹u − r̃`, DACE's `∂mse/∂x_k = 2σ²((C⁻¹∂r_k)ᵀw −
    /// ∂f_kᵀG⁻¹u)/σ_x,k` (DACE report, eq. 3.16 differentiated) is `2σ²(∂r_kᵀ(C⁻ᵀw) −
    /// ∂f_kᵀG⁻¹u)/σ_x,k`, so one back substitution for `C⁻ᵀw` replaces the solve of `C⁻¹∂r`
    /// with d right-hand sides. The correlations and their gradients come vectorised from
    /// [`Correlation::fill_with_gradient`].
    pub fn predict_with_gradients_in(
        &self,
        x: &[f64],
        ws: &mut GradientWorkspace,
        out: &mut PointPrediction,
    ) {
        let (n, d, p) = (self.n, self.dim, self.n_terms());
        assert_eq!(x.len(), d);
        ws.xn.clear();
        ws.xn
            .extend((0..d).map(|k| (x[k] - self.mean_x[k]) / self.std_x[k]));
        ws.r.resize(n, 0.0);
        ws.dr.resize(n * d, 0.0);
        self.correlation.fill_with_gradient(
            &self.theta,
            &ws.xn,
            &self.sites_t,
            &mut ws.r,
            &mut ws.dr,
        );
        ws.f.resize(p, 0.0);
        self.regression.eval(&ws.xn, &mut ws.f);
        ws.df.resize(p * d, 0.0);
        self.regression.jacobian(&ws.xn, &mut ws.df);
        let (beta, gamma) = (&self.gls.beta, &self.gls.gamma);
        let (r, dr, f, df) = (&mut ws.r, &ws.dr, &ws.f, &ws.df);

        let dot = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(u, v)| u * v).sum::<f64>();
        let sy = dot(f, beta) + dot(r, gamma);
        out.y = self.mean_y + self.std_y * sy;
        // Scaled gradient (dfᵀβ + drᵀγ), then unscaled by σ_Y / σ_x.
        // The d sums over the sites side by side ([`slice_sums`]: each a sequential sum).
        out.dy.resize(d, 0.0);
        slice_sums(dr, n, &mut out.dy, |_, i, v| v * gamma[i]);
        for (k, dyk) in out.dy.iter_mut().enumerate() {
            let t: f64 = (0..p).map(|q| df[q * d + k] * beta[q]).sum();
            *dyk = (t + *dyk) * self.std_y / self.std_x[k];
        }

        // MSE: r̃ = C⁻¹r in place of r.
        solve_lower(&self.gls.c, n, r);
        let rt = &*r;
        ws.u.clear();
        ws.u.extend_from_slice(f);
        self.solve_u(rt, &mut ws.u);
        let sigma2 = self.sigma2();
        out.mse = sigma2 * (1.0 + dot(&ws.u, &ws.u) - dot(rt, rt));
        // G⁻¹u (back substitution with the upper triangular G), in place of u.
        let g = &self.gls.g;
        let gv = &mut ws.u;
        for q in (0..p).rev() {
            let mut s = gv[q];
            for j in q + 1..p {
                s -= g[j * p + q] * gv[j];
            }
            gv[q] = s / g[q * p + q];
        }
        let ft = &self.gls.ft;
        ws.w.clear();
        ws.w.extend((0..n).map(|i| (0..p).map(|q| ft[q * n + i] * gv[q]).sum::<f64>() - rt[i]));
        let ct = self.c_transposed.get_or_init(|| {
            let c = &self.gls.c;
            let mut t = vec![0.0; n * n];
            for j in 0..n {
                for i in 0..=j {
                    t[j * n + i] = c[i * n + j];
                }
            }
            t
        });
        solve_upper(ct, n, &mut ws.w);
        out.dmse.resize(d, 0.0);
        let w = &ws.w;
        slice_sums(dr, n, &mut out.dmse, |_, i, v| v * w[i]);
        for (k, dk) in out.dmse.iter_mut().enumerate() {
            let b: f64 = (0..p).map(|q| df[q * d + k] * gv[q]).sum();
            *dk = 2.0 * sigma2 * (*dk - b) / self.std_x[k];
        }
    }
}

/// Reusable buffers for [`KrigingModel::predict_with_gradients_in`].
#[derive(Default)]
pub struct GradientWorkspace {
    xn: Vec<f64>,
    /// The correlations to the training sites, then r̃ = C⁻¹r.
    r: Vec<f64>,
    /// ∂r_i/∂xn_k, input-major (`dr[k·n + i]`).
    dr: Vec<f64>,
    f: Vec<f64>,
    df: Vec<f64>,
    /// u = G⁻ᵀ(F̃ᵀr̃ − f), then G⁻¹u.
    u: Vec<f64>,
    /// w = F̃G⁻¹u − r̃, then C⁻ᵀw.
    w: Vec<f64>,
}

/// Everything DACE's `predictor` returns for one site.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PointPrediction {
    pub y: f64,
    pub dy: Vec<f64>,
    pub mse: f64,
    pub dmse: Vec<f64>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kriging::{fit_with, FitOptions, Nugget, ThetaChoice};

    /// A model of a smooth function of 3 inputs on `n` pseudo-random sites.
    fn model(n: usize, correlation: Correlation, regression: Regression) -> KrigingModel {
        let mut rng = crate::testdata::Lcg::new(11);
        let x: Vec<f64> = (0..n * 3).map(|_| rng.uniform() * 4.0 - 2.0).collect();
        let y: Vec<f64> = x
            .chunks(3)
            .map(|p| (p[0] * 1.3).sin() + p[1] * p[1] - 0.5 * p[0] * p[2])
            .collect();
        let data = TrainingSet::new(&x, &y, 3).unwrap();
        let spec = KrigingSpec {
            regression,
            correlation,
            nugget: Nugget::Fixed { value: 1e-8 },
        };
        let theta = ThetaChoice::Fixed(vec![0.9, 0.5, 1.4]);
        fit_with(&data, &spec, &theta, FitOptions::default())
            .unwrap()
            .0
    }

    /// One workspace reused over two models of different sizes and several sites: y and mse
    /// equal batch prediction's, dy and dmse central differences of batch prediction, for
    /// the families and trends the strategies fit (DACE's own families are checked against
    /// DACE's reference vectors in tests/dace_reference.rs).
    #[test]
    fn gradients_match_finite_differences_of_batch_prediction() {
        let mut ws = GradientWorkspace::default();
        let mut out = PointPrediction::default();
        for (n, c, reg) in [
            (40, Correlation::Matern52, Regression::Constant),
            (17, Correlation::Matern32, Regression::Quadratic),
            (40, Correlation::Gauss, Regression::Linear),
        ] {
            let m = model(n, c, reg);
            for site in [[0.3, -0.7, 1.1], [-1.6, 0.2, 0.05], [1.9, 1.9, -1.9]] {
                m.predict_with_gradients_in(&site, &mut ws, &mut out);
                let (y, mse) = m.predict_with_mse(&site);
                assert!((out.y - y).abs() <= 1e-12 * y.abs().max(1.0), "{c}: y");
                assert!((out.mse - mse).abs() <= 1e-12 * m.sigma2(), "{c}: mse");
                for k in 0..3 {
                    let h = 1e-5;
                    let (mut a, mut b) = (site, site);
                    a[k] += h;
                    b[k] -= h;
                    let (ya, ma) = m.predict_with_mse(&a);
                    let (yb, mb) = m.predict_with_mse(&b);
                    let (fy, fm) = ((ya - yb) / (2.0 * h), (ma - mb) / (2.0 * h));
                    assert!(
                        (out.dy[k] - fy).abs() <= 1e-6 * fy.abs().max(1.0),
                        "{c} n {n} at {site:?}: dy[{k}] {} vs {fy}",
                        out.dy[k]
                    );
                    assert!(
                        (out.dmse[k] - fm).abs() <= 1e-6 * m.sigma2().max(fm.abs()),
                        "{c} n {n} at {site:?}: dmse[{k}] {} vs {fm}",
                        out.dmse[k]
                    );
                }
            }
        }
    }
}
