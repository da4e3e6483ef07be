//! Local polishing of a chosen point on the surrogate.
//!
//! Candidate sets are coarse: the best candidate is usually a little off the minimum of the
//! quantity it was chosen for (the prediction, or an acquisition loss). A few projected gradient
//! steps from the predictor's gradients (DACE's `predictor` gives them) move it there cheaply.

use super::distance::min_distance;

/// Projected, normalised gradient descent in the unit cube. From `x`, whose value is `value`,
/// each of `steps` trials moves `step` along −∇ (then clamps to [0, 1]); a trial is kept when it
/// lowers `objective` and stays at least `min_dist` from every point of `avoid`, otherwise the
/// step halves. Stops early where the gradient vanishes or is not finite. Returns the point
/// and its value.
pub fn projected_descent(
    mut x: Vec<f64>,
    mut value: f64,
    mut step: f64,
    steps: usize,
    avoid: &[Vec<f64>],
    min_dist: f64,
    gradient: impl Fn(&[f64]) -> Vec<f64>,
    objective: impl Fn(&[f64]) -> f64,
) -> (Vec<f64>, f64) {
    for _ in 0..steps {
        let g = gradient(&x);
        let norm = g.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !(norm > 0.0 && norm.is_finite()) {
            break;
        }
        let trial: Vec<f64> = x
            .iter()
            .zip(&g)
            .map(|(a, b)| (a - step * b / norm).clamp(0.0, 1.0))
            .collect();
        let v = objective(&trial);
        if v < value && min_distance(&trial, avoid) >= min_dist {
            x = trial;
            value = v;
        } else {
            step *= 0.5;
        }
    }
    (x, value)
}
