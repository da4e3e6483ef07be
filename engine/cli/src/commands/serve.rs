//! `krigopt serve`: the ask/tell server on stdin/stdout (docs/protocol.md, docs/cli.md).
//!
//! Everything that can be wrong with the flags or files is checked before the first request
//! is read, so a driver either gets a working server or an exit status 2 with a message on
//! stderr — never a server that fails on its first `ask`.

use super::config::{apply_sets, FileConfig, ProblemTable};
use super::evaluator::{build_factory, space_of, EvaluatorChoice, Hosting};
use super::options::StrategyArgs;
use super::Failure;
use crate::checkpoint;
use crate::optimizer::Optimizer;
use crate::run::RunState;
use crate::serve::{Server, ServerOptions};
use crate::space::{Dimension, Space};
use clap::Args;
use krigopt_evaluators::{EvaluatorFactory, RunDefaults};
use std::path::{Path, PathBuf};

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
            "theta_refit_growth", "initial", "budget", "design", "seed",
        ]
    )]
    pub resume: Option<PathBuf>,
    /// No summary on stderr at the end.
    #[arg(long)]
    pub quiet: bool,
}

fn space_from_table(path: &Path, problem: Option<&ProblemTable>) -> Result<Space, Failure> {
    let inputs = problem.map(|p| p.inputs.as_slice()).unwrap_or_default();
    if inputs.is_empty() {
        return Err(Failure::Usage(format!(
            "{}: no [[problem.inputs]] entries (each with name, lower, upper)",
            path.display()
        )));
    }
    Space::new(
        inputs
            .iter()
            .map(|i| Dimension {
                name: i.name.clone(),
                lower: i.lower,
                upper: i.upper,
            })
            .collect(),
    )
    .map_err(|e| Failure::Usage(format!("{}: [problem]: {e}", path.display())))
}

/// A checkpoint of the `checkpoint` method (an optimizer) or of `krigopt run` (a run state).
/// A resumed session may write into `out` only if the folder is new, is the folder it
/// resumes, or holds a checkpoint of this same session (same settings, and the trials of the
/// shorter one a prefix of the other's): another session's journal and checkpoint there would
/// be mixed with, and replaced by, this one's.
fn check_out_is_this_sessions(
    out: &Path,
    resumed_from: Option<&Path>,
    opt: &Optimizer,
) -> Result<(), Failure> {
    let same_folder = |a: &Path, b: &Path| match (a.canonicalize(), b.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => a == b,
    };
    if resumed_from.is_some_and(|r| same_folder(r, out)) {
        return Ok(());
    }
    let ckpt = out.join(crate::run::CHECKPOINT_FILE);
    let journal = out.join(crate::run::JOURNAL_FILE);
    let other = || {
        Failure::Usage(format!(
            "--out {}: the folder holds another session (its {} is not this one's); choose a \
             new --out, or --resume that folder",
            out.display(),
            if ckpt.exists() {
                crate::run::CHECKPOINT_FILE
            } else {
                crate::run::JOURNAL_FILE
            }
        ))
    };
    if ckpt.exists() {
        let theirs = load_checkpoint(&ckpt)?;
        let shared = theirs.trials().len().min(opt.trials().len());
        let same = theirs.config() == opt.config()
            && theirs.trials()[..shared]
                .iter()
                .zip(&opt.trials()[..shared])
                .all(|(a, b)| a.x == b.x && a.seed == b.seed);
        return if same { Ok(()) } else { Err(other()) };
    }
    if std::fs::metadata(&journal).is_ok_and(|m| m.len() > 0) && resumed_from.is_some() {
        // A folder resumed from is the session; a journal elsewhere without its checkpoint
        // cannot be told apart from another session's.
        return Err(other());
    }
    Ok(())
}

fn load_checkpoint(path: &Path) -> Result<Optimizer, Failure> {
    match checkpoint::load::<Optimizer>(path) {
        Ok(o) => Ok(o),
        Err(first) => match checkpoint::load::<RunState>(path) {
            Ok(state) => Ok(state.optimizer),
            Err(_) => Err(Failure::Usage(format!("--resume: {first}"))),
        },
    }
}

pub fn run(args: &ServeArgs) -> Result<(), Failure> {
    let file = match &args.config {
        Some(p) => FileConfig::read(p)?,
        None => FileConfig::default(),
    };
    let plugin = args.plugin.clone().or_else(|| file.run.plugin.clone());
    let mut factory: Option<Box<dyn EvaluatorFactory>> = None;
    let mut defaults = RunDefaults::default();
    let space = if let Some(spec) = &plugin {
        let mut options = file.evaluator.clone();
        apply_sets(&mut options, &args.sets)?;
        let f = build_factory(
            &EvaluatorChoice::Plugin(spec.clone()),
            &options,
            None,
            Hosting {
                workers: 1,
                isolate: args.isolate,
                ..Hosting::default()
            },
        )?;
        defaults = f.problem().run_defaults.clone();
        let space = space_of(f.problem())?;
        factory = Some(f);
        Some(space)
    } else {
        if !args.sets.is_empty() {
            return Err(Failure::Usage(
                "--set configures a plugin; give --plugin NAME|PATH too".into(),
            ));
        }
        match (&args.space, &args.config) {
            (Some(p), _) => Some(space_from_table(p, FileConfig::read(p)?.problem.as_ref())?),
            (None, Some(c)) if file.problem.is_some() => {
                Some(space_from_table(c, file.problem.as_ref())?)
            }
            _ => None,
        }
    };
    let resumed = args.resume.is_some();
    // `--resume DIR` is a session's output folder: its checkpoint, and its journal goes on.
    let resume_dir = args.resume.as_ref().filter(|p| p.is_dir());
    let out_dir = args.out.clone().or_else(|| resume_dir.cloned());
    if let Some(dir) = out_dir
        .as_ref()
        .filter(|d| d.join(crate::run::CONFIG_FILE).exists())
    {
        // serve keeps its own checkpoint there, which `run --resume` could not read.
        return Err(Failure::Usage(format!(
            "{}: a `krigopt run` folder (it has {}); continue it with `krigopt run --resume {}`, \
             or give serve another --out (a run's checkpoint.bin can be served with --resume \
             FILE)",
            dir.display(),
            crate::run::CONFIG_FILE,
            dir.display()
        )));
    }
    let optimizer = match (&args.resume, space) {
        (Some(given), space) => {
            let ckpt = match resume_dir {
                Some(dir) => dir.join(crate::run::CHECKPOINT_FILE),
                None => given.clone(),
            };
            let ckpt = &ckpt;
            let mut opt = load_checkpoint(ckpt)?;
            if let Some(out) = &out_dir {
                check_out_is_this_sessions(out, resume_dir.map(PathBuf::as_path), &opt)?;
                std::fs::create_dir_all(out)
                    .map_err(|e| Failure::Usage(format!("--out {}: {e}", out.display())))?;
            }
            // The session's own journal: the resumed folder's, else the --out folder's
            // (checked above to be this session's).
            if let Some(dir) = resume_dir.or(out_dir.as_ref()) {
                // Results told after the last checkpoint (a crash in between) are in the
                // journal: tell them again rather than hand their trials out twice.
                let journal = dir.join(crate::run::JOURNAL_FILE);
                let recovery = crate::run::recover_from_journal(&mut opt, &journal)
                    .map_err(|e| Failure::Usage(e.to_string()))?;
                if recovery.recovered > 0 && !args.quiet {
                    eprintln!(
                        "resuming: {} result(s) recovered from {}",
                        recovery.recovered,
                        journal.display()
                    );
                }
            }
            if let Some(space) = space {
                if opt.space() != &space {
                    return Err(Failure::Usage(format!(
                        "--resume {}: the checkpoint's inputs differ from the problem's ({} vs \
                         {} inputs, or other names or bounds)",
                        ckpt.display(),
                        opt.space().dim(),
                        space.dim()
                    )));
                }
            }
            opt
        }
        (None, Some(space)) => {
            let section = args.strategy.resolve(&file, space.dim(), &defaults)?;
            let config = section.optimizer_config()?;
            Optimizer::new(space, config).map_err(|e| Failure::Usage(e.to_string()))?
        }
        (None, None) => {
            return Err(Failure::Usage(
                "krigopt serve needs a problem: --plugin NAME|PATH, --space FILE (a [problem] \
                 table with [[problem.inputs]]), or --resume CHECKPOINT"
                    .into(),
            ))
        }
    };
    let options = ServerOptions {
        evaluator: factory,
        out_dir,
        resumed,
    };
    let mut server = Server::new(optimizer, options).map_err(|e| Failure::Usage(e.to_string()))?;
    let served = server.serve(std::io::stdin().lock(), std::io::stdout().lock());
    let written = server.finish();
    if !args.quiet {
        eprintln!("{}", server.summary_line());
    }
    if let Err(e) = written {
        return Err(Failure::Run(format!("summary.json not written: {e}")));
    }
    match served {
        Ok(()) => Ok(()),
        // The driver closed its end of stdout: it is done listening, which ends the session
        // like EOF does.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        Err(e) => Err(Failure::Run(format!("stdin/stdout: {e}"))),
    }
}
