//! A bounded quasi-Newton minimiser for smooth objectives of a few parameters: projected BFGS.
//!
//! The iteration is the two-metric projection method of Bertsekas (1982, *Projected Newton
//! methods for optimization problems with simple constraints*, SIAM J. Control Optim. 20(2)),
//! with a BFGS approximation of the inverse Hessian (Nocedal & Wright, *Numerical Optimization*,
//! 2nd ed., 2006, eq. 6.17, and the initial scaling of eq. 6.20), a role L-BFGS-B (Byrd, Lu,
//! Nocedal & Zhu 1995) plays for many parameters: with at most a dozen parameters a dense
//! inverse Hessian costs nothing beside one objective evaluation (an n×n Cholesky).
//!
//! Each iteration: the variables at a bound whose gradient points out of the box are held
//! (the *active* set, with a tolerance ε so that a variable next to a bound is held before it
//! zig-zags along it); the direction on the free variables is `−H_FF g_F`; the step is
//! projected back into the box and shortened by backtracking (quadratic interpolation, Nocedal
//! & Wright §3.5) until the Armijo condition along the projection arc holds. The BFGS update is
//! skipped when the curvature `sᵀy` is not positive, which keeps H positive definite.

/// What the minimiser needs: the value and the gradient at a point (`+inf` where undefined;
/// the gradient is then ignored).
pub trait SmoothObjective {
    fn value_and_gradient(&mut self, x: &[f64], gradient: &mut [f64]) -> f64;
}

impl<F: FnMut(&[f64], &mut [f64]) -> f64> SmoothObjective for F {
    fn value_and_gradient(&mut self, x: &[f64], gradient: &mut [f64]) -> f64 {
        self(x, gradient)
    }
}

/// An objective whose gradient costs more than its value and can be had afterwards: the
/// minimiser asks for the gradient only at the points it accepts, not at the trial points
/// a line search rejects (the likelihood's gradient needs R⁻¹, twice the work of ψ).
pub trait LazyGradient {
    /// The value at `x` (`+inf` where undefined).
    fn value(&mut self, x: &[f64]) -> f64;
    /// The gradient at `x`, the point of the latest [`LazyGradient::value`] call (which
    /// returned a finite value).
    fn gradient(&mut self, x: &[f64], gradient: &mut [f64]);
}

/// A [`SmoothObjective`] as a [`LazyGradient`]: the gradient computed with every value and
/// kept until asked for.
struct Eager<'o, O: ?Sized> {
    objective: &'o mut O,
    gradient: Vec<f64>,
}

impl<O: SmoothObjective + ?Sized> LazyGradient for Eager<'_, O> {
    fn value(&mut self, x: &[f64]) -> f64 {
        self.objective.value_and_gradient(x, &mut self.gradient)
    }

    fn gradient(&mut self, _: &[f64], gradient: &mut [f64]) {
        gradient.copy_from_slice(&self.gradient);
    }
}

/// Stopping rules.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Stopping {
    /// Objective evaluations at most (each with its gradient).
    pub max_evaluations: usize,
    /// Stop when the projected gradient's largest component is below this.
    pub gradient_tolerance: f64,
    /// Stop when an iteration decreases the objective by less than this (absolute).
    pub value_tolerance: f64,
}

/// The best point found and what it cost.
#[derive(Clone, Debug, PartialEq)]
pub struct Minimum {
    pub x: Vec<f64>,
    pub value: f64,
    pub evaluations: usize,
    pub iterations: usize,
}

/// The largest step in any coordinate, so that a first step along a large gradient cannot
/// leave the region where the objective is defined at once (in the log-parameters of the
/// likelihood, a factor e³ ≈ 20).
const MAX_STEP: f64 = 3.0;
/// Armijo's sufficient-decrease constant.
const ARMIJO: f64 = 1e-4;
/// Backtracking steps per iteration at most.
const MAX_BACKTRACKS: usize = 12;
/// Extrapolation steps per iteration at most (each triples the step).
const MAX_EXTRAPOLATIONS: usize = 4;

/// Minimises `objective` over the box `lower ≤ x ≤ upper` from `x0` (clamped into the box).
pub fn minimize_in_box<O: SmoothObjective + ?Sized>(
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    objective: &mut O,
    stopping: Stopping,
) -> Minimum {
    let mut eager = Eager {
        objective,
        gradient: vec![0.0; x0.len()],
    };
    minimize_in_box_lazy(x0, lower, upper, &mut eager, stopping)
}

/// [`minimize_in_box`] for an objective that gives its gradient on request: the same
/// iterates, values and gradients (the gradient is asked for at exactly the points whose
/// gradient [`minimize_in_box`] uses), without the gradients of rejected trial points.
pub fn minimize_in_box_lazy<O: LazyGradient + ?Sized>(
    x0: &[f64],
    lower: &[f64],
    upper: &[f64],
    objective: &mut O,
    stopping: Stopping,
) -> Minimum {
    let p = x0.len();
    let project = |x: &mut [f64]| {
        for i in 0..p {
            x[i] = x[i].clamp(lower[i], upper[i]);
        }
    };
    let mut x = x0.to_vec();
    project(&mut x);
    let mut g = vec![0.0; p];
    let mut f = objective.value(&x);
    let mut evaluations = 1;
    let mut iterations = 0;
    if !f.is_finite() {
        return Minimum {
            x,
            value: f,
            evaluations,
            iterations,
        };
    }
    objective.gradient(&x, &mut g);
    // Inverse Hessian approximation, row-major p×p: the identity until the first curvature
    // pair gives it a scale (`scaled`).
    let mut h = identity(p);
    let mut scaled = false;
    let (mut x_new, mut g_new, mut d) = (vec![0.0; p], vec![0.0; p], vec![0.0; p]);
    let mut held = vec![false; p];
    while evaluations < stopping.max_evaluations {
        // Projected gradient: the step −g clipped by the box.
        let pg = (0..p)
            .map(|i| ((x[i] - g[i]).clamp(lower[i], upper[i]) - x[i]).abs())
            .fold(0.0, f64::max);
        if pg < stopping.gradient_tolerance {
            break;
        }
        // Active set with the ε of Bertsekas: near a bound and pushed against it.
        let eps = pg.min(1e-3);
        for i in 0..p {
            held[i] =
                (x[i] <= lower[i] + eps && g[i] > 0.0) || (x[i] >= upper[i] - eps && g[i] < 0.0);
        }
        for i in 0..p {
            d[i] = if held[i] {
                0.0
            } else {
                -(0..p)
                    .filter(|&j| !held[j])
                    .map(|j| h[i * p + j] * g[j])
                    .sum::<f64>()
            };
        }
        let mut slope: f64 = (0..p).map(|i| d[i] * g[i]).sum();
        if slope.is_nan() || slope >= 0.0 {
            // Not a descent direction (H has lost its meaning): steepest descent, fresh H.
            h = identity(p);
            scaled = false;
            for i in 0..p {
                d[i] = if held[i] { 0.0 } else { -g[i] };
            }
            slope = (0..p).map(|i| d[i] * g[i]).sum();
            if slope.is_nan() || slope >= 0.0 {
                break;
            }
        }
        let longest = d.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        // Without curvature information yet (H the identity), −g has no natural length: the
        // first trial moves the largest coordinate by one unit (a factor e in the likelihood's
        // log-parameters).
        let mut alpha = if !scaled {
            1.0 / longest
        } else if longest > MAX_STEP {
            MAX_STEP / longest
        } else {
            1.0
        };
        let mut accepted = None;
        for _ in 0..MAX_BACKTRACKS {
            for i in 0..p {
                x_new[i] = x[i] + alpha * d[i];
            }
            project(&mut x_new);
            let f_new = objective.value(&x_new);
            evaluations += 1;
            // Armijo along the projection arc: the decrease the gradient promises for the
            // step actually taken.
            let promised: f64 = (0..p).map(|i| g[i] * (x_new[i] - x[i])).sum();
            if f_new.is_finite() && f_new <= f + ARMIJO * promised {
                objective.gradient(&x_new, &mut g_new);
                accepted = Some(f_new);
                break;
            }
            if evaluations >= stopping.max_evaluations {
                break;
            }
            // Minimiser of the quadratic through f, the slope and f_new, kept in [0.1, 0.5]α.
            let next = if f_new.is_finite() {
                let denom = 2.0 * (f_new - f - slope * alpha);
                if denom > 0.0 {
                    (-slope * alpha * alpha / denom).clamp(0.1 * alpha, 0.5 * alpha)
                } else {
                    0.5 * alpha
                }
            } else {
                0.25 * alpha
            };
            alpha = next;
        }
        let Some(mut f_new) = accepted else { break };
        // Extrapolation (the bracketing phase of a Wolfe line search, Nocedal & Wright
        // Algorithm 3.5): while the slope at the new point is still steep (the curvature
        // condition gᵀ_new d ≥ 0.9 gᵀd fails) and the step was not cut back, try a step three
        // times as long, keeping it if it is lower. In a concave region (no usable curvature
        // for BFGS) the steps would otherwise stay as short as the first.
        let mut tried = 0;
        while tried < MAX_EXTRAPOLATIONS && evaluations < stopping.max_evaluations {
            let slope_new: f64 = (0..p).map(|i| g_new[i] * d[i]).sum();
            let cut_back = (0..p).any(|i| x_new[i] != x[i] + alpha * d[i]);
            if slope_new >= 0.9 * slope || cut_back {
                break;
            }
            tried += 1;
            let longer = 3.0 * alpha;
            let mut x_far = vec![0.0; p];
            for i in 0..p {
                x_far[i] = x[i] + longer * d[i];
            }
            project(&mut x_far);
            let f_far = objective.value(&x_far);
            evaluations += 1;
            if !(f_far.is_finite() && f_far < f_new) {
                break;
            }
            let mut g_far = vec![0.0; p];
            objective.gradient(&x_far, &mut g_far);
            alpha = longer;
            x_new = x_far;
            g_new = g_far;
            f_new = f_far;
        }
        iterations += 1;
        let decrease = f - f_new;
        let s: Vec<f64> = (0..p).map(|i| x_new[i] - x[i]).collect();
        let y: Vec<f64> = (0..p).map(|i| g_new[i] - g[i]).collect();
        let sy: f64 = s.iter().zip(&y).map(|(a, b)| a * b).sum();
        let yy: f64 = y.iter().map(|v| v * v).sum();
        if sy > 1e-12 * yy.sqrt() * s.iter().map(|v| v * v).sum::<f64>().sqrt() && sy > 0.0 {
            if !scaled {
                // Nocedal & Wright eq. 6.20: H₀ = (sᵀy / yᵀy)·I before the first update.
                let gamma = sy / yy;
                h = identity(p);
                h.iter_mut().for_each(|v| *v *= gamma);
                scaled = true;
            }
            bfgs_update(&mut h, &s, &y, sy);
        }
        x.copy_from_slice(&x_new);
        g.copy_from_slice(&g_new);
        f = f_new;
        if decrease < stopping.value_tolerance {
            break;
        }
    }
    Minimum {
        x,
        value: f,
        evaluations,
        iterations,
    }
}

fn identity(p: usize) -> Vec<f64> {
    let mut h = vec![0.0; p * p];
    for i in 0..p {
        h[i * p + i] = 1.0;
    }
    h
}

/// `H ← (I − ρsyᵀ) H (I − ρysᵀ) + ρssᵀ`, ρ = 1/sᵀy (Nocedal & Wright eq. 6.17), expanded as
/// `H − ρ(s(Hy)ᵀ + (Hy)sᵀ) + (ρ²·yᵀHy + ρ)ssᵀ`.
fn bfgs_update(h: &mut [f64], s: &[f64], y: &[f64], sy: f64) {
    let p = s.len();
    let rho = 1.0 / sy;
    let hy: Vec<f64> = (0..p)
        .map(|i| (0..p).map(|j| h[i * p + j] * y[j]).sum())
        .collect();
    let yhy: f64 = y.iter().zip(&hy).map(|(a, b)| a * b).sum();
    let c = rho * rho * yhy + rho;
    for i in 0..p {
        for j in 0..p {
            h[i * p + j] += -rho * (s[i] * hy[j] + hy[i] * s[j]) + c * s[i] * s[j];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STOP: Stopping = Stopping {
        max_evaluations: 500,
        gradient_tolerance: 1e-9,
        value_tolerance: 0.0,
    };

    #[test]
    fn finds_the_minimum_of_rosenbrock_inside_the_box() {
        let mut f = |x: &[f64], g: &mut [f64]| {
            g[0] = -2.0 * (1.0 - x[0]) - 400.0 * x[0] * (x[1] - x[0] * x[0]);
            g[1] = 200.0 * (x[1] - x[0] * x[0]);
            (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2)
        };
        let m = minimize_in_box(&[-1.2, 1.0], &[-5.0; 2], &[5.0; 2], &mut f, STOP);
        assert!(
            (m.x[0] - 1.0).abs() < 1e-5 && (m.x[1] - 1.0).abs() < 1e-5,
            "{m:?}"
        );
        assert!(m.evaluations < 200, "{m:?}");
    }

    #[test]
    fn stops_on_the_bound_where_the_unconstrained_minimum_lies_outside() {
        // Σ w_i (x_i − c_i)², c = (−2, 0.5, 3) in the box [−1, 2]³: the minimum is (−1, 0.5, 2),
        // with the first and last coordinates on a bound (KKT: gradient pointing outwards).
        let (c, w) = ([-2.0, 0.5, 3.0], [1.0, 10.0, 0.1]);
        let mut f = |x: &[f64], g: &mut [f64]| {
            for i in 0..3 {
                g[i] = 2.0 * w[i] * (x[i] - c[i]);
            }
            (0..3).map(|i| w[i] * (x[i] - c[i]).powi(2)).sum()
        };
        let m = minimize_in_box(&[0.0; 3], &[-1.0; 3], &[2.0; 3], &mut f, STOP);
        assert_eq!(m.x[0], -1.0);
        assert_eq!(m.x[2], 2.0);
        assert!((m.x[1] - 0.5).abs() < 1e-8, "{m:?}");
    }

    #[test]
    fn an_undefined_region_shortens_the_step() {
        // Defined only for x < 1; the minimum of (x − 0.9)² is just below the edge, and the
        // first steps from −3 overshoot into the undefined region.
        let mut f = |x: &[f64], g: &mut [f64]| {
            if x[0] >= 1.0 {
                return f64::INFINITY;
            }
            g[0] = 2.0 * (x[0] - 0.9) * 50.0;
            50.0 * (x[0] - 0.9).powi(2)
        };
        let m = minimize_in_box(&[-3.0], &[-10.0], &[10.0], &mut f, STOP);
        assert!((m.x[0] - 0.9).abs() < 1e-6, "{m:?}");
    }

    /// A [`LazyGradient`] from a value and a gradient function, counting the gradients asked
    /// for; `value` must hold the point the gradient is asked at.
    struct Counting<V, G> {
        value: V,
        gradient: G,
        last: Vec<f64>,
        gradients: usize,
    }

    impl<V: FnMut(&[f64]) -> f64, G: FnMut(&[f64], &mut [f64])> LazyGradient for Counting<V, G> {
        fn value(&mut self, x: &[f64]) -> f64 {
            self.last = x.to_vec();
            (self.value)(x)
        }
        fn gradient(&mut self, x: &[f64], g: &mut [f64]) {
            assert_eq!(
                x,
                &self.last[..],
                "the gradient of a point other than the latest"
            );
            self.gradients += 1;
            (self.gradient)(x, g)
        }
    }

    /// A value function, its gradient and a start.
    type Case<'f> = (
        &'f dyn Fn(&[f64]) -> f64,
        &'f dyn Fn(&[f64], &mut [f64]),
        [f64; 2],
    );

    #[test]
    fn lazy_gradients_give_the_same_iterates_with_fewer_gradients() {
        // Rosenbrock, and a function undefined beyond x0 = 1 whose first steps overshoot
        // (rejected trials), in two dimensions.
        let rosen = |x: &[f64]| (1.0 - x[0]).powi(2) + 100.0 * (x[1] - x[0] * x[0]).powi(2);
        let rosen_g = |x: &[f64], g: &mut [f64]| {
            g[0] = -2.0 * (1.0 - x[0]) - 400.0 * x[0] * (x[1] - x[0] * x[0]);
            g[1] = 200.0 * (x[1] - x[0] * x[0]);
        };
        let edge = |x: &[f64]| {
            if x[0] >= 1.0 {
                f64::INFINITY
            } else {
                50.0 * (x[0] - 0.9).powi(2) + (x[1] - 2.0).powi(2)
            }
        };
        let edge_g = |x: &[f64], g: &mut [f64]| {
            g[0] = 100.0 * (x[0] - 0.9);
            g[1] = 2.0 * (x[1] - 2.0);
        };
        let cases: [Case; 2] = [
            (&rosen, &rosen_g, [-1.2, 1.0]),
            (&edge, &edge_g, [-3.0, 0.0]),
        ];
        let mut rejected_somewhere = false;
        for (value, gradient, x0) in cases {
            let mut eager = |x: &[f64], g: &mut [f64]| {
                gradient(x, g);
                value(x)
            };
            let a = minimize_in_box(&x0, &[-5.0; 2], &[5.0; 2], &mut eager, STOP);
            let mut lazy = Counting {
                value: |x: &[f64]| value(x),
                gradient: |x: &[f64], g: &mut [f64]| gradient(x, g),
                last: Vec::new(),
                gradients: 0,
            };
            let b = minimize_in_box_lazy(&x0, &[-5.0; 2], &[5.0; 2], &mut lazy, STOP);
            assert_eq!(a, b);
            assert!(lazy.gradients <= b.evaluations);
            rejected_somewhere |= lazy.gradients < b.evaluations;
        }
        assert!(rejected_somewhere, "no case rejected a trial point");
    }

    #[test]
    fn an_undefined_start_returns_at_once() {
        let mut f = |_: &[f64], _: &mut [f64]| f64::INFINITY;
        let m = minimize_in_box(&[0.0, 0.0], &[-1.0; 2], &[1.0; 2], &mut f, STOP);
        assert_eq!((m.evaluations, m.iterations), (1, 0));
    }
}
