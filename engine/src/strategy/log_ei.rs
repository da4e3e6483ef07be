//! The logarithm of the expected improvement and its gradient, computed without underflow
//! (after Ament, Daulton, Eriksson, Balandat & Bakshy 2023, "Unexpected improvements to
//! expected improvement for Bayesian optimization", NeurIPS: LogEI).
//!
//! EI = s·h(z) with z = (f_min − ŷ)/s and h(z) = φ(z) + z·Φ(z). Far from the incumbent's
//! value (z ≪ 0) EI underflows to 0 in double precision (z < −38) and, well before that, loses
//! every digit to the cancellation in φ + zΦ, so a gradient search on EI sees a flat zero
//! plateau. With the Mills ratio R(t) = Φ(−t)/φ(t), h(−t) = φ(t)·(1 − t·R(t)), so
//! log h(−t) = −t²/2 − ln√(2π) + ln(1 − t·R(t)): finite for every finite z, and so is its
//! derivative Φ(z)/h(z) = R(t)/(1 − t·R(t)). R comes from its continued fraction
//! (Abramowitz & Stegun 26.2.14), which converges fast for t ≥ 5; above z = −5 the direct
//! formula keeps ~6 significant digits (Φ's error is 1.2e-7 relative and 1 − tR ≥ 0.035).

use super::ei::normal_cdf;

const LN_SQRT_2PI: f64 = 0.918_938_533_204_672_8;
/// Below this z the Mills-ratio form is used.
const SWITCH: f64 = -5.0;

fn phi(z: f64) -> f64 {
    (-0.5 * z * z - LN_SQRT_2PI).exp()
}

/// The Mills ratio R(t) = Φ(−t)/φ(t) for t ≥ 5, by 40 terms of its continued fraction
/// t + 1/(t + 2/(t + 3/(t + ...))) evaluated from the tail (relative error < 1e-15 at t = 5).
fn mills_ratio(t: f64) -> f64 {
    let mut f = t;
    for k in (1..=40).rev() {
        f = t + k as f64 / f;
    }
    1.0 / f
}

/// ln h(z) and h'(z)/h(z) = Φ(z)/h(z).
pub fn log_h(z: f64) -> (f64, f64) {
    if z > SWITCH {
        let cdf = normal_cdf(z);
        let h = phi(z) + z * cdf;
        (h.ln(), cdf / h)
    } else {
        let t = -z;
        let r = mills_ratio(t);
        let rest = 1.0 - t * r;
        (-0.5 * t * t - LN_SQRT_2PI + rest.ln(), r / rest)
    }
}

/// ln EI at a site with prediction `y`, standard error `s` (> 0) and incumbent `fmin`, with
/// its gradient from the gradients of the prediction (`dy`) and of the standard error (`ds`).
/// Finite wherever `s > 0` and z is finite (the caller floors `s`). The gradient goes into
/// `grad` (as many entries as `dy` and `ds`; empty slices for the value alone).
pub fn log_ei_with_gradient(
    y: f64,
    s: f64,
    fmin: f64,
    dy: &[f64],
    ds: &[f64],
    grad: &mut [f64],
) -> f64 {
    let z = (fmin - y) / s;
    let (lh, ratio) = log_h(z);
    // d ln EI = ds/s + (Φ/h)·dz, dz = (−dy − z·ds)/s.
    for ((g, dyk), dsk) in grad.iter_mut().zip(dy).zip(ds) {
        *g = dsk / s + ratio * (-dyk - z * dsk) / s;
    }
    s.ln() + lh
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ln h(z) by quadrature, independently of the code: h(z) = ∫₀^∞ v·φ(z − v) dv
    /// = φ(z)·∫₀^∞ v·exp(z·v − v²/2) dv, so ln h = ln φ(z) + ln ∫ (no underflow for z ≪ 0).
    fn log_h_by_quadrature(z: f64) -> f64 {
        // The integrand decays like exp(z·v) (z < 0) or is a Gaussian around z (z > 0).
        let top = if z < 0.0 { 60.0 / -z } else { z + 40.0 };
        let n = 400_000;
        let dv = top / n as f64;
        let mut sum = 0.0;
        for i in 0..n {
            let v = (i as f64 + 0.5) * dv;
            sum += v * (z * v - 0.5 * v * v).exp() * dv;
        }
        -0.5 * z * z - LN_SQRT_2PI + sum.ln()
    }

    #[test]
    fn log_h_matches_quadrature_far_into_the_tail() {
        for z in [
            2.0, 0.5, 0.0, -1.0, -3.0, -4.99, -5.01, -8.0, -20.0, -40.0, -200.0,
        ] {
            let (lh, _) = log_h(z);
            let q = log_h_by_quadrature(z);
            assert!(
                (lh - q).abs() < 1e-5 * q.abs().max(1.0),
                "z = {z}: {lh} against quadrature {q}"
            );
        }
        // Where plain EI underflows, ln h is still finite and ordered.
        assert_eq!(phi(-40.0) + -40.0 * normal_cdf(-40.0), 0.0);
        assert!(log_h(-40.0).0 > log_h(-41.0).0);
    }

    #[test]
    fn the_derivative_is_the_finite_difference_of_ln_h() {
        for z in [1.0, -2.0, -4.999, -5.001, -7.0, -30.0] {
            let e = 1e-5;
            let fd = (log_h(z + e).0 - log_h(z - e).0) / (2.0 * e);
            let (_, d) = log_h(z);
            assert!(
                (d - fd).abs() < 1e-4 * fd.abs().max(1.0),
                "z = {z}: {d} vs {fd}"
            );
        }
    }

    #[test]
    fn the_gradient_is_the_chain_rule_through_y_and_s() {
        // y(x) = x0² + x1, s(x) = 0.1 + x0·x1 at x = (0.3, 0.7), f_min = −0.5 (z ≈ −3.6).
        let ln_ei = |x: [f64; 2]| {
            let y = x[0] * x[0] + x[1];
            let s = 0.1 + x[0] * x[1];
            log_ei_with_gradient(y, s, -0.5, &[], &[], &mut [])
        };
        let x = [0.3, 0.7];
        let mut g = [0.0; 2];
        log_ei_with_gradient(
            x[0] * x[0] + x[1],
            0.1 + x[0] * x[1],
            -0.5,
            &[2.0 * x[0], 1.0],
            &[x[1], x[0]],
            &mut g,
        );
        for k in 0..2 {
            let mut a = x;
            let mut b = x;
            a[k] += 1e-6;
            b[k] -= 1e-6;
            let fd = (ln_ei(a) - ln_ei(b)) / 2e-6;
            assert!(
                (g[k] - fd).abs() < 1e-5 * fd.abs().max(1.0),
                "{k}: {} vs {fd}",
                g[k]
            );
        }
    }
}
