//! A plugin behind the exec protocol (docs/protocol.md, "exec"): the server side of `krigopt
//! worker`, which `krigopt run --plugin NAME --isolate` starts as its `--exec` command.
//!
//! Why: an in-process plugin shares the engine's address space, so a plugin that segfaults,
//! aborts or calls `exit` ends the whole run, losing the trials in flight and leaving the
//! trial that crashed to crash the resumed run again. Behind a pipe the same crash is a worker
//! that died: the process host fails its trial (retried once on a fresh worker), restarts the
//! worker and the run goes on, at the price of one JSON line each way per evaluation.

use krigopt_evaluators::protocol::{
    method, negotiate_version, parse_params, run_server, Capabilities, EvaluateParams,
    EvaluateResult, ExecInitializeResult, InitializeParams, OutputDecl, ProblemDecl, Request,
    RpcError, Software, VersionChoice,
};
use krigopt_evaluators::{EvalContext, EvalError, Evaluator, EvaluatorFactory};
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
                if self.factory.is_none() {
                    self.factory = Some(self.build_factory(&serde_json::Map::new())?);
                }
                let factory = self.factory.as_deref().ok_or_else(|| {
                    RpcError::internal("the evaluator could not be built".to_string())
                })?;
                let result = evaluate(factory, &mut self.instance, &p)?;
                serde_json::to_value(&result)
                    .map_err(|e| RpcError::internal(format!("result not serialisable: {e}")))
            }
            method::SHUTDOWN => Ok(Value::Null),
            other => Err(RpcError::method_not_found(other)),
        }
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
            }),
            capabilities: Some(Capabilities {
                max_concurrency: Some(1),
            }),
        };
        self.factory = Some(factory);
        self.instance = None;
        serde_json::to_value(&result)
            .map_err(|e| RpcError::internal(format!("result not serialisable: {e}")))
    }
}

/// One `evaluate` request on `factory`'s evaluator (created on first use, recreated after a
/// fatal error): a model failure is an `EvaluateResult::Failed`, not an RPC error. Shared by
/// the worker and by `krigopt serve --plugin`.
pub fn evaluate(
    factory: &dyn EvaluatorFactory,
    instance: &mut Option<Box<dyn Evaluator>>,
    p: &EvaluateParams,
) -> Result<EvaluateResult, RpcError> {
    let problem = factory.problem();
    if p.x.len() != problem.inputs.len() {
        return Err(RpcError::invalid_params(format!(
            "x has {} values, the problem has {} inputs",
            p.x.len(),
            problem.inputs.len()
        )));
    }
    if instance.is_none() {
        let inst = factory
            .create()
            .map_err(|e| RpcError::internal(format!("cannot create the evaluator: {e}")))?;
        *instance = Some(inst);
    }
    let ctx = EvalContext {
        trial: p.trial,
        replicate: p.replicate,
    };
    let result = match instance.as_mut() {
        Some(inst) => inst.evaluate_ctx(&p.x, p.seed, &ctx),
        None => Err(EvalError::Fatal("no evaluator instance".into())),
    };
    Ok(match result {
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
            if matches!(e, EvalError::Fatal(_)) {
                // Unusable now; the next evaluate makes a fresh instance.
                *instance = None;
            }
            EvaluateResult::Failed {
                message: e.to_string(),
            }
        }
    })
}
