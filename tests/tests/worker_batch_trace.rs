//! `krigopt worker --plugin X` forwards what the plugin offers (ABI 1.1): driven through the
//! process host as `run --isolate` drives it, the microgrid's batch and traces come back over
//! the exec protocol bit for bit equal to the plugin loaded in-process.

use krigopt_evaluators::plugin;
use krigopt_evaluators::process::{ExecConfig, ExecFactory};
use krigopt_evaluators::{EvalContext, EvaluatorFactory, Job};
use krigopt_tests::{krigopt_bin, path_str, plugin_cdylib};
use serde_json::json;

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn worker_forwards_the_microgrid_batch_and_traces() {
    let so = plugin_cdylib("krigopt-microgrid");
    let options = json!({"controller": "pid", "t_end": 20, "t_cost": 5});
    let mut cfg = ExecConfig::new(format!(
        "exec '{}' worker --plugin '{}'",
        krigopt_bin().display(),
        path_str(&so)
    ));
    cfg.options = options.clone();
    let exec = ExecFactory::start(cfg).expect("start krigopt worker");
    let direct = plugin::factory(path_str(&so), &options.to_string()).unwrap();
    assert!(
        exec.native_batch(),
        "the worker declares capabilities.batch"
    );
    assert_eq!(
        exec.problem().traces,
        EvaluatorFactory::problem(&direct).traces,
        "the worker declares the plugin's traces"
    );
    assert_eq!(exec.problem().traces.len(), 13);

    let mut remote = exec.create().unwrap();
    let mut local = direct.create().unwrap();
    let x = [3.712, 1.391, 0.333];
    let bad = [f64::NAN, 1.0, 1.0];
    let mut jobs: Vec<Job<'_>> = (0..10u32)
        .map(|r| Job {
            x: &x,
            seed: 1000 + u64::from(r),
            ctx: EvalContext {
                trial: 4,
                replicate: r,
            },
        })
        .collect();
    jobs.push(Job {
        x: &bad,
        seed: 1,
        ctx: EvalContext {
            trial: 5,
            replicate: 0,
        },
    });
    let over_the_pipe = remote.evaluate_batch(&jobs);
    let in_process = local.evaluate_batch(&jobs);
    assert_eq!(over_the_pipe.len(), jobs.len());
    for (k, (a, b)) in over_the_pipe.iter().zip(&in_process).enumerate().take(10) {
        assert_eq!(
            bits(a.as_ref().unwrap()),
            bits(b.as_ref().unwrap()),
            "job {k}"
        );
    }
    let msg = |r: &Result<Vec<f64>, krigopt_evaluators::EvalError>| match r {
        Err(e) => e.to_string(),
        Ok(v) => panic!("the job with a NaN input succeeded: {v:?}"),
    };
    assert_eq!(msg(&over_the_pipe[10]), msg(&in_process[10]));

    let t_remote = remote.trace(&x, 1003, 10).unwrap();
    let t_local = local.trace(&x, 1003, 10).unwrap();
    assert_eq!(t_remote.len(), 201);
    for (a, b) in t_remote.columns.iter().zip(&t_local.columns) {
        assert_eq!(a.spec, b.spec);
        assert_eq!(bits(&a.values), bits(&b.values), "column {}", a.spec.name);
    }
    assert_eq!(
        t_remote.outputs.as_deref().map(bits),
        t_local.outputs.as_deref().map(bits)
    );
    assert_eq!(
        t_remote.outputs.as_deref().map(bits),
        Some(bits(over_the_pipe[3].as_ref().unwrap())),
        "a trace's outputs are its evaluation's"
    );
}
