//! Leave-one-out residuals of a fitted kriging model at its most recent training sites, without
//! refitting.
//!
//! For universal kriging at fixed correlation parameters, the residual of site i predicted from
//! the other sites (β re-estimated without it) is `γᵢ / Qᵢᵢ` with `γ = QY` and
//! `Q = R⁻¹ − R⁻¹F(FᵀR⁻¹F)⁻¹FᵀR⁻¹` (Dubrule 1983, "Cross validation of kriging in a unique
//! neighborhood", Math. Geology 15(6); Rasmussen & Williams 2006, §5.4.2, for zero trend).
//! With `R = CCᵀ`, `F̃ = C⁻¹F = QG` and `v = C⁻¹eᵢ`: `Qᵢᵢ = ‖v‖² − ‖G⁻ᵀF̃ᵀv‖²`. v is zero
//! above row i (C is lower triangular), so the forward solve for one of the last k sites costs
//! O(k²) and the last k together O(k³), whatever n: cheap enough to judge the model at every
//! step.

use super::model::KrigingModel;

impl KrigingModel {
    /// The leave-one-out residuals `yᵢ − ŷ₋ᵢ(xᵢ)` of the last `k` training sites (fewer when the
    /// model has fewer), oldest first, in the normalised units of the fit (the training values'
    /// standard deviation is 1). NaN where the fit leaves `Qᵢᵢ` without a positive value (a site
    /// that the others determine to rounding).
    pub fn last_loo_residuals(&self, k: usize) -> Vec<f64> {
        let (n, p) = (self.n, self.n_terms());
        let (c, ft, g) = (&self.gls.c, &self.gls.ft, &self.gls.g);
        let first = n.saturating_sub(k);
        let mut v = vec![0.0; n];
        let mut u = vec![0.0; p];
        (first..n)
            .map(|i| {
                // Forward substitution C v = eᵢ from row i on (C column-major: C_jl = c[l·n + j]).
                for j in i..n {
                    let mut s = if j == i { 1.0 } else { 0.0 };
                    for l in i..j {
                        s -= c[l * n + j] * v[l];
                    }
                    v[j] = s / c[j * n + j];
                }
                let vv: f64 = v[i..].iter().map(|a| a * a).sum();
                // u = G⁻ᵀ F̃ᵀ v (Gᵀ is lower triangular; G column-major: G_jq = g[q·p + j]).
                for q in 0..p {
                    let mut s: f64 = (i..n).map(|j| ft[q * n + j] * v[j]).sum();
                    for j in 0..q {
                        s -= g[q * p + j] * u[j];
                    }
                    u[q] = s / g[q * p + q];
                }
                let qii = vv - u.iter().map(|a| a * a).sum::<f64>();
                if qii > 0.0 {
                    self.gls.gamma[i] / qii
                } else {
                    f64::NAN
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use crate::strategy::surrogate::{SurrogateSettings, YTransform};

    /// Solves `a x = b` (dense, row-major m×m) by Gaussian elimination with partial pivoting.
    fn solve(mut a: Vec<f64>, mut b: Vec<f64>, m: usize) -> Vec<f64> {
        for col in 0..m {
            let piv = (col..m)
                .max_by(|&r, &s| a[r * m + col].abs().total_cmp(&a[s * m + col].abs()))
                .unwrap();
            for k in 0..m {
                a.swap(col * m + k, piv * m + k);
            }
            b.swap(col, piv);
            for r in col + 1..m {
                let f = a[r * m + col] / a[col * m + col];
                for k in col..m {
                    a[r * m + k] -= f * a[col * m + k];
                }
                b[r] -= f * b[col];
            }
        }
        let mut x = vec![0.0; m];
        for r in (0..m).rev() {
            let s: f64 = (r + 1..m).map(|k| a[r * m + k] * x[k]).sum();
            x[r] = (b[r] - s) / a[r * m + r];
        }
        x
    }

    /// The residuals against the kriging predictor rebuilt without each site: R (from the
    /// model's factor, so with its diagonal) with row and column i removed, β by generalised
    /// least squares on the rest, and `ŷ₋ᵢ = fᵢᵀβ + rᵀR₋ᵢ⁻¹(Y − Fβ)`, all by dense elimination.
    #[test]
    fn leave_one_out_residuals_match_a_refit_without_the_site() {
        let f = |x: &[f64]| (3.0 * x[0]).sin() + x[1] * x[1] + 0.5 * x[0] * x[1];
        let xs: Vec<Vec<f64>> = (0..25)
            .map(|i| {
                let t = i as f64;
                vec![(t * 0.618_034 + 0.1) % 1.0, (t * 0.414_214 + 0.3) % 1.0]
            })
            .collect();
        let ys: Vec<f64> = xs.iter().map(|x| f(x)).collect();
        for regression in [
            crate::kriging::regression::Regression::Constant,
            crate::kriging::regression::Regression::Linear,
        ] {
            let settings = SurrogateSettings {
                y_transform: YTransform::None,
                alternative_correlations: Vec::new(),
                regression,
                ..SurrogateSettings::default()
            };
            let m = settings.fit(&xs, &ys, 1).unwrap().unwrap().model;
            let n = m.n;
            let p = m.n_terms();
            // R = C Cᵀ.
            let mut r = vec![0.0; n * n];
            for a in 0..n {
                for b in 0..n {
                    r[a * n + b] = (0..=a.min(b))
                        .map(|l| m.gls.c[l * n + a] * m.gls.c[l * n + b])
                        .sum();
                }
            }
            let mut fmat = vec![0.0; n * p];
            for a in 0..n {
                m.regression.eval(
                    &m.sites[a * m.dim..(a + 1) * m.dim],
                    &mut fmat[a * p..(a + 1) * p],
                );
            }
            let k = 6;
            let got = m.last_loo_residuals(k);
            assert_eq!(got.len(), k);
            for (slot, i) in (n - k..n).enumerate() {
                let rest: Vec<usize> = (0..n).filter(|&a| a != i).collect();
                let q = rest.len();
                let rr: Vec<f64> = rest
                    .iter()
                    .flat_map(|&a| rest.iter().map(move |&b| (a, b)))
                    .map(|(a, b)| r[a * n + b])
                    .collect();
                let y: Vec<f64> = rest.iter().map(|&a| m.y[a]).collect();
                let ri_y = solve(rr.clone(), y.clone(), q);
                // Columns R⁻¹F.
                let ri_f: Vec<Vec<f64>> = (0..p)
                    .map(|t| {
                        solve(
                            rr.clone(),
                            rest.iter().map(|&a| fmat[a * p + t]).collect(),
                            q,
                        )
                    })
                    .collect();
                // (FᵀR⁻¹F) β = FᵀR⁻¹Y.
                let ftrf: Vec<f64> = (0..p)
                    .flat_map(|s| (0..p).map(move |t| (s, t)))
                    .map(|(s, t)| (0..q).map(|a| fmat[rest[a] * p + s] * ri_f[t][a]).sum())
                    .collect();
                let ftry: Vec<f64> = (0..p)
                    .map(|s| (0..q).map(|a| fmat[rest[a] * p + s] * ri_y[a]).sum())
                    .collect();
                let beta = solve(ftrf, ftry, p);
                let resid: Vec<f64> = (0..q)
                    .map(|a| y[a] - (0..p).map(|t| fmat[rest[a] * p + t] * beta[t]).sum::<f64>())
                    .collect();
                let w = solve(rr, resid, q);
                let pred: f64 = (0..p).map(|t| fmat[i * p + t] * beta[t]).sum::<f64>()
                    + (0..q).map(|a| r[i * n + rest[a]] * w[a]).sum::<f64>();
                let truth = m.y[i] - pred;
                assert!(
                    (got[slot] - truth).abs() <= 1e-6 * (1.0 + truth.abs()),
                    "{regression:?} site {i}: {} vs {truth}",
                    got[slot]
                );
            }
            // More sites asked for than the model has: all of them.
            assert_eq!(m.last_loo_residuals(n + 5).len(), n);
        }
    }
}
