//! The optional exec methods through the process host (docs/protocol.md "exec"):
//! `evaluate_batch` and `trace` against the Python example worker, which declares them when
//! asked, and small inline workers for the declaration rules and the reply size limits.

use krigopt_evaluators::process::{ExecConfig, ExecError, ExecFactory};
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory, Job, TraceSpec};
use serde_json::json;
use std::path::{Path, PathBuf};

fn have_python() -> bool {
    let ok = std::process::Command::new("python3")
        .arg("-c")
        .arg("pass")
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("python3 not found: skipping");
    }
    ok
}

fn example() -> String {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python_exec/evaluator.py");
    format!("exec python3 '{}'", p.display())
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("krigopt-pbt-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

#[test]
fn python_worker_batch_and_trace_round_trip() {
    if !have_python() {
        return;
    }
    let logs = temp_dir("example");
    let mut cfg = ExecConfig::new(example());
    cfg.options =
        json!({"function": "sphere", "dim": 3, "noise": 0.1, "batch": true, "traces": true});
    cfg.log_dir = Some(logs.clone());
    let f = ExecFactory::start(cfg).unwrap();
    assert!(f.native_batch());
    assert_eq!(
        f.problem().traces,
        [
            TraceSpec {
                name: "s".into(),
                unit: None
            },
            TraceSpec {
                name: "f".into(),
                unit: None
            }
        ]
    );
    let mut e = f.create().unwrap();
    assert!(e.native_batch());

    // A trial's replicates and one point whose objective is not finite, in one request.
    let x = [1.25, -2.0, 0.5];
    let nan = [f64::NAN, 0.0, 0.0];
    let mut jobs: Vec<Job<'_>> = (0..5u32)
        .map(|r| Job {
            x: &x,
            seed: 40 + u64::from(r),
            ctx: EvalContext {
                trial: 8,
                replicate: r,
            },
        })
        .collect();
    jobs.push(Job {
        x: &nan,
        seed: 1,
        ctx: EvalContext {
            trial: 9,
            replicate: 0,
        },
    });
    let batch = e.evaluate_batch(&jobs);
    assert_eq!(batch.len(), 6);
    for (k, (j, r)) in jobs.iter().zip(&batch).enumerate() {
        let single = e.evaluate_ctx(j.x, j.seed, &j.ctx);
        match (&single, r) {
            (Ok(a), Ok(b)) => assert_eq!(bits(a), bits(b), "job {k}"),
            _ => assert_eq!(&single, r, "job {k}"),
        }
    }
    assert!(matches!(&batch[5], Err(EvalError::Failed(m)) if m.contains("non-finite objective")));
    let ys: Vec<f64> = batch[..5].iter().map(|r| r.as_ref().unwrap()[0]).collect();
    assert!(
        ys.windows(2).all(|w| w[0] != w[1]),
        "noise from each seed: {ys:?}"
    );
    assert!(ys.iter().all(|y| (y - sphere(&x)).abs() < 1.0));

    // The trace: the declared columns, s from 0 to 1 and f along the segment to x.
    let t = e.trace(&x, 40, 1).unwrap();
    assert_eq!(t.len(), 11);
    let s = t.column("s").unwrap();
    let fs = t.column("f").unwrap();
    assert_eq!((s[0], s[10]), (0.0, 1.0));
    assert_eq!(fs[0], 0.0, "the centre of [-5, 5]^3 is 0");
    assert!(
        (fs[10] - sphere(&x)).abs() < 1e-12,
        "{} vs {}",
        fs[10],
        sphere(&x)
    );
    assert_eq!(
        t.outputs.as_deref().map(bits),
        Some(bits(batch[0].as_ref().unwrap())),
        "the trace's outputs are the evaluation's"
    );
    let t5 = e.trace(&x, 40, 5).unwrap();
    assert_eq!(t5.column("s").unwrap(), [0.0, 0.5, 1.0]);
    assert!(e.trace(&[1.0], 40, 1).is_err(), "wrong x length");
    drop(e);
    drop(f);
    let log = std::fs::read_to_string(logs.join("worker-0.stderr.log")).unwrap();
    assert!(
        log.contains("evaluate_batch of 6 jobs"),
        "one request for the batch: {log}"
    );
    let _ = std::fs::remove_dir_all(logs);
}

#[test]
fn a_worker_without_the_optional_methods_gets_single_calls() {
    if !have_python() {
        return;
    }
    let logs = temp_dir("plain");
    let mut cfg = ExecConfig::new(example());
    cfg.options = json!({"function": "sphere", "dim": 2});
    cfg.log_dir = Some(logs.clone());
    let f = ExecFactory::start(cfg).unwrap();
    assert!(!f.native_batch() && f.problem().traces.is_empty());
    let mut e = f.create().unwrap();
    let xs = [[1.0, 2.0], [0.5, -0.5], [3.0, 0.0]];
    let jobs: Vec<Job<'_>> = xs
        .iter()
        .map(|x| Job {
            x,
            seed: 0,
            ctx: EvalContext::default(),
        })
        .collect();
    let r = e.evaluate_batch(&jobs);
    assert_eq!(r, xs.map(|x| Ok(vec![sphere(&x)])));
    assert!(
        matches!(e.trace(&xs[0], 0, 1), Err(EvalError::Failed(m)) if m.contains("records no traces"))
    );
    drop(e);
    drop(f);
    let log = std::fs::read_to_string(logs.join("worker-0.stderr.log")).unwrap();
    assert!(!log.contains("evaluate_batch"), "{log}");
    let _ = std::fs::remove_dir_all(logs);
}

/// An inline worker: `initialize` answers `init`; `trace` answers columns of `n` values;
/// `evaluate` answers with an observation `pad` of `pad` characters.
fn inline_worker(dir: &Path, init: serde_json::Value) -> String {
    let script = format!(
        r#"
import json, sys
INIT = json.loads({init:?})
def send(o):
    sys.stdout.write(json.dumps(o) + "\n"); sys.stdout.flush()
for line in sys.stdin:
    m = json.loads(line); i = m["id"]; p = m.get("params") or {{}}
    if m["method"] == "initialize":
        send({{"jsonrpc": "2.0", "id": i, "result": INIT}})
    elif m["method"] == "trace":
        n = int(p["x"][0])
        send({{"jsonrpc": "2.0", "id": i, "result": {{"status": "ok",
            "columns": {{"t": [k * 0.001 for k in range(n)], "v": [1.0] * n}}}}}})
    elif m["method"] == "evaluate":
        pad = int(p["x"][0])
        send({{"jsonrpc": "2.0", "id": i, "result": {{"status": "ok", "y": 1.0, "pad": "x" * pad}}}})
    else:
        send({{"jsonrpc": "2.0", "id": i, "result": None}})
"#,
        init = init.to_string()
    );
    let path = dir.join("worker.py");
    std::fs::write(&path, script).unwrap();
    format!("exec python3 '{}'", path.display())
}

fn traced_init(traces: Option<serde_json::Value>, capability: bool) -> serde_json::Value {
    let mut problem = json!({"inputs": [{"name": "n", "lower": 0, "upper": 1e7}]});
    if let Some(t) = traces {
        problem["traces"] = t;
    }
    json!({"problem": problem, "capabilities": {"traces": capability}})
}

#[test]
fn trace_declarations_must_come_with_the_capability() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("decl");
    let start = |init| ExecFactory::start(ExecConfig::new(inline_worker(&dir, init)));
    let e = start(traced_init(None, true)).err().unwrap();
    assert!(
        matches!(&e, ExecError::Problem(m) if m.contains("no problem.traces")),
        "{e:?}"
    );
    let e = start(traced_init(Some(json!([{"name": "t"}])), false))
        .err()
        .unwrap();
    assert!(
        matches!(&e, ExecError::Problem(m) if m.contains("problem.traces (t)")),
        "{e:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_trace_reply_may_exceed_the_line_limit_an_evaluate_reply_may_not() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("big");
    let init = traced_init(
        Some(json!([{"name": "t", "unit": "s"}, {"name": "v"}])),
        true,
    );
    let mut cfg = ExecConfig::new(inline_worker(&dir, init));
    cfg.reporter = Some(std::sync::Arc::new(|_: &str| {}));
    let f = ExecFactory::start(cfg).unwrap();
    let mut e = f.create().unwrap();
    // 200 000 samples of two columns: about 3 MB of JSON, three times the ordinary limit.
    let t = e.trace(&[200_000.0], 0, 1).unwrap();
    assert_eq!(t.len(), 200_000);
    assert_eq!(t.column("v").unwrap()[199_999], 1.0);
    assert_eq!(t.column("t").unwrap()[1000], 1.0);
    assert!(t.outputs.is_none(), "the worker gave no y");
    // An evaluate reply of 2 MB is still over the limit: the worker is killed, and the retry
    // on a fresh worker meets the same fate.
    let r = e.evaluate(&[2_000_000.0], 0);
    assert!(
        matches!(&r, Err(EvalError::Failed(m)) if m.contains("exceeds the limit of 1048576 bytes")),
        "{r:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
