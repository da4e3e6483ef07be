//! `krigopt run`: optimize with an evaluator, writing the output folder of docs/cli.md.

use super::args::{EvaluatorArgs, StopArgs, StrategyArgs};
use super::Failure;
use crate::progress::{ProgressMode, StderrProgress};
use clap::Args;
use krigopt::progress::{Progress, Silent};
use krigopt::run::{
    prepare, result_records, run, write_summary, RunError, RunRequest, SetupError, CONFIG_FILE,
    JOURNAL_FILE, SUMMARY_FILE,
};
use krigopt::trace::{best_trial, BEST_TRACE_CSV};
use krigopt_report::{BestTrace, RunReport};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct RunArgs {
    #[command(flatten)]
    pub evaluator: EvaluatorArgs,
    #[command(flatten)]
    pub strategy: StrategyArgs,
    #[command(flatten)]
    pub stop: StopArgs,
    /// Evaluations per trial (their mean is told; seeds from (seed, trial, replicate))
    /// [default: the evaluator's run_defaults, else 1].
    #[arg(long)]
    pub repeats: Option<usize>,
    /// Parallel evaluations [default: available cores]. Results do not depend on it.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Points proposed per adaptive step [default: the evaluations that run at once, i.e.
    /// --workers (times an exec worker's max_concurrency)].
    #[arg(long)]
    pub batch: Option<usize>,
    /// Ask a new point as soon as any trial finishes, so every worker stays busy; the trials
    /// then depend on timing (without it, the same seed and config.toml give the same trials).
    #[arg(long = "async")]
    pub async_dispatch: bool,
    /// Stop (exit 1) after this many trials in a row failed with the same message; 0 never
    /// stops [default: 5].
    #[arg(long, value_name = "N")]
    pub max_consecutive_failures: Option<usize>,
    /// At the end, evaluate the recommended trial (best_predicted where there is one, else
    /// the best observed) with K fresh seeds; summary.json records their mean, std and seeds
    /// (`[run] reevaluate_best`). May be given with --resume.
    #[arg(long, value_name = "K")]
    pub reevaluate_best: Option<usize>,
    /// Output folder [default: runs/<timestamp>].
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue the run in DIR from its checkpoint (its config.toml is used; nothing already
    /// evaluated is evaluated again). Only --workers, --quiet, --progress, --budget (to extend
    /// a finished run) and the stopping rules may be given with it: a resumed run continues
    /// exactly as its folder describes it.
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with_all = [
            "plugin", "exec", "exec_oneshot", "builtin", "config", "out", "sets", "eval_timeout",
            "isolate", "strategy", "correlation", "preset", "regression", "y_transform",
            "theta_refit_growth", "nugget", "initial", "design", "seed", "repeats", "batch",
            "warm_start", "async_dispatch", "max_consecutive_failures", "maximize",
        ]
    )]
    pub resume: Option<PathBuf>,
    /// Points evaluated beforehand: a CSV with a column per input and `y` (matched by name), or
    /// a run folder (its trials.csv).
    #[arg(long, value_name = "FILE.csv|DIR")]
    pub warm_start: Option<PathBuf>,
    /// No progress and no summary on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Do not record the best trial's trace at the end (best_trace.csv and .svg, written when
    /// the evaluator declares traces; recording it is one more evaluation).
    #[arg(long)]
    pub no_trace: bool,
    /// Progress on stderr.
    #[arg(long, value_enum, default_value = "auto")]
    pub progress: ProgressMode,
}

impl RunArgs {
    fn request(&self) -> RunRequest {
        RunRequest {
            evaluator: self.evaluator.overrides(),
            search: self.strategy.overrides(),
            repeats: self.repeats,
            workers: self.workers,
            batch: self.batch,
            out: self.out.clone(),
            warm_start: self.warm_start.clone(),
            async_dispatch: self.async_dispatch,
            max_consecutive_failures: self.max_consecutive_failures,
            reevaluate_best: self.reevaluate_best,
            stop: self.stop.overrides(),
            resume: self.resume.clone(),
        }
    }
}

pub fn run_command(args: &RunArgs) -> Result<(), Failure> {
    let mut prepared = prepare(&args.request()).map_err(|e| match e {
        SetupError::Settings(s) => Failure::Usage(s.0),
        SetupError::Io(m) => Failure::Run(m),
    })?;
    if !args.quiet {
        for note in &prepared.notes {
            eprintln!("{note}");
        }
    }
    let out = prepared.out.clone();
    let progress: Box<dyn Progress> = match args.quiet {
        true => Box::new(Silent),
        false => Box::new(StderrProgress::new(
            args.progress,
            prepared.state.optimizer.config().budget,
        )),
    };
    krigopt::interrupt::install();
    let result = run(
        &mut prepared.state,
        prepared.factory.as_ref(),
        &prepared.options,
        progress.as_ref(),
    );
    let summary = result.map_err(|e| {
        let message = format!(
            "{e}\n{} evaluations are saved in {}; continue with `krigopt run --resume {}`",
            prepared.state.optimizer.evaluations(),
            out.display(),
            out.display()
        );
        match e {
            RunError::Interrupted { signal } => Failure::Interrupted { signal, message },
            _ => Failure::Run(message),
        }
    })?;
    let io = |p: &std::path::Path, e: std::io::Error| Failure::Run(format!("{}: {e}", p.display()));
    write_summary(&summary, &out.join(SUMMARY_FILE)).map_err(|e| io(&out.join(SUMMARY_FILE), e))?;
    let records =
        result_records(&out.join(JOURNAL_FILE)).map_err(|e| Failure::Run(e.to_string()))?;
    let config = std::fs::read_to_string(out.join(CONFIG_FILE)).ok();
    let outputs = &prepared.state.outputs;
    let best_trace = match args.no_trace {
        true => None,
        false => record_best_trace(&prepared, args.quiet),
    };
    RunReport {
        problem: &prepared.settings.choice.display_name(),
        objective: outputs.first().map_or("y", String::as_str),
        optimizer: &prepared.state.optimizer,
        summary: &summary,
        records: &records,
        config: config.as_deref(),
        trace: best_trace.as_ref().map(|b| BestTrace {
            trace: &b.trace,
            trial: b.trial,
            replicate: 0,
            seed: b.seed,
        }),
    }
    .write(&out)
    .map_err(|e| io(&out, e))?;
    let text = serde_json::to_string_pretty(&summary).map_err(|e| Failure::Run(e.to_string()))?;
    println!("{text}");
    match &summary.best {
        Some(b) => {
            if !args.quiet {
                eprintln!(
                    "best y = {} at trial {} (x = {:?}); {} evaluations, {} failed; files in {}",
                    b.y,
                    b.trial,
                    b.x,
                    summary.evaluations,
                    summary.failures,
                    out.display()
                );
            }
            Ok(())
        }
        // A constrained run whose successes all violate a constraint has no answer either.
        None if summary.feasible_trials == Some(0) && summary.evaluations > summary.failures => {
            Err(Failure::Run(format!(
                "{}; files in {}",
                summary
                    .warnings
                    .iter()
                    .find(|w| w.starts_with("no feasible trial"))
                    .map_or("no feasible trial", String::as_str),
                out.display()
            )))
        }
        // Scripts must be able to tell: a run without one successful evaluation failed.
        None => Err(Failure::Run(format!(
            "no successful evaluation ({} failed); the reasons are in {}",
            summary.failures,
            out.join(JOURNAL_FILE).display()
        ))),
    }
}

/// The best trial's trace, when the evaluator records traces. A trace that cannot be recorded
/// is a warning, not a failed run: the run's results are all written already.
fn record_best_trace(
    prepared: &krigopt::run::PreparedRun,
    quiet: bool,
) -> Option<krigopt::trace::BestTrace> {
    let state = &prepared.state;
    match best_trial(prepared.factory.as_ref(), &state.optimizer, state.repeats)? {
        Ok(b) => {
            if let Some(w) = &b.warning {
                eprintln!("warning: {w}");
            } else if !quiet {
                eprintln!(
                    "recorded the best trial's trace (trial {}, {} samples) in {}",
                    b.trial,
                    b.trace.len(),
                    prepared.out.join(BEST_TRACE_CSV).display()
                );
            }
            Some(b)
        }
        Err(e) => {
            eprintln!("warning: no trace of the best trial: {e}");
            None
        }
    }
}
