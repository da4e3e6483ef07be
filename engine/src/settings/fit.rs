//! `krigopt fit`'s settings (docs/cli.md): the typed choices of its flags (the nugget, the
//! theta search with its checked bounds) and the checks of its training and prediction tables,
//! so the command line only parses, reads the files, calls the library and prints.
//!
//! Every error is a [`SettingsError`] naming the flag, or the file with its line and column.

use super::SettingsError;
use crate::kriging::{
    Correlation, GradientSearch, KrigingError, KrigingSpec, Nugget, Optimizer, Regression,
    ThetaChoice, ThetaSearch, EXPG_MAX_POWER,
};
use crate::table::Table;
use std::path::Path;

/// `--nugget`: the diagonal of R beyond DACE's (10+m)·eps.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum NuggetChoice {
    /// DACE's alone: interpolation.
    Dace,
    /// A fixed value (normalised units).
    Fixed(f64),
    /// Searched together with theta in [1e-10, 1].
    Fit,
    /// Each site's noise variance (from the training file) on the diagonal, with a fitted
    /// nugget as their floor.
    Replicates,
}

impl std::str::FromStr for NuggetChoice {
    type Err = SettingsError;
    fn from_str(s: &str) -> Result<Self, SettingsError> {
        match s {
            "dace" => Ok(NuggetChoice::Dace),
            "fit" => Ok(NuggetChoice::Fit),
            "replicates" => Ok(NuggetChoice::Replicates),
            v => match v.parse::<f64>() {
                Ok(x) if x.is_finite() && x >= 0.0 => Ok(NuggetChoice::Fixed(x)),
                _ => Err(SettingsError(format!(
                    "--nugget '{v}': expected dace, a number ≥ 0, fit or replicates"
                ))),
            },
        }
    }
}

impl NuggetChoice {
    /// The kriging nugget. With `Replicates` the per-site variances are attached to the data;
    /// the nugget is their fitted floor.
    pub fn nugget(self) -> Nugget {
        match self {
            NuggetChoice::Dace => Nugget::Dace,
            NuggetChoice::Fixed(value) => Nugget::Fixed { value },
            NuggetChoice::Fit | NuggetChoice::Replicates => Nugget::Fitted {
                initial: 1e-6,
                lower: 1e-10,
                upper: 1.0,
                scan: true,
            },
        }
    }
}

/// What `krigopt fit` fits: the model family and how theta is chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct FitSettings {
    pub regression: Regression,
    pub correlation: Correlation,
    /// The theta search (unless `theta` is fixed).
    pub optimizer: Optimizer,
    /// `--theta`: fixed theta, no likelihood search.
    pub theta: Option<Vec<f64>>,
    /// `--theta0`, `--lower`, `--upper`: the search's start and bounds (the search's defaults
    /// where absent).
    pub theta0: Option<Vec<f64>>,
    pub lower: Option<Vec<f64>>,
    pub upper: Option<Vec<f64>>,
    /// `--starts`: boxmin's extra random starts (default 0), bfgs's local searches.
    pub starts: Option<usize>,
    pub seed: u64,
    pub nugget: NuggetChoice,
}

impl FitSettings {
    /// The model family.
    pub fn spec(&self) -> KrigingSpec {
        KrigingSpec {
            regression: self.regression,
            correlation: self.correlation,
            nugget: self.nugget.nugget(),
        }
    }

    /// Refuses combinations that cannot work whatever the data: a fitted nugget with a fixed
    /// theta.
    pub fn check(&self) -> Result<(), SettingsError> {
        if self.theta.is_some() && matches!(self.spec().nugget, Nugget::Fitted { .. }) {
            return Err(SettingsError(
                "--nugget fit searches the nugget together with theta, so it cannot be combined \
                 with --theta; give the nugget as a number, or search theta too"
                    .into(),
            ));
        }
        Ok(())
    }

    /// How theta is chosen for `dim` inputs, every length and bound checked.
    pub fn theta_choice(&self, dim: usize) -> Result<ThetaChoice, SettingsError> {
        let correlation = self.correlation;
        let n_params = correlation.n_params(dim);
        let choice = match &self.theta {
            Some(t) => ThetaChoice::Fixed(t.clone()),
            None if self.optimizer == Optimizer::Bfgs => {
                let d = GradientSearch::default_for(n_params);
                let mut search = GradientSearch {
                    lower: self.lower.clone().unwrap_or_else(|| d.lower.clone()),
                    upper: self.upper.clone().unwrap_or_else(|| d.upper.clone()),
                    local_searches: self.starts.unwrap_or(d.local_searches),
                    seed: self.seed,
                    ..d
                };
                if correlation == Correlation::ExpG && self.upper.is_none() {
                    search.upper[n_params - 1] = EXPG_MAX_POWER;
                }
                if let Some(t0) = &self.theta0 {
                    search.warm_starts.push(correlation.expand_theta(t0, dim));
                }
                ThetaChoice::Gradient(search)
            }
            None => {
                let mut d = ThetaSearch::dace_default(n_params);
                if correlation == Correlation::ExpG {
                    d.upper[n_params - 1] = EXPG_MAX_POWER;
                }
                ThetaChoice::Search(ThetaSearch {
                    theta0: self.theta0.clone().unwrap_or(d.theta0),
                    lower: self.lower.clone().unwrap_or(d.lower),
                    upper: self.upper.clone().unwrap_or(d.upper),
                    extra_starts: self.starts.unwrap_or(0),
                    seed: self.seed,
                })
            }
        };
        check_lengths(&choice, n_params, correlation, dim)?;
        Ok(choice)
    }

    /// Refuses a training table too small for the regression (`rows` sites in `dim` inputs).
    pub fn check_rows(&self, rows: usize, dim: usize, path: &Path) -> Result<(), SettingsError> {
        let needed = self.regression.n_terms(dim).max(2);
        if rows < needed {
            return Err(SettingsError(format!(
                "{}: {rows} data row(s), but {} regression in {dim} inputs needs at least \
                 {needed}{}",
                path.display(),
                self.regression,
                if needed > 2 {
                    " (use a lower --regression degree or more data)"
                } else {
                    ""
                }
            )));
        }
        Ok(())
    }
}

/// The training table without its noise-variance column, and that column's values, when
/// `--nugget replicates` asks for them (`--y-var-column NAME`, default `y_var`).
pub fn split_variance_column(
    mut train: Table,
    replicates: bool,
    column: Option<&str>,
    path: &Path,
) -> Result<(Table, Option<Vec<f64>>), SettingsError> {
    if !replicates {
        if let Some(name) = column {
            return Err(SettingsError(format!(
                "--y-var-column {name} is used by --nugget replicates only; add it, or drop the \
                 flag"
            )));
        }
        return Ok((train, None));
    }
    let name = column.unwrap_or("y_var");
    let Some(j) = train.header.iter().position(|h| h == name) else {
        return Err(SettingsError(format!(
            "{}: --nugget replicates needs a column of noise variances, '{name}', which the \
             header ({}) does not have{}",
            path.display(),
            train.header.join(","),
            if column.is_none() {
                " (name it with --y-var-column)"
            } else {
                ""
            }
        )));
    };
    let variance = train.column(j);
    if let Some(i) = variance.iter().position(|v| *v < 0.0) {
        return Err(SettingsError(format!(
            "{}:{}: column {} ('{name}') is {}; a variance must be >= 0",
            path.display(),
            train.lines[i],
            j + 1,
            variance[i]
        )));
    }
    let cols = train.cols();
    train.values = (0..train.rows)
        .flat_map(|i| {
            let row = &train.values[i * cols..(i + 1) * cols];
            row.iter()
                .enumerate()
                .filter(|&(k, _)| k != j)
                .map(|(_, v)| *v)
                .collect::<Vec<_>>()
        })
        .collect();
    train.header.remove(j);
    Ok((train, Some(variance)))
}

/// The sites (row-major, `dim` inputs) and values of a training table whose last column is y.
pub fn training_data(
    train: &Table,
    path: &Path,
) -> Result<(Vec<f64>, Vec<f64>, usize), SettingsError> {
    if train.cols() < 2 {
        return Err(SettingsError(format!(
            "{}: {} column(s); expected at least one input column and y last",
            path.display(),
            train.cols()
        )));
    }
    let dim = train.cols() - 1;
    let mut x = Vec::with_capacity(train.rows * dim);
    let mut y = Vec::with_capacity(train.rows);
    for i in 0..train.rows {
        let row = train.row(i);
        x.extend_from_slice(&row[..dim]);
        y.push(row[dim]);
    }
    Ok((x, y, dim))
}

/// The predict file must have the training inputs' columns, in order; an extra last column
/// named like the training y holds true values. Returns that column's index.
pub fn check_predict_columns(
    train: &Table,
    predict: &Table,
    path: &Path,
) -> Result<Option<usize>, SettingsError> {
    let dim = train.cols() - 1;
    let inputs = &train.header[..dim];
    let truth = if predict.cols() == dim {
        None
    } else if predict.cols() == dim + 1 && predict.header[dim] == train.header[dim] {
        Some(dim)
    } else {
        return Err(SettingsError(format!(
            "{}: {} columns ({}); expected the {dim} input columns of the training file ({})",
            path.display(),
            predict.cols(),
            predict.header.join(","),
            inputs.join(",")
        )));
    };
    if let Some(j) = (0..dim).find(|&j| predict.header[j] != inputs[j]) {
        return Err(SettingsError(format!(
            "{}: column {} is '{}', the training file has '{}' there",
            path.display(),
            j + 1,
            predict.header[j],
            inputs[j]
        )));
    }
    Ok(truth)
}

fn check_lengths(
    choice: &ThetaChoice,
    n_params: usize,
    corr: Correlation,
    dim: usize,
) -> Result<(), SettingsError> {
    let ok = |v: &[f64]| {
        v.len() == 1 || v.len() == n_params || (corr == Correlation::ExpG && v.len() == 2)
    };
    let expected = if n_params == dim {
        format!("1 or {dim} values (one per input)")
    } else {
        format!("2 or {n_params} values (one per input, then the exponent)")
    };
    let check = |flag: &str, v: &[f64]| {
        if ok(v) {
            Ok(())
        } else {
            Err(SettingsError(format!(
                "--{flag} has {} values, expected {expected}",
                v.len()
            )))
        }
    };
    // The expg exponent (its last parameter) lives in (0, 2]; a bound beyond it was meant for
    // theta (one value for all parameters) more often than for the exponent.
    let exponent_in_range = |flag: &str, v: &[f64]| {
        let p = corr.expand_theta(v, dim)[n_params - 1];
        if corr != Correlation::ExpG || p <= EXPG_MAX_POWER {
            return Ok(());
        }
        Err(SettingsError(format!(
            "--{flag} gives the expg exponent (its last value) {p}, but the exponent must be in \
             (0, 2]; give --{flag} as 2 values (theta, exponent) or {n_params} (one per input, \
             then the exponent)"
        )))
    };
    let check_bounds = |lower: &[f64], upper: &[f64], theta0: Option<&Vec<f64>>| {
        check("lower", lower)?;
        check("upper", upper)?;
        exponent_in_range("lower", lower)?;
        exponent_in_range("upper", upper)?;
        if let Some(t0) = theta0 {
            check("theta0", t0)?;
            exponent_in_range("theta0", t0)?;
        }
        let full = |v: &[f64]| corr.expand_theta(v, dim);
        let (lo, up) = (full(lower), full(upper));
        let t0 = theta0.map(|t| full(t));
        for k in 0..n_params {
            if lo[k] <= 0.0 {
                return Err(SettingsError(format!(
                    "--lower value {} is {}; the bounds must satisfy 0 < lower ≤ upper",
                    k + 1,
                    lo[k]
                )));
            }
            if lo[k] > up[k] {
                return Err(SettingsError(format!(
                    "--lower value {} ({}) is greater than --upper value {} ({})",
                    k + 1,
                    lo[k],
                    k + 1,
                    up[k]
                )));
            }
            if let Some(t0) = &t0 {
                if t0[k] <= 0.0 {
                    return Err(SettingsError(format!(
                        "--theta0 value {} is {}; theta0 must be > 0",
                        k + 1,
                        t0[k]
                    )));
                }
            }
        }
        Ok(())
    };
    match choice {
        ThetaChoice::Fixed(t) => {
            check("theta", t)?;
            exponent_in_range("theta", t)?;
            if let Some(k) = t.iter().position(|v| *v <= 0.0) {
                return Err(SettingsError(format!(
                    "--theta value {} is {}; theta must be > 0",
                    k + 1,
                    t[k]
                )));
            }
        }
        ThetaChoice::Search(s) => check_bounds(&s.lower, &s.upper, Some(&s.theta0))?,
        ThetaChoice::Gradient(s) => check_bounds(&s.lower, &s.upper, s.warm_starts.first())?,
    }
    Ok(())
}

/// Turns a kriging error on the training data into a message with the file's line numbers.
pub fn locate(e: KrigingError, table: &Table, path: &Path) -> SettingsError {
    let file = path.display();
    let msg = match &e {
        KrigingError::NonFinite { row, column } => {
            let col = column.unwrap_or(table.cols() - 1);
            format!(
                "{file}:{}: column {} ('{}') is not a finite number",
                table.lines[*row],
                col + 1,
                table.header[col]
            )
        }
        KrigingError::DuplicateSites { first, second } => format!(
            "{file}: lines {} and {} have the same inputs; duplicate sites are not allowed",
            table.lines[*first], table.lines[*second]
        ),
        KrigingError::TooFewSites { n, needed } => format!(
            "{file}: {n} data rows, but the regression needs at least {needed} (use a lower \
             --regression degree or more data)"
        ),
        KrigingError::Overflow { column } => {
            let col = column.unwrap_or(table.cols() - 1);
            format!(
                "{file}: column {} ('{}'): the values are too large to normalise (their mean or \
                 spread overflows a double); rescale the column",
                col + 1,
                table.header[col]
            )
        }
        KrigingError::IllConditionedRegression => {
            let dim = table.cols() - 1;
            let constant: Vec<String> = (0..dim)
                .filter(|&j| {
                    let first = table.values[j];
                    (0..table.rows).all(|i| table.row(i)[j] == first)
                })
                .map(|j| format!("'{}'", table.header[j]))
                .collect();
            if constant.is_empty() {
                format!("{file}: {e}")
            } else {
                format!(
                    "{file}: {e}; input column(s) {} are constant, which a linear or quadratic \
                     trend cannot use (drop them or use --regression constant)",
                    constant.join(", ")
                )
            }
        }
        KrigingError::NotPositiveDefinite { .. }
        | KrigingError::IllConditionedFt { .. }
        | KrigingError::BadParameterRegion { .. } => format!("{file}: {e}"),
        _ => e.to_string(),
    };
    SettingsError(msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> FitSettings {
        FitSettings {
            regression: Regression::Constant,
            correlation: Correlation::Gauss,
            optimizer: Optimizer::Boxmin,
            theta: None,
            theta0: None,
            lower: None,
            upper: None,
            starts: None,
            seed: 1,
            nugget: NuggetChoice::Dace,
        }
    }

    #[test]
    fn nugget_choices_parse_and_refuse_with_the_flag_named() {
        assert_eq!("dace".parse::<NuggetChoice>(), Ok(NuggetChoice::Dace));
        assert_eq!(
            "1e-4".parse::<NuggetChoice>(),
            Ok(NuggetChoice::Fixed(1e-4))
        );
        assert_eq!(
            "replicates".parse::<NuggetChoice>(),
            Ok(NuggetChoice::Replicates)
        );
        for bad in ["-1", "inf", "nan", "fitted"] {
            let e = bad.parse::<NuggetChoice>().unwrap_err().0;
            assert!(e.contains("--nugget") && e.contains(bad), "{e}");
        }
        // Replicates fit their floor like `fit`.
        assert_eq!(
            NuggetChoice::Replicates.nugget(),
            NuggetChoice::Fit.nugget()
        );
    }

    /// boxmin's defaults are DACE's (theta0 1, bounds [1e-3, 1e2] per input, Lophaven et al.
    /// 2002, §5 and the dacefit examples); a fixed theta with a fitted nugget is refused.
    #[test]
    fn the_theta_search_defaults_and_refusals() {
        let ThetaChoice::Search(s) = settings().theta_choice(3).unwrap() else {
            panic!("boxmin gives a pattern search")
        };
        assert_eq!(
            (s.theta0, s.lower, s.upper),
            (vec![1.0; 3], vec![1e-3; 3], vec![1e2; 3])
        );
        let fixed = FitSettings {
            theta: Some(vec![1.0]),
            nugget: NuggetChoice::Fit,
            ..settings()
        };
        assert!(fixed.check().unwrap_err().0.contains("--theta"));
        let reversed = FitSettings {
            lower: Some(vec![2.0]),
            upper: Some(vec![1.0]),
            ..settings()
        };
        let e = reversed.theta_choice(2).unwrap_err().0;
        assert!(
            e.contains("--lower value 1 (2)") && e.contains("--upper"),
            "{e}"
        );
        let e = settings().check_rows(3, 2, Path::new("t.csv"));
        assert!(e.is_ok());
        let quad = FitSettings {
            regression: Regression::Quadratic,
            ..settings()
        };
        // A quadratic trend in 2 inputs has 6 terms.
        let e = quad.check_rows(5, 2, Path::new("t.csv")).unwrap_err().0;
        assert!(e.contains("needs at least 6"), "{e}");
    }

    #[test]
    fn the_variance_column_is_taken_out_of_the_inputs() {
        let t = Table::parse(
            "a,y_var,y\n1,0.5,10\n2,0.25,20\n",
            Path::new("t.csv"),
            false,
        )
        .unwrap();
        let (rest, var) = split_variance_column(t, true, None, Path::new("t.csv")).unwrap();
        assert_eq!(var, Some(vec![0.5, 0.25]));
        assert_eq!(rest.header, ["a", "y"]);
        let (x, y, dim) = training_data(&rest, Path::new("t.csv")).unwrap();
        assert_eq!((x, y, dim), (vec![1.0, 2.0], vec![10.0, 20.0], 1));
        let t = Table::parse("a,y\n1,10\n", Path::new("t.csv"), false).unwrap();
        let e = split_variance_column(t, false, Some("v"), Path::new("t.csv")).unwrap_err();
        assert!(e.0.contains("--nugget replicates"), "{e}");
    }
}
