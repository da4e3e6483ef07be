//! A user's `[[problem.inputs]]` refining what an exec worker declares (issue 14; docs/design.md
//! "Problem model", "Refining an evaluator's inputs"): the entries may narrow the declared
//! boxes and fix inputs, as for a plugin, and the worker still receives every x whole, in its
//! own input order, with the fixed values put back. Widening, an unknown name and an integer
//! narrowed to fractional bounds are refused before any evaluation (exit 2), naming the input.
//!
//! The worker below logs every `x` it is sent, so the test checks what reached the worker
//! itself, not what the engine journaled.

use krigopt_tests::{
    describe, floats, have, journal_results, krigopt_timed, path_str, scratch_dir,
};
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(180);

/// Declares `order` (integer 1..8), `gain` ([1e-3, 10], log), `x` ([-2, 2]), `w` ([0, 1]);
/// appends each evaluate request's x (as JSON) to the file given by the `log` option.
const WORKER: &str = r#"
import json, math, sys
log = None
def send(o):
    sys.stdout.write(json.dumps(o) + "\n"); sys.stdout.flush()
for line in sys.stdin:
    m = json.loads(line)
    method, p = m["method"], m.get("params") or {}
    if method == "initialize":
        log = open(p["options"]["log"], "a")
        r = {"protocol": {"version": 1},
             "problem": {"inputs": [
                 {"name": "order", "lower": 1, "upper": 8, "type": "integer"},
                 {"name": "gain", "lower": 1e-3, "upper": 10, "scale": "log"},
                 {"name": "x", "lower": -2, "upper": 2},
                 {"name": "w", "lower": 0, "upper": 1}],
                 "outputs": [{"name": "f"}], "stochastic": False}}
    elif method == "evaluate":
        order, gain, x, w = p["x"]
        log.write(json.dumps(p["x"]) + "\n"); log.flush()
        r = {"status": "ok",
             "y": (order - 5) ** 2 + (math.log10(gain) + 2) ** 2 + (x - 1) ** 2 + w}
    elif method == "shutdown":
        send({"jsonrpc": "2.0", "id": m["id"], "result": {}}); break
    else:
        send({"jsonrpc": "2.0", "id": m["id"], "error": {"code": -32601, "message": method}})
        continue
    send({"jsonrpc": "2.0", "id": m["id"], "result": r})
"#;

/// Writes the worker and a configuration (`[evaluator] log`, then `entries`) into `dir`.
fn setup(dir: &Path, entries: &str) -> (String, std::path::PathBuf, std::path::PathBuf) {
    let worker = dir.join("worker.py");
    std::fs::write(&worker, WORKER).unwrap();
    let log = dir.join("seen.jsonl");
    let cfg = dir.join("problem.toml");
    std::fs::write(
        &cfg,
        format!("[evaluator]\nlog = {:?}\n\n{entries}", path_str(&log)),
    )
    .unwrap();
    (format!("exec python3 '{}'", worker.display()), cfg, log)
}

fn run(cmd: &str, cfg: &Path, out: &Path, budget: &str) -> std::process::Output {
    krigopt_timed(
        &[
            "run",
            "--exec",
            cmd,
            "--config",
            path_str(cfg),
            "--budget",
            budget,
            "--initial",
            "8",
            "--workers",
            "1",
            "--quiet",
            "--no-trace",
            "--out",
            path_str(out),
        ],
        &[],
        LIMIT,
    )
}

fn seen(log: &Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(|l| floats(&serde_json::from_str(l).expect("a logged x")))
        .collect()
}

/// Every x the worker received lies in the narrowed box, carries the fixed value bit for bit
/// and keeps the declared typing (whole orders, gains in their decades), also after a resume;
/// and the journal holds exactly those points, in the worker's input order.
#[test]
fn a_config_narrows_and_fixes_a_declaring_workers_inputs() {
    if !have("python3") {
        eprintln!("SKIPPED: python3 is not installed");
        return;
    }
    let dir = scratch_dir("exec-refine");
    // Complete entries (bounds given), in another order than the worker's and fewer than it
    // declares: before issue 14's fix this was refused as a mismatch of the declarations.
    let (cmd, cfg, log) = setup(
        &dir,
        "[[problem.inputs]]\nname = \"x\"\nlower = -0.5\nupper = 1.25\n\n\
         [[problem.inputs]]\nname = \"w\"\nlower = 0.0\nupper = 1.0\nfixed = 0.3\n\n\
         [[problem.inputs]]\nname = \"order\"\nlower = 3\nupper = 6\n",
    );
    let out = dir.join("run");
    let o = run(&cmd, &cfg, &out, "16");
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let o = krigopt_timed(
        &[
            "run",
            "--resume",
            path_str(&out),
            "--budget",
            "22",
            "--quiet",
            "--no-trace",
        ],
        &[],
        LIMIT,
    );
    assert_eq!(o.status.code(), Some(0), "{}", describe(&o));
    let xs = seen(&log);
    assert_eq!(xs.len(), 22, "evaluations the worker saw");
    let (mut orders, mut below_zero, mut above_one) = (Vec::new(), 0, 0);
    for x in &xs {
        assert_eq!(x.len(), 4, "the worker's four inputs: {x:?}");
        let (order, gain, xv, w) = (x[0], x[1], x[2], x[3]);
        assert!(
            order.fract() == 0.0 && (3.0..=6.0).contains(&order),
            "order {order} is not a whole number in the narrowed 3..6"
        );
        assert!((1e-3..=10.0).contains(&gain), "gain {gain}");
        assert!(
            (-0.5..=1.25).contains(&xv),
            "x {xv} outside the narrowed [-0.5, 1.25]"
        );
        assert_eq!(w.to_bits(), 0.3f64.to_bits(), "w {w} is not the fixed 0.3");
        orders.push(order);
        below_zero += usize::from(xv < 0.0);
        above_one += usize::from(xv > 1.0);
    }
    // The narrowed box is searched, not a corner of it: the design spreads over it.
    assert!(
        below_zero >= 1 && above_one >= 1,
        "x never left [0, 1]: {xs:?}"
    );
    orders.sort_by(f64::total_cmp);
    orders.dedup();
    assert!(orders.len() >= 3, "orders tried: {orders:?}");
    let journaled: Vec<Vec<f64>> = journal_results(&out)
        .iter()
        .map(|r| floats(&r["x"]))
        .collect();
    assert_eq!(
        journaled, xs,
        "the journal's points are the ones the worker got"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn widening_an_unknown_name_and_fractional_integer_bounds_are_refused_by_name() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("exec-refine-bad");
    for (tag, entries, needles) in [
        (
            "wide",
            "[[problem.inputs]]\nname = \"x\"\nlower = -3.0\nupper = 2.0\n",
            vec!["'x'", "lower = -3 (expected ≥ -2)", "widens", "[-2, 2]"],
        ),
        (
            "wide-upper",
            "[[problem.inputs]]\nname = \"gain\"\nupper = 20.0\n",
            vec!["'gain'", "upper = 20 (expected ≤ 10)", "widens"],
        ),
        (
            "unknown",
            "[[problem.inputs]]\nname = \"z\"\nlower = 0.0\nupper = 1.0\n",
            vec!["'z' is not an input", "order, gain, x, w"],
        ),
        (
            "fractional",
            "[[problem.inputs]]\nname = \"order\"\nlower = 2.5\nupper = 6\n",
            vec!["'order'", "whole-number bounds", "lower = 2.5"],
        ),
        (
            "fixed-outside",
            "[[problem.inputs]]\nname = \"w\"\nupper = 0.5\nfixed = 0.75\n",
            vec!["'w'", "fixed = 0.75", "[0, 0.5]"],
        ),
    ] {
        let d = dir.join(tag);
        std::fs::create_dir_all(&d).unwrap();
        let (cmd, cfg, log) = setup(&d, entries);
        let o = run(&cmd, &cfg, &d.join("run"), "12");
        assert_eq!(o.status.code(), Some(2), "{tag}: {}", describe(&o));
        let err = String::from_utf8_lossy(&o.stderr);
        for n in needles {
            assert!(err.contains(n), "{tag}: {n:?} not in:\n{err}");
        }
        let file = format!("{}: [[problem.inputs]]", cfg.display());
        assert!(err.contains(&file), "{tag}: {file:?} not in:\n{err}");
        assert!(seen(&log).is_empty(), "{tag}: evaluated before refusing");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
