//! What model to fit: the trend, the correlation family and the nugget (the regularisation of
//! R's diagonal), with DACE's own regularisation `(10+m)·eps`.

use super::correlation::Correlation;
use super::regression::Regression;
use serde::{Deserialize, Serialize};

/// The diagonal regularisation of DACE: `R + (10 + m)·eps·I`.
pub fn dace_nugget(m: usize) -> f64 {
    (10.0 + m as f64) * f64::EPSILON
}

/// How the diagonal of R is regularised beyond DACE's `(10+m)·eps`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Nugget {
    /// Exactly DACE: interpolation, `(10+m)·eps` only.
    Dace,
    /// A fixed extra nugget (in units of the normalised process variance), for noisy data.
    Fixed { value: f64 },
    /// The nugget is a parameter of the likelihood, searched with theta within the bounds.
    /// With `scan`, 13 log-spaced values are tried first and boxmin starts from the best (for
    /// noisy data, where the nugget may be anywhere in the range); without it boxmin refines
    /// `initial` locally (a small jitter the likelihood adjusts, as the strategies use).
    Fitted {
        initial: f64,
        lower: f64,
        upper: f64,
        scan: bool,
    },
}

/// Which model to fit: trend, correlation family and nugget.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct KrigingSpec {
    pub regression: Regression,
    pub correlation: Correlation,
    pub nugget: Nugget,
}

impl Default for KrigingSpec {
    fn default() -> Self {
        KrigingSpec {
            regression: Regression::Constant,
            correlation: Correlation::Gauss,
            nugget: Nugget::Dace,
        }
    }
}

/// The largest exponent of the `expg` family, `exp(−θ|d|^p)`: for p > 2 it is not a valid
/// correlation (DACE's `correxpg` requires 0 < p ≤ 2).
pub const EXPG_MAX_POWER: f64 = 2.0;
