//! Classic analytic test functions for global optimisation, with their boxes and known minima.
//!
//! These are the `--builtin` functions of the CLI (docs/cli.md) and the functions of the `testfns`
//! plugin, which both depend on this crate. It is a plain library (no cdylib, no plugin SDK), so
//! any crate may use it without linking a plugin's exported symbol. All are minimised. Boxes and minima are the usual ones from the literature (e.g. the
//! Surjanovic & Bingham "Virtual Library of Simulation Experiments" definitions):
//!
//! | function     | box               | dim      | minimum     | at                                   |
//! |--------------|-------------------|----------|-------------|--------------------------------------|
//! | `branin`     | `[-5,10]×[0,15]`  | 2        | 0.397887    | (−π, 12.275), (π, 2.275), (9.42478, 2.475) |
//! | `hartmann6`  | `[0,1]^6`         | 6        | −3.32237    | (0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573) |
//! | `ackley`     | `[-5,10]^d`       | d (5)    | 0           | 0                                    |
//! | `rastrigin`  | `[-5.12,5.12]^d`  | d (5)    | 0           | 0                                    |
//! | `rosenbrock` | `[-5,10]^d`       | d (5)    | 0           | (1, …, 1)                            |
//! | `sphere`     | `[-5,5]^d`        | d (5)    | 0           | 0                                    |
//!
//! Several objectives: [`branin_currin`] (two outputs on `[0,1]²`, reference point (18, 6)),
//! the `branin_currin` built-in of [`MultiFunction`].

mod branin_currin;

pub use branin_currin::{
    branin_currin, currin, BRANIN_CURRIN_MAX_HV, BRANIN_CURRIN_OUTPUTS, BRANIN_CURRIN_REFERENCE,
};
use std::f64::consts::{E, PI};

pub mod constrained;
pub use constrained::ConstrainedFunction;

/// The default dimension of the dimension-free functions (the paper's 5-D setting).
pub const DEFAULT_DIM: usize = 5;

/// One of the test functions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TestFunction {
    Branin,
    Hartmann6,
    Ackley,
    Rastrigin,
    Rosenbrock,
    Sphere,
}

impl TestFunction {
    /// Every function, in documentation order.
    pub const ALL: [TestFunction; 6] = [
        TestFunction::Branin,
        TestFunction::Hartmann6,
        TestFunction::Ackley,
        TestFunction::Rastrigin,
        TestFunction::Rosenbrock,
        TestFunction::Sphere,
    ];

    /// The lower-case name used in configs and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            TestFunction::Branin => "branin",
            TestFunction::Hartmann6 => "hartmann6",
            TestFunction::Ackley => "ackley",
            TestFunction::Rastrigin => "rastrigin",
            TestFunction::Rosenbrock => "rosenbrock",
            TestFunction::Sphere => "sphere",
        }
    }

    /// The function called `name` (exact, lower-case), if any.
    pub fn from_name(name: &str) -> Option<TestFunction> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    /// `"branin, hartmann6, ..."`, for error messages.
    pub fn known_names() -> String {
        Self::ALL.map(TestFunction::name).join(", ")
    }

    /// The dimension of functions defined for one dimension only (branin 2, hartmann6 6).
    pub fn fixed_dim(self) -> Option<usize> {
        match self {
            TestFunction::Branin => Some(2),
            TestFunction::Hartmann6 => Some(6),
            _ => None,
        }
    }

    /// The least dimension the function is meaningful in (rosenbrock needs 2: in 1-D its sum is
    /// empty and the function is constant).
    pub fn min_dim(self) -> usize {
        match self {
            TestFunction::Rosenbrock => 2,
            _ => self.fixed_dim().unwrap_or(1),
        }
    }

    /// The box `(lower, upper)` of input `i` (0-based).
    pub fn bounds(self, i: usize) -> (f64, f64) {
        match self {
            TestFunction::Branin if i == 0 => (-5.0, 10.0),
            TestFunction::Branin => (0.0, 15.0),
            TestFunction::Hartmann6 => (0.0, 1.0),
            TestFunction::Ackley | TestFunction::Rosenbrock => (-5.0, 10.0),
            TestFunction::Rastrigin => (-5.12, 5.12),
            TestFunction::Sphere => (-5.0, 5.0),
        }
    }

    /// The known global minimum value.
    pub fn minimum(self) -> f64 {
        match self {
            TestFunction::Branin => BRANIN_MIN,
            TestFunction::Hartmann6 => HARTMANN6_MIN,
            _ => 0.0,
        }
    }

    /// The known global minimisers in `dim` dimensions (`dim` is ignored by fixed-dimension
    /// functions).
    pub fn minimisers(self, dim: usize) -> Vec<Vec<f64>> {
        match self {
            TestFunction::Branin => BRANIN_ARGMIN.iter().map(|p| p.to_vec()).collect(),
            TestFunction::Hartmann6 => vec![HARTMANN6_ARGMIN.to_vec()],
            TestFunction::Rosenbrock => vec![vec![1.0; dim]],
            _ => vec![vec![0.0; dim]],
        }
    }

    /// Evaluates at `x`. The caller guarantees `x.len()` fits the function (2 for branin, 6 for
    /// hartmann6, ≥ 1 otherwise); hosts check lengths before calling.
    pub fn eval(self, x: &[f64]) -> f64 {
        match self {
            TestFunction::Branin => branin(x),
            TestFunction::Hartmann6 => hartmann6(x),
            TestFunction::Ackley => ackley(x),
            TestFunction::Rastrigin => rastrigin(x),
            TestFunction::Rosenbrock => rosenbrock(x),
            TestFunction::Sphere => sphere(x),
        }
    }
}

/// A test problem with several objectives (all minimised).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum MultiFunction {
    BraninCurrin,
}

impl MultiFunction {
    pub const ALL: [MultiFunction; 1] = [MultiFunction::BraninCurrin];

    pub fn name(self) -> &'static str {
        match self {
            MultiFunction::BraninCurrin => "branin_currin",
        }
    }

    pub fn from_name(name: &str) -> Option<MultiFunction> {
        Self::ALL.into_iter().find(|f| f.name() == name)
    }

    pub fn dim(self) -> usize {
        match self {
            MultiFunction::BraninCurrin => 2,
        }
    }

    /// The box of every input.
    pub fn bounds(self) -> Vec<(f64, f64)> {
        match self {
            MultiFunction::BraninCurrin => vec![(0.0, 1.0); 2],
        }
    }

    /// The names of the outputs, in the order [`MultiFunction::eval`] returns them.
    pub fn outputs(self) -> Vec<&'static str> {
        match self {
            MultiFunction::BraninCurrin => BRANIN_CURRIN_OUTPUTS.to_vec(),
        }
    }

    /// The published hypervolume reference point (minimised sense).
    pub fn reference(self) -> Vec<f64> {
        match self {
            MultiFunction::BraninCurrin => BRANIN_CURRIN_REFERENCE.to_vec(),
        }
    }

    /// Every objective at `x` (the caller guarantees `x.len() == self.dim()`).
    pub fn eval(self, x: &[f64]) -> Vec<f64> {
        match self {
            MultiFunction::BraninCurrin => branin_currin(x).to_vec(),
        }
    }
}

/// A function with its dimension fixed: what an evaluator needs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Spec {
    pub function: TestFunction,
    pub dim: usize,
}

impl Spec {
    /// Resolves a name and an optional dimension. Fixed-dimension functions accept only their
    /// own dimension (or none); the others default to [`DEFAULT_DIM`]. Errors list the known
    /// names, or say which dimension was expected.
    pub fn new(name: &str, dim: Option<usize>) -> Result<Spec, String> {
        let function = TestFunction::from_name(name).ok_or_else(|| {
            format!(
                "unknown test function `{name}`; known: {}",
                TestFunction::known_names()
            )
        })?;
        let dim = match (function.fixed_dim(), dim) {
            (Some(fixed), None) => fixed,
            (Some(fixed), Some(d)) if d == fixed => fixed,
            (Some(fixed), Some(d)) => {
                return Err(format!(
                    "{name} is {fixed}-dimensional; dim = {d} was given"
                ))
            }
            (None, None) => DEFAULT_DIM,
            (None, Some(d)) if d < function.min_dim() => {
                return Err(format!(
                    "dim must be at least {} for {name}, got {d}",
                    function.min_dim()
                ))
            }
            (None, Some(d)) => d,
        };
        Ok(Spec { function, dim })
    }

    /// Input names `x1..xd`.
    pub fn input_names(&self) -> Vec<String> {
        (1..=self.dim).map(|i| format!("x{i}")).collect()
    }

    pub fn bounds(&self) -> Vec<(f64, f64)> {
        (0..self.dim).map(|i| self.function.bounds(i)).collect()
    }

    pub fn eval(&self, x: &[f64]) -> f64 {
        self.function.eval(x)
    }
}

/// Branin's global minimum value, 5/(4π) (≈ 0.397887).
pub const BRANIN_MIN: f64 = 5.0 / (4.0 * PI);
/// Branin's three global minimisers.
pub const BRANIN_ARGMIN: [[f64; 2]; 3] = [[-PI, 12.275], [PI, 2.275], [3.0 * PI, 2.475]];

/// Branin–Hoo on `[-5,10]×[0,15]`: `(x2 − b x1² + c x1 − r)² + s(1 − t) cos x1 + s` with the
/// standard constants b = 5.1/(4π²), c = 5/π, r = 6, s = 10, t = 1/(8π).
pub fn branin(x: &[f64]) -> f64 {
    let (x1, x2) = (x[0], x[1]);
    let b = 5.1 / (4.0 * PI * PI);
    let c = 5.0 / PI;
    let t = 1.0 / (8.0 * PI);
    (x2 - b * x1 * x1 + c * x1 - 6.0).powi(2) + 10.0 * (1.0 - t) * x1.cos() + 10.0
}

/// Hartmann 6-D's global minimum value (to the digits usually quoted).
pub const HARTMANN6_MIN: f64 = -3.32237;
/// Hartmann 6-D's global minimiser (to the digits usually quoted).
pub const HARTMANN6_ARGMIN: [f64; 6] = [0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573];

const H6_ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
const H6_A: [[f64; 6]; 4] = [
    [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
    [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
    [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
    [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
];
const H6_P: [[f64; 6]; 4] = [
    [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
    [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
    [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
    [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
];

/// Hartmann 6-D on `[0,1]^6`: `−Σᵢ αᵢ exp(−Σⱼ Aᵢⱼ (xⱼ − Pᵢⱼ)²)`, six local minima.
pub fn hartmann6(x: &[f64]) -> f64 {
    let mut sum = 0.0;
    for i in 0..4 {
        let mut inner = 0.0;
        for j in 0..6 {
            inner += H6_A[i][j] * (x[j] - H6_P[i][j]).powi(2);
        }
        sum += H6_ALPHA[i] * (-inner).exp();
    }
    -sum
}

/// Ackley (a = 20, b = 0.2, c = 2π): nearly flat outer region, one deep hole at 0.
pub fn ackley(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let sq: f64 = x.iter().map(|v| v * v).sum::<f64>() / n;
    let cs: f64 = x.iter().map(|v| (2.0 * PI * v).cos()).sum::<f64>() / n;
    let y = -20.0 * (-0.2 * sq.sqrt()).exp() - cs.exp() + 20.0 + E;
    // 20 + e − 20 − e leaves ~4e-16 at the origin; clamp so the documented minimum is exact.
    y.max(0.0)
}

/// Rastrigin: `10 d + Σ (xᵢ² − 10 cos 2πxᵢ)`, a regular grid of local minima.
pub fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64
        + x.iter()
            .map(|v| v * v - 10.0 * (2.0 * PI * v).cos())
            .sum::<f64>()
}

/// Rosenbrock: `Σ 100 (xᵢ₊₁ − xᵢ²)² + (1 − xᵢ)²`, a curved valley with its minimum at 1.
pub fn rosenbrock(x: &[f64]) -> f64 {
    x.windows(2)
        .map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2))
        .sum()
}

/// Sphere: `Σ xᵢ²`.
pub fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branin_minima() {
        assert!((BRANIN_MIN - 0.397887).abs() < 1e-6);
        for p in BRANIN_ARGMIN {
            let y = branin(&p);
            assert!((y - 0.397887).abs() < 1e-5, "branin({p:?}) = {y}");
        }
        // 9.42478 is how 3π is usually printed.
        assert!((branin(&[9.42478, 2.475]) - 0.397887).abs() < 1e-5);
        // A non-minimiser is clearly above.
        assert!(branin(&[0.0, 0.0]) > 1.0);
    }

    #[test]
    fn hartmann6_minimum() {
        let y = hartmann6(&HARTMANN6_ARGMIN);
        assert!(
            (y - (-3.32237)).abs() < 1e-5,
            "hartmann6 at its minimiser = {y}"
        );
        assert!(hartmann6(&[0.5; 6]) > y);
    }

    #[test]
    fn zero_minimum_functions() {
        for f in [
            TestFunction::Ackley,
            TestFunction::Rastrigin,
            TestFunction::Rosenbrock,
            TestFunction::Sphere,
        ] {
            for dim in [f.min_dim(), 2, 5, 10] {
                for p in f.minimisers(dim) {
                    let y = f.eval(&p);
                    assert!(y.abs() < 1e-12, "{}({p:?}) = {y}", f.name());
                }
                let off: Vec<f64> = f.minimisers(dim)[0].iter().map(|v| v + 0.3).collect();
                assert!(
                    f.eval(&off) > 0.05,
                    "{} not above its minimum off the minimiser",
                    f.name()
                );
            }
        }
    }

    #[test]
    fn known_values() {
        // Hand-checked: sphere(1,2) = 5; rastrigin(1) = 1 (cos 2π = 1); rosenbrock(0,0) = 1.
        assert_eq!(sphere(&[1.0, 2.0]), 5.0);
        assert!((rastrigin(&[1.0]) - 1.0).abs() < 1e-12);
        assert_eq!(rosenbrock(&[0.0, 0.0]), 1.0);
        // ackley(1,...,1) = −20 e^{−0.2} − e + 20 + e = 20 (1 − e^{−0.2}).
        let y = ackley(&[1.0; 5]);
        assert!((y - 20.0 * (1.0 - (-0.2f64).exp())).abs() < 1e-12);
    }

    #[test]
    fn minimisers_lie_in_their_boxes() {
        for f in TestFunction::ALL {
            for p in f.minimisers(5) {
                for (i, v) in p.iter().enumerate() {
                    let (lo, hi) = f.bounds(i);
                    assert!(
                        lo <= *v && *v <= hi,
                        "{} minimiser outside its box",
                        f.name()
                    );
                }
            }
        }
    }

    #[test]
    fn spec_resolution() {
        assert_eq!(Spec::new("branin", None).unwrap().dim, 2);
        assert_eq!(Spec::new("ackley", None).unwrap().dim, DEFAULT_DIM);
        assert_eq!(Spec::new("ackley", Some(3)).unwrap().dim, 3);
        assert!(Spec::new("hartmann6", Some(5))
            .unwrap_err()
            .contains("6-dimensional"));
        let e = Spec::new("brannin", None).unwrap_err();
        assert!(
            e.contains("`brannin`") && e.contains("hartmann6, ackley"),
            "{e}"
        );
        assert!(Spec::new("sphere", Some(0)).is_err());
        assert!(Spec::new("rosenbrock", Some(1))
            .unwrap_err()
            .contains("at least 2"));
        for f in TestFunction::ALL {
            assert_eq!(TestFunction::from_name(f.name()), Some(f));
        }
    }
}
