//! `krigopt fit`: a DACE-style surrogate on CSV files (docs/cli.md).

use super::values::{float_list, FloatList};
use super::Failure;
use clap::Args;
use krigopt::kriging::EXPG_MAX_POWER;
use krigopt::kriging::{
    fit_with, Correlation, FitOptions, GradientSearch, KrigingError, KrigingSpec, Nugget,
    Optimizer, Regression, ThetaChoice, ThetaSearch, TrainingSet,
};
use krigopt::table::{write_csv, write_csv_rows, Table};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct FitArgs {
    /// Training data: CSV with a header row; the last column is y.
    #[arg(long, value_name = "FILE.csv")]
    pub train: PathBuf,
    /// Sites to predict: CSV with a header row and the training file's input columns (an extra
    /// last column named like the training y is taken as the true value and gives an RMSE).
    #[arg(long, value_name = "FILE.csv")]
    pub predict: PathBuf,
    /// Trend: constant | linear | quadratic (DACE regpoly0/1/2).
    #[arg(long, default_value = "constant", value_parser = parse_regression)]
    pub regression: Regression,
    /// Correlation family.
    #[arg(long, default_value = "gauss", value_parser = parse_correlation)]
    pub correlation: Correlation,
    /// The theta search: bfgs (multi-start projected BFGS on the log-likelihood in log theta,
    /// with its analytic gradient) or boxmin (DACE's pattern search from --theta0, exactly).
    #[arg(long, default_value = "bfgs", value_parser = parse_optimizer)]
    pub optimizer: Optimizer,
    /// Fixed theta (one value per input, or one for all): no likelihood search.
    #[arg(long, value_name = "T1,...", value_parser = float_list, allow_hyphen_values = true, conflicts_with_all = ["theta0", "lower", "upper"])]
    pub theta: Option<FloatList>,
    /// Start of the theta search (boxmin: default 1 for every input; a start outside [lower,
    /// upper] is moved inside, as DACE's boxmin does; bfgs: an extra start beside the screened
    /// ones).
    #[arg(long, value_name = "T1,...", value_parser = float_list, allow_hyphen_values = true)]
    pub theta0: Option<FloatList>,
    /// Lower bounds of the theta search (default 1e-6 for bfgs, 1e-3 for boxmin).
    #[arg(long, value_name = "L1,...", value_parser = float_list, allow_hyphen_values = true)]
    pub lower: Option<FloatList>,
    /// Upper bounds of the theta search (default 1e2; 2 for the expg exponent).
    #[arg(long, value_name = "U1,...", value_parser = float_list, allow_hyphen_values = true)]
    pub upper: Option<FloatList>,
    /// boxmin: extra runs from random starts (default 0 = DACE exactly); bfgs: local searches
    /// from the best screened starts (default 2). The lowest psi wins.
    #[arg(long)]
    pub starts: Option<usize>,
    /// Seed of the random (boxmin) or Latin hypercube (bfgs) starts.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The diagonal of R beyond DACE's (10+m)·eps: `dace` (that alone: interpolation), a
    /// VALUE (normalised units), `fit` (searched with theta in [1e-10, 1]), or `replicates`
    /// (each site's noise variance from the training file's variance column on the diagonal,
    /// with a fitted nugget as their floor) [default: dace].
    #[arg(long, value_name = "dace|VALUE|fit|replicates")]
    pub nugget: Option<String>,
    /// With `--nugget replicates`: the training file's column of each y's noise variance (for
    /// a mean of k replicates: their variance over k) [default: a column named y_var]. It is
    /// not an input.
    #[arg(long, value_name = "NAME")]
    pub y_var_column: Option<String>,
    /// Threads for the theta search and the predictions (default: 2 where the machine has two
    /// cores or more, else 1). The results do not depend on it.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..))]
    pub threads: Option<u32>,
    /// Write the prediction CSV here instead of stdout.
    #[arg(long, value_name = "FILE.csv")]
    pub out: Option<PathBuf>,
}

/// σ² (in units of the variance of y) above which the model is reported as degenerate: a
/// healthy fit has σ² of order one; a nearly singular R lets the GLS reach 10¹² and more.
const DEGENERATE_SIGMA2: f64 = 1e6;

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

/// Two threads where there are two cores: the theta search pairs its evaluations on two
/// threads and gains nothing from more ([`krigopt::kriging::concurrent`]).
fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(2))
}

fn parse_regression(s: &str) -> Result<Regression, String> {
    s.parse()
}

fn parse_correlation(s: &str) -> Result<Correlation, String> {
    s.parse()
}

fn parse_optimizer(s: &str) -> Result<Optimizer, String> {
    s.parse()
}

/// The training table without its noise-variance column, and that column's values, when
/// `--nugget replicates` asks for them (`--y-var-column NAME`, default `y_var`).
fn split_variance_column(
    mut train: Table,
    replicates: bool,
    column: Option<&str>,
    path: &Path,
) -> Result<(Table, Option<Vec<f64>>), Failure> {
    if !replicates {
        if let Some(name) = column {
            return Err(Failure::Usage(format!(
                "--y-var-column {name} is used by --nugget replicates only; add it, or drop the \
                 flag"
            )));
        }
        return Ok((train, None));
    }
    let name = column.unwrap_or("y_var");
    let Some(j) = train.header.iter().position(|h| h == name) else {
        return Err(Failure::Usage(format!(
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
        return Err(Failure::Usage(format!(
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

pub fn run(args: &FitArgs) -> Result<(), Failure> {
    let threads = args.threads.map_or_else(default_threads, |t| t as usize);
    // Created before the fit, so that a path that cannot be written fails at once instead of
    // after the work; removed again if the job fails, so no partial file is left.
    let mut out_file = match &args.out {
        Some(path) => Some(std::fs::File::create(path).map_err(|e| {
            Failure::Usage(format!(
                "--out {}: cannot create the file: {e}",
                path.display()
            ))
        })?),
        None => None,
    };
    let started = Instant::now();
    let result = std::thread::scope(|scope| {
        // The prediction sites are not needed before the model is fitted: with a second thread
        // they are read meanwhile (its work fills the gaps of the theta search), else first,
        // so that a bad predict file fails before the fit rather than after it.
        let predict_reader = (threads >= 2).then(|| scope.spawn(|| read_table(&args.predict)));
        let read_first = match predict_reader {
            Some(_) => None,
            None => Some(read_table(&args.predict)?),
        };
        let predict_table = || match (predict_reader, read_first) {
            (Some(reader), _) => reader.join().unwrap_or_else(|_| {
                Err(Failure::Run(format!(
                    "{}: the reading thread failed",
                    args.predict.display()
                )))
            }),
            (None, Some(table)) => Ok(table),
            (None, None) => read_table(&args.predict),
        };
        run_with(args, threads, started, out_file.as_mut(), predict_table)
    });
    if let (Err(_), Some(path)) = (&result, &args.out) {
        let _ = std::fs::remove_file(path);
    }
    result
}

fn read_table(path: &Path) -> Result<Table, Failure> {
    Table::read(path, false).map_err(|e| Failure::Usage(e.to_string()))
}

/// The job after the output file is open; `started` is when reading began (the predict file
/// may already have been read).
fn run_with(
    args: &FitArgs,
    threads: usize,
    started: Instant,
    out_file: Option<&mut std::fs::File>,
    predict_table: impl FnOnce() -> Result<Table, Failure>,
) -> Result<(), Failure> {
    let replicates = args.nugget.as_deref() == Some("replicates");
    let (train, variance) = split_variance_column(
        read_table(&args.train)?,
        replicates,
        args.y_var_column.as_deref(),
        &args.train,
    )?;
    if train.cols() < 2 {
        return Err(Failure::Usage(format!(
            "{}: {} column(s); expected at least one input column and y last",
            args.train.display(),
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

    let spec = KrigingSpec {
        regression: args.regression,
        correlation: args.correlation,
        nugget: parse_nugget(args.nugget.as_deref())?,
    };
    if args.theta.is_some() && matches!(spec.nugget, Nugget::Fitted { .. }) {
        return Err(Failure::Usage(
            "--nugget fit searches the nugget together with theta, so it cannot be combined \
             with --theta; give the nugget as a number, or search theta too"
                .into(),
        ));
    }
    let needed = spec.regression.n_terms(dim).max(2);
    if train.rows < needed {
        return Err(Failure::Usage(format!(
            "{}: {} data row(s), but {} regression in {dim} inputs needs at least {needed}{}",
            args.train.display(),
            train.rows,
            spec.regression,
            if needed > 2 {
                " (use a lower --regression degree or more data)"
            } else {
                ""
            }
        )));
    }
    let n_params = spec.correlation.n_params(dim);
    let choice = match &args.theta {
        Some(t) => ThetaChoice::Fixed(t.0.clone()),
        None if args.optimizer == Optimizer::Bfgs => {
            let d = GradientSearch::default_for(n_params);
            let mut search = GradientSearch {
                lower: args.lower.as_ref().map_or(d.lower.clone(), |v| v.0.clone()),
                upper: args.upper.as_ref().map_or(d.upper.clone(), |v| v.0.clone()),
                local_searches: args.starts.unwrap_or(d.local_searches),
                seed: args.seed,
                ..d
            };
            if spec.correlation == Correlation::ExpG && args.upper.is_none() {
                search.upper[n_params - 1] = EXPG_MAX_POWER;
            }
            if let Some(t0) = &args.theta0 {
                search
                    .warm_starts
                    .push(spec.correlation.expand_theta(&t0.0, dim));
            }
            ThetaChoice::Gradient(search)
        }
        None => {
            let mut d = ThetaSearch::dace_default(n_params);
            if spec.correlation == Correlation::ExpG {
                d.upper[n_params - 1] = EXPG_MAX_POWER;
            }
            ThetaChoice::Search(ThetaSearch {
                theta0: args.theta0.as_ref().map_or(d.theta0, |v| v.0.clone()),
                lower: args.lower.as_ref().map_or(d.lower, |v| v.0.clone()),
                upper: args.upper.as_ref().map_or(d.upper, |v| v.0.clone()),
                extra_starts: args.starts.unwrap_or(0),
                seed: args.seed,
            })
        }
    };
    check_lengths(&choice, n_params, spec.correlation, dim)?;

    let read_at = started.elapsed();
    let mut data = TrainingSet::new(&x, &y, dim).map_err(|e| locate(e, &train, &args.train))?;
    if let Some(v) = &variance {
        data = data
            .with_noise_variance(v)
            .map_err(|e| locate(e, &train, &args.train))?;
    }
    let (model, report) = fit_with(&data, &spec, &choice, FitOptions { threads })
        .map_err(|e| locate(e, &train, &args.train))?;
    let fitted_at = started.elapsed();
    let predict = predict_table()?;
    let truth = check_predict_columns(&train, &predict, &args.predict)?;
    // Reading the predict file (or waiting for the thread that read it) counts as reading.
    let predict_read_at = started.elapsed();

    let m = predict.rows;
    let px: Vec<f64> = (0..m)
        .flat_map(|i| predict.row(i)[..dim].to_vec())
        .collect();
    let mut yp = vec![0.0; m];
    let mut mse = vec![0.0; m];
    model.predict_batch_parallel(&px, &mut yp, Some(&mut mse), threads);
    let predicted_at = started.elapsed();

    // The inputs, the prediction, its mse and standard deviation (what an error bar needs),
    // and the true value beside them when the predict file has one, so the file alone holds
    // the residuals.
    let mut header: Vec<&str> = predict.header[..dim].iter().map(String::as_str).collect();
    header.extend(["y", "mse", "std"]);
    let true_y: Option<Vec<f64>> = truth.map(|col| predict.column(col));
    if true_y.is_some() {
        header.push("y_true");
    }
    let cell = |i: usize, j: usize| match j {
        j if j < dim => px[i * dim + j],
        j if j == dim => yp[i],
        j if j == dim + 1 => mse[i],
        j if j == dim + 2 => mse[i].max(0.0).sqrt(),
        _ => true_y.as_ref().map_or(f64::NAN, |t| t[i]),
    };
    let csv = if threads >= 2 && m >= 2 {
        // Formatting 14,000 floats is a sizeable part of the job: half on each thread.
        let half = m / 2;
        std::thread::scope(|scope| {
            let rest = scope.spawn(|| {
                let mut part = String::with_capacity((m - half) * header.len() * 20);
                write_csv_rows(&mut part, header.len(), half..m, cell);
                part
            });
            let mut csv = write_csv(&header, half, cell);
            let rest = rest
                .join()
                .map_err(|_| Failure::Run("the formatting thread failed".into()))?;
            csv.push_str(&rest);
            Ok::<_, Failure>(csv)
        })?
    } else {
        write_csv(&header, m, cell)
    };
    match (out_file, &args.out) {
        (Some(file), Some(path)) => file
            .write_all(csv.as_bytes())
            .map_err(|e| Failure::Run(format!("{}: cannot write: {e}", path.display())))?,
        _ => std::io::stdout()
            .lock()
            .write_all(csv.as_bytes())
            .map_err(|e| Failure::Run(format!("cannot write the predictions to stdout: {e}")))?,
    }
    let written_at = started.elapsed();

    eprintln!(
        "kriging fit: {} sites, {} inputs, regression {}, correlation {}, theta by {}",
        train.rows,
        dim,
        spec.regression,
        spec.correlation,
        if args.theta.is_some() {
            "--theta".to_string()
        } else {
            args.optimizer.to_string()
        }
    );
    eprintln!("theta  = {}", join(&report.theta));
    if model.gls.sigma2 > DEGENERATE_SIGMA2 {
        eprintln!(
            "warning: the fitted process variance is {} times the variance of y: the \
             correlation matrix is nearly singular (sites nearly coincide, or theta is too small \
             for their spacing) and the predictions are unreliable; try --nugget fit, or a \
             larger --lower or --theta",
            join(&[model.gls.sigma2])
        );
    }
    if report.nugget > 0.0 {
        eprintln!("nugget = {}", report.nugget);
    }
    eprintln!("beta   = {}", join(&model.gls.beta));
    eprintln!("sigma2 = {}", model.sigma2());
    eprintln!("psi    = {}", report.psi);
    eprintln!(
        "likelihood evaluations: {}; read {:.2} ms, fit {:.2} ms, predict {:.2} ms, write {:.2} \
         ms ({threads} thread(s))",
        report.evaluations,
        ms(read_at + (predict_read_at - fitted_at)),
        ms(fitted_at - read_at),
        ms(predicted_at - predict_read_at),
        ms(written_at - predicted_at)
    );
    if let (Some(col), true) = (truth, m > 0) {
        let t = predict.column(col);
        let rmse = (t.iter().zip(&yp).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / m as f64).sqrt();
        eprintln!("rmse against column '{}' = {rmse}", predict.header[col]);
    }
    Ok(())
}

/// The predict file must have the training inputs' columns, in order; an extra last column
/// named like the training y holds true values. Returns that column's index.
fn check_predict_columns(
    train: &Table,
    predict: &Table,
    path: &Path,
) -> Result<Option<usize>, Failure> {
    let dim = train.cols() - 1;
    let inputs = &train.header[..dim];
    let truth = if predict.cols() == dim {
        None
    } else if predict.cols() == dim + 1 && predict.header[dim] == train.header[dim] {
        Some(dim)
    } else {
        return Err(Failure::Usage(format!(
            "{}: {} columns ({}); expected the {dim} input columns of the training file ({})",
            path.display(),
            predict.cols(),
            predict.header.join(","),
            inputs.join(",")
        )));
    };
    if let Some(j) = (0..dim).find(|&j| predict.header[j] != inputs[j]) {
        return Err(Failure::Usage(format!(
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
) -> Result<(), Failure> {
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
            Err(Failure::Usage(format!(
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
        Err(Failure::Usage(format!(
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
                return Err(Failure::Usage(format!(
                    "--lower value {} is {}; the bounds must satisfy 0 < lower ≤ upper",
                    k + 1,
                    lo[k]
                )));
            }
            if lo[k] > up[k] {
                return Err(Failure::Usage(format!(
                    "--lower value {} ({}) is greater than --upper value {} ({})",
                    k + 1,
                    lo[k],
                    k + 1,
                    up[k]
                )));
            }
            if let Some(t0) = &t0 {
                if t0[k] <= 0.0 {
                    return Err(Failure::Usage(format!(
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
                return Err(Failure::Usage(format!(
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

fn parse_nugget(text: Option<&str>) -> Result<Nugget, Failure> {
    match text {
        None | Some("dace") => Ok(Nugget::Dace),
        // The per-site variances are attached to the data; the nugget is their fitted floor.
        Some("fit") | Some("replicates") => Ok(Nugget::Fitted {
            initial: 1e-6,
            lower: 1e-10,
            upper: 1.0,
            scan: true,
        }),
        Some(v) => match v.parse::<f64>() {
            Ok(x) if x.is_finite() && x >= 0.0 => Ok(Nugget::Fixed { value: x }),
            _ => Err(Failure::Usage(format!(
                "--nugget '{v}': expected dace, a number ≥ 0, fit or replicates"
            ))),
        },
    }
}

/// Turns a kriging error on the training data into a message with the file's line numbers.
fn locate(e: KrigingError, table: &Table, path: &Path) -> Failure {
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
    Failure::Usage(msg)
}

/// The values, each in the shortest form that reads back bit-identical (`1e-300`, not 300
/// digits).
fn join(v: &[f64]) -> String {
    let mut buffer = zmij::Buffer::new();
    v.iter()
        .map(|&x| buffer.format(x).to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
