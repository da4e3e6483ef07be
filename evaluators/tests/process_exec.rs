//! The `--exec` host against real worker processes: the Python example, the faulty worker and
//! small inline workers. Every test is bounded in time and checks that no process is left.

use krigopt_evaluators::process::{ExecConfig, ExecError, ExecFactory, Reporter};
use krigopt_evaluators::{EvalContext, EvalError, EvaluatorFactory, Input};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

fn examples() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples")
}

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

fn python_cmd(rel: &str) -> String {
    format!("exec python3 '{}'", examples().join(rel).display())
}

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("krigopt-process-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Alive and not a zombie (a reparented zombie waits for init, which may be slow to reap).
fn alive(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Ok(s) => {
            s.rsplit(')')
                .next()
                .and_then(|r| r.split_whitespace().next())
                != Some("Z")
        }
        Err(_) => false,
    }
}

fn wait_gone(pid: u32, timeout: Duration) -> bool {
    let t = Instant::now();
    while t.elapsed() < timeout {
        if !alive(pid) {
            return true;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    !alive(pid)
}

/// Pids recorded by the faulty worker in `pid_dir` as files `<kind>-<pid>`.
fn recorded_pids(dir: &Path, kind: &str) -> Vec<u32> {
    let mut v: Vec<u32> = std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let name = e.ok()?.file_name().into_string().ok()?;
            name.strip_prefix(&format!("{kind}-"))?.parse().ok()
        })
        .collect();
    v.sort();
    v
}

fn collecting_reporter() -> (Reporter, Arc<Mutex<Vec<String>>>) {
    let seen = Arc::new(Mutex::new(Vec::new()));
    let s = seen.clone();
    (
        Arc::new(move |m: &str| s.lock().unwrap().push(m.to_owned())),
        seen,
    )
}

/// Branin with the same operation order as the Python example, so results match bit for bit.
fn branin(x: &[f64]) -> f64 {
    let pi = std::f64::consts::PI;
    let (x1, x2) = (x[0], x[1]);
    let (a, b, c) = (1.0, 5.1 / (4.0 * pi.powi(2)), 5.0 / pi);
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * pi));
    a * (x2 - b * x1.powi(2) + c * x1 - r).powi(2) + s * (1.0 - t) * x1.cos() + s
}

#[test]
fn python_worker_declares_branin_and_matches_the_analytic_values() {
    if !have_python() {
        return;
    }
    let logs = temp_dir("branin-logs");
    let mut cfg = ExecConfig::new(python_cmd("python_exec/evaluator.py"));
    cfg.log_dir = Some(logs.clone());
    let f = ExecFactory::start(cfg).unwrap();
    let p = f.problem();
    assert_eq!(p.dim(), 2);
    assert_eq!(
        p.inputs[0],
        Input {
            name: "x0".into(),
            lower: -5.0,
            upper: 10.0,
            ..Default::default()
        }
    );
    assert_eq!(
        p.inputs[1],
        Input {
            name: "x1".into(),
            lower: 0.0,
            upper: 15.0,
            ..Default::default()
        }
    );
    assert_eq!(p.outputs, vec!["f".to_string()]);
    assert!(!p.stochastic);
    assert_eq!(f.evaluator_info().unwrap().name, "python-exec-example");
    let mut e = f.create().unwrap();
    let points = [
        [-std::f64::consts::PI, 12.275],
        [std::f64::consts::PI, 2.275],
        [9.42478, 2.475],
        [0.1, 0.2],
        [-4.999999999999999, 14.000000000000002],
    ];
    for x in points {
        let y = e.evaluate(&x, 1).unwrap();
        assert_eq!(y.len(), 1);
        // Bit-exact: x and y cross the pipe as shortest round-trip decimals both ways.
        assert_eq!(
            y[0].to_bits(),
            branin(&x).to_bits(),
            "x = {x:?}: {} vs {}",
            y[0],
            branin(&x)
        );
    }
    assert!((e.evaluate(&points[1], 1).unwrap()[0] - 0.397887).abs() < 1e-6);
    // A wrong-length x is refused before it reaches the worker.
    let err = e.evaluate(&[1.0], 1).unwrap_err();
    assert!(
        matches!(&err, EvalError::Failed(m) if m.contains("x has 1 values")),
        "{err:?}"
    );
    let pid = f.worker_pids()[0].unwrap();
    drop(e);
    drop(f);
    assert!(!alive(pid), "worker {pid} left running");
    let log = std::fs::read_to_string(logs.join("worker-0.stderr.log")).unwrap();
    assert!(log.contains("initialized branin"), "{log}");
    let _ = std::fs::remove_dir_all(logs);
}

/// A worker that declares its inputs defines the problem, as a plugin's `describe` does: the
/// configuration's inputs are then not compared with it here (the engine refines the declared
/// problem by the user's `[[problem.inputs]]`, and refuses widening there:
/// tests/tests/exec_refine.rs); they are the problem only for a worker that declares none.
#[test]
fn a_declaring_worker_defines_the_problem_whatever_the_configuration_lists() {
    if !have_python() {
        return;
    }
    let inputs = |hi: f64| {
        vec![
            Input {
                name: "x0".into(),
                lower: -5.0,
                upper: 10.0,
                ..Default::default()
            },
            Input {
                name: "x1".into(),
                lower: 0.0,
                upper: hi,
                ..Default::default()
            },
        ]
    };
    let mut cfg = ExecConfig::new(python_cmd("python_exec/evaluator.py"));
    for user in [
        None,
        Some(inputs(15.0)),
        Some(inputs(12.0)),
        Some(inputs(15.0)[..1].to_vec()),
    ] {
        cfg.inputs = user.clone();
        let f = ExecFactory::start(cfg.clone()).unwrap();
        assert_eq!(f.problem().inputs, inputs(15.0), "configuration {user:?}");
    }
}

/// A worker that declares nothing and echoes the context back as observations.
const SILENT_WORKER: &str = r#"
import json, sys
for line in sys.stdin:
    m = json.loads(line)
    if m["method"] == "initialize":
        r = {}
    elif m["method"] == "evaluate":
        p = m["params"]
        r = {"status": "ok", "y": p["x"][0] + p["seed"],
             "outputs": {"trial": p["trial"], "replicate": p["replicate"]}}
    else:
        r = None
    sys.stdout.write(json.dumps({"jsonrpc": "2.0", "id": m["id"], "result": r}) + "\n")
    sys.stdout.flush()
"#;

#[test]
fn a_worker_that_declares_nothing_uses_the_users_problem_and_gets_the_context() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("silent");
    let script = dir.join("silent.py");
    std::fs::write(&script, SILENT_WORKER).unwrap();
    let mut cfg = ExecConfig::new(format!("exec python3 '{}'", script.display()));
    match ExecFactory::start(cfg.clone()) {
        Err(ExecError::Problem(m)) => assert!(m.contains("declares no inputs"), "{m}"),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("a problem without inputs was accepted"),
    }
    cfg.inputs = Some(vec![Input {
        name: "a".into(),
        lower: 0.0,
        upper: 1.0,
        ..Default::default()
    }]);
    cfg.outputs = Some(vec![
        "y".into(),
        "trial".into(),
        "replicate".into(),
        "missing".into(),
    ]);
    let f = ExecFactory::start(cfg).unwrap();
    let mut e = f.create().unwrap();
    let y = e
        .evaluate_ctx(
            &[0.25],
            100,
            &EvalContext {
                trial: 7,
                replicate: 2,
            },
        )
        .unwrap();
    assert_eq!(&y[..3], &[100.25, 7.0, 2.0]);
    assert!(y[3].is_nan(), "an unreported observation is NaN");
    // Without a context the pool numbers trials itself.
    let y0 = e.evaluate(&[0.5], 1).unwrap();
    let y1 = e.evaluate(&[0.5], 1).unwrap();
    assert_eq!((y0[1], y1[1]), (0.0, 1.0));
    drop(e);
    drop(f);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn two_workers_with_concurrency_two_run_four_evaluations_at_once() {
    if !have_python() {
        return;
    }
    let mut cfg = ExecConfig::new(python_cmd("python_exec/evaluator.py"));
    cfg.workers = 2;
    cfg.options = json!({"function": "sphere", "dim": 3, "max_concurrency": 2, "sleep": 0.4,
                         "report_pid": true});
    let f = Arc::new(ExecFactory::start(cfg).unwrap());
    assert_eq!(f.capacity(), 4);
    assert_eq!(f.max_parallel(), 4);
    assert_eq!(
        f.problem().outputs,
        vec!["f".to_string(), "pid".to_string()]
    );
    let t = Instant::now();
    let results: Vec<(f64, Vec<f64>)> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..8)
            .map(|i| {
                let mut e = f.create().unwrap();
                s.spawn(move || {
                    let x = [i as f64 * 0.5, -1.0, 0.25];
                    let want = x.iter().map(|v| v * v).sum::<f64>();
                    (want, e.evaluate(&x, i).unwrap())
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().unwrap()).collect()
    });
    let elapsed = t.elapsed();
    for (want, got) in &results {
        assert_eq!(got[0], *want);
    }
    let mut pids: Vec<u64> = results.iter().map(|(_, r)| r[1] as u64).collect();
    pids.sort();
    pids.dedup();
    assert_eq!(pids.len(), 2, "both workers used: {pids:?}");
    // 8 evaluations of 0.4 s with 4 in flight: two rounds (0.8 s); one per worker would be 1.6 s.
    assert!(elapsed >= Duration::from_millis(790), "{elapsed:?}");
    assert!(
        elapsed < Duration::from_millis(1400),
        "requests not concurrent: {elapsed:?}"
    );
    let live: Vec<u32> = f.worker_pids().into_iter().flatten().collect();
    drop(f);
    for pid in live {
        assert!(!alive(pid), "worker {pid} left running");
    }
}

fn faulty(pid_dir: &Path, extra: serde_json::Value) -> (ExecConfig, Arc<Mutex<Vec<String>>>) {
    let mut cfg = ExecConfig::new(python_cmd("faulty_worker/faulty.py"));
    let mut options = json!({"pid_dir": pid_dir});
    if let (Some(o), Some(e)) = (options.as_object_mut(), extra.as_object()) {
        o.extend(e.clone());
    }
    cfg.options = options;
    cfg.eval_timeout = Some(Duration::from_millis(1000));
    cfg.shutdown_grace = Duration::from_millis(500);
    let (rep, seen) = collecting_reporter();
    cfg.reporter = Some(rep);
    (cfg, seen)
}

fn failed_message(r: Result<Vec<f64>, EvalError>) -> String {
    match r {
        Err(EvalError::Failed(m)) => m,
        other => panic!("expected Failed, got {other:?}"),
    }
}

#[test]
fn every_fault_is_a_clear_error_and_the_pool_keeps_working() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("faults");
    let (cfg, seen) = faulty(&dir, json!({}));
    let f = ExecFactory::start(cfg).unwrap();
    let mut e = f.create().unwrap();
    let fine = |e: &mut Box<dyn krigopt_evaluators::Evaluator>| {
        assert_eq!(e.evaluate(&[6.5, 0.5], 1).unwrap(), vec![6.5 * 6.5 + 0.25]);
    };
    fine(&mut e);
    let first_pid = f.worker_pids()[0].unwrap();

    // Crash: the worker dies; the trial is retried once on a fresh worker, which dies too.
    let m = failed_message(e.evaluate(&[0.5, 0.0], 1));
    assert!(m.contains("exited with status 3"), "{m}");
    assert!(
        m.contains("crashing on purpose"),
        "stderr tail missing: {m}"
    );
    assert!(m.contains("twice") && m.contains("retried once"), "{m}");
    assert!(!alive(first_pid));
    fine(&mut e);

    // Garbage on stdout: reported with the worker id and the line; the worker is restarted.
    let m = failed_message(e.evaluate(&[2.5, 0.0], 1));
    assert!(
        m.contains("invalid line") && m.contains("garbage from faulty.py"),
        "{m}"
    );
    {
        let seen = seen.lock().unwrap();
        assert!(
            seen.iter()
                .any(|s| s.contains("worker 0") && s.contains("garbage from faulty.py")),
            "{seen:?}"
        );
    }
    fine(&mut e);

    // A non-finite objective, a reported failure, a JSON-RPC error: the worker survives.
    let pid = f.worker_pids()[0].unwrap();
    let m = failed_message(e.evaluate(&[3.5, 0.0], 1));
    assert!(m.contains("non-finite"), "{m}");
    let m = failed_message(e.evaluate(&[4.5, 0.0], 1));
    assert_eq!(m, "solver diverged at x0=4.5");
    let m = failed_message(e.evaluate(&[5.5, 0.0], 1));
    assert!(
        m.contains("internal trouble") && m.contains("-32603"),
        "{m}"
    );
    assert_eq!(
        f.worker_pids()[0],
        Some(pid),
        "no restart for data-level failures"
    );
    fine(&mut e);

    // Hang: timeout, the worker and its grandchild are killed, and the next call restarts.
    let t = Instant::now();
    match e.evaluate(&[1.5, 0.0], 1) {
        Err(EvalError::Timeout(s)) => assert_eq!(s, 1.0),
        other => panic!("expected a timeout, got {other:?}"),
    }
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
    let grandchildren = recorded_pids(&dir, "grandchild");
    assert_eq!(grandchildren.len(), 1);
    assert!(
        wait_gone(pid, Duration::from_secs(2)),
        "hung worker {pid} still alive"
    );
    assert!(
        wait_gone(grandchildren[0], Duration::from_secs(2)),
        "grandchild still alive"
    );
    fine(&mut e);

    drop(e);
    drop(f);
    for pid in recorded_pids(&dir, "worker") {
        assert!(
            wait_gone(pid, Duration::from_secs(2)),
            "worker {pid} left running"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn python_style_nan_literals_and_strings_are_non_finite_failures() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("nan");
    for style in ["literal", "string"] {
        let (cfg, seen) = faulty(&dir, json!({"nan_style": style}));
        let f = ExecFactory::start(cfg).unwrap();
        let pid = f.worker_pids()[0];
        let m = failed_message(f.evaluate(&[3.5, 0.0], 1, &EvalContext::default()));
        assert!(m.contains("non-finite"), "{style}: {m}");
        assert_eq!(f.worker_pids()[0], pid, "{style}: worker restarted");
        assert!(seen.lock().unwrap().is_empty());
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_chatty_worker_does_not_block_and_its_stderr_is_logged() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("chatty");
    let logs = dir.join("workers");
    let (mut cfg, _) = faulty(&dir, json!({"stderr_bytes": 300_000}));
    cfg.log_dir = Some(logs.clone());
    let f = ExecFactory::start(cfg).unwrap();
    for i in 0..4 {
        let x = [6.0 + i as f64, 0.0];
        assert_eq!(
            f.evaluate(&x, 1, &EvalContext::default()).unwrap()[0],
            x[0] * x[0]
        );
    }
    drop(f);
    let size = std::fs::metadata(logs.join("worker-0.stderr.log"))
        .unwrap()
        .len();
    assert!(size >= 4 * 300_000, "log has {size} bytes");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn start_failures_are_reported_before_any_run() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("start");
    let (cfg, _) = faulty(&dir, json!({"crash_on_start": true}));
    match ExecFactory::start(cfg) {
        Err(ExecError::Start(m)) => {
            assert!(
                m.contains("initialize") && m.contains("refusing to start"),
                "{m}"
            )
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("started"),
    }
    let mut cfg = ExecConfig::new("definitely-not-a-krigopt-command-xyz");
    cfg.init_timeout = Duration::from_secs(5);
    match ExecFactory::start(cfg) {
        Err(ExecError::Start(m)) => assert!(m.contains("127") && m.contains("not found"), "{m}"),
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("started"),
    }
    // A worker that never answers initialize (no flush, say) times out with a hint.
    let mut cfg = ExecConfig::new("sleep 30");
    cfg.init_timeout = Duration::from_millis(300);
    let t = Instant::now();
    match ExecFactory::start(cfg) {
        Err(ExecError::Start(m)) => {
            assert!(m.contains("did not answer") && m.contains("flush"), "{m}")
        }
        Err(e) => panic!("{e}"),
        Ok(_) => panic!("started"),
    }
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
    for pid in recorded_pids(&dir, "worker") {
        assert!(
            wait_gone(pid, Duration::from_secs(2)),
            "worker {pid} left running"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn shutdown_stops_workers_that_ignore_it() {
    // A worker that answers initialize, then ignores shutdown, EOF and SIGTERM.
    let cmd = r#"trap '' TERM; read -r line; echo '{"jsonrpc":"2.0","id":1,"result":{}}'; while :; do sleep 0.05; done"#;
    let mut cfg = ExecConfig::new(cmd);
    cfg.inputs = Some(vec![Input {
        name: "a".into(),
        lower: 0.0,
        upper: 1.0,
        ..Default::default()
    }]);
    cfg.shutdown_grace = Duration::from_millis(200);
    let f = ExecFactory::start(cfg).unwrap();
    let pid = f.worker_pids()[0].unwrap();
    let t = Instant::now();
    f.shutdown();
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
    assert!(!alive(pid), "stubborn worker {pid} survived shutdown");
    let err = f.evaluate(&[0.5], 1, &EvalContext::default()).unwrap_err();
    assert!(matches!(err, EvalError::Fatal(_)), "{err:?}");
}

#[test]
fn a_long_request_to_a_worker_that_stops_reading_still_times_out() {
    // Answers initialize, then never reads again: a 20000-value x does not fit in the pipe.
    let cmd = r#"read -r line; echo '{"jsonrpc":"2.0","id":1,"result":{}}'; exec sleep 30"#;
    let mut cfg = ExecConfig::new(cmd);
    cfg.inputs = Some(
        (0..20_000)
            .map(|i| Input {
                name: format!("x{i}"),
                lower: 0.0,
                upper: 1.0,
                ..Default::default()
            })
            .collect(),
    );
    cfg.eval_timeout = Some(Duration::from_millis(300));
    let f = ExecFactory::start(cfg).unwrap();
    let pid = f.worker_pids()[0].unwrap();
    let x: Vec<f64> = (0..20_000).map(|i| i as f64 / 20_000.0 + 1e-9).collect();
    let t = Instant::now();
    let r = f.evaluate(&x, 1, &EvalContext::default());
    assert!(matches!(r, Err(EvalError::Timeout(_))), "{r:?}");
    assert!(t.elapsed() < Duration::from_secs(15), "{:?}", t.elapsed());
    assert!(wait_gone(pid, Duration::from_secs(2)));
}

#[test]
fn innocent_requests_on_a_crashed_worker_are_retried() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("innocent");
    let (cfg, _) = faulty(&dir, json!({"max_concurrency": 2, "crash_delay": 0.3}));
    let f = ExecFactory::start(cfg).unwrap();
    assert_eq!(f.capacity(), 2);
    let ctx = EvalContext::default();
    let (crashed, innocent) = std::thread::scope(|s| {
        let a = s.spawn(|| f.evaluate(&[0.5, 0.0], 1, &ctx));
        std::thread::sleep(Duration::from_millis(100));
        let b = s.spawn(|| f.evaluate(&[7.0, 0.5], 1, &ctx));
        (a.join().unwrap(), b.join().unwrap())
    });
    assert!(matches!(crashed, Err(EvalError::Failed(_))), "{crashed:?}");
    assert_eq!(
        innocent.unwrap(),
        vec![49.25],
        "the queued request was retried"
    );
    drop(f);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn many_threads_with_faults_neither_hang_nor_lose_results() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("stress");
    // Crashes, failures and NaNs; no hangs, so the test stays quick.
    let (mut cfg, _) = faulty(
        &dir,
        json!({"regions": {"hang": null, "garbage": [2, 2.5]}}),
    );
    cfg.workers = 2;
    let f = ExecFactory::start(cfg).unwrap();
    let t = Instant::now();
    let outcomes: Vec<(f64, Result<Vec<f64>, EvalError>)> = std::thread::scope(|s| {
        let hs: Vec<_> = (0..4)
            .map(|k| {
                let mut e = f.create().unwrap();
                s.spawn(move || {
                    (0..6)
                        .map(|i| {
                            // Mostly fine points (x0 >= 6), one fault region per few calls.
                            let x0 = match (i + k) % 6 {
                                0 => 0.5,
                                1 => 2.25,
                                2 => 4.5,
                                _ => 6.0 + (i * 4 + k) as f64 * 0.05,
                            };
                            (x0, e.evaluate(&[x0, 0.0], 1))
                        })
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        hs.into_iter().flat_map(|h| h.join().unwrap()).collect()
    });
    assert!(t.elapsed() < Duration::from_secs(30), "{:?}", t.elapsed());
    assert_eq!(outcomes.len(), 24);
    for (x0, r) in outcomes {
        if x0 >= 6.0 {
            assert_eq!(r.unwrap(), vec![x0 * x0], "x0 = {x0}");
        } else {
            assert!(matches!(r, Err(EvalError::Failed(_))), "x0 = {x0}: {r:?}");
        }
    }
    let pids: Vec<u32> = f.worker_pids().into_iter().flatten().collect();
    drop(f);
    for pid in recorded_pids(&dir, "worker").into_iter().chain(pids) {
        assert!(
            wait_gone(pid, Duration::from_secs(2)),
            "worker {pid} left running"
        );
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// Crashes once when `<dir>/crash` exists; refuses to restart while `<dir>/fail-restarts`
/// exists; sleeps 0.3 s for x > 0.9.
const FLAKY_WORKER: &str = r#"
import json, os, sys, time
d = sys.argv[1]
marker = os.path.join(d, "started-" + os.environ.get("KRIGOPT_WORKER_ID", "?"))
if os.path.exists(marker) and os.path.exists(os.path.join(d, "fail-restarts")):
    sys.stderr.write("flaky: licence server unavailable\n")
    sys.exit(1)
open(marker, "w").close()
for line in sys.stdin:
    m = json.loads(line)
    r = None
    if m["method"] == "initialize":
        r = {"problem": {"inputs": [{"name": "a", "lower": 0, "upper": 1}]}}
    elif m["method"] == "evaluate":
        if os.path.exists(os.path.join(d, "crash")):
            os.remove(os.path.join(d, "crash"))
            os._exit(3)
        x = m["params"]["x"][0]
        if x > 0.9:
            time.sleep(0.3)
        r = {"status": "ok", "y": x}
    sys.stdout.write(json.dumps({"jsonrpc": "2.0", "id": m["id"], "result": r}) + "\n")
    sys.stdout.flush()
"#;

fn flaky(dir: &Path, workers: usize) -> ExecFactory {
    let script = dir.join("flaky.py");
    std::fs::write(&script, FLAKY_WORKER).unwrap();
    let mut cfg = ExecConfig::new(format!(
        "exec python3 '{}' '{}'",
        script.display(),
        dir.display()
    ));
    cfg.workers = workers;
    let (rep, _) = collecting_reporter();
    cfg.reporter = Some(rep);
    ExecFactory::start(cfg).unwrap()
}

fn touch(p: PathBuf) {
    std::fs::write(p, b"").unwrap();
}

#[test]
fn a_worker_that_cannot_restart_is_unavailable_with_the_reason_and_backs_off() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("norestart");
    let f = flaky(&dir, 1);
    let ctx = EvalContext::default();
    assert_eq!(f.evaluate(&[0.5], 1, &ctx).unwrap(), vec![0.5]);
    touch(dir.join("fail-restarts"));
    touch(dir.join("crash"));
    // No worker can serve: `Unavailable` (the run stops for a resume) rather than `Fatal`
    // (which would fail trial after trial).
    match f.evaluate(&[0.5], 1, &ctx) {
        Err(EvalError::Unavailable(m)) => {
            assert!(m.contains("licence server unavailable"), "{m}")
        }
        other => panic!("expected Unavailable, got {other:?}"),
    }
    let t = Instant::now();
    assert!(matches!(
        f.evaluate(&[0.5], 1, &ctx),
        Err(EvalError::Unavailable(_))
    ));
    assert!(
        t.elapsed() >= Duration::from_millis(150),
        "no back-off: {:?}",
        t.elapsed()
    );
    std::fs::remove_file(dir.join("fail-restarts")).unwrap();
    assert_eq!(
        f.evaluate(&[0.25], 1, &ctx).unwrap(),
        vec![0.25],
        "recovers"
    );
    drop(f);
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_worker_that_cannot_restart_leaves_the_others_serving() {
    if !have_python() {
        return;
    }
    let dir = temp_dir("others");
    let f = flaky(&dir, 2);
    let ctx = EvalContext::default();
    touch(dir.join("fail-restarts"));
    touch(dir.join("crash"));
    // One worker crashes; the retry runs on the other.
    assert_eq!(f.evaluate(&[0.5], 1, &ctx).unwrap(), vec![0.5]);
    assert_eq!(f.worker_pids().iter().flatten().count(), 1);
    // Two at once: one finds the dead worker, fails to restart it, and waits for the live one.
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| f.evaluate(&[0.95], 1, &ctx));
        let b = s.spawn(|| f.evaluate(&[0.96], 1, &ctx));
        (a.join().unwrap(), b.join().unwrap())
    });
    assert_eq!((a.unwrap(), b.unwrap()), (vec![0.95], vec![0.96]));
    drop(f);
    let _ = std::fs::remove_dir_all(dir);
}
