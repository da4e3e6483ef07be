//! The Python side of `krigopt serve`: the asynchronous example driver and the client's own
//! unit tests, run against the real binary. Skipped, with a message, when `python3` is absent.

use krigopt_tests::{describe, krigopt_bin, run_with_limit, workspace_root};
use serde_json::Value;
use std::process::{Command, Stdio};
use std::time::Duration;

fn have_python() -> bool {
    let ok = Command::new("python3")
        .arg("--version")
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("SKIPPED: python3 is not installed; the Python serve tests did not run");
    }
    ok
}

#[test]
fn python_driver_runs_asynchronously_to_the_budget() {
    if !have_python() {
        return;
    }
    let root = workspace_root();
    let driver = root.join("examples/python_serve_driver/driver.py");
    let o = run_with_limit(
        Command::new("python3")
            .arg(&driver)
            .arg("--krigopt")
            .arg(krigopt_bin())
            .args(["--budget", "40", "--q", "4"]),
        Duration::from_secs(300),
    );
    assert!(o.status.success(), "{}", describe(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    let v: Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {}", describe(&o)));
    assert_eq!(v["evaluations"], 40, "{}", describe(&o));
    let y = v["best"]["y"].as_f64().expect("best y");
    assert!(
        y < 2.0,
        "branin best {y} after 40 evaluations: {}",
        describe(&o)
    );
    // Asynchronous: some result was told while other points were pending.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("3 pending"), "{}", describe(&o));
}

#[test]
fn python_client_unit_tests_pass() {
    if !have_python() {
        return;
    }
    let root = workspace_root();
    let o = run_with_limit(
        Command::new("python3")
            .current_dir(&root)
            .args([
                "-m",
                "unittest",
                "-v",
                "clients/python/test_krigopt_client.py",
            ])
            .env("KRIGOPT_BIN", krigopt_bin()),
        Duration::from_secs(300),
    );
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{}", describe(&o));
    assert!(!stderr.contains("skipped"), "{}", describe(&o));
    if let Some(line) = stderr.lines().find(|l| l.contains("ask latency")) {
        eprintln!("{line}");
    }
}
