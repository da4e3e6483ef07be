//! The surrogate-accuracy benchmark panel (issue 16): ten data sets from standard
//! surrogate-modelling test functions, fixed before any tuning of the hyperparameter search.
//!
//! The functions and their input boxes are those of the Virtual Library of Simulation
//! Experiments (Surjanovic & Bingham, 2013, <https://www.sfu.ca/~ssurjano/>), which also gives
//! their origins: Branin (Dixon & Szegő 1978), Ishigami & Homma (1990), Hartmann 3-D and 6-D
//! (Dixon & Szegő 1978), Friedman (1991), the OTL circuit and piston simulation (Ben-Ari &
//! Steinberg 2007), the borehole function (Morris, Mitchell & Ylvisaker 1993) and the wing weight
//! function (Forrester, Sóbester & Keane 2008). Training sites are a Latin hypercube of n points
//! (n between 10d and 40d), test sites 2000 uniform points, both with the deterministic LCG of
//! [`crate::testdata`] and fixed seeds, so any tool can be measured on exactly these files.

use crate::testdata::{latin_hypercube, uniform_sites};
use std::f64::consts::PI;

/// Test points per set.
pub const N_TEST: usize = 2000;

/// One data set of the panel.
#[derive(Clone, Copy, Debug)]
pub struct PanelSet {
    /// File stem: `train_<name>.csv`, `test_<name>.csv`.
    pub name: &'static str,
    pub function: TestFunction,
    /// Training sites (a Latin hypercube).
    pub n: usize,
    /// Seed of the training design; the test sites use `seed + 1000`.
    pub seed: u64,
}

/// The test functions of the panel.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TestFunction {
    Branin,
    Ishigami,
    Hartmann3,
    Friedman,
    Hartmann6,
    OtlCircuit,
    Piston,
    Borehole,
    WingWeight,
}

/// The panel, in order of dimension. Chosen before the search was tuned (issue 16) and not
/// changed afterwards: n/d runs over 10, 20, 30 and 40.
pub const PANEL: [PanelSet; 10] = [
    PanelSet {
        name: "branin_d2_n40",
        function: TestFunction::Branin,
        n: 40,
        seed: 1601,
    },
    PanelSet {
        name: "ishigami_d3_n90",
        function: TestFunction::Ishigami,
        n: 90,
        seed: 1602,
    },
    PanelSet {
        name: "hartmann3_d3_n30",
        function: TestFunction::Hartmann3,
        n: 30,
        seed: 1603,
    },
    PanelSet {
        name: "friedman_d5_n100",
        function: TestFunction::Friedman,
        n: 100,
        seed: 1604,
    },
    PanelSet {
        name: "hartmann6_d6_n240",
        function: TestFunction::Hartmann6,
        n: 240,
        seed: 1605,
    },
    PanelSet {
        name: "otl_d6_n60",
        function: TestFunction::OtlCircuit,
        n: 60,
        seed: 1606,
    },
    PanelSet {
        name: "piston_d7_n140",
        function: TestFunction::Piston,
        n: 140,
        seed: 1607,
    },
    PanelSet {
        name: "borehole_d8_n80",
        function: TestFunction::Borehole,
        n: 80,
        seed: 1608,
    },
    PanelSet {
        name: "wingweight_d10_n100",
        function: TestFunction::WingWeight,
        n: 100,
        seed: 1609,
    },
    PanelSet {
        name: "wingweight_d10_n300",
        function: TestFunction::WingWeight,
        n: 300,
        seed: 1610,
    },
];

impl TestFunction {
    /// The input box, one (lower, upper) per input, and the inputs' names.
    pub fn inputs(self) -> &'static [(&'static str, f64, f64)] {
        match self {
            TestFunction::Branin => &[("x1", -5.0, 10.0), ("x2", 0.0, 15.0)],
            TestFunction::Ishigami => &[("x1", -PI, PI), ("x2", -PI, PI), ("x3", -PI, PI)],
            TestFunction::Hartmann3 => &[("x1", 0.0, 1.0), ("x2", 0.0, 1.0), ("x3", 0.0, 1.0)],
            TestFunction::Friedman => &[
                ("x1", 0.0, 1.0),
                ("x2", 0.0, 1.0),
                ("x3", 0.0, 1.0),
                ("x4", 0.0, 1.0),
                ("x5", 0.0, 1.0),
            ],
            TestFunction::Hartmann6 => &[
                ("x1", 0.0, 1.0),
                ("x2", 0.0, 1.0),
                ("x3", 0.0, 1.0),
                ("x4", 0.0, 1.0),
                ("x5", 0.0, 1.0),
                ("x6", 0.0, 1.0),
            ],
            TestFunction::OtlCircuit => &[
                ("rb1", 50.0, 150.0),
                ("rb2", 25.0, 70.0),
                ("rf", 0.5, 3.0),
                ("rc1", 1.2, 2.5),
                ("rc2", 0.25, 1.2),
                ("beta", 50.0, 300.0),
            ],
            TestFunction::Piston => &[
                ("m", 30.0, 60.0),
                ("s", 0.005, 0.020),
                ("v0", 0.002, 0.010),
                ("k", 1000.0, 5000.0),
                ("p0", 90000.0, 110000.0),
                ("ta", 290.0, 296.0),
                ("t0", 340.0, 360.0),
            ],
            TestFunction::Borehole => &[
                ("rw", 0.05, 0.15),
                ("r", 100.0, 50000.0),
                ("tu", 63070.0, 115600.0),
                ("hu", 990.0, 1110.0),
                ("tl", 63.1, 116.0),
                ("hl", 700.0, 820.0),
                ("l", 1120.0, 1680.0),
                ("kw", 9855.0, 12045.0),
            ],
            TestFunction::WingWeight => &[
                ("sw", 150.0, 200.0),
                ("wfw", 220.0, 300.0),
                ("a", 6.0, 10.0),
                ("lambda_deg", -10.0, 10.0),
                ("q", 16.0, 45.0),
                ("taper", 0.5, 1.0),
                ("tc", 0.08, 0.18),
                ("nz", 2.5, 6.0),
                ("wdg", 1700.0, 2500.0),
                ("wp", 0.025, 0.08),
            ],
        }
    }

    pub fn dim(self) -> usize {
        self.inputs().len()
    }

    /// The function's value at `x` (user units, `dim()` values).
    pub fn eval(self, x: &[f64]) -> f64 {
        match self {
            TestFunction::Branin => {
                let (b, c, t) = (5.1 / (4.0 * PI * PI), 5.0 / PI, 1.0 / (8.0 * PI));
                (x[1] - b * x[0] * x[0] + c * x[0] - 6.0).powi(2)
                    + 10.0 * (1.0 - t) * x[0].cos()
                    + 10.0
            }
            TestFunction::Ishigami => {
                x[0].sin() + 7.0 * x[1].sin().powi(2) + 0.1 * x[2].powi(4) * x[0].sin()
            }
            TestFunction::Hartmann3 => hartmann(x, &HARTMANN3_A, &HARTMANN3_P),
            TestFunction::Hartmann6 => hartmann(x, &HARTMANN6_A, &HARTMANN6_P),
            TestFunction::Friedman => {
                10.0 * (PI * x[0] * x[1]).sin()
                    + 20.0 * (x[2] - 0.5).powi(2)
                    + 10.0 * x[3]
                    + 5.0 * x[4]
            }
            TestFunction::OtlCircuit => {
                let [rb1, rb2, rf, rc1, rc2, beta] = [x[0], x[1], x[2], x[3], x[4], x[5]];
                let vb1 = 12.0 * rb2 / (rb1 + rb2);
                let bc = beta * (rc2 + 9.0);
                (vb1 + 0.74) * bc / (bc + rf)
                    + 11.35 * rf / (bc + rf)
                    + 0.74 * rf * bc / ((bc + rf) * rc1)
            }
            TestFunction::Piston => {
                let [m, s, v0, k, p0, ta, t0] = [x[0], x[1], x[2], x[3], x[4], x[5], x[6]];
                let a = p0 * s + 19.62 * m - k * v0 / s;
                let v = s / (2.0 * k) * ((a * a + 4.0 * k * p0 * v0 / t0 * ta).sqrt() - a);
                2.0 * PI * (m / (k + s * s * p0 * v0 / t0 * ta / (v * v))).sqrt()
            }
            TestFunction::Borehole => {
                let [rw, r, tu, hu, tl, hl, l, kw] =
                    [x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7]];
                let lr = (r / rw).ln();
                2.0 * PI * tu * (hu - hl)
                    / (lr * (1.0 + 2.0 * l * tu / (lr * rw * rw * kw) + tu / tl))
            }
            TestFunction::WingWeight => {
                let [sw, wfw, a, lam, q, taper, tc, nz, wdg, wp] =
                    [x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9]];
                let c = lam.to_radians().cos();
                0.036
                    * sw.powf(0.758)
                    * wfw.powf(0.0035)
                    * (a / (c * c)).powf(0.6)
                    * q.powf(0.006)
                    * taper.powf(0.04)
                    * (100.0 * tc / c).powf(-0.3)
                    * (nz * wdg).powf(0.49)
                    + sw * wp
            }
        }
    }
}

const HARTMANN_ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
const HARTMANN3_A: [[f64; 3]; 4] = [
    [3.0, 10.0, 30.0],
    [0.1, 10.0, 35.0],
    [3.0, 10.0, 30.0],
    [0.1, 10.0, 35.0],
];
const HARTMANN3_P: [[f64; 3]; 4] = [
    [0.3689, 0.1170, 0.2673],
    [0.4699, 0.4387, 0.7470],
    [0.1091, 0.8732, 0.5547],
    [0.0381, 0.5743, 0.8828],
];
const HARTMANN6_A: [[f64; 6]; 4] = [
    [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
    [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
    [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
    [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
];
const HARTMANN6_P: [[f64; 6]; 4] = [
    [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
    [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
    [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
    [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
];

/// `−Σ_i α_i exp(−Σ_j A_ij (x_j − P_ij)²)`.
fn hartmann<const D: usize>(x: &[f64], a: &[[f64; D]; 4], p: &[[f64; D]; 4]) -> f64 {
    -(0..4)
        .map(|i| {
            let s: f64 = (0..D).map(|j| a[i][j] * (x[j] - p[i][j]).powi(2)).sum();
            HARTMANN_ALPHA[i] * (-s).exp()
        })
        .sum::<f64>()
}

/// A generated set: training and test rows (row-major) and values.
pub struct PanelData {
    pub set: PanelSet,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub x_test: Vec<f64>,
    pub y_test: Vec<f64>,
}

impl PanelSet {
    /// The training design (Latin hypercube, seed `seed`), the test sites (uniform, seed
    /// `seed + 1000`) and the function's values at both.
    pub fn generate(&self) -> PanelData {
        let f = self.function;
        let d = f.dim();
        let bounds: Vec<(f64, f64)> = f.inputs().iter().map(|&(_, l, u)| (l, u)).collect();
        let x = latin_hypercube(self.n, &bounds, self.seed);
        let x_test = uniform_sites(N_TEST, &bounds, self.seed + 1000);
        let y = x.chunks_exact(d).map(|r| f.eval(r)).collect();
        let y_test = x_test.chunks_exact(d).map(|r| f.eval(r)).collect();
        PanelData {
            set: *self,
            x,
            y,
            x_test,
            y_test,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Published values: the minima of Branin (0.397887 at three points), Hartmann 3-D
    /// (−3.86278 at (0.114614, 0.555649, 0.852547)) and 6-D (−3.32237 at (0.20169, 0.150011,
    /// 0.476874, 0.275332, 0.311652, 0.6573)); Ishigami, Friedman and the wing weight at points
    /// worked out by hand.
    #[test]
    fn functions_reproduce_published_values() {
        let close = |a: f64, b: f64, tol: f64| assert!((a - b).abs() < tol, "{a} vs {b}");
        for x in [[-PI, 12.275], [PI, 2.275], [9.42478, 2.475]] {
            close(TestFunction::Branin.eval(&x), 0.397887, 1e-5);
        }
        close(
            TestFunction::Hartmann3.eval(&[0.114614, 0.555649, 0.852547]),
            -3.86278,
            1e-5,
        );
        close(
            TestFunction::Hartmann6
                .eval(&[0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573]),
            -3.32237,
            1e-5,
        );
        // sin(π/2) + 7 sin²(π/2) + 0.1·1⁴·sin(π/2) = 8.1
        close(
            TestFunction::Ishigami.eval(&[PI / 2.0, PI / 2.0, 1.0]),
            8.1,
            1e-12,
        );
        // Friedman at (0.5, 1, 0.5, 1, 1): 10 sin(π/2) + 0 + 10 + 5 = 25.
        close(
            TestFunction::Friedman.eval(&[0.5, 1.0, 0.5, 1.0, 1.0]),
            25.0,
            1e-12,
        );
        // Wing weight at Λ = 0: the plain product formula.
        let w = [175.0, 260.0, 8.0, 0.0, 30.0, 0.75, 0.13, 4.25, 2100.0, 0.05];
        let expected = 0.036
            * 175f64.powf(0.758)
            * 260f64.powf(0.0035)
            * 8f64.powf(0.6)
            * 30f64.powf(0.006)
            * 0.75f64.powf(0.04)
            * 13f64.powf(-0.3)
            * (4.25f64 * 2100.0).powf(0.49)
            + 175.0 * 0.05;
        close(TestFunction::WingWeight.eval(&w), expected, 1e-9);
    }

    #[test]
    fn the_panel_spans_d_2_to_10_and_n_10d_to_40d() {
        let names: std::collections::HashSet<_> = PANEL.iter().map(|s| s.name).collect();
        assert_eq!(names.len(), PANEL.len());
        for s in PANEL {
            let d = s.function.dim();
            assert!((2..=10).contains(&d), "{}", s.name);
            assert!(s.n >= 10 * d && s.n <= 40 * d, "{}", s.name);
            let data = s.generate();
            assert_eq!(data.x.len(), s.n * d);
            assert_eq!(data.y_test.len(), N_TEST);
            assert!(data.y.iter().chain(&data.y_test).all(|v| v.is_finite()));
            for (k, &(_, lo, hi)) in s.function.inputs().iter().enumerate() {
                assert!(data.x.chunks(d).all(|r| r[k] >= lo && r[k] <= hi));
            }
        }
    }
}
