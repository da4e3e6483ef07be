//! Setting a serve session up (docs/cli.md, "serve"): the problem (a plugin's, or a
//! `[problem]` table), a new optimizer or one resumed from a checkpoint or a session folder, and
//! an output folder that belongs to this session. Everything that can be wrong with the flags or
//! files is found here, before the first request is read, so a driver either gets a working
//! server or an exit status 2 with a message.

use super::server::ServerOptions;
use crate::checkpoint;
use crate::optimizer::Optimizer;
use crate::run::RunState;
use crate::settings::evaluator::{
    apply_sets, build_factory, problem_at, space_of, EvaluatorChoice, Hosting,
};
use crate::settings::file::{FileConfig, ProblemTable};
use crate::settings::outputs::{roles_of, roles_of_table};
use crate::settings::search::SearchOverrides;
use crate::settings::stop::StopOverrides;
use crate::settings::SettingsError;
use crate::space::Space;
use krigopt_evaluators::{EvaluatorFactory, RunDefaults};
use std::path::{Path, PathBuf};

/// What the user asked for (flags of `krigopt serve`).
#[derive(Clone, Debug, Default)]
pub struct SessionRequest {
    /// A plugin by name or path: defines the problem and enables `evaluate`.
    pub plugin: Option<String>,
    pub isolate: bool,
    /// A configuration file whose `[problem]` table holds the inputs.
    pub space: Option<PathBuf>,
    pub config: Option<PathBuf>,
    /// `--set key=value` overrides of the plugin's options.
    pub sets: Vec<String>,
    pub search: SearchOverrides,
    /// Stopping rules (`ask` answers `done` with the reason once one holds); they replace a
    /// resumed checkpoint's.
    pub stop: StopOverrides,
    pub out: Option<PathBuf>,
    /// A checkpoint file or a session folder.
    pub resume: Option<PathBuf>,
}

/// A session ready to serve.
pub struct PreparedSession {
    pub optimizer: Optimizer,
    pub options: ServerOptions,
    /// What happened while setting up (results recovered from the journal).
    pub notes: Vec<String>,
}

fn space_from_table(path: &Path, problem: Option<&ProblemTable>) -> Result<Space, SettingsError> {
    let inputs = problem.map(|p| p.inputs.as_slice()).unwrap_or_default();
    crate::settings::problem::space(
        &[],
        inputs,
        &format!("{}: [[problem.inputs]]", path.display()),
    )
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
) -> Result<(), SettingsError> {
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
        SettingsError(format!(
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

fn load_checkpoint(path: &Path) -> Result<Optimizer, SettingsError> {
    match checkpoint::load::<Optimizer>(path) {
        Ok(o) => Ok(o),
        Err(first) => match checkpoint::load::<RunState>(path) {
            Ok(state) => Ok(state.optimizer),
            Err(_) => Err(SettingsError(format!("--resume: {first}"))),
        },
    }
}

pub fn prepare(args: &SessionRequest) -> Result<PreparedSession, SettingsError> {
    let mut notes = Vec::new();
    let file = match &args.config {
        Some(p) => FileConfig::read(p)?,
        None => FileConfig::default(),
    };
    let plugin = args.plugin.clone().or_else(|| file.run.plugin.clone());
    let mut factory: Option<Box<dyn EvaluatorFactory>> = None;
    let mut defaults = RunDefaults::default();
    // The output roles: the plugin's outputs refined by the [problem] table, or the table's
    // own outputs, objectives and constraints.
    let mut roles = None;
    // The hypervolume's reference point (several objectives): the [problem] table's.
    let mut reference = file.problem.as_ref().and_then(|p| p.reference.clone());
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
        let source = args.config.as_deref();
        let space = space_of(f.problem(), file.problem.as_ref(), source)?;
        roles = Some(roles_of(
            f.problem(),
            file.problem.as_ref(),
            &problem_at(source),
        )?);
        factory = Some(f);
        Some(space)
    } else {
        if !args.sets.is_empty() {
            return Err(SettingsError(
                "--set configures a plugin; give --plugin NAME|PATH too".into(),
            ));
        }
        let at = |p: &Path| format!("{}: [problem]", p.display());
        match (&args.space, &args.config) {
            (Some(p), _) => {
                let table = FileConfig::read(p)?.problem;
                roles = Some(roles_of_table(table.as_ref(), &at(p))?);
                reference = table.as_ref().and_then(|t| t.reference.clone());
                Some(space_from_table(p, table.as_ref())?)
            }
            (None, Some(c)) if file.problem.is_some() => {
                roles = Some(roles_of_table(file.problem.as_ref(), &at(c))?);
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
        return Err(SettingsError(format!(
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
                    .map_err(|e| SettingsError(format!("--out {}: {e}", out.display())))?;
            }
            // The session's own journal: the resumed folder's, else the --out folder's
            // (checked above to be this session's).
            if let Some(dir) = resume_dir.or(out_dir.as_ref()) {
                // Results told after the last checkpoint (a crash in between) are in the
                // journal: tell them again rather than hand their trials out twice.
                let journal = dir.join(crate::run::JOURNAL_FILE);
                let recovery = crate::run::recover_from_journal(&mut opt, &journal)
                    .map_err(|e| SettingsError(e.to_string()))?;
                if recovery.recovered > 0 {
                    notes.push(format!(
                        "resuming: {} result(s) recovered from {}",
                        recovery.recovered,
                        journal.display()
                    ));
                }
            }
            if let Some(roles) = &roles {
                if &opt.config().roles != roles {
                    return Err(SettingsError(format!(
                        "--resume {}: the checkpoint's outputs, objective or constraints differ \
                         from the problem's",
                        ckpt.display()
                    )));
                }
            }
            if let Some(space) = space {
                if opt.space() != &space {
                    return Err(SettingsError(format!(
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
            let mut config = args
                .search
                .clone()
                .or(SearchOverrides::from_file(&file))
                .for_roles(roles.as_ref().unwrap_or(&Default::default()))
                .resolve(space.dim(), &defaults)?
                .optimizer_config()?;
            config.roles = roles.unwrap_or_default();
            config.reference = reference;
            Optimizer::new(space, config).map_err(|e| SettingsError(e.to_string()))?
        }
        (None, None) => {
            return Err(SettingsError(
                "krigopt serve needs a problem: --plugin NAME|PATH, --space FILE (a [problem] \
                 table with [[problem.inputs]]), or --resume CHECKPOINT"
                    .into(),
            ))
        }
    };
    let mut optimizer = optimizer;
    let rules = args
        .stop
        .clone()
        .or(StopOverrides::from_run_table(&file.run));
    if !rules.is_empty() {
        optimizer.set_stop_rules(rules.resolve()?);
    }
    let options = ServerOptions {
        evaluator: factory,
        out_dir,
        resumed,
    };
    Ok(PreparedSession {
        optimizer,
        options,
        notes,
    })
}
