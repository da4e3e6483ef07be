//! Typed inputs end to end (issue 14, docs/design.md "Problem model"):
//!
//! - every design and every strategy, and a resumed run, ask only valid points of a space with
//!   an integer, an ordinal, a log-scaled and a fixed input (the property is checked on every
//!   journaled point, against the problem file, not against the engine's own snapping);
//! - the microgrid FOPID with λ = μ = 1 fixed is the PID, trial for trial, bit for bit.

use krigopt_tests::{
    describe, floats, journal_results, krigopt, path_str, plugin_cdylib, scratch_dir,
};
use serde_json::{json, Value};
use std::path::Path;

/// sphere in 4-D refined by a problem file: x1 integer in [-3, 4], x2 ordinal, x3 fixed,
/// x4 continuous on a log scale in [0.01, 5].
const PROBLEM: &str = r#"
[[problem.inputs]]
name = "x1"
type = "integer"
lower = -3
upper = 4

[[problem.inputs]]
name = "x2"
type = "ordinal"
levels = [-4.0, -1.0, 0.0, 2.5]

[[problem.inputs]]
name = "x3"
fixed = 1.5

[[problem.inputs]]
name = "x4"
lower = 0.01
upper = 5.0
scale = "log"
"#;

const LEVELS: [f64; 4] = [-4.0, -1.0, 0.0, 2.5];

/// Why `x` is not a point of [`PROBLEM`], if it is not.
fn violation(x: &[f64]) -> Option<String> {
    if x.len() != 4 {
        return Some(format!("{} values", x.len()));
    }
    if x[0].fract() != 0.0 || !(-3.0..=4.0).contains(&x[0]) {
        return Some(format!("x1 = {} is not an integer of [-3, 4]", x[0]));
    }
    if !LEVELS.contains(&x[1]) {
        return Some(format!("x2 = {} is not a level", x[1]));
    }
    if x[2] != 1.5 {
        return Some(format!("x3 = {} is not its fixed 1.5", x[2]));
    }
    if !(0.01..=5.0).contains(&x[3]) {
        return Some(format!("x4 = {} is outside [0.01, 5]", x[3]));
    }
    None
}

fn xs(dir: &Path) -> Vec<Vec<f64>> {
    journal_results(dir)
        .iter()
        .map(|r| floats(&r["x"]))
        .collect()
}

fn check_all(dir: &Path, what: &str) -> usize {
    let points = xs(dir);
    for (i, x) in points.iter().enumerate() {
        if let Some(v) = violation(x) {
            panic!("{what}: trial {i} x = {x:?}: {v}");
        }
    }
    // No two trials at the same point (rounding redraws instead of repeating).
    for i in 0..points.len() {
        for j in 0..i {
            assert_ne!(points[i], points[j], "{what}: trials {j} and {i} coincide");
        }
    }
    points.len()
}

#[test]
fn every_design_and_strategy_asks_only_valid_points_also_across_resume() {
    let dir = scratch_dir("problem-model");
    let cfg = dir.join("problem.toml");
    std::fs::write(&cfg, PROBLEM).unwrap();
    let mut cases: Vec<Vec<&str>> = Vec::new();
    for design in ["slhd", "lhs"] {
        for strategy in ["candidate", "ei", "lcb", "random", "ei-candidate"] {
            cases.push(vec!["--design", design, "--strategy", strategy]);
        }
    }
    cases.push(vec!["--strategy", "ga"]);
    cases.push(vec!["--preset", "regis-shoemaker"]);
    for (k, case) in cases.iter().enumerate() {
        let out_dir = dir.join(format!("case{k}"));
        let budget = if case.contains(&"ga") { "20" } else { "24" };
        let mut args = vec![
            "run",
            "--builtin",
            "sphere",
            "--set",
            "dim=4",
            "--config",
            path_str(&cfg),
            "--budget",
            budget,
            "--initial",
            "10",
            "--workers",
            "2",
            "--quiet",
            "--no-trace",
            "--out",
            path_str(&out_dir),
        ];
        args.extend_from_slice(case);
        let out = krigopt(&args);
        assert!(out.status.success(), "{case:?}: {}", describe(&out));
        let n = check_all(&out_dir, &format!("{case:?}"));
        assert_eq!(n.to_string(), budget, "{case:?}");
        let summary: Value = serde_json::from_slice(&out.stdout).expect("summary");
        let best = floats(&summary["best"]["x"]);
        assert_eq!(violation(&best), None, "{case:?}: best {best:?}");
    }

    // Across a resume: a run extended from 16 to 30 evaluations keeps asking valid points.
    let out_dir = dir.join("resumed");
    let first = krigopt(&[
        "run",
        "--builtin",
        "sphere",
        "--set",
        "dim=4",
        "--config",
        path_str(&cfg),
        "--budget",
        "16",
        "--initial",
        "10",
        "--quiet",
        "--no-trace",
        "--out",
        path_str(&out_dir),
    ]);
    assert!(first.status.success(), "{}", describe(&first));
    let out = krigopt(&[
        "run",
        "--resume",
        path_str(&out_dir),
        "--budget",
        "30",
        "--quiet",
        "--no-trace",
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    assert_eq!(check_all(&out_dir, "resumed"), 30);
    let _ = std::fs::remove_dir_all(&dir);
}

/// (trial, the gains, y, seed) of every told trial.
fn gains_trials(dir: &Path) -> Vec<Value> {
    journal_results(dir)
        .iter()
        .map(|r| {
            let x = r["x"].as_array().expect("x");
            json!([r["trial"], x[..3], r["y"], r["seed"], r["outputs"]])
        })
        .collect()
}

#[test]
fn fopid_with_unit_orders_fixed_is_the_pid_bit_for_bit() {
    let so = plugin_cdylib("krigopt-microgrid");
    let dir = scratch_dir("fopid-fixed");
    let cfg = dir.join("fixed.toml");
    std::fs::write(
        &cfg,
        "[[problem.inputs]]\nname = \"lambda\"\nfixed = 1.0\n\n\
         [[problem.inputs]]\nname = \"mu\"\nfixed = 1.0\n",
    )
    .unwrap();
    let run = |tag: &str, extra: &[&str]| {
        let d = dir.join(tag);
        let mut args = vec![
            "run",
            "--plugin",
            path_str(&so),
            "--set",
            "t_end=20",
            "--set",
            "t_cost=5",
            "--budget",
            "14",
            "--initial",
            "8",
            "--repeats",
            "2",
            "--seed",
            "11",
            "--quiet",
            "--no-trace",
            "--out",
            path_str(&d),
        ];
        args.extend_from_slice(extra);
        let out = krigopt(&args);
        assert!(out.status.success(), "{tag}: {}", describe(&out));
        d
    };
    let pid = run("pid", &["--set", "controller=pid"]);
    let fopid = run(
        "fopid",
        &["--set", "controller=fopid", "--config", path_str(&cfg)],
    );
    let (a, b) = (gains_trials(&pid), gains_trials(&fopid));
    assert_eq!(a.len(), 14);
    if let Some(i) = (0..a.len()).find(|&i| a[i] != b[i]) {
        panic!("trial {i} differs:\n pid   {}\n fopid {}", a[i], b[i]);
    }
    // The FOPID's trials carry the fixed orders.
    for r in journal_results(&fopid) {
        assert_eq!(r["x"][3], 1.0);
        assert_eq!(r["x"][4], 1.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}
