//! The stopping rules end to end (docs/cli.md "Stopping rules", docs/design.md "Problem
//! model"): each rule stops a real run with its reason in `summary.json`, exit 0, and the
//! stopped run is a prefix of the same run without the rule (a rule never changes which points
//! are proposed); a resume may set a new rule; `serve` answers `done` with the reason; and
//! `--maximize` finds the largest value while every value stays as the evaluator returned it.

use krigopt_tests::{
    describe, floats, journal_results, krigopt, krigopt_bin, path_str, scratch_dir,
};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Command, Stdio};

fn branin(x: &[f64]) -> f64 {
    let (a, b, c) = (
        1.0,
        5.1 / (4.0 * std::f64::consts::PI.powi(2)),
        5.0 / std::f64::consts::PI,
    );
    let (r, s, t) = (6.0, 10.0, 1.0 / (8.0 * std::f64::consts::PI));
    a * (x[1] - b * x[0] * x[0] + c * x[0] - r).powi(2) + s * (1.0 - t) * x[0].cos() + s
}

/// `krigopt run --builtin branin --budget BUDGET --workers 1` plus `extra`, into `dir`;
/// returns the summary.
fn branin_run(dir: &Path, budget: &str, extra: &[&str]) -> Value {
    let mut args = vec![
        "run",
        "--builtin",
        "branin",
        "--budget",
        budget,
        "--workers",
        "1",
        "--quiet",
        "--no-trace",
        "--out",
        path_str(dir),
    ];
    args.extend_from_slice(extra);
    let out = krigopt(&args);
    assert_eq!(out.status.code(), Some(0), "{extra:?}: {}", describe(&out));
    serde_json::from_slice(&out.stdout).expect("summary on stdout")
}

/// (trial, x, y, seed) of every told trial.
fn trials(dir: &Path) -> Vec<Value> {
    journal_results(dir)
        .iter()
        .map(|r| json!([r["trial"], r["x"], r["y"], r["seed"]]))
        .collect()
}

#[test]
fn each_rule_stops_a_run_that_is_a_prefix_of_the_full_one() {
    let dir = scratch_dir("stop-rules");
    let full = branin_run(&dir.join("full"), "40", &[]);
    assert_eq!(full["stop_reason"], "budget");
    let all = trials(&dir.join("full"));
    assert_eq!(all.len(), 40);
    let ys: Vec<f64> = all.iter().map(|t| t[2].as_f64().unwrap()).collect();
    // The value the full run had reached after 20 evaluations: a target it is sure to meet.
    let target = ys[..20].iter().copied().fold(f64::INFINITY, f64::min);

    let target_s = target.to_string();
    for (tag, rule, reason) in [
        ("target", vec!["--target", target_s.as_str()], "target"),
        ("stall", vec!["--stall", "4,1e-2"], "stall"),
    ] {
        let d = dir.join(tag);
        let s = branin_run(&d, "40", &rule);
        assert_eq!(s["stop_reason"], reason, "{tag}: {s:#}");
        let got = trials(&d);
        assert!(got.len() < 40, "{tag}: {} evaluations", got.len());
        assert_eq!(
            got[..],
            all[..got.len()],
            "{tag}: not a prefix of the full run"
        );
        if tag == "target" {
            // It stops at the first trial that reaches the target.
            let first = ys.iter().position(|y| *y <= target).unwrap();
            assert_eq!(got.len(), first + 1, "{tag}");
            assert!(s["best"]["y"].as_f64().unwrap() <= target);
        }
    }

    // A resume may set a new rule: the target run, continued without a reachable target,
    // runs to the budget and equals the full run.
    let d = dir.join("target");
    let out = krigopt(&[
        "run",
        "--resume",
        path_str(&d),
        "--target",
        "-1",
        "--quiet",
        "--no-trace",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    assert_eq!(trials(&d), all);

    // The wall time counts every session of a run: a 20-evaluation run, extended with a time
    // limit it has already spent, stops at once with what it had.
    let d = dir.join("wall");
    branin_run(&d, "20", &[]);
    let before = trials(&d);
    let out = krigopt(&[
        "run",
        "--resume",
        path_str(&d),
        "--budget",
        "40",
        "--max-wall-time",
        "1e-9",
        "--quiet",
        "--no-trace",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let s: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(s["stop_reason"], "wall_time", "{s:#}");
    assert_eq!(trials(&d), before);
    assert_eq!(s["evaluations"], 20);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn maximize_finds_the_largest_value_and_reports_values_as_returned() {
    let dir = scratch_dir("maximize");
    let s = branin_run(&dir, "25", &["--maximize"]);
    let records = journal_results(&dir);
    for r in &records {
        let x = floats(&r["x"]);
        let y = r["y"].as_f64().unwrap();
        assert!((y - branin(&x)).abs() <= 1e-9 * y.abs().max(1.0), "{r}");
    }
    let largest = records
        .iter()
        .map(|r| r["y"].as_f64().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(s["best"]["y"].as_f64().unwrap(), largest);
    // Branin's maximum on [-5, 10] x [0, 15] is 308.13 at (-5, 0); a search that maximises
    // goes to that corner's region, far above what minimising ever sees.
    assert!(largest > 200.0, "largest {largest}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// One request to a `krigopt serve` child, one response line back.
fn call(
    stdin: &mut impl Write,
    out: &mut impl BufRead,
    id: u64,
    method: &str,
    params: Value,
) -> Value {
    let req = json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params});
    writeln!(stdin, "{req}").unwrap();
    stdin.flush().unwrap();
    let mut line = String::new();
    out.read_line(&mut line).expect("a response");
    let v: Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("{e}: {line}"));
    assert!(v.get("error").is_none(), "{method}: {v}");
    v["result"].clone()
}

/// A `krigopt serve --space` session on branin's box with `rule`, driven one ask and one tell
/// at a time; each trial is told what `answer` gives for its x (None: a failure). Returns the
/// reason `ask` gave with `done`, and the number of trials told.
fn serve_until_done(
    tag: &str,
    rule: &[&str],
    answer: &dyn Fn(&[f64]) -> Option<f64>,
) -> (Value, usize) {
    let dir = scratch_dir(tag);
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "[problem]\ninputs = [{ name = \"x0\", lower = -5.0, upper = 10.0 }, \
         { name = \"x1\", lower = 0.0, upper = 15.0 }]\n",
    )
    .unwrap();
    let mut child = Command::new(krigopt_bin())
        .args(["serve", "--space", path_str(&space), "--budget", "50"])
        .args(rule)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawn krigopt serve");
    let mut stdin = child.stdin.take().unwrap();
    let mut out = BufReader::new(child.stdout.take().unwrap());
    let mut id = 0;
    let mut told = 0;
    let reason = loop {
        id += 1;
        let r = call(&mut stdin, &mut out, id, "ask", json!({"n": 1}));
        if r["done"] == true {
            break r["reason"].clone();
        }
        let t = &r["trials"][0];
        let x = floats(&t["x"]);
        let result = match answer(&x) {
            Some(y) => json!({"trial": t["trial"], "y": y}),
            None => json!({"trial": t["trial"], "y": null, "status": "failed",
                           "message": "solver diverged"}),
        };
        id += 1;
        call(&mut stdin, &mut out, id, "tell", result);
        told += 1;
        assert!(told <= 50, "{tag}: never stopped");
    };
    drop(stdin);
    let _ = child.wait();
    let _ = std::fs::remove_dir_all(&dir);
    (reason, told)
}

#[test]
fn serve_answers_done_with_the_rule_that_stopped_it() {
    let (reason, told) = serve_until_done("serve-target", &["--target", "5"], &|x| Some(branin(x)));
    assert_eq!(reason, "target");
    assert!(told < 50);
    // Every trial a failure: the third one ends the session.
    let (reason, told) = serve_until_done("serve-failures", &["--max-failures", "3"], &|_| None);
    assert_eq!((reason, told), (json!("max_failures"), 3));
    // A flat objective: no adaptive evaluation improves on the design, so the session stalls
    // once 4 adaptive ones are told after the first (the design is given: 6 points).
    let (reason, told) = serve_until_done(
        "serve-stall",
        &["--stall", "4,1e-3", "--initial", "6"],
        &|_| Some(1.0),
    );
    assert_eq!(reason, "stall");
    assert_eq!(told, 6 + 5);
    // A time limit already spent: the first ask is done.
    let (reason, told) =
        serve_until_done("serve-wall", &["--max-wall-time", "1e-9"], &|_| Some(1.0));
    assert_eq!((reason, told), (json!("wall_time"), 0));
}
