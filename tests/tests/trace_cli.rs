//! Traces reach the user (issue 13): `krigopt eval --trace FILE.csv` and the best trial's trace
//! that `krigopt run` writes. The independent truth is the cost's definition (docs/microgrid.md,
//! "Simulation and cost"): ise = Σ Δf²·dt and isu = Σ u²·dt over the steps in (t_cost, t_end],
//! J = w·ise + ((1 − w)/K_n)·isu. Recomputed from the CSV, they must equal the outputs the same
//! evaluation reported, so the file is that evaluation, sample for sample.

use krigopt_tests::{describe, krigopt, path_str, plugin_cdylib, scratch_dir, stdout_json};
use std::path::Path;

/// A short horizon keeps the test quick: the cost window is (5, 20] s.
const SETS: [&str; 4] = ["--set", "t_end=20", "--set", "t_cost=5"];

struct Csv {
    header: Vec<String>,
    rows: Vec<Vec<f64>>,
}

impl Csv {
    fn read(p: &Path) -> Csv {
        let text = std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
        let mut lines = text.lines();
        let header = lines
            .next()
            .expect("a header")
            .split(',')
            .map(str::to_string)
            .collect();
        let rows = lines
            .map(|l| l.split(',').map(|c| c.parse::<f64>().unwrap()).collect())
            .collect();
        Csv { header, rows }
    }

    fn col(&self, name: &str) -> Vec<f64> {
        let k = self
            .header
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("no column {name} in {:?}", self.header));
        self.rows.iter().map(|r| r[k]).collect()
    }

    /// (ise, isu) by the rectangle rule over the samples with t in (5, 20].
    fn integrals(&self) -> (f64, f64) {
        let (t, df, u) = (self.col("t"), self.col("df"), self.col("u"));
        let dt = 0.01;
        let mut ise = 0.0;
        let mut isu = 0.0;
        for i in 0..t.len() {
            if t[i] > 5.0 + 1e-9 && t[i] <= 20.0 + 1e-9 {
                ise += df[i] * df[i] * dt;
                isu += u[i] * u[i] * dt;
            }
        }
        (ise, isu)
    }
}

fn close(a: f64, b: f64, rel: f64) -> bool {
    (a - b).abs() <= rel * a.abs().max(b.abs())
}

#[test]
fn eval_trace_is_the_evaluation_it_reports() {
    let so = plugin_cdylib("krigopt-microgrid");
    let dir = scratch_dir("eval-trace");
    let file = dir.join("t.csv");
    let mut args = vec![
        "eval",
        "--plugin",
        path_str(&so),
        "--set",
        "controller=pid",
        "--x",
        "1.2,0.8,0.3",
        "--seed",
        "5",
        "--repeats",
        "1",
        "--trace",
        path_str(&file),
    ];
    args.extend_from_slice(&SETS);
    let out = krigopt(&args);
    assert!(out.status.success(), "{}", describe(&out));
    let doc = stdout_json(&out);
    let csv = Csv::read(&file);
    assert_eq!(
        csv.header,
        [
            "t", "df", "u", "p_fc", "p_deg", "p_fess", "p_bess", "switch", "dp", "p_w_in", "p_wtg",
            "p_pv", "p_l"
        ]
    );
    assert_eq!(doc["trace"]["samples"], serde_json::json!(csv.rows.len()));
    let t = csv.col("t");
    assert_eq!(t.first(), Some(&0.0));
    assert!(close(*t.last().unwrap(), 20.0, 1e-9), "{:?}", t.last());
    assert!(t.windows(2).all(|w| close(w[1] - w[0], 0.01, 1e-6)));
    let (ise, isu) = csv.integrals();
    let reported = |k: &str| doc["outputs"][k].as_f64().unwrap();
    assert!(
        close(ise, reported("ise"), 1e-9),
        "{ise} {}",
        reported("ise")
    );
    assert!(
        close(isu, reported("isu"), 1e-9),
        "{isu} {}",
        reported("isu")
    );
    let j = 0.7 * ise + 0.3 / 1e4 * isu;
    assert!(
        close(j, doc["y"].as_f64().unwrap(), 1e-9),
        "{j} {}",
        doc["y"]
    );
    let max_df = csv.col("df").iter().fold(0f64, |m, v| m.max(v.abs()));
    assert!(reported("max_abs_df") <= max_df * (1.0 + 1e-12));
    // The plot is beside the CSV, one panel per series.
    let svg = std::fs::read_to_string(dir.join("t.svg")).expect("t.svg");
    assert_eq!(svg.matches("<svg ").count(), 13);

    // Keeping every 10th sample keeps exactly those rows.
    let every = dir.join("every.csv");
    let mut args2 = args.clone();
    let k = args2.iter().position(|a| *a == path_str(&file)).unwrap();
    args2[k] = path_str(&every);
    args2.extend_from_slice(&["--trace-every", "10"]);
    let out = krigopt(&args2);
    assert!(out.status.success(), "{}", describe(&out));
    let thin = Csv::read(&every);
    let kept: Vec<&Vec<f64>> = csv.rows.iter().step_by(10).collect();
    assert_eq!(thin.rows.len(), kept.len());
    assert!(thin.rows.iter().zip(kept).all(|(a, b)| a == b));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn eval_trace_refuses_an_evaluator_without_traces() {
    let dir = scratch_dir("eval-trace-none");
    let file = dir.join("t.csv");
    let out = krigopt(&[
        "eval",
        "--builtin",
        "branin",
        "--x",
        "1,2",
        "--trace",
        path_str(&file),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--trace") && e.contains("declares no traces"),
        "{e}"
    );
    assert!(!file.exists());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_run_writes_its_best_trials_trace() {
    let so = plugin_cdylib("krigopt-microgrid");
    let dir = scratch_dir("run-trace");
    let run_dir = dir.join("run");
    let mut args = vec![
        "run",
        "--plugin",
        path_str(&so),
        "--set",
        "controller=pid",
        "--budget",
        "12",
        "--initial",
        "8",
        "--repeats",
        "1",
        "--quiet",
        "--out",
        path_str(&run_dir),
    ];
    args.extend_from_slice(&SETS);
    let out = krigopt(&args);
    assert!(out.status.success(), "{}", describe(&out));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run_dir.join("summary.json")).unwrap())
            .unwrap();
    let csv = Csv::read(&run_dir.join("best_trace.csv"));
    let (ise, isu) = csv.integrals();
    let best = summary["best"]["y"].as_f64().unwrap();
    let j = 0.7 * ise + 0.3 / 1e4 * isu;
    assert!(close(j, best, 1e-9), "trace J {j}, best y {best}");
    let svg = std::fs::read_to_string(run_dir.join("best_trace.svg")).unwrap();
    assert!(svg.contains(&format!("trial {}", summary["best"]["trial"])));
    let html = std::fs::read_to_string(run_dir.join("report.html")).unwrap();
    assert!(html.contains(r#"id="fig-trace""#) && html.contains("best_trace.csv"));

    // --no-trace writes none, and neither does an evaluator without traces.
    for (tag, extra) in [
        ("no-trace", vec!["--plugin", path_str(&so), "--no-trace"]),
        ("branin", vec!["--builtin", "branin"]),
    ] {
        let d = dir.join(tag);
        let mut a = vec![
            "run",
            "--budget",
            "10",
            "--initial",
            "6",
            "--quiet",
            "--out",
        ];
        a.push(path_str(&d));
        a.extend(extra);
        if tag == "no-trace" {
            a.extend_from_slice(&["--set", "controller=pid", "--repeats", "1"]);
            a.extend_from_slice(&SETS);
        }
        let out = krigopt(&a);
        assert!(out.status.success(), "{tag}: {}", describe(&out));
        assert!(d.join("summary.json").exists());
        assert!(!d.join("best_trace.csv").exists(), "{tag}");
        assert!(!d.join("best_trace.svg").exists(), "{tag}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
