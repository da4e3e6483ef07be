//! `--maximize` end to end (docs/design.md "Problem model", "Direction"): every place that
//! names a best (the summary, the journal's `best_y` after each result, the report's tables
//! and convergence staircase, a resumed run, a warm start's journal lines, `serve`'s `tell`
//! and `best`, and a resumed serve session) agrees with the largest value among the evaluated
//! trials, computed here from `trials.csv` (or from the values the test told), and the values
//! themselves are branin's as the test computes it.

use krigopt_tests::{
    describe, floats, journal_results, krigopt, krigopt_bin, path_str, scratch_dir,
};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::path::Path;
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{channel, Receiver};
use std::time::Duration;

fn branin(x: &[f64]) -> f64 {
    let pi = std::f64::consts::PI;
    let (b, c, t) = (5.1 / (4.0 * pi * pi), 5.0 / pi, 1.0 / (8.0 * pi));
    (x[1] - b * x[0] * x[0] + c * x[0] - 6.0).powi(2) + 10.0 * (1.0 - t) * x[0].cos() + 10.0
}

/// (trial, y) of every successful row of a run folder's `trials.csv` (the built-in branin's
/// inputs are x1, x2), in trial order, each y checked against branin at the row's inputs.
fn csv_values(dir: &Path) -> Vec<(u64, f64)> {
    let text = std::fs::read_to_string(dir.join("trials.csv")).expect("trials.csv");
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
    let col = |name: &str| {
        header
            .iter()
            .position(|h| *h == name)
            .unwrap_or_else(|| panic!("no {name} column in {header:?}"))
    };
    let (trial, status, x0, x1, y) = (col("trial"), col("status"), col("x1"), col("x2"), col("y"));
    let mut out: Vec<(u64, f64)> = lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|c| c[status] == "ok")
        .map(|c| {
            let num = |k: usize| -> f64 { c[k].parse().unwrap_or_else(|_| panic!("{c:?}")) };
            let v = num(y);
            let truth = branin(&[num(x0), num(x1)]);
            assert!(
                (v - truth).abs() <= 1e-9 * truth.abs().max(1.0),
                "{c:?}: branin {truth}"
            );
            (c[trial].parse().unwrap(), v)
        })
        .collect();
    out.sort_by_key(|p| p.0);
    out
}

/// The largest value and the first trial that has it.
fn maximum(values: &[(u64, f64)]) -> (u64, f64) {
    let mut best = values[0];
    for &(t, y) in values {
        if y > best.1 {
            best = (t, y);
        }
    }
    best
}

/// The running maximum after each value.
fn running_max(values: &[(u64, f64)]) -> Vec<f64> {
    let mut m = f64::NEG_INFINITY;
    values
        .iter()
        .map(|&(_, y)| {
            m = m.max(y);
            m
        })
        .collect()
}

/// The journal's `best_y` after each result, in journal order, with the result's trial.
fn journal_best(dir: &Path) -> Vec<(u64, f64)> {
    journal_results(dir)
        .iter()
        .map(|r| (r["trial"].as_u64().unwrap(), r["best_y"].as_f64().unwrap()))
        .collect()
}

/// Checks `report.html` and `convergence.svg` of `dir` against `values` (trial, y): the best
/// trial's table names the largest, the ten-best table lists trials from the largest down,
/// and the convergence staircase never goes down.
fn check_report(dir: &Path, values: &[(u64, f64)], what: &str) {
    let html = std::fs::read_to_string(dir.join("report.html")).expect("report.html");
    let (best_trial, _) = maximum(values);
    let best = &html[html.find(r#"<table id="best">"#).expect("best table")..];
    let best = &best[..best.find("</table>").unwrap()];
    assert!(
        best.starts_with(&format!(
            r#"<table id="best"><tr><th class="l">trial</th><td>{best_trial}</td>"#
        )),
        "{what}: {best}"
    );
    let table = &html[html.find(r#"<table id="trials">"#).expect("trials table")..];
    let table = &table[..table.find("</table>").unwrap()];
    let listed: Vec<u64> = table
        .split("<tr><td>")
        .skip(1)
        .map(|row| row[..row.find("</td>").unwrap()].parse().unwrap())
        .collect();
    let mut ranked = values.to_vec();
    ranked.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    let expected: Vec<u64> = ranked.iter().take(10).map(|p| p.0).collect();
    assert_eq!(listed, expected, "{what}: the best trials, largest first");

    // The staircase is the thick line; in SVG a larger value is drawn higher (a smaller pixel
    // y), whatever the axis scale: its vertical moves only go up.
    let svg = std::fs::read_to_string(dir.join("convergence.svg")).expect("convergence.svg");
    let path = svg
        .split("<path ")
        .find(|p| p.contains(r#"stroke-width="2.5""#))
        .expect("the best-so-far staircase");
    let d = &path[path.find("d=\"").unwrap() + 3..];
    let d = &d[..d.find('"').unwrap()];
    let first: f64 = d[1..d.find('H').unwrap_or(d.len())]
        .split(',')
        .nth(1)
        .unwrap()
        .parse()
        .unwrap();
    let mut py = first;
    let mut rises = 0;
    for step in d.split('V').skip(1) {
        let v: f64 = step[..step.find('H').unwrap_or(step.len())]
            .parse()
            .unwrap();
        // (Pixels are printed to 0.1: two close levels may print alike.)
        assert!(
            v <= py,
            "{what}: the staircase goes down ({py} to {v}): {d}"
        );
        py = v;
        rises += 1;
    }
    let improvements = running_max(values)
        .windows(2)
        .filter(|w| w[1] > w[0])
        .count();
    assert_eq!(rises, improvements, "{what}: one rise per improvement: {d}");
}

fn run(args: &[&str]) -> Value {
    let out = krigopt(args);
    assert_eq!(out.status.code(), Some(0), "{args:?}: {}", describe(&out));
    serde_json::from_slice(&out.stdout).expect("summary on stdout")
}

#[test]
fn a_maximized_run_its_resume_and_its_warm_start_agree_on_the_largest_value() {
    let dir = scratch_dir("maximize-run");
    // Warm-start points of middling value (the box's maximum, 308.13, is at (-5, 0)): the
    // first journal lines are written by the warm start's own path.
    let ws = dir.join("warm.csv");
    let warm = [[2.5, 7.5], [8.0, 2.0], [-1.0, 12.0]];
    let mut text = String::from("x1,x2,y\n");
    for x in warm {
        text.push_str(&format!("{},{},{:?}\n", x[0], x[1], branin(&x)));
    }
    std::fs::write(&ws, text).unwrap();
    let out = dir.join("run");
    let common = ["--quiet", "--no-trace"];
    let mut args = vec![
        "run",
        "--builtin",
        "branin",
        "--maximize",
        "--budget",
        "18",
        "--initial",
        "6",
        "--workers",
        "1",
        "--warm-start",
        path_str(&ws),
        "--out",
        path_str(&out),
    ];
    args.extend(common);
    let first = run(&args);
    let values = csv_values(&out);
    assert_eq!(values.len(), 18);
    let (t, y) = maximum(&values);
    assert_eq!(
        (first["best"]["trial"].as_u64(), first["best"]["y"].as_f64()),
        (Some(t), Some(y)),
        "{first:#}"
    );
    // Maximising reaches the corner's region, far above branin's typical values.
    assert!(y > 150.0, "largest {y}");
    let jb = journal_best(&out);
    assert_eq!(
        jb.iter().map(|p| p.0).collect::<Vec<_>>(),
        values.iter().map(|p| p.0).collect::<Vec<_>>(),
        "one journal result per trial, in trial order"
    );
    assert_eq!(
        jb.iter().map(|p| p.1).collect::<Vec<_>>(),
        running_max(&values),
        "the journal's best_y is the running maximum (warm-start lines included)"
    );
    check_report(&out, &values, "run");

    let mut args = vec!["run", "--resume", path_str(&out), "--budget", "26"];
    args.extend(common);
    let resumed = run(&args);
    let values = csv_values(&out);
    assert_eq!(values.len(), 26);
    let (t, y) = maximum(&values);
    assert_eq!(
        (
            resumed["best"]["trial"].as_u64(),
            resumed["best"]["y"].as_f64()
        ),
        (Some(t), Some(y)),
        "{resumed:#}"
    );
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["best"], resumed["best"]);
    assert_eq!(
        journal_best(&out).iter().map(|p| p.1).collect::<Vec<_>>(),
        running_max(&values),
        "after the resume"
    );
    check_report(&out, &values, "resumed run");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A `krigopt serve` child with a reader thread, so a hung server fails the test.
struct Session {
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    id: u64,
}

impl Session {
    fn start(args: &[&str]) -> Session {
        let mut child = Command::new(krigopt_bin())
            .arg("serve")
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawn krigopt serve");
        let stdout = child.stdout.take().unwrap();
        let (tx, rx) = channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Session {
            stdin: child.stdin.take(),
            child,
            lines: rx,
            id: 0,
        }
    }

    fn ok(&mut self, method: &str, params: Value) -> Value {
        self.id += 1;
        let req = json!({"jsonrpc": "2.0", "id": self.id, "method": method, "params": params});
        let stdin = self.stdin.as_mut().unwrap();
        writeln!(stdin, "{req}").unwrap();
        stdin.flush().unwrap();
        let line = self
            .lines
            .recv_timeout(Duration::from_secs(60))
            .unwrap_or_else(|e| panic!("{method}: no answer ({e})"));
        let v: Value = serde_json::from_str(&line).unwrap();
        assert!(v.get("error").is_none(), "{method}: {v}");
        v["result"].clone()
    }

    /// Asks and tells branin's value one trial at a time, `n` times (or until done); each
    /// `tell`'s best is checked against the running maximum of `told`.
    fn drive(&mut self, n: usize, told: &mut Vec<(u64, f64)>) {
        for _ in 0..n {
            let r = self.ok("ask", json!({"n": 1}));
            let Some(t) = r["trials"].as_array().and_then(|a| a.first()).cloned() else {
                break;
            };
            let x = floats(&t["x"]);
            let y = branin(&x);
            let reply = self.ok("tell", json!({"trial": t["trial"], "y": y}));
            told.push((t["trial"].as_u64().unwrap(), y));
            let (bt, by) = maximum(told);
            assert_eq!(
                (reply["best"]["trial"].as_u64(), reply["best"]["y"].as_f64()),
                (Some(bt), Some(by)),
                "tell's best after {} results: {reply}",
                told.len()
            );
        }
    }

    fn end(mut self) {
        drop(self.stdin.take());
        let status = self.child.wait().unwrap();
        assert_eq!(status.code(), Some(0));
    }
}

#[test]
fn a_maximizing_serve_session_and_its_resume_report_the_largest_told_value() {
    let dir = scratch_dir("maximize-serve");
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "[[problem.inputs]]\nname = \"x0\"\nlower = -5.0\nupper = 10.0\n\n\
         [[problem.inputs]]\nname = \"x1\"\nlower = 0.0\nupper = 15.0\n",
    )
    .unwrap();
    let out = dir.join("out");
    let mut s = Session::start(&[
        "--space",
        path_str(&space),
        "--maximize",
        "--budget",
        "20",
        "--out",
        path_str(&out),
    ]);
    let init = s.ok("initialize", json!({}));
    assert_eq!(init["problem"]["direction"], "maximize", "{init}");
    let mut told = Vec::new();
    s.drive(12, &mut told);
    let (t, y) = maximum(&told);
    let best = s.ok("best", json!({}));
    assert_eq!(
        (best["trial"].as_u64(), best["y"].as_f64()),
        (Some(t), Some(y))
    );
    s.end();

    let mut s = Session::start(&["--resume", path_str(&out)]);
    s.drive(20, &mut told);
    assert_eq!(told.len(), 20, "the session's budget");
    let (t, y) = maximum(&told);
    let best = s.ok("best", json!({}));
    assert_eq!(
        (best["trial"].as_u64(), best["y"].as_f64()),
        (Some(t), Some(y)),
        "after the resume"
    );
    s.end();
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(
        (
            summary["best"]["trial"].as_u64(),
            summary["best"]["y"].as_f64()
        ),
        (Some(t), Some(y))
    );
    told.sort_by_key(|p| p.0);
    assert_eq!(
        journal_best(&out).iter().map(|p| p.1).collect::<Vec<_>>(),
        running_max(&told),
        "the session journal's best_y"
    );
    check_report(&out, &told, "serve");
    let _ = std::fs::remove_dir_all(&dir);
}
