//! Simulation speed: ns per realization (0–220 s, dt 0.01, all nonlinearities) for PID and
//! FOPID, one seed at a time vs SIMD lanes, beside a baseline measured in the same run so the
//! figures can be quoted as ratios on any machine.
//!
//! `cargo bench -p krigopt-microgrid` (plain `std::time`, no harness). Set `MG_BENCH_REPS` to
//! change the number of realizations per measurement (default 40).

use std::hint::black_box;
use std::time::Instant;

use krigopt_microgrid::config::ControllerKind;
use krigopt_microgrid::ode3::{FnRhs, Ode3Work};
use krigopt_microgrid::sim::Model;
use krigopt_microgrid::{simulate, simulate_many, simulate_many_lanes, Config};

/// Baseline: the same ode3 stepper on a scalar first-order lag x' = (u − x)/T, 22 000 steps
/// (one realization's worth of steps, one state instead of 17–25).
fn baseline(n_steps: usize) -> f64 {
    let mut w = Ode3Work::<1, 1>::default();
    let mut x = [[0.0]];
    let inv_t = black_box(1.0 / 0.26);
    let u = black_box(0.3);
    for _ in 0..n_steps {
        w.step(
            &mut x,
            1,
            0.01,
            &mut FnRhs(|_, _, xs: &[[f64; 1]; 1], dx: &mut [[f64; 1]; 1]| {
                dx[0][0] = (u - xs[0][0]) * inv_t
            }),
        );
    }
    x[0][0]
}

/// CPU time of this thread in ns (Linux: first field of /proc/thread-self/schedstat), so the
/// figures are not inflated when other processes share the cores; None elsewhere.
fn thread_cpu_ns() -> Option<f64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Median of `rounds` timings of `f` in ns per unit (`units` per call): (CPU time, wall time).
/// The CPU time falls back to the wall time where it is unavailable.
fn time_ns(rounds: usize, units: usize, mut f: impl FnMut()) -> (f64, f64) {
    let mut cpu = Vec::new();
    let mut wall = Vec::new();
    for _ in 0..rounds {
        let c0 = thread_cpu_ns();
        let t0 = Instant::now();
        f();
        let w = t0.elapsed().as_nanos() as f64;
        let c = match (c0, thread_cpu_ns()) {
            (Some(a), Some(b)) => b - a,
            _ => w,
        };
        cpu.push(c / units as f64);
        wall.push(w / units as f64);
    }
    cpu.sort_by(f64::total_cmp);
    wall.sort_by(f64::total_cmp);
    (cpu[cpu.len() / 2], wall[wall.len() / 2])
}

fn main() {
    let reps: usize = std::env::var("MG_BENCH_REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(40);
    let rounds = 5;
    let n_steps = 22_000;
    let base_calls = 100; // long enough for the coarse CPU clock (one jiffy = 4 ms here)
    let (base, base_wall) = time_ns(rounds, base_calls, || {
        for _ in 0..base_calls {
            black_box(baseline(black_box(n_steps)));
        }
    });
    println!(
        "baseline: scalar first-order lag, ode3, {n_steps} steps: {base:.0} ns CPU ({base_wall:.0} ns wall)"
    );
    println!(
        "median of {rounds} rounds, {reps} realizations each; ratio = CPU ns / baseline CPU ns"
    );
    println!();
    println!(
        "{:<6} {:<26} {:>12} {:>12} {:>11}",
        "ctrl", "mode", "CPU ns/real", "wall ns/real", "x baseline"
    );
    let cases = [
        ("PID", ControllerKind::Pid, vec![3.712, 1.391, 0.333]),
        (
            "FOPID",
            ControllerKind::Fopid,
            vec![0.950, 4.350, 1.250, 0.660, 0.700],
        ),
    ];
    // Optional filter: `cargo bench -p krigopt-microgrid -- FOPID` runs only matching rows.
    let filter: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let wanted = |name: &str, mode: &str| {
        filter.is_empty()
            || filter
                .iter()
                .any(|f| format!("{name} {mode}").contains(f.as_str()))
    };
    let row = |name: &str, mode: &str, (cpu, wall): (f64, f64)| {
        println!(
            "{name:<6} {mode:<26} {cpu:>12.0} {wall:>12.0} {:>11.1}",
            cpu / base
        );
    };
    for (name, kind, x) in &cases {
        let cfg = Config {
            controller: *kind,
            ..Config::default()
        };
        let seeds: Vec<u64> = (0..reps as u64).collect();
        let model = Model::new(&cfg, x).expect("valid");
        if wanted(name, "single (simulate)") {
            row(
                name,
                "single (simulate)",
                time_ns(rounds, reps, || {
                    for &s in &seeds {
                        black_box(simulate(&cfg, black_box(x), s).expect("valid"));
                    }
                }),
            );
        }
        if wanted(name, "lanes=2") {
            row(
                name,
                "lanes=2",
                time_ns(rounds, reps, || {
                    black_box(simulate_many_lanes::<2>(&model, &seeds));
                }),
            );
        }
        if wanted(name, "lanes=4 (simulate_many)") {
            row(
                name,
                "lanes=4 (simulate_many)",
                time_ns(rounds, reps, || {
                    black_box(simulate_many(&cfg, black_box(x), &seeds).expect("valid"));
                }),
            );
        }
        if wanted(name, "lanes=8") {
            row(
                name,
                "lanes=8",
                time_ns(rounds, reps, || {
                    black_box(simulate_many_lanes::<8>(&model, &seeds));
                }),
            );
        }
        let ten: Vec<u64> = (0..10).collect();
        let calls = (reps / 10).max(1);
        if wanted(name, "simulate_many, 10 seeds") {
            row(
                name,
                "simulate_many, 10 seeds",
                time_ns(rounds, 10 * calls, || {
                    for _ in 0..calls {
                        black_box(simulate_many(&cfg, black_box(x), &ten).expect("valid"));
                    }
                }),
            );
        }
    }
}
