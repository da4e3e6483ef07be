//! Training data: DACE's normalisation (zero mean, unit n−1 standard deviation per input and
//! for y) and the validation DACE performs on the sites and responses.

use super::KrigingError;
use serde::{Deserialize, Serialize};

/// Training data after DACE's normalisation (zero mean, unit n−1 standard deviation; a zero
/// spread is replaced by 1), with the validation DACE performs.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TrainingSet {
    pub n: usize,
    pub dim: usize,
    /// Normalised sites, row-major n×dim.
    pub s: Vec<f64>,
    /// Normalised responses.
    pub y: Vec<f64>,
    pub mean_x: Vec<f64>,
    pub std_x: Vec<f64>,
    pub mean_y: f64,
    pub std_y: f64,
    /// Per-site noise variances of y in normalised units (the variance of each site's value,
    /// e.g. its replicates' variance over their count, divided by `std_y²`), put on R's
    /// diagonal with the nugget as their floor; empty when the data carry none (interpolation).
    /// See [`TrainingSet::with_noise_variance`].
    #[serde(default)]
    pub noise: Vec<f64>,
}

impl TrainingSet {
    /// `x` is row-major n×dim in user units, `y` has n values.
    pub fn new(x: &[f64], y: &[f64], dim: usize) -> Result<Self, KrigingError> {
        let n = y.len();
        if dim == 0 {
            return Err(KrigingError::Input("the sites have no coordinates".into()));
        }
        if x.len() != n * dim {
            return Err(KrigingError::Input(format!(
                "{} coordinates given for {n} sites of dimension {dim}",
                x.len()
            )));
        }
        if n < 2 {
            return Err(KrigingError::TooFewSites { n, needed: 2 });
        }
        for (i, v) in x.iter().enumerate() {
            if !v.is_finite() {
                return Err(KrigingError::NonFinite {
                    row: i / dim,
                    column: Some(i % dim),
                });
            }
        }
        if let Some(i) = y.iter().position(|v| !v.is_finite()) {
            return Err(KrigingError::NonFinite {
                row: i,
                column: None,
            });
        }
        let mut mean_x = Vec::with_capacity(dim);
        let mut std_x = Vec::with_capacity(dim);
        for k in 0..dim {
            let (m, sd) = mean_std((0..n).map(|i| x[i * dim + k]))
                .ok_or(KrigingError::Overflow { column: Some(k) })?;
            mean_x.push(m);
            std_x.push(sd);
        }
        let (mean_y, std_y) =
            mean_std(y.iter().copied()).ok_or(KrigingError::Overflow { column: None })?;
        let mut s = vec![0.0; n * dim];
        for i in 0..n {
            for k in 0..dim {
                s[i * dim + k] = (x[i * dim + k] - mean_x[k]) / std_x[k];
            }
        }
        let yn = y.iter().map(|v| (v - mean_y) / std_y).collect();
        Ok(TrainingSet {
            n,
            dim,
            s,
            y: yn,
            mean_x,
            std_x,
            mean_y,
            std_y,
            noise: Vec::new(),
        })
    }

    /// The same data with a noise variance for each site's y, in y's units squared (for a
    /// site whose value is the mean of k replicates with sample variance s², that is s²/k).
    /// They are normalised like y (divided by `std_y²`) and put on the diagonal of R, as in
    /// SMT's heteroscedastic kriging (`use_het_noise`; Bouhlel et al. 2019): the model then
    /// does not interpolate the noisy values. Zero variances are allowed (exact values).
    pub fn with_noise_variance(mut self, variance: &[f64]) -> Result<Self, KrigingError> {
        if variance.len() != self.n {
            return Err(KrigingError::Input(format!(
                "{} noise variances given for {} sites",
                variance.len(),
                self.n
            )));
        }
        if let Some(i) = variance.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(KrigingError::Input(format!(
                "the noise variance of row {i} is {}; it must be a finite number >= 0",
                variance[i]
            )));
        }
        let scale = self.std_y * self.std_y;
        self.noise = variance.iter().map(|v| v / scale).collect();
        Ok(self)
    }

    pub fn site(&self, i: usize) -> &[f64] {
        &self.s[i * self.dim..(i + 1) * self.dim]
    }
}

/// Mean and n−1 standard deviation; a zero spread becomes 1, as in DACE. `None` when either
/// overflows (values near the largest double), which no rescaling inside the fit can repair.
fn mean_std(values: impl Iterator<Item = f64> + Clone) -> Option<(f64, f64)> {
    let n = values.clone().count() as f64;
    let mean = values.clone().sum::<f64>() / n;
    let var = values.map(|v| (v - mean) * (v - mean)).sum::<f64>() / (n - 1.0);
    let sd = var.sqrt();
    if !(mean.is_finite() && sd.is_finite()) {
        return None;
    }
    Some((mean, if sd > 0.0 { sd } else { 1.0 }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalisation_uses_n_minus_one_and_unit_spread_for_constants() {
        let x = [1.0, 5.0, 2.0, 5.0, 3.0, 5.0];
        let y = [1.0, 2.0, 4.0];
        let t = TrainingSet::new(&x, &y, 2).unwrap();
        assert_eq!(t.mean_x, vec![2.0, 5.0]);
        assert_eq!(t.std_x, vec![1.0, 1.0]);
        let mean: f64 = 7.0 / 3.0;
        let var = ((1.0 - mean).powi(2) + (2.0 - mean).powi(2) + (4.0 - mean).powi(2)) / 2.0;
        assert!((t.std_y - var.sqrt()).abs() < 1e-15);
        assert!((t.mean_y - mean).abs() < 1e-15);
    }

    #[test]
    fn overflowing_values_are_an_error() {
        let x = [0.0, 1e308, 1.7e308, 1.0];
        let e = TrainingSet::new(&x, &[1.0, 2.0], 2).expect_err("overflow");
        assert!(
            matches!(e, KrigingError::Overflow { column: Some(0) }),
            "{e}"
        );
        let e = TrainingSet::new(&[0.0, 1.0], &[1e308, 1.5e308], 1).expect_err("overflow");
        assert!(matches!(e, KrigingError::Overflow { column: None }), "{e}");
    }
}
