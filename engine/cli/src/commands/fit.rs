//! `krigopt fit`: a DACE-style surrogate on CSV files (docs/cli.md). Thin: the flags become
//! [`FitSettings`], the library checks them and the files ([`krigopt::settings::fit`]) and
//! fits; this file reads, times, writes the CSV and prints the report.

use super::values::{float_list, FloatList};
use super::Failure;
use clap::Args;
use krigopt::kriging::{fit_with, Correlation, FitOptions, Optimizer, Regression, TrainingSet};
use krigopt::settings::fit::{
    check_predict_columns, locate, split_variance_column, training_data, FitSettings, NuggetChoice,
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
    let settings = fit_settings(args)?;
    let (train, variance) = split_variance_column(
        read_table(&args.train)?,
        settings.nugget == NuggetChoice::Replicates,
        args.y_var_column.as_deref(),
        &args.train,
    )?;
    let (x, y, dim) = training_data(&train, &args.train)?;
    let spec = settings.spec();
    settings.check()?;
    settings.check_rows(train.rows, dim, &args.train)?;
    let choice = settings.theta_choice(dim)?;

    let read_at = started.elapsed();
    let located = |e| Failure::from(locate(e, &train, &args.train));
    let mut data = TrainingSet::new(&x, &y, dim).map_err(located)?;
    if let Some(v) = &variance {
        data = data.with_noise_variance(v).map_err(located)?;
    }
    let (model, report) =
        fit_with(&data, &spec, &choice, FitOptions { threads }).map_err(located)?;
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

/// The settings of the flags (the nugget parsed, the theta lists unwrapped).
fn fit_settings(args: &FitArgs) -> Result<FitSettings, Failure> {
    let list = |v: &Option<FloatList>| v.as_ref().map(|l| l.0.clone());
    Ok(FitSettings {
        regression: args.regression,
        correlation: args.correlation,
        optimizer: args.optimizer,
        theta: list(&args.theta),
        theta0: list(&args.theta0),
        lower: list(&args.lower),
        upper: list(&args.upper),
        starts: args.starts,
        seed: args.seed,
        nugget: match args.nugget.as_deref() {
            None => NuggetChoice::Dace,
            Some(text) => text.parse()?,
        },
    })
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
