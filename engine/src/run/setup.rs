//! Setting a run up: a new one (its folder, `config.toml`, the optimizer, the warm start, the
//! first checkpoint) or a resumed one (its folder's `config.toml` and checkpoint, checked to
//! describe the same run, and the journal recovered). Nothing is printed: what the user should
//! read comes back as [`PreparedRun::notes`].

use super::driver::{result_records, RunOptions};
use super::files::{CHECKPOINT_FILE, CONFIG_FILE, JOURNAL_FILE};
use super::recovery::{journal_warm_start, recover_from_journal};
use super::settings::{default_out_dir, RunSettings, DEFAULT_MAX_CONSECUTIVE_FAILURES};
use super::state::{Dispatch, RunState};
use super::trials_csv::{TrialsCsv, TRIALS_FILE};
use super::warm_start::warm_start;
use crate::checkpoint;
use crate::optimizer::{Optimizer, OptimizerConfig};
use crate::settings::evaluator::{
    build_factory, problem_at, space_of, EvaluatorChoice, EvaluatorOverrides, Hosting,
};
use crate::settings::file::FileConfig;
use crate::settings::outputs::roles_of;
use crate::settings::search::SearchOverrides;
use crate::settings::stop::StopOverrides;
use crate::settings::SettingsError;
use krigopt_evaluators::roles::OutputRoles;
use krigopt_evaluators::EvaluatorFactory;
use std::path::{Path, PathBuf};

/// What the user asked for (flags; the configuration file and the evaluator fill the rest).
#[derive(Clone, Debug, Default)]
pub struct RunRequest {
    pub evaluator: EvaluatorOverrides,
    pub search: SearchOverrides,
    pub repeats: Option<usize>,
    pub workers: Option<usize>,
    pub batch: Option<usize>,
    pub out: Option<PathBuf>,
    pub warm_start: Option<PathBuf>,
    /// `--async`: dispatch as results arrive.
    pub async_dispatch: bool,
    pub max_consecutive_failures: Option<usize>,
    /// `--reevaluate-best K`: at the end, evaluate the recommended trial with K fresh seeds.
    /// Allowed with `resume` (it changes no proposal).
    pub reevaluate_best: Option<usize>,
    /// Stopping rules; on resume they replace the folder's (they never change the proposals).
    pub stop: StopOverrides,
    /// Continue the run in this folder: only `workers`, and `search.budget` to extend the run,
    /// may be given beside it (a resumed run continues exactly as its folder describes it; the
    /// command line refuses the rest).
    pub resume: Option<PathBuf>,
}

/// Why a run could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// Bad flags, files or configuration (exit status 2).
    #[error(transparent)]
    Settings(#[from] SettingsError),
    /// Something failed while writing the folder (exit status 1).
    #[error("{0}")]
    Io(String),
}

/// A run ready for [`super::run`].
pub struct PreparedRun {
    pub state: RunState,
    pub factory: Box<dyn EvaluatorFactory>,
    pub settings: RunSettings,
    pub out: PathBuf,
    pub options: RunOptions,
    /// What happened while setting up (resume recovery, warm-start rows told as failures).
    pub notes: Vec<String>,
}

fn usage(m: String) -> SetupError {
    SetupError::Settings(SettingsError(m))
}

/// Sets a run up. A run refused before it starts leaves no empty folder behind (anything
/// written into the folder is kept).
pub fn prepare(request: &RunRequest) -> Result<PreparedRun, SetupError> {
    let mut created = None;
    let result = prepare_in(request, &mut created);
    if let (Err(_), Some(dir)) = (&result, created) {
        let _ = std::fs::remove_dir(dir.join("workers"));
        let _ = std::fs::remove_dir(&dir);
    }
    result
}

/// [`prepare`]; `created` is set to the output folder if this call created it.
fn prepare_in(
    request: &RunRequest,
    created: &mut Option<PathBuf>,
) -> Result<PreparedRun, SetupError> {
    let resuming = request.resume.is_some();
    // Where the problem table came from, for messages about it (`run/config.toml: [problem]`).
    let config_path = match &request.resume {
        Some(dir) => Some(dir.join(CONFIG_FILE)),
        None => request.evaluator.config.clone(),
    };
    let (file, out) = match &request.resume {
        Some(dir) => {
            let cfg = dir.join(CONFIG_FILE);
            if !cfg.exists() {
                return Err(usage(format!(
                    "--resume {}: no {CONFIG_FILE} there (is it a krigopt run folder?)",
                    dir.display()
                )));
            }
            (FileConfig::read(&cfg)?, dir.clone())
        }
        None => {
            let file = request.evaluator.file()?;
            let out = request
                .out
                .clone()
                .or_else(|| file.run.out.clone().map(PathBuf::from))
                .unwrap_or_else(default_out_dir);
            if out.join(CHECKPOINT_FILE).exists() || out.join(JOURNAL_FILE).exists() {
                return Err(usage(format!(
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
    let evaluator = match resuming {
        true => EvaluatorOverrides::default(),
        false => request.evaluator.clone(),
    };
    let search = match resuming {
        true => SearchOverrides::default(),
        false => request.search.clone(),
    };
    let choice = evaluator.choice(&file)?;
    let options = evaluator.options(&file)?;
    let timeout = evaluator.timeout(&file)?;
    let workers = request
        .workers
        .or(file.run.workers.filter(|_| !resuming))
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .max(1);
    if !out.exists() {
        *created = Some(out.clone());
    }
    std::fs::create_dir_all(&out).map_err(|e| io_err(&out, e))?;
    let log_dir = out.join("workers");
    let isolate = evaluator.isolate(&file);
    // Absolute, so that config.toml reruns from anywhere; a resumed run has its warm start in
    // the checkpoint already.
    let warm_start_file: Option<PathBuf> = match resuming {
        true => None,
        false => request
            .warm_start
            .clone()
            .or_else(|| file.run.warm_start.clone().map(PathBuf::from))
            .map(|p| std::path::absolute(&p).unwrap_or(p)),
    };
    // External commands run where the run was started, so a resume from another folder finds
    // a relative `--exec ./sim.py` (recorded in config.toml).
    let cwd = match (&file.run.cwd, resuming) {
        (Some(c), true) => Some(PathBuf::from(c)),
        _ => std::env::current_dir().ok(),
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
            working_dir: cwd.as_deref(),
        },
    )?;
    let problem = factory.problem().clone();
    let source = config_path.as_deref();
    let space = space_of(&problem, file.problem.as_ref(), source)?;
    let roles = roles_of(&problem, file.problem.as_ref(), &problem_at(source))?;
    let reference = file.problem.as_ref().and_then(|p| p.reference.as_ref());
    // A resumed run may be given a larger budget (it is extended); every other setting comes
    // from its folder.
    let extend_to = match resuming {
        true => request.search.budget,
        false => None,
    };
    let mut notes = Vec::new();
    let search = search.or(SearchOverrides::from_file(&file));
    let user_initial = search.initial.is_some();
    let search = search.for_roles(&roles);
    let search = search.resolve(space.dim(), &problem.run_defaults)?;
    if let (false, false, Some(default)) = (resuming, user_initial, problem.run_defaults.initial) {
        if search.initial < default {
            notes.push(format!(
                "the evaluator's default initial design ({default} points) does not fit \
                 --budget {}: using {} points (give --initial to choose)",
                search.budget, search.initial
            ));
        }
    }
    // Evaluations in flight: one per worker, except that an exec pool says how many it takes
    // (workers × their max_concurrency; docs/protocol.md "exec"), which `workers` alone would
    // cap.
    let exec_pool = isolate || matches!(choice, EvaluatorChoice::Exec(_));
    let in_flight = match exec_pool {
        true => factory.max_parallel().clamp(1, 1 << 16),
        false => workers,
    };
    let dispatch = match (request.async_dispatch && !resuming, file.run.async_dispatch) {
        (true, _) | (false, Some(true)) => Dispatch::Async,
        _ => Dispatch::Batch,
    };
    let repeats = request
        .repeats
        .filter(|_| !resuming)
        .or(file.run.repeats)
        .or(problem.run_defaults.repeats)
        .unwrap_or(1)
        .max(1);
    // A resumed run's noise model is what its folder recorded (config.toml names it when it
    // was chosen this way).
    let search = match resuming {
        true => search,
        false => search.with_replicate_noise(repeats, problem.stochastic),
    };
    let settings = RunSettings {
        choice,
        repeats,
        // As many points per step as evaluations run at once, so every worker has one; recorded,
        // so the run does not depend on the machine it resumes on.
        batch: request
            .batch
            .filter(|_| !resuming)
            .or(file.run.batch)
            .unwrap_or(in_flight)
            .max(1),
        workers,
        eval_timeout: timeout.map(|t| t.as_secs_f64()),
        isolate,
        warm_start: warm_start_file.clone(),
        search,
        problem: file.problem.clone(),
        options,
        dispatch,
        max_consecutive_failures: request
            .max_consecutive_failures
            .filter(|_| !resuming)
            .or(file.run.max_consecutive_failures)
            .unwrap_or(DEFAULT_MAX_CONSECUTIVE_FAILURES),
        cwd,
        reevaluate_best: request
            .reevaluate_best
            .or(file.run.reevaluate_best)
            .unwrap_or(0),
        stop: request
            .stop
            .clone()
            .or(StopOverrides::from_run_table(&file.run))
            .resolve()?,
    };

    let ckpt_path = out.join(CHECKPOINT_FILE);
    let mut settings = settings;
    let state = if resuming {
        let mut state: RunState = checkpoint::load(&ckpt_path).map_err(|e| usage(e.to_string()))?;
        if state.optimizer.space() != &space {
            return Err(usage(format!(
                "{}: the checkpoint's inputs differ from the evaluator's ({} vs {} inputs, or \
                 other names/bounds); was the evaluator or its configuration changed?",
                ckpt_path.display(),
                state.optimizer.space().dim(),
                space.dim()
            )));
        }
        check_same_run(
            &optimizer_config(&settings, &roles, reference)?,
            state.optimizer.config(),
            &ckpt_path,
        )?;
        // New stopping rules (a resumed run may be given others: they never change what is
        // proposed) go into the checkpoint and config.toml.
        let rules_changed = state.optimizer.stop_rules() != &settings.stop;
        if rules_changed {
            state.optimizer.set_stop_rules(settings.stop.clone());
        }
        let mut rewrite = rules_changed || request.reevaluate_best.is_some();
        if let Some(budget) = extend_to {
            let from = settings.search.budget;
            if budget < state.optimizer.used() {
                return Err(usage(format!(
                    "--budget {budget}: the run in {} has used {} evaluations already; a \
                     resumed run can only be extended",
                    out.display(),
                    state.optimizer.used()
                )));
            }
            if budget != from {
                state.optimizer.set_budget(Some(budget));
                settings.search.budget = budget;
                rewrite = true;
                notes.push(format!(
                    "the budget is extended from {from} to {budget} evaluations"
                ));
            }
        }
        if rewrite {
            let text = settings.to_toml(&out).map_err(SetupError::Io)?;
            std::fs::write(out.join(CONFIG_FILE), text)
                .map_err(|e| io_err(&out.join(CONFIG_FILE), e))?;
            checkpoint::save(&state, &ckpt_path).map_err(|e| SetupError::Io(e.to_string()))?;
        }
        let journal_path = out.join(JOURNAL_FILE);
        let recovery = recover_from_journal(&mut state.optimizer, &journal_path)
            .map_err(|e| usage(e.to_string()))?;
        notes.push(format!(
            "resuming {}: {} evaluations done, {} recovered from the journal, {} pending to \
             evaluate again",
            out.display(),
            state.optimizer.evaluations(),
            recovery.recovered,
            state.optimizer.pending().len()
        ));
        if !recovery.skipped_lines.is_empty() {
            notes.push(format!(
                "{}: line(s) {} skipped: not JSON (a write torn by a crash, or an edit)",
                journal_path.display(),
                recovery
                    .skipped_lines
                    .iter()
                    .map(usize::to_string)
                    .collect::<Vec<_>>()
                    .join(", ")
            ));
        }
        if recovery.restored > 0 {
            notes.push(format!(
                "{}: {} result(s) the journal lacked were written back from the checkpoint",
                journal_path.display(),
                recovery.restored
            ));
        }
        state
    } else {
        let config = optimizer_config(&settings, &roles, reference)?;
        let mut optimizer = Optimizer::new(space, config).map_err(|e| usage(e.to_string()))?;
        optimizer.set_stop_rules(settings.stop.clone());
        // The warm start first: a bad file leaves no run folder behind.
        if let Some(ws) = &warm_start_file {
            notes.extend(warm_start(&mut optimizer, ws)?);
        }
        let text = settings.to_toml(&out).map_err(SetupError::Io)?;
        std::fs::write(out.join(CONFIG_FILE), text)
            .map_err(|e| io_err(&out.join(CONFIG_FILE), e))?;
        let state = RunState {
            optimizer,
            repeats: settings.repeats,
            batch: settings.batch,
            outputs: problem.outputs.clone(),
            elapsed_before: 0.0,
            dispatch: settings.dispatch,
            max_consecutive_failures: settings.max_consecutive_failures,
        };
        if warm_start_file.is_some() {
            journal_warm_start(&state, &out.join(JOURNAL_FILE))
                .map_err(|e| SetupError::Io(e.to_string()))?;
        }
        checkpoint::save(&state, &ckpt_path).map_err(|e| SetupError::Io(e.to_string()))?;
        state
    };

    // trials.csv follows the journal, the source of truth (after a crash they agree again).
    let records = result_records(&out.join(JOURNAL_FILE)).map_err(|e| usage(e.to_string()))?;
    let names: Vec<String> = problem.inputs.iter().map(|i| i.name.clone()).collect();
    TrialsCsv::new(&out, &names, &problem.outputs)
        .objective(state.optimizer.config().roles.objective())
        .constrained(state.optimizer.constrained())
        .rewrite(&records)
        .map_err(|e| io_err(&out.join(TRIALS_FILE), e))?;
    let reevaluate_best = settings.reevaluate_best;
    Ok(PreparedRun {
        state,
        factory,
        settings,
        options: RunOptions {
            workers: in_flight,
            out_dir: out.clone(),
            log_dir: Some(log_dir),
            reevaluate_best,
        },
        out,
        notes,
    })
}

fn io_err(path: &Path, e: std::io::Error) -> SetupError {
    SetupError::Io(format!("{}: {e}", path.display()))
}

/// `config.toml` and the checkpoint must describe the same run: a checkpoint copied from
/// another run, or a `config.toml` edited since, would otherwise be resumed silently (the
/// checkpoint wins) and its results written over this run's summary.
/// The optimizer of these settings with the problem's output roles.
/// `reference` is `[problem] reference`, the hypervolume's reference point.
fn optimizer_config(
    settings: &RunSettings,
    roles: &OutputRoles,
    reference: Option<&Vec<f64>>,
) -> Result<OptimizerConfig, SettingsError> {
    let mut config = settings.search.optimizer_config()?;
    config.roles = roles.clone();
    config.reference = reference.cloned();
    Ok(config)
}

pub fn check_same_run(
    saved: &OptimizerConfig,
    found: &OptimizerConfig,
    ckpt_path: &Path,
) -> Result<(), SettingsError> {
    if saved == found {
        return Ok(());
    }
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
    let roles = |r: &OutputRoles| {
        let c: Vec<String> = r.constraints.iter().map(|c| c.describe()).collect();
        format!("[{}]", c.join(", "))
    };
    field("constraints", roles(&saved.roles), roles(&found.roles));
    let objectives = |r: &OutputRoles| format!("{:?}", r.objectives);
    field(
        "objectives",
        objectives(&saved.roles),
        objectives(&found.roles),
    );
    if differ.is_empty() {
        differ.push("strategy or design settings differ".into());
    }
    Err(SettingsError(format!(
        "{}: the checkpoint is not this run's ({}); it was copied from another run or \
         {CONFIG_FILE} was edited. Nothing was changed.",
        ckpt_path.display(),
        differ.join("; ")
    )))
}
