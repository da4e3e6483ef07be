//! How `krigopt run` behaves for a user connecting their own simulator (issue 18): a broken
//! worker stops the run early with a message that names the cause and the log, the adaptive
//! phase keeps every worker busy, the default dispatch does not depend on timing, and the
//! results are files a spreadsheet opens.

use krigopt_tests::{
    describe, have, journal_results, krigopt_timed, path_str, scratch_dir, stderr_text,
};
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);

fn run(args: &[&str]) -> std::process::Output {
    krigopt_timed(args, &[], LIMIT)
}

/// The faulty worker with every default fault band off and `kind` over the whole box.
fn faulty_everywhere(kind: &str) -> String {
    format!(
        r#"regions={{"crash":false,"hang":false,"garbage":false,"nan":false,"fail":false,"error":false,"{kind}":[0,10.01]}}"#
    )
}

/// Each mistake a new worker makes stops the run within N + 1 evaluations (N = 5 failures in
/// a row with the same message), exits non-zero, and says what is wrong and where the worker's
/// log is.
#[test]
fn broken_workers_stop_early_and_say_why() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("broken-workers");
    for (kind, needles) in [
        ("list_y", &["y", "array"][..]),
        ("crash", &["exited with status 3"][..]),
        ("debug", &["stderr"][..]),
        ("noflush", &["flush"][..]),
    ] {
        let out_dir = dir.join(kind);
        let regions = faulty_everywhere(kind);
        let out = run(&[
            "run",
            "--exec",
            "python3 examples/faulty_worker/faulty.py",
            "--set",
            &regions,
            "--eval-timeout",
            "1",
            "--budget",
            "20",
            "--workers",
            "2",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ]);
        assert_ne!(out.status.code(), Some(0), "{kind}: {}", describe(&out));
        let told = journal_results(&out_dir).len();
        assert!(told <= 6, "{kind}: {told} evaluations told before stopping");
        let err = stderr_text(&out);
        for n in needles {
            assert!(err.contains(n), "{kind}: the message lacks {n:?}:\n{err}");
        }
        assert!(
            err.contains(&format!("{}", out_dir.join("workers").display())),
            "{kind}: the message does not name the worker log folder:\n{err}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Start and end times of the evaluations of every adaptive (strategy) trial.
fn adaptive_intervals(dir: &Path) -> Vec<(f64, f64)> {
    journal_results(dir)
        .iter()
        .filter(|r| r["origin"] == "strategy")
        .map(|r| {
            let o = &r["outputs"];
            (
                o["t_start"].as_f64().expect("t_start"),
                o["t_end"].as_f64().expect("t_end"),
            )
        })
        .collect()
}

/// The largest number of intervals that overlap at one moment.
fn max_overlap(intervals: &[(f64, f64)]) -> usize {
    let mut events: Vec<(f64, i32)> = intervals
        .iter()
        .flat_map(|&(a, b)| [(a, 1), (b, -1)])
        .collect();
    events.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let (mut now, mut max) = (0i32, 0i32);
    for (_, d) in events {
        now += d;
        max = max.max(now);
    }
    max as usize
}

fn sleeping_run(out_dir: &Path, extra: &[&str], jitter: &str) -> std::process::Output {
    let mut args = vec![
        "run",
        "--exec",
        "python3 examples/python_exec/evaluator.py",
        "--set",
        "sleep=0.25",
        "--set",
        "report_times=true",
        "--set",
        jitter,
        "--budget",
        "22",
        "--workers",
        "4",
        "--quiet",
        "--out",
        path_str(out_dir),
    ];
    args.extend_from_slice(extra);
    run(&args)
}

/// With --workers 4, the adaptive phase keeps four evaluations in flight (by default, as
/// batches of four; with --async, a new point whenever one finishes).
#[test]
fn four_workers_keep_four_evaluations_in_flight() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("in-flight");
    for (name, extra) in [("batch", &[][..]), ("async", &["--async"][..])] {
        let out_dir = dir.join(name);
        let out = sleeping_run(&out_dir, extra, "sleep_jitter=0");
        assert!(out.status.success(), "{name}: {}", describe(&out));
        let intervals = adaptive_intervals(&out_dir);
        assert_eq!(
            intervals.len(),
            16,
            "{name}: 22 trials, 6 of them the design"
        );
        assert_eq!(max_overlap(&intervals), 4, "{name}: {intervals:?}");
        let config = std::fs::read_to_string(out_dir.join("config.toml")).expect("config");
        assert!(
            config.contains("batch = 4"),
            "{name}: the batch is recorded:\n{config}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same seed and configuration give the same trials whatever the timing (the default
/// dispatch); the evaluations' durations vary at random between the two runs.
#[test]
fn the_default_dispatch_does_not_depend_on_timing() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("timing");
    let points = |d: &Path| -> Vec<Value> {
        journal_results(d)
            .iter()
            .map(|r| serde_json::json!([r["trial"], r["x"], r["y"]]))
            .collect()
    };
    let a = dir.join("a");
    let b = dir.join("b");
    for d in [&a, &b] {
        let out = sleeping_run(d, &[], "sleep_jitter=0.2");
        assert!(out.status.success(), "{}", describe(&out));
    }
    assert_eq!(points(&a), points(&b));
    let _ = std::fs::remove_dir_all(&dir);
}

/// trials.csv names every input and output and loads with Python's csv module (and pandas
/// when it is installed).
#[test]
fn trials_csv_opens_in_python_with_names() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("trials-csv");
    let out = run(&["init", path_str(&dir)]);
    assert!(out.status.success(), "{}", describe(&out));
    let out = krigopt_timed(
        &[
            "run",
            "--config",
            path_str(&dir.join("problem.toml")),
            "--exec",
            &format!("python3 {}", path_str(&dir.join("worker.py"))),
            "--budget",
            "15",
            "--quiet",
            "--out",
            path_str(&dir.join("run")),
        ],
        &[],
        LIMIT,
    );
    assert!(out.status.success(), "{}", describe(&out));
    let script = r#"
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1], newline="")))
assert len(rows) == 15, len(rows)
for col in ["trial", "origin", "status", "gain", "filter_s", "y", "y_std", "overshoot", "replicates", "wall_time", "message"]:
    assert col in rows[0], (col, list(rows[0]))
assert all(r["status"] == "ok" for r in rows)
assert abs(float(rows[3]["overshoot"]) - abs(float(rows[3]["gain"]) - 1.5)) < 1e-12
try:
    import pandas
except ImportError:
    print("csv ok")
else:
    df = pandas.read_csv(sys.argv[1])
    assert df.shape[0] == 15 and df["y"].min() >= 0
    print("pandas ok")
"#;
    let py = std::process::Command::new("python3")
        .arg("-c")
        .arg(script)
        .arg(dir.join("run").join("trials.csv"))
        .output()
        .expect("python3");
    assert!(py.status.success(), "{}", describe(&py));
    let _ = std::fs::remove_dir_all(&dir);
}

/// The trials of a run's journal as (trial, x, y, seed).
fn journal_trials(d: &Path) -> Vec<Value> {
    journal_results(d)
        .iter()
        .map(|r| serde_json::json!([r["trial"], r["x"], r["y"], r["seed"]]))
        .collect()
}

/// Runs hartmann6 to 26 evaluations, extends it with `--resume DIR --budget 46`, and runs 46
/// from the start, two points per adaptive step (the 14-point design plus 6 steps: the
/// extension starts on a step boundary); returns (extended, straight, short before the
/// extension).
fn extend_and_compare(dir: &Path, strategy: &[&str]) -> (Vec<Value>, Vec<Value>, Vec<Value>) {
    let short = dir.join("short");
    let long = dir.join("long");
    for (d, budget) in [(&short, "26"), (&long, "46")] {
        let mut args = vec![
            "run",
            "--builtin",
            "hartmann6",
            "--workers",
            "2",
            "--batch",
            "2",
            "--budget",
            budget,
            "--quiet",
            "--out",
            path_str(d),
        ];
        args.extend_from_slice(strategy);
        let out = run(&args);
        assert!(out.status.success(), "{}", describe(&out));
    }
    let before = journal_trials(&short);
    assert_eq!(before.len(), 26);
    let out = run(&[
        "run",
        "--resume",
        path_str(&short),
        "--budget",
        "46",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    assert!(!stderr_text(&out).contains("error"), "{}", describe(&out));
    (journal_trials(&short), journal_trials(&long), before)
}

/// `--resume DIR --budget N` extends a finished run. With a strategy whose proposals do not
/// depend on the budget (EI), and the extension starting on a batch boundary, the extended run
/// equals a run made with the larger budget from the start, bit for bit; with the default candidate strategy, whose DYCORS schedule is a
/// function of the budget (docs/cli.md, "Determinism"), the first trials are kept as they
/// were and the extension continues from them to the new budget.
#[test]
fn an_extended_run_equals_the_longer_run() {
    let dir = scratch_dir("extend");
    let (a, b, _) = extend_and_compare(&dir.join("ei"), &["--strategy", "ei"]);
    assert_eq!(a.len(), 46);
    if let Some(i) = (0..46).find(|&i| a[i] != b[i]) {
        panic!("trial {i} differs:\n extended {}\n straight {}", a[i], b[i]);
    }
    let (a, b, before) = extend_and_compare(&dir.join("candidate"), &[]);
    assert_eq!(a.len(), 46);
    assert_eq!(
        a[..26],
        before[..],
        "the extension rewrote the first 26 trials"
    );
    // The straight run agrees up to the end of the initial design (which does not depend on
    // the budget); the trial numbers of the extension follow on without a gap.
    assert_eq!(a[..14], b[..14]);
    for (i, t) in a.iter().enumerate() {
        assert_eq!(t[0], serde_json::json!(i), "trial numbers: {a:?}");
    }
    // A budget below what was used is refused.
    let short = dir.join("candidate").join("short");
    let out = run(&[
        "run",
        "--resume",
        path_str(&short),
        "--budget",
        "10",
        "--quiet",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let _ = std::fs::remove_dir_all(&dir);
}
