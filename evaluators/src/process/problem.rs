//! The problem of an exec run (the worker's declaration against the user's configuration) and
//! the mapping of `evaluate` results onto the problem's outputs (shared with `oneshot`).

use crate::protocol::{EvaluateResult, ProblemDecl};
use crate::{EvalError, Input, Problem, RunDefaults};
use serde_json::Value;

fn names(inputs: &[Input]) -> String {
    inputs
        .iter()
        .map(|i| i.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

fn same_bound(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

fn check_inputs(inputs: &[Input], who: &str) -> Result<(), String> {
    if inputs.is_empty() {
        return Err(format!("{who} declares no inputs"));
    }
    let mut seen = std::collections::HashSet::with_capacity(inputs.len());
    for (k, i) in inputs.iter().enumerate() {
        if i.name.trim().is_empty() {
            return Err(format!("{who}: input {k} has an empty name"));
        }
        if !seen.insert(i.name.as_str()) {
            return Err(format!("{who}: input name {:?} appears twice", i.name));
        }
        if !(i.lower.is_finite() && i.upper.is_finite() && i.lower < i.upper) {
            return Err(format!(
                "{who}: input {:?} has bounds [{}, {}]; need finite lower < upper",
                i.name, i.lower, i.upper
            ));
        }
    }
    Ok(())
}

/// The problem of an exec run: the worker's declaration and the user's configuration, which
/// must agree where both exist. Outputs default to `["y"]`.
pub fn resolve_problem(
    user_inputs: Option<&[Input]>,
    user_outputs: Option<&[String]>,
    declared: Option<&ProblemDecl>,
    options: &Value,
) -> Result<Problem, String> {
    let worker_inputs: Option<Vec<Input>> = declared
        .and_then(|d| d.inputs.as_ref())
        .map(|v| {
            v.iter()
                .enumerate()
                .map(|(k, i)| i.to_input(&format!("the worker's inputs[{k}] ({})", i.name)))
                .collect::<Result<_, _>>()
        })
        .transpose()?;
    if let Some(w) = &worker_inputs {
        check_inputs(w, "the worker")?;
    }
    if let Some(u) = user_inputs {
        check_inputs(u, "the configuration's [problem]")?;
    }
    let inputs = match (worker_inputs, user_inputs) {
        (None, None) => {
            return Err(
                "the worker declares no inputs in its initialize result and the \
                        configuration has no [problem] inputs: declare them in one place"
                    .into(),
            )
        }
        (Some(w), None) => w,
        (None, Some(u)) => u.to_vec(),
        (Some(w), Some(u)) => {
            if w.len() != u.len() {
                return Err(format!(
                    "the worker declares {} inputs ({}) but the configuration's [problem] has {} \
                     ({})",
                    w.len(),
                    names(&w),
                    u.len(),
                    names(u)
                ));
            }
            for (k, (a, b)) in w.iter().zip(u).enumerate() {
                if a.name != b.name
                    || !same_bound(a.lower, b.lower)
                    || !same_bound(a.upper, b.upper)
                {
                    return Err(format!(
                        "input {k}: the worker declares {:?} in [{}, {}], the configuration's \
                         [problem] {:?} in [{}, {}]",
                        a.name, a.lower, a.upper, b.name, b.lower, b.upper
                    ));
                }
            }
            // The same names and boxes: the worker's declaration, which may carry typing the
            // user's complete entries repeat or refine (the engine applies those by name).
            w
        }
    };
    let worker_outputs: Option<Vec<String>> = declared
        .and_then(|d| d.outputs.as_ref())
        .filter(|o| !o.is_empty())
        .map(|o| o.iter().map(|x| x.name.clone()).collect());
    let outputs = match (worker_outputs, user_outputs.filter(|o| !o.is_empty())) {
        (Some(w), Some(u)) if w != u => {
            return Err(format!(
                "the worker declares outputs {w:?} but the configuration says {u:?}"
            ))
        }
        (Some(w), _) => w,
        (None, Some(u)) => u.to_vec(),
        (None, None) => vec!["y".to_owned()],
    };
    let problem = Problem {
        inputs,
        outputs,
        stochastic: declared.and_then(|d| d.stochastic).unwrap_or(true),
        run_defaults: RunDefaults::default(),
        config: options.clone(),
        traces: declared.and_then(|d| d.traces.clone()).unwrap_or_default(),
        objectives: declared
            .and_then(|d| d.objectives.clone())
            .unwrap_or_default(),
        constraints: declared
            .and_then(|d| d.constraints.clone())
            .unwrap_or_default(),
    };
    problem.roles("the worker's problem")?;
    Ok(problem)
}

/// Orders an `ok` result by the problem's outputs: `y` first, then each named observation
/// (NaN when the evaluator did not report it). A non-finite objective is a failure.
pub(crate) fn result_to_outputs(
    problem: &Problem,
    result: EvaluateResult,
) -> Result<Vec<f64>, EvalError> {
    match result {
        EvaluateResult::Failed { message } => Err(EvalError::Failed(message)),
        EvaluateResult::Ok { y, outputs } => {
            if !y.is_finite() {
                return Err(EvalError::Failed(format!("non-finite objective (y = {y})")));
            }
            let mut v = Vec::with_capacity(problem.outputs.len().max(1));
            v.push(y);
            for name in problem.outputs.iter().skip(1) {
                v.push(outputs.get(name).copied().unwrap_or(f64::NAN));
            }
            Ok(v)
        }
    }
}

pub(crate) fn check_x(problem: &Problem, x: &[f64]) -> Result<(), EvalError> {
    if x.len() != problem.dim() {
        return Err(EvalError::Failed(format!(
            "x has {} values, the problem has {} inputs",
            x.len(),
            problem.dim()
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_workers_output_roles_are_checked_against_its_outputs() {
        let decl: ProblemDecl = serde_json::from_str(
            r#"{"inputs":[{"name":"a","lower":0,"upper":1}],
                "outputs":[{"name":"f"},{"name":"g1"}],
                "constraints":[{"output":"g1","upper":0}]}"#,
        )
        .unwrap();
        let p = resolve_problem(None, None, Some(&decl), &Value::Null).unwrap();
        assert_eq!(p.roles("w").unwrap().constraints[0].index, 1);
        let bad: ProblemDecl = serde_json::from_str(
            r#"{"inputs":[{"name":"a","lower":0,"upper":1}],
                "outputs":[{"name":"f"}],
                "constraints":[{"output":"g1","upper":0}]}"#,
        )
        .unwrap();
        let m = resolve_problem(None, None, Some(&bad), &Value::Null).unwrap_err();
        assert!(
            m.contains("the worker's problem")
                && m.contains("'g1'")
                && m.contains("its outputs: f"),
            "{m}"
        );
        let typo = serde_json::from_str::<ProblemDecl>(
            r#"{"constraints":[{"output":"g1","upper":0,"bound":1}]}"#,
        )
        .unwrap_err()
        .to_string();
        assert!(typo.contains("bound"), "{typo}");
    }
}
