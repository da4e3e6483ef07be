//! The Python side of `krigopt serve`: the asynchronous example driver and the client's own
//! unit tests, run against the real binary. Skipped, with a message, when `python3` is absent.

use krigopt_tests::{krigopt_bin, workspace_root};
use serde_json::Value;
use std::io::Read;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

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

/// Runs a command to completion, killing it after `limit` (a hang fails the test).
fn run_with_limit(cmd: &mut Command, limit: Duration) -> Output {
    let mut child = cmd
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn python3");
    let mut out = child.stdout.take().expect("stdout");
    let mut err = child.stderr.take().expect("stderr");
    let t_out = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = out.read_to_end(&mut v);
        v
    });
    let t_err = std::thread::spawn(move || {
        let mut v = Vec::new();
        let _ = err.read_to_end(&mut v);
        v
    });
    let deadline = Instant::now() + limit;
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!(
                "timed out after {limit:?}; stderr:\n{}",
                String::from_utf8_lossy(&t_err.join().unwrap_or_default())
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    Output {
        status,
        stdout: t_out.join().unwrap_or_default(),
        stderr: t_err.join().unwrap_or_default(),
    }
}

fn show(o: &Output) -> String {
    format!(
        "status {:?}\n--- stdout\n{}\n--- stderr\n{}",
        o.status.code(),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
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
    assert!(o.status.success(), "{}", show(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout.lines().last().unwrap_or_default();
    let v: Value = serde_json::from_str(last).unwrap_or_else(|e| panic!("{e}: {}", show(&o)));
    assert_eq!(v["evaluations"], 40, "{}", show(&o));
    let y = v["best"]["y"].as_f64().expect("best y");
    assert!(
        y < 2.0,
        "branin best {y} after 40 evaluations: {}",
        show(&o)
    );
    // Asynchronous: some result was told while other points were pending.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(stderr.contains("3 pending"), "{}", show(&o));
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
    assert!(o.status.success(), "{}", show(&o));
    assert!(!stderr.contains("skipped"), "{}", show(&o));
    if let Some(line) = stderr.lines().find(|l| l.contains("ask latency")) {
        eprintln!("{line}");
    }
}
