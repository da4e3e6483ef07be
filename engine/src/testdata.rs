//! Deterministic test data in the recipe of `reference/dace/README.md`: a 64-bit LCG, Latin
//! hypercube training sites, uniform test sites, and the `sinquad5` and Branin functions.
//!
//! Used by benchmarks and tests, and by `krigopt bench kriging --write-data` so that other
//! tools can be measured on exactly the same data.

/// Knuth's MMIX 64-bit linear congruential generator; `u` uses the top 53 bits.
pub struct Lcg(u64);

impl Lcg {
    pub fn new(seed: u64) -> Self {
        Lcg(seed)
    }

    /// Advances the state, then returns a uniform number in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }
}

/// Latin hypercube: per dimension a Fisher–Yates permutation, then `lo + (hi−lo)(p_i + u)/n`.
/// Row-major n × bounds.len(); coordinates rounded to 10 decimals as in the reference.
pub fn latin_hypercube(n: usize, bounds: &[(f64, f64)], seed: u64) -> Vec<f64> {
    let d = bounds.len();
    let mut rng = Lcg::new(seed);
    let mut x = vec![0.0; n * d];
    for (j, &(lo, hi)) in bounds.iter().enumerate() {
        let mut p: Vec<usize> = (0..n).collect();
        for i in (1..n).rev() {
            let k = (rng.uniform() * (i + 1) as f64) as usize;
            p.swap(i, k);
        }
        for i in 0..n {
            x[i * d + j] = round10(lo + (hi - lo) * (p[i] as f64 + rng.uniform()) / n as f64);
        }
    }
    x
}

/// Uniform sites, row by row, rounded to 10 decimals.
pub fn uniform_sites(n: usize, bounds: &[(f64, f64)], seed: u64) -> Vec<f64> {
    let mut rng = Lcg::new(seed);
    let mut x = Vec::with_capacity(n * bounds.len());
    for _ in 0..n {
        for &(lo, hi) in bounds {
            x.push(round10(lo + (hi - lo) * rng.uniform()));
        }
    }
    x
}

fn round10(v: f64) -> f64 {
    (v * 1e10).round() / 1e10
}

/// The box of [`sinquad5`]: [0,5]³ × [0,2]².
pub const SINQUAD5_BOUNDS: [(f64, f64); 5] =
    [(0.0, 5.0), (0.0, 5.0), (0.0, 5.0), (0.0, 2.0), (0.0, 2.0)];

/// `sin x1 + sin x2 + sin x3 + sin 2x4 + sin 2x5 + 0.05Σ(x_i−2.5)² (i ≤ 3) + 0.25Σ(x_i−1)²
/// (i = 4, 5) + 0.3 sin(x1 + x4)`.
pub fn sinquad5(x: &[f64]) -> f64 {
    x[0].sin()
        + x[1].sin()
        + x[2].sin()
        + (2.0 * x[3]).sin()
        + (2.0 * x[4]).sin()
        + 0.05 * ((x[0] - 2.5).powi(2) + (x[1] - 2.5).powi(2) + (x[2] - 2.5).powi(2))
        + 0.25 * ((x[3] - 1.0).powi(2) + (x[4] - 1.0).powi(2))
        + 0.3 * (x[0] + x[3]).sin()
}

/// A training set and a test set of `sinquad5`, as rows and values.
pub struct Dataset {
    pub dim: usize,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub x_test: Vec<f64>,
    pub y_test: Vec<f64>,
}

/// `n` Latin-hypercube training sites (seed `seed`) and `n_test` uniform test sites
/// (seed `seed + 100`) of `sinquad5`.
pub fn sinquad5_dataset(n: usize, n_test: usize, seed: u64) -> Dataset {
    let x = latin_hypercube(n, &SINQUAD5_BOUNDS, seed);
    let x_test = uniform_sites(n_test, &SINQUAD5_BOUNDS, seed + 100);
    let y = x.chunks_exact(5).map(sinquad5).collect();
    let y_test = x_test.chunks_exact(5).map(sinquad5).collect();
    Dataset {
        dim: 5,
        x,
        y,
        x_test,
        y_test,
    }
}
