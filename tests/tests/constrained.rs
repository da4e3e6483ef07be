//! Constrained search end to end (issue 15): G24 (Floudas & Pardalos; egobox's constrained
//! test: 2 inputs, 2 constraints, optimum (2.3295, 3.1785)) through `krigopt run` and through
//! `krigopt serve`, the best point always feasible, and bad output roles refused by name.
//!
//! The constraint values are computed here from G24's published definition, independently of
//! the engine, so "feasible" is checked against the problem, not against the engine's records.

use krigopt_tests::{describe, journal_results, krigopt_bin, krigopt_timed, path_str, scratch_dir};
use serde_json::{json, Value};
use std::io::{BufRead, BufReader, Write};
use std::process::{Command, Stdio};
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(120);
const OPTIMUM: [f64; 2] = [2.329_520_197_477_623, 3.178_493_074_175_742];

/// G24's objective and constraints (CEC 2006 g24).
fn g24(x: &[f64]) -> (f64, [f64; 2]) {
    let (a, b) = (x[0], x[1]);
    (
        -a - b,
        [
            -2.0 * a.powi(4) + 8.0 * a.powi(3) - 8.0 * a * a + b - 2.0,
            -4.0 * a.powi(4) + 32.0 * a.powi(3) - 88.0 * a * a + 96.0 * a + b - 36.0,
        ],
    )
}

fn feasible(x: &[f64]) -> bool {
    g24(x).1.iter().all(|g| *g <= 0.0)
}

fn dist(x: &[f64]) -> f64 {
    ((x[0] - OPTIMUM[0]).powi(2) + (x[1] - OPTIMUM[1]).powi(2)).sqrt()
}

fn floats(v: &Value) -> Vec<f64> {
    krigopt_tests::floats(v)
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The engine's default strategy (EI × probability of feasibility on a constrained problem).
const SEARCH: [&str; 6] = ["--design", "lhs", "--initial", "3", "--budget", "23"];

/// 3 initial points and 20 iterations, 20 seeds: the median distance of the best feasible
/// point to the optimum is within 3e-2, every reported best (summary, every journal record's
/// best_y) is a feasible trial's, and trials.csv says which trials are feasible.
#[test]
fn g24_through_run_finds_the_optimum_and_never_reports_an_infeasible_best() {
    let dir = scratch_dir("g24-run");
    let mut distances = Vec::new();
    for seed in 1..=20 {
        let out = dir.join(format!("s{seed}"));
        let seed_s = seed.to_string();
        let mut args = vec!["run", "--builtin", "g24", "--seed", &seed_s, "--quiet"];
        args.extend(SEARCH);
        args.extend(["--out", path_str(&out)]);
        let o = krigopt_timed(&args, &[], LIMIT);
        assert!(o.status.success(), "{}", describe(&o));
        let summary: Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(
            summary["strategy"], "ei",
            "the default on a constrained problem"
        );
        let best = &summary["best"];
        let x = floats(&best["x"]);
        assert!(
            feasible(&x),
            "seed {seed}: best {x:?} is infeasible: {:?}",
            g24(&x)
        );
        assert_eq!(best["y"].as_f64(), Some(g24(&x).0));
        distances.push(dist(&x));
        // Every best_y in the journal is the y of a feasible trial told by then.
        let records = journal_results(&out);
        let mut feasible_ys = Vec::new();
        for r in &records {
            let rx = floats(&r["x"]);
            if r["status"] == "ok" {
                assert_eq!(r["feasible"].as_bool(), Some(feasible(&rx)), "{r}");
                if feasible(&rx) {
                    feasible_ys.push(r["y"].as_f64().unwrap());
                }
            }
            match r["best_y"].as_f64() {
                Some(b) => assert_eq!(
                    Some(b),
                    feasible_ys.iter().copied().reduce(f64::min),
                    "seed {seed}: journal best_y is not the best feasible value: {r}"
                ),
                None => assert!(feasible_ys.is_empty(), "{r}"),
            }
        }
        assert_eq!(
            summary["feasible_trials"].as_u64(),
            Some(feasible_ys.len() as u64)
        );
        let csv = std::fs::read_to_string(out.join("trials.csv")).unwrap();
        let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
        assert!(
            header.contains(&"feasible") && header.contains(&"g2"),
            "{header:?}"
        );
    }
    let m = median(distances.clone());
    assert!(
        m <= 3e-2,
        "median distance {m} to G24's optimum: {distances:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A constraint nothing satisfies: no best, and the summary says so.
#[test]
fn a_run_without_a_feasible_trial_says_so() {
    let dir = scratch_dir("g24-none");
    let config = dir.join("c.toml");
    std::fs::write(
        &config,
        "[[problem.constraints]]\noutput = \"g1\"\nupper = -100\n",
    )
    .unwrap();
    let out = dir.join("run");
    let o = krigopt_timed(
        &[
            "run",
            "--builtin",
            "g24",
            "--config",
            path_str(&config),
            "--design",
            "lhs",
            "--initial",
            "3",
            "--budget",
            "8",
            "--quiet",
            "--out",
            path_str(&out),
        ],
        &[],
        LIMIT,
    );
    // Like a run without a success: no answer, a non-zero exit, the reason on stderr.
    assert_eq!(o.status.code(), Some(1), "{}", describe(&o));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no feasible trial"), "{err}");
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(summary["best"].is_null(), "{summary}");
    assert_eq!(summary["feasible_trials"], 0);
    let w = summary["warnings"].to_string();
    assert!(
        w.contains("no feasible trial") && w.contains("g1 <= -100"),
        "{w}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// Bad output roles are refused before anything runs, naming the output and the key.
#[test]
fn bad_output_roles_are_refused_by_name() {
    let dir = scratch_dir("roles-bad");
    let config = dir.join("c.toml");
    for (text, expected) in [
        (
            "[[problem.constraints]]\noutput = \"g3\"\nupper = 0\n",
            vec!["'g3'", "y, g1, g2"],
        ),
        (
            "[[problem.constraints]]\noutput = \"g1\"\nlower = 1\nupper = 0\n",
            vec!["'g1'", "upper = 0 is below lower = 1"],
        ),
        ("[problem]\nobjectives = [\"y\", \"y\"]\n", vec!["'y'", "named twice"]),
        (
            "[problem]\nobjectives = [\"g1\"]\n[[problem.constraints]]\noutput = \"g1\"\nupper = 0\n",
            vec!["'g1'", "objective", "constraint"],
        ),
    ] {
        std::fs::write(&config, text).unwrap();
        let o = krigopt_timed(
            &["run", "--builtin", "g24", "--config", path_str(&config), "--out", path_str(&dir.join("r"))],
            &[],
            LIMIT,
        );
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{text}: {}", describe(&o));
        for e in expected {
            assert!(err.contains(e), "{text}: {err}");
        }
        let file = format!("{}: [problem]", config.display());
        assert!(err.contains(&file), "{text}: {file:?} not in {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// The same search through `serve` (a driver evaluating G24 itself): `best` in every tell
/// result and in `status` is a feasible trial, a tell without a constraint output is a
/// failed trial naming it, and the 20-seed median is within 3e-2 of the optimum.
#[test]
fn g24_through_serve_reports_only_feasible_bests() {
    let dir = scratch_dir("g24-serve");
    let space = dir.join("space.toml");
    std::fs::write(
        &space,
        "[problem]\noutputs = [\"f\", \"g1\", \"g2\"]\n\
         [[problem.inputs]]\nname = \"x0\"\nlower = 0\nupper = 3\n\
         [[problem.inputs]]\nname = \"x1\"\nlower = 0\nupper = 4\n\
         [[problem.constraints]]\noutput = \"g1\"\nupper = 0\n\
         [[problem.constraints]]\noutput = \"g2\"\nupper = 0\n",
    )
    .unwrap();
    let mut distances = Vec::new();
    for seed in 1..=20 {
        let seed_s = seed.to_string();
        let mut child = Command::new(krigopt_bin())
            .arg("serve")
            .args(["--space", path_str(&space), "--seed", &seed_s])
            .args(SEARCH)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let mut stdin = child.stdin.take().unwrap();
        let mut lines = BufReader::new(child.stdout.take().unwrap()).lines();
        let mut id = 0;
        let mut call = |method: &str, params: Value| -> Value {
            id += 1;
            let req = json!({"jsonrpc": "2.0", "id": id, "method": method, "params": params});
            writeln!(stdin, "{req}").unwrap();
            stdin.flush().unwrap();
            let line = lines.next().unwrap().unwrap();
            let v: Value = serde_json::from_str(&line).unwrap();
            assert!(v.get("error").is_none(), "{method}: {v}");
            v["result"].clone()
        };
        let init = call("initialize", json!({}));
        assert_eq!(init["problem"]["constraints"][1]["output"], "g2", "{init}");
        let mut missing_told = false;
        loop {
            let asked = call("ask", json!({"n": 1}));
            let Some(t) = asked["trials"].as_array().and_then(|a| a.first()).cloned() else {
                break;
            };
            let x = floats(&t["x"]);
            let (f, g) = g24(&x);
            let result = if !missing_told && seed == 1 {
                // Once: a result without g2 is recorded as a failure naming it.
                missing_told = true;
                call(
                    "tell",
                    json!({"trial": t["trial"], "y": f, "outputs": {"g1": g[0]}}),
                )
            } else {
                call(
                    "tell",
                    json!({"trial": t["trial"], "y": f, "outputs": {"g1": g[0], "g2": g[1]}}),
                )
            };
            if let Some(b) = result["best"].as_object() {
                let bx = floats(&b["x"]);
                assert!(feasible(&bx), "seed {seed}: best {bx:?} infeasible");
            }
        }
        let status = call("status", json!({}));
        let best = floats(&status["best"]["x"]);
        assert!(feasible(&best), "{status}");
        assert!(status["feasible"].as_u64().unwrap() >= 1, "{status}");
        if seed == 1 {
            assert_eq!(status["failed"], 1, "{status}");
        }
        distances.push(dist(&best));
        // The closure's borrow of stdin ends here; closing stdin ends the session.
        drop(stdin);
        let _ = child.wait();
    }
    let m = median(distances.clone());
    assert!(
        m <= 3e-2,
        "median distance {m} to G24's optimum: {distances:?}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
