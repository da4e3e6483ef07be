//! `krigopt run`: optimize with an evaluator, writing the output folder of docs/cli.md.

use super::config::FileConfig;
use super::evaluator::{build_factory, space_of, EvaluatorArgs, EvaluatorChoice, Hosting};
use super::options::{StrategyArgs, StrategySection};
use super::Failure;
use crate::checkpoint;
use crate::optimizer::{Optimizer, Outcome};
use crate::report::{write_convergence, write_summary};
use crate::run::{
    journal_warm_start, recover_from_journal, run, Progress, RunError, RunOptions, RunState,
    CHECKPOINT_FILE, CONFIG_FILE, CONVERGENCE_FILE, JOURNAL_FILE, SUMMARY_FILE,
};
use crate::table::Table;
use clap::{Args, ValueEnum};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum ProgressArg {
    /// A bar when stderr is a terminal, nothing otherwise.
    Auto,
    /// A bar on a terminal; otherwise (a log file) a plain line every 5 s and at the end.
    Always,
    Never,
}

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub evaluator: EvaluatorArgs,
    #[command(flatten)]
    pub strategy: StrategyArgs,
    /// Evaluations per trial (their mean is told; seeds from (seed, trial, replicate))
    /// [default: the evaluator's run_defaults, else 1].
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Parallel evaluations [default: available cores]. Results do not depend on it.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Points proposed per adaptive step [default: 1].
    #[arg(long)]
    pub batch: Option<usize>,
    /// Output folder [default: runs/<timestamp>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint (its config.toml is used; nothing already
    /// evaluated is evaluated again). Only --workers, --quiet and --progress may be given with
    /// it: a resumed run continues exactly as its folder describes it.
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with_all = [
            "plugin", "exec", "exec_oneshot", "builtin", "config", "out", "sets", "eval_timeout",
            "isolate", "strategy", "correlation", "preset", "regression", "y_transform",
            "theta_refit_growth", "initial", "budget", "design", "seed", "repeats", "batch",
            "warm_start",
        ]
    )]
    pub resume: Option<PathBuf>,
    /// Points evaluated beforehand: CSV with the input columns, then the objective.
    #[arg(long, value_name = "FILE.csv")]
    pub warm_start: Option<PathBuf>,
    /// No progress and no summary on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Progress on stderr.
    #[arg(long, value_enum, default_value = "auto")]
    pub progress: ProgressArg,
}

/// Everything `config.toml` records (enough to rerun or resume).
struct Effective {
    choice: EvaluatorChoice,
    strategy: StrategySection,
    repeats: usize,
    batch: usize,
    eval_timeout: Option<f64>,
    isolate: bool,
    warm_start: Option<PathBuf>,
    file: FileConfig,
    options: serde_json::Map<String, Value>,
}

fn config_toml(e: &Effective, workers: usize, out: &Path) -> Result<String, Failure> {
    let (key, value) = match &e.choice {
        EvaluatorChoice::Plugin(p) => ("plugin", p),
        EvaluatorChoice::Exec(c) => ("exec", c),
        EvaluatorChoice::ExecOneshot(c) => ("exec_oneshot", c),
        EvaluatorChoice::Builtin(b) => ("builtin", b),
    };
    let s = &e.strategy;
    let mut run = json!({
        key: value,
        "repeats": e.repeats,
        "workers": workers,
        "batch": e.batch,
        "out": out.display().to_string(),
    });
    if let Some(t) = e.eval_timeout {
        run["eval_timeout"] = json!(t);
    }
    if e.isolate {
        run["isolate"] = json!(true);
    }
    if let Some(w) = &e.warm_start {
        run["warm_start"] = json!(w.display().to_string());
    }
    let mut doc = json!({
        "run": run,
        "strategy": {
            "name": s.strategy, "preset": s.preset, "initial": s.initial, "budget": s.budget,
            "design": s.design, "seed": s.seed,
        },
        "kriging": {
            "correlation": s.correlation, "regression": s.regression, "y_transform": s.y_transform,
            "theta_refit_growth": s.theta_refit_growth,
            "alternative_correlations": s.alternative_correlations,
        },
        "evaluator": Value::Object(e.options.clone()),
    });
    if let Some(p) = &e.file.problem {
        doc["problem"] = serde_json::to_value(p).map_err(|x| Failure::Run(x.to_string()))?;
    }
    let table: toml::Table =
        serde_json::from_value(doc).map_err(|x| Failure::Run(x.to_string()))?;
    let body = toml::to_string(&table).map_err(|x| Failure::Run(x.to_string()))?;
    Ok(format!(
        "# The effective configuration of this run (krigopt {}).\n# Resume: krigopt run --resume {}\n# Rerun elsewhere: krigopt run --config {} --out NEW_DIR\n\n{body}",
        env!("CARGO_PKG_VERSION"),
        out.display(),
        out.join(CONFIG_FILE).display()
    ))
}

fn default_out_dir() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    // UTC timestamp without a date library: days since the epoch → civil date (Hinnant).
    let days = (secs / 86_400) as i64;
    let tod = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    PathBuf::from("runs").join(format!(
        "{y:04}{m:02}{d:02}-{:02}{:02}{:02}",
        tod / 3600,
        (tod / 60) % 60,
        tod % 60
    ))
}

fn io_err(path: &Path, e: std::io::Error) -> Failure {
    Failure::Run(format!("{}: {e}", path.display()))
}

pub fn run_command(args: &RunArgs) -> Result<(), Failure> {
    let mut created = None;
    let result = run_command_in(args, &mut created);
    if let (Err(_), Some(dir)) = (&result, created) {
        // A run refused before it started (bad design, warm start, evaluator) leaves no
        // empty folder behind; anything written into it is kept.
        let _ = std::fs::remove_dir(dir.join("workers"));
        let _ = std::fs::remove_dir(&dir);
    }
    result
}

/// [`run_command`]; `created` is set to the output folder if this run created it.
fn run_command_in(args: &RunArgs, created: &mut Option<PathBuf>) -> Result<(), Failure> {
    let resuming = args.resume.is_some();
    let (file, out) = match &args.resume {
        Some(dir) => {
            let cfg = dir.join(CONFIG_FILE);
            if !cfg.exists() {
                return Err(Failure::Usage(format!(
                    "--resume {}: no {CONFIG_FILE} there (is it a krigopt run folder?)",
                    dir.display()
                )));
            }
            (FileConfig::read(&cfg)?, dir.clone())
        }
        None => {
            let file = args.evaluator.file()?;
            let out = args
                .out
                .clone()
                .or_else(|| file.run.out.clone().map(PathBuf::from))
                .unwrap_or_else(default_out_dir);
            if out.join(CHECKPOINT_FILE).exists() || out.join(JOURNAL_FILE).exists() {
                return Err(Failure::Usage(format!(
                    "--out {}: the folder already holds a run; resume it with `krigopt run \
                     --resume {}` or choose another --out",
                    out.display(),
                    out.display()
                )));
            }
            (file, out)
        }
    };
    // On resume only the saved configuration counts: flags of the original run are in it.
    let evaluator_args = if resuming {
        EvaluatorArgs::default()
    } else {
        args.evaluator.clone()
    };
    let strategy_args = if resuming {
        StrategyArgs::default()
    } else {
        args.strategy.clone()
    };
    let choice = evaluator_args.choice(&file)?;
    let options = evaluator_args.options(&file)?;
    let timeout = evaluator_args.timeout(&file)?;
    let workers = args
        .workers
        .or(file.run.workers.filter(|_| !resuming))
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    if !out.exists() {
        *created = Some(out.clone());
    }
    std::fs::create_dir_all(&out).map_err(|e| io_err(&out, e))?;
    let log_dir = out.join("workers");
    let isolate = evaluator_args.isolate(&file);
    // Absolute, so that config.toml reruns from anywhere; a resumed run has its warm start in
    // the checkpoint already.
    let warm_start_file: Option<PathBuf> = match resuming {
        true => None,
        false => args
            .warm_start
            .clone()
            .or_else(|| file.run.warm_start.clone().map(PathBuf::from))
            .map(|p| std::path::absolute(&p).unwrap_or(p)),
    };
    let factory = build_factory(
        &choice,
        &options,
        file.problem.as_ref(),
        Hosting {
            workers,
            timeout,
            log_dir: Some(&log_dir),
            isolate,
        },
    )?;
    let problem = factory.problem().clone();
    let space = space_of(&problem)?;
    let strategy = strategy_args.resolve(&file, space.dim(), &problem.run_defaults)?;
    let effective = Effective {
        choice,
        repeats: args
            .repeats
            .filter(|_| !resuming)
            .or(file.run.repeats)
            .or(problem.run_defaults.repeats)
            .unwrap_or(1)
            .max(1),
        batch: args
            .batch
            .filter(|_| !resuming)
            .or(file.run.batch)
            .unwrap_or(1)
            .max(1),
        eval_timeout: timeout.map(|t| t.as_secs_f64()),
        isolate,
        warm_start: warm_start_file.clone(),
        strategy,
        file,
        options,
    };

    let ckpt_path = out.join(CHECKPOINT_FILE);
    let mut state = if resuming {
        let mut state: RunState =
            checkpoint::load(&ckpt_path).map_err(|e| Failure::Usage(e.to_string()))?;
        if state.optimizer.space() != &space {
            return Err(Failure::Usage(format!(
                "{}: the checkpoint's inputs differ from the evaluator's ({} vs {} inputs, or \
                 other names/bounds); was the evaluator or its configuration changed?",
                ckpt_path.display(),
                state.optimizer.space().dim(),
                space.dim()
            )));
        }
        // config.toml and the checkpoint must describe the same run: a checkpoint copied from
        // another run, or a config.toml edited since, would otherwise be resumed silently
        // (the checkpoint wins) and its results written over this run's summary.
        let saved = effective.strategy.optimizer_config()?;
        let found = state.optimizer.config();
        if &saved != found {
            let mut differ = Vec::new();
            let mut field = |name: &str, a: String, b: String| {
                if a != b {
                    differ.push(format!(
                        "{name} {b} in the checkpoint, {a} in {CONFIG_FILE}"
                    ));
                }
            };
            let budget = |b: Option<usize>| b.map_or("unbounded".into(), |b| b.to_string());
            field("budget", budget(saved.budget), budget(found.budget));
            field("seed", saved.seed.to_string(), found.seed.to_string());
            field(
                "initial",
                saved.initial.to_string(),
                found.initial.to_string(),
            );
            field(
                "strategy",
                saved.strategy.name().into(),
                found.strategy.name().into(),
            );
            if differ.is_empty() {
                differ.push("strategy or design settings differ".into());
            }
            return Err(Failure::Usage(format!(
                "{}: the checkpoint is not this run's ({}); it was copied from another run or \
                 {CONFIG_FILE} was edited. Nothing was changed.",
                ckpt_path.display(),
                differ.join("; ")
            )));
        }
        let journal_path = out.join(JOURNAL_FILE);
        let recovery = recover_from_journal(&mut state.optimizer, &journal_path)
            .map_err(|e| Failure::Usage(e.to_string()))?;
        if !args.quiet {
            eprintln!(
                "resuming {}: {} evaluations done, {} recovered from the journal, {} pending to \
                 evaluate again",
                out.display(),
                state.optimizer.evaluations(),
                recovery.recovered,
                state.optimizer.pending().len()
            );
            if !recovery.skipped_lines.is_empty() {
                eprintln!(
                    "{}: line(s) {} skipped: not JSON (a write torn by a crash, or an edit)",
                    journal_path.display(),
                    recovery
                        .skipped_lines
                        .iter()
                        .map(usize::to_string)
                        .collect::<Vec<_>>()
                        .join(", ")
                );
            }
            if recovery.restored > 0 {
                eprintln!(
                    "{}: {} result(s) the journal lacked were written back from the checkpoint",
                    journal_path.display(),
                    recovery.restored
                );
            }
        }
        state
    } else {
        let config = effective.strategy.optimizer_config()?;
        let mut optimizer =
            Optimizer::new(space, config).map_err(|e| Failure::Usage(e.to_string()))?;
        // The warm start first: a bad file leaves no run folder behind.
        if let Some(ws) = &warm_start_file {
            warm_start(&mut optimizer, ws, args.quiet)?;
        }
        std::fs::write(
            out.join(CONFIG_FILE),
            config_toml(&effective, workers, &out)?,
        )
        .map_err(|e| io_err(&out.join(CONFIG_FILE), e))?;
        let state = RunState {
            optimizer,
            repeats: effective.repeats,
            batch: effective.batch,
            outputs: problem.outputs.clone(),
            elapsed_before: 0.0,
        };
        if warm_start_file.is_some() {
            journal_warm_start(&state, &out.join(JOURNAL_FILE))
                .map_err(|e| Failure::Run(e.to_string()))?;
        }
        checkpoint::save(&state, &ckpt_path).map_err(|e| Failure::Run(e.to_string()))?;
        state
    };

    let progress = if args.quiet {
        Progress::Never
    } else {
        match args.progress {
            ProgressArg::Auto => Progress::Auto,
            ProgressArg::Always => Progress::Always,
            ProgressArg::Never => Progress::Never,
        }
    };
    // Evaluations in flight: one per worker, except that an exec pool says how many it takes
    // (workers × their max_concurrency; docs/protocol.md "exec"), which --workers alone would cap.
    let exec_pool = isolate || matches!(effective.choice, EvaluatorChoice::Exec(_));
    let in_flight = match exec_pool {
        true => factory.max_parallel().clamp(1, 1 << 16),
        false => workers,
    };
    let opts = RunOptions {
        workers: in_flight,
        out_dir: out.clone(),
        progress,
    };
    crate::interrupt::install();
    let result = run(&mut state, factory.as_ref(), &opts);
    let summary = result.map_err(|e| {
        let message = format!(
            "{e}\n{} evaluations are saved in {}; continue with `krigopt run --resume {}`",
            state.optimizer.evaluations(),
            out.display(),
            out.display()
        );
        match e {
            RunError::Interrupted { signal } => Failure::Interrupted { signal, message },
            _ => Failure::Run(message),
        }
    })?;
    write_summary(&summary, &out.join(SUMMARY_FILE))
        .map_err(|e| io_err(&out.join(SUMMARY_FILE), e))?;
    write_convergence(&state.optimizer, &out.join(CONVERGENCE_FILE)).map_err(Failure::Run)?;
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Failure::Run(e.to_string()))?;
    println!("{text}");
    if !args.quiet {
        match &summary.best {
            Some(b) => eprintln!(
                "best y = {} at trial {} (x = {:?}); {} evaluations, {} failed; files in {}",
                b.y,
                b.trial,
                b.x,
                summary.evaluations,
                summary.failures,
                out.display()
            ),
            None => eprintln!(
                "no successful evaluation ({} failed); files in {}",
                summary.failures,
                out.display()
            ),
        }
    }
    Ok(())
}

/// Tells the points of a CSV (input columns named like the problem's, then the objective).
/// Tells the rows of a CSV (inputs, then the objective) as trials that were not asked. A
/// non-finite objective is told as a failed trial (a point known to break the simulator), and
/// said so on stderr.
fn warm_start(opt: &mut Optimizer, path: &Path, quiet: bool) -> Result<(), Failure> {
    let t = Table::read(path, true).map_err(|e| Failure::Usage(e.to_string()))?;
    let d = opt.space().dim();
    if let Some(budget) = opt.config().budget {
        if t.rows >= budget {
            return Err(Failure::Usage(format!(
                "{}: {} rows, but the budget is {budget} evaluations: the warm start would spend \
                 all of it (raise --budget above the number of rows)",
                path.display(),
                t.rows
            )));
        }
    }
    if t.cols() != d + 1 {
        return Err(Failure::Usage(format!(
            "{}: {} columns, expected the {d} inputs ({}) and the objective",
            path.display(),
            t.cols(),
            opt.space()
                .dims()
                .iter()
                .map(|x| x.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    for (j, dim) in opt.space().dims().iter().enumerate() {
        if t.header[j] != dim.name {
            return Err(Failure::Usage(format!(
                "{}: column {} is '{}', expected input '{}'",
                path.display(),
                j + 1,
                t.header[j],
                dim.name
            )));
        }
    }
    for i in 0..t.rows {
        let row = t.row(i);
        let y = row[d];
        let outcome = if y.is_finite() {
            Outcome::Value(y)
        } else {
            if !quiet {
                eprintln!(
                    "{}:{}: the objective is {y}; the point is told as a failed trial",
                    path.display(),
                    t.lines[i]
                );
            }
            Outcome::Failed("non-finite objective (warm start)".into())
        };
        opt.tell_new(&row[..d], outcome)
            .map_err(|e| Failure::Usage(format!("{}:{}: {e}", path.display(), t.lines[i])))?;
    }
    Ok(())
}
