//! Plugins end to end through the real `krigopt` binary: `plugin info` / `plugin list`, runs and
//! `eval` with the Rust testfns plugin and the example C plugin, discovery by name through
//! `KRIGOPT_PLUGIN_PATH`, deliberately broken C libraries (each must be a configuration error,
//! exit 2, naming the file and what was expected), and a plugin that panics mid-run (its trials
//! fail, the run completes its budget).
//!
//! Every child process runs under a deadline ([`run_timed`]) so a hang fails the test instead of
//! stalling the suite. Tests that need a C compiler print `SKIPPED: ...` and pass when none
//! exists.

use krigopt_tests::{
    compile_c_plugin, cquad, describe, journal_results, krigopt_bin, krigopt_timed, path_str,
    plugin_cdylib, scratch_dir, stderr_text, stdout_json,
};
use serde_json::Value;
use std::path::Path;
use std::process::Output;
use std::time::Duration;

/// `krigopt ARGS` from the workspace root with extra environment, killed after `limit`.
fn run_timed(args: &[&str], env: &[(&str, &str)], limit: Duration) -> Output {
    krigopt_timed(args, env, limit)
}

const LIMIT: Duration = Duration::from_secs(60);

#[test]
fn testfns_info_shows_abi_flags_and_description() {
    let so = plugin_cdylib("krigopt-testfns");
    let out = run_timed(
        &[
            "plugin",
            "info",
            path_str(&so),
            "--set",
            "function=hartmann6",
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert_eq!(doc["abi"], "1.1");
    assert_eq!(doc["name"], "testfns");
    assert!(doc["version"].as_str().is_some_and(|v| !v.is_empty()));
    let flags: Vec<&str> = doc["flags"]
        .as_array()
        .expect("flags array")
        .iter()
        .filter_map(Value::as_str)
        .collect();
    assert!(flags.contains(&"INSTANCE_SEND"), "{flags:?}");
    assert_eq!(doc["problem"]["inputs"].as_array().map(Vec::len), Some(6));
    assert_eq!(doc["problem"]["config"]["function"], "hartmann6");
    // The human summary on stderr.
    let err = stderr_text(&out);
    assert!(
        err.contains("abi:") && err.contains("1.1") && err.contains("flags:"),
        "{err}"
    );

    // A config the plugin rejects is a usage error with the plugin's message.
    let out = run_timed(
        &["plugin", "info", path_str(&so), "--set", "functon=branin"],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(stderr_text(&out).contains("functon"), "{}", describe(&out));
}

#[test]
fn testfns_run_finds_the_branin_minimum() {
    let so = plugin_cdylib("krigopt-testfns");
    let dir = scratch_dir("plugin-branin");
    let out_dir = dir.join("run");
    let out = run_timed(
        &[
            "run",
            "--plugin",
            path_str(&so),
            "--set",
            "function=branin",
            "--budget",
            "40",
            "--workers",
            "2",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let summary = stdout_json(&out);
    let best = summary["best"]["y"].as_f64().expect("best y");
    assert!(
        best < 0.45,
        "best {best} is not near 0.397887:\n{summary:#}"
    );
    assert!(
        best >= 0.397887 - 1e-6,
        "best {best} is below the global minimum"
    );
    assert_eq!(summary["evaluations"], 40, "{summary:#}");
    assert_eq!(journal_results(&out_dir).len(), 40);
}

#[test]
fn c_plugin_runs_and_evaluates() {
    let dir = scratch_dir("plugin-cquad");
    let Some(so) = cquad(&dir) else { return };
    let out_dir = dir.join("run");
    let out = run_timed(
        &[
            "run",
            "--plugin",
            path_str(&so),
            "--budget",
            "30",
            "--workers",
            "2",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let summary = stdout_json(&out);
    let best = summary["best"]["y"].as_f64().expect("best y");
    assert!(
        best < 0.5,
        "best {best}, the minimum is 0 at (1,1,1):\n{summary:#}"
    );

    let out = run_timed(
        &["eval", "--plugin", path_str(&so), "--x", "2,1,-1"],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    assert_eq!(doc["y"].as_f64(), Some(5.0), "{doc:#}");
    assert_eq!(doc["outputs"]["f_exact"].as_f64(), Some(5.0), "{doc:#}");
    assert_eq!(doc["replicates"][0]["status"], "ok");

    // Wrong number of values for the plugin's 3 inputs.
    let out = run_timed(
        &["eval", "--plugin", path_str(&so), "--x", "1,2"],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = stderr_text(&out);
    assert!(
        err.contains("--x") && err.contains("expected 3") && err.contains("found 2"),
        "{err}"
    );
}

/// `eval --seed S --trial T --repeats R` uses the seeds trial T of `run --seed S --repeats R`
/// used, so a stochastic plugin gives the same y.
#[test]
fn eval_reproduces_a_run_trial_of_a_stochastic_plugin() {
    let dir = scratch_dir("plugin-reproduce");
    let Some(so) = cquad(&dir) else { return };
    let out_dir = dir.join("run");
    let out = run_timed(
        &[
            "run",
            "--plugin",
            path_str(&so),
            "--set",
            "noise=0.5",
            "--seed",
            "7",
            "--repeats",
            "2",
            "--initial",
            "8",
            "--budget",
            "8",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let records = journal_results(&out_dir);
    let rec = records
        .iter()
        .find(|r| r["trial"] == 3)
        .expect("trial 3 in the journal");
    let x: Vec<String> = rec["x"]
        .as_array()
        .expect("x")
        .iter()
        .map(|v| v.as_f64().expect("x value").to_string())
        .collect();
    let xs = x.join(",");
    let out = run_timed(
        &[
            "eval",
            "--plugin",
            path_str(&so),
            "--set",
            "noise=0.5",
            "--seed",
            "7",
            "--trial",
            "3",
            "--repeats",
            "2",
            "--x",
            &xs,
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    let y = doc["y"].as_f64().expect("y");
    let want = rec["y"].as_f64().expect("journal y");
    assert!(
        (y - want).abs() <= 1e-12 * want.abs().max(1.0),
        "eval {y} vs run {want}"
    );
    assert_eq!(doc["replicates"].as_array().map(Vec::len), Some(2));
}

/// A small valid C plugin whose pieces the broken variants replace.
fn c_plugin_source(entry_name: &str, abi_major: &str, describe_text: &str) -> String {
    format!(
        r#"#include "krigopt_plugin.h"
#include <string.h>
struct krigopt_instance {{ int unused; }};
static struct krigopt_instance ONE;
static int64_t d(const char *config, char *buf, int64_t cap) {{
    const char *t = "{describe_text}";
    int64_t n = (int64_t)strlen(t) + 1;
    (void)config;
    if (cap >= n) memcpy(buf, t, (size_t)n);
    return n;
}}
static int32_t c(const char *config, uint64_t seed, krigopt_instance **out, char *err,
                 int64_t cap) {{
    (void)config; (void)seed; (void)err; (void)cap;
    *out = &ONE;
    return KRIGOPT_OK;
}}
static void x(krigopt_instance *i) {{ (void)i; }}
static int32_t e(krigopt_instance *i, const double *x, int32_t n_in, uint64_t seed, double *y,
                 int32_t n_out, char *err, int64_t cap) {{
    (void)i; (void)n_in; (void)seed; (void)n_out; (void)err; (void)cap;
    y[0] = x[0] * x[0];
    return KRIGOPT_OK;
}}
static const krigopt_plugin_v1 T = {{
    sizeof(krigopt_plugin_v1), {abi_major}, 0, 0, "broken", "0.0.1", "a test library",
    d, c, x, e, NULL, NULL,
}};
int32_t {entry_name}(const krigopt_host *host, const krigopt_plugin_v1 **out) {{
    (void)host;
    *out = &T;
    return KRIGOPT_OK;
}}
"#
    )
}

const GOOD_DESCRIBE: &str =
    r#"{\"inputs\":[{\"name\":\"a\",\"lower\":-1,\"upper\":1}],\"outputs\":[{\"name\":\"y\"}]}"#;

#[test]
fn broken_libraries_are_usage_errors_naming_the_file() {
    let dir = scratch_dir("plugin-broken");
    let cases = [
        (
            "libno_entry.so",
            c_plugin_source("some_other_symbol", "1", GOOD_DESCRIBE),
            vec!["krigopt_plugin_entry_v1", "expected"],
        ),
        (
            "libwrong_major.so",
            c_plugin_source("krigopt_plugin_entry_v1", "2", GOOD_DESCRIBE),
            vec!["ABI major 1", "ABI major 2"],
        ),
        (
            "libbad_json.so",
            c_plugin_source("krigopt_plugin_entry_v1", "1", "{inputs: oops"),
            vec!["not JSON", "invalid problem description"],
        ),
    ];
    // The template itself is valid: the same source with nothing broken loads and evaluates.
    let Some(good) = compile_c_plugin(
        &dir,
        "libgood.so",
        &c_plugin_source("krigopt_plugin_entry_v1", "1", GOOD_DESCRIBE),
    ) else {
        return;
    };
    let out = run_timed(
        &["eval", "--plugin", path_str(&good), "--x", "0.5"],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    assert_eq!(stdout_json(&out)["y"].as_f64(), Some(0.25));

    for (file, src, expected) in cases {
        let Some(so) = compile_c_plugin(&dir, file, &src) else {
            return;
        };
        for args in [
            vec!["plugin", "info", path_str(&so)],
            vec!["run", "--plugin", path_str(&so), "--budget", "4", "--quiet"],
        ] {
            let mut args = args;
            let out_dir = dir.join(format!("run-{file}"));
            if args[0] == "run" {
                args.extend(["--out", path_str(&out_dir)]);
            }
            let out = run_timed(&args, &[], LIMIT);
            assert_eq!(
                out.status.code(),
                Some(2),
                "{file} {args:?}:\n{}",
                describe(&out)
            );
            let err = stderr_text(&out);
            assert!(
                err.contains(path_str(&so)),
                "{file}: the message must name the file:\n{err}"
            );
            for e in &expected {
                assert!(
                    err.contains(e),
                    "{file}: the message must say {e:?}:\n{err}"
                );
            }
        }
    }
}

#[test]
fn discovery_by_name_through_krigopt_plugin_path() {
    let dir = scratch_dir("plugin-discovery");
    let plugins = dir.join("plugins");
    std::fs::create_dir_all(&plugins).expect("plugins dir");
    let so = plugin_cdylib("krigopt-testfns");
    let copy = plugins.join("libkrigopt_testfns.so");
    std::fs::copy(&so, &copy).expect("copy the testfns plugin");
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).expect("empty dir");
    let search = format!("{}:{}", path_str(&empty), path_str(&plugins));
    let env = [("KRIGOPT_PLUGIN_PATH", search.as_str())];

    let out = run_timed(
        &[
            "plugin",
            "info",
            "testfns",
            "--set",
            "function=sphere",
            "--set",
            "dim=2",
        ],
        &env,
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    let canonical = copy.canonicalize().expect("canonical copy");
    assert_eq!(doc["path"].as_str(), canonical.to_str(), "{doc:#}");

    let out = run_timed(
        &[
            "eval",
            "--plugin",
            "testfns",
            "--set",
            "function=sphere",
            "--set",
            "dim=2",
            "--x",
            "1,2",
        ],
        &env,
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    assert_eq!(stdout_json(&out)["y"].as_f64(), Some(5.0));

    // `plugin list` finds it; a same-named plugin later in the search order is shadowed.
    let out = run_timed(&["plugin", "list"], &env, LIMIT);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    let listed = doc["plugins"].as_array().expect("plugins");
    let first = listed
        .iter()
        .find(|p| p["name"] == "testfns")
        .expect("testfns listed");
    assert_eq!(first["path"].as_str(), canonical.to_str(), "{doc:#}");
    assert!(first["shadowed_by"].is_null());
    assert_eq!(first["version"], "0.1.0");
    // The copy next to the binary (cargo's output folder) is found after it, shadowed.
    let exe_dir = krigopt_bin()
        .canonicalize()
        .expect("canonical binary")
        .parent()
        .map(Path::to_path_buf)
        .expect("binary dir");
    if exe_dir.join("libkrigopt_testfns.so").is_file() {
        let later = listed
            .iter()
            .filter(|p| p["name"] == "testfns")
            .nth(1)
            .expect("the copy next to the binary");
        assert_eq!(later["shadowed_by"].as_str(), canonical.to_str(), "{doc:#}");
        assert!(stderr_text(&out).contains("shadowed"), "{}", describe(&out));
    }

    // A name found nowhere lists every directory searched.
    let out = run_timed(&["plugin", "info", "no_such_plugin"], &env, LIMIT);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = stderr_text(&out);
    for d in [&empty, &plugins, &exe_dir] {
        let d = std::path::absolute(d).expect("absolute");
        assert!(
            err.contains(path_str(&d)),
            "{} missing from:\n{err}",
            d.display()
        );
    }
    assert!(err.contains("libkrigopt_no_such_plugin.so"), "{err}");
}

/// A 20-evaluation branin run of testfns with `fault` where x0 > 2.5 (plus `extra` flags):
/// checks that exactly the trials at x0 > 2.5 failed, every trial is journaled and the run
/// completed; returns the failed records and the run's stderr.
fn run_with_fault(
    tag: &str,
    fault: &str,
    extra: &[&str],
) -> (Vec<Value>, String, krigopt_tests::Scratch) {
    let so = plugin_cdylib("krigopt-testfns");
    let scratch = scratch_dir(tag);
    let out_dir = scratch.join("run");
    let budget = 20;
    let fault = format!("fault={fault}");
    let budget_text = budget.to_string();
    let mut args = vec![
        "run",
        "--plugin",
        path_str(&so),
        "--set",
        "function=branin",
        "--set",
        &fault,
        "--set",
        "fault_x0_above=2.5",
        "--budget",
        &budget_text,
        "--initial",
        "10",
        "--workers",
        "2",
        "--quiet",
        "--out",
        path_str(&out_dir),
    ];
    args.extend_from_slice(extra);
    let out = run_timed(&args, &[], LIMIT);
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let summary = stdout_json(&out);
    let records = journal_results(&out_dir);
    assert_eq!(records.len(), budget, "every trial is journaled");
    let failed: Vec<Value> = records
        .iter()
        .filter(|r| r["status"] == "failed")
        .cloned()
        .collect();
    assert!(
        !failed.is_empty(),
        "an LHS of 10 points puts some at x0 > 2.5"
    );
    for r in &failed {
        assert!(
            r["x"][0].as_f64().expect("x0") > 2.5,
            "only x0 > 2.5 faults: {r}"
        );
    }
    for r in records.iter().filter(|r| r["status"] == "ok") {
        assert!(r["x"][0].as_f64().expect("x0") <= 2.5, "{r}");
        assert!(r["y"].as_f64().is_some(), "{r}");
    }
    assert_eq!(
        summary["failures"].as_u64(),
        Some(failed.len() as u64),
        "{summary:#}"
    );
    assert!(summary["best"]["y"].as_f64().is_some(), "{summary:#}");
    (
        failed,
        String::from_utf8_lossy(&out.stderr).into_owned(),
        scratch,
    )
}

/// testfns with `fault=panic` panics in evaluate where x0 > 2.5: those trials fail (the SDK
/// catches the panic, the host recreates the instance) and the run still spends its budget.
#[test]
fn panicking_plugin_fails_trials_and_the_run_completes() {
    let (failed, _, _) = run_with_fault("plugin-panic", "panic", &[]);
    for r in &failed {
        let m = r["message"].as_str().unwrap_or("");
        assert!(m.contains("panic"), "the message says what happened: {r}");
    }
}

/// testfns with `fault=abort` aborts the whole process where x0 > 2.5, as a segfaulting
/// simulator would. With `--isolate` it runs in `krigopt worker` processes: each abort is a
/// worker that died, its trial is retried once on a fresh worker (and aborts again), so those
/// trials fail, every other result is kept and the run spends its budget.
#[test]
fn an_isolated_plugin_that_aborts_fails_trials_and_the_run_completes() {
    let (_, err, scratch) = run_with_fault("plugin-abort", "abort", &["--isolate"]);
    assert!(!err.contains("panicked"), "{err}");
    let config =
        std::fs::read_to_string(scratch.join("run").join("config.toml")).expect("config.toml");
    assert!(config.contains("isolate = true"), "{config}");
}

/// `--eval-timeout` cannot stop an in-process plugin; saying so beats hanging silently.
#[test]
fn eval_timeout_with_an_in_process_plugin_is_a_usage_error() {
    let so = plugin_cdylib("krigopt-testfns");
    let out = run_timed(
        &[
            "eval",
            "--plugin",
            path_str(&so),
            "--x",
            "1,2",
            "--eval-timeout",
            "2",
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--eval-timeout") && err.contains("--isolate"),
        "{err}"
    );
}

/// `krigopt worker`: a plugin behind the exec protocol, driven directly with a script of
/// requests (initialize with options, evaluate, a bad x, an unknown method, shutdown, EOF).
#[test]
fn worker_serves_a_plugin_over_the_exec_protocol() {
    use std::io::Write;
    let so = plugin_cdylib("krigopt-testfns");
    let mut child = std::process::Command::new(krigopt_bin())
        .args(["worker", "--plugin", path_str(&so)])
        .stdin(std::process::Stdio::piped())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn krigopt worker");
    let script = [
        r#"{"jsonrpc":"2.0","id":1,"method":"initialize","params":{"protocol":{"versions":[1]},"options":{"function":"branin"}}}"#,
        r#"{"jsonrpc":"2.0","id":2,"method":"evaluate","params":{"trial":0,"x":[3.141592653589793,2.275],"seed":1}}"#,
        r#"{"jsonrpc":"2.0","id":3,"method":"evaluate","params":{"trial":1,"x":[1.0],"seed":1}}"#,
        r#"{"jsonrpc":"2.0","id":4,"method":"ask","params":{}}"#,
        r#"{"jsonrpc":"2.0","id":5,"method":"shutdown","params":{}}"#,
    ];
    let mut stdin = child.stdin.take().unwrap();
    for line in script {
        writeln!(stdin, "{line}").unwrap();
    }
    drop(stdin);
    let out = child.wait_with_output().expect("worker output");
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let replies: Vec<Value> = String::from_utf8_lossy(&out.stdout)
        .lines()
        .map(|l| serde_json::from_str(l).expect("JSON line"))
        .collect();
    assert_eq!(replies.len(), 5, "{replies:?}");
    let init = &replies[0]["result"];
    assert_eq!(init["protocol"]["version"], 1, "{init}");
    assert_eq!(init["evaluator"]["name"], "testfns", "{init}");
    assert_eq!(
        init["problem"]["inputs"].as_array().map(Vec::len),
        Some(2),
        "{init}"
    );
    // Branin's global minimum, 0.397887 at (π, 2.275).
    let y = replies[1]["result"]["y"].as_f64().expect("y");
    assert!((y - 0.397_887).abs() < 1e-5, "{}", replies[1]);
    assert_eq!(replies[2]["error"]["code"], -32602, "{}", replies[2]);
    assert_eq!(replies[3]["error"]["code"], -32601, "{}", replies[3]);
    assert_eq!(replies[4]["result"], Value::Null, "{}", replies[4]);
}

/// Ctrl-C while an in-process plugin evaluates a long design: the run stops after the
/// evaluation in progress (not after the whole queued design), tells what finished, and the
/// resume evaluates only the rest.
#[test]
fn sigint_with_an_in_process_plugin_stops_after_the_evaluation_in_progress() {
    let so = plugin_cdylib("krigopt-testfns");
    let scratch = scratch_dir("plugin-sigint");
    let out_dir = scratch.join("run");
    let mut child = std::process::Command::new(krigopt_bin())
        .args([
            "run",
            "--plugin",
            path_str(&so),
            "--set",
            "sleep_ms=500",
            "--budget",
            "18",
        ])
        .args([
            "--initial",
            "14",
            "--workers",
            "1",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("spawn krigopt run");
    let deadline = std::time::Instant::now() + LIMIT;
    let told = || {
        std::fs::read_to_string(out_dir.join("journal.jsonl")).map_or(0, |t| {
            t.lines()
                .filter(|l| l.contains("\"kind\":\"result\""))
                .count()
        })
    };
    while told() < 2 {
        assert!(std::time::Instant::now() < deadline, "no results");
        std::thread::sleep(Duration::from_millis(20));
    }
    let sent = std::process::Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(sent.success());
    let at = std::time::Instant::now();
    let status = child.wait().expect("wait");
    let waited = at.elapsed();
    assert_eq!(status.code(), Some(130));
    // Not a speed measurement: a bound an order of magnitude apart. Stopping waits for the one
    // evaluation in progress (0.5 s), where draining the queued design took 5 s or more.
    assert!(waited < Duration::from_secs(3), "stopped after {waited:?}");
    let before = told();
    assert!((2..14).contains(&before), "{before} results told");
    let out = run_timed(
        &["run", "--resume", path_str(&out_dir), "--quiet"],
        &[],
        LIMIT,
    );
    assert!(out.status.success(), "{}", describe(&out));
    let trials: std::collections::BTreeSet<u64> = journal_results(&out_dir)
        .iter()
        .map(|r| r["trial"].as_u64().unwrap())
        .collect();
    assert_eq!(trials.len(), 18, "every trial once");
    assert_eq!(
        journal_results(&out_dir).len(),
        18,
        "no trial journaled twice"
    );
}

/// `KRIGOPT_PLUGIN_ABI_MINOR=0` loads a plugin as ABI 1.0 (docs/plugin-abi.md, "Host
/// switch"): `plugin info` shows 1.0 and no 1.1 entries; a microgrid run with 4 repeats then
/// goes one `evaluate` per replicate instead of one `evaluate_batch` per trial, and its
/// journal holds the same trials with the same values bit for bit; a value the host does not
/// speak is a usage error naming the variable.
#[test]
fn the_abi_minor_switch_loads_a_plugin_as_1_0_with_the_same_results() {
    let so = plugin_cdylib("krigopt-microgrid");
    let info = |minor: &str| {
        let out = run_timed(
            &["plugin", "info", path_str(&so)],
            &[("KRIGOPT_PLUGIN_ABI_MINOR", minor)],
            LIMIT,
        );
        assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
        stdout_json(&out)
    };
    let (v10, v11) = (info("0"), info("1"));
    assert_eq!(
        (v10["abi"].as_str(), v11["abi"].as_str()),
        (Some("1.0"), Some("1.1"))
    );
    assert_eq!(v10["entries"], serde_json::json!([]), "{v10}");
    assert_eq!(
        v11["entries"],
        serde_json::json!(["evaluate_batch", "trace"]),
        "{v11}"
    );
    assert!(
        v10["problem"].get("traces").is_none(),
        "a 1.0 host gets no traces"
    );

    let dir = scratch_dir("abi-minor-switch");
    let run = |minor: &str| {
        let out_dir = dir.join(format!("minor{minor}"));
        let out = run_timed(
            &[
                "run",
                "--plugin",
                path_str(&so),
                "--set",
                "t_end=30",
                "--set",
                "t_cost=10",
                "--repeats",
                "4",
                "--initial",
                "10",
                "--budget",
                "12",
                "--seed",
                "3",
                "--workers",
                "2",
                "--quiet",
                "--out",
                path_str(&out_dir),
            ],
            &[("KRIGOPT_PLUGIN_ABI_MINOR", minor)],
            LIMIT,
        );
        assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
        journal_results(&out_dir)
            .iter()
            .map(|r| {
                let bits = |v: &Value| {
                    v.as_array()
                        .expect("array")
                        .iter()
                        .map(|x| x.as_f64().expect("number").to_bits())
                        .collect::<Vec<_>>()
                };
                (
                    r["trial"].as_u64(),
                    bits(&r["x"]),
                    r["y"].as_f64().map(f64::to_bits),
                )
            })
            .collect::<Vec<_>>()
    };
    let (batched, single) = (run("1"), run("0"));
    assert_eq!(batched.len(), 12);
    assert_eq!(batched, single, "the 1.0 path told other values");
    assert!(
        !dir.join("minor0/best_trace.csv").exists() && dir.join("minor1/best_trace.csv").exists(),
        "only the 1.1 run has the trace entry"
    );

    let bad = run_timed(
        &["plugin", "info", path_str(&so)],
        &[("KRIGOPT_PLUGIN_ABI_MINOR", "7")],
        LIMIT,
    );
    assert_eq!(bad.status.code(), Some(2), "{}", describe(&bad));
    assert!(
        stderr_text(&bad).contains("KRIGOPT_PLUGIN_ABI_MINOR"),
        "{}",
        describe(&bad)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
