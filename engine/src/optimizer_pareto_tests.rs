//! Several objectives in the optimizer: the archive is the front of every told trial, the
//! ParEGO weights are drawn from the run's RNG (a checkpoint resumes the stream bit for bit),
//! and bad configurations are refused by name.

use super::*;
use crate::pareto::dominates;
use crate::strategy::candidate::CandidateSettings;
use krigopt_evaluators::builtin::functions::branin_currin;
use krigopt_evaluators::roles::OutputRoles;
use std::path::Path;

fn roles() -> OutputRoles {
    let outputs: Vec<String> = ["branin", "currin", "note"].map(String::from).to_vec();
    OutputRoles::resolve(&outputs, &["branin".into(), "currin".into()], &[], "test").unwrap()
}

fn config(strategy: StrategyConfig, budget: usize) -> OptimizerConfig {
    OptimizerConfig {
        roles: roles(),
        reference: Some(vec![18.0, 6.0]),
        ..OptimizerConfig::new(strategy, 6, Some(budget), 11)
    }
}

fn optimizer(strategy: StrategyConfig, budget: usize) -> Optimizer {
    let space = Space::from_bounds(&[(0.0, 1.0); 2]).unwrap();
    Optimizer::new(space, config(strategy, budget)).unwrap()
}

fn candidate() -> StrategyConfig {
    StrategyConfig::Candidate(CandidateSettings::default())
}

fn ei_candidate() -> StrategyConfig {
    StrategyConfig::EiCandidate {
        ei: Default::default(),
        candidate: CandidateSettings::default(),
    }
}

/// Asks and tells one trial at a time until `stop` trials are told.
fn drive(opt: &mut Optimizer, stop: usize) {
    while opt.evaluations() < stop {
        let asked = opt.ask(1);
        let Some(a) = asked.first() else { break };
        let [b, c] = branin_currin(&a.x);
        opt.tell(a.trial, Outcome::Outputs(vec![b, c, 0.0]))
            .unwrap();
    }
}

#[test]
fn the_archive_is_the_front_of_the_told_trials() {
    let mut opt = optimizer(candidate(), 30);
    drive(&mut opt, 30);
    let told: Vec<(u64, Vec<f64>)> = opt
        .trials()
        .iter()
        .map(|t| (t.id, t.outputs[..2].to_vec()))
        .collect();
    let brute: Vec<u64> = told
        .iter()
        .filter(|(_, p)| !told.iter().any(|(_, q)| dominates(q, p)))
        .map(|(t, _)| *t)
        .collect();
    assert_eq!(opt.pareto().unwrap().trials(), brute);
    // best: the front's member lowest in the first objective.
    let b = opt.best().unwrap();
    let lowest = told
        .iter()
        .filter(|(t, _)| brute.contains(t))
        .min_by(|a, b| a.1[0].total_cmp(&b.1[0]))
        .unwrap();
    assert_eq!(b.id, lowest.0);
    // Every adaptive proposal records the weights it was scored with, from Knowles's lattice.
    let lattice = crate::pareto::lattice_weights(2);
    for t in opt.trials().iter().filter(|t| t.origin == Origin::Strategy) {
        let d: serde_json::Value = serde_json::from_str(&t.diagnostics).unwrap();
        let w: Vec<f64> = serde_json::from_value(d["parego_weights"].clone()).unwrap();
        assert!(lattice.contains(&w), "trial {}: {w:?}", t.id);
    }
}

#[test]
fn a_checkpoint_resumes_the_multi_objective_run_bit_for_bit() {
    for strategy in [
        candidate(),
        StrategyConfig::Ei(Default::default()),
        ei_candidate(),
    ] {
        let mut full = optimizer(strategy.clone(), 24);
        drive(&mut full, 24);
        let mut first = optimizer(strategy.clone(), 24);
        drive(&mut first, 13);
        let bytes = crate::checkpoint::encode(&first).unwrap();
        let mut resumed: Optimizer = crate::checkpoint::decode(&bytes, Path::new("c.bin")).unwrap();
        assert_eq!(resumed.pareto(), first.pareto());
        drive(&mut resumed, 24);
        let key = |o: &Optimizer| -> Vec<Vec<u64>> {
            o.trials()
                .iter()
                .map(|t| t.x.iter().map(|v| v.to_bits()).collect())
                .collect()
        };
        assert_eq!(key(&resumed), key(&full), "{}", strategy.name());
        assert_eq!(resumed.pareto(), full.pareto());
    }
}

/// `ei-candidate` hands its steps to EI and the candidate strategy in turn, EI first: the
/// journal's diagnostics of the adaptive trials alternate between EI's (an `acquisition`
/// value) and the candidate strategy's (a `sigma_scale`), each with the step's ParEGO weights.
/// The candidate part's local phase is off with several objectives, as for `candidate`.
#[test]
fn ei_candidate_alternates_its_two_strategies_ei_first() {
    let mut opt = optimizer(ei_candidate(), 20);
    drive(&mut opt, 20);
    let adaptive: Vec<serde_json::Value> = opt
        .trials()
        .iter()
        .filter(|t| t.origin == Origin::Strategy)
        .map(|t| serde_json::from_str(&t.diagnostics).unwrap())
        .collect();
    assert_eq!(adaptive.len(), 14);
    for (i, d) in adaptive.iter().enumerate() {
        let ei = d.get("acquisition").is_some();
        let cand = d.get("sigma_scale").is_some();
        assert_eq!((ei, cand), (i % 2 == 0, i % 2 == 1), "step {i}: {d}");
        assert!(d.get("local_radius").is_none(), "step {i}: {d}");
        assert!(d.get("parego_weights").is_some(), "step {i}: {d}");
    }
}

#[test]
fn bad_configurations_and_single_values_are_refused_by_name() {
    let space = || Space::from_bounds(&[(0.0, 1.0); 2]).unwrap();
    let e =
        Optimizer::new(space(), config(StrategyConfig::Ga(Default::default()), 30)).unwrap_err();
    assert!(
        e.to_string().contains("GA") && e.to_string().contains("branin, currin"),
        "{e}"
    );
    let mut c = config(candidate(), 30);
    c.reference = Some(vec![18.0]);
    let e = Optimizer::new(space(), c).unwrap_err();
    assert!(
        e.to_string().contains("1 values given for 2 objectives"),
        "{e}"
    );
    let mut c = config(candidate(), 30);
    c.roles = OutputRoles::default();
    let e = Optimizer::new(space(), c).unwrap_err();
    assert!(e.to_string().contains("needs several objectives"), "{e}");
    // A lone value cannot be a multi-objective result.
    let mut opt = optimizer(candidate(), 30);
    let a = opt.ask(1);
    opt.tell(a[0].trial, Outcome::Value(1.0)).unwrap();
    match &opt.trial(a[0].trial).unwrap().status {
        Status::Failed { message } => {
            assert!(
                message.contains("2 objectives (branin, currin)"),
                "{message}"
            )
        }
        s => panic!("{s:?}"),
    }
    assert!(opt.pareto().unwrap().is_empty());
}

/// Constraints with several objectives: the archive is the front of the feasible trials only,
/// `best` is feasible, and the strategies' constraint models (which get every trial's
/// constraint values beside its ParEGO scalar) keep the adaptive proposals mostly feasible.
#[test]
fn with_constraints_the_front_holds_feasible_trials_and_proposals_stay_feasible() {
    // BraninCurrin with `slack = 0.5 - x0 <= 0`: the right half of the square is feasible, and
    // the unconstrained front lies left of it.
    let outputs: Vec<String> = ["branin", "currin", "slack"].map(String::from).to_vec();
    let limit = krigopt_evaluators::roles::ConstraintSpec {
        output: "slack".into(),
        lower: None,
        upper: Some(0.0),
    };
    for strategy in [candidate(), StrategyConfig::Ei(Default::default())] {
        let mut c = config(strategy.clone(), 30);
        c.roles = OutputRoles::resolve(
            &outputs,
            &["branin".into(), "currin".into()],
            std::slice::from_ref(&limit),
            "test",
        )
        .unwrap();
        let space = Space::from_bounds(&[(0.0, 1.0); 2]).unwrap();
        let mut opt = Optimizer::new(space, c).unwrap();
        while opt.evaluations() < 30 {
            let asked = opt.ask(1);
            let Some(a) = asked.first() else { break };
            let [b, cu] = branin_currin(&a.x);
            opt.tell(a.trial, Outcome::Outputs(vec![b, cu, 0.5 - a.x[0]]))
                .unwrap();
        }
        let feasible: Vec<(u64, Vec<f64>)> = opt
            .trials()
            .iter()
            .filter(|t| t.x[0] >= 0.5)
            .map(|t| (t.id, t.outputs[..2].to_vec()))
            .collect();
        let brute: Vec<u64> = feasible
            .iter()
            .filter(|(_, p)| !feasible.iter().any(|(_, q)| dominates(q, p)))
            .map(|(t, _)| *t)
            .collect();
        assert!(!brute.is_empty(), "{}", strategy.name());
        assert_eq!(opt.pareto().unwrap().trials(), brute, "{}", strategy.name());
        let best = opt.best().unwrap();
        assert!(best.x[0] >= 0.5 && opt.is_feasible(best.id), "{best:?}");
        // Without the constraint values beside the scalars (measured by withholding them: 0
        // of 24 candidate-strategy proposals feasible) the search follows the scalar into the
        // infeasible half; with them every one was feasible.
        let adaptive: Vec<bool> = opt
            .trials()
            .iter()
            .filter(|t| t.origin == Origin::Strategy)
            .map(|t| t.x[0] >= 0.5)
            .collect();
        let share = adaptive.iter().filter(|&&f| f).count() as f64 / adaptive.len() as f64;
        assert!(
            share >= 0.7,
            "{}: {share} of {} adaptive proposals feasible",
            strategy.name(),
            adaptive.len()
        );
    }
}

/// With several objectives the measured variances (those of the first objective) do not reach
/// the scalarised model: under the nugget mode `replicates` a run told huge variances proposes
/// what a run told none proposes. With one objective the same variances change the proposals,
/// so the comparison can tell the difference.
#[test]
fn measured_variances_do_not_enter_the_scalarised_model() {
    use crate::settings::nugget::NuggetMode;
    use crate::strategy::ei::EiSettings;
    use crate::strategy::surrogate::SurrogateSettings;
    let ei = StrategyConfig::Ei(EiSettings {
        surrogate: NuggetMode::Replicates.apply(SurrogateSettings::default()),
        ..EiSettings::default()
    });
    let proposals = |roles: OutputRoles, y_var: Option<f64>| {
        let space = Space::from_bounds(&[(0.0, 1.0); 2]).unwrap();
        let reference = (roles.objectives.len() > 1).then(|| vec![18.0, 6.0]);
        let config = OptimizerConfig {
            roles,
            reference,
            ..OptimizerConfig::new(ei.clone(), 6, Some(14), 11)
        };
        let mut opt = Optimizer::new(space, config).unwrap();
        let mut xs = Vec::new();
        while opt.evaluations() < 14 {
            let a = opt.ask(1).remove(0);
            let [b, c] = branin_currin(&a.x);
            // Varying per trial, as measured variances are.
            let v = y_var.map(|v| v * (1.0 + (a.trial % 3) as f64));
            opt.tell_with_variance(a.trial, Outcome::Outputs(vec![b, c, 0.0]), v)
                .unwrap();
            xs.push(a.x);
        }
        xs
    };
    assert_eq!(
        proposals(roles(), Some(50.0)),
        proposals(roles(), None),
        "several objectives"
    );
    let outputs: Vec<String> = ["branin", "currin", "note"].map(String::from).to_vec();
    let one = OutputRoles::resolve(&outputs, &["branin".into()], &[], "test").unwrap();
    assert_ne!(
        proposals(one.clone(), Some(50.0)),
        proposals(one, None),
        "one objective: the variances are used"
    );
}
