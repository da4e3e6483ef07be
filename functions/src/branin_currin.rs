//! BraninCurrin: the two-objective test problem of the multi-objective Bayesian optimisation
//! literature (Belakaria, Deshwal & Doppa, "Max-value entropy search for multi-objective
//! Bayesian optimization", NeurIPS 2019; BoTorch's `test_functions.multi_objective.BraninCurrin`).
//!
//! On `[0,1]²`, both minimised:
//! - f₁ = Branin on the rescaled point `(15 x₁ − 5, 15 x₂)` (its usual box `[-5,10]×[0,15]`);
//! - f₂ = Currin's exponential function (Currin, Mitchell, Morris & Ylvisaker, JASA 86, 1991):
//!   `(1 − exp(−1/(2 x₂))) · (2300 x₁³ + 1900 x₁² + 2092 x₁ + 60) / (100 x₁³ + 500 x₁² + 4 x₁ + 20)`,
//!   with `exp(−1/0) = 0` at `x₂ = 0` (the factor is 1 there).
//!
//! The published reference point for its hypervolume is (18, 6), and the hypervolume of the true
//! front with it is 59.36011874867746 (BoTorch's `_ref_point` and `_max_hv`).

use crate::branin;

/// The hypervolume reference point (BoTorch's `_ref_point`, in the minimised sense).
pub const BRANIN_CURRIN_REFERENCE: [f64; 2] = [18.0, 6.0];

/// The hypervolume of the true Pareto front w.r.t. [`BRANIN_CURRIN_REFERENCE`] (BoTorch's
/// `_max_hv`).
pub const BRANIN_CURRIN_MAX_HV: f64 = 59.36011874867746;

/// The output names of the built-in and the plugin.
pub const BRANIN_CURRIN_OUTPUTS: [&str; 2] = ["branin", "currin"];

/// Currin's exponential function on `[0,1]²`.
pub fn currin(x: &[f64]) -> f64 {
    let (x1, x2) = (x[0], x[1]);
    // −1/(2·0) is −∞ and exp(−∞) = 0, so x₂ = 0 needs no special case (no NaN).
    let factor = 1.0 - (-1.0 / (2.0 * x2)).exp();
    let num = ((2300.0 * x1 + 1900.0) * x1 + 2092.0) * x1 + 60.0;
    let den = ((100.0 * x1 + 500.0) * x1 + 4.0) * x1 + 20.0;
    factor * num / den
}

/// Both objectives at `x ∈ [0,1]²`: (Branin on the rescaled point, Currin).
pub fn branin_currin(x: &[f64]) -> [f64; 2] {
    let rescaled = [15.0 * x[0] - 5.0, 15.0 * x[1]];
    [branin(&rescaled), currin(x)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::BRANIN_MIN;
    use std::f64::consts::PI;

    #[test]
    fn values_by_hand() {
        // (0, 0): Branin at (−5, 0), the corner value 308.129 quoted in the literature; Currin's
        // factor is 1 and the ratio is 60/20 = 3.
        let [b, c] = branin_currin(&[0.0, 0.0]);
        assert!((b - 308.129_096).abs() < 1e-5, "{b}");
        assert_eq!(c, 3.0);
        // (1, 1): Currin = (1 − e^{−1/2}) · 6352 / 624.
        let [_, c] = branin_currin(&[1.0, 1.0]);
        let by_hand = (1.0 - (-0.5f64).exp()) * 6352.0 / 624.0;
        assert!((c - by_hand).abs() < 1e-12, "{c} vs {by_hand}");
        // Branin's minimiser (π, 2.275) maps to ((π + 5)/15, 2.275/15).
        let [b, _] = branin_currin(&[(PI + 5.0) / 15.0, 2.275 / 15.0]);
        assert!((b - BRANIN_MIN).abs() < 1e-12, "{b}");
    }

    #[test]
    fn currin_is_finite_on_the_box() {
        for i in 0..=20 {
            for j in 0..=20 {
                let x = [i as f64 / 20.0, j as f64 / 20.0];
                let [b, c] = branin_currin(&x);
                assert!(b.is_finite() && c.is_finite() && c > 0.0, "{x:?}");
            }
        }
    }
}
