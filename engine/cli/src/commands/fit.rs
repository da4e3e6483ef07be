//! `krigopt fit`: a DACE-style surrogate on CSV files (docs/cli.md). Thin: the flags become
//! [`FitSettings`], the library checks them and the files ([`krigopt::settings::fit`]) and
//! fits; this file reads, times, writes the CSV and prints the report.

use super::fit_shared::{spawn_helper, Shared};
use super::fit_sites::Sites;
use super::values::{float_list, FloatList};
use super::Failure;
use clap::Args;
use krigopt::kriging::{
    fit_with, Correlation, FitOptions, FitReport, KrigingModel, Optimizer, Regression, ThetaChoice,
    TrainingSet,
};
use krigopt::settings::fit::{
    locate, split_variance_column, training_data, FitSettings, NuggetChoice,
};
use krigopt::table::Table;
use std::io::Write;
use std::path::PathBuf;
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
    cores().min(2)
}

/// The cores this process may run on. On Linux its CPU affinity, one system call: std's
/// `available_parallelism` also reads the cgroup CPU quota from /proc and /sys, which took
/// some 0.1 ms here, a fiftieth of a small fit's whole process (under a quota below two cores
/// the two threads then share it; the results do not depend on the threads).
fn cores() -> usize {
    #[cfg(target_os = "linux")]
    {
        // SAFETY: an all-zero cpu_set_t is a valid (empty) set, and sched_getaffinity writes
        // at most the size it is given into it.
        let mut set: libc::cpu_set_t = unsafe { std::mem::zeroed() };
        let size = std::mem::size_of::<libc::cpu_set_t>();
        if unsafe { libc::sched_getaffinity(0, size, &mut set) } == 0 {
            // SAFETY: `set` is an initialised cpu_set_t.
            return usize::try_from(unsafe { libc::CPU_COUNT(&set) }).map_or(1, |n| n.max(1));
        }
    }
    std::thread::available_parallelism().map_or(1, |n| n.get())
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
    let result = run_job(args, threads, started, out_file.as_mut());
    if let (Err(_), Some(path)) = (&result, &args.out) {
        let _ = std::fs::remove_file(path);
    }
    result
}

/// The training side of the job, read and checked: what the fit needs.
struct Training {
    settings: FitSettings,
    train: Table,
    x: Vec<f64>,
    y: Vec<f64>,
    dim: usize,
    variance: Option<Vec<f64>>,
    choice: ThetaChoice,
}

impl Training {
    fn read(args: &FitArgs) -> Result<Training, Failure> {
        let settings = fit_settings(args)?;
        let train = Table::read(&args.train, false).map_err(|e| Failure::Usage(e.to_string()))?;
        let (train, variance) = split_variance_column(
            train,
            settings.nugget == NuggetChoice::Replicates,
            args.y_var_column.as_deref(),
            &args.train,
        )?;
        let (x, y, dim) = training_data(&train, &args.train)?;
        settings.check()?;
        settings.check_rows(train.rows, dim, &args.train)?;
        let choice = settings.theta_choice(dim)?;
        Ok(Training {
            settings,
            train,
            x,
            y,
            dim,
            variance,
            choice,
        })
    }

    /// The theta search and the model (`threads` for the search, [`FitOptions`]).
    fn fit(&self, args: &FitArgs, threads: usize) -> Result<(KrigingModel, FitReport), Failure> {
        let located = |e| Failure::from(locate(e, &self.train, &args.train));
        let mut data = TrainingSet::new(&self.x, &self.y, self.dim).map_err(located)?;
        if let Some(v) = &self.variance {
            data = data.with_noise_variance(v).map_err(located)?;
        }
        fit_with(
            &data,
            &self.settings.spec(),
            &self.choice,
            FitOptions { threads },
        )
        .map_err(located)
    }
}

/// When each phase of the job ended.
struct Phases {
    started: Instant,
    /// The training file read and checked (without the helper, the predict file too).
    read: Instant,
    fitted: Instant,
    /// The prediction sites at hand (read by the helper, or here).
    sites: Instant,
    /// The predictions made and formatted.
    predicted: Instant,
    written: Instant,
}

/// The job: the training file read and the model fitted on the calling thread; with two
/// threads and a job worth it ([`worth_a_helper`]), a helper meanwhile reads the predict file,
/// formats its cells and then shares the blocks of predictions, never waited for
/// ([`super::fit_shared`]). Without the helper the predict file is read before the fit, so
/// that a bad one fails before the work.
fn run_job(
    args: &FitArgs,
    threads: usize,
    started: Instant,
    out_file: Option<&mut std::fs::File>,
) -> Result<(), Failure> {
    let training = Training::read(args)?;
    let dim = training.dim;
    let shared = Shared::new(args.predict.clone(), &training.train, dim);
    let helper = if threads >= 2 && worth_a_helper(training.train.rows, &args.predict) {
        spawn_helper(&shared)
    } else {
        None
    };
    let helper = helper.as_ref();
    if helper.is_none() {
        shared.job().as_ref().map_err(Failure::clone)?;
    }
    let read = Instant::now();
    let fitted_model = training
        .fit(args, threads)
        .inspect_err(|_| shared.give_up(helper));
    let (model, report) = fitted_model?;
    let fitted = Instant::now();
    let model = shared.set_model(model, helper);
    let job = shared.job().as_ref().map_err(|e| {
        shared.give_up(helper);
        e.clone()
    })?;
    let sites_at = Instant::now();
    let blocks = shared.blocks(job, model);
    let predicted = Instant::now();
    let header = job.sites.header_line(dim);
    let mut parts = vec![header.as_str()];
    parts.extend(blocks.iter().map(|b| b.text.as_str()));
    write_output(args, out_file, &parts)?;
    let phases = Phases {
        started,
        read,
        fitted,
        sites: sites_at,
        predicted,
        written: Instant::now(),
    };
    let y: Vec<f64> = blocks.iter().flat_map(|b| b.y.iter().copied()).collect();
    report_fit(
        args, &training, &job.sites, model, &report, &y, &phases, threads,
    )
}

/// Training sites from which `krigopt fit` starts its helper thread (with `--threads` ≥ 2).
const HELPER_MIN_SITES: usize = 50;
/// Predict-file size from which it does so whatever the number of sites (some 20,000 rows).
const HELPER_MIN_PREDICT_BYTES: u64 = 1 << 20;

/// Whether a helper thread pays for itself. Below both limits the whole job after reading the
/// training file takes a couple of milliseconds, and a thread's start, its memory and the
/// hand-over cost about what it saves: measured on the surrogate panel (2000 prediction
/// sites, 80 interleaved runs, whole process), one thread against two took 0.91 of the time
/// at n = 30 and 0.98 at n = 40, but 1.09 at n = 60 and 1.15–1.18 at n = 80–90.
fn worth_a_helper(sites: usize, predict: &std::path::Path) -> bool {
    sites >= HELPER_MIN_SITES
        || std::fs::metadata(predict).is_ok_and(|m| m.len() >= HELPER_MIN_PREDICT_BYTES)
}

/// Writes the output's parts, in order, to `--out` or stdout.
fn write_output(
    args: &FitArgs,
    out_file: Option<&mut std::fs::File>,
    parts: &[&str],
) -> Result<(), Failure> {
    match (out_file, &args.out) {
        (Some(file), Some(path)) => parts.iter().try_for_each(|p| {
            file.write_all(p.as_bytes())
                .map_err(|e| Failure::Run(format!("{}: cannot write: {e}", path.display())))
        }),
        _ => {
            let mut stdout = std::io::stdout().lock();
            parts.iter().try_for_each(|p| {
                stdout.write_all(p.as_bytes()).map_err(|e| {
                    Failure::Run(format!("cannot write the predictions to stdout: {e}"))
                })
            })
        }
    }
}

/// The report on stderr, written at once (one write, not one per piece: stderr is unbuffered,
/// and a reader on a pipe would be woken some forty times).
#[allow(clippy::too_many_arguments)]
fn report_fit(
    args: &FitArgs,
    training: &Training,
    sites: &Sites,
    model: &KrigingModel,
    report: &FitReport,
    y: &[f64],
    phases: &Phases,
    threads: usize,
) -> Result<(), Failure> {
    use std::fmt::Write as _;
    let spec = training.settings.spec();
    let mut text = String::with_capacity(1024);
    // Writing to a String cannot fail.
    let _ = writeln!(
        text,
        "kriging fit: {} sites, {} inputs, regression {}, correlation {}, theta by {}",
        training.train.rows,
        training.dim,
        spec.regression,
        spec.correlation,
        if args.theta.is_some() {
            "--theta".to_string()
        } else {
            args.optimizer.to_string()
        }
    );
    let _ = writeln!(text, "theta  = {}", join(&report.theta));
    if model.gls.sigma2 > DEGENERATE_SIGMA2 {
        let _ = writeln!(
            text,
            "warning: the fitted process variance is {} times the variance of y: the \
             correlation matrix is nearly singular (sites nearly coincide, or theta is too small \
             for their spacing) and the predictions are unreliable; try --nugget fit, or a \
             larger --lower or --theta",
            join(&[model.gls.sigma2])
        );
    }
    if report.nugget > 0.0 {
        let _ = writeln!(text, "nugget = {}", report.nugget);
    }
    let _ = writeln!(text, "beta   = {}", join(&model.gls.beta));
    let _ = writeln!(text, "sigma2 = {}", model.sigma2());
    let _ = writeln!(text, "psi    = {}", report.psi);
    let p = phases;
    let _ = writeln!(
        text,
        "likelihood evaluations: {}; read {:.2} ms, fit {:.2} ms, predict {:.2} ms, write {:.2} \
         ms ({threads} thread(s))",
        report.evaluations,
        ms((p.read - p.started) + (p.sites - p.fitted)),
        ms(p.fitted - p.read),
        ms(p.predicted - p.sites),
        ms(p.written - p.predicted)
    );
    if let (Some((name, t)), true) = (&sites.truth, sites.rows > 0) {
        let m = sites.rows;
        let rmse = (t.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum::<f64>() / m as f64).sqrt();
        let _ = writeln!(text, "rmse against column '{name}' = {rmse}");
    }
    // Like eprintln!, a closed stderr is not an error of the job.
    let _ = std::io::stderr().lock().write_all(text.as_bytes());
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
