//! Rust SDK plugins through the host, with and without the ABI 1.1 methods: testfns implements
//! neither (the host loops, as for a 1.0 plugin); the microgrid implements both (its replicates
//! run in SIMD lanes, its traces come from the traced simulation). The microgrid's answers are
//! compared with its model called directly (its rlib is a dev-dependency of this crate only).

mod common;

use krigopt_evaluators::plugin::{self, LoadOptions};
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory, Job};
use krigopt_microgrid::Config;

fn jobs_of<'a>(specs: &'a [(Vec<f64>, u64)]) -> Vec<Job<'a>> {
    specs
        .iter()
        .enumerate()
        .map(|(r, (x, seed))| Job {
            x,
            seed: *seed,
            ctx: EvalContext {
                trial: 1,
                replicate: r as u32,
            },
        })
        .collect()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn an_sdk_plugin_without_the_new_methods_behaves_as_1_0() {
    let lib = plugin::load(&common::testfns_cdylib(false)).unwrap();
    assert_eq!(lib.info().abi_minor, 1);
    assert!(lib.info().entries_1_1().is_empty());
    let factory = lib.factory(r#"{"function":"hartmann6"}"#).unwrap();
    assert!(!factory.native_batch());
    assert!(EvaluatorFactory::problem(&factory).traces.is_empty());
    let mut e = factory.create().unwrap();
    let specs: Vec<(Vec<f64>, u64)> = (0..5)
        .map(|k| {
            (
                (0..6).map(|i| ((k * 7 + i) % 10) as f64 / 10.0).collect(),
                k as u64,
            )
        })
        .collect();
    let batch = e.evaluate_batch(&jobs_of(&specs));
    for ((x, _), r) in specs.iter().zip(&batch) {
        let want = krigopt_functions::hartmann6(x);
        assert_eq!(r, &Ok(vec![want]));
    }
    assert!(
        matches!(e.trace(&specs[0].0, 0, 1), Err(EvalError::Failed(m)) if m.contains("records no traces"))
    );
}

const PID: &str = r#"{"controller":"pid","t_end":30,"t_cost":5}"#;

#[test]
fn microgrid_batch_is_bit_identical_to_single_calls_and_to_the_lanes() {
    let lib = plugin::load(&common::microgrid_cdylib(false)).unwrap();
    assert_eq!(lib.info().entries_1_1(), ["evaluate_batch", "trace"]);
    let factory = lib.factory(PID).unwrap();
    assert!(factory.native_batch());
    let mut e = factory.create().unwrap();
    assert!(e.native_batch());
    let cfg = Config::from_json_str(PID).unwrap();
    let x = vec![3.712, 1.391, 0.333];
    // A trial's ten replicates (seeds as the engine derives them, any u64 will do).
    let seeds: Vec<u64> = (0..10u64).map(|r| 0x9E37_79B9 ^ (r << 32) ^ r).collect();
    let specs: Vec<(Vec<f64>, u64)> = seeds.iter().map(|&s| (x.clone(), s)).collect();
    let batch = e.evaluate_batch(&jobs_of(&specs));
    let lanes = krigopt_microgrid::simulate_many(&cfg, &x, &seeds).unwrap();
    for (k, r) in batch.iter().enumerate() {
        let y = r.as_ref().unwrap();
        let single = e.evaluate(&x, seeds[k]).unwrap();
        assert_eq!(
            bits(y),
            bits(&single),
            "replicate {k}: batch vs single call"
        );
        assert_eq!(
            bits(y),
            bits(&lanes[k].to_array()),
            "replicate {k}: batch vs lanes"
        );
        let direct = krigopt_microgrid::simulate(&cfg, &x, seeds[k]).unwrap();
        assert_eq!(
            bits(y),
            bits(&direct.to_array()),
            "replicate {k}: batch vs simulate"
        );
    }
    assert_ne!(
        batch[0], batch[1],
        "the replicates differ: the seeds reach the lanes"
    );
}

#[test]
fn microgrid_batch_with_a_failing_job_fails_that_job_only() {
    let fopid = r#"{"t_end":20,"t_cost":5}"#;
    let lib = plugin::load(&common::microgrid_cdylib(false)).unwrap();
    let mut e = lib.factory(fopid).unwrap().create().unwrap();
    let good = vec![1.2, 0.8, 0.3, 0.9, 0.7];
    // An order outside [0, 2]: the model has no value there.
    let bad = vec![1.0, 1.0, 1.0, 2.5, 0.5];
    let specs = vec![
        (good.clone(), 1u64),
        (bad.clone(), 2),
        (good.clone(), 3),
        (good.clone(), 4),
    ];
    let batch = e.evaluate_batch(&jobs_of(&specs));
    let single_err = e.evaluate(&bad, 2).unwrap_err();
    match (&batch[1], &single_err) {
        (Err(EvalError::Failed(m)), EvalError::Failed(s)) => {
            assert_eq!(m, s);
            assert!(m.contains("lambda") || m.contains("order"), "{m}");
        }
        other => panic!("expected the bad job to fail as a single call does: {other:?}"),
    }
    let cfg = Config::from_json_str(fopid).unwrap();
    for k in [0usize, 2, 3] {
        let want = krigopt_microgrid::simulate(&cfg, &good, specs[k].1)
            .unwrap()
            .to_array();
        assert_eq!(bits(batch[k].as_ref().unwrap()), bits(&want), "job {k}");
    }
}

#[test]
fn microgrid_trace_has_the_declared_columns_and_agrees_with_simulate_traced() {
    let lib = plugin::load(&common::microgrid_cdylib(false)).unwrap();
    let factory = lib.factory(PID).unwrap();
    let problem = EvaluatorFactory::problem(&factory).clone();
    let declared: Vec<&str> = problem.traces.iter().map(|t| t.name.as_str()).collect();
    let listed: Vec<&str> = krigopt_microgrid::TRACE_COLUMNS
        .iter()
        .map(|c| c.0)
        .collect();
    assert_eq!(declared, listed);
    assert_eq!(problem.traces[1].unit.as_deref(), Some("Hz"));
    let mut e = factory.create().unwrap();
    let x = [3.712, 1.391, 0.333];
    let t = e.trace(&x, 77, 10).unwrap();
    let names: Vec<&str> = t.columns.iter().map(|c| c.spec.name.as_str()).collect();
    assert_eq!(names, declared);
    assert!(t.columns.iter().all(|c| c.values.len() == t.len()));
    let cfg = Config::from_json_str(PID).unwrap();
    let want = krigopt_microgrid::simulate_traced(&cfg, &x, 77, 10).unwrap();
    // 30 s at 0.01 s, every 10th step from t = 0: 301 samples.
    assert_eq!(t.len(), 301);
    assert_eq!(t.column("t").unwrap(), want.t.as_slice());
    assert_eq!(t.column("df").unwrap(), want.df.as_slice());
    assert_eq!(t.column("u").unwrap(), want.u.as_slice());
    assert_eq!(t.column("p_fc").unwrap(), want.p_fc.as_slice());
    assert_eq!(t.column("p_deg").unwrap(), want.p_deg.as_slice());
    assert_eq!(t.column("p_fess").unwrap(), want.p_fess.as_slice());
    assert_eq!(t.column("p_bess").unwrap(), want.p_bess.as_slice());
    assert_eq!(t.column("switch").unwrap(), want.switch_on.as_slice());
    assert_eq!(t.column("p_l").unwrap(), want.p_l.as_slice());
    assert_eq!(t.outputs.as_deref(), Some(&want.outputs.to_array()[..]));
    assert_eq!(
        t.outputs.as_deref(),
        Some(&e.evaluate(&x, 77).unwrap()[..]),
        "a traced evaluation gives evaluate's outputs"
    );
    assert!(matches!(e.trace(&x, 77, 0), Err(EvalError::Failed(_))));

    // Loaded as ABI 1.0 the microgrid has neither batch nor traces, and the same values.
    let lib0 = plugin::load_with(
        &common::microgrid_cdylib(false),
        LoadOptions { abi_minor: 0 },
    )
    .unwrap();
    assert!(lib0.info().entries_1_1().is_empty());
    let f0 = lib0.factory(PID).unwrap();
    assert!(EvaluatorFactory::problem(&f0).traces.is_empty() && !f0.native_batch());
    let mut e0 = f0.create().unwrap();
    assert_eq!(e0.evaluate(&x, 77).unwrap(), e.evaluate(&x, 77).unwrap());
    assert!(e0.trace(&x, 77, 10).is_err());
}
