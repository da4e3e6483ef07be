//! A plugin behind the exec protocol (docs/protocol.md, "exec"): the server side of `krigopt
//! worker`, which `krigopt run --plugin NAME --isolate` starts as its `--exec` command.
//!
//! Why: an in-process plugin shares the engine's address space, so a plugin that segfaults,
//! aborts or calls `exit` ends the whole run, losing the trials in flight and leaving the
//! trial that crashed to crash the resumed run again. Behind a pipe the same crash is a worker
//! that died: the process host fails its trial (retried once on a fresh worker), restarts the
//! worker and the run goes on, at the price of one JSON line each way per evaluation.

use krigopt_evaluators::protocol::{
    method, negotiate_version, parse_params, run_server, Capabilities, EvaluateBatchParams,
    EvaluateBatchResult, EvaluateParams, EvaluateResult, ExecInitializeResult, InitializeParams,
    OutputDecl, ProblemDecl, Request, RpcError, Software, TraceParams, TraceResult, VersionChoice,
};
use krigopt_evaluators::{EvalContext, EvalError, Evaluator, EvaluatorFactory, Job, Problem};
use serde_json::Value;
use std::io::{self, BufRead, Write};

/// Builds the evaluator factory from the options `initialize` passes through (the user's
/// `[evaluator]` table and `--set` values).
pub type FactoryBuilder =
    dyn Fn(&serde_json::Map<String, Value>) -> Result<Box<dyn EvaluatorFactory>, String>;

/// The worker's state: the factory once `initialize` (or the first `evaluate`) built it, and
/// one evaluator instance, recreated after a fatal error.
pub struct Worker<'b> {
    build: &'b FactoryBuilder,
    /// What `initialize` announces as the evaluator.
    evaluator: Software,
    factory: Option<Box<dyn EvaluatorFactory>>,
    instance: Option<Box<dyn Evaluator>>,
}

impl<'b> Worker<'b> {
    pub fn new(build: &'b FactoryBuilder, evaluator: Software) -> Self {
        Worker {
            build,
            evaluator,
            factory: None,
            instance: None,
        }
    }

    /// Answers requests from `input` on `output` until end of input.
    pub fn serve<R: BufRead, W: Write>(&mut self, input: R, output: W) -> io::Result<()> {
        run_server(input, output, |req| self.handle(req))
    }

    fn handle(&mut self, req: &Request) -> Result<Value, RpcError> {
        match req.method.as_str() {
            method::INITIALIZE => self.initialize(req),
            method::EVALUATE => {
                let p: EvaluateParams = parse_params(&req.params)?;
                let (factory, instance) = self.parts()?;
                to_json(&evaluate(factory, instance, &p)?)
            }
            method::EVALUATE_BATCH => {
                let p: EvaluateBatchParams = parse_params(&req.params)?;
                let (factory, instance) = self.parts()?;
                to_json(&evaluate_batch(factory, instance, &p)?)
            }
            method::TRACE => {
                let p: TraceParams = parse_params(&req.params)?;
                let (factory, instance) = self.parts()?;
                to_json(&trace(factory, instance, &p)?)
            }
            method::SHUTDOWN => Ok(Value::Null),
            other => Err(RpcError::method_not_found(other)),
        }
    }

    /// The factory (built with default options if no `initialize` came first) and the
    /// instance slot.
    #[allow(clippy::type_complexity)]
    fn parts(
        &mut self,
    ) -> Result<(&dyn EvaluatorFactory, &mut Option<Box<dyn Evaluator>>), RpcError> {
        if self.factory.is_none() {
            self.factory = Some(self.build_factory(&serde_json::Map::new())?);
        }
        let factory = self
            .factory
            .as_deref()
            .ok_or_else(|| RpcError::internal("the evaluator could not be built".to_string()))?;
        Ok((factory, &mut self.instance))
    }

    fn build_factory(
        &self,
        options: &serde_json::Map<String, Value>,
    ) -> Result<Box<dyn EvaluatorFactory>, RpcError> {
        (self.build)(options).map_err(RpcError::invalid_params)
    }

    fn initialize(&mut self, req: &Request) -> Result<Value, RpcError> {
        let p: InitializeParams = parse_params(&req.params)?;
        let version = negotiate_version(p.protocol.as_ref())?;
        let options = match p.options {
            Value::Null => serde_json::Map::new(),
            Value::Object(m) => m,
            other => {
                return Err(RpcError::invalid_params(format!(
                    "options: expected an object, found {other}"
                )))
            }
        };
        let factory = self.build_factory(&options)?;
        let problem = factory.problem();
        let result = ExecInitializeResult {
            protocol: Some(VersionChoice { version }),
            evaluator: Some(self.evaluator.clone()),
            problem: Some(ProblemDecl {
                inputs: Some(problem.inputs.iter().map(Into::into).collect()),
                outputs: Some(
                    problem
                        .outputs
                        .iter()
                        .map(|name| OutputDecl { name: name.clone() })
                        .collect(),
                ),
                stochastic: None,
                traces: (!problem.traces.is_empty()).then(|| problem.traces.clone()),
                objectives: (!problem.objectives.is_empty()).then(|| problem.objectives.clone()),
                constraints: (!problem.constraints.is_empty()).then(|| problem.constraints.clone()),
            }),
            capabilities: Some(Capabilities {
                max_concurrency: Some(1),
                batch: factory.native_batch().then_some(true),
                traces: (!problem.traces.is_empty()).then_some(true),
            }),
        };
        self.factory = Some(factory);
        self.instance = None;
        to_json(&result)
    }
}

fn to_json<T: serde::Serialize>(result: &T) -> Result<Value, RpcError> {
    serde_json::to_value(result)
        .map_err(|e| RpcError::internal(format!("result not serialisable: {e}")))
}

/// `x` must have one value per input; `what` names it in the message (`x`, `jobs[2].x`).
fn check_x(problem: &Problem, x: &[f64], what: &str) -> Result<(), RpcError> {
    if x.len() != problem.inputs.len() {
        return Err(RpcError::invalid_params(format!(
            "{what} has {} values, the problem has {} inputs",
            x.len(),
            problem.inputs.len()
        )));
    }
    Ok(())
}

/// The evaluator instance, created on first use and after a fatal error.
fn instance<'a>(
    factory: &dyn EvaluatorFactory,
    instance: &'a mut Option<Box<dyn Evaluator>>,
) -> Result<&'a mut Box<dyn Evaluator>, RpcError> {
    if instance.is_none() {
        let inst = factory
            .create()
            .map_err(|e| RpcError::internal(format!("cannot create the evaluator: {e}")))?;
        *instance = Some(inst);
    }
    instance
        .as_mut()
        .ok_or_else(|| RpcError::internal("no evaluator instance"))
}

/// One evaluator result as an `evaluate` result: a model failure is `Failed`, not an RPC
/// error; a fatal error also drops the instance (the next request makes a fresh one).
fn to_result(
    problem: &Problem,
    result: Result<Vec<f64>, EvalError>,
    fatal: &mut bool,
) -> EvaluateResult {
    match result {
        Ok(values) => match values.first() {
            Some(y) if y.is_finite() => EvaluateResult::Ok {
                y: *y,
                outputs: problem
                    .outputs
                    .iter()
                    .skip(1)
                    .zip(values.iter().skip(1))
                    .map(|(k, v)| (k.clone(), *v))
                    .collect(),
            },
            Some(_) => EvaluateResult::Failed {
                message: "non-finite objective".into(),
            },
            None => EvaluateResult::Failed {
                message: "the evaluator returned no values".into(),
            },
        },
        Err(e) => {
            *fatal |= matches!(e, EvalError::Fatal(_));
            EvaluateResult::Failed {
                message: e.to_string(),
            }
        }
    }
}

/// One `evaluate_batch` request: every job in one [`Evaluator::evaluate_batch`] call (the
/// evaluator's native batch where it has one), one result per job.
pub fn evaluate_batch(
    factory: &dyn EvaluatorFactory,
    slot: &mut Option<Box<dyn Evaluator>>,
    p: &EvaluateBatchParams,
) -> Result<EvaluateBatchResult, RpcError> {
    let problem = factory.problem();
    for (k, j) in p.jobs.iter().enumerate() {
        check_x(problem, &j.x, &format!("jobs[{k}].x"))?;
    }
    let jobs: Vec<Job<'_>> = p
        .jobs
        .iter()
        .map(|j| Job {
            x: &j.x,
            seed: j.seed,
            ctx: EvalContext {
                trial: j.trial,
                replicate: j.replicate,
            },
        })
        .collect();
    let results = instance(factory, slot)?.evaluate_batch(&jobs);
    let mut fatal = false;
    let results = results
        .into_iter()
        .map(|r| to_result(problem, r, &mut fatal))
        .collect();
    if fatal {
        *slot = None;
    }
    Ok(EvaluateBatchResult { results })
}

/// One `trace` request: the evaluator's traces as named columns, and the evaluation's
/// outputs; a failure is `Failed`, not an RPC error.
pub fn trace(
    factory: &dyn EvaluatorFactory,
    slot: &mut Option<Box<dyn Evaluator>>,
    p: &TraceParams,
) -> Result<TraceResult, RpcError> {
    let problem = factory.problem();
    check_x(problem, &p.x, "x")?;
    if p.every == 0 {
        return Err(RpcError::invalid_params(
            "every: expected a whole number ≥ 1, found 0",
        ));
    }
    let every = usize::try_from(p.every).unwrap_or(usize::MAX);
    let r = instance(factory, slot)?.trace(&p.x, p.seed, every);
    Ok(match r {
        Ok(t) => {
            let mut fatal = false;
            let (y, outputs) = match t.outputs.map(|o| to_result(problem, Ok(o), &mut fatal)) {
                Some(EvaluateResult::Ok { y, outputs }) => (Some(y), outputs),
                _ => (None, Default::default()),
            };
            TraceResult::Ok {
                columns: t
                    .columns
                    .into_iter()
                    .map(|c| (c.spec.name, c.values))
                    .collect(),
                y,
                outputs,
            }
        }
        Err(e) => {
            if matches!(e, EvalError::Fatal(_)) {
                *slot = None;
            }
            TraceResult::Failed {
                message: e.to_string(),
            }
        }
    })
}

/// One `evaluate` request on `factory`'s evaluator (created on first use, recreated after a
/// fatal error): a model failure is an `EvaluateResult::Failed`, not an RPC error. Shared by
/// the worker and by `krigopt serve --plugin`.
pub fn evaluate(
    factory: &dyn EvaluatorFactory,
    slot: &mut Option<Box<dyn Evaluator>>,
    p: &EvaluateParams,
) -> Result<EvaluateResult, RpcError> {
    let problem = factory.problem();
    check_x(problem, &p.x, "x")?;
    let ctx = EvalContext {
        trial: p.trial,
        replicate: p.replicate,
    };
    let r = instance(factory, slot)?.evaluate_ctx(&p.x, p.seed, &ctx);
    let mut fatal = false;
    let result = to_result(problem, r, &mut fatal);
    if fatal {
        // Unusable now; the next request makes a fresh instance.
        *slot = None;
    }
    Ok(result)
}
