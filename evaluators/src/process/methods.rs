//! The exec methods the pool sends (docs/protocol.md "exec"): `evaluate`, and the optional
//! `evaluate_batch` and `trace` of a worker that declares them; how each request is built and
//! each result decoded onto the problem.

use super::pool::{Call, Pool};
use super::problem::{check_x, result_to_outputs};
use crate::protocol::{
    self, method, EvaluateBatchParams, EvaluateBatchResult, EvaluateParams, EvaluateResult,
    RpcError, TraceParams, TraceResult, METHOD_NOT_FOUND,
};
use crate::{EvalContext, EvalError, Job, Problem, Trace, TraceColumn};
use serde_json::Value;

fn encode<P: serde::Serialize>(what: &str, params: &P) -> Result<Value, EvalError> {
    serde_json::to_value(params)
        .map_err(|e| EvalError::Fatal(format!("cannot encode {what} params: {e}")))
}

/// One `evaluate` result (or error response) onto the problem's outputs.
fn decode_evaluate(
    problem: &Problem,
    slot: usize,
    outcome: Result<Value, RpcError>,
) -> Result<Vec<f64>, EvalError> {
    match outcome {
        Ok(v) => match protocol::decode_at_path::<EvaluateResult>(&v) {
            Ok(res) => result_to_outputs(problem, res),
            Err(e) => Err(EvalError::Protocol(format!(
                "worker {slot} returned a malformed evaluate result {}: {e} (docs/protocol.md, \
                 \"evaluate\": y is a number, or null / \"nan\" for no value)",
                quote(&v)
            ))),
        },
        Err(e) => Err(EvalError::Failed(format!(
            "worker {slot} rejected the evaluate request: {} (code {})",
            e.message, e.code
        ))),
    }
}

/// A reply as the user should see it: its JSON text, cut at 200 characters.
fn quote(v: &Value) -> String {
    let text = v.to_string();
    match text.char_indices().nth(200) {
        Some((at, _)) => format!("{}...", &text[..at]),
        None => text,
    }
}

/// What one `evaluate_batch` reply became: the jobs' results, or "the worker does not know the
/// method" (then the jobs go singly).
enum BatchReply {
    Results(Vec<Result<Vec<f64>, EvalError>>),
    NotSupported,
}

impl Pool {
    pub(super) fn evaluate(
        &self,
        x: &[f64],
        seed: u64,
        ctx: EvalContext,
    ) -> Result<Vec<f64>, EvalError> {
        check_x(&self.problem, x)?;
        let params = EvaluateParams {
            trial: ctx.trial,
            replicate: ctx.replicate,
            x: x.to_vec(),
            seed,
        };
        let call = Call {
            method: method::EVALUATE,
            params: encode("evaluate", &params)?,
            timeout: self.eval_timeout,
            what: "an evaluation",
        };
        self.call(
            call,
            &|slot, outcome| decode_evaluate(&self.problem, slot, outcome),
            &Err,
        )
    }

    /// The jobs in one `evaluate_batch` request to one worker (the worker declared
    /// `capabilities.batch`), else one `evaluate` each. The timeout of a batch is the
    /// evaluation timeout times the number of jobs. Jobs with the wrong number of inputs fail
    /// on their own; a worker that answers `method not found` gets the jobs singly.
    pub(super) fn evaluate_batch(&self, jobs: &[Job<'_>]) -> Vec<Result<Vec<f64>, EvalError>> {
        let singly = || -> Vec<Result<Vec<f64>, EvalError>> {
            jobs.iter()
                .map(|j| self.evaluate(j.x, j.seed, j.ctx))
                .collect()
        };
        if !self.batch || jobs.len() < 2 {
            return singly();
        }
        if jobs.iter().any(|j| check_x(&self.problem, j.x).is_err()) {
            // A caller bug: going singly gives each job its own exact answer.
            return singly();
        }
        let params = EvaluateBatchParams {
            jobs: jobs
                .iter()
                .map(|j| EvaluateParams {
                    trial: j.ctx.trial,
                    replicate: j.ctx.replicate,
                    x: j.x.to_vec(),
                    seed: j.seed,
                })
                .collect(),
        };
        let params = match encode("evaluate_batch", &params) {
            Ok(p) => p,
            Err(e) => return jobs.iter().map(|_| Err(e.clone())).collect(),
        };
        let n = jobs.len();
        let what = format!("a batch of {n} evaluations");
        let call = Call {
            method: method::EVALUATE_BATCH,
            params,
            timeout: self
                .eval_timeout
                .map(|t| t.saturating_mul(u32::try_from(n).unwrap_or(u32::MAX))),
            what: &what,
        };
        let reply = self.call(
            call,
            &|slot, outcome| match outcome {
                Err(e) if e.code == METHOD_NOT_FOUND => BatchReply::NotSupported,
                Err(e) => BatchReply::Results(
                    (0..n)
                        .map(|_| {
                            Err(EvalError::Failed(format!(
                                "worker {slot} rejected the evaluate_batch request: {} (code {})",
                                e.message, e.code
                            )))
                        })
                        .collect(),
                ),
                Ok(v) => BatchReply::Results(decode_batch(&self.problem, slot, n, &v)),
            },
            &|e| BatchReply::Results((0..n).map(|_| Err(e.clone())).collect()),
        );
        match reply {
            BatchReply::Results(r) => r,
            BatchReply::NotSupported => singly(),
        }
    }

    /// The declared traces of one evaluation, from a worker that declared
    /// `capabilities.traces`; the timeout is the evaluation timeout.
    pub(super) fn trace(&self, x: &[f64], seed: u64, every: usize) -> Result<Trace, EvalError> {
        if !self.traces {
            return Err(EvalError::Failed(
                "the exec worker records no traces (it declares no \"capabilities\":{\"traces\":true})"
                    .into(),
            ));
        }
        check_x(&self.problem, x)?;
        if every == 0 {
            return Err(EvalError::Failed(
                "trace: `every` must be at least 1".into(),
            ));
        }
        let params = TraceParams {
            x: x.to_vec(),
            seed,
            every: every as u64,
        };
        let call = Call {
            method: method::TRACE,
            params: encode("trace", &params)?,
            timeout: self.eval_timeout,
            what: "a traced evaluation",
        };
        self.call(
            call,
            &|slot, outcome| match outcome {
                Ok(v) => decode_trace(&self.problem, slot, &v),
                Err(e) => Err(EvalError::Failed(format!(
                    "worker {slot} rejected the trace request: {} (code {})",
                    e.message, e.code
                ))),
            },
            &Err,
        )
    }
}

/// An `evaluate_batch` result: exactly one evaluate result per job, in order.
fn decode_batch(
    problem: &Problem,
    slot: usize,
    n: usize,
    v: &Value,
) -> Vec<Result<Vec<f64>, EvalError>> {
    let all = |msg: String| {
        (0..n)
            .map(|_| Err(EvalError::Failed(msg.clone())))
            .collect()
    };
    match protocol::decode_at_path::<EvaluateBatchResult>(v) {
        Err(e) => all(format!(
            "worker {slot} returned a malformed evaluate_batch result: {e}"
        )),
        Ok(r) if r.results.len() != n => all(format!(
            "worker {slot} returned {} evaluate_batch results for {n} jobs",
            r.results.len()
        )),
        Ok(r) => r
            .results
            .into_iter()
            .map(|res| result_to_outputs(problem, res))
            .collect(),
    }
}

/// A `trace` result: a column for every declared trace (no others), all of one length, in
/// the declared order; `y`/`outputs` become the trace's outputs when given.
fn decode_trace(problem: &Problem, slot: usize, v: &Value) -> Result<Trace, EvalError> {
    let bad = |m: String| {
        EvalError::Failed(format!(
            "worker {slot} returned a malformed trace result: {m}"
        ))
    };
    let res = protocol::decode_at_path::<TraceResult>(v).map_err(bad)?;
    let (mut columns, y, outputs) = match res {
        TraceResult::Failed { message } => return Err(EvalError::Failed(message)),
        TraceResult::Ok {
            columns,
            y,
            outputs,
        } => (columns, y, outputs),
    };
    let mut out = Vec::with_capacity(problem.traces.len());
    for spec in &problem.traces {
        let values = columns.remove(&spec.name).ok_or_else(|| {
            bad(format!(
                "no column `{}` (declared in problem.traces)",
                spec.name
            ))
        })?;
        out.push(TraceColumn {
            spec: spec.clone(),
            values,
        });
    }
    if let Some(extra) = columns.keys().next() {
        return Err(bad(format!(
            "column `{extra}` is not declared in problem.traces"
        )));
    }
    if let Some(c) = out.iter().find(|c| c.values.len() != out[0].values.len()) {
        return Err(bad(format!(
            "column `{}` has {} values, `{}` has {}",
            c.spec.name,
            c.values.len(),
            out[0].spec.name,
            out[0].values.len()
        )));
    }
    let outputs = match y {
        None => None,
        Some(y) => Some(result_to_outputs(
            problem,
            EvaluateResult::Ok { y, outputs },
        )?),
    };
    Ok(Trace {
        columns: out,
        outputs,
    })
}
