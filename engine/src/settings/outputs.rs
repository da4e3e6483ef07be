//! Output roles as a configuration file writes them (`objectives = [...]` and
//! `[[problem.constraints]]` in `[problem]`), resolved against what the evaluator declares
//! (docs/design.md, "Problem model"; the types are `krigopt_evaluators::roles`).
//!
//! The user's declaration replaces the evaluator's, each part on its own: `objectives` given
//! in the file replaces the evaluator's objectives, a `[[problem.constraints]]` list replaces
//! its constraints; what the file leaves out the evaluator's declaration supplies.

use super::file::ProblemTable;
use super::SettingsError;
use krigopt_evaluators::roles::OutputRoles;
use krigopt_evaluators::Problem;

/// The roles of `problem`'s outputs, refined by the configuration's `[problem]` table. `at`
/// names the file for messages.
pub fn roles_of(
    problem: &Problem,
    user: Option<&ProblemTable>,
    at: &str,
) -> Result<OutputRoles, SettingsError> {
    let user_objectives = user.and_then(|p| p.objectives.as_deref());
    let user_constraints = user.map(|p| p.constraints.as_slice()).unwrap_or_default();
    let (objectives, constraints, whose) = match (user_objectives, user_constraints.is_empty()) {
        (None, true) => (
            problem.objectives.as_slice(),
            problem.constraints.as_slice(),
            "the evaluator's declaration",
        ),
        (o, _) => (
            o.unwrap_or(problem.objectives.as_slice()),
            if user_constraints.is_empty() {
                problem.constraints.as_slice()
            } else {
                user_constraints
            },
            at,
        ),
    };
    OutputRoles::resolve(&problem.outputs, objectives, constraints, whose).map_err(SettingsError)
}

/// The roles of a problem with no evaluator behind it (`serve --space`): the `[problem]`
/// table's `outputs` (none declared: the objective alone, unnamed), objectives and
/// constraints.
pub fn roles_of_table(
    table: Option<&ProblemTable>,
    at: &str,
) -> Result<OutputRoles, SettingsError> {
    let Some(t) = table else {
        return Ok(OutputRoles::default());
    };
    if t.outputs.is_empty() && t.objectives.is_none() && t.constraints.is_empty() {
        return Ok(OutputRoles::default());
    }
    OutputRoles::resolve(
        &t.outputs,
        t.objectives.as_deref().unwrap_or_default(),
        &t.constraints,
        at,
    )
    .map_err(SettingsError)
}

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_evaluators::roles::ConstraintSpec;
    use krigopt_evaluators::{Input, RunDefaults};

    fn problem(declared: Vec<ConstraintSpec>) -> Problem {
        Problem {
            inputs: vec![Input::bounded("a", 0.0, 1.0)],
            outputs: ["J", "ise", "unstable"].map(String::from).to_vec(),
            stochastic: false,
            run_defaults: RunDefaults::default(),
            config: serde_json::Value::Null,
            traces: Vec::new(),
            objectives: Vec::new(),
            constraints: declared,
        }
    }

    fn upper(output: &str, u: f64) -> ConstraintSpec {
        ConstraintSpec {
            output: output.into(),
            upper: Some(u),
            lower: None,
        }
    }

    #[test]
    fn the_file_replaces_the_evaluators_declaration_part_by_part() {
        let p = problem(vec![upper("unstable", 0.0)]);
        let r = roles_of(&p, None, "c.toml").unwrap();
        assert_eq!((r.objectives.clone(), r.constraints[0].index), (vec![0], 2));
        let table = ProblemTable {
            objectives: Some(vec!["ise".into()]),
            ..ProblemTable::default()
        };
        let r = roles_of(&p, Some(&table), "c.toml").unwrap();
        assert_eq!(r.objective(), 1);
        assert_eq!(r.constraints.len(), 1, "the declared constraint stays");
        let table = ProblemTable {
            constraints: vec![upper("ise", 3.0)],
            ..ProblemTable::default()
        };
        let r = roles_of(&p, Some(&table), "c.toml").unwrap();
        assert_eq!(r.constraints.len(), 1);
        assert_eq!(r.constraints[0].output, "ise");
    }

    #[test]
    fn bad_entries_name_the_file_output_and_key() {
        let p = problem(Vec::new());
        let table = ProblemTable {
            constraints: vec![upper("isdco", 0.0)],
            ..ProblemTable::default()
        };
        let m = roles_of(&p, Some(&table), "c.toml [problem]")
            .unwrap_err()
            .0;
        assert!(
            m.contains("c.toml [problem]") && m.contains("'isdco'") && m.contains("J, ise"),
            "{m}"
        );
        let m = roles_of_table(
            Some(&ProblemTable {
                constraints: vec![upper("g1", 0.0)],
                ..ProblemTable::default()
            }),
            "space.toml [problem]",
        )
        .unwrap_err()
        .0;
        assert!(m.contains("'g1'") && m.contains("outputs = [...]"), "{m}");
    }
}
