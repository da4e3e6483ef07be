//! External evaluators end to end through the real `krigopt` binary: a Python `--exec` worker,
//! the deliberately faulty worker (crash, hang past `--eval-timeout`, garbage on stdout, NaN,
//! model failure, JSON-RPC error: every trial still journaled with its status and message, the
//! run completes its budget and finds the best), a shell `--exec-oneshot` evaluator whose
//! problem comes from a `[problem]` config file, and commands that exit at once.
//!
//! Every child runs under a deadline ([`run_timed`]); tests that need python3 print
//! `SKIPPED: ...` and pass when it is missing.

use krigopt_tests::{
    describe, have, journal_results, krigopt_timed, path_str, scratch_dir, stdout_json,
};
use serde_json::Value;
use std::process::{Command, Output, Stdio};
use std::time::Duration;

/// `krigopt ARGS` from the workspace root, killed after `limit`.
fn run_timed(args: &[&str], limit: Duration) -> Output {
    krigopt_timed(args, &[], limit)
}

const LIMIT: Duration = Duration::from_secs(60);

/// The Python worker's branin (examples/python_exec) run through the exec path makes the run
/// the in-process built-in makes with the same flags: the same trials and the same best, to
/// 1e-6 (the two branin implementations differ in the last bits). (This test used to bound seed 1's
/// best by 0.45; the search's default changed since, and one seed's quality is a benchmark's
/// business: over seeds 1–20 at this budget the built-in's best is above 0.45 on 3.)
#[test]
fn python_worker_runs_the_search_the_builtin_runs() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("exec-python");
    let run = |evaluator: &[&str], out_dir: &std::path::Path| {
        let mut args = vec!["run"];
        args.extend_from_slice(evaluator);
        // One point per adaptive step, so that the two runs ask the same points in the same
        // order whatever the workers' timing.
        args.extend_from_slice(&[
            "--budget",
            "30",
            "--workers",
            "2",
            "--batch",
            "1",
            "--quiet",
        ]);
        args.extend_from_slice(&["--out", path_str(out_dir)]);
        let out = run_timed(&args, LIMIT);
        assert_eq!(
            out.status.code(),
            Some(0),
            "{evaluator:?}: {}",
            describe(&out)
        );
        stdout_json(&out)
    };
    let exec_dir = dir.join("exec");
    let exec = run(
        &["--exec", "python3 examples/python_exec/evaluator.py"],
        &exec_dir,
    );
    let builtin = run(&["--builtin", "branin"], &dir.join("builtin"));
    assert_eq!(exec["evaluations"], 30);
    let records = journal_results(&exec_dir);
    assert_eq!(records.len(), 30);
    assert!(records.iter().all(|r| r["status"] == "ok"), "{records:#?}");
    let builtin_records = journal_results(&dir.join("builtin"));
    // The two branins differ in the last bits; the late phase's ascent, which stops at a
    // tolerance, turns that into differences of about 1e-8 in the points it proposes.
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-6 * (1.0 + b.abs());
    for (k, (e, b)) in records.iter().zip(&builtin_records).enumerate() {
        let (ex, bx) = (e["x"].as_array().unwrap(), b["x"].as_array().unwrap());
        assert!(
            ex.iter()
                .zip(bx)
                .all(|(p, q)| close(p.as_f64().unwrap(), q.as_f64().unwrap())),
            "trial {k}: exec x {ex:?}, builtin x {bx:?}"
        );
    }
    let (e, b) = (
        exec["best"]["y"].as_f64().expect("best y"),
        builtin["best"]["y"].as_f64().expect("best y"),
    );
    assert!(close(e, b), "exec best {e}, builtin best {b}");
    // Branin's minimum is 0.397887: no best can be below it.
    assert!(e >= 0.397887 - 1e-6, "best {e}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// The faulty worker's fault bands moved to x0 ≥ 5 so the minimum of sum(x²) at the origin is
/// reachable; a 20-point Latin hypercube puts two points in each band.
#[test]
fn faulty_worker_every_fault_is_a_journaled_failure_and_the_run_completes() {
    if !have("python3") {
        return;
    }
    let dir = scratch_dir("exec-faulty");
    let out_dir = dir.join("run");
    let pid_dir = dir.join("pids");
    std::fs::create_dir_all(&pid_dir).expect("pid dir");
    let regions = r#"regions={"crash":[5,6],"hang":[6,7],"garbage":[7,8],"nan":[8,9],"fail":[9,9.5],"error":[9.5,10.01]}"#;
    let pid_set = format!("pid_dir={}", path_str(&pid_dir));
    let out = run_timed(
        &[
            "run",
            "--exec",
            "python3 examples/faulty_worker/faulty.py",
            "--set",
            regions,
            "--set",
            &pid_set,
            "--eval-timeout",
            "1",
            "--initial",
            "20",
            "--budget",
            "30",
            "--workers",
            "2",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let summary = stdout_json(&out);
    let records = journal_results(&out_dir);
    assert_eq!(records.len(), 30, "every trial is journaled");
    let trials: std::collections::BTreeSet<u64> =
        records.iter().filter_map(|r| r["trial"].as_u64()).collect();
    assert_eq!(trials, (0..30).collect(), "trials 0..30, each once");

    let failed: Vec<&Value> = records.iter().filter(|r| r["status"] == "failed").collect();
    let message_of = |band: (f64, f64)| -> Vec<String> {
        failed
            .iter()
            .filter(|r| {
                let x0 = r["x"][0].as_f64().unwrap_or(f64::NAN);
                band.0 <= x0 && x0 < band.1
            })
            .map(|r| r["message"].as_str().unwrap_or("").to_owned())
            .collect()
    };
    for (what, band, needle) in [
        ("crash", (5.0, 6.0), "exited with status 3"),
        ("hang", (6.0, 7.0), "timed out"),
        ("garbage", (7.0, 8.0), "invalid line"),
        ("nan", (8.0, 9.0), "non-finite"),
        ("fail", (9.0, 9.5), "solver diverged"),
        ("error", (9.5, 10.01), "-32603"),
    ] {
        let msgs = message_of(band);
        assert!(
            !msgs.is_empty(),
            "no failed trial in the {what} band:\n{records:#?}"
        );
        for m in &msgs {
            assert!(m.contains(needle), "{what}: message {m:?} lacks {needle:?}");
        }
    }
    // Outside the bands every trial succeeded, and the failures are the summary's.
    for r in &records {
        let x0 = r["x"][0].as_f64().expect("x0");
        if x0 < 5.0 {
            assert_eq!(r["status"], "ok", "{r}");
        } else {
            assert_eq!(r["status"], "failed", "{r}");
            assert!(r["y"].is_null(), "{r}");
        }
    }
    assert_eq!(summary["failures"].as_u64(), Some(failed.len() as u64));
    let best = summary["best"]["y"].as_f64().expect("best y");
    assert!(
        best < 0.1,
        "best {best}; the minimum is 0 at the origin:\n{summary:#}"
    );

    // Hung workers were killed with their process group: no `sleep 1000` grandchild survives.
    std::thread::sleep(Duration::from_millis(200));
    let grandchildren: Vec<String> = std::fs::read_dir(&pid_dir)
        .expect("pid dir")
        .filter_map(Result::ok)
        .filter_map(|e| e.file_name().into_string().ok())
        .filter_map(|f| f.strip_prefix("grandchild-").map(str::to_owned))
        .collect();
    assert!(
        !grandchildren.is_empty(),
        "the hang band started grandchildren"
    );
    for pid in grandchildren {
        let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap_or_default();
        let alive = !status.is_empty() && !status.contains("State:\tZ");
        assert!(!alive, "grandchild {pid} is still running");
    }
}

#[test]
fn oneshot_shell_evaluator_with_a_problem_file() {
    // `--version` is not portable across sh and awk implementations: ask the shell instead.
    let tools = Command::new("sh")
        .args(["-c", "command -v awk && command -v sed"])
        .stdout(Stdio::null())
        .status()
        .is_ok_and(|s| s.success());
    if !tools {
        eprintln!("SKIPPED: sh, awk or sed is not installed");
        return;
    }
    let dir = scratch_dir("exec-oneshot");
    let cfg = dir.join("oneshot.toml");
    std::fs::write(
        &cfg,
        "[[problem.inputs]]\nname = \"a\"\nlower = -2\nupper = 3\n\n\
         [[problem.inputs]]\nname = \"b\"\nlower = -2\nupper = 3\n",
    )
    .expect("write config");
    let out_dir = dir.join("run");
    let out = run_timed(
        &[
            "run",
            "--exec-oneshot",
            "sh examples/shell_oneshot/eval.sh",
            "--config",
            path_str(&cfg),
            "--budget",
            "30",
            "--workers",
            "2",
            // One point per adaptive step, as when this test was written (the default batch
            // now follows --workers): what is checked is that the exec path reaches what the
            // sequential method reaches on branin in 30 evaluations; the quality of batches is
            // a benchmark's business, not one seed's.
            "--batch",
            "1",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let summary = stdout_json(&out);
    let best = summary["best"]["y"].as_f64().expect("best y");
    assert!(
        best < 0.05,
        "best {best}; the minimum is 0 at (1, 1):\n{summary:#}"
    );
    assert_eq!(journal_results(&out_dir).len(), 30);

    // The same evaluator through `eval`: (a, b) = (2, -1) gives 1 + 4.
    let out = run_timed(
        &[
            "eval",
            "--exec-oneshot",
            "sh examples/shell_oneshot/eval.sh",
            "--config",
            path_str(&cfg),
            "--x",
            "2,-1",
        ],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    assert_eq!(stdout_json(&out)["y"].as_f64(), Some(5.0));

    // Without the problem file a one-shot evaluator has no inputs: a usage error saying so.
    let out = run_timed(
        &[
            "run",
            "--exec-oneshot",
            "sh examples/shell_oneshot/eval.sh",
            "--budget",
            "5",
            "--quiet",
            "--out",
            path_str(&dir.join("no-problem")),
        ],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("problem.inputs"),
        "{}",
        describe(&out)
    );
}

#[test]
fn exec_command_that_exits_at_once_is_a_clear_error() {
    let dir = scratch_dir("exec-bad");
    for (cmd, needle) in [
        ("exit 3", "exited with status 3"),
        ("true", "exited with status 0"),
        ("no_such_command_krigopt_test", "not found"),
    ] {
        let out_dir = dir.join(cmd.replace(' ', "_"));
        let out = run_timed(
            &[
                "run",
                "--exec",
                cmd,
                "--budget",
                "5",
                "--quiet",
                "--out",
                path_str(&out_dir),
            ],
            LIMIT,
        );
        assert_eq!(out.status.code(), Some(2), "{cmd}:\n{}", describe(&out));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("--exec") && err.contains(cmd), "{cmd}: {err}");
        assert!(
            err.contains("initialize") && err.contains(needle),
            "{cmd}: {err}"
        );
        assert!(
            out.stdout.is_empty(),
            "{cmd}: nothing on stdout:\n{}",
            describe(&out)
        );
    }
}

/// `eval` through an exec worker: the worker starts, answers, and is shut down (the command
/// returns at once); with noise, replicates differ and `y` is their mean.
#[test]
fn eval_through_an_exec_worker() {
    if !have("python3") {
        return;
    }
    let out = run_timed(
        &[
            "eval",
            "--exec",
            "python3 examples/python_exec/evaluator.py",
            "--set",
            "noise=0.1",
            "--repeats",
            "2",
            "--x",
            "3.141592653589793,2.275",
        ],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let doc = stdout_json(&out);
    let ys: Vec<f64> = doc["replicates"]
        .as_array()
        .expect("replicates")
        .iter()
        .map(|r| r["y"].as_f64().expect("replicate y"))
        .collect();
    assert_eq!(ys.len(), 2);
    assert_ne!(ys[0], ys[1], "noise drawn from distinct seeds");
    let mean = doc["y"].as_f64().expect("y");
    assert!((mean - (ys[0] + ys[1]) / 2.0).abs() < 1e-12, "{doc:#}");
}

/// A worker that dies after two evaluations and then cannot start again (a licence lost):
/// instead of failing the rest of the budget, the run stops with exit 1, says how to resume,
/// and keeps what was computed; once the worker can start again the resume completes.
#[test]
fn a_worker_that_cannot_be_restarted_stops_the_run_for_a_resume() {
    if !have("python3") {
        println!("SKIPPED: python3 not found");
        return;
    }
    let dir = scratch_dir("exec-norestart");
    let script = dir.join("licensed.py");
    std::fs::write(
        &script,
        r#"import json, os, sys
marker = sys.argv[1]
if os.environ.get("LICENSED") != "1":
    if os.path.exists(marker):
        sys.stderr.write("cannot get a licence\n"); sys.exit(4)
    open(marker, "w").write("used")
n = 0
for line in sys.stdin:
    m = json.loads(line); i = m["id"]
    if m["method"] == "initialize":
        r = {"problem": {"inputs": [{"name": "a", "lower": 0, "upper": 1}, {"name": "b", "lower": 0, "upper": 1}]}}
    elif m["method"] == "evaluate":
        n += 1
        if os.environ.get("LICENSED") != "1" and n > 2:
            os._exit(7)
        x = m["params"]["x"]; r = {"status": "ok", "y": (x[0] - 0.3) ** 2 + (x[1] - 0.6) ** 2}
    else:
        r = None
    sys.stdout.write(json.dumps({"jsonrpc": "2.0", "id": i, "result": r}) + "\n"); sys.stdout.flush()
"#,
    )
    .unwrap();
    let marker = dir.join("marker");
    let cmd = format!("python3 {} {}", path_str(&script), path_str(&marker));
    let out_dir = dir.join("run");
    let args = [
        "run",
        "--exec",
        &cmd,
        "--budget",
        "12",
        "--workers",
        "1",
        "--quiet",
        "--out",
        path_str(&out_dir),
    ];
    let out = run_timed(&args, LIMIT);
    assert_eq!(out.status.code(), Some(1), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("cannot get a licence") && err.contains("--resume"),
        "{err}"
    );
    assert_eq!(
        journal_results(&out_dir).len(),
        2,
        "the two results are kept"
    );
    let resume = [
        "run",
        "--resume",
        path_str(&out_dir),
        "--workers",
        "1",
        "--quiet",
    ];
    let out = krigopt_timed(&resume, &[("LICENSED", "1")], LIMIT);
    assert!(out.status.success(), "{}", describe(&out));
    let results = journal_results(&out_dir);
    assert_eq!(results.len(), 12, "{results:?}");
    assert!(results.iter().all(|r| r["status"] == "ok"), "{results:?}");
}

/// A worker that declares `max_concurrency: 3` gets up to three requests at once even with
/// `--workers 1` (docs/protocol.md "exec"), and may answer them in any order.
#[test]
fn max_concurrency_puts_several_requests_in_flight_on_one_worker() {
    if !have("python3") {
        println!("SKIPPED: python3 not found");
        return;
    }
    let dir = scratch_dir("exec-concurrency");
    let script = dir.join("concurrent.py");
    let record = dir.join("max_in_flight");
    std::fs::write(
        &script,
        r#"import json, os, select, sys
record = sys.argv[1]
pending, most, buf = [], 0, b""
def answer(i, r):
    sys.stdout.write(json.dumps({"jsonrpc": "2.0", "id": i, "result": r}) + "\n"); sys.stdout.flush()
def lines():
    # Unbuffered reads: a buffered readline would hide lines from select().
    global buf
    while True:
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            yield line
        ready, _, _ = select.select([0], [], [], 0.3)
        if not ready:
            yield None
            continue
        chunk = os.read(0, 65536)
        if not chunk:
            return
        buf += chunk
for line in lines():
    if line is None:
        # Quiet for a moment: answer what is waiting, the newest first.
        for i, x in reversed(pending):
            answer(i, {"status": "ok", "y": (x[0] - 0.3) ** 2 + (x[1] - 0.6) ** 2})
        pending = []
        continue
    m = json.loads(line)
    if m["method"] == "initialize":
        answer(m["id"], {"problem": {"inputs": [{"name": "a", "lower": 0, "upper": 1},
                                                {"name": "b", "lower": 0, "upper": 1}]},
                         "capabilities": {"max_concurrency": 3}})
    elif m["method"] == "evaluate":
        pending.append((m["id"], m["params"]["x"]))
        most = max(most, len(pending))
        open(record, "w").write(str(most))
    else:
        answer(m["id"], None)
"#,
    )
    .unwrap();
    let cmd = format!("python3 {} {}", path_str(&script), path_str(&record));
    let out_dir = dir.join("run");
    let out = run_timed(
        &[
            "run",
            "--exec",
            &cmd,
            "--workers",
            "1",
            "--budget",
            "12",
            "--initial",
            "6",
            "--batch",
            "3",
            "--quiet",
            "--out",
            path_str(&out_dir),
        ],
        LIMIT,
    );
    assert!(out.status.success(), "{}", describe(&out));
    assert_eq!(journal_results(&out_dir).len(), 12);
    let most: usize = std::fs::read_to_string(&record)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    assert_eq!(most, 3, "requests in flight on the one worker");
}

/// Ctrl-C (SIGINT) while a worker hangs: the run stops with exit 130 and a resume hint, and the
/// worker (in a process group of its own, which a terminal's Ctrl-C does not reach) is shut
/// down instead of left running.
#[test]
fn sigint_stops_the_run_and_its_workers() {
    if !have("python3") || !have("kill") {
        println!("SKIPPED: python3 or kill not found");
        return;
    }
    let dir = scratch_dir("exec-sigint");
    let script = dir.join("hang.py");
    let pid_file = dir.join("worker.pid");
    std::fs::write(
        &script,
        r#"import json, os, sys, time
for line in sys.stdin:
    m = json.loads(line)
    if m["method"] == "initialize":
        r = {"problem": {"inputs": [{"name": "a", "lower": 0, "upper": 1}]}}
    elif m["method"] == "evaluate":
        open(sys.argv[1], "w").write(str(os.getpid()))
        time.sleep(600)
    else:
        r = None
    sys.stdout.write(json.dumps({"jsonrpc": "2.0", "id": m["id"], "result": r}) + "\n"); sys.stdout.flush()
"#,
    )
    .unwrap();
    let cmd = format!("python3 {} {}", path_str(&script), path_str(&pid_file));
    let out_dir = dir.join("run");
    let mut child = Command::new(krigopt_tests::krigopt_bin())
        .args([
            "run",
            "--exec",
            &cmd,
            "--budget",
            "6",
            "--workers",
            "1",
            "--quiet",
            "--out",
        ])
        .arg(&out_dir)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn krigopt run");
    let deadline = std::time::Instant::now() + LIMIT;
    while !pid_file.exists() {
        assert!(
            std::time::Instant::now() < deadline,
            "the worker never evaluated"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let worker: u32 = std::fs::read_to_string(&pid_file)
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    let sent = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .expect("kill");
    assert!(sent.success());
    let status = loop {
        if let Some(s) = child.try_wait().expect("wait") {
            break s;
        }
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("krigopt did not stop after SIGINT");
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).unwrap();
    assert_eq!(status.code(), Some(130), "{err}");
    assert!(
        err.contains("interrupted by SIGINT") && err.contains("--resume"),
        "{err}"
    );
    // Gone, or a zombie waiting for init to reap it.
    let alive = || {
        std::fs::read_to_string(format!("/proc/{worker}/stat"))
            .is_ok_and(|stat| !stat.split(") ").nth(1).unwrap_or("").starts_with('Z'))
    };
    let until = std::time::Instant::now() + Duration::from_secs(10);
    while alive() && std::time::Instant::now() < until {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(!alive(), "worker {worker} still running");
}
