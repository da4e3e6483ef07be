//! `krigopt run` end to end: determinism across worker counts, kill -9 then `--resume` at
//! several cut points, and corrupt checkpoints.

use krigopt_tests::{
    describe, journal_results, kill_after_results, krigopt, krigopt_bin, scratch_dir,
    workspace_root,
};
use serde_json::Value;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

/// One result record: (trial, x, seed, status, y), floats as bit patterns.
type ResultKey = (u64, Vec<u64>, u64, String, Option<u64>);

/// The result records of a journal, sorted by trial.
fn results(dir: &Path) -> Vec<ResultKey> {
    let text = std::fs::read_to_string(dir.join("journal.jsonl")).expect("journal");
    let mut out: Vec<_> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["kind"] == "result")
        .map(|v| {
            (
                v["trial"].as_u64().unwrap(),
                v["x"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|x| x.as_f64().unwrap().to_bits())
                    .collect(),
                v["seed"].as_u64().unwrap(),
                v["status"].as_str().unwrap().to_string(),
                v["y"].as_f64().map(f64::to_bits),
            )
        })
        .collect();
    out.sort_by_key(|r| r.0);
    out
}

fn replicate_seeds(dir: &Path) -> Vec<(u64, u64, u64)> {
    let text = std::fs::read_to_string(dir.join("journal.jsonl")).expect("journal");
    let mut out: Vec<_> = text
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["kind"] == "replicate")
        .map(|v| {
            (
                v["trial"].as_u64().unwrap(),
                v["replicate"].as_u64().unwrap(),
                v["seed"].as_u64().unwrap(),
            )
        })
        .collect();
    out.sort();
    out
}

fn summary_best(dir: &Path) -> Value {
    let s: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    s["best"].clone()
}

#[test]
fn same_seed_same_trials_with_one_or_several_workers() {
    let base = scratch_dir("determinism");
    let mut dirs = Vec::new();
    for workers in ["1", "3"] {
        let dir = base.join(format!("w{workers}"));
        let out = krigopt(&[
            "run",
            "--builtin",
            "hartmann6",
            "--budget",
            "30",
            "--repeats",
            "3",
            "--batch",
            "2",
            "--workers",
            workers,
            "--seed",
            "7",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", describe(&out));
        dirs.push(dir);
    }
    let (a, b) = (results(&dirs[0]), results(&dirs[1]));
    assert_eq!(a.len(), 30);
    assert_eq!(
        a, b,
        "trials, x, seeds and values must not depend on the worker count"
    );
    let seeds = replicate_seeds(&dirs[0]);
    assert_eq!(seeds.len(), 90);
    assert_eq!(seeds, replicate_seeds(&dirs[1]));
    // Replicate seeds are distinct.
    let mut s: Vec<u64> = seeds.iter().map(|r| r.2).collect();
    s.sort();
    s.dedup();
    assert_eq!(s.len(), 90);
    // A different seed gives a different run.
    let dir = base.join("other-seed");
    let out = krigopt(&[
        "run",
        "--builtin",
        "hartmann6",
        "--budget",
        "30",
        "--seed",
        "8",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    assert_ne!(results(&dir)[0].1, a[0].1);
}

fn exec_args(dir: &Path) -> Vec<String> {
    let worker = workspace_root().join("examples/python_exec/evaluator.py");
    vec![
        "run".into(),
        "--exec".into(),
        format!("python3 {}", worker.display()),
        "--set".into(),
        "sleep=0.02".into(),
        "--budget".into(),
        "26".into(),
        "--workers".into(),
        "1".into(),
        "--seed".into(),
        "3".into(),
        "--out".into(),
        dir.to_str().unwrap().into(),
    ]
}

fn python_available() -> bool {
    Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

#[test]
fn kill_minus_nine_then_resume_equals_an_uninterrupted_run() {
    if !python_available() {
        eprintln!("SKIPPED: python3 is needed for the exec worker");
        return;
    }
    let base = scratch_dir("resume");
    let full = base.join("full");
    let out = krigopt(
        &exec_args(&full)
            .iter()
            .map(String::as_str)
            .collect::<Vec<_>>(),
    );
    assert!(out.status.success(), "{}", describe(&out));
    let reference = results(&full);
    assert_eq!(reference.len(), 26);

    for cut in [3usize, 9, 17, 24] {
        let dir = base.join(format!("cut{cut}"));
        let told = kill_after_results(
            Command::new(krigopt_bin()).args(exec_args(&dir)),
            &dir.join("journal.jsonl"),
            cut,
            Duration::from_secs(60),
        );
        assert!(
            told < 26,
            "cut {cut}: the run finished before it was killed"
        );
        let out = krigopt(&["run", "--resume", dir.to_str().unwrap()]);
        assert!(out.status.success(), "cut {cut}: {}", describe(&out));
        assert_eq!(
            results(&dir),
            reference,
            "cut {cut}: trials differ from the uninterrupted run"
        );
        assert_eq!(
            summary_best(&dir),
            summary_best(&full),
            "cut {cut}: best differs"
        );
    }
}

#[test]
fn corrupt_or_truncated_checkpoint_is_a_clear_error_and_keeps_the_journal() {
    let dir = scratch_dir("corrupt");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "12",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let ckpt = dir.join("checkpoint.bin");
    let journal = std::fs::read(dir.join("journal.jsonl")).unwrap();
    let good = std::fs::read(&ckpt).unwrap();

    let mut bad = good.clone();
    let n = bad.len();
    bad[n - 5] ^= 0x40;
    std::fs::write(&ckpt, &bad).unwrap();
    let out = krigopt(&["run", "--resume", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("checkpoint.bin") && e.contains("checksum"),
        "{e}"
    );

    std::fs::write(&ckpt, &good[..good.len() / 2]).unwrap();
    let out = krigopt(&["run", "--resume", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("truncated"));

    let mut v = good.clone();
    v[8] = 99;
    std::fs::write(&ckpt, &v).unwrap();
    let out = krigopt(&["run", "--resume", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("version 99"));

    assert_eq!(
        std::fs::read(dir.join("journal.jsonl")).unwrap(),
        journal,
        "journal untouched"
    );
    // A folder that already holds a run is not overwritten by a fresh run.
    let out = krigopt(&["run", "--builtin", "branin", "--out", dir.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));
}

#[test]
fn run_writes_every_file_and_the_summary_on_stdout() {
    let dir = scratch_dir("files");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "40",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    for f in [
        "config.toml",
        "journal.jsonl",
        "checkpoint.bin",
        "summary.json",
        "convergence.svg",
    ] {
        assert!(dir.join(f).exists(), "{f} missing");
    }
    let stdout: Value = serde_json::from_slice(&out.stdout).expect("summary JSON on stdout");
    assert_eq!(
        stdout,
        serde_json::from_str::<Value>(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
            .unwrap()
    );
    assert_eq!(stdout["evaluations"], 40);
    let best = stdout["best"]["y"].as_f64().unwrap();
    assert!(best < 0.45, "branin best {best} after 40 evaluations");
    let svg = std::fs::read_to_string(dir.join("convergence.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("</svg>"));
    // The convergence chart's parts, by their legend entries: every evaluation a dot, the best
    // so far a staircase.
    assert!(
        svg.contains(">evaluation<") && svg.contains(">best so far<"),
        "{svg}"
    );
    // One marker per evaluation: a dot, or a triangle at the top edge for a clipped outlier.
    let dots = svg.matches(r#"fill-opacity="0.55"/>"#).count();
    let clipped = svg.matches(r#"h-8z" fill="#).count();
    assert_eq!(dots + clipped, 40, "one marker per evaluation");
    // The effective configuration reruns.
    let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
    assert!(
        cfg.contains("builtin = \"branin\"") && cfg.contains("budget = 40"),
        "{cfg}"
    );
}

#[test]
fn progress_always_writes_lines_when_stderr_is_not_a_terminal() {
    // The tests capture stderr, as a log file or a batch system would: a bar would draw
    // nothing there, so `--progress always` prints plain lines.
    let dir = scratch_dir("progress-lines");
    let args = ["run", "--builtin", "branin", "--budget", "20", "--out"];
    let mut with = args.to_vec();
    with.extend([dir.to_str().unwrap(), "--progress", "always"]);
    let out = krigopt(&with);
    assert!(out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("progress: 0/20 evaluations"), "{err}");
    assert!(err.contains("progress: 20/20 evaluations, best "), "{err}");
    // By default (auto) only a terminal gets progress.
    let dir = scratch_dir("progress-auto");
    let mut auto = args.to_vec();
    auto.push(dir.to_str().unwrap());
    let out = krigopt(&auto);
    assert!(out.status.success(), "{}", describe(&out));
    assert!(!String::from_utf8_lossy(&out.stderr).contains("progress:"));
}

/// A checkpoint copied from another run (here: another seed) is refused instead of resumed
/// over this run's journal and summary; flags that would change a resumed run are refused too.
#[test]
fn a_checkpoint_from_another_run_and_flags_on_resume_are_refused() {
    let a = scratch_dir("resume-mine");
    let b = scratch_dir("resume-other");
    for (dir, seed) in [(&a, "1"), (&b, "2")] {
        let out = krigopt(&[
            "run",
            "--builtin",
            "branin",
            "--budget",
            "12",
            "--seed",
            seed,
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", describe(&out));
    }
    let summary = std::fs::read(a.join("summary.json")).unwrap();
    std::fs::copy(b.join("checkpoint.bin"), a.join("checkpoint.bin")).unwrap();
    let out = krigopt(&["run", "--resume", a.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("checkpoint.bin") && e.contains("seed 2 in the checkpoint, 1 in config.toml"),
        "{e}"
    );
    assert_eq!(
        std::fs::read(a.join("summary.json")).unwrap(),
        summary,
        "summary untouched"
    );

    // --budget may extend a resumed run (issue 18), but not shrink it below what was used.
    let out = krigopt(&["run", "--resume", b.to_str().unwrap(), "--budget", "5"]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--budget 5") && e.contains("12 evaluations"),
        "{e}"
    );
    let out = krigopt(&["run", "--resume", b.to_str().unwrap(), "--strategy", "ga"]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("--resume") && e.contains("--strategy") && e.contains("cannot be used with"),
        "{e}"
    );
    for flag in [
        ["--seed", "3"],
        ["--set", "dim=3"],
        ["--warm-start", "x.csv"],
        ["--repeats", "2"],
    ] {
        let out = krigopt(&["run", "--resume", b.to_str().unwrap(), flag[0], flag[1]]);
        assert_eq!(out.status.code(), Some(2), "{flag:?}: {}", describe(&out));
    }
    let out = krigopt(&["run", "--resume", b.to_str().unwrap(), "--isolate"]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    // What may change on resume still works.
    let out = krigopt(&[
        "run",
        "--resume",
        b.to_str().unwrap(),
        "--workers",
        "1",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", describe(&out));
}

/// `--warm-start FILE.csv`: its rows are told before the run and journaled with origin
/// `warm_start`; the file is recorded in config.toml; a file with as many rows as the budget,
/// or a bad cell, is refused before a run folder is made.
#[test]
fn warm_start_rows_are_journaled_and_bad_files_leave_no_run_folder() {
    let dir = scratch_dir("warm-start");
    let csv = dir.join("known.csv");
    std::fs::write(&csv, "x1,x2,y\n1.0,2.0,21.6\n-1.0,3.0,30.1\n3.0,4.0,nan\n").unwrap();
    let run = dir.join("run");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "12",
        "--warm-start",
        csv.to_str().unwrap(),
        "--out",
        run.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("known.csv:4:") && err.contains("failed trial"),
        "{err}"
    );
    let warm: Vec<Value> = std::fs::read_to_string(run.join("journal.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|r| r["kind"] == "result" && r["origin"] == "warm_start")
        .collect();
    assert_eq!(warm.len(), 3, "{warm:?}");
    assert_eq!(warm[0]["y"], 21.6);
    assert_eq!(warm[2]["status"], "failed");
    let results = results(&run);
    assert_eq!(
        results.len(),
        12,
        "every trial of the budget journaled once"
    );
    let cfg = std::fs::read_to_string(run.join("config.toml")).unwrap();
    assert!(
        cfg.contains("warm_start = ") && cfg.contains("known.csv"),
        "{cfg}"
    );

    let run2 = dir.join("run2");
    let many = dir.join("many.csv");
    let rows: String = (0..6).map(|i| format!("{i}.5,{i}.25,{i}\n")).collect();
    std::fs::write(&many, format!("x1,x2,y\n{rows}")).unwrap();
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "5",
        "--initial",
        "4",
        "--warm-start",
        many.to_str().unwrap(),
        "--out",
        run2.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    assert!(String::from_utf8_lossy(&out.stderr).contains("the budget is 5"));
    assert!(
        !run2.exists(),
        "a refused warm start left {}",
        run2.display()
    );
}

/// `--warm-start DIR` takes an earlier run's `trials.csv`: every trial it told comes back with
/// the same point and value (failed ones as failed); a CSV's columns are matched by name in
/// any order; a missing input column is named.
#[test]
fn warm_start_from_a_run_folder_and_columns_by_name() {
    let dir = scratch_dir("warm-start-folder");
    let first = dir.join("first");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "10",
        "--quiet",
        "--no-trace",
        "--out",
        first.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let second = dir.join("second");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "14",
        "--quiet",
        "--no-trace",
        "--warm-start",
        first.to_str().unwrap(),
        "--out",
        second.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let key = |r: &Value| serde_json::json!([r["x"], r["y"], r["status"]]);
    let before: Vec<Value> = journal_results(&first).iter().map(key).collect();
    let warm: Vec<Value> = journal_results(&second)
        .iter()
        .filter(|r| r["origin"] == "warm_start")
        .map(key)
        .collect();
    assert_eq!(warm, before);
    assert_eq!(journal_results(&second).len(), 14);

    // Columns in another order, with an extra one.
    let csv = dir.join("shuffled.csv");
    std::fs::write(
        &csv,
        "note,y,x2,x1
a,21.6,2.0,1.0
b,30.1,3.0,-1.0
",
    )
    .unwrap();
    let third = dir.join("third");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "8",
        "--quiet",
        "--no-trace",
        "--warm-start",
        csv.to_str().unwrap(),
        "--out",
        third.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let warm: Vec<Value> = journal_results(&third)
        .into_iter()
        .filter(|r| r["origin"] == "warm_start")
        .collect();
    assert_eq!(warm[0]["x"], serde_json::json!([1.0, 2.0]));
    assert_eq!(warm[1]["y"], 30.1);

    let bad = dir.join("bad.csv");
    std::fs::write(
        &bad,
        "x1,y
1.0,2.0
",
    )
    .unwrap();
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "8",
        "--quiet",
        "--warm-start",
        bad.to_str().unwrap(),
        "--out",
        dir.join("fourth").to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", describe(&out));
    let e = String::from_utf8_lossy(&out.stderr);
    assert!(
        e.contains("bad.csv") && e.contains("no column for input x2"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// A journal that lost results (its last line cut, a line garbled) is repaired on resume from
/// the checkpoint, and the skipped line is named on stderr instead of passed over silently.
#[test]
fn resume_writes_back_results_the_journal_lost_and_names_skipped_lines() {
    let dir = scratch_dir("journal-repair");
    let out = krigopt(&[
        "run",
        "--builtin",
        "branin",
        "--budget",
        "10",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", describe(&out));
    let before = results(&dir);
    let path = dir.join("journal.jsonl");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    let last = lines.pop().unwrap(); // the last trial's result record
    assert!(last.contains("\"kind\":\"result\""), "{last}");
    lines.insert(3, "this line is not JSON");
    std::fs::write(&path, lines.join("\n") + "\n").unwrap();
    let out = krigopt(&["run", "--resume", dir.to_str().unwrap()]);
    assert!(out.status.success(), "{}", describe(&out));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("line(s) 4 skipped"), "{err}");
    assert!(
        err.contains("1 result(s) the journal lacked were written back"),
        "{err}"
    );
    assert_eq!(results(&dir), before, "the journal has every result again");
}

/// A worker that reports an observation only sometimes (here `a`, when x0 > 0.5): the run
/// finishes, the journal holds no `null`, trials.csv leaves the missing cells empty and has
/// the reported values exactly, and the run resumes and extends from its folder.
#[test]
fn an_observation_reported_only_sometimes_is_kept_and_resumes() {
    if !python_available() {
        eprintln!("SKIPPED: python3 is needed for the exec worker");
        return;
    }
    let dir = scratch_dir("sometimes-output");
    let worker = dir.join("w.py");
    std::fs::write(
        &worker,
        r#"import json, sys
for line in sys.stdin:
    req = json.loads(line)
    r = {}
    if req["method"] == "evaluate":
        x = req["params"]["x"]
        out = {"a": 10 * x[0]} if x[0] > 0.5 else {}
        r = {"status": "ok", "y": (x[0] - 0.3) ** 2 + x[1] ** 2, "outputs": out}
    print(json.dumps({"jsonrpc": "2.0", "id": req["id"], "result": r}), flush=True)
"#,
    )
    .unwrap();
    let config = dir.join("p.toml");
    std::fs::write(
        &config,
        format!(
            "[run]\nexec = \"python3 {}\"\n[problem]\noutputs = [\"y\", \"a\"]\n\
             [[problem.inputs]]\nname = \"x0\"\nlower = 0.0\nupper = 1.0\n\
             [[problem.inputs]]\nname = \"x1\"\nlower = 0.0\nupper = 1.0\n",
            worker.display()
        ),
    )
    .unwrap();
    let out = dir.join("run");
    let (cfg, o) = (config.to_str().unwrap(), out.to_str().unwrap());
    let first = krigopt(&[
        "run", "--config", cfg, "--budget", "12", "--out", o, "--quiet",
    ]);
    assert!(first.status.success(), "{}", describe(&first));
    let journal = std::fs::read_to_string(out.join("journal.jsonl")).unwrap();
    assert!(!journal.contains("\"a\":null"), "{journal}");
    let more = krigopt(&["run", "--resume", o, "--budget", "16", "--quiet"]);
    assert!(more.status.success(), "{}", describe(&more));
    let csv = std::fs::read_to_string(out.join("trials.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let (ix, ia) = (
        header.iter().position(|h| *h == "x0").unwrap(),
        header.iter().position(|h| *h == "a").unwrap(),
    );
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len(), 16);
    let (mut with, mut without) = (0, 0);
    for r in &rows {
        let x0: f64 = r[ix].parse().unwrap();
        if x0 > 0.5 {
            assert_eq!(r[ia].parse::<f64>().unwrap(), 10.0 * x0, "{r:?}");
            with += 1;
        } else {
            assert_eq!(r[ia], "", "{r:?}");
            without += 1;
        }
    }
    assert!(with > 0 && without > 0, "{with} with, {without} without");
}
