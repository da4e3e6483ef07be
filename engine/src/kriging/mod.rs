//! DACE-style kriging (Lophaven, Nielsen & Søndergaard, *DACE — a Matlab kriging toolbox*,
//! version 2.0, IMM-TR-2002-12; the paper's eqs. 10–21).
//!
//! - [`regression`]: the polynomial trends `f(x)` of degree 0, 1, 2;
//! - [`correlation`]: the product correlation families;
//! - [`data`]: the training data and its normalisation;
//! - [`spec`]: which model (trend, correlation, nugget);
//! - [`linalg`]: the QR, condition and determinant helpers of the GLS step;
//! - [`sums`]: several sequential sums in one pass, each bit-identical to a plain sum;
//! - [`likelihood`]: generalised least squares and the likelihood objective ψ(θ);
//! - [`model`]: the fitted predictor, its MSE and their gradients;
//! - `loo`: the model's leave-one-out residuals at its most recent sites;
//! - [`boxmin`]: DACE's pattern search for θ;
//! - [`concurrent`]: the search's paired evaluations on two threads;
//! - [`quasi_newton`]: projected BFGS in a box;
//! - [`gradient_search`]: the default θ search, multi-start projected BFGS on ln ψ;
//! - [`fit`]: the theta search over ψ and the fitted model at its end.
//!
//! Dependencies point one way: data, spec, linalg and sums at the bottom, the likelihood on them,
//! the model on the likelihood's GLS solution, the search drivers (boxmin, concurrent,
//! quasi_newton, gradient_search) on the likelihood, and `fit` on top of all.

pub mod boxmin;
pub mod concurrent;
pub mod correlation;
pub mod data;
pub mod fastexp;
pub mod fit;
pub mod gradient_search;
pub mod likelihood;
pub(crate) mod linalg;
mod loo;
pub mod model;
pub mod quasi_newton;
pub mod regression;
pub mod spec;
mod sums;

pub use correlation::Correlation;
pub use data::TrainingSet;
pub use fit::{fit, fit_with, FitOptions, FitReport, Optimizer, ThetaChoice, ThetaSearch};
pub use gradient_search::GradientSearch;
pub use model::{GradientWorkspace, KrigingModel, PointPrediction, PredictWorkspace};
pub use regression::Regression;
pub use spec::{KrigingSpec, Nugget, EXPG_MAX_POWER};

/// Everything that can go wrong while fitting a kriging model. Messages name the offending
/// quantity; row and column indices are 0-based (callers that read files add their own
/// line numbers).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum KrigingError {
    #[error("{0}")]
    Input(String),
    #[error("value at row {row}{} is not a finite number", match column { Some(c) => format!(", column {c}"), None => " (y)".to_string() })]
    NonFinite { row: usize, column: Option<usize> },
    #[error("the {} values are too large to normalise: their mean or spread overflows a double; rescale them", match column { Some(c) => format!("input {c}"), None => "y".to_string() })]
    Overflow { column: Option<usize> },
    #[error("{n} training sites, but the regression needs at least {needed}")]
    TooFewSites { n: usize, needed: usize },
    #[error("training sites {first} and {second} are identical (duplicate sites are not allowed)")]
    DuplicateSites { first: usize, second: usize },
    #[error("{name} has {found} values, expected {expected}")]
    ThetaLength {
        name: String,
        found: usize,
        expected: usize,
    },
    #[error(
        "the correlation matrix is not positive definite at theta {theta:?} (Cholesky failed at \
         pivot {pivot}); try a larger theta or a nugget"
    )]
    NotPositiveDefinite { theta: Vec<f64>, pivot: usize },
    #[error("C⁻¹F is too ill-conditioned at theta {theta:?}; try a larger theta")]
    IllConditionedFt { theta: Vec<f64> },
    #[error(
        "the regression matrix F is too ill-conditioned: poor combination of regression model \
         and design sites"
    )]
    IllConditionedRegression,
    #[error("bad parameter region: the likelihood is undefined everywhere the search went (last theta {theta:?}); try increasing the upper bound")]
    BadParameterRegion { theta: Vec<f64> },
}

/// Makes faer's dense linear algebra run on the calling thread. For the matrices kriging
/// factors (n ≤ a few hundred) threads only add overhead, and callers that run many fits in
/// parallel (the paper's reproduction, benchmarks) would oversubscribe the cores
/// (docs/pitfalls.md, "faer").
pub fn sequential_linear_algebra() {
    faer::set_global_parallelism(faer::Par::Seq);
}
