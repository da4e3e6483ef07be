//! Per-evaluation overhead of the `--exec` path (JSON-RPC over a pipe to a long-lived worker)
//! against a direct in-process call of the same trivial objective, measured in one run.
//!
//! Run: `cargo bench -p krigopt-evaluators --bench exec_overhead`
//!
//! The worker is this very binary re-executed with `KRIGOPT_EXEC_BENCH_WORKER=1`: a compiled
//! worker built on the same `protocol` module, so the figures are the protocol's cost (encode,
//! write, wake the worker, decode, answer, wake the caller, decode) and not Python's. The
//! Python example worker and the one-shot shell example are timed too, for scale.

use krigopt_evaluators::oneshot::{OneshotConfig, OneshotFactory};
use krigopt_evaluators::process::{ExecConfig, ExecFactory};
use krigopt_evaluators::protocol::{
    self, method, EvaluateParams, EvaluateResult, ExecInitializeResult, InputDecl, ProblemDecl,
    Request, Response, RpcError,
};
use krigopt_evaluators::{EvalContext, EvalError, Evaluator, Input, Problem, RunDefaults};
use serde_json::{json, Value};
use std::hint::black_box;
use std::io::Write;
use std::path::Path;
use std::time::{Duration, Instant};

const DIM: usize = 5;

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

/// The compiled worker: answers `initialize`, `evaluate` (sphere) and `shutdown`; ends at EOF.
fn worker_main() {
    let stdin = std::io::stdin();
    let out = std::io::BufWriter::new(std::io::stdout().lock());
    let _ = protocol::run_server(stdin.lock(), out, |req| match req.method.as_str() {
        method::INITIALIZE => {
            let inputs = (0..DIM)
                .map(|i| InputDecl {
                    name: format!("x{i}"),
                    lower: -5.0,
                    upper: 5.0,
                    ..Default::default()
                })
                .collect();
            let r = ExecInitializeResult {
                problem: Some(ProblemDecl {
                    inputs: Some(inputs),
                    ..Default::default()
                }),
                ..Default::default()
            };
            serde_json::to_value(r).map_err(|e| RpcError::internal(e.to_string()))
        }
        method::EVALUATE => {
            let p: EvaluateParams = req.params()?;
            let r = EvaluateResult::Ok {
                y: sphere(&p.x),
                outputs: Default::default(),
            };
            serde_json::to_value(r).map_err(|e| RpcError::internal(e.to_string()))
        }
        method::SHUTDOWN => Ok(Value::Null),
        other => Err(RpcError::method_not_found(other)),
    });
}

struct Direct {
    problem: Problem,
}

impl Evaluator for Direct {
    fn problem(&self) -> &Problem {
        &self.problem
    }
    fn evaluate(&mut self, x: &[f64], _seed: u64) -> Result<Vec<f64>, EvalError> {
        Ok(vec![sphere(x)])
    }
}

fn point(i: u64) -> [f64; DIM] {
    let t = i as f64 * 1e-6;
    black_box([t, -0.5 + t, 1.25, 3.0 - t, 0.1])
}

/// Microseconds per call of `f`, best of `rounds` rounds of `n` calls (after one warm-up call).
fn measure(n: u64, rounds: usize, mut f: impl FnMut(u64) -> f64) -> f64 {
    black_box(f(0));
    let mut best = f64::INFINITY;
    for _ in 0..rounds {
        let t = Instant::now();
        let mut acc = 0.0;
        for i in 0..n {
            acc += f(i);
        }
        black_box(acc);
        best = best.min(t.elapsed().as_secs_f64() * 1e6 / n as f64);
    }
    best
}

fn row(name: &str, n: u64, us: f64, base: f64) {
    println!(
        "| {name:<52} | {n:>8} | {us:>12.3} | {:>10.0}x |",
        us / base
    );
}

fn main() {
    if std::env::var_os("KRIGOPT_EXEC_BENCH_WORKER").is_some() {
        worker_main();
        return;
    }
    let exe = match std::env::current_exe() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("cannot locate the bench binary: {e}");
            return;
        }
    };
    let worker_cmd = format!("KRIGOPT_EXEC_BENCH_WORKER=1 exec '{}'", exe.display());
    let problem = Problem {
        inputs: (0..DIM)
            .map(|i| Input {
                name: format!("x{i}"),
                lower: -5.0,
                upper: 5.0,
                ..Default::default()
            })
            .collect(),
        outputs: vec!["y".into()],
        stochastic: false,
        run_defaults: RunDefaults::default(),
        config: json!({}),
        traces: Vec::new(),
        objectives: Vec::new(),
        constraints: Vec::new(),
    };

    println!("exec overhead, {DIM}-D sphere objective (best of rounds)\n");
    println!(
        "| {:<52} | {:>8} | {:>12} | {:>11} |",
        "path", "evals", "µs / eval", "vs direct"
    );
    println!("|{:-<54}|{:->10}|{:->14}|{:->13}|", "", "", "", "");

    let mut direct: Box<dyn Evaluator> = Box::new(Direct {
        problem: problem.clone(),
    });
    let base = measure(2_000_000, 5, |i| {
        direct.evaluate(&point(i), i).map_or(0.0, |v| v[0])
    });
    row(
        "direct call through Box<dyn Evaluator>",
        2_000_000,
        base,
        base,
    );

    // The JSON work alone, in process: encode request, decode it, encode reply, decode it.
    let json_only = measure(200_000, 3, |i| {
        let p = EvaluateParams {
            trial: i,
            replicate: 0,
            x: point(i).to_vec(),
            seed: i,
        };
        let line =
            Request::with_params(i, method::EVALUATE, &p).map_or(String::new(), |r| r.to_line());
        let Ok(req) = protocol::parse_request(&line) else {
            return 0.0;
        };
        let Ok(p) = req.params::<EvaluateParams>() else {
            return 0.0;
        };
        let resp = Response::ok_with(
            req.id,
            &EvaluateResult::Ok {
                y: sphere(&p.x),
                outputs: Default::default(),
            },
        );
        protocol::parse_response(&resp.to_line())
            .ok()
            .and_then(|r| r.into_result::<EvaluateResult>().ok())
            .map_or(0.0, |r| match r {
                EvaluateResult::Ok { y, .. } => y,
                EvaluateResult::Failed { .. } => 0.0,
            })
    });
    row(
        "JSON encode/decode both ways, no pipe",
        200_000,
        json_only,
        base,
    );

    // The exec paths are measured in interleaved rounds, so that a burst of load from other
    // processes hits all of them alike; the table gives the best and the median round.
    let ctx = EvalContext::default();
    let examples = Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples");
    let one = ExecFactory::start(ExecConfig::new(worker_cmd.clone()))
        .map_err(|e| eprintln!("cannot start the compiled worker: {e}"))
        .ok();
    let mut cfg = ExecConfig::new(worker_cmd);
    cfg.workers = 2;
    let two = ExecFactory::start(cfg)
        .map_err(|e| eprintln!("cannot start the compiled workers: {e}"))
        .ok();
    let mut cfg = ExecConfig::new(format!(
        "exec python3 '{}'",
        examples.join("python_exec/evaluator.py").display()
    ));
    cfg.options = json!({"function": "sphere", "dim": DIM});
    cfg.init_timeout = Duration::from_secs(20);
    let py = ExecFactory::start(cfg)
        .map_err(|e| eprintln!("(Python worker skipped: {e})"))
        .ok();
    let (n_one, n_two, n_py) = (5_000u64, 10_000u64, 2_000u64);
    let mut rounds: [Vec<f64>; 3] = Default::default();
    for _ in 0..9 {
        if let Some(f) = &one {
            rounds[0].push(measure(n_one, 1, |i| {
                f.evaluate(&point(i), i, &ctx).map_or(0.0, |v| v[0])
            }));
        }
        if let Some(f) = &two {
            let t = Instant::now();
            std::thread::scope(|s| {
                for k in 0..2u64 {
                    s.spawn(move || {
                        for i in 0..n_two / 2 {
                            black_box(f.evaluate(&point(i + k * n_two), i, &ctx).ok());
                        }
                    });
                }
            });
            rounds[1].push(t.elapsed().as_secs_f64() * 1e6 / n_two as f64);
        }
        if let Some(f) = &py {
            rounds[2].push(measure(n_py, 1, |i| {
                f.evaluate(&point(i), i, &ctx).map_or(0.0, |v| v[0])
            }));
        }
    }
    let names = [
        "--exec, compiled worker, 1 worker, sequential",
        "--exec, compiled worker, 2 workers, 2 threads (wall)",
        "--exec, Python example worker, sequential",
    ];
    let mut medians = Vec::new();
    for ((name, n), r) in names
        .iter()
        .zip([n_one, n_two, n_py])
        .zip(rounds.iter_mut())
    {
        if r.is_empty() {
            continue;
        }
        r.sort_by(f64::total_cmp);
        row(name, n, r[0], base);
        medians.push((name, r[r.len() / 2]));
    }

    let inputs = problem.inputs.clone();
    if let Ok(f) = OneshotFactory::new(OneshotConfig::new("echo 1", inputs.clone())) {
        let us = measure(200, 1, |i| {
            f.evaluate(&point(i), i, &ctx).map_or(0.0, |v| v[0])
        });
        row("--exec-oneshot `echo 1` (sh spawn per eval)", 200, us, base);
    }
    let script = examples.join("shell_oneshot/eval.sh");
    if let Ok(f) = OneshotFactory::new(OneshotConfig::new(
        format!("sh '{}'", script.display()),
        inputs,
    )) {
        let us = measure(100, 1, |i| {
            f.evaluate(&point(i), i, &ctx).map_or(0.0, |v| v[0])
        });
        row(
            "--exec-oneshot shell example (sh + sed + awk)",
            100,
            us,
            base,
        );
    }
    println!("\nmedian of 9 interleaved rounds (machine load shows here):");
    for (name, m) in medians {
        println!("  {name:<52} {m:>9.3} µs / eval");
    }
    let _ = std::io::stdout().lock().flush();
}
