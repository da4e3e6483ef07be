//! The problem of an exec run (the worker's declaration, else the user's configuration), the
//! check that every worker of a pool declares the same one, and the mapping of `evaluate`
//! results onto the problem's outputs (shared with `oneshot`).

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

/// The worker's declared inputs, their typing keys read, checked as a box (names, bounds).
fn declared_inputs(declared: Option<&ProblemDecl>) -> Result<Option<Vec<Input>>, String> {
    let Some(v) = declared.and_then(|d| d.inputs.as_ref()) else {
        return Ok(None);
    };
    let inputs: Vec<Input> = v
        .iter()
        .enumerate()
        .map(|(k, i)| i.to_input(&format!("the worker's inputs[{k}] ({})", i.name)))
        .collect::<Result<_, _>>()?;
    check_inputs(&inputs, "the worker")?;
    Ok(Some(inputs))
}

/// The problem of an exec run. The worker's declaration, when it gives inputs, is the
/// problem, as a plugin's `describe` is: the user's `[[problem.inputs]]` entries then refine
/// it (narrower bounds, a fixed value, a type or scale the declaration permits), and that
/// refinement is the host's, done on the declared problem by name for every kind of evaluator
/// (the engine's `settings::problem::space`), so it is not repeated here and `user_inputs`
/// are not compared with the declaration. `user_inputs` are the problem only when the worker
/// declares none. Outputs default to `["y"]`.
pub fn resolve_problem(
    user_inputs: Option<&[Input]>,
    user_outputs: Option<&[String]>,
    declared: Option<&ProblemDecl>,
    options: &Value,
) -> Result<Problem, String> {
    let inputs = match (declared_inputs(declared)?, user_inputs) {
        (Some(w), _) => w,
        (None, Some(u)) => {
            check_inputs(u, "the configuration's [problem]")?;
            u.to_vec()
        }
        (None, None) => {
            return Err(
                "the worker declares no inputs in its initialize result and the \
                        configuration has no [problem] inputs: declare them in one place"
                    .into(),
            )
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

/// Checks that another worker of the pool (a second one, or one restarted after a crash)
/// declares the run's inputs: the same names, boxes and typing in the same order, or none
/// (then the run's inputs came from the configuration). Unlike the user's entries, a worker
/// may not narrow the problem: the points already asked were asked of the first one's.
pub fn check_same_inputs(run: &[Input], declared: Option<&ProblemDecl>) -> Result<(), String> {
    let Some(w) = declared_inputs(declared)? else {
        return Ok(());
    };
    if w.len() != run.len() {
        return Err(format!(
            "the worker declares {} inputs ({}) but the run's problem has {} ({})",
            w.len(),
            names(&w),
            run.len(),
            names(run)
        ));
    }
    for (k, (a, b)) in w.iter().zip(run).enumerate() {
        let same = a.name == b.name
            && same_bound(a.lower, b.lower)
            && same_bound(a.upper, b.upper)
            && (a.kind, a.scale, &a.levels, a.fixed) == (b.kind, b.scale, &b.levels, b.fixed);
        if !same {
            return Err(format!(
                "input {k}: the worker declares {}, the run's problem has {}",
                describe(a),
                describe(b)
            ));
        }
    }
    Ok(())
}

/// An input as its declaration reads (`"order" in [1, 8], type = integer`), for messages.
fn describe(i: &Input) -> String {
    let mut s = format!("{:?} in [{}, {}]", i.name, i.lower, i.upper);
    if let Some(k) = i.kind {
        s.push_str(&format!(", type = {}", k.name()));
    }
    if let Some(sc) = i.scale {
        s.push_str(&format!(", scale = {}", sc.name()));
    }
    if let Some(l) = &i.levels {
        s.push_str(&format!(", levels = {l:?}"));
    }
    if let Some(f) = i.fixed {
        s.push_str(&format!(", fixed = {f}"));
    }
    s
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

    fn decl(inputs: &str) -> ProblemDecl {
        serde_json::from_str(&format!(r#"{{"inputs":{inputs}}}"#)).unwrap()
    }

    #[test]
    fn the_workers_declaration_is_the_problem_and_the_configuration_a_fallback() {
        let w = decl(
            r#"[{"name":"n","lower":1,"upper":8,"type":"integer"},{"name":"g","lower":0,"upper":1}]"#,
        );
        // The user's (narrower, fewer) inputs do not replace or contradict a declaration.
        let narrower = [Input::bounded("n", 2.0, 5.0)];
        let p = resolve_problem(Some(&narrower), None, Some(&w), &Value::Null).unwrap();
        assert_eq!(p.inputs[0].kind, Some(crate::InputType::Integer));
        assert_eq!((p.inputs[0].lower, p.inputs[0].upper), (1.0, 8.0));
        assert_eq!(p.inputs.len(), 2);
        // Without a declaration they are the problem, checked as a box.
        let p = resolve_problem(Some(&narrower), None, None, &Value::Null).unwrap();
        assert_eq!(p.inputs, narrower);
        let bad = [Input::bounded("n", 5.0, 2.0)];
        let m = resolve_problem(Some(&bad), None, None, &Value::Null).unwrap_err();
        assert!(m.contains("configuration") && m.contains("[5, 2]"), "{m}");
    }

    #[test]
    fn every_worker_of_a_pool_must_declare_the_same_inputs() {
        let first = decl(
            r#"[{"name":"n","lower":1,"upper":8,"type":"integer"},{"name":"g","lower":0,"upper":1}]"#,
        );
        let run = resolve_problem(None, None, Some(&first), &Value::Null)
            .unwrap()
            .inputs;
        assert_eq!(check_same_inputs(&run, Some(&first)), Ok(()));
        // A worker that declares nothing follows the run's problem.
        assert_eq!(check_same_inputs(&run, None), Ok(()));
        for (other, needle) in [
            (
                r#"[{"name":"n","lower":1,"upper":8},{"name":"g","lower":0,"upper":1}]"#,
                r#"input 0: the worker declares "n" in [1, 8], the run's problem has "n" in [1, 8], type = integer"#,
            ),
            (
                r#"[{"name":"n","lower":1,"upper":8,"type":"integer"},{"name":"g","lower":0,"upper":2}]"#,
                r#"input 1: the worker declares "g" in [0, 2]"#,
            ),
            (
                r#"[{"name":"n","lower":1,"upper":8,"type":"integer"}]"#,
                "declares 1 inputs (n) but the run's problem has 2 (n, g)",
            ),
        ] {
            let m = check_same_inputs(&run, Some(&decl(other))).unwrap_err();
            assert!(m.contains(needle), "{m}");
        }
    }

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
