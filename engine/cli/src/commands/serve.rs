//! `krigopt serve`: the ask/tell server on stdin/stdout (docs/protocol.md, docs/cli.md).
//!
//! Everything that can be wrong with the flags or files is checked before the first request
//! is read (the library's [`krigopt::serve::prepare`]), so a driver either gets a working
//! server or an exit status 2 with a message on stderr — never a server that fails on its
//! first `ask`.

use super::args::{StopArgs, StrategyArgs};
use super::Failure;
use clap::Args;
use krigopt::run::{result_records, JOURNAL_FILE};
use krigopt::serve::{prepare, Server, SessionRequest};
use krigopt::settings::evaluator::EvaluatorChoice;
use krigopt_report::RunReport;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct ServeArgs {
    /// A plugin by name or path: defines the problem and enables the `evaluate` method.
    #[arg(long, value_name = "NAME|PATH", conflicts_with = "space")]
    pub plugin: Option<String>,
    /// Run the plugin's evaluations in a `krigopt worker` process (as `run --isolate`): a
    /// plugin that crashes fails that `evaluate` instead of ending the session.
    #[arg(long, requires = "plugin")]
    pub isolate: bool,
    /// A configuration file whose [problem] table holds the inputs ([[problem.inputs]] with
    /// name, lower, upper).
    #[arg(long, value_name = "FILE")]
    pub space: Option<PathBuf>,
    /// Configuration file (TOML, or JSON if it ends in .json): [strategy], [kriging],
    /// [evaluator], and [problem] when --space is not given.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Plugin option override, `key=value` (value parsed as JSON, else a string).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    #[command(flatten)]
    pub strategy: StrategyArgs,
    #[command(flatten)]
    pub stop: StopArgs,
    /// Output folder: journal.jsonl (every told result), checkpoint.bin (the state after every
    /// ask and tell) and summary.json (at the end).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Continue from a checkpoint written by the `checkpoint` method, a `krigopt run` folder's
    /// checkpoint.bin, or a session's --out folder (its journal then goes on, and results told
    /// after its last checkpoint are recovered from it); its strategy settings are used.
    #[arg(
        long,
        value_name = "FILE|DIR",
        conflicts_with_all = [
            "strategy", "correlation", "preset", "regression", "y_transform",
            "theta_refit_growth", "initial", "budget", "design", "seed", "maximize",
        ]
    )]
    pub resume: Option<PathBuf>,
    /// No summary on stderr at the end.
    #[arg(long)]
    pub quiet: bool,
}

impl ServeArgs {
    fn request(&self) -> SessionRequest {
        SessionRequest {
            plugin: self.plugin.clone(),
            isolate: self.isolate,
            space: self.space.clone(),
            config: self.config.clone(),
            sets: self.sets.clone(),
            search: self.strategy.overrides(),
            stop: self.stop.overrides(),
            out: self.out.clone(),
            resume: self.resume.clone(),
        }
    }
}

pub fn run(args: &ServeArgs) -> Result<(), Failure> {
    let session = prepare(&args.request())?;
    if !args.quiet {
        for note in &session.notes {
            eprintln!("{note}");
        }
    }
    let (optimizer, options) = (session.optimizer, session.options);
    let mut server = Server::new(optimizer, options).map_err(|e| Failure::Usage(e.to_string()))?;
    let served = server.serve(std::io::stdin().lock(), std::io::stdout().lock());
    let written = server.finish();
    if !args.quiet {
        eprintln!("{}", server.summary_line());
    }
    let dir = match written {
        Err(e) => return Err(Failure::Run(format!("summary.json not written: {e}"))),
        Ok(path) => path.and_then(|p| p.parent().map(std::path::Path::to_path_buf)),
    };
    if let Some(dir) = dir {
        // The same report as a run's, from the session's journal.
        let records = result_records(&dir.join(JOURNAL_FILE)).unwrap_or_default();
        let problem = match (&args.plugin, &args.space) {
            (Some(p), _) => EvaluatorChoice::Plugin(p.clone()).display_name(),
            (None, Some(f)) => f.display().to_string(),
            (None, None) => "serve session".into(),
        };
        let summary = server.summary();
        RunReport {
            problem: &problem,
            objective: "y",
            optimizer: server.optimizer(),
            summary: &summary,
            records: &records,
            config: None,
            trace: None,
        }
        .write(&dir)
        .map_err(|e| {
            Failure::Run(format!(
                "{}: the report was not written: {e}",
                dir.display()
            ))
        })?;
    }
    match served {
        Ok(()) => Ok(()),
        // The driver closed its end of stdout: it is done listening, which ends the session
        // like EOF does.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Failure::Run(format!("stdin/stdout: {e}"))),
    }
}
