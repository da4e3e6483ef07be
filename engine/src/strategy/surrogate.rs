//! Building the kriging surrogate that model-based strategies score candidates with.
//!
//! The surrogate is fitted in the unit cube on the successful trials of the current cycle,
//! after the optional output transform (median capping by default, after Regis & Shoemaker
//! 2007: values above the median are replaced by the median so that a few huge values do not
//! flatten the model where it matters). Pending points enter as a *kriging believer*
//! (Ginsbourger et al. 2010): the model's own prediction is added as a temporary observation,
//! at the same theta, so the next proposal of a batch moves away from them.

use crate::kriging::{
    fit, Correlation, KrigingError, KrigingModel, KrigingSpec, Nugget, Regression, ThetaChoice,
    ThetaSearch, TrainingSet,
};
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// How observed values are transformed before the fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum YTransform {
    None,
    /// Values above the median are capped at the median (Regis & Shoemaker).
    MedianCap,
    /// `ln(1 + y − min y)`: compresses large values, keeps the order.
    Log,
}

impl FromStr for YTransform {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "none" => Ok(YTransform::None),
            "median-cap" => Ok(YTransform::MedianCap),
            "log" => Ok(YTransform::Log),
            _ => Err(format!(
                "unknown y transform '{s}', expected none, median-cap or log"
            )),
        }
    }
}

impl YTransform {
    pub fn name(self) -> &'static str {
        match self {
            YTransform::None => "none",
            YTransform::MedianCap => "median-cap",
            YTransform::Log => "log",
        }
    }

    /// Applies the transform to all values at once (the median and minimum are of `y`).
    pub fn apply(self, y: &[f64]) -> Vec<f64> {
        match self {
            YTransform::None => y.to_vec(),
            YTransform::MedianCap => {
                let mut s = y.to_vec();
                s.sort_by(f64::total_cmp);
                let m = s.len();
                if m == 0 {
                    return s;
                }
                let median = if m % 2 == 1 {
                    s[m / 2]
                } else {
                    0.5 * (s[m / 2 - 1] + s[m / 2])
                };
                y.iter().map(|v| v.min(median)).collect()
            }
            YTransform::Log => {
                let lo = y.iter().cloned().fold(f64::INFINITY, f64::min);
                y.iter().map(|v| (1.0 + v - lo).ln()).collect()
            }
        }
    }
}

/// The kriging settings of a model-based strategy.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurrogateSettings {
    pub regression: Regression,
    pub correlation: Correlation,
    pub nugget: Nugget,
    pub y_transform: YTransform,
    /// Start, bounds and extra starts of the theta search (one value broadcasts).
    pub theta0: f64,
    pub theta_lower: f64,
    pub theta_upper: f64,
    pub extra_starts: usize,
}

impl Default for SurrogateSettings {
    /// DESIGN.md defaults — gauss, constant trend, theta refitted by boxmin from 1 in
    /// [1e-3, 1e2] at every step, median capping — plus one departure measured with
    /// `krigopt bench strategies`: a small nugget (1e-6 of the process variance) that boxmin
    /// refines with theta. DACE's `(10+m)·eps` leaves gauss correlation matrices so
    /// ill-conditioned that the likelihood, and so theta, is dominated by rounding; with the
    /// jitter, ackley5 and rastrigin5 improved markedly at no cost elsewhere.
    fn default() -> Self {
        SurrogateSettings {
            regression: Regression::Constant,
            correlation: Correlation::Gauss,
            nugget: Nugget::Fitted {
                initial: 1e-6,
                lower: 1e-10,
                upper: 1.0,
                scan: false,
            },
            y_transform: YTransform::MedianCap,
            theta0: 1.0,
            theta_lower: 1e-3,
            theta_upper: 1e2,
            extra_starts: 0,
        }
    }
}

/// A fitted surrogate and what the journal reports about it.
pub struct Surrogate {
    pub model: KrigingModel,
    pub theta: Vec<f64>,
    pub psi: f64,
    /// Number of observations used (successful trials + believer points).
    pub n_obs: usize,
}

impl SurrogateSettings {
    fn spec(&self) -> KrigingSpec {
        KrigingSpec {
            regression: self.regression,
            correlation: self.correlation,
            nugget: self.nugget.clone(),
        }
    }

    /// Fits on `x` (unit cube, one row each) and raw `y`; returns None when there are too
    /// few distinct points for the regression (the caller then explores without a model).
    pub fn fit(
        &self,
        x: &[Vec<f64>],
        y: &[f64],
        seed: u64,
    ) -> Result<Option<Surrogate>, KrigingError> {
        let dim = match x.first() {
            Some(r) => r.len(),
            None => return Ok(None),
        };
        let p = self.regression.n_terms(dim);
        if x.len() < p.max(2) {
            return Ok(None);
        }
        let yt = self.y_transform.apply(y);
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let data = TrainingSet::new(&flat, &yt, dim)?;
        let n_params = self.correlation.n_params(dim);
        let search = ThetaSearch {
            theta0: vec![self.theta0; n_params],
            lower: vec![self.theta_lower; n_params],
            upper: vec![self.theta_upper; n_params],
            extra_starts: self.extra_starts,
            seed,
        };
        let (model, report) = match fit(&data, &self.spec(), &ThetaChoice::Search(search)) {
            Ok(r) => r,
            // A degenerate data set (all values equal after capping, nearly coincident points)
            // can leave the likelihood undefined everywhere; retry with a small nugget.
            Err(KrigingError::BadParameterRegion { .. })
            | Err(KrigingError::NotPositiveDefinite { .. }) => {
                let mut spec = self.spec();
                spec.nugget = Nugget::Fixed { value: 1e-8 };
                let s = ThetaSearch::dace_default(n_params);
                fit(&data, &spec, &ThetaChoice::Search(s))?
            }
            Err(e) => return Err(e),
        };
        Ok(Some(Surrogate {
            theta: report.theta.clone(),
            psi: report.psi,
            n_obs: x.len(),
            model,
        }))
    }

    /// The same model refitted at fixed theta with extra (believer) observations.
    pub fn refit_with(
        &self,
        base: &Surrogate,
        x: &[Vec<f64>],
        y: &[f64],
    ) -> Result<Surrogate, KrigingError> {
        let dim = base.model.dim;
        let yt = self.y_transform.apply(y);
        let flat: Vec<f64> = x.iter().flatten().copied().collect();
        let data = TrainingSet::new(&flat, &yt, dim)?;
        let mut spec = self.spec();
        spec.nugget = if base.model.nugget > 0.0 {
            Nugget::Fixed {
                value: base.model.nugget,
            }
        } else {
            Nugget::Dace
        };
        let (model, report) = fit(&data, &spec, &ThetaChoice::Fixed(base.theta.clone()))?;
        Ok(Surrogate {
            theta: report.theta,
            psi: report.psi,
            n_obs: x.len(),
            model,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_cap_and_log() {
        let y = [5.0, 1.0, 100.0, 3.0];
        assert_eq!(YTransform::MedianCap.apply(&y), vec![4.0, 1.0, 4.0, 3.0]);
        assert_eq!(
            YTransform::MedianCap.apply(&[3.0, 1.0, 2.0]),
            vec![2.0, 1.0, 2.0]
        );
        let l = YTransform::Log.apply(&y);
        assert_eq!(l[1], 0.0);
        assert!(l[2] > l[0] && l[0] > l[3]);
        assert_eq!(YTransform::None.apply(&y), y.to_vec());
    }
}
