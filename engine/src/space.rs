//! The search space: named, bounded continuous inputs, and the map to the unit cube.
//!
//! Strategies work in the unit cube `[0, 1]^d` (so distances and step sizes mean the same in
//! every coordinate); the optimizer maps points to user units when it hands them out.

use serde::{Deserialize, Serialize};

/// One named input with finite bounds `lower < upper`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dimension {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
}

/// A box of named inputs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Space {
    dims: Vec<Dimension>,
}

/// Why a space or a point is invalid. Messages name the input and say expected vs found.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SpaceError {
    #[error("the problem has no inputs")]
    Empty,
    #[error("input '{name}': bounds must be finite with lower < upper, found [{lower}, {upper}]")]
    BadBounds {
        name: String,
        lower: f64,
        upper: f64,
    },
    #[error("input names must be unique: '{0}' appears twice")]
    DuplicateName(String),
    #[error("x has {found} values, the problem has {expected} inputs")]
    WrongLength { found: usize, expected: usize },
    #[error("x[{index}] ('{name}') = {value} is not a finite number")]
    NonFinite {
        index: usize,
        name: String,
        value: f64,
    },
    #[error("x[{index}] ('{name}') = {value} is outside [{lower}, {upper}]")]
    OutOfBounds {
        index: usize,
        name: String,
        value: f64,
        lower: f64,
        upper: f64,
    },
}

impl Space {
    pub fn new(dims: Vec<Dimension>) -> Result<Self, SpaceError> {
        if dims.is_empty() {
            return Err(SpaceError::Empty);
        }
        for (i, d) in dims.iter().enumerate() {
            if !(d.lower.is_finite() && d.upper.is_finite() && d.lower < d.upper) {
                return Err(SpaceError::BadBounds {
                    name: d.name.clone(),
                    lower: d.lower,
                    upper: d.upper,
                });
            }
            if dims[..i].iter().any(|o| o.name == d.name) {
                return Err(SpaceError::DuplicateName(d.name.clone()));
            }
        }
        Ok(Space { dims })
    }

    /// A space from `(lower, upper)` pairs named `x0, x1, ...`.
    pub fn from_bounds(bounds: &[(f64, f64)]) -> Result<Self, SpaceError> {
        Space::new(
            bounds
                .iter()
                .enumerate()
                .map(|(i, &(lower, upper))| Dimension {
                    name: format!("x{i}"),
                    lower,
                    upper,
                })
                .collect(),
        )
    }

    pub fn dim(&self) -> usize {
        self.dims.len()
    }

    pub fn dims(&self) -> &[Dimension] {
        &self.dims
    }

    /// `x` by input name.
    pub fn params(&self, x: &[f64]) -> crate::params::Params {
        let names: Vec<&str> = self.dims.iter().map(|d| d.name.as_str()).collect();
        crate::params::Params::zip(&names, x)
    }

    /// The names of the inputs of `x` that lie on a bound (within a millionth of the range).
    pub fn on_bounds(&self, x: &[f64]) -> Vec<String> {
        self.dims
            .iter()
            .zip(x)
            .filter(|(d, v)| {
                let tol = 1e-6 * (d.upper - d.lower);
                (*v - d.lower).abs() <= tol || (d.upper - *v).abs() <= tol
            })
            .map(|(d, _)| d.name.clone())
            .collect()
    }

    /// User units → unit cube.
    pub fn to_unit(&self, x: &[f64]) -> Vec<f64> {
        x.iter()
            .zip(&self.dims)
            .map(|(v, d)| (v - d.lower) / (d.upper - d.lower))
            .collect()
    }

    /// Unit cube → user units. Values are clamped into the box so rounding can never produce
    /// a point outside the bounds.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        u.iter()
            .zip(&self.dims)
            .map(|(v, d)| (d.lower + v * (d.upper - d.lower)).clamp(d.lower, d.upper))
            .collect()
    }

    /// Checks a user-unit point: length, finiteness and bounds.
    pub fn check(&self, x: &[f64]) -> Result<(), SpaceError> {
        if x.len() != self.dim() {
            return Err(SpaceError::WrongLength {
                found: x.len(),
                expected: self.dim(),
            });
        }
        for (i, (v, d)) in x.iter().zip(&self.dims).enumerate() {
            if !v.is_finite() {
                return Err(SpaceError::NonFinite {
                    index: i,
                    name: d.name.clone(),
                    value: *v,
                });
            }
            if *v < d.lower || *v > d.upper {
                return Err(SpaceError::OutOfBounds {
                    index: i,
                    name: d.name.clone(),
                    value: *v,
                    lower: d.lower,
                    upper: d.upper,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unit_cube_round_trip() {
        let s = Space::from_bounds(&[(-5.0, 10.0), (0.0, 15.0)]).unwrap();
        let x = [2.5, 3.0];
        let u = s.to_unit(&x);
        assert_eq!(u, vec![0.5, 0.2]);
        let back = s.from_unit(&u);
        assert!((back[0] - 2.5).abs() < 1e-15 && (back[1] - 3.0).abs() < 1e-15);
        assert_eq!(s.from_unit(&[1.0 + 1e-16, -1e-17]), vec![10.0, 0.0]);
    }

    #[test]
    fn rejects_bad_spaces_and_points() {
        assert!(matches!(
            Space::from_bounds(&[(1.0, 1.0)]),
            Err(SpaceError::BadBounds { .. })
        ));
        assert!(Space::from_bounds(&[(0.0, f64::NAN)]).is_err());
        assert!(Space::from_bounds(&[(2.0, 1.0)]).is_err());
        assert_eq!(Space::from_bounds(&[]), Err(SpaceError::Empty));
        let s = Space::from_bounds(&[(0.0, 1.0), (0.0, 1.0)]).unwrap();
        assert_eq!(
            s.check(&[0.5]).unwrap_err().to_string(),
            "x has 1 values, the problem has 2 inputs"
        );
        assert!(s.check(&[0.5, f64::NAN]).is_err());
        assert!(s
            .check(&[0.5, 1.5])
            .unwrap_err()
            .to_string()
            .contains("outside"));
        assert!(s.check(&[0.5, 1.0]).is_ok());
    }
}
