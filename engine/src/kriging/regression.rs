//! Polynomial trend functions `f(x)` of the universal-kriging model `y(x) = f(x)ᵀβ + z(x)`.
//!
//! The orderings are DACE's (`regpoly0/1/2`), so that β is comparable with the reference:
//! degree 0 `[1]`; degree 1 `[1, x1..xd]`; degree 2
//! `[1, x1..xd, x1x1, x1x2, .., x1xd, x2x2, .., xdxd]`, p = (d+1)(d+2)/2.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// The degree of the polynomial trend.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Regression {
    /// Ordinary kriging: a constant mean (DACE `regpoly0`).
    Constant,
    /// Linear trend (`regpoly1`).
    Linear,
    /// Full quadratic trend (`regpoly2`).
    Quadratic,
}

impl Regression {
    pub const ALL: [Regression; 3] = [
        Regression::Constant,
        Regression::Linear,
        Regression::Quadratic,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Regression::Constant => "constant",
            Regression::Linear => "linear",
            Regression::Quadratic => "quadratic",
        }
    }

    /// Number of regressors p for `dim` inputs.
    pub fn n_terms(self, dim: usize) -> usize {
        match self {
            Regression::Constant => 1,
            Regression::Linear => dim + 1,
            Regression::Quadratic => (dim + 1) * (dim + 2) / 2,
        }
    }

    /// Writes f(x) (p values) into `out`.
    pub fn eval(self, x: &[f64], out: &mut [f64]) {
        let d = x.len();
        debug_assert_eq!(out.len(), self.n_terms(d));
        out[0] = 1.0;
        if self == Regression::Constant {
            return;
        }
        out[1..=d].copy_from_slice(x);
        if self == Regression::Linear {
            return;
        }
        let mut q = d + 1;
        for i in 0..d {
            for j in i..d {
                out[q] = x[i] * x[j];
                q += 1;
            }
        }
    }

    /// Writes the Jacobian ∂f_i/∂x_j into `out`, row-major p×d (DACE's `df`).
    pub fn jacobian(self, x: &[f64], out: &mut [f64]) {
        let d = x.len();
        let p = self.n_terms(d);
        debug_assert_eq!(out.len(), p * d);
        out.fill(0.0);
        if self == Regression::Constant {
            return;
        }
        for j in 0..d {
            out[(1 + j) * d + j] = 1.0;
        }
        if self == Regression::Linear {
            return;
        }
        let mut q = d + 1;
        for i in 0..d {
            for j in i..d {
                // ∂(x_i x_j)/∂x_i = x_j, ∂/∂x_j = x_i (2 x_i on the diagonal).
                out[q * d + i] += x[j];
                out[q * d + j] += x[i];
                q += 1;
            }
        }
    }
}

impl fmt::Display for Regression {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Regression {
    type Err = String;

    /// Accepts `constant|linear|quadratic`, the degrees `0|1|2` and DACE's `regpoly0/1/2`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "constant" | "0" | "poly0" | "regpoly0" => Ok(Regression::Constant),
            "linear" | "1" | "poly1" | "regpoly1" => Ok(Regression::Linear),
            "quadratic" | "2" | "poly2" | "regpoly2" => Ok(Regression::Quadratic),
            _ => Err(format!(
                "unknown regression '{s}', expected one of constant, linear, quadratic"
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn term_counts() {
        assert_eq!(Regression::Constant.n_terms(5), 1);
        assert_eq!(Regression::Linear.n_terms(5), 6);
        assert_eq!(Regression::Quadratic.n_terms(5), 21);
        assert_eq!(Regression::Quadratic.n_terms(2), 6);
    }

    #[test]
    fn quadratic_order_is_dace_order() {
        let mut f = [0.0; 6];
        Regression::Quadratic.eval(&[2.0, 3.0], &mut f);
        assert_eq!(f, [1.0, 2.0, 3.0, 4.0, 6.0, 9.0]);
        let mut f = [0.0; 3];
        Regression::Linear.eval(&[2.0, 3.0], &mut f);
        assert_eq!(f, [1.0, 2.0, 3.0]);
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let x = [0.3, -1.2, 0.7];
        for r in Regression::ALL {
            let p = r.n_terms(3);
            let mut jac = vec![0.0; p * 3];
            r.jacobian(&x, &mut jac);
            for j in 0..3 {
                let h = 1e-6;
                let (mut xp, mut xm) = (x, x);
                xp[j] += h;
                xm[j] -= h;
                let (mut fp, mut fm) = (vec![0.0; p], vec![0.0; p]);
                r.eval(&xp, &mut fp);
                r.eval(&xm, &mut fm);
                for i in 0..p {
                    let fd = (fp[i] - fm[i]) / (2.0 * h);
                    assert!((fd - jac[i * 3 + j]).abs() < 1e-8, "{r} term {i} dim {j}");
                }
            }
        }
    }

    #[test]
    fn parse_names() {
        assert_eq!(
            "regpoly2".parse::<Regression>().unwrap(),
            Regression::Quadratic
        );
        assert_eq!("1".parse::<Regression>().unwrap(), Regression::Linear);
        assert!("cubic".parse::<Regression>().is_err());
    }
}
