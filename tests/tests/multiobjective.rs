//! Several objectives end to end (issue 15): a BraninCurrin run reports its front and
//! hypervolume and draws `pareto.svg`; a multi-objective microgrid run killed with SIGKILL
//! resumes to the same trials and front as an uninterrupted run.

use krigopt_tests::{
    describe, kill_after_results, krigopt, krigopt_bin, path_str, plugin_cdylib, scratch_dir,
};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn read_json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("file")).expect("json")
}

/// The successful rows of trials.csv as (trial, [a, b]) for the two named columns.
fn csv_points(dir: &Path, a: &str, b: &str) -> Vec<(u64, [f64; 2])> {
    let text = std::fs::read_to_string(dir.join("trials.csv")).expect("trials.csv");
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().expect("header").split(',').collect();
    let col = |n: &str| {
        head.iter()
            .position(|h| *h == n)
            .unwrap_or_else(|| panic!("{n}"))
    };
    let (t, s, ia, ib) = (col("trial"), col("status"), col(a), col(b));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[s] == "ok")
        .map(|f| {
            (
                f[t].parse().unwrap(),
                [f[ia].parse().unwrap(), f[ib].parse().unwrap()],
            )
        })
        .collect()
}

fn dominates(p: &[f64; 2], q: &[f64; 2]) -> bool {
    p[0] <= q[0] && p[1] <= q[1] && (p[0] < q[0] || p[1] < q[1])
}

#[test]
fn branin_currin_reports_its_front_and_hypervolume() {
    let dir = scratch_dir("moo-bc");
    let cfg = dir.join("mo.toml");
    std::fs::write(
        &cfg,
        "[problem]\nobjectives = [\"branin\", \"currin\"]\nreference = [18.0, 6.0]\n",
    )
    .unwrap();
    let out_dir = dir.join("run");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin_currin",
        "--config",
        path_str(&cfg),
        "--budget",
        "30",
        "--out",
        path_str(&out_dir),
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let s = read_json(&out_dir.join("summary.json"));
    let points = csv_points(&out_dir, "y", "currin");
    assert_eq!(points.len(), 30);
    // The front is exactly the non-dominated rows of trials.csv.
    let mut want: Vec<u64> = points
        .iter()
        .filter(|(_, p)| !points.iter().any(|(_, q)| dominates(q, p)))
        .map(|(t, _)| *t)
        .collect();
    want.sort();
    let got: Vec<u64> = s["pareto"]
        .as_array()
        .expect("pareto")
        .iter()
        .map(|p| p["trial"].as_u64().unwrap())
        .collect();
    assert_eq!(got, want);
    for p in s["pareto"].as_array().unwrap() {
        let o = &p["objectives"];
        assert!(o["branin"].is_number() && o["currin"].is_number(), "{p}");
        assert!(p["params"]["x1"].is_number());
    }
    // The hypervolume, by the staircase of the front inside (18, 6).
    let mut front: Vec<[f64; 2]> = points
        .iter()
        .filter(|(t, p)| want.contains(t) && p[0] < 18.0 && p[1] < 6.0)
        .map(|(_, p)| *p)
        .collect();
    front.sort_by(|a, b| a[0].total_cmp(&b[0]));
    let mut area = 0.0;
    for (i, p) in front.iter().enumerate() {
        let right = front.get(i + 1).map_or(18.0, |q| q[0]);
        area += (right - p[0]) * (6.0 - p[1]);
    }
    let hv = &s["hypervolume"];
    assert_eq!(hv["reference"], serde_json::json!([18.0, 6.0]));
    assert_eq!(hv["derived"], false);
    let v = hv["value"].as_f64().unwrap();
    assert!((v - area).abs() < 1e-9 * area.max(1.0), "{v} vs {area}");
    // best: the front's member lowest in branin.
    let lowest = front.first().map(|p| p[0]).unwrap();
    assert!(s["best"]["y"].as_f64().unwrap() <= lowest);
    let svg = std::fs::read_to_string(out_dir.join("pareto.svg")).expect("pareto.svg");
    assert!(svg.contains("Pareto front") && svg.contains("hypervolume reference"));
    let html = std::fs::read_to_string(out_dir.join("report.html")).unwrap();
    assert!(html.contains("fig-pareto"));
}

#[test]
fn bad_multi_objective_configurations_are_refused() {
    let dir = scratch_dir("moo-bad");
    let run = |toml: &str, extra: &[&str]| {
        let cfg = dir.join("bad.toml");
        std::fs::write(&cfg, toml).unwrap();
        let out_dir = dir.join("run");
        let _ = std::fs::remove_dir_all(&out_dir);
        let mut args = vec![
            "run",
            "--builtin",
            "branin_currin",
            "--config",
            path_str(&cfg),
            "--budget",
            "12",
            "--out",
            path_str(&out_dir),
        ];
        args.extend_from_slice(extra);
        let out = krigopt(&args);
        assert!(!out.status.success(), "{toml}: {}", describe(&out));
        String::from_utf8_lossy(&out.stderr).to_string()
    };
    let two = "[problem]\nobjectives = [\"branin\", \"currin\"]\n";
    let e = run(two, &["--strategy", "ga"]);
    assert!(e.contains("GA") && e.contains("branin, currin"), "{e}");
    let e = run(&format!("{two}reference = [18.0]\n"), &[]);
    assert!(
        e.contains("reference") && e.contains("1 values given for 2"),
        "{e}"
    );
    let e = run("[problem]\nobjectives = [\"branin\", \"branin\"]\n", &[]);
    assert!(e.contains("'branin' is named twice"), "{e}");
    let e = run("[problem]\nobjectives = [\"branin\", \"curin\"]\n", &[]);
    assert!(e.contains("'curin'") && e.contains("branin, currin"), "{e}");
}

fn microgrid_args(dir: &Path, cfg: &Path) -> Vec<String> {
    let plugin = plugin_cdylib("krigopt-microgrid");
    [
        "run",
        "--plugin",
        path_str(&plugin),
        "--set",
        "controller=pid",
        "--config",
        path_str(cfg),
        "--budget",
        "36",
        "--initial",
        "10",
        "--repeats",
        "2",
        "--seed",
        "4",
        "--out",
        path_str(dir),
        "--quiet",
    ]
    .map(String::from)
    .to_vec()
}

/// One result: (trial, x bits, status, every output's bits by name).
type ResultKey = (u64, Vec<u64>, String, Vec<(String, u64)>);

/// Every result of a journal, by trial.
fn results(dir: &Path) -> Vec<ResultKey> {
    let text = std::fs::read_to_string(dir.join("journal.jsonl")).expect("journal");
    let mut out: Vec<_> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["kind"] == "result")
        .map(|v| {
            let outputs = v["outputs"]
                .as_object()
                .map(|o| {
                    o.iter()
                        .map(|(k, x)| (k.clone(), x.as_f64().unwrap_or(f64::NAN).to_bits()))
                        .collect()
                })
                .unwrap_or_default();
            (
                v["trial"].as_u64().unwrap(),
                v["x"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap().to_bits())
                    .collect(),
                v["status"].as_str().unwrap().to_string(),
                outputs,
            )
        })
        .collect();
    out.sort_by_key(|r| r.0);
    out
}

#[test]
fn a_multi_objective_microgrid_run_resumes_bit_for_bit_after_kill_9() {
    let base = scratch_dir("moo-mg");
    let cfg = base.join("mo.toml");
    std::fs::write(
        &cfg,
        "[problem]\nobjectives = [\"ise\", \"isu\"]\n\n[[problem.constraints]]\noutput = \
         \"unstable\"\nupper = 0\n",
    )
    .unwrap();
    let full = base.join("full");
    let out = krigopt(
        &microgrid_args(&full, &cfg)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(out.status.success(), "{}", describe(&out));
    let reference = results(&full);
    assert_eq!(reference.len(), 36);
    let summary = read_json(&full.join("summary.json"));
    let front = summary["pareto"].clone();
    assert!(front.as_array().is_some_and(|f| !f.is_empty()), "{summary}");
    assert!(summary["hypervolume"]["value"].as_f64().unwrap() > 0.0);
    assert_eq!(summary["hypervolume"]["derived"], true);
    // Unstable controllers (truncated integrals) never reach the front.
    for p in front.as_array().unwrap() {
        let t = p["trial"].as_u64().unwrap() as usize;
        let unstable = reference[t]
            .3
            .iter()
            .find(|(k, _)| k == "unstable")
            .unwrap()
            .1;
        assert_eq!(
            f64::from_bits(unstable),
            0.0,
            "trial {t} on the front is unstable"
        );
    }
    for cut in [4usize, 15, 28] {
        let dir = base.join(format!("cut{cut}"));
        let told = kill_after_results(
            Command::new(krigopt_bin()).args(microgrid_args(&dir, &cfg)),
            &dir.join("journal.jsonl"),
            cut,
            Duration::from_secs(120),
        );
        assert!(
            told < 36,
            "cut {cut}: the run finished before it was killed"
        );
        let out = krigopt(&["run", "--resume", path_str(&dir), "--quiet"]);
        assert!(out.status.success(), "cut {cut}: {}", describe(&out));
        assert_eq!(results(&dir), reference, "cut {cut}: trials differ");
        let s = read_json(&dir.join("summary.json"));
        assert_eq!(s["pareto"], front, "cut {cut}: the front differs");
        assert_eq!(s["hypervolume"], summary["hypervolume"], "cut {cut}");
    }
}

#[test]
fn serve_best_returns_the_front() {
    let dir = scratch_dir("moo-serve");
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "[problem]\noutputs = [\"f1\", \"f2\"]\nobjectives = [\"f1\", \"f2\"]\nreference = [4, \
         4]\n\n[[problem.inputs]]\nname = \"a\"\nlower = 0\nupper = 1\n\n[[problem.inputs]]\nname \
         = \"b\"\nlower = 0\nupper = 1\n",
    )
    .unwrap();
    // Values chosen by hand: trials 0, 2 and 3 form the front ((1,3), (2,2), (3,1)); trial 1
    // (2.5, 2.5) is dominated by 2; trial 4 lacks f2 and fails naming it.
    let told = [
        (1.0, Some(3.0)),
        (2.5, Some(2.5)),
        (2.0, Some(2.0)),
        (3.0, Some(1.0)),
        (0.5, None),
    ];
    let mut input =
        String::from("{\"jsonrpc\":\"2.0\",\"id\":1,\"method\":\"ask\",\"params\":{\"n\":5}}\n");
    for (k, (f1, f2)) in told.iter().enumerate() {
        let outputs = match f2 {
            Some(v) => format!("{{\"f2\":{v}}}"),
            None => "{}".into(),
        };
        input.push_str(&format!(
            "{{\"jsonrpc\":\"2.0\",\"id\":{},\"method\":\"tell\",\"params\":{{\"trial\":{k},\"y\":{f1},\"outputs\":{outputs}}}}}\n",
            k + 2
        ));
    }
    input.push_str("{\"jsonrpc\":\"2.0\",\"id\":99,\"method\":\"best\"}\n");
    let mut child = Command::new(krigopt_bin())
        .args(["serve", "--space", path_str(&space), "--budget", "20"])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("serve");
    use std::io::Write;
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let best: Value = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .find(|v| v["id"] == 99)
        .unwrap_or_else(|| panic!("no answer to best: {text}"));
    let r = &best["result"];
    let trials: Vec<u64> = r["pareto"]
        .as_array()
        .unwrap_or_else(|| panic!("{best}"))
        .iter()
        .map(|p| p["trial"].as_u64().unwrap())
        .collect();
    assert_eq!(trials, vec![0, 2, 3], "{best}");
    assert_eq!(
        r["pareto"][1]["objectives"],
        serde_json::json!({"f1": 2.0, "f2": 2.0})
    );
    // The staircase to (4, 4) by hand: 1·(4−3) + 1·(4−2) + 1·(4−1) = 6.
    assert_eq!(r["hypervolume"]["value"], 6.0, "{best}");
    // The member best in f1 (trial 4's 0.5 is a failed trial: it lacks f2).
    assert_eq!(r["trial"], 0);
    assert_eq!(r["evaluations"], 5, "{best}");
}
