//! The search space: named inputs, each continuous, integer or ordinal, on a linear or log
//! scale, or fixed; and the map between a point in user units and the unit cube the strategies
//! and the kriging model work in (docs/design.md, "Problem model").
//!
//! - Only the free (not fixed) inputs have a unit coordinate; a fixed input is put back into
//!   every point the optimizer hands out.
//! - A continuous input maps linearly, or linearly in ln x on a log scale.
//! - An integer input `lo..=hi` owns the padded interval `[lo − ½, hi + ½]` (in ln on a log
//!   scale), so every integer gets an equal share of the unit interval, the ends included; a
//!   unit value maps to the nearest integer, and the integer back to the centre of its share.
//! - An ordinal input with levels `v_0 < … < v_{m−1}` maps its index the same way (level i at
//!   `(i + ½)/m`): ordered, equally spaced, whatever the levels' values.
//!
//! [`Space::snap`] maps any unit point to the unit point of the valid point nearest it; the
//! strategies score candidates at snapped points, so the model and the distance criterion see
//! the point that will be evaluated.

use crate::params::Params;
use serde::{Deserialize, Serialize};

/// What values an input takes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Kind {
    #[default]
    Continuous,
    /// Whole numbers between the (whole) bounds.
    Integer,
    /// One of these values, in increasing order.
    Ordinal { levels: Vec<f64> },
}

/// How a continuous or integer input is spread over its unit coordinate.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum Scale {
    #[default]
    Linear,
    /// Equal ratios take equal steps: for a gain or a time constant that spans decades.
    Log,
}

/// One named input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dimension {
    pub name: String,
    pub lower: f64,
    pub upper: f64,
    pub kind: Kind,
    pub scale: Scale,
    /// Held at this value: the input leaves the search.
    pub fixed: Option<f64>,
}

impl Dimension {
    /// A continuous, linear, free input.
    pub fn continuous(name: &str, lower: f64, upper: f64) -> Self {
        Dimension {
            name: name.to_string(),
            lower,
            upper,
            kind: Kind::Continuous,
            scale: Scale::Linear,
            fixed: None,
        }
    }

    fn is_discrete(&self) -> bool {
        !matches!(self.kind, Kind::Continuous)
    }

    /// The padded interval the unit coordinate spans, in the scale's own units.
    fn span(&self) -> (f64, f64) {
        let (lo, hi) = match &self.kind {
            Kind::Continuous => (self.lower, self.upper),
            Kind::Integer => (self.lower - 0.5, self.upper + 0.5),
            Kind::Ordinal { levels } => (-0.5, levels.len() as f64 - 0.5),
        };
        match (self.scale, &self.kind) {
            (Scale::Log, Kind::Ordinal { .. }) | (Scale::Linear, _) => (lo, hi),
            (Scale::Log, _) => (lo.ln(), hi.ln()),
        }
    }

    /// A user value's position in the scale's units (an ordinal's level index).
    fn scaled(&self, x: f64) -> f64 {
        match (&self.kind, self.scale) {
            (Kind::Ordinal { levels }, _) => nearest_level(levels, x) as f64,
            (_, Scale::Log) => x.ln(),
            (_, Scale::Linear) => x,
        }
    }

    /// Unit coordinate → the valid user value it stands for.
    fn value(&self, u: f64) -> f64 {
        let (a, b) = self.span();
        let t = a + u.clamp(0.0, 1.0) * (b - a);
        match &self.kind {
            Kind::Continuous => {
                let v = match self.scale {
                    Scale::Linear => t,
                    Scale::Log => t.exp(),
                };
                v.clamp(self.lower, self.upper)
            }
            Kind::Integer => {
                let v = match self.scale {
                    Scale::Linear => t,
                    Scale::Log => t.exp(),
                };
                v.round().clamp(self.lower, self.upper)
            }
            Kind::Ordinal { levels } => {
                let i = (t.round().max(0.0) as usize).min(levels.len() - 1);
                levels[i]
            }
        }
    }

    /// A valid user value → its unit coordinate.
    fn unit(&self, x: f64) -> f64 {
        let (a, b) = self.span();
        ((self.scaled(x) - a) / (b - a)).clamp(0.0, 1.0)
    }

    /// Whether `x` is a value this input takes.
    fn admits(&self, x: f64) -> bool {
        if let Some(f) = self.fixed {
            return x == f;
        }
        match &self.kind {
            Kind::Continuous => x >= self.lower && x <= self.upper,
            Kind::Integer => x >= self.lower && x <= self.upper && x.fract() == 0.0,
            Kind::Ordinal { levels } => levels.contains(&x),
        }
    }

    /// How many values a discrete input takes (`None` for a continuous one).
    fn cardinality(&self) -> Option<f64> {
        match &self.kind {
            Kind::Continuous => None,
            Kind::Integer => Some(self.upper - self.lower + 1.0),
            Kind::Ordinal { levels } => Some(levels.len() as f64),
        }
    }
}

/// The index of the level nearest `x`.
fn nearest_level(levels: &[f64], x: f64) -> usize {
    let mut best = 0;
    for (i, l) in levels.iter().enumerate() {
        if (l - x).abs() < (levels[best] - x).abs() {
            best = i;
        }
    }
    best
}

/// A box of named inputs, some of them fixed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Space {
    dims: Vec<Dimension>,
    /// Indices of the inputs that are searched (not fixed), in order.
    free: Vec<usize>,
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
    #[error("input '{name}': {message}")]
    BadInput { name: String, message: String },
    #[error("every input is fixed: there is nothing to search")]
    AllFixed,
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
    #[error("x[{index}] ('{name}') = {value} is not one of its values ({expected})")]
    NotAValue {
        index: usize,
        name: String,
        value: f64,
        expected: String,
    },
}

fn bad(d: &Dimension, message: String) -> SpaceError {
    SpaceError::BadInput {
        name: d.name.clone(),
        message,
    }
}

/// Checks one input's declaration.
fn validate(d: &Dimension) -> Result<(), SpaceError> {
    if let Kind::Ordinal { levels } = &d.kind {
        if levels.is_empty() {
            return Err(bad(
                d,
                "levels: expected at least one value, found none".into(),
            ));
        }
        if let Some(v) = levels.iter().find(|v| !v.is_finite()) {
            return Err(bad(d, format!("levels: {v} is not a finite number")));
        }
        if let Some(w) = levels.windows(2).find(|w| w[0] >= w[1]) {
            return Err(bad(
                d,
                format!(
                    "levels must be in increasing order, found {} before {}",
                    w[0], w[1]
                ),
            ));
        }
        if d.scale == Scale::Log {
            return Err(bad(
                d,
                "scale = \"log\" applies to continuous and integer inputs; an ordinal input's \
                 levels are spaced by their order"
                    .into(),
            ));
        }
    } else if !(d.lower.is_finite() && d.upper.is_finite() && d.lower < d.upper) {
        // One value is a valid integer range only as a fixed input (checked below).
        let single_integer = d.kind == Kind::Integer && d.lower == d.upper && d.lower.is_finite();
        if !single_integer {
            return Err(SpaceError::BadBounds {
                name: d.name.clone(),
                lower: d.lower,
                upper: d.upper,
            });
        }
    }
    if d.kind == Kind::Integer && (d.lower.fract() != 0.0 || d.upper.fract() != 0.0) {
        return Err(bad(
            d,
            format!(
                "an integer input needs whole-number bounds, found lower = {}, upper = {}",
                d.lower, d.upper
            ),
        ));
    }
    if d.scale == Scale::Log && d.lower <= 0.0 {
        return Err(bad(
            d,
            format!(
                "scale = \"log\" needs a range above 0, found lower = {} (shift the input, or \
                 use a linear scale)",
                d.lower
            ),
        ));
    }
    if let Some(f) = d.fixed {
        let free = Dimension {
            fixed: None,
            ..d.clone()
        };
        if !f.is_finite() || !free.admits(f) {
            let what = match &d.kind {
                Kind::Continuous => format!("inside [{}, {}]", d.lower, d.upper),
                Kind::Integer => format!("a whole number in [{}, {}]", d.lower, d.upper),
                Kind::Ordinal { levels } => format!("one of the levels {levels:?}"),
            };
            return Err(bad(d, format!("fixed = {f}: expected {what}")));
        }
    }
    Ok(())
}

impl Space {
    pub fn new(mut dims: Vec<Dimension>) -> Result<Self, SpaceError> {
        if dims.is_empty() {
            return Err(SpaceError::Empty);
        }
        for (i, d) in dims.iter_mut().enumerate() {
            if let Kind::Ordinal { levels } = &d.kind {
                // The bounds of an ordinal input are its extreme levels.
                if let (Some(lo), Some(hi)) = (levels.first(), levels.last()) {
                    d.lower = *lo;
                    d.upper = *hi;
                }
            }
            validate(d)?;
            let _ = i;
        }
        for (i, d) in dims.iter().enumerate() {
            if dims[..i].iter().any(|o| o.name == d.name) {
                return Err(SpaceError::DuplicateName(d.name.clone()));
            }
        }
        let free: Vec<usize> = (0..dims.len())
            .filter(|&i| dims[i].fixed.is_none())
            .collect();
        if free.is_empty() {
            return Err(SpaceError::AllFixed);
        }
        Ok(Space { dims, free })
    }

    /// A space from `(lower, upper)` pairs named `x0, x1, ...`, all continuous.
    pub fn from_bounds(bounds: &[(f64, f64)]) -> Result<Self, SpaceError> {
        Space::new(
            bounds
                .iter()
                .enumerate()
                .map(|(i, &(lower, upper))| Dimension::continuous(&format!("x{i}"), lower, upper))
                .collect(),
        )
    }

    /// The number of searched inputs: the dimension of the unit cube strategies work in.
    pub fn dim(&self) -> usize {
        self.free.len()
    }

    /// The number of inputs of a user point (fixed ones included).
    pub fn n_inputs(&self) -> usize {
        self.dims.len()
    }

    /// Every input, fixed ones included, in the problem's order.
    pub fn dims(&self) -> &[Dimension] {
        &self.dims
    }

    /// The searched inputs, in order.
    pub fn free_dims(&self) -> impl Iterator<Item = &Dimension> {
        self.free.iter().map(|&i| &self.dims[i])
    }

    /// Whether any searched input is integer or ordinal (points must then be snapped).
    pub fn is_discrete(&self) -> bool {
        self.free_dims().any(Dimension::is_discrete)
    }

    /// The number of distinct points when every searched input is discrete (as a float: it can
    /// be astronomically large), else `None`.
    pub fn cardinality(&self) -> Option<f64> {
        self.free_dims()
            .map(Dimension::cardinality)
            .try_fold(1.0, |acc, c| c.map(|c| acc * c))
    }

    /// `x` by input name.
    pub fn params(&self, x: &[f64]) -> Params {
        let names: Vec<&str> = self.dims.iter().map(|d| d.name.as_str()).collect();
        Params::zip(&names, x)
    }

    /// The names of the searched continuous and integer inputs of `x` that lie on a bound
    /// (within a millionth of the range).
    pub fn on_bounds(&self, x: &[f64]) -> Vec<String> {
        self.dims
            .iter()
            .zip(x)
            .filter(|(d, _)| d.fixed.is_none() && !matches!(d.kind, Kind::Ordinal { .. }))
            .filter(|(d, v)| {
                let tol = 1e-6 * (d.upper - d.lower);
                (*v - d.lower).abs() <= tol || (d.upper - *v).abs() <= tol
            })
            .map(|(d, _)| d.name.clone())
            .collect()
    }

    /// User units (every input) → unit cube (the searched inputs).
    pub fn to_unit(&self, x: &[f64]) -> Vec<f64> {
        self.free.iter().map(|&i| self.dims[i].unit(x[i])).collect()
    }

    /// Unit cube → user units: every searched input snapped to a value it takes and kept in
    /// its bounds, every fixed input at its value.
    pub fn from_unit(&self, u: &[f64]) -> Vec<f64> {
        let mut x: Vec<f64> = self
            .dims
            .iter()
            .map(|d| d.fixed.unwrap_or(d.lower))
            .collect();
        for (k, &i) in self.free.iter().enumerate() {
            x[i] = self.dims[i].value(u.get(k).copied().unwrap_or(0.0));
        }
        x
    }

    /// The unit point of the valid point nearest `u` (`u` itself on a continuous space, up to
    /// clamping into the cube and a log round trip).
    pub fn snap(&self, u: &[f64]) -> Vec<f64> {
        if !self.is_discrete() {
            return u.iter().map(|v| v.clamp(0.0, 1.0)).collect();
        }
        self.to_unit(&self.from_unit(u))
    }

    /// Checks a user-unit point: length, finiteness, bounds, whole numbers, levels and fixed
    /// values.
    pub fn check(&self, x: &[f64]) -> Result<(), SpaceError> {
        if x.len() != self.n_inputs() {
            return Err(SpaceError::WrongLength {
                found: x.len(),
                expected: self.n_inputs(),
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
            if !d.admits(*v) {
                let expected = match (&d.fixed, &d.kind) {
                    (Some(f), _) => format!("it is fixed at {f}"),
                    (None, Kind::Integer) => "a whole number".into(),
                    (None, Kind::Ordinal { levels }) => format!("the levels {levels:?}"),
                    (None, Kind::Continuous) => "inside its bounds".into(),
                };
                return Err(SpaceError::NotAValue {
                    index: i,
                    name: d.name.clone(),
                    value: *v,
                    expected,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dim(name: &str, lower: f64, upper: f64, kind: Kind, scale: Scale) -> Dimension {
        Dimension {
            name: name.into(),
            lower,
            upper,
            kind,
            scale,
            fixed: None,
        }
    }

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

    /// Every integer gets an equal share of the unit interval, ends included, and maps back
    /// to the centre of its share.
    #[test]
    fn integers_take_equal_shares_and_snap_to_whole_numbers() {
        let s = Space::new(vec![dim("n", 0.0, 3.0, Kind::Integer, Scale::Linear)]).unwrap();
        let mut counts = [0usize; 4];
        for k in 0..4000 {
            let u = (k as f64 + 0.5) / 4000.0;
            let x = s.from_unit(&[u])[0];
            assert_eq!(x.fract(), 0.0);
            counts[x as usize] += 1;
        }
        assert_eq!(counts, [1000; 4]);
        assert_eq!(s.to_unit(&[0.0]), vec![0.125]);
        assert_eq!(s.to_unit(&[3.0]), vec![0.875]);
        assert_eq!(s.snap(&[0.26]), vec![0.375]);
        assert_eq!(s.snap(&s.snap(&[0.26])), s.snap(&[0.26]));
        assert_eq!(s.cardinality(), Some(4.0));
    }

    /// On a log scale equal ratios are equal steps, for continuous and integer inputs.
    #[test]
    fn log_scales_space_decades_evenly() {
        let s = Space::new(vec![
            dim("c", 1e-3, 1e1, Kind::Continuous, Scale::Log),
            dim("k", 1.0, 1000.0, Kind::Integer, Scale::Log),
        ])
        .unwrap();
        let x = s.from_unit(&[0.25, 0.5]);
        assert!((x[0] - 1e-2).abs() < 1e-15, "{}", x[0]);
        // The padded log interval [ln 0.5, ln 1000.5] has its middle at sqrt(0.5·1000.5) ≈ 22.4.
        assert_eq!(x[1], 22.0);
        let u = s.to_unit(&[1e-2, 22.0]);
        assert!((u[0] - 0.25).abs() < 1e-12);
        assert_eq!(s.from_unit(&u), vec![x[0], 22.0]);
    }

    #[test]
    fn ordinal_levels_are_ordered_and_equally_spaced_by_index() {
        let s = Space::new(vec![dim(
            "order",
            0.0,
            0.0,
            Kind::Ordinal {
                levels: vec![1.0, 2.0, 4.0, 8.0],
            },
            Scale::Linear,
        )])
        .unwrap();
        assert_eq!((s.dims()[0].lower, s.dims()[0].upper), (1.0, 8.0));
        assert_eq!(s.from_unit(&[0.0]), vec![1.0]);
        assert_eq!(s.from_unit(&[0.6]), vec![4.0]);
        assert_eq!(s.to_unit(&[8.0]), vec![0.875]);
        assert!(s.check(&[3.0]).unwrap_err().to_string().contains("levels"));
        assert!(s.check(&[4.0]).is_ok());
    }

    #[test]
    fn a_fixed_input_leaves_the_search_and_comes_back_in_every_point() {
        let mut d = dim("b", 0.0, 2.0, Kind::Continuous, Scale::Linear);
        d.fixed = Some(1.0);
        let s = Space::new(vec![dim("a", 0.0, 1.0, Kind::Continuous, Scale::Linear), d]).unwrap();
        assert_eq!((s.dim(), s.n_inputs()), (1, 2));
        assert_eq!(s.from_unit(&[0.25]), vec![0.25, 1.0]);
        assert_eq!(s.to_unit(&[0.25, 1.0]), vec![0.25]);
        assert!(s
            .check(&[0.25, 1.5])
            .unwrap_err()
            .to_string()
            .contains("fixed at 1"));
        let mut all = dim("c", 0.0, 1.0, Kind::Continuous, Scale::Linear);
        all.fixed = Some(0.5);
        assert_eq!(Space::new(vec![all]), Err(SpaceError::AllFixed));
    }

    /// Bad declarations are refused naming the input and what is wrong.
    #[test]
    fn bad_declarations_name_the_input_and_the_key() {
        let msg = |d: Dimension| Space::new(vec![d]).unwrap_err().to_string();
        let m = msg(dim(
            "lv",
            0.0,
            0.0,
            Kind::Ordinal {
                levels: vec![1.0, 3.0, 2.0],
            },
            Scale::Linear,
        ));
        assert!(
            m.contains("'lv'") && m.contains("increasing") && m.contains("3 before 2"),
            "{m}"
        );
        let mut f = dim("g", 0.0, 1.0, Kind::Continuous, Scale::Linear);
        f.fixed = Some(2.0);
        let m = msg(f);
        assert!(
            m.contains("'g'") && m.contains("fixed = 2") && m.contains("[0, 1]"),
            "{m}"
        );
        let m = msg(dim("t", 0.0, 10.0, Kind::Continuous, Scale::Log));
        assert!(
            m.contains("'t'") && m.contains("log") && m.contains("lower = 0"),
            "{m}"
        );
        let m = msg(dim("t", -1.0, 10.0, Kind::Integer, Scale::Log));
        assert!(m.contains("'t'") && m.contains("log"), "{m}");
        let m = msg(dim("n", 0.5, 10.0, Kind::Integer, Scale::Linear));
        assert!(
            m.contains("'n'") && m.contains("whole-number bounds") && m.contains("0.5"),
            "{m}"
        );
        let mut fi = dim("n", 0.0, 10.0, Kind::Integer, Scale::Linear);
        fi.fixed = Some(2.5);
        assert!(msg(fi).contains("a whole number"));
    }
}
