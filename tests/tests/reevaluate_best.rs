//! `[run] reevaluate_best = K` end to end (issue 16): the recommended trial is evaluated again
//! with K fresh seeds at the end, the summary records their mean, std and seeds, and a run
//! killed (SIGKILL) during the re-evaluation resumes without evaluating finished ones again.

use krigopt_tests::{describe, kill_when, krigopt, krigopt_bin, scratch_dir, workspace_root};
use serde_json::Value;
use std::collections::HashSet;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

const K: usize = 30;

/// A noisy exec worker (Gaussian noise from the seed, 50 ms per evaluation), 14 trials of 2
/// replicates, then K re-evaluations.
fn args(dir: &Path) -> Vec<String> {
    let worker = workspace_root().join("examples/python_exec/evaluator.py");
    [
        "run",
        "--exec",
        &format!("python3 {}", worker.display()),
        "--set",
        "noise=0.5",
        "--set",
        "sleep=0.05",
        "--budget",
        "14",
        "--initial",
        "6",
        "--repeats",
        "2",
        "--workers",
        "1",
        "--seed",
        "5",
        "--reevaluate-best",
        &K.to_string(),
        "--out",
        dir.to_str().unwrap(),
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn journal(dir: &Path) -> Vec<Value> {
    std::fs::read_to_string(dir.join("journal.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn reevaluations(dir: &Path) -> Vec<Value> {
    journal(dir)
        .into_iter()
        .filter(|r| r["kind"] == "reevaluation")
        .collect()
}

fn summary(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap()
}

fn python_available() -> bool {
    Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn the_recommendation_is_reevaluated_with_fresh_seeds_and_a_kill_resumes() {
    if !python_available() {
        eprintln!("SKIPPED: python3 is needed for the exec worker");
        return;
    }
    let base = scratch_dir("reevaluate");
    let full = base.join("full");
    let a: Vec<String> = args(&full);
    let out = krigopt(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert!(out.status.success(), "{}", describe(&out));
    let s = summary(&full);
    let r = &s["reevaluation"];
    // The model's recommendation (a stochastic evaluator with replicates has one).
    assert_eq!(r["recommended_by"], "best_predicted", "{s}");
    assert_eq!(r["trial"], s["best_predicted"]["trial"], "{s}");
    assert_eq!(r["x"], s["best_predicted"]["x"], "{s}");
    assert_eq!(r["count"], K as u64);
    let seeds: Vec<u64> = r["seeds"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert_eq!(seeds.len(), K);
    assert_eq!(seeds.iter().collect::<HashSet<_>>().len(), K, "distinct");
    let records = journal(&full);
    let used: HashSet<u64> = records
        .iter()
        .filter(|r| r["kind"] == "replicate" || r["kind"] == "result")
        .map(|r| r["seed"].as_u64().unwrap())
        .collect();
    assert!(seeds.iter().all(|s| !used.contains(s)), "fresh seeds");
    // The summary's mean and std are those of the journal's K evaluations, in index order.
    let rev = reevaluations(&full);
    assert_eq!(rev.len(), K);
    let mut ys = vec![f64::NAN; K];
    for e in &rev {
        let i = e["index"].as_u64().unwrap() as usize;
        assert_eq!(e["seed"].as_u64().unwrap(), seeds[i]);
        assert_eq!(e["trial"], r["trial"]);
        ys[i] = e["y"].as_f64().unwrap();
    }
    let mean = ys.iter().sum::<f64>() / K as f64;
    let sd = (ys.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / (K - 1) as f64).sqrt();
    assert!((r["mean"].as_f64().unwrap() - mean).abs() < 1e-12, "{r}");
    assert!((r["std"].as_f64().unwrap() - sd).abs() < 1e-12, "{r}");
    // The worker's noise has sd 0.5: the std of K draws is near it (χ² bounds, K = 30).
    assert!((0.3..0.75).contains(&sd), "sd {sd}");
    // The best_predicted record is in the journal too.
    assert!(
        records
            .iter()
            .any(|r| r["kind"] == "recommendation" && r["best_predicted"] == s["best_predicted"]),
        "no recommendation record"
    );

    // Killed during the re-evaluation, resumed: the same K evaluations, none done twice.
    let cut = base.join("cut");
    kill_when(
        Command::new(krigopt_bin()).args(args(&cut)),
        Duration::from_secs(120),
        || reevaluations(&cut).len() >= 8,
    );
    let before = reevaluations(&cut);
    assert!(
        !before.is_empty() && before.len() < K,
        "killed after {} re-evaluations",
        before.len()
    );
    let out = krigopt(&["run", "--resume", cut.to_str().unwrap()]);
    assert!(out.status.success(), "{}", describe(&out));
    let after = reevaluations(&cut);
    assert_eq!(after.len(), K, "every index once: {}", after.len());
    assert_eq!(
        after[..before.len()],
        before[..],
        "the finished ones are kept"
    );
    let indices: HashSet<u64> = after.iter().map(|e| e["index"].as_u64().unwrap()).collect();
    assert_eq!(indices.len(), K);
    let rs = summary(&cut);
    for key in ["trial", "x", "mean", "std", "seeds", "count"] {
        assert_eq!(rs["reevaluation"][key], r[key], "{key}");
    }
    // A finished run resumed again evaluates nothing more.
    let out = krigopt(&["run", "--resume", cut.to_str().unwrap()]);
    assert!(out.status.success(), "{}", describe(&out));
    assert_eq!(reevaluations(&cut).len(), K);
}
