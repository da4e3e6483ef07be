//! Evaluating one point as a run would (`krigopt eval`): `repeats` replicates with the seeds
//! `replicate_seed(seed, trial, r)`, the mean told, the first failure failing the point, and
//! one JSON document describing it all (docs/cli.md, "eval"). `y` is the objective the output
//! roles name (the configuration's `objectives`, else the evaluator's declaration, else the
//! first output), as a run's `y`; with several objectives, `objectives` holds each of them.

use crate::optimizer::replicate_seed;
use krigopt_evaluators::roles::OutputRoles;
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory, Problem};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::time::Instant;

/// The evaluator could not be created (or recreated after a fatal error).
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct EvalPointError(pub String);

/// What [`evaluate_point`] found.
pub struct PointResult {
    /// `{"x", "seed", "trial", "status", "message", "y", "outputs", "replicates"}`, plus
    /// `objectives` with several objectives.
    pub document: Value,
    /// Why the point failed (the first failed replicate), if it did.
    pub failure: Option<String>,
}

/// A JSON number, or null when not finite (docs/protocol.md: non-finite values are written null).
fn num(v: f64) -> Value {
    if v.is_finite() {
        json!(v)
    } else {
        Value::Null
    }
}

/// Every objective by name: the first is `y`, the others are among the outputs.
fn objectives_of(
    roles: &OutputRoles,
    y: f64,
    outputs: &BTreeMap<String, f64>,
) -> Map<String, Value> {
    roles
        .objectives
        .iter()
        .enumerate()
        .map(|(i, &k)| {
            let name = roles.name(k);
            let v = if i == 0 {
                y
            } else {
                outputs.get(&name).copied().unwrap_or(f64::NAN)
            };
            (name, num(v))
        })
        .collect()
}

/// One replicate's record and, when it succeeded, its objective and observations.
struct Replicate {
    record: Value,
    value: Option<(f64, BTreeMap<String, f64>)>,
    message: Option<String>,
}

fn replicate_record(
    r: u64,
    seed: u64,
    outcome: Result<Vec<f64>, EvalError>,
    roles: &OutputRoles,
    names: &[String],
    wall: f64,
) -> Replicate {
    let objective = roles.objective();
    let (value, message) = match outcome {
        Ok(v) if v.is_empty() => (None, Some("the evaluator returned no values".to_owned())),
        // A missing or non-finite objective fails the replicate with the output's name, as
        // it fails a run's trial.
        Ok(v) => match roles.missing(&v) {
            Some(m) => (None, Some(m)),
            None => {
                let outputs: BTreeMap<String, f64> = names
                    .iter()
                    .zip(&v)
                    .enumerate()
                    .filter(|(k, _)| *k != objective)
                    .map(|(_, (n, x))| (n.clone(), *x))
                    .collect();
                (Some((v[objective], outputs)), None)
            }
        },
        Err(e) => (None, Some(e.to_string())),
    };
    let outputs: Map<String, Value> = value
        .as_ref()
        .map(|(_, o)| o.iter().map(|(k, v)| (k.clone(), num(*v))).collect())
        .unwrap_or_default();
    let mut record = json!({
        "replicate": r,
        "seed": seed,
        "status": if value.is_some() { "ok" } else { "failed" },
        "y": value.as_ref().map_or(Value::Null, |(y, _)| num(*y)),
        "outputs": outputs,
        "message": message,
        "wall_time": wall,
    });
    if roles.objectives.len() > 1 {
        record["objectives"] = match &value {
            Some((y, o)) => Value::Object(objectives_of(roles, *y, o)),
            None => Value::Object(Map::new()),
        };
    }
    Replicate {
        record,
        value,
        message,
    }
}

/// Evaluates `x` (checked against the problem by the caller) `repeats` ≥ 1 times with the seeds
/// trial `trial` of a run with seed `seed` would use; `roles` (resolved against `problem`'s
/// outputs) say which output is `y`.
pub fn evaluate_point(
    factory: &dyn EvaluatorFactory,
    problem: &Problem,
    roles: &OutputRoles,
    x: &[f64],
    seed: u64,
    trial: u64,
    repeats: usize,
) -> Result<PointResult, EvalPointError> {
    let mut instance = factory
        .create()
        .map_err(|e| EvalPointError(format!("cannot create an evaluator: {e}")))?;

    let mut replicates = Vec::with_capacity(repeats);
    for r in 0..repeats as u64 {
        let rseed = replicate_seed(seed, trial, r);
        let ctx = EvalContext {
            trial,
            replicate: u32::try_from(r).unwrap_or(u32::MAX),
        };
        let started = Instant::now();
        let outcome = instance.evaluate_ctx(x, rseed, &ctx);
        let wall = started.elapsed().as_secs_f64();
        // As in a run: an unusable instance is replaced for the next replicate; this one
        // stays failed.
        let fatal = matches!(outcome, Err(EvalError::Fatal(_)));
        replicates.push(replicate_record(
            r,
            rseed,
            outcome,
            roles,
            &problem.outputs,
            wall,
        ));
        if fatal && r + 1 < repeats as u64 {
            instance = factory.create().map_err(|e| {
                EvalPointError(format!(
                    "cannot recreate the evaluator after a fatal error: {e}"
                ))
            })?;
        }
    }
    drop(instance);

    // The first failure fails the evaluation, named by replicate when there are several.
    let failure = replicates.iter().enumerate().find_map(|(r, rep)| {
        rep.message.as_ref().map(|m| {
            if repeats > 1 {
                format!("replicate {r}: {m}")
            } else {
                m.clone()
            }
        })
    });
    let (y, outputs, objectives) = if failure.is_none() {
        let n = replicates.len() as f64;
        let y = replicates
            .iter()
            .filter_map(|r| r.value.as_ref().map(|(y, _)| *y))
            .sum::<f64>()
            / n;
        let mut sums: BTreeMap<String, f64> = BTreeMap::new();
        for (_, o) in replicates.iter().filter_map(|r| r.value.as_ref()) {
            for (k, v) in o {
                *sums.entry(k.clone()).or_insert(0.0) += v;
            }
        }
        let means: BTreeMap<String, f64> = sums.into_iter().map(|(k, v)| (k, v / n)).collect();
        let objectives = objectives_of(roles, y, &means);
        let outputs: Map<String, Value> = means.into_iter().map(|(k, v)| (k, num(v))).collect();
        (num(y), outputs, objectives)
    } else {
        (Value::Null, Map::new(), Map::new())
    };
    let mut doc = json!({
        "x": x,
        "seed": seed,
        "trial": trial,
        "status": if failure.is_none() { "ok" } else { "failed" },
        "message": failure,
        "y": y,
        "outputs": outputs,
        "replicates": replicates.into_iter().map(|r| r.record).collect::<Vec<_>>(),
    });
    if roles.objectives.len() > 1 {
        doc["objectives"] = Value::Object(objectives);
    }
    Ok(PointResult {
        document: doc,
        failure,
    })
}
