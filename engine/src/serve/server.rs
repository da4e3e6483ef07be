//! The ask/tell server behind `krigopt serve` (docs/protocol.md, "serve").
//!
//! A [`Server`] owns an [`Optimizer`] and answers the driver's requests one at a time; the
//! framing (bad lines, the 1 MiB limit, parse errors, EOF) is
//! [`krigopt_evaluators::protocol::run_server`]'s job, so this module only maps requests to
//! the optimizer and the optimizer's refusals to the protocol's error codes.
//!
//! Choices the protocol leaves open, made here so drivers can rely on them:
//!
//! - A `tell` with several `results` is all or nothing: every entry is checked (shape, trial
//!   known, not told yet, not twice in the same request) before any is recorded, so an error
//!   response always means nothing changed and the driver can fix and resend the whole batch.
//! - `done` in the `ask` result means "no further trial will be handed out" (the budget is
//!   spent); pending trials may still be told after it.
//! - After `--resume`, the trials that were pending in the checkpoint are handed out again by
//!   the first `ask`s (same trial number, point and seed), before any new point: the driver
//!   that asked them is usually gone, and re-asking them keeps the budget and the random
//!   stream exactly where the checkpoint left them.
//! - `evaluate` (with `--plugin`) only evaluates; it does not tell. The driver tells the
//!   result it got, so one code path (tell) records every result whoever evaluated it.
//! - Requests after `shutdown` are still answered: shutdown only announces the end; EOF ends
//!   the session.
//!
//! The library prints nothing; the command prints [`Server::summary_line`] at the end.

use crate::checkpoint;
use crate::journal::{Journal, Record, ResultRecord};
use crate::optimizer::{Asked, Optimizer, Origin, Outcome, Status, StrategyConfig, TellError};
use crate::params::Params;
use crate::run::recommend::BestPredicted;
use crate::run::summary::{feasibility, feasible_trials, summary_warnings};
use crate::run::{write_summary, BestPoint, Summary, JOURNAL_FILE, SUMMARY_FILE};
use krigopt_evaluators::protocol::{
    lenient_f64_option, method, negotiate_version, parse_params, run_server, EvaluateParams,
    InitializeParams, Num, Request, RpcError, Software,
};
use krigopt_evaluators::{Evaluator, EvaluatorFactory};
use serde::Deserialize;
use serde_json::{json, Map, Value};
use std::cell::RefCell;
use std::collections::{BTreeMap, HashSet, VecDeque};
use std::io::{self, BufRead, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Relative tolerance when a `tell` gives both `trial` and `x`: the driver echoes the point it
/// was handed, which round-trips exactly, but a driver that rescales and maps back may move
/// the last bits.
const X_ECHO_TOLERANCE: f64 = 1e-9;

/// Why a server could not be set up (before any request is read).
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: io::Error },
    #[error("--out {}: the folder already holds a journal; resume the session with --resume CHECKPOINT or choose another --out", path.display())]
    OutInUse { path: PathBuf },
    #[error(transparent)]
    Journal(#[from] crate::journal::JournalError),
}

/// How a server is set up besides its optimizer.
#[derive(Default)]
pub struct ServerOptions {
    /// The plugin's factory, for `evaluate` (`--plugin`).
    pub evaluator: Option<Box<dyn EvaluatorFactory>>,
    /// Output folder: `journal.jsonl` during the session, `summary.json` at the end.
    pub out_dir: Option<PathBuf>,
    /// The optimizer comes from a checkpoint: reissue its pending trials, append to an
    /// existing journal.
    pub resumed: bool,
}

/// The ask/tell server state.
pub struct Server {
    optimizer: Optimizer,
    factory: Option<Box<dyn EvaluatorFactory>>,
    /// Created on the first `evaluate`, recreated after a fatal error.
    instance: Option<Box<dyn Evaluator>>,
    out_dir: Option<PathBuf>,
    journal: Option<Journal>,
    /// Pending trials of a resumed checkpoint, handed out again before new points.
    reissue: VecDeque<Asked>,
    started: Instant,
    shutdown_requested: bool,
    /// The observations told with each trial (for `best` and the summary).
    told_outputs: BTreeMap<u64, Params>,
    /// `best_predicted` for the results told so far (keyed by their count): a fit, so not
    /// repeated for every `best` or `status` between two tells.
    predicted: RefCell<Option<(usize, Option<BestPredicted>)>>,
}

/// One entry of `tell`: `{"trial":7,"y":0.1}`, a failure, or a warm-start point `{"x":..}`.
/// Unknown fields are refused (as in every params type here): a typo such as `"yy"` or
/// `"output"` would otherwise be dropped silently and the result recorded without it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TellItem {
    #[serde(default)]
    trial: Option<u64>,
    #[serde(default)]
    x: Option<Vec<Num>>,
    #[serde(default, with = "lenient_f64_option")]
    y: Option<f64>,
    #[serde(default)]
    status: Option<String>,
    #[serde(default)]
    message: Option<String>,
    #[serde(default)]
    outputs: Option<BTreeMap<String, Num>>,
    /// The noise variance of `y` (for a mean of k draws: their variance over k).
    #[serde(default, with = "lenient_f64_option")]
    y_var: Option<f64>,
    /// The replicate values `y` summarises: their mean is `y` when `y` is not given, and their
    /// variance over their count is `y_var`.
    #[serde(default)]
    replicates: Option<Vec<Num>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct AskParams {
    #[serde(default = "one")]
    n: u64,
}

fn one() -> u64 {
    1
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct CheckpointParams {
    path: String,
}

/// A checked `tell` entry, ready to record.
struct Checked {
    target: Target,
    outcome: Outcome,
    outputs: BTreeMap<String, f64>,
    /// The measured noise variance of the value, and the replicates behind it (count and
    /// sample standard deviation, for the journal).
    y_var: Option<f64>,
    replicates: Option<(usize, f64)>,
}

enum Target {
    Trial(u64),
    New(Vec<f64>),
}

fn kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

/// The params of a method as an object (JSON-RPC also allows arrays; no method here takes
/// positional params, and accepting them would make `[3]` silently mean `{"n":3}`).
fn object_params(req: &Request) -> Result<&Map<String, Value>, RpcError> {
    match &req.params {
        Value::Object(m) => Ok(m),
        other => Err(RpcError::invalid_params(format!(
            "params: expected an object, found {}",
            kind(other)
        ))),
    }
}

fn tell_error(prefix: &str, e: TellError) -> RpcError {
    let msg = format!("{prefix}{e}");
    match e {
        TellError::UnknownTrial { .. } => RpcError::unknown_trial(msg),
        TellError::AlreadyTold(_) => RpcError::already_told(msg),
        TellError::BadPoint(_) | TellError::BadVariance { .. } => RpcError::invalid_params(msg),
    }
}

/// What a `tell` entry says about its value's noise.
struct Told {
    y: Option<f64>,
    y_var: Option<f64>,
    /// The replicates' count and sample standard deviation, when they were told.
    replicates: Option<(usize, f64)>,
}

/// The value, its noise variance and its replicates that a `tell` entry gives: `y` and
/// `y_var` as told, or from `replicates` (their mean unless `y` is given; their variance over
/// their count, when there are at least two).
fn noise_of(item: &TellItem) -> Result<Told, String> {
    if let Some(v) = item.y_var {
        if !(v.is_finite() && v >= 0.0) {
            return Err(format!("y_var: expected a finite number >= 0, found {v}"));
        }
    }
    let Some(list) = &item.replicates else {
        return Ok(Told {
            y: item.y,
            y_var: item.y_var,
            replicates: None,
        });
    };
    if item.y_var.is_some() {
        return Err(
            "y_var: give y_var or replicates, not both (the replicates give the \
                    variance)"
                .into(),
        );
    }
    let values: Vec<f64> = list.iter().map(|n| n.0).collect();
    if values.is_empty() {
        return Err("replicates: expected at least one value, found an empty array".into());
    }
    if let Some(i) = values.iter().position(|v| !v.is_finite()) {
        return Err(format!(
            "replicates[{i}]: expected a finite number, found {} (tell a failed replicate as \
             \"status\":\"failed\")",
            values[i]
        ));
    }
    let k = values.len() as f64;
    let mean = values.iter().sum::<f64>() / k;
    let (var, std) = if values.len() > 1 {
        let s2 = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (k - 1.0);
        (Some(s2 / k), s2.sqrt())
    } else {
        (None, 0.0)
    };
    Ok(Told {
        y: item.y.or(Some(mean)),
        y_var: var,
        replicates: Some((values.len(), std)),
    })
}

fn close_enough(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= X_ECHO_TOLERANCE * a.abs().max(b.abs()).max(1.0)
}

impl Server {
    /// A server for `optimizer`. With an output folder, opens (creates) its journal; a folder
    /// that already has a journal is refused unless resuming, so two sessions never interleave
    /// their records by accident.
    pub fn new(optimizer: Optimizer, options: ServerOptions) -> Result<Self, ServeError> {
        let journal = match &options.out_dir {
            None => None,
            Some(dir) => {
                std::fs::create_dir_all(dir).map_err(|source| ServeError::Io {
                    path: dir.clone(),
                    source,
                })?;
                let path = dir.join(JOURNAL_FILE);
                let in_use = std::fs::metadata(&path).is_ok_and(|m| m.len() > 0);
                if in_use && !options.resumed {
                    return Err(ServeError::OutInUse { path: dir.clone() });
                }
                Some(Journal::open(&path)?)
            }
        };
        let reissue = if options.resumed {
            optimizer.pending_trials().into()
        } else {
            VecDeque::new()
        };
        Ok(Server {
            optimizer,
            factory: options.evaluator,
            instance: None,
            out_dir: options.out_dir,
            journal,
            reissue,
            started: Instant::now(),
            shutdown_requested: false,
            told_outputs: BTreeMap::new(),
            predicted: RefCell::new(None),
        })
    }

    pub fn optimizer(&self) -> &Optimizer {
        &self.optimizer
    }

    /// Whether the driver sent `shutdown`.
    pub fn shutdown_requested(&self) -> bool {
        self.shutdown_requested
    }

    /// Serves requests from `input` until EOF, writing responses to `output`.
    pub fn serve<R: BufRead, W: Write>(&mut self, input: R, output: W) -> io::Result<()> {
        run_server(input, output, |req| self.handle(req))
    }

    /// Answers one request. A panic inside (a bug, never an input) becomes an internal error
    /// so that one request cannot end the session.
    pub fn handle(&mut self, req: &Request) -> Result<Value, RpcError> {
        match catch_unwind(AssertUnwindSafe(|| self.dispatch(req))) {
            Ok(r) => r,
            Err(panic) => {
                let what = panic
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| panic.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "unknown panic".into());
                Err(RpcError::internal(format!(
                    "internal error in {:?}: {what}",
                    req.method
                )))
            }
        }
    }

    fn dispatch(&mut self, req: &Request) -> Result<Value, RpcError> {
        match req.method.as_str() {
            method::INITIALIZE => self.initialize(req),
            method::ASK => self.ask(req).and_then(|v| self.autosave().map(|()| v)),
            method::TELL => self.tell(req).and_then(|v| self.autosave().map(|()| v)),
            method::BEST => {
                object_params(req)?;
                Ok(self.best_value())
            }
            method::STATUS => {
                object_params(req)?;
                Ok(self.status())
            }
            method::CHECKPOINT => self.checkpoint(req),
            method::SHUTDOWN => {
                object_params(req)?;
                self.shutdown_requested = true;
                Ok(Value::Null)
            }
            method::EVALUATE if self.factory.is_some() => self.evaluate(req),
            method::EVALUATE => Err(RpcError::new(
                krigopt_evaluators::protocol::METHOD_NOT_FOUND,
                "method not found: \"evaluate\" (this server was started without --plugin, so \
                 it has nothing to evaluate with)",
            )),
            other => Err(RpcError::method_not_found(other)),
        }
    }

    fn initialize(&mut self, req: &Request) -> Result<Value, RpcError> {
        object_params(req)?;
        let p: InitializeParams = parse_params(&req.params)?;
        let version = negotiate_version(p.protocol.as_ref())?;
        let cfg = self.optimizer.config();
        // Each input as the problem model declares it (an exec worker's `initialize` keys):
        // the box, and `type`, `scale`, `levels`, `fixed` where they are not the default, so
        // the client knows which values are valid and which are held.
        let inputs: Vec<krigopt_evaluators::Input> = self
            .optimizer
            .space()
            .dims()
            .iter()
            .map(crate::settings::problem::as_input)
            .collect();
        let mut problem = json!({
            "inputs": inputs,
            "direction": cfg.direction.name(),
        });
        let roles = &cfg.roles;
        let names = match &self.factory {
            Some(f) => f.problem().outputs.clone(),
            None => roles.outputs.clone(),
        };
        if !names.is_empty() {
            let outputs: Vec<Value> = names.iter().map(|n| json!({ "name": n })).collect();
            problem["outputs"] = Value::Array(outputs);
        }
        // Named only when it is not the default (the first output).
        if roles.objectives != [0] {
            problem["objectives"] = json!(roles
                .objectives
                .iter()
                .map(|&k| roles.name(k))
                .collect::<Vec<_>>());
        }
        if roles.constrained() {
            let constraints: Vec<Value> = roles
                .constraints
                .iter()
                .map(|c| {
                    let mut v = json!({ "output": c.output });
                    if let Some(l) = c.lower {
                        v["lower"] = json!(l);
                    }
                    if let Some(u) = c.upper {
                        v["upper"] = json!(u);
                    }
                    v
                })
                .collect();
            problem["constraints"] = Value::Array(constraints);
        }
        Ok(json!({
            "protocol": {"version": version},
            "engine": Software::krigopt(),
            "problem": problem,
            "budget": cfg.budget,
            "strategy": cfg.strategy.name(),
            "seed": cfg.seed,
        }))
    }

    fn ask(&mut self, req: &Request) -> Result<Value, RpcError> {
        object_params(req)?;
        let p: AskParams = parse_params(&req.params)?;
        if p.n == 0 {
            return Err(RpcError::invalid_params(
                "n: expected an integer ≥ 1, found 0",
            ));
        }
        let n = usize::try_from(p.n).unwrap_or(usize::MAX);
        let mut trials = Vec::new();
        while trials.len() < n {
            match self.reissue.pop_front() {
                // Told since the resume: nothing to hand out again.
                Some(a) if self.is_pending(a.trial) => trials.push(a),
                Some(_) => {}
                None => break,
            }
        }
        let elapsed = self.started.elapsed().as_secs_f64();
        if trials.len() < n && !self.optimizer.stopped(elapsed) {
            trials.extend(self.optimizer.ask(n - trials.len()));
        }
        let reason = self.optimizer.stop_reason(elapsed);
        let done = self.reissue.iter().all(|a| !self.is_pending(a.trial)) && reason.is_some();
        let trials: Vec<Value> = trials
            .into_iter()
            .map(|a| json!({"trial": a.trial, "x": a.x, "seed": a.seed}))
            .collect();
        let mut result = json!({ "trials": trials, "done": done });
        if let (true, Some(r)) = (done, reason) {
            result["reason"] = json!(r.name());
        }
        Ok(result)
    }

    fn is_pending(&self, trial: u64) -> bool {
        self.optimizer
            .trial(trial)
            .is_some_and(|t| t.status == Status::Pending)
    }

    /// Checks one `tell` entry; `index` locates it in `results` (messages then start with
    /// `results[2].y:` for a field, `results[2]:` for the entry).
    fn check_item(&self, value: &Value, index: Option<usize>) -> Result<Checked, RpcError> {
        let prefix = index.map_or(String::new(), |i| format!("results[{i}]."));
        let entry = index.map_or(String::new(), |i| format!("results[{i}]: "));
        let prefix = prefix.as_str();
        let at = |m: String| RpcError::invalid_params(format!("{prefix}{m}"));
        if !value.is_object() {
            return Err(RpcError::invalid_params(format!(
                "{entry}expected an object like {{\"trial\":7,\"y\":0.5}}, found {}",
                kind(value)
            )));
        }
        let item: TellItem = krigopt_evaluators::protocol::decode_at_path(value).map_err(at)?;
        let Told {
            y,
            y_var,
            replicates,
        } = noise_of(&item).map_err(at)?;
        let outcome =
            match item.status.as_deref() {
                None | Some("ok") => match y {
                    Some(y) if y.is_finite() => Outcome::Value(y),
                    Some(_) => Outcome::Failed("non-finite objective".into()),
                    None => return Err(at(
                        "y: missing; expected a number (or \"status\":\"failed\" for a failure)"
                            .into(),
                    )),
                },
                Some("failed") => Outcome::Failed(
                    item.message
                        .clone()
                        .filter(|m| !m.is_empty())
                        .unwrap_or_else(|| "failed".into()),
                ),
                Some(other) => {
                    return Err(at(format!(
                        "status: expected \"ok\" or \"failed\", found {other:?}"
                    )))
                }
            };
        let outputs: BTreeMap<String, f64> = item
            .outputs
            .unwrap_or_default()
            .into_iter()
            .map(|(k, v)| (k, v.0))
            .collect();
        // With declared outputs, every one of them reaches the optimizer (constraints among
        // them): `y` is the objective's value, the others come by name.
        let roles = &self.optimizer.config().roles;
        let outcome = match outcome {
            Outcome::Value(y) if !roles.outputs.is_empty() => {
                crate::run::recovery::told_outputs(&self.optimizer, y, &outputs)
            }
            other => other,
        };
        let x: Option<Vec<f64>> = item.x.map(|v| v.into_iter().map(|n| n.0).collect());
        let target = match (item.trial, x) {
            (Some(trial), x) => {
                let asked = self.optimizer.used() as u64;
                let t = self
                    .optimizer
                    .trial(trial)
                    .ok_or_else(|| tell_error(&entry, TellError::UnknownTrial { trial, asked }))?;
                if t.status != Status::Pending {
                    return Err(tell_error(&entry, TellError::AlreadyTold(trial)));
                }
                if let Some(x) = x {
                    let same = x.len() == t.x.len()
                        && x.iter().zip(&t.x).all(|(a, b)| close_enough(*a, *b));
                    if !same {
                        return Err(at(format!(
                            "x: expected trial {trial}'s point {:?} (or no x), found {x:?}",
                            t.x
                        )));
                    }
                }
                Target::Trial(trial)
            }
            (None, Some(x)) => {
                self.optimizer
                    .space()
                    .check(&x)
                    .map_err(|e| at(e.to_string()))?;
                Target::New(x)
            }
            (None, None) => {
                return Err(at(
                    "trial: missing; expected the trial number of an asked point, \
                     or x for a point that was never asked (warm start)"
                        .into(),
                ))
            }
        };
        let ok = matches!(outcome, Outcome::Value(_));
        Ok(Checked {
            target,
            outcome,
            outputs,
            y_var: y_var.filter(|_| ok),
            replicates: replicates.filter(|_| ok),
        })
    }

    fn tell(&mut self, req: &Request) -> Result<Value, RpcError> {
        let params = object_params(req)?;
        let mut items = Vec::new();
        if let Some(results) = params.get("results") {
            if let Some(extra) = params.keys().find(|k| k.as_str() != "results") {
                return Err(RpcError::invalid_params(format!(
                    "{extra}: unexpected next to results; put every field inside the entries \
                     of results"
                )));
            }
            let Value::Array(list) = results else {
                return Err(RpcError::invalid_params(format!(
                    "results: expected an array of results, found {}",
                    kind(results)
                )));
            };
            if list.is_empty() {
                return Err(RpcError::invalid_params(
                    "results: expected at least one result, found an empty array",
                ));
            }
            let mut seen = HashSet::new();
            for (i, v) in list.iter().enumerate() {
                let c = self.check_item(v, Some(i))?;
                if let Target::Trial(t) = c.target {
                    if !seen.insert(t) {
                        return Err(RpcError::already_told(format!(
                            "results[{i}]: trial {t} appears twice in this request"
                        )));
                    }
                }
                items.push(c);
            }
        } else {
            items.push(self.check_item(&req.params, None)?);
        }
        let accepted = items.len();
        let mut records = Vec::with_capacity(accepted);
        for c in items {
            let trial = match c.target {
                Target::Trial(t) => self
                    .optimizer
                    .tell_with_variance(t, c.outcome, c.y_var)
                    .map(|_| t),
                Target::New(x) => self
                    .optimizer
                    .tell_new_with_variance(&x, c.outcome, c.y_var),
            }
            // Checked above; a failure here would be a bug, reported rather than hidden.
            .map_err(|e| RpcError::internal(format!("recording a checked result: {e}")))?;
            if !c.outputs.is_empty() {
                self.told_outputs.insert(
                    trial,
                    Params(c.outputs.iter().map(|(k, v)| (k.clone(), *v)).collect()),
                );
            }
            if self.journal.is_some() {
                records.push(self.result_record(trial, c.outputs, c.replicates));
            }
        }
        if let Some(j) = &mut self.journal {
            j.append(&records).map_err(|e| {
                RpcError::internal(format!(
                    "the {accepted} result(s) were recorded (do not send them again) but could \
                     not be written to the journal: {e}"
                ))
            })?;
        }
        Ok(json!({
            "accepted": accepted,
            "evaluations": self.optimizer.evaluations(),
            "pending": self.optimizer.pending().len(),
            "best": self.best_point().map(|b| json!({"trial": b.trial, "x": b.x, "y": b.y})),
        }))
    }

    fn result_record(
        &self,
        trial: u64,
        outputs: BTreeMap<String, f64>,
        replicates: Option<(usize, f64)>,
    ) -> Record {
        let t = self.optimizer.trial(trial);
        let (status, y, message) = match t.map(|t| &t.status) {
            Some(Status::Ok { y }) => ("ok", Some(*y), None),
            Some(Status::Failed { message }) => ("failed", None, Some(message.clone())),
            _ => ("pending", None, None),
        };
        Record::Result(ResultRecord {
            trial,
            x: t.map(|t| t.x.clone()).unwrap_or_default(),
            params: t.map_or_else(Params::default, |t| self.optimizer.space().params(&t.x)),
            seed: t.map_or(0, |t| t.seed),
            origin: t.map_or(Origin::Strategy, |t| t.origin).name().into(),
            status: status.into(),
            y,
            y_std: replicates.map(|r| r.1),
            y_var: t.and_then(|t| t.y_var),
            outputs,
            message,
            replicates: replicates.map_or(1, |r| r.0 as u64),
            // The driver evaluated; the server does not know how long it took.
            wall_time: 0.0,
            evaluations: self.optimizer.evaluations(),
            best_y: self.best_point().map(|b| b.y),
            feasible: feasibility(&self.optimizer, trial),
            elapsed: self.started.elapsed().as_secs_f64(),
            diagnostics: t
                .and_then(|t| serde_json::from_str(&t.diagnostics).ok())
                .unwrap_or(Value::Null),
        })
    }

    fn best_point(&self) -> Option<BestPoint> {
        self.optimizer.best().and_then(|t| match t.status {
            Status::Ok { y } => Some(BestPoint {
                trial: t.id,
                x: t.x.clone(),
                y,
                params: self.optimizer.space().params(&t.x),
                y_std: None,
                outputs: self.told_outputs.get(&t.id).cloned().unwrap_or_default(),
                on_bound: self.optimizer.space().on_bounds(&t.x),
            }),
            _ => None,
        })
    }

    /// `best`'s answer. With several objectives it carries the front (`pareto`) and its
    /// `hypervolume`; `trial`, `x`, `y` are the front's member best in the first objective.
    fn best_value(&self) -> Value {
        match self.best_point() {
            Some(b) => {
                let mut v = json!({
                    "trial": b.trial, "x": b.x, "y": b.y,
                    "evaluations": self.optimizer.evaluations(),
                    "best_predicted": self.best_predicted(),
                });
                if self.optimizer.multi_objective().is_some() {
                    v["pareto"] = json!(crate::run::front(&self.optimizer));
                    v["hypervolume"] = json!(crate::run::front_hypervolume(&self.optimizer));
                }
                v
            }
            None => Value::Null,
        }
    }

    /// The told point with the lowest kriging mean ([`crate::run::recommend`]), fitted to the
    /// told values with their `y_var`; None until some result was told with a measured noise
    /// (`y_var` or `replicates`): without one, a guessed nugget would smooth a deterministic
    /// objective's optimum away (see `run::summary`).
    pub fn best_predicted(&self) -> Option<BestPredicted> {
        let n = self.optimizer.evaluations();
        if let Some((m, p)) = self.predicted.borrow().as_ref() {
            if *m == n {
                return p.clone();
            }
        }
        let measured = self.optimizer.trials().iter().any(|t| t.y_var.is_some());
        let p = measured
            .then(|| crate::run::recommend::best_predicted(&self.optimizer))
            .flatten();
        *self.predicted.borrow_mut() = Some((n, p.clone()));
        p
    }

    /// The surrogate behind the latest proposal: the strategy's settings and the theta it
    /// reported; null before the first model (initial design) or for strategies without one.
    fn model(&self) -> Value {
        let surrogate = match &self.optimizer.config().strategy {
            StrategyConfig::Candidate(s) => &s.surrogate,
            StrategyConfig::Ei(s) => &s.surrogate,
            StrategyConfig::EiCandidate { ei, .. } => &ei.surrogate,
            StrategyConfig::Ga(_) | StrategyConfig::Random => return Value::Null,
        };
        let diagnostics = self
            .optimizer
            .last_diagnostics()
            .and_then(|d| serde_json::from_str::<Value>(d).ok());
        let theta = diagnostics
            .as_ref()
            .and_then(|d| d.get("theta").cloned())
            .filter(|t| t.as_array().is_some_and(|a| !a.is_empty()));
        // The family the likelihood chose for that theta (one of the surrogate's families).
        let correlation = diagnostics
            .as_ref()
            .and_then(|d| {
                d.get("correlation")
                    .and_then(Value::as_str)
                    .map(String::from)
            })
            .unwrap_or_else(|| surrogate.correlation.name().to_string());
        match theta {
            Some(theta) => json!({
                "regression": surrogate.regression.name(),
                "correlation": correlation,
                "theta": theta,
            }),
            None => Value::Null,
        }
    }

    fn status(&self) -> Value {
        let budget = self.optimizer.config().budget;
        let mut status = json!({
            "evaluations": self.optimizer.evaluations(),
            "failed": self.optimizer.failures(),
            "pending": self.optimizer.pending(),
            "budget": budget,
            "phase": self.optimizer.phase().name(),
            "model": self.model(),
            "best_predicted": self.best_predicted(),
        });
        if self.optimizer.constrained() {
            // How many results satisfy every constraint, and the best of them (null: none).
            status["feasible"] = json!(feasible_trials(&self.optimizer));
            status["best"] = self.best_value();
        }
        status
    }

    fn checkpoint(&mut self, req: &Request) -> Result<Value, RpcError> {
        object_params(req)?;
        let p: CheckpointParams = parse_params(&req.params)?;
        if p.path.is_empty() {
            return Err(RpcError::invalid_params(
                "path: expected a file name, found an empty string",
            ));
        }
        let path = Path::new(&p.path);
        if path.is_dir() {
            return Err(RpcError::invalid_params(format!(
                "path: expected a file name, found the folder {:?}",
                p.path
            )));
        }
        // The request was fine; failing to write is the server's problem (disk full, no
        // permission, missing folder), hence an internal error naming the file.
        checkpoint::save(&self.optimizer, path)
            .map_err(|e| RpcError::internal(format!("checkpoint not written: {e}")))?;
        Ok(json!({ "path": p.path }))
    }

    fn evaluate(&mut self, req: &Request) -> Result<Value, RpcError> {
        object_params(req)?;
        let p: EvaluateParams = parse_params(&req.params)?;
        self.optimizer
            .space()
            .check(&p.x)
            .map_err(|e| RpcError::invalid_params(e.to_string()))?;
        let Some(factory) = &self.factory else {
            return Err(RpcError::method_not_found(method::EVALUATE));
        };
        let result = crate::worker::evaluate(factory.as_ref(), &mut self.instance, &p)?;
        serde_json::to_value(&result)
            .map_err(|e| RpcError::internal(format!("result not serialisable: {e}")))
    }

    /// With an output folder, the state after every `ask` and `tell` goes to its
    /// `checkpoint.bin`, so that a server killed mid-session (the driver's machine rebooted)
    /// resumes with `--resume DIR` from its last answer. The journal is written first; a crash
    /// between the two is repaired on resume from the journal.
    fn autosave(&self) -> Result<(), RpcError> {
        let Some(dir) = &self.out_dir else {
            return Ok(());
        };
        let path = dir.join(crate::run::CHECKPOINT_FILE);
        checkpoint::save(&self.optimizer, &path).map_err(|e| {
            RpcError::internal(format!(
                "the request was carried out but {} was not written: {e}",
                path.display()
            ))
        })
    }

    /// The session's summary (the same document as `krigopt run`'s `summary.json`).
    pub fn summary(&self) -> Summary {
        let cfg = self.optimizer.config();
        Summary {
            best: self.best_point(),
            best_predicted: self.best_predicted(),
            reevaluation: None,
            evaluations: self.optimizer.evaluations(),
            failures: self.optimizer.failures(),
            budget: cfg.budget,
            strategy: cfg.strategy.name().into(),
            seed: cfg.seed,
            repeats: 1,
            restarts: self.optimizer.restarts(),
            stop_reason: self
                .optimizer
                .stop_reason(self.started.elapsed().as_secs_f64()),
            wall_time: self.started.elapsed().as_secs_f64(),
            out_dir: self
                .out_dir
                .as_ref()
                .map(|d| d.display().to_string())
                .unwrap_or_default(),
            warnings: summary_warnings(&self.optimizer, self.best_point().as_ref()),
            feasible_trials: feasible_trials(&self.optimizer),
            pareto: crate::run::front(&self.optimizer),
            hypervolume: crate::run::front_hypervolume(&self.optimizer),
        }
    }

    /// One human line for stderr at the end of the session.
    pub fn summary_line(&self) -> String {
        let s = self.summary();
        let pending = self.optimizer.pending().len();
        let best = match &s.best {
            Some(b) => format!("best y = {} at trial {} (x = {:?})", b.y, b.trial, b.x),
            None => "no successful result".into(),
        };
        let mut line = format!(
            "krigopt serve: {best}; {} evaluations, {} failed, {pending} pending",
            s.evaluations, s.failures
        );
        if let Some(d) = &self.out_dir {
            line.push_str(&format!("; files in {}", d.display()));
        }
        line
    }

    /// Writes `summary.json` to the output folder (if any), and the recommendation to the
    /// journal when there is a `best_predicted`; returns the summary's path.
    pub fn finish(&mut self) -> io::Result<Option<PathBuf>> {
        if let (Some(p), Some(j)) = (self.best_predicted(), &mut self.journal) {
            let best = self.optimizer.best().and_then(|t| match t.status {
                Status::Ok { y } => Some((t.id, y)),
                _ => None,
            });
            j.append(&[Record::Recommendation(
                crate::journal::RecommendationRecord {
                    evaluations: self.optimizer.evaluations(),
                    best_observed: best.map(|b| b.0),
                    best_observed_y: best.map(|b| b.1),
                    best_predicted: Some(p),
                },
            )])
            .map_err(io::Error::other)?;
        }
        match &self.out_dir {
            None => Ok(None),
            Some(d) => {
                let path = d.join(SUMMARY_FILE);
                write_summary(&self.summary(), &path)?;
                Ok(Some(path))
            }
        }
    }
}
