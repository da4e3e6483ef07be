//! Stationary correlation families of the kriging model.
//!
//! All families are *products* of one-dimensional factors, `R(d) = Π_k φ(θ_k, d_k)`, where `d` is
//! the difference of two normalised sites (DACE's convention: theta acts on normalised inputs).
//! The formulas are those of the DACE 2.5 toolbox (Lophaven, Nielsen & Søndergaard, 2002,
//! section 2.4) and, for the Matérn family, Rasmussen & Williams (2006), eq. 4.17:
//!
//! | name        | φ(θ, d) with ξ = θ·|d|                                           |
//! |-------------|------------------------------------------------------------------|
//! | `exp`       | exp(−ξ)                                                          |
//! | `expg`      | exp(−θ_k·|d|^θ_{d+1}), 0 < θ_{d+1} ≤ 2 (one extra parameter)     |
//! | `gauss`     | exp(−θ·d²)                                                       |
//! | `lin`       | max(0, 1 − ξ)                                                    |
//! | `spherical` | 1 − 1.5ζ + 0.5ζ³, ζ = min(1, ξ)                                  |
//! | `cubic`     | 1 − 3ζ² + 2ζ³, ζ = min(1, ξ)                                     |
//! | `spline`    | 1 − 15ξ² + 30ξ³ (ξ ≤ 0.2); 1.25(1 − ξ)³ (0.2 < ξ < 1); 0 (ξ ≥ 1) |
//! | `matern32`  | (1 + √3ξ)·exp(−√3ξ)                                              |
//! | `matern52`  | (1 + √5ξ + 5ξ²/3)·exp(−√5ξ)                                      |
//!
//! The exponential-type families (`exp`, `expg`, `gauss`) are evaluated as the exponential of a
//! sum, as DACE does, which is both faster and the exact arithmetic of the reference values.

use super::fastexp;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A correlation family. See the module documentation for the formulas.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Correlation {
    Exp,
    ExpG,
    Gauss,
    Lin,
    Spherical,
    Cubic,
    Spline,
    Matern32,
    Matern52,
}

/// Where the spline family changes from its cubic-polynomial to its `(1 − ξ)³` branch (DACE).
pub const SPLINE_BREAK: f64 = 0.2;

const SQRT3: f64 = 1.732_050_807_568_877_2;
const SQRT5: f64 = 2.236_067_977_499_79;

impl Correlation {
    /// Every family, in the order the command line lists them.
    pub const ALL: [Correlation; 9] = [
        Correlation::Exp,
        Correlation::ExpG,
        Correlation::Gauss,
        Correlation::Lin,
        Correlation::Spherical,
        Correlation::Cubic,
        Correlation::Spline,
        Correlation::Matern32,
        Correlation::Matern52,
    ];

    /// The short name used on the command line and in files.
    pub fn name(self) -> &'static str {
        match self {
            Correlation::Exp => "exp",
            Correlation::ExpG => "expg",
            Correlation::Gauss => "gauss",
            Correlation::Lin => "lin",
            Correlation::Spherical => "spherical",
            Correlation::Cubic => "cubic",
            Correlation::Spline => "spline",
            Correlation::Matern32 => "matern32",
            Correlation::Matern52 => "matern52",
        }
    }

    /// Number of correlation parameters for `dim` inputs: one per input, plus the shared exponent
    /// of `expg`.
    pub fn n_params(self, dim: usize) -> usize {
        match self {
            Correlation::ExpG => dim + 1,
            _ => dim,
        }
    }

    /// Whether the family has compact support (correlation exactly 0 beyond θ|d| ≥ 1). Such
    /// families can make R singular for small theta; they need no special treatment here but it
    /// explains why their fits sometimes end at a bound.
    pub fn is_compact(self) -> bool {
        matches!(
            self,
            Correlation::Lin | Correlation::Spherical | Correlation::Cubic | Correlation::Spline
        )
    }

    /// The correlation between two sites whose normalised difference is `d`.
    ///
    /// `theta` has [`Correlation::n_params`] entries; a single value is broadcast to every
    /// input (isotropic model), as in DACE.
    #[inline]
    pub fn value(self, theta: &[f64], d: &[f64]) -> f64 {
        let th = |k: usize| if theta.len() == 1 { theta[0] } else { theta[k] };
        match self {
            Correlation::Exp => {
                fastexp::exp(-(0..d.len()).fold(0.0, |s, k| s + th(k) * d[k].abs()))
            }
            Correlation::Gauss => {
                fastexp::exp(-(0..d.len()).fold(0.0, |s, k| s + th(k) * (d[k] * d[k])))
            }
            Correlation::ExpG => {
                let p = theta[theta.len() - 1];
                let theta_k = |k: usize| if theta.len() == 2 { theta[0] } else { theta[k] };
                fastexp::exp(-(0..d.len()).fold(0.0, |s, k| s + theta_k(k) * d[k].abs().powf(p)))
            }
            Correlation::Matern32 | Correlation::Matern52 => {
                // Π (poly(a_k) e^(−a_k)) = Π poly(a_k) · e^(−Σ a_k): one exp, as in the fill.
                let (c, poly) = self.matern_parts();
                let (mut sum, mut prod) = (0.0, 1.0);
                for k in 0..d.len() {
                    let a = c * (th(k) * d[k].abs());
                    sum += a;
                    prod *= poly(a);
                }
                prod * fastexp::exp(-sum)
            }
            _ => {
                let mut r = 1.0;
                for k in 0..d.len() {
                    r *= self.factor(th(k) * d[k].abs());
                }
                r
            }
        }
    }

    /// Matérn ν = 3/2 and 5/2 as `poly(a)·e^(−a)` with `a = c·θ|d|`: `c` and `poly`.
    #[inline(always)]
    fn matern_parts(self) -> (f64, fn(f64) -> f64) {
        match self {
            Correlation::Matern32 => (SQRT3, |a| 1.0 + a),
            _ => (SQRT5, |a| 1.0 + a + a * a / 3.0),
        }
    }

    /// The one-dimensional factor φ as a function of ξ = θ|d| ≥ 0, for the product-form families
    /// (all but `exp`, `expg` and `gauss`, which are not functions of θ|d| alone or are evaluated
    /// as an exponential of a sum).
    #[inline(always)]
    pub fn factor(self, xi: f64) -> f64 {
        match self {
            Correlation::Exp => fastexp::exp_inline(-xi),
            Correlation::Lin => (1.0 - xi).max(0.0),
            Correlation::Spherical => {
                let z = xi.min(1.0);
                1.0 - z * (1.5 - 0.5 * z * z)
            }
            Correlation::Cubic => {
                let z = xi.min(1.0);
                1.0 - z * z * (3.0 - 2.0 * z)
            }
            Correlation::Spline => {
                if xi <= SPLINE_BREAK {
                    1.0 - xi * xi * (15.0 - 30.0 * xi)
                } else if xi < 1.0 {
                    let u = 1.0 - xi;
                    1.25 * u * u * u
                } else {
                    0.0
                }
            }
            Correlation::Matern32 => {
                let a = SQRT3 * xi;
                (1.0 + a) * fastexp::exp_inline(-a)
            }
            Correlation::Matern52 => {
                let a = SQRT5 * xi;
                (1.0 + a + a * a / 3.0) * fastexp::exp_inline(-a)
            }
            // Not product-of-ξ families; callers use `value` for these.
            Correlation::Gauss | Correlation::ExpG => f64::NAN,
        }
    }

    /// dφ/dξ for the product-form families (see [`Correlation::factor`]).
    #[inline]
    pub fn factor_derivative(self, xi: f64) -> f64 {
        match self {
            Correlation::Exp => -fastexp::exp_inline(-xi),
            // DACE's `corrlin` returns −θ·sign(d) here even where the factor is clipped at 0,
            // which is not the derivative of max(0, 1 − ξ); we return the true derivative.
            Correlation::Lin => {
                if xi < 1.0 {
                    -1.0
                } else {
                    0.0
                }
            }
            Correlation::Spherical => {
                if xi < 1.0 {
                    -1.5 + 1.5 * xi * xi
                } else {
                    0.0
                }
            }
            Correlation::Cubic => {
                if xi < 1.0 {
                    -6.0 * xi + 6.0 * xi * xi
                } else {
                    0.0
                }
            }
            Correlation::Spline => {
                if xi <= SPLINE_BREAK {
                    -30.0 * xi + 90.0 * xi * xi
                } else if xi < 1.0 {
                    let u = 1.0 - xi;
                    -3.75 * u * u
                } else {
                    0.0
                }
            }
            Correlation::Matern32 => {
                // d/dξ (1 + a) e^{−a}, a = √3 ξ: −3 ξ e^{−a}
                -3.0 * xi * fastexp::exp_inline(-SQRT3 * xi)
            }
            Correlation::Matern52 => {
                // d/dξ (1 + a + a²/3) e^{−a}, a = √5 ξ: −(5/3) ξ (1 + a) e^{−a}
                let a = SQRT5 * xi;
                -(5.0 / 3.0) * xi * (1.0 + a) * fastexp::exp_inline(-a)
            }
            Correlation::Gauss | Correlation::ExpG => f64::NAN,
        }
    }

    /// The correlation and its gradient with respect to the first site, ∂R/∂d_k (d = x − s, in
    /// normalised units). `grad` has `d.len()` entries. At d_k = 0 the non-differentiable
    /// families (`exp`, `lin`, ...) use the one-sided convention of DACE (sign(0) = 0).
    pub fn value_and_gradient(self, theta: &[f64], d: &[f64], grad: &mut [f64]) -> f64 {
        let n = d.len();
        let th = |k: usize| if theta.len() == 1 { theta[0] } else { theta[k] };
        match self {
            Correlation::Gauss => {
                let r = self.value(theta, d);
                for k in 0..n {
                    grad[k] = -2.0 * th(k) * d[k] * r;
                }
                r
            }
            Correlation::Exp => {
                let r = self.value(theta, d);
                for k in 0..n {
                    grad[k] = -th(k) * sign(d[k]) * r;
                }
                r
            }
            Correlation::ExpG => {
                let r = self.value(theta, d);
                let p = theta[theta.len() - 1];
                let theta_k = |k: usize| if theta.len() == 2 { theta[0] } else { theta[k] };
                for k in 0..n {
                    let a = d[k].abs();
                    grad[k] = if a == 0.0 {
                        0.0
                    } else {
                        -theta_k(k) * p * a.powf(p - 1.0) * sign(d[k]) * r
                    };
                }
                r
            }
            _ => {
                // Product rule over the one-dimensional factors, without dividing by a factor
                // (which may be exactly zero for compact families).
                let mut r = 1.0;
                for k in 0..n {
                    let t = th(k);
                    let xi = t * d[k].abs();
                    let phi = self.factor(xi);
                    let dphi = self.factor_derivative(xi) * t * sign(d[k]);
                    for (j, g) in grad.iter_mut().enumerate().take(n) {
                        if k == 0 {
                            *g = 1.0;
                        }
                        *g *= if j == k { dphi } else { phi };
                    }
                    r *= phi;
                }
                r
            }
        }
    }

    /// The full parameter vector for `dim` inputs: a single value is broadcast to every input
    /// (isotropic model, as DACE allows); for `expg` a `[θ, p]` pair becomes `[θ, .., θ, p]`.
    pub fn expand_theta(self, theta: &[f64], dim: usize) -> Vec<f64> {
        let n = self.n_params(dim);
        if theta.len() == n {
            return theta.to_vec();
        }
        match self {
            Correlation::ExpG if theta.len() == 2 => {
                let mut v = vec![theta[0]; dim];
                v.push(theta[1]);
                v
            }
            _ if theta.len() == 1 => vec![theta[0]; n],
            _ => theta.to_vec(),
        }
    }

    /// Fills `out[q]` with the correlation of the pair whose normalised difference in input k
    /// is `shift_k − col_k[q]`, where `column(k)` returns `(shift_k, col_k)`. This is the inner
    /// loop of the likelihood (shift 0, the pair differences) and of batch prediction (the
    /// site's coordinate, the training sites): the loops run over contiguous memory one input
    /// at a time, so the compiler vectorises them, exp included. On x86-64 CPUs with AVX2 and
    /// FMA a copy compiled for those features is chosen at run time (like faer does).
    ///
    /// `th` must be the full parameter vector ([`Correlation::n_params`] entries; see
    /// [`Correlation::expand_theta`]). The arithmetic is that of [`Correlation::value`], in the
    /// same order, so both give identical results.
    pub fn fill_columns<'c>(
        self,
        th: &[f64],
        dim: usize,
        out: &mut [f64],
        column: impl Fn(usize) -> (f64, &'c [f64]),
    ) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports the features the copy is compiled for.
                unsafe { self.fill_columns_avx512(th, dim, out, column) };
                return;
            }
            if std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                // SAFETY: as above.
                unsafe { self.fill_columns_avx2(th, dim, out, column) };
                return;
            }
        }
        self.fill_columns_generic(th, dim, out, column)
    }

    /// The same loops compiled for AVX-512 (eight lanes; the exp polynomial is the bulk of the
    /// work, so twice the lanes is nearly twice the speed).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f,fma")]
    unsafe fn fill_columns_avx512<'c>(
        self,
        th: &[f64],
        dim: usize,
        out: &mut [f64],
        column: impl Fn(usize) -> (f64, &'c [f64]),
    ) {
        self.fill_columns_generic(th, dim, out, column)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fill_columns_avx2<'c>(
        self,
        th: &[f64],
        dim: usize,
        out: &mut [f64],
        column: impl Fn(usize) -> (f64, &'c [f64]),
    ) {
        self.fill_columns_generic(th, dim, out, column)
    }

    #[inline(always)]
    fn fill_columns_generic<'c>(
        self,
        th: &[f64],
        dim: usize,
        out: &mut [f64],
        column: impl Fn(usize) -> (f64, &'c [f64]),
    ) {
        debug_assert_eq!(th.len(), self.n_params(dim));
        match self {
            Correlation::Gauss if dim <= FUSED_MAX_DIM => {
                fused_exp_of_sum(th, dim, out, column, |t, d| t * (d * d))
            }
            Correlation::Exp if dim <= FUSED_MAX_DIM => {
                fused_exp_of_sum(th, dim, out, column, |t, d| t * d.abs())
            }
            Correlation::Matern32 => fused_matern(th, dim, out, column, SQRT3, |a| 1.0 + a),
            Correlation::Matern52 => {
                fused_matern(th, dim, out, column, SQRT5, |a| 1.0 + a + a * a / 3.0)
            }
            Correlation::Gauss => {
                out.fill(0.0);
                for k in 0..dim {
                    let (t, (shift, col)) = (th[k], column(k));
                    for (o, &c) in out.iter_mut().zip(col) {
                        let d = shift - c;
                        *o += t * (d * d);
                    }
                }
                for o in out.iter_mut() {
                    *o = fastexp::exp_inline(-*o);
                }
            }
            Correlation::Exp => {
                out.fill(0.0);
                for k in 0..dim {
                    let (t, (shift, col)) = (th[k], column(k));
                    for (o, &c) in out.iter_mut().zip(col) {
                        *o += t * (shift - c).abs();
                    }
                }
                for o in out.iter_mut() {
                    *o = fastexp::exp_inline(-*o);
                }
            }
            Correlation::ExpG => {
                let p = th[dim];
                out.fill(0.0);
                for k in 0..dim {
                    let (t, (shift, col)) = (th[k], column(k));
                    for (o, &c) in out.iter_mut().zip(col) {
                        *o += t * (shift - c).abs().powf(p);
                    }
                }
                for o in out.iter_mut() {
                    *o = fastexp::exp_inline(-*o);
                }
            }
            _ => {
                out.fill(1.0);
                for k in 0..dim {
                    let (t, (shift, col)) = (th[k], column(k));
                    for (o, &c) in out.iter_mut().zip(col) {
                        *o *= self.factor(t * (shift - c).abs());
                    }
                }
            }
        }
    }

    /// The correlations `r[i]` of one normalised site `xn` to the n training sites
    /// (`sites_t`, input-major: `sites_t[k·n + i]`) and their gradients
    /// `dr[k·n + i] = ∂r_i/∂xn_k`, for gradient ascents that evaluate the predictor hundreds
    /// of times per step ([`super::KrigingModel::predict_with_gradients_in`]).
    ///
    /// `r` is [`Correlation::fill_columns`]'s, so the same bits as batch prediction. Where no
    /// factor of the correlation can vanish (gauss, exp, expg, the Matérns), the gradient is
    /// `r_i` times the closed-form ∂ln r/∂d_k ([`Correlation::log_gradient`]): no second
    /// exponential and no product rule over the inputs, and the loops over i vectorise. The
    /// compact families (lin, spherical, cubic, spline), whose factors reach 0 so that ln r
    /// does not exist, take [`Correlation::value_and_gradient`] pair by pair.
    pub fn fill_with_gradient(
        self,
        th: &[f64],
        xn: &[f64],
        sites_t: &[f64],
        r: &mut [f64],
        dr: &mut [f64],
    ) {
        let (n, dim) = (r.len(), xn.len());
        debug_assert_eq!(sites_t.len(), n * dim);
        debug_assert_eq!(dr.len(), n * dim);
        let column = |k: usize| (xn[k], &sites_t[k * n..(k + 1) * n]);
        if matches!(
            self,
            Correlation::Lin | Correlation::Spherical | Correlation::Cubic | Correlation::Spline
        ) {
            let (mut diff, mut grad) = (vec![0.0; dim], vec![0.0; dim]);
            for i in 0..n {
                for k in 0..dim {
                    diff[k] = xn[k] - sites_t[k * n + i];
                }
                r[i] = self.value_and_gradient(th, &diff, &mut grad);
                for k in 0..dim {
                    dr[k * n + i] = grad[k];
                }
            }
            return;
        }
        self.fill_columns(th, dim, r, column);
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports the feature the copy is compiled for.
                unsafe { self.scale_by_log_gradient_avx2(th, xn, sites_t, r, dr) };
                return;
            }
        }
        self.scale_by_log_gradient(th, xn, sites_t, r, dr)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn scale_by_log_gradient_avx2(
        self,
        th: &[f64],
        xn: &[f64],
        sites_t: &[f64],
        r: &[f64],
        dr: &mut [f64],
    ) {
        self.scale_by_log_gradient(th, xn, sites_t, r, dr)
    }

    /// `dr[k·n + i] = r[i]·∂ln r_i/∂d_k` (see [`Correlation::fill_with_gradient`]).
    #[inline(always)]
    fn scale_by_log_gradient(
        self,
        th: &[f64],
        xn: &[f64],
        sites_t: &[f64],
        r: &[f64],
        dr: &mut [f64],
    ) {
        let n = r.len();
        let p = th.get(xn.len()).copied().unwrap_or(f64::NAN);
        for (k, &x) in xn.iter().enumerate() {
            let (col, out) = (&sites_t[k * n..(k + 1) * n], &mut dr[k * n..(k + 1) * n]);
            // The family is fixed for the loop: the compiler unswitches the match out of it.
            for ((o, &c), &ri) in out.iter_mut().zip(col).zip(r) {
                *o = ri * self.log_gradient(th[k], p, x - c);
            }
        }
    }

    /// ∂ln r/∂d_k of the families whose factors never vanish, for input k's parameter `t`
    /// (and expg's exponent `p`) at the normalised difference `d`; NaN for the compact
    /// families. Gauss: r = exp(−Σθd²), so −2θd. Exp: −θ·sign(d) (DACE's sign(0) = 0). Expg:
    /// −θp|d|^(p−1)·sign(d), 0 at d = 0 as in [`Correlation::value_and_gradient`]. Matérn
    /// (a = c·θ|d|, φ = poly(a)·e^(−a)): ν = 3/2, −3θ²d/(1 + a); ν = 5/2,
    /// −5θ²d(1 + a)/(3 + 3a + a²) (Rasmussen & Williams 2006, eq. 4.17, differentiated).
    #[inline(always)]
    pub fn log_gradient(self, t: f64, p: f64, d: f64) -> f64 {
        match self {
            Correlation::Gauss => -2.0 * t * d,
            Correlation::Exp => -t * sign(d),
            Correlation::ExpG => {
                if d == 0.0 {
                    0.0
                } else {
                    -t * p * d.abs().powf(p - 1.0) * sign(d)
                }
            }
            Correlation::Matern32 => {
                let a = SQRT3 * (t * d.abs());
                -3.0 * t * t * d / (1.0 + a)
            }
            Correlation::Matern52 => {
                let a = SQRT5 * (t * d.abs());
                -5.0 * t * t * d * (1.0 + a) / (3.0 + 3.0 * a + a * a)
            }
            Correlation::Lin
            | Correlation::Spherical
            | Correlation::Cubic
            | Correlation::Spline => f64::NAN,
        }
    }
}

/// Inputs up to which [`fused_exp_of_sum`] keeps the column slices on the stack.
const FUSED_MAX_DIM: usize = 16;
/// Pairs processed together by [`fused_exp_of_sum`]: one AVX-512 register, two AVX2 ones.
const LANES: usize = 8;

/// `out[q] = exp(−Σ_k term(θ_k, shift_k − col_k[q]))` for the exp-of-a-sum families, a block
/// of [`LANES`] pairs at a time: the partial sums stay in registers across the inputs and each
/// value is stored once, instead of one read-modify-write pass over `out` per input. The sum
/// runs over k in increasing order from 0, as in [`Correlation::value`], so both agree to the
/// bit.
#[inline(always)]
fn fused_exp_of_sum<'c>(
    th: &[f64],
    dim: usize,
    out: &mut [f64],
    column: impl Fn(usize) -> (f64, &'c [f64]),
    term: impl Fn(f64, f64) -> f64,
) {
    let len = out.len();
    let mut cols: [(f64, &[f64]); FUSED_MAX_DIM] = [(0.0, &[]); FUSED_MAX_DIM];
    for (k, c) in cols.iter_mut().enumerate().take(dim) {
        let (shift, col) = column(k);
        *c = (shift, &col[..len]);
    }
    let cols = &cols[..dim];
    let th = &th[..dim];
    let full = len - len % LANES;
    for (b, block) in out[..full].chunks_exact_mut(LANES).enumerate() {
        let q = b * LANES;
        let mut acc = [0.0; LANES];
        for (&t, &(shift, col)) in th.iter().zip(cols) {
            let c: &[f64; LANES] = col[q..q + LANES].try_into().expect("LANES values");
            for i in 0..LANES {
                acc[i] += term(t, shift - c[i]);
            }
        }
        for i in 0..LANES {
            block[i] = fastexp::exp_inline(-acc[i]);
        }
    }
    for q in full..len {
        let mut acc = 0.0;
        for (&t, &(shift, col)) in th.iter().zip(cols) {
            acc += term(t, shift - col[q]);
        }
        out[q] = fastexp::exp_inline(-acc);
    }
}

/// `out[q] = Π_k poly(a_k) · exp(−Σ_k a_k)`, `a_k = c·θ_k|shift_k − col_k[q]|`: the Matérn
/// families with one exp per pair instead of one per input and pair (the same arithmetic, in
/// the same order, as [`Correlation::value`]). Blocks of [`LANES`] pairs as in
/// [`fused_exp_of_sum`]; more than [`FUSED_MAX_DIM`] inputs go pair by pair.
#[inline(always)]
fn fused_matern<'c>(
    th: &[f64],
    dim: usize,
    out: &mut [f64],
    column: impl Fn(usize) -> (f64, &'c [f64]),
    c: f64,
    poly: impl Fn(f64) -> f64,
) {
    let len = out.len();
    if dim > FUSED_MAX_DIM {
        let cols: Vec<(f64, &[f64])> = (0..dim).map(&column).collect();
        for q in 0..len {
            let (mut sum, mut prod) = (0.0, 1.0);
            for (&t, &(shift, col)) in th.iter().zip(&cols) {
                let a = c * (t * (shift - col[q]).abs());
                sum += a;
                prod *= poly(a);
            }
            out[q] = prod * fastexp::exp_inline(-sum);
        }
        return;
    }
    let mut cols: [(f64, &[f64]); FUSED_MAX_DIM] = [(0.0, &[]); FUSED_MAX_DIM];
    for (k, slot) in cols.iter_mut().enumerate().take(dim) {
        let (shift, col) = column(k);
        *slot = (shift, &col[..len]);
    }
    let cols = &cols[..dim];
    let th = &th[..dim];
    let full = len - len % LANES;
    for (b, block) in out[..full].chunks_exact_mut(LANES).enumerate() {
        let q = b * LANES;
        let (mut sum, mut prod) = ([0.0; LANES], [1.0; LANES]);
        for (&t, &(shift, col)) in th.iter().zip(cols) {
            let x: &[f64; LANES] = col[q..q + LANES].try_into().expect("LANES values");
            for i in 0..LANES {
                let a = c * (t * (shift - x[i]).abs());
                sum[i] += a;
                prod[i] *= poly(a);
            }
        }
        for i in 0..LANES {
            block[i] = prod[i] * fastexp::exp_inline(-sum[i]);
        }
    }
    for q in full..len {
        let (mut sum, mut prod) = (0.0, 1.0);
        for (&t, &(shift, col)) in th.iter().zip(cols) {
            let a = c * (t * (shift - col[q]).abs());
            sum += a;
            prod *= poly(a);
        }
        out[q] = prod * fastexp::exp_inline(-sum);
    }
}

#[inline]
fn sign(v: f64) -> f64 {
    if v > 0.0 {
        1.0
    } else if v < 0.0 {
        -1.0
    } else {
        0.0
    }
}

impl fmt::Display for Correlation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Correlation {
    type Err = String;

    /// Accepts the short names and DACE's function names (`corrgauss`, `corrspline`, ...).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let key = s.trim().to_ascii_lowercase();
        let key = key.strip_prefix("corr").unwrap_or(&key);
        let found = match key {
            "exp" | "exponential" => Correlation::Exp,
            "expg" => Correlation::ExpG,
            "gauss" | "gaussian" => Correlation::Gauss,
            "lin" | "linear" => Correlation::Lin,
            "spherical" => Correlation::Spherical,
            "cubic" => Correlation::Cubic,
            "spline" => Correlation::Spline,
            "matern32" => Correlation::Matern32,
            "matern52" => Correlation::Matern52,
            _ => {
                let names: Vec<&str> = Correlation::ALL.iter().map(|c| c.name()).collect();
                return Err(format!(
                    "unknown correlation '{s}', expected one of {}",
                    names.join(", ")
                ));
            }
        };
        Ok(found)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PRODUCT: [Correlation; 6] = [
        Correlation::Lin,
        Correlation::Spherical,
        Correlation::Cubic,
        Correlation::Spline,
        Correlation::Matern32,
        Correlation::Matern52,
    ];

    #[test]
    fn closed_forms_in_one_dimension() {
        let (t, d) = (1.7, 0.3);
        let xi: f64 = t * d;
        let cases = [
            (Correlation::Exp, (-xi).exp()),
            (Correlation::Gauss, (-t * d * d).exp()),
            (Correlation::Lin, 1.0 - xi),
            (Correlation::Spherical, 1.0 - 1.5 * xi + 0.5 * xi.powi(3)),
            (
                Correlation::Cubic,
                1.0 - 3.0 * xi.powi(2) + 2.0 * xi.powi(3),
            ),
            (Correlation::Spline, 1.25 * (1.0 - xi).powi(3)),
            (
                Correlation::Matern32,
                (1.0 + 3f64.sqrt() * xi) * (-(3f64.sqrt()) * xi).exp(),
            ),
            (
                Correlation::Matern52,
                (1.0 + 5f64.sqrt() * xi + 5.0 * xi * xi / 3.0) * (-(5f64.sqrt()) * xi).exp(),
            ),
        ];
        for (c, expected) in cases {
            let got = c.value(&[t], &[d]);
            assert!((got - expected).abs() < 1e-15, "{c}: {got} vs {expected}");
            let got_neg = c.value(&[t], &[-d]);
            assert_eq!(got, got_neg, "{c} must be symmetric");
        }
        // expg with exponent 2 is gauss, with exponent 1 it is exp.
        let g = Correlation::ExpG.value(&[t, 2.0], &[d]);
        assert!((g - (-t * d * d).exp()).abs() < 1e-15);
        let e = Correlation::ExpG.value(&[t, 1.0], &[d]);
        assert!((e - (-xi).exp()).abs() < 1e-15);
    }

    #[test]
    fn spline_branches_at_the_dace_breakpoints() {
        let s = Correlation::Spline;
        // ξ = 0.2 lies on the polynomial branch: 1 − 15·0.04 + 30·0.008 = 0.64 = 1.25·0.8³.
        assert!((s.factor(0.2) - 0.64).abs() < 1e-15);
        assert!((s.factor(0.2 + 1e-12) - 0.64).abs() < 1e-10);
        // Derivative is continuous there too: −30·0.2 + 90·0.04 = −2.4 = −3.75·0.8².
        assert!((s.factor_derivative(0.2) + 2.4).abs() < 1e-14);
        assert!((s.factor_derivative(0.2 + 1e-12) + 2.4).abs() < 1e-9);
        // At and beyond ξ = 1 the correlation is exactly zero, and continuous from below.
        assert_eq!(s.factor(1.0), 0.0);
        assert_eq!(s.factor(3.0), 0.0);
        assert!(s.factor(1.0 - 1e-6) < 1e-17);
        assert_eq!(s.factor(0.0), 1.0);
        // Interior values of the second branch.
        assert!((s.factor(0.5) - 1.25 * 0.125).abs() < 1e-15);
        assert!((s.factor(0.1) - (1.0 - 0.15 + 0.03)).abs() < 1e-15);
    }

    #[test]
    fn families_are_continuous_and_bounded() {
        for c in PRODUCT {
            let mut prev = c.factor(0.0);
            assert_eq!(prev, 1.0, "{c} at 0");
            for i in 1..=3000 {
                let xi = i as f64 * 1e-3;
                let v = c.factor(xi);
                assert!((0.0..=1.0).contains(&v), "{c} out of [0,1] at {xi}: {v}");
                assert!(v <= prev + 1e-15, "{c} not non-increasing at {xi}");
                assert!((prev - v).abs() < 5e-3, "{c} jumps at {xi}");
                prev = v;
            }
        }
    }

    #[test]
    fn compact_families_vanish_beyond_support() {
        for c in [
            Correlation::Lin,
            Correlation::Spherical,
            Correlation::Cubic,
            Correlation::Spline,
        ] {
            assert!(c.is_compact());
            assert_eq!(c.factor(1.0), 0.0, "{c}");
            assert_eq!(c.factor(1.5), 0.0, "{c}");
        }
    }

    #[test]
    fn factor_derivatives_match_finite_differences() {
        for c in PRODUCT {
            for &xi in &[0.05, 0.15, 0.35, 0.6, 0.9, 1.4, 2.5] {
                let h = 1e-6;
                let fd = (c.factor(xi + h) - c.factor(xi - h)) / (2.0 * h);
                let an = c.factor_derivative(xi);
                assert!((fd - an).abs() < 1e-7, "{c} at {xi}: fd {fd} vs {an}");
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let theta = [0.8, 1.9, 0.4];
        let d = [0.31, -0.12, 0.57];
        for c in Correlation::ALL {
            let th: Vec<f64> = if c == Correlation::ExpG {
                vec![0.8, 1.9, 0.4, 1.6]
            } else {
                theta.to_vec()
            };
            let mut g = [0.0; 3];
            let r = c.value_and_gradient(&th, &d, &mut g);
            assert!((r - c.value(&th, &d)).abs() < 1e-15, "{c}");
            for k in 0..3 {
                let h = 1e-6;
                let mut dp = d;
                let mut dm = d;
                dp[k] += h;
                dm[k] -= h;
                let fd = (c.value(&th, &dp) - c.value(&th, &dm)) / (2.0 * h);
                assert!((fd - g[k]).abs() < 1e-7, "{c} dim {k}: fd {fd} vs {}", g[k]);
            }
        }
    }

    /// The vectorised correlations-with-gradients of one site against 13 training sites (the
    /// r·∂ln r form, or the product rule for the compact families) equal the product rule of
    /// `value_and_gradient`, pair by pair, for every family; some sites sit on the site's
    /// coordinate in one input (d = 0) and some beyond the compact families' support.
    #[test]
    fn gradient_fill_equals_the_product_rule() {
        let xn = [0.3, -0.2, 0.45];
        let n = 13;
        let sites: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let t = i as f64;
                [
                    if i % 4 == 0 {
                        xn[0]
                    } else {
                        (t * 0.618_034).fract() * 3.0 - 1.5
                    },
                    (t * 0.414_214).fract() * 2.0 - 1.0,
                    if i == 5 {
                        xn[2]
                    } else {
                        (t * 0.732_051).fract() * 1.5 - 0.5
                    },
                ]
            })
            .collect();
        let sites_t: Vec<f64> = (0..3)
            .flat_map(|k| sites.iter().map(move |s| s[k]))
            .collect();
        for c in Correlation::ALL {
            let th: Vec<f64> = if c == Correlation::ExpG {
                vec![0.8, 1.9, 0.4, 1.6]
            } else {
                vec![0.8, 1.9, 0.4]
            };
            let (mut r, mut dr) = (vec![0.0; n], vec![0.0; 3 * n]);
            c.fill_with_gradient(&th, &xn, &sites_t, &mut r, &mut dr);
            for (i, s) in sites.iter().enumerate() {
                let d: Vec<f64> = (0..3).map(|k| xn[k] - s[k]).collect();
                let mut g = [0.0; 3];
                let v = c.value_and_gradient(&th, &d, &mut g);
                assert!((r[i] - v).abs() <= 1e-15, "{c} site {i}: r {} vs {v}", r[i]);
                for k in 0..3 {
                    let got = dr[k * n + i];
                    assert!(
                        (got - g[k]).abs() <= 1e-14 * g[k].abs().max(1.0),
                        "{c} site {i}, input {k}: {got} vs {}",
                        g[k]
                    );
                }
            }
        }
    }

    #[test]
    fn batch_fill_equals_pointwise_value() {
        let theta = [0.7, 1.3];
        let diffs = [0.1, -0.4, 0.9, 0.2, -0.05, 0.0, 1.2, 1.1];
        for c in Correlation::ALL {
            let th: Vec<f64> = if c == Correlation::ExpG {
                vec![0.7, 1.3, 1.5]
            } else {
                theta.to_vec()
            };
            let mut out = [0.0; 4];
            let cols: Vec<Vec<f64>> = (0..2)
                .map(|k| (0..4).map(|q| diffs[2 * q + k]).collect())
                .collect();
            c.fill_columns(&th, 2, &mut out, |k| (0.0, &cols[k]));
            for q in 0..4 {
                let v = c.value(&th, &diffs[2 * q..2 * q + 2]);
                assert_eq!(out[q].to_bits(), v.to_bits(), "{c} pair {q}");
            }
        }
    }

    #[test]
    fn batch_fill_equals_pointwise_value_in_many_dimensions() {
        // 18 inputs: past the fused fill's stack of 16 columns; 11 pairs: a block and a rest.
        let dim = 18;
        let diffs: Vec<f64> = (0..11 * dim)
            .map(|i| ((i * 37 % 101) as f64 - 50.0) / 40.0)
            .collect();
        let cols: Vec<Vec<f64>> = (0..dim)
            .map(|k| (0..11).map(|q| diffs[q * dim + k]).collect())
            .collect();
        for c in Correlation::ALL {
            let mut th: Vec<f64> = (0..dim).map(|k| 0.05 + 0.01 * k as f64).collect();
            if c == Correlation::ExpG {
                th.push(1.5);
            }
            let mut out = [0.0; 11];
            c.fill_columns(&th, dim, &mut out, |k| (0.0, &cols[k]));
            for q in 0..11 {
                let v = c.value(&th, &diffs[q * dim..(q + 1) * dim]);
                assert_eq!(out[q].to_bits(), v.to_bits(), "{c} pair {q}");
            }
        }
    }

    #[test]
    fn product_over_dimensions() {
        let theta = [0.5, 2.0];
        let d = [0.3, 0.2];
        for c in PRODUCT {
            let expected = c.factor(0.5 * 0.3) * c.factor(2.0 * 0.2);
            assert!((c.value(&theta, &d) - expected).abs() < 1e-15, "{c}");
        }
        let g = Correlation::Gauss.value(&theta, &d);
        assert!((g - (-(0.5 * 0.09 + 2.0 * 0.04f64)).exp()).abs() < 1e-15);
    }

    #[test]
    fn names_round_trip_and_dace_names_parse() {
        for c in Correlation::ALL {
            assert_eq!(c.name().parse::<Correlation>().unwrap(), c);
        }
        assert_eq!(
            "corrgauss".parse::<Correlation>().unwrap(),
            Correlation::Gauss
        );
        assert_eq!(
            "corrspline".parse::<Correlation>().unwrap(),
            Correlation::Spline
        );
        let err = "gaus".parse::<Correlation>().unwrap_err();
        assert!(err.contains("gaus") && err.contains("gauss"), "{err}");
    }
}
