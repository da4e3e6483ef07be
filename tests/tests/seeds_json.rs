//! Seeds every JSON client can keep (issue 14): the requests `krigopt run` writes to an exec
//! worker (`evaluate`, `evaluate_batch`, `trace`) and to a one-shot evaluator's stdin, and the
//! journal, carry seeds that are plain integers below 2^53, so a client that reads numbers as
//! doubles (JavaScript, Go's default decoding) reads them exactly. The requests are captured
//! as the worker received them: the worker command is `tee LOG | krigopt worker ...`.
//!
//! The run seed is the largest one allowed (2^53 − 1), so nothing but the derivation keeps the
//! derived seeds small.

use krigopt_tests::{
    describe, double_exact_seeds, krigopt_bin, krigopt_timed, path_str, plugin_cdylib, scratch_dir,
    stdout_json,
};
use std::collections::HashSet;
use std::path::Path;
use std::time::Duration;

const LIMIT: Duration = Duration::from_secs(240);
const RUN_SEED: &str = "9007199254740991";

/// The seeds of the requests of `method` in the captured stream (one JSON-RPC request a line).
fn request_seeds(log: &Path, method: &str) -> Vec<u64> {
    let text = std::fs::read_to_string(log).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let tag = format!("\"method\":\"{method}\"");
    text.lines()
        .filter(|l| l.contains(&tag))
        .flat_map(double_exact_seeds)
        .collect()
}

/// Every seed of the journal, checked as a double-reading client reads it.
fn journal_seeds(dir: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(dir.join("journal.jsonl")).expect("journal.jsonl");
    text.lines().flat_map(double_exact_seeds).collect()
}

fn worker_command(log: &Path, plugin: &Path) -> String {
    format!(
        "tee -a '{}' | exec '{}' worker --plugin '{}'",
        path_str(log),
        krigopt_bin().display(),
        path_str(plugin)
    )
}

#[test]
fn evaluate_requests_and_the_journal_carry_seeds_below_2_pow_53() {
    let dir = scratch_dir("seeds-evaluate");
    let log = dir.join("requests.jsonl");
    let out_dir = dir.join("run");
    let exec = worker_command(&log, &plugin_cdylib("krigopt-testfns"));
    let out = krigopt_timed(
        &[
            "run",
            "--exec",
            &exec,
            "--budget",
            "12",
            "--initial",
            "6",
            "--workers",
            "1",
            "--seed",
            RUN_SEED,
            "--quiet",
            "--progress",
            "never",
            "--out",
            path_str(&out_dir),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    assert_eq!(stdout_json(&out)["seed"].as_u64(), Some((1 << 53) - 1));
    let asked = request_seeds(&log, "evaluate");
    assert_eq!(asked.len(), 12, "one evaluate request a trial: {asked:?}");
    let distinct: HashSet<u64> = asked.iter().copied().collect();
    assert_eq!(distinct.len(), 12, "{asked:?}");
    let journaled: HashSet<u64> = journal_seeds(&out_dir).into_iter().collect();
    assert_eq!(
        journaled, distinct,
        "the journal records the seeds the worker got"
    );
}

/// The microgrid declares a batch and traces: with two replicates a trial is one
/// `evaluate_batch` request, and the best trial's trace is a `trace` request.
#[test]
fn batch_and_trace_requests_carry_seeds_below_2_pow_53() {
    let dir = scratch_dir("seeds-batch");
    let log = dir.join("requests.jsonl");
    let out_dir = dir.join("run");
    let exec = worker_command(&log, &plugin_cdylib("krigopt-microgrid"));
    let out = krigopt_timed(
        &[
            "run",
            "--exec",
            &exec,
            "--set",
            "controller=pid",
            "--set",
            "t_end=20",
            "--set",
            "t_cost=5",
            "--budget",
            "8",
            "--initial",
            "6",
            "--repeats",
            "2",
            "--workers",
            "1",
            "--seed",
            RUN_SEED,
            "--quiet",
            "--progress",
            "never",
            "--out",
            path_str(&out_dir),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let batch = request_seeds(&log, "evaluate_batch");
    assert_eq!(batch.len(), 16, "8 trials × 2 replicates: {batch:?}");
    let distinct: HashSet<u64> = batch.iter().copied().collect();
    assert_eq!(distinct.len(), 16, "{batch:?}");
    let trace = request_seeds(&log, "trace");
    assert_eq!(trace.len(), 1, "one trace of the best trial");
    assert!(
        distinct.contains(&trace[0]),
        "the trace replays a replicate's seed"
    );
    let journaled: HashSet<u64> = journal_seeds(&out_dir).into_iter().collect();
    assert!(
        journaled.is_subset(&distinct) && journaled.len() >= 8,
        "{journaled:?}"
    );
}

#[test]
fn a_one_shot_evaluator_reads_seeds_below_2_pow_53_on_stdin() {
    let dir = scratch_dir("seeds-oneshot");
    let log = dir.join("stdin.jsonl");
    let cfg = dir.join("oneshot.toml");
    std::fs::write(
        &cfg,
        "[[problem.inputs]]\nname = \"a\"\nlower = -2\nupper = 3\n\n\
         [[problem.inputs]]\nname = \"b\"\nlower = -2\nupper = 3\n",
    )
    .expect("write config");
    // The request is one line and a newline (docs/protocol.md), so the log keeps one a line.
    let cmd = format!(
        "tee -a '{}' | sh examples/shell_oneshot/eval.sh",
        path_str(&log)
    );
    let out = krigopt_timed(
        &[
            "run",
            "--exec-oneshot",
            &cmd,
            "--config",
            path_str(&cfg),
            "--budget",
            "8",
            "--initial",
            "6",
            "--workers",
            "1",
            "--seed",
            RUN_SEED,
            "--quiet",
            "--progress",
            "never",
            "--out",
            path_str(&dir.join("run")),
        ],
        &[],
        LIMIT,
    );
    assert_eq!(out.status.code(), Some(0), "{}", describe(&out));
    let text = std::fs::read_to_string(&log).expect("stdin log");
    let seeds: Vec<u64> = text.lines().flat_map(double_exact_seeds).collect();
    assert_eq!(seeds.len(), 8, "{text}");
    assert_eq!(seeds.iter().collect::<HashSet<_>>().len(), 8, "{text}");
}
