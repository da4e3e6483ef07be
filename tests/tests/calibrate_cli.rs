//! `krigopt reproduce calibrate` end to end, tiny (a 36-trial search on 2 realizations per J, a
//! held-out re-optimisation of 1 run of 12 evaluations): it writes every file of its report,
//! a calibration killed with SIGKILL and started again finishes with exactly the trials and
//! report of an uninterrupted one, a finished calibration rerun computes nothing new, and
//! another seed searches other points.

use krigopt_tests::{describe, krigopt, krigopt_bin, scratch_dir};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BUDGET: usize = 36;

fn args(out: &Path, seed: &str) -> Vec<String> {
    [
        "reproduce",
        "calibrate",
        "--out",
        out.to_str().expect("utf-8 path"),
        "--calib-budget",
        "36",
        "--calib-initial",
        "26",
        "--calib-realizations",
        "2",
        "--calib-seed",
        seed,
        "--runs",
        "1",
        "--budget",
        "12",
        "--initial",
        "10",
        "--repeats",
        "1",
        "--realizations",
        "10",
        "--workers",
        "2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn run(out: &Path, seed: &str) -> std::process::Output {
    let a = args(out, seed);
    krigopt(&a.iter().map(String::as_str).collect::<Vec<_>>())
}

/// (trial, x, y) of the search's result records, floats as bits, in trial order.
fn trials(out: &Path) -> Vec<(u64, Vec<u64>, Option<u64>)> {
    let text = std::fs::read_to_string(out.join("search/journal.jsonl")).expect("journal");
    let mut v: Vec<_> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|r| r["kind"] == "result")
        .map(|r| {
            (
                r["trial"].as_u64().expect("trial"),
                r["x"]
                    .as_array()
                    .expect("x")
                    .iter()
                    .map(|x| x.as_f64().expect("number").to_bits())
                    .collect(),
                r["y"].as_f64().map(f64::to_bits),
            )
        })
        .collect();
    v.sort_by_key(|t| t.0);
    v
}

fn result_lines(out: &Path) -> usize {
    std::fs::read_to_string(out.join("search/journal.jsonl"))
        .map(|t| t.lines().filter(|l| l.contains("\"kind\":\"result\"")).count())
        .unwrap_or(0)
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The report files whose content must not depend on interruptions (timing.md does).
const REPORT: [&str; 6] = [
    "knobs.md",
    "fit.md",
    "heldout.md",
    "verdict.md",
    "calibrated.toml",
    "calibrated.sets",
];

#[test]
fn a_killed_calibration_resumes_to_the_same_result_and_the_report_is_complete() {
    let base = scratch_dir("calibrate");
    let full = base.join("full");
    let out = run(&full, "3");
    assert!(out.status.success(), "{}", describe(&out));
    let summary: Value = serde_json::from_slice(&out.stdout).expect("summary JSON on stdout");
    assert_eq!(summary["search_trials"], BUDGET);
    let reference = trials(&full);
    assert_eq!(reference.len(), BUDGET);
    // Trial 0 is the literal model; the best is no worse.
    let lit = f64::from_bits(reference[0].2.expect("literal value"));
    assert_eq!(summary["mismatch_literal"].as_f64(), Some(lit));
    assert!(summary["mismatch_calibrated"].as_f64().expect("mismatch") <= lit);
    for f in REPORT.iter().chain(&["timing.md", "summary.json"]) {
        assert!(full.join(f).is_file(), "{f} missing");
    }
    let knobs = read(&full.join("knobs.md"));
    for k in ["fo_integral", "storage_rate", "noise_hold", "N_d", "participation"] {
        assert!(knobs.contains(&format!("| {k} |")), "knobs.md lacks {k}");
    }
    let heldout = read(&full.join("heldout.md"));
    assert!(heldout.contains("Table 4 at the paper's controllers: directions agreeing"));
    assert!(full.join("heldout/literal/table2.md").is_file());
    // The preset's --set line is accepted by the reproduction (keys and values valid).
    let sets = read(&full.join("calibrated.sets"));
    assert!(sets.trim().is_empty() || sets.starts_with("--set "), "{sets}");

    // Kill -9 during the design and during the strategy phase, then start again.
    for cut in [6usize, 30] {
        let dir = base.join(format!("cut{cut}"));
        let mut child = Command::new(krigopt_bin())
            .args(args(&dir, "3"))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("start krigopt");
        let t0 = Instant::now();
        while result_lines(&dir) < cut && t0.elapsed() < Duration::from_secs(120) {
            if child.try_wait().ok().flatten().is_some() {
                break;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        let _ = child.kill();
        let _ = child.wait();
        let told = result_lines(&dir);
        assert!(
            told < BUDGET,
            "cut {cut}: the search finished before it was killed ({told} results)"
        );
        let out = run(&dir, "3");
        assert!(out.status.success(), "cut {cut}: {}", describe(&out));
        assert_eq!(trials(&dir), reference, "cut {cut}: trials differ");
        for f in REPORT {
            assert_eq!(
                read(&dir.join(f)),
                read(&full.join(f)),
                "cut {cut}: {f} differs"
            );
        }
    }

    // A finished calibration rerun computes nothing and writes the same report.
    let again = run(&full, "3");
    assert!(again.status.success(), "{}", describe(&again));
    let s: Value = serde_json::from_slice(&again.stdout).expect("summary");
    assert_eq!(s["search_trials_computed"], 0);
    assert_eq!(trials(&full), reference);

    // Another seed: other design points.
    let other = base.join("seed4");
    let out = run(&other, "4");
    assert!(out.status.success(), "{}", describe(&out));
    assert_ne!(trials(&other)[1].1, reference[1].1);
    // Another --calib-realizations in a calibration's folder is refused, not resumed.
    let mut a = args(&full, "3");
    let i = a.iter().position(|s| s == "--calib-realizations").expect("flag");
    a[i + 1] = "3".into();
    let refused = krigopt(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(refused.status.code(), Some(2), "{}", describe(&refused));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("other settings"));
    let _ = std::fs::remove_dir_all(&base);
}
