//! `krigopt reproduce calibrate` end to end, tiny (a 36-trial search on 2 realizations per J, a
//! held-out re-optimisation of 2 runs of 12 evaluations, and a 30 s simulated horizon instead of
//! 220 s so that the debug build stays quick; the objective itself is checked against direct
//! simulations in the paper crate's unit tests): it writes every file of its report, no trial
//! leaves the knob ranges docs/microgrid.md documents, the held-out Table 2 is the statistics
//! of the stored re-optimisation runs, a calibration killed with SIGKILL and started again
//! finishes with exactly the trials and report of an uninterrupted one, a finished calibration
//! rerun computes nothing new, and a folder of other settings is refused.

use krigopt_tests::{
    describe, kill_after_results, krigopt_microgrid, microgrid_command, scratch_dir,
};
use serde_json::Value;
use std::path::Path;
use std::time::Duration;

const BUDGET: usize = 36;
/// Held-out runs per row and controller.
const RUNS: usize = 2;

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
        "2",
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
        // A short horizon (cost window 20-30 s): the command's behaviour, not the paper's
        // numbers, is under test here.
        "--set",
        "t_end=30",
        "--set",
        "t_cost=20",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn run(out: &Path, seed: &str) -> std::process::Output {
    let a = args(out, seed);
    krigopt_microgrid(&a.iter().map(String::as_str).collect::<Vec<_>>())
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
    for k in [
        "fo_integral",
        "storage_rate",
        "noise_hold",
        "N_d",
        "participation",
    ] {
        assert!(knobs.contains(&format!("| {k} |")), "knobs.md lacks {k}");
    }
    knobs_stay_in_their_documented_ranges(&full);
    heldout_table2_is_computed_from_the_stored_runs(&full.join("heldout/literal"));
    let heldout = read(&full.join("heldout.md"));
    assert!(heldout.contains("Table 4 at the paper's controllers: directions agreeing"));
    assert!(full.join("heldout/literal/table2.md").is_file());
    // The preset's --set line is accepted by the reproduction (keys and values valid).
    let sets = read(&full.join("calibrated.sets"));
    assert!(
        sets.trim().is_empty() || sets.starts_with("--set "),
        "{sets}"
    );

    // Kill -9 during the design and during the strategy phase, then start again.
    for cut in [6usize, 30] {
        let dir = base.join(format!("cut{cut}"));
        let a = args(&dir, "3");
        let told = kill_after_results(
            &mut microgrid_command(&a.iter().map(String::as_str).collect::<Vec<_>>()),
            &dir.join("search/journal.jsonl"),
            cut,
            Duration::from_secs(120),
        );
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

    // Another seed searches other points: the paper crate's search test (the design alone
    // differs, without a whole calibration here).
    // Another --calib-realizations in a calibration's folder is refused, not resumed.
    let mut a = args(&full, "3");
    let i = a
        .iter()
        .position(|s| s == "--calib-realizations")
        .expect("flag");
    a[i + 1] = "3".into();
    let refused = krigopt_microgrid(&a.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(refused.status.code(), Some(2), "{}", describe(&refused));
    assert!(String::from_utf8_lossy(&refused.stderr).contains("other settings"));
    let _ = std::fs::remove_dir_all(&base);
}

/// The knob table of docs/microgrid.md ("Calibration"): knob name → number of levels
/// (structural) or [lower, upper] (continuous), parsed from the document itself.
#[derive(Debug)]
enum DocRange {
    Levels(usize),
    Interval(f64, f64),
}

fn documented_knobs() -> Vec<(String, DocRange)> {
    let doc = read(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/microgrid.md"));
    let section = doc
        .split("## Calibration")
        .nth(1)
        .expect("docs/microgrid.md has a Calibration section");
    let mut knobs = Vec::new();
    for line in section.lines().filter(|l| l.starts_with("| `")) {
        // Cells split on unescaped pipes ("\|" separates levels inside a cell).
        let cells: Vec<String> = line
            .replace("\\|", "\u{1}")
            .split('|')
            .map(|c| c.trim().to_string())
            .collect();
        let name = cells[1].trim_matches('`').to_string();
        let range = cells[3].replace('\u{1}', "|");
        let parsed = if let Some(inner) = range.strip_prefix('[') {
            let nums: Vec<f64> = inner
                .split(']')
                .next()
                .expect("closing bracket")
                .split(',')
                .map(|v| v.trim().parse().expect("a number in a range"))
                .collect();
            DocRange::Interval(nums[0], nums[1])
        } else {
            DocRange::Levels(range.split('|').count())
        };
        knobs.push((name, parsed));
    }
    knobs
}

fn knobs_stay_in_their_documented_ranges(out: &Path) {
    let documented = documented_knobs();
    assert_eq!(documented.len(), 13, "{documented:?}");
    let csv = read(&out.join("search/trials.csv"));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), BUDGET);
    for (name, range) in &documented {
        let col = header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("trials.csv has no column for the documented knob {name}"));
        let mut moved = false;
        for r in &rows {
            let v: f64 = r[col].parse().expect("a knob value");
            match range {
                DocRange::Levels(n) => {
                    assert!(
                        v.fract() == 0.0 && v >= 0.0 && (v as usize) < *n,
                        "{name} = {v}"
                    )
                }
                DocRange::Interval(lo, hi) => assert!(v >= *lo && v <= *hi, "{name} = {v}"),
            }
            moved |= r[col] != rows[0][col];
        }
        assert!(moved, "the search never moved {name}");
    }
}

fn heldout_table2_is_computed_from_the_stored_runs(dir: &Path) {
    let csv = read(&dir.join("table2.csv"));
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).expect(n);
    let mut checked = 0;
    for line in lines {
        let cells: Vec<&str> = line.split(',').collect();
        let controller = cells[col("controller")];
        // The paper's row names (Table 2) and the folders of their runs.
        let id = match cells[col("optimizer")] {
            "Exponential" => "exp",
            "Gaussian" => "gauss",
            "Linear" => "lin",
            "Sphere" => "spherical",
            "Spline" => "spline",
            "GA" => "ga",
            other => panic!("table2.csv: unexpected optimizer row {other}"),
        };
        let label = id;
        let best: Vec<f64> = std::fs::read_dir(dir.join("runs").join(id).join(controller))
            .expect("the row's runs folder")
            .flatten()
            .map(|f| {
                let v: Value = serde_json::from_str(&read(&f.path())).expect("run JSON");
                assert_eq!(
                    (v["row"].as_str(), v["controller"].as_str()),
                    (Some(id), Some(controller))
                );
                v["best_y"].as_f64().expect("best_y")
            })
            .collect();
        assert_eq!(best.len(), RUNS, "{label} {controller}: stored runs");
        let j_min: f64 = cells[col("J_min")].parse().expect("J_min");
        let mean: f64 = cells[col("mean")].parse().expect("mean");
        let want_min = best.iter().copied().fold(f64::INFINITY, f64::min);
        let want_mean = best.iter().sum::<f64>() / best.len() as f64;
        assert_eq!(j_min, want_min, "{label} {controller}");
        assert!(
            (mean - want_mean).abs() <= 1e-12 * want_mean,
            "{label} {controller}"
        );
        checked += 1;
    }
    assert_eq!(checked, 12, "six rows by two controllers");
}
