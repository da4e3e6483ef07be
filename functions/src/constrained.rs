//! Constrained test problems with published optima: an objective to minimise and constraint
//! values `g_j(x) ≤ 0` (feasible when every one is at most 0).
//!
//! | problem  | box                  | constraints | minimum            | at                          | source |
//! |----------|----------------------|-------------|--------------------|-----------------------------|--------|
//! | `g24`    | `[0,3]×[0,4]`        | 2           | −5.508013271595479 | (2.329520197477623, 3.178493074175742) | Floudas & Pardalos 1987; CEC 2006 (Liang et al. 2006) g24; egobox's constrained test |
//! | `g06`    | `[13,100]×[0,100]`   | 2           | −6961.81387558015  | (14.095, 0.8429607892154795) | CEC 2006 g06 |
//! | `gomez3` | `[−1,1]²`            | 1           | −0.9711            | (0.1093, −0.6234)           | Gomez & Levy 1982, problem 3; Picheny et al. 2016 |

use std::f64::consts::PI;

/// One of the constrained problems.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ConstrainedFunction {
    G24,
    G06,
    Gomez3,
}

impl ConstrainedFunction {
    pub const ALL: [ConstrainedFunction; 3] = [
        ConstrainedFunction::G24,
        ConstrainedFunction::G06,
        ConstrainedFunction::Gomez3,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ConstrainedFunction::G24 => "g24",
            ConstrainedFunction::G06 => "g06",
            ConstrainedFunction::Gomez3 => "gomez3",
        }
    }

    pub fn from_name(name: &str) -> Option<ConstrainedFunction> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// The box, per input.
    pub fn bounds(self) -> Vec<(f64, f64)> {
        match self {
            ConstrainedFunction::G24 => vec![(0.0, 3.0), (0.0, 4.0)],
            ConstrainedFunction::G06 => vec![(13.0, 100.0), (0.0, 100.0)],
            ConstrainedFunction::Gomez3 => vec![(-1.0, 1.0), (-1.0, 1.0)],
        }
    }

    pub fn dim(self) -> usize {
        self.bounds().len()
    }

    /// Number of constraints (`g1`, `g2`, ...).
    pub fn constraints(self) -> usize {
        match self {
            ConstrainedFunction::Gomez3 => 1,
            _ => 2,
        }
    }

    /// The published minimum of the objective over the feasible set.
    pub fn minimum(self) -> f64 {
        match self {
            ConstrainedFunction::G24 => -5.508_013_271_595_479,
            ConstrainedFunction::G06 => -6_961.813_875_580_15,
            ConstrainedFunction::Gomez3 => -0.9711,
        }
    }

    /// Where the minimum is.
    pub fn argmin(self) -> Vec<f64> {
        match self {
            ConstrainedFunction::G24 => vec![2.329_520_197_477_623, 3.178_493_074_175_742],
            ConstrainedFunction::G06 => vec![14.095, 0.842_960_789_215_479_5],
            ConstrainedFunction::Gomez3 => vec![0.1093, -0.6234],
        }
    }

    /// The objective and the constraint values at `x` (feasible when every `g ≤ 0`).
    pub fn eval(self, x: &[f64]) -> (f64, Vec<f64>) {
        let (a, b) = (x[0], x[1]);
        match self {
            ConstrainedFunction::G24 => (
                -a - b,
                vec![
                    -2.0 * a.powi(4) + 8.0 * a.powi(3) - 8.0 * a * a + b - 2.0,
                    -4.0 * a.powi(4) + 32.0 * a.powi(3) - 88.0 * a * a + 96.0 * a + b - 36.0,
                ],
            ),
            ConstrainedFunction::G06 => (
                (a - 10.0).powi(3) + (b - 20.0).powi(3),
                vec![
                    -(a - 5.0).powi(2) - (b - 5.0).powi(2) + 100.0,
                    (a - 6.0).powi(2) + (b - 5.0).powi(2) - 82.81,
                ],
            ),
            ConstrainedFunction::Gomez3 => (
                (4.0 - 2.1 * a * a + a.powi(4) / 3.0) * a * a
                    + a * b
                    + (-4.0 + 4.0 * b * b) * b * b,
                vec![-(4.0 * PI * a).sin() + 2.0 * (2.0 * PI * b).sin().powi(2)],
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_published_optima_are_feasible_and_have_the_published_values() {
        for f in ConstrainedFunction::ALL {
            let (y, g) = f.eval(&f.argmin());
            let tol = if f == ConstrainedFunction::Gomez3 {
                1e-3
            } else {
                1e-9
            };
            assert!(
                (y - f.minimum()).abs() <= tol * f.minimum().abs(),
                "{f:?}: {y}"
            );
            // On the boundary of the active constraints (4 digits for gomez3's rounded point).
            let slack = if f == ConstrainedFunction::Gomez3 {
                1e-2
            } else {
                1e-6
            };
            assert!(g.iter().all(|v| *v <= slack), "{f:?}: {g:?}");
        }
    }

    #[test]
    fn no_feasible_grid_point_beats_the_published_minimum() {
        // An independent check of the formulas: a dense grid finds nothing feasible below the
        // published minimum (beyond the grid's resolution), and something close to it.
        let grid = |f: ConstrainedFunction, b: &[(f64, f64)]| {
            let n = 600;
            let mut best = f64::INFINITY;
            for i in 0..=n {
                for j in 0..=n {
                    let x = [
                        b[0].0 + (b[0].1 - b[0].0) * i as f64 / n as f64,
                        b[1].0 + (b[1].1 - b[1].0) * j as f64 / n as f64,
                    ];
                    let (y, g) = f.eval(&x);
                    if g.iter().all(|v| *v <= 0.0) {
                        best = best.min(y);
                    }
                }
            }
            best
        };
        for f in ConstrainedFunction::ALL {
            let b = f.bounds();
            let m = f.minimum();
            let whole = grid(f, &b);
            assert!(whole >= m - 1e-4 * m.abs(), "{f:?}: grid {whole} below {m}");
            // Near the published optimum (g06's feasible set is a thin crescent).
            let near: Vec<(f64, f64)> = b
                .iter()
                .zip(f.argmin())
                .map(|(&(lo, hi), a)| {
                    (
                        (a - 0.02 * (hi - lo)).max(lo),
                        (a + 0.02 * (hi - lo)).min(hi),
                    )
                })
                .collect();
            let best = grid(f, &near);
            assert!(best >= m - 1e-4 * m.abs(), "{f:?}: grid {best} below {m}");
            assert!(best >= m - 1e-4 * m.abs(), "{f:?}: grid {best} below {m}");
            assert!(
                best <= m + 0.01 * m.abs(),
                "{f:?}: grid best {best} far from {m}"
            );
        }
    }
}
