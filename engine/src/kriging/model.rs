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
use super::regression::Regression;
use super::spec::KrigingSpec;
use super::sums::slice_sums;
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{MatMut, MatRef, Par};
use serde::{Deserialize, Serialize};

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
        let (n, d, p) = (self.n, self.dim, self.n_terms());
        assert_eq!(x.len(), d);
        let xn: Vec<f64> = (0..d)
            .map(|k| (x[k] - self.mean_x[k]) / self.std_x[k])
            .collect();
        let mut r = vec![0.0; n];
        // dr: n×d, row-major (∂r_i/∂xn_k).
        let mut dr = vec![0.0; n * d];
        let mut diff = vec![0.0; d];
        for i in 0..n {
            let s = &self.sites[i * d..(i + 1) * d];
            for k in 0..d {
                diff[k] = xn[k] - s[k];
            }
            r[i] = self.correlation.value_and_gradient(
                &self.theta,
                &diff,
                &mut dr[i * d..(i + 1) * d],
            );
        }
        let mut f = vec![0.0; p];
        self.regression.eval(&xn, &mut f);
        let mut df = vec![0.0; p * d];
        self.regression.jacobian(&xn, &mut df);
        let beta = &self.gls.beta;
        let gamma = &self.gls.gamma;

        let sy = (0..p).map(|q| f[q] * beta[q]).sum::<f64>()
            + r.iter().zip(gamma).map(|(a, b)| a * b).sum::<f64>();
        let y = self.mean_y + self.std_y * sy;
        // Scaled gradient (dfᵀβ + drᵀγ), then unscaled by σ_Y / σ_x.
        let dy: Vec<f64> = (0..d)
            .map(|k| {
                let t: f64 = (0..p).map(|q| df[q * d + k] * beta[q]).sum();
                let c: f64 = (0..n).map(|i| dr[i * d + k] * gamma[i]).sum();
                (t + c) * self.std_y / self.std_x[k]
            })
            .collect();

        // MSE.
        let c = MatRef::from_column_major_slice(&self.gls.c, n, n);
        let mut rt = r.clone();
        solve_lower_triangular_in_place(
            c,
            MatMut::from_column_major_slice_mut(&mut rt, n, 1),
            Par::Seq,
        );
        let mut v = f.clone();
        self.solve_u(&rt, &mut v);
        let sigma2 = self.sigma2();
        let mse = sigma2
            * (1.0 + v.iter().map(|a| a * a).sum::<f64>() - rt.iter().map(|a| a * a).sum::<f64>());
        // Gradient of the MSE: with Gv = G⁻¹v,
        // g = (F̃·Gv − r̃)ᵀ(C⁻¹ dr) − (df·Gv)ᵀ, dmse = 2σ² g / σ_x.
        let g = &self.gls.g;
        let mut gv = v.clone();
        for q in (0..p).rev() {
            let mut s = gv[q];
            for j in q + 1..p {
                s -= g[j * p + q] * gv[j];
            }
            gv[q] = s / g[q * p + q];
        }
        let ft = &self.gls.ft;
        let w: Vec<f64> = (0..n)
            .map(|i| (0..p).map(|q| ft[q * n + i] * gv[q]).sum::<f64>() - rt[i])
            .collect();
        // C⁻¹ dr (dr as a column-major n×d matrix).
        let mut cdr = vec![0.0; n * d];
        for i in 0..n {
            for k in 0..d {
                cdr[k * n + i] = dr[i * d + k];
            }
        }
        solve_lower_triangular_in_place(
            c,
            MatMut::from_column_major_slice_mut(&mut cdr, n, d),
            Par::Seq,
        );
        let dmse: Vec<f64> = (0..d)
            .map(|k| {
                let a: f64 = (0..n).map(|i| w[i] * cdr[k * n + i]).sum();
                let b: f64 = (0..p).map(|q| df[q * d + k] * gv[q]).sum();
                2.0 * sigma2 * (a - b) / self.std_x[k]
            })
            .collect();
        PointPrediction { y, dy, mse, dmse }
    }
}

/// Everything DACE's `predictor` returns for one site.
#[derive(Clone, Debug, PartialEq)]
pub struct PointPrediction {
    pub y: f64,
    pub dy: Vec<f64>,
    pub mse: f64,
    pub dmse: Vec<f64>,
}
