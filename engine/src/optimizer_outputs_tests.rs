//! The optimizer keeps every declared output of a result and fails a result that lacks a
//! constraint output, through tell, tell_new and a checkpoint round trip.

use super::*;
use krigopt_evaluators::roles::{ConstraintSpec, OutputRoles};
use std::path::Path;

fn constrained() -> OutputRoles {
    let outputs: Vec<String> = ["f", "g1", "note"].map(String::from).to_vec();
    let c = ConstraintSpec {
        output: "g1".into(),
        lower: None,
        upper: Some(0.0),
    };
    OutputRoles::resolve(&outputs, &[], &[c], "test").unwrap()
}

fn optimizer(roles: OutputRoles) -> Optimizer {
    let space = Space::from_bounds(&[(0.0, 1.0); 2]).unwrap();
    let config = OptimizerConfig {
        roles,
        ..OptimizerConfig::new(StrategyConfig::Random, 4, Some(10), 5)
    };
    Optimizer::new(space, config).unwrap()
}

#[test]
fn outputs_are_kept_in_declared_order_and_survive_a_checkpoint() {
    let mut opt = optimizer(constrained());
    let asked = opt.ask(3);
    opt.tell(asked[0].trial, Outcome::Outputs(vec![1.5, -0.25, f64::NAN]))
        .unwrap();
    // A missing constraint output fails the trial, naming the output.
    opt.tell(asked[1].trial, Outcome::Outputs(vec![0.5, f64::NAN, 1.0]))
        .unwrap();
    // Only the objective told: the constraint is missing too.
    opt.tell(asked[2].trial, Outcome::Value(0.1)).unwrap();
    let t = opt.trial(asked[0].trial).unwrap();
    assert_eq!(t.status, Status::Ok { y: 1.5 });
    assert_eq!(t.outputs[..2], [1.5, -0.25]);
    assert!(t.outputs[2].is_nan(), "a plain observation may be missing");
    for k in [1, 2] {
        match &opt.trial(asked[k].trial).unwrap().status {
            Status::Failed { message } => {
                assert!(message.contains("'g1'"), "{message}")
            }
            s => panic!("trial {k}: {s:?}"),
        }
    }
    assert!(opt.trial(asked[1].trial).unwrap().outputs.is_empty());
    let bytes = crate::checkpoint::encode(&opt).unwrap();
    let back: Optimizer = crate::checkpoint::decode(&bytes, Path::new("c.bin")).unwrap();
    assert_eq!(back.trial(0).unwrap().outputs[1], -0.25);
    assert_eq!(back.config().roles, constrained());
    assert_eq!(crate::checkpoint::encode(&back).unwrap(), bytes);
}

#[test]
fn a_named_objective_is_the_told_y() {
    let outputs: Vec<String> = ["J", "ise"].map(String::from).to_vec();
    let roles = OutputRoles::resolve(&outputs, &["ise".into()], &[], "test").unwrap();
    let mut opt = optimizer(roles);
    let a = opt.ask(1);
    opt.tell(a[0].trial, Outcome::Outputs(vec![7.0, 0.25]))
        .unwrap();
    assert_eq!(opt.trial(0).unwrap().status, Status::Ok { y: 0.25 });
    let w = opt
        .tell_new(&[0.5, 0.5], Outcome::Outputs(vec![1.0, f64::INFINITY]))
        .unwrap();
    match &opt.trial(w).unwrap().status {
        Status::Failed { message } => assert!(message.contains("'ise'"), "{message}"),
        s => panic!("{s:?}"),
    }
}

#[test]
fn without_roles_the_trials_are_those_of_before() {
    // Telling every output or the objective alone proposes the same points.
    let run = |all: bool| {
        let mut opt = optimizer(OutputRoles::default());
        let mut xs = Vec::new();
        for _ in 0..10 {
            for a in opt.ask(1) {
                let y = a.x[0] * a.x[0] + a.x[1];
                let o = match all {
                    true => Outcome::Outputs(vec![y]),
                    false => Outcome::Value(y),
                };
                opt.tell(a.trial, o).unwrap();
                xs.push(a.x);
            }
        }
        xs
    };
    assert_eq!(run(true), run(false));
}
