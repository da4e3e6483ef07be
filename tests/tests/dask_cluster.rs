//! `examples/dask_cluster/driver.py` on a real Dask LocalCluster (2 worker processes, one
//! thread each, on localhost): 40 branin evaluations with 4 in flight, one worker killed
//! midway. Every trial must be told exactly once (the engine's journal and the driver's log)
//! and the optimum found.
//!
//! The Python interpreter is `$KRIGOPT_DASK_PYTHON` (`.ci/run` points it at a venv with
//! `dask[distributed]`). Without it, `python3` is used if it can `import distributed`; else the
//! test prints a SKIPPED line and passes.

use krigopt_tests::{describe, krigopt_bin, run_with_limit, scratch_dir, workspace_root};
use serde_json::Value;
use std::collections::BTreeMap;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BUDGET: u64 = 40;

/// The interpreter to use, or None (after printing why) when Dask is not available.
fn dask_python() -> Option<String> {
    if let Some(p) = std::env::var_os("KRIGOPT_DASK_PYTHON") {
        return Some(p.to_string_lossy().into_owned());
    }
    let ok = Command::new("python3")
        .args(["-c", "import distributed"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if ok {
        Some("python3".into())
    } else {
        eprintln!(
            "SKIPPED: dask_cluster: KRIGOPT_DASK_PYTHON is unset and python3 cannot import \
             distributed (pip install 'dask[distributed]' into a venv and set \
             KRIGOPT_DASK_PYTHON to its python)"
        );
        None
    }
}

/// How many times each trial number occurs in a JSON-lines file (lines passing `keep`).
fn trial_counts(path: &std::path::Path, keep: impl Fn(&Value) -> bool) -> BTreeMap<u64, usize> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut counts = BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        let v: Value = serde_json::from_str(line).unwrap_or_else(|e| panic!("{e}: {line}"));
        if keep(&v) {
            let t = v["trial"]
                .as_u64()
                .unwrap_or_else(|| panic!("no trial: {line}"));
            *counts.entry(t).or_insert(0) += 1;
        }
    }
    counts
}

#[test]
fn dask_driver_survives_a_lost_worker_and_tells_every_trial_once() {
    let Some(python) = dask_python() else {
        return;
    };
    let started = Instant::now();
    let dir = scratch_dir("dask-cluster");
    let out_dir = dir.join("serve");
    let log = dir.join("trials.jsonl");
    let driver = workspace_root().join("examples/dask_cluster/driver.py");
    let o = run_with_limit(
        Command::new(&python)
            .arg(&driver)
            .arg("--krigopt")
            .arg(krigopt_bin())
            .args(["--objective", "branin", "--sleep", "0.15"])
            .args([
                "--budget",
                &BUDGET.to_string(),
                "--q",
                "4",
                "--workers",
                "2",
            ])
            .args(["--kill-worker-after", "12"])
            .arg("--out")
            .arg(&out_dir)
            .arg("--log")
            .arg(&log)
            .arg("--checkpoint")
            .arg(dir.join("state.bin"))
            .env("PYTHONUNBUFFERED", "1"),
        Duration::from_secs(80),
    );
    assert!(o.status.success(), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    let v: Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {}", describe(&o)));

    // The kill happened while the worker was running trials, and they were sent again.
    let killed = v["killed_workers"].as_array().expect("killed_workers");
    assert_eq!(killed.len(), 1, "{}", describe(&o));
    let lost: Vec<u64> = killed[0]["trials"]
        .as_array()
        .expect("trials of the killed worker")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    assert!(
        !lost.is_empty(),
        "the killed worker ran nothing: {}",
        describe(&o)
    );
    let resubmitted: Vec<u64> = v["resubmitted"]
        .as_array()
        .expect("resubmitted")
        .iter()
        .filter_map(Value::as_u64)
        .collect();
    for t in &lost {
        assert!(
            resubmitted.contains(t),
            "trial {t} lost but not re-submitted: {}",
            describe(&o)
        );
    }

    // Exactly once, by the engine's journal and by the driver's log.
    let all: Vec<u64> = (0..BUDGET).collect();
    let journal = trial_counts(&out_dir.join("journal.jsonl"), |r| r["kind"] == "result");
    assert_eq!(
        journal.keys().copied().collect::<Vec<_>>(),
        all,
        "{}",
        describe(&o)
    );
    assert!(journal.values().all(|&c| c == 1), "journal {journal:?}");
    let logged = trial_counts(&log, |_| true);
    assert_eq!(
        logged.keys().copied().collect::<Vec<_>>(),
        all,
        "{}",
        describe(&o)
    );
    assert!(logged.values().all(|&c| c == 1), "driver log {logged:?}");
    assert_eq!(v["evaluations"], BUDGET, "{}", describe(&o));
    assert_eq!(v["told"], BUDGET, "{}", describe(&o));
    assert_eq!(
        v["pending"].as_array().map(Vec::len),
        Some(0),
        "{}",
        describe(&o)
    );

    // Checkpointed every 10 results and at the end.
    assert!(dir.join("state.bin").is_file(), "{}", describe(&o));
    assert!(v["checkpoints"].as_u64() >= Some(4), "{}", describe(&o));

    // The best is found: it is the lowest value the engine was told (checked against its own
    // journal), and the search reached one of branin's three basins (minimum 0.397887; the
    // initial design's best is typically above 10). With 4 results in flight, which points are
    // proposed depends on the order results arrive in, so the value itself varies from run to
    // run (0.398 to about 1.3 seen in 40 evaluations); a tighter bound would make this test
    // flaky rather than stricter.
    let y = v["best"]["y"].as_f64().expect("best y");
    let journal_min = std::fs::read_to_string(out_dir.join("journal.jsonl"))
        .expect("journal")
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|r| r["kind"] == "result")
        .filter_map(|r| r["y"].as_f64())
        .fold(f64::INFINITY, f64::min);
    assert_eq!(
        y,
        journal_min,
        "best is the journal's minimum: {}",
        describe(&o)
    );
    assert!(
        y < 2.0,
        "branin best {y} after {BUDGET} evaluations: {}",
        describe(&o)
    );
    eprintln!(
        "dask_cluster: best {y:.4}, lost trials {lost:?} re-submitted, {:.1} s",
        started.elapsed().as_secs_f64()
    );
}
