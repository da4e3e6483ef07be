//! Per-evaluation cost of the microgrid plugin with 10 replicates per trial, through the plugin
//! host: the ABI 1.0 path (the host negotiates minor 0, so one `evaluate` call per replicate)
//! against the ABI 1.1 path (one `evaluate_batch` call per trial, the replicates in SIMD lanes),
//! side by side in one run, with the model called directly as a reference.
//!
//! Run: `cargo bench -p krigopt-evaluators --bench plugin_batch`
//! (set KRIGOPT_MICROGRID_CDYLIB to use a prebuilt microgrid cdylib; otherwise it is built with
//! `cargo build --release`). `KRIGOPT_BENCH_TRIALS` (default 4) and `KRIGOPT_BENCH_ROUNDS`
//! (default 5) size the run. The paths take turns within each round (so a busy machine slows
//! them alike) and each row is the path's best round.

#[path = "../tests/common/mod.rs"]
mod common;

use krigopt_evaluators::plugin::{self, LoadOptions};
use krigopt_evaluators::{EvalContext, Evaluator, EvaluatorFactory, Job};
use std::hint::black_box;
use std::time::Instant;

const REPEATS: u64 = 10;

fn env_usize(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// The points of the trials: FOPID gains and orders inside the paper's box.
fn point(k: usize) -> Vec<f64> {
    let f = k as f64;
    vec![
        1.0 + 0.37 * (f % 5.0),
        0.6 + 0.11 * (f % 7.0),
        0.2 + 0.05 * (f % 3.0),
        0.8 + 0.03 * (f % 9.0),
        0.5 + 0.04 * (f % 4.0),
    ]
}

/// The engine's replicate seeds are any u64s; these are fixed for the comparison.
fn seed(trial: usize, r: u64) -> u64 {
    (trial as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (r + 1)
}

/// Milliseconds per trial of one run of `trials` trials.
fn time_trials(trials: usize, trial: &mut dyn FnMut(usize) -> f64) -> f64 {
    let t = Instant::now();
    let mut acc = 0.0;
    for k in 0..trials {
        acc += trial(k);
    }
    black_box(acc);
    t.elapsed().as_secs_f64() * 1e3 / trials as f64
}

fn main() {
    let trials = env_usize("KRIGOPT_BENCH_TRIALS", 4);
    let rounds = env_usize("KRIGOPT_BENCH_ROUNDS", 5);
    let so = common::microgrid_cdylib(true);
    let config = ""; // the paper's setting: FOPID, 0-220 s at dt = 0.01 s
    let lib_1_0 = plugin::load_with(&so, LoadOptions { abi_minor: 0 }).expect("load as 1.0");
    let lib_1_1 = plugin::load(&so).expect("load as 1.1");
    assert_eq!(lib_1_0.info().abi_minor, 0);
    assert!(lib_1_1.info().batch, "the microgrid offers evaluate_batch");
    let f_1_0 = lib_1_0.factory(config).expect("factory 1.0");
    let f_1_1 = lib_1_1.factory(config).expect("factory 1.1");
    assert!(!f_1_0.native_batch() && f_1_1.native_batch());
    let mut e_1_0 = f_1_0.new_evaluator().expect("evaluator 1.0");
    let mut e_1_1 = f_1_1.new_evaluator().expect("evaluator 1.1");
    let mut e_single_1_1 = f_1_1.new_evaluator().expect("evaluator 1.1");
    let cfg = krigopt_microgrid::Config::from_json_str(config).expect("config");

    // The two paths must agree bit for bit before their times mean anything.
    for k in 0..2 {
        let x = point(k);
        let jobs: Vec<Job<'_>> = (0..REPEATS)
            .map(|r| Job {
                x: &x,
                seed: seed(k, r),
                ctx: EvalContext {
                    trial: k as u64,
                    replicate: r as u32,
                },
            })
            .collect();
        let batch = e_1_1.evaluate_batch(&jobs);
        for (j, b) in jobs.iter().zip(&batch) {
            let single = e_1_0.evaluate(j.x, j.seed).expect("single");
            let b = b.as_ref().expect("batch job");
            assert!(
                single
                    .iter()
                    .zip(b)
                    .all(|(a, c)| a.to_bits() == c.to_bits()),
                "batch and single calls differ"
            );
        }
    }

    let trial_single = |e: &mut dyn Evaluator, k: usize| -> f64 {
        let x = point(k);
        (0..REPEATS)
            .map(|r| e.evaluate(&x, seed(k, r)).map_or(f64::NAN, |y| y[0]))
            .sum()
    };
    let trial_batch = |e: &mut dyn Evaluator, k: usize| -> f64 {
        let x = point(k);
        let jobs: Vec<Job<'_>> = (0..REPEATS)
            .map(|r| Job {
                x: &x,
                seed: seed(k, r),
                ctx: EvalContext::default(),
            })
            .collect();
        e.evaluate_batch(&jobs)
            .iter()
            .map(|r| r.as_ref().map_or(f64::NAN, |y| y[0]))
            .sum()
    };

    type Path<'a> = (&'static str, Box<dyn FnMut(usize) -> f64 + 'a>);
    let mut paths: Vec<Path<'_>> = vec![
        (
            "ABI 1.0: host negotiates minor 0, 10 x evaluate",
            Box::new(|k| trial_single(&mut e_1_0, k)),
        ),
        (
            "ABI 1.1: one evaluate_batch of 10 (SIMD lanes)",
            Box::new(|k| trial_batch(&mut e_1_1, k)),
        ),
        (
            "ABI 1.1 host, 10 x evaluate (no batch)",
            Box::new(|k| trial_single(&mut e_single_1_1, k)),
        ),
        (
            "direct: 10 x krigopt_microgrid::simulate",
            Box::new(|k| {
                let x = point(k);
                (0..REPEATS)
                    .map(|r| {
                        krigopt_microgrid::simulate(&cfg, &x, seed(k, r)).map_or(f64::NAN, |o| o.j)
                    })
                    .sum()
            }),
        ),
        (
            "direct: krigopt_microgrid::simulate_many of 10",
            Box::new(|k| {
                let x = point(k);
                let seeds: Vec<u64> = (0..REPEATS).map(|r| seed(k, r)).collect();
                krigopt_microgrid::simulate_many(&cfg, &x, &seeds)
                    .map_or(f64::NAN, |o| o.iter().map(|o| o.j).sum())
            }),
        ),
    ];
    let mut best = vec![f64::INFINITY; paths.len()];
    for _ in 0..rounds {
        for (b, (_, run)) in best.iter_mut().zip(paths.iter_mut()) {
            *b = b.min(time_trials(trials, run.as_mut()));
        }
    }
    let rows: Vec<(&str, f64)> = paths.iter().map(|(n, _)| *n).zip(best).collect();

    let base = rows[0].1;
    println!(
        "\nmicrogrid plugin, FOPID 0-220 s, {REPEATS} replicates per trial, best of {rounds} x \
         {trials} trials, one thread\n"
    );
    println!(
        "| {:<50} | {:>12} | {:>11} | {:>16} |",
        "path", "ms / trial", "ms / eval", "speed-up vs 1.0"
    );
    println!("|{:-<52}|{:->14}|{:->13}|{:->18}|", "", "", "", "");
    for (name, ms) in &rows {
        println!(
            "| {name:<50} | {ms:>12.2} | {:>11.3} | {:>15.2}x |",
            ms / REPEATS as f64,
            base / ms
        );
    }
    println!();
}
