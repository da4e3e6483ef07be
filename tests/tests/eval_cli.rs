//! `krigopt eval` end to end: one point of a built-in against its analytic value, replicates and
//! their seeds, failures (exit 1 with the JSON still printed) and bad `--x` (exit 2 naming the
//! flag and what was expected). Every child runs under a deadline.

use krigopt_tests::{
    describe, krigopt_timed, path_str, plugin_cdylib, scratch_dir, stderr_text, stdout_json,
};
use serde_json::Value;
use std::process::Output;

/// `krigopt ARGS` from the workspace root, killed after 60 s.
fn run_timed(args: &[&str]) -> Output {
    krigopt_timed(args, &[], std::time::Duration::from_secs(60))
}

/// Branin's global minimum, 5/(4π) · ... = 0.397887357729738 at (−π, 12.275).
const BRANIN_MIN: f64 = 0.397_887_357_729_738;

#[test]
fn branin_at_its_minimum_gives_the_analytic_value() {
    let out = run_timed(&[
        "eval",
        "--builtin",
        "branin",
        "--x",
        "-3.141592653589793,12.275",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    let y = doc["y"].as_f64().expect("y");
    assert!((y - BRANIN_MIN).abs() < 1e-9, "y = {y}");
    assert_eq!(doc["status"], "ok");
    assert!(
        doc["outputs"].as_object().is_some_and(|o| o.is_empty()),
        "{doc:#}"
    );
    let reps = doc["replicates"].as_array().expect("replicates");
    assert_eq!(reps.len(), 1);
    assert_eq!(reps[0]["status"], "ok");
    assert_eq!(reps[0]["y"].as_f64(), Some(y));
    assert!(reps[0]["message"].is_null());
    assert!(reps[0]["seed"].as_u64().is_some());
    assert_eq!(doc["x"][0].as_f64(), Some(-std::f64::consts::PI));

    // `--x=...` spelling and spaces after commas are accepted too.
    let out = run_timed(&[
        "eval",
        "--builtin",
        "branin",
        "--x=-3.141592653589793, 12.275",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    assert_eq!(stdout_json(&out)["y"].as_f64(), Some(y));
}

#[test]
fn repeats_list_replicates_with_distinct_seeds_that_depend_on_the_seed() {
    let seeds_of = |seed: &str| -> (Vec<u64>, Value) {
        let out = run_timed(&[
            "eval",
            "--builtin",
            "sphere",
            "--set",
            "dim=2",
            "--x",
            "1,2",
            "--repeats",
            "3",
            "--seed",
            seed,
        ]);
        assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
        let doc = stdout_json(&out);
        let reps = doc["replicates"].as_array().expect("replicates").clone();
        assert_eq!(reps.len(), 3, "{doc:#}");
        for (i, r) in reps.iter().enumerate() {
            assert_eq!(r["replicate"].as_u64(), Some(i as u64));
            assert_eq!(r["y"].as_f64(), Some(5.0));
        }
        (
            reps.iter().filter_map(|r| r["seed"].as_u64()).collect(),
            doc,
        )
    };
    let (a, doc) = seeds_of("11");
    let unique: std::collections::BTreeSet<u64> = a.iter().copied().collect();
    assert_eq!(unique.len(), 3, "distinct seeds: {a:?}");
    assert_eq!(doc["y"].as_f64(), Some(5.0), "the mean of the replicates");
    assert_eq!(doc["seed"].as_u64(), Some(11));
    let (again, _) = seeds_of("11");
    assert_eq!(a, again, "the same --seed gives the same replicate seeds");
    let (b, _) = seeds_of("12");
    assert_ne!(a, b, "another --seed gives other replicate seeds");
}

#[test]
fn wrong_x_is_a_usage_error_naming_the_flag() {
    let cases: &[(&[&str], &[&str])] = &[
        (&["--x", "1"], &["--x", "expected 2", "found 1"]),
        (&["--x", "1,2,3"], &["--x", "expected 2", "found 3"]),
        (&["--x", "1,abc"], &["--x", "not a number"]),
        (&["--x", "11,2"], &["--x", "outside its bounds", "[-5, 10]"]),
        (&["--x", "nan,2"], &["--x", "finite"]),
    ];
    for (extra, needles) in cases {
        let mut args = vec!["eval", "--builtin", "branin"];
        args.extend_from_slice(extra);
        let out = run_timed(&args);
        assert_eq!(out.status.code(), Some(2), "{args:?}:\n{}", describe(&out));
        let err = stderr_text(&out);
        for n in *needles {
            assert!(err.contains(n), "{args:?}: {n:?} missing from {err}");
        }
        assert!(out.stdout.is_empty(), "{args:?}: nothing on stdout");
    }
    // No --x at all: clap's usage error, also exit 2.
    let out = run_timed(&["eval", "--builtin", "branin"]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(stderr_text(&out).contains("--x"), "{}", describe(&out));
}

#[test]
fn a_failed_evaluation_exits_1_and_still_prints_the_document() {
    let so = plugin_cdylib("krigopt-testfns");
    let out = run_timed(&[
        "eval",
        "--plugin",
        so.to_str().expect("UTF-8 path"),
        "--set",
        "fault=fail",
        "--repeats",
        "2",
        "--x",
        "1,2",
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert_eq!(doc["status"], "failed");
    assert!(doc["y"].is_null());
    let m = doc["message"].as_str().expect("message");
    assert!(
        m.contains("replicate 0") && m.contains("requested failure"),
        "{m}"
    );
    for r in doc["replicates"].as_array().expect("replicates") {
        assert_eq!(r["status"], "failed");
        assert!(r["y"].is_null());
        assert!(r["message"]
            .as_str()
            .is_some_and(|m| m.contains("requested failure")));
    }
    assert!(
        stderr_text(&out).contains("requested failure"),
        "{}",
        describe(&out)
    );

    // A panic (KRIGOPT_FATAL) is a failure too; the instance is recreated for the next
    // replicate, which fails the same way.
    let out = run_timed(&[
        "eval",
        "--plugin",
        so.to_str().expect("UTF-8 path"),
        "--set",
        "fault=panic",
        "--repeats",
        "2",
        "--x",
        "1,2",
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert_eq!(doc["replicates"].as_array().map(Vec::len), Some(2));
    assert!(
        doc["message"].as_str().is_some_and(|m| m.contains("panic")),
        "{doc:#}"
    );

    // NaN from the plugin: a failed evaluation with "non-finite objective".
    let out = run_timed(&[
        "eval",
        "--plugin",
        so.to_str().expect("UTF-8 path"),
        "--set",
        "fault=nan",
        "--x",
        "1,2",
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert!(
        doc["message"]
            .as_str()
            .is_some_and(|m| m.contains("non-finite")),
        "{doc:#}"
    );
}

#[test]
fn repeats_default_comes_from_the_config_file() {
    let dir = krigopt_tests::scratch_dir("eval-config");
    let cfg = dir.join("c.toml");
    std::fs::write(
        &cfg,
        "[run]\nbuiltin = \"branin\"\nrepeats = 4\n\n[strategy]\nseed = 5\n",
    )
    .expect("write config");
    let out = run_timed(&[
        "eval",
        "--config",
        cfg.to_str().expect("path"),
        "--x",
        "0,0",
    ]);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert_eq!(
        doc["replicates"].as_array().map(Vec::len),
        Some(4),
        "{doc:#}"
    );
    assert_eq!(doc["seed"].as_u64(), Some(5));
    let out = run_timed(&[
        "eval",
        "--config",
        cfg.to_str().expect("path"),
        "--x",
        "0,0",
        "--repeats",
        "1",
    ]);
    assert_eq!(
        stdout_json(&out)["replicates"].as_array().map(Vec::len),
        Some(1)
    );
    let out = run_timed(&[
        "eval",
        "--config",
        cfg.to_str().expect("path"),
        "--x",
        "0,0",
        "--repeats",
        "0",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(
        stderr_text(&out).contains("--repeats"),
        "{}",
        describe(&out)
    );
}

/// BraninCurrin at (0.5, 0.25), computed independently from the published formulas (BoTorch's
/// BraninCurrin: Branin on the rescaled square, Currin's exponential function).
const BRANIN_AT: f64 = 3.156_436_450_015_981;
const CURRIN_AT: f64 = 10.129_316_760_328_459;

/// `y` is the objective the configuration names, as a run's `y`, not the first output; with
/// several objectives `objectives` holds each by name; an unknown objective is a usage error.
#[test]
fn y_is_the_configured_objective_and_several_objectives_are_listed() {
    let dir = scratch_dir("eval-objectives");
    let eval = |config: Option<&str>| {
        let mut args = vec!["eval", "--builtin", "branin_currin", "--x", "0.5,0.25"];
        let path = dir.join(format!("c{}.toml", config.map_or(0, str::len)));
        if let Some(text) = config {
            std::fs::write(&path, text).unwrap();
            args.extend(["--config", path_str(&path)]);
        }
        run_timed(&args)
    };
    let close = |v: &Value, want: f64| v.as_f64().is_some_and(|v| (v - want).abs() < 1e-12);
    // No roles given: the first output, as before.
    let out = eval(None);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert!(close(&doc["y"], BRANIN_AT), "{doc:#}");
    assert!(close(&doc["outputs"]["currin"], CURRIN_AT), "{doc:#}");
    assert!(doc.get("objectives").is_none(), "{doc:#}");
    // The second output named as the objective: it is `y`, the first is among the outputs.
    let out = eval(Some("[problem]\nobjectives = [\"currin\"]\n"));
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert!(close(&doc["y"], CURRIN_AT), "{doc:#}");
    assert!(close(&doc["replicates"][0]["y"], CURRIN_AT), "{doc:#}");
    assert!(close(&doc["outputs"]["branin"], BRANIN_AT), "{doc:#}");
    assert!(doc["outputs"].get("currin").is_none(), "{doc:#}");
    // Two objectives, the second first: `y` is the first named, `objectives` both.
    let out = eval(Some("[problem]\nobjectives = [\"currin\", \"branin\"]\n"));
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert!(close(&doc["y"], CURRIN_AT), "{doc:#}");
    for o in [&doc["objectives"], &doc["replicates"][0]["objectives"]] {
        assert!(close(&o["currin"], CURRIN_AT), "{doc:#}");
        assert!(close(&o["branin"], BRANIN_AT), "{doc:#}");
    }
    // An objective the evaluator does not declare.
    let out = eval(Some("[problem]\nobjectives = [\"nope\"]\n"));
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = stderr_text(&out);
    assert!(
        err.contains("'nope'") && err.contains("branin, currin"),
        "{err}"
    );
}

/// `eval` evaluates a point as a run of the configuration would: a point outside the
/// configuration's narrowed box or off an integer input is refused (exit 2) naming the input,
/// its value, what it admits and the file, with nothing evaluated; a point inside is
/// evaluated to Branin's analytic value.
#[test]
fn a_point_the_configured_problem_cannot_ask_is_refused() {
    let dir = scratch_dir("eval-narrowed");
    let config = dir.join("narrow.toml");
    std::fs::write(
        &config,
        "[[problem.inputs]]\nname = \"x1\"\nlower = 0\nupper = 5\ntype = \"integer\"\n",
    )
    .unwrap();
    let eval = |x: &str| {
        run_timed(&[
            "eval",
            "--builtin",
            "branin",
            "--config",
            path_str(&config),
            "--x",
            x,
        ])
    };
    for (x, needles) in [
        ("-2,3", vec!["'x1'", "-2", "[0, 5]"]),
        ("2.5,3", vec!["'x1'", "2.5", "whole number"]),
    ] {
        let out = eval(x);
        assert_eq!(out.status.code(), Some(2), "{x}: {}", describe(&out));
        let err = stderr_text(&out);
        for n in needles.iter().chain([&"--x", &path_str(&config)]) {
            assert!(err.contains(n), "{x}: {n:?} not in {err}");
        }
        assert!(out.stdout.is_empty(), "{x}: evaluated anyway");
    }
    // Branin at (3, 2): (x2 − 5.1/(4π²)·x1² + 5/π·x1 − 6)² + 10(1 − 1/(8π))cos x1 + 10.
    let (x1, x2) = (3.0f64, 2.0f64);
    let pi = std::f64::consts::PI;
    let expected = (x2 - 5.1 / (4.0 * pi * pi) * x1 * x1 + 5.0 / pi * x1 - 6.0).powi(2)
        + 10.0 * (1.0 - 1.0 / (8.0 * pi)) * x1.cos()
        + 10.0;
    let out = eval("3,2");
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let y = stdout_json(&out)["y"].as_f64().expect("y");
    assert!((y - expected).abs() < 1e-9, "y = {y}, expected {expected}");
    let _ = std::fs::remove_dir_all(&dir);
}
