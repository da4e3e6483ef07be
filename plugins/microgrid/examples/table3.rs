//! J at the paper's Table 3 points (best spline-kriging PID and FOPID), mean over seeds 0..9,
//! under both integral conventions and both initial states.
//!
//! `cargo run --release -p krigopt-microgrid --example table3`

use krigopt_microgrid::config::{ControllerKind, FoIntegral, Initial};
use krigopt_microgrid::{mean_outputs, simulate_many, Config};

fn main() {
    let seeds: Vec<u64> = (0..10).collect();
    let points: [(&str, ControllerKind, Vec<f64>, f64); 2] = [
        (
            "PID",
            ControllerKind::Pid,
            vec![3.712, 1.391, 0.333],
            0.01392,
        ),
        (
            "FOPID",
            ControllerKind::Fopid,
            vec![0.950, 4.350, 1.250, 0.660, 0.700],
            0.00382,
        ),
    ];
    println!(
        "{:<6} {:<18} {:<12} {:>12} {:>12} {:>12} {:>10} {:>9} {:>10}",
        "ctrl", "fo_integral", "initial", "J mean", "ise", "isu", "max|df|", "unstable", "paper J"
    );
    for (name, kind, x, paper) in &points {
        for fo in [FoIntegral::Ora, FoIntegral::IntegerTimesOra] {
            for init in [Initial::Equilibrium, Initial::Zero] {
                let cfg = Config {
                    controller: *kind,
                    fo_integral: fo,
                    initial: init,
                    ..Config::default()
                };
                let outs = simulate_many(&cfg, x, &seeds).expect("valid point");
                let m = mean_outputs(&outs);
                let js: Vec<f64> = outs.iter().map(|o| o.j).collect();
                let sd = (js.iter().map(|j| (j - m[0]).powi(2)).sum::<f64>()
                    / (js.len() - 1) as f64)
                    .sqrt();
                println!("{:<6} {:<18} {:<12} {:>12.6} {:>12.4e} {:>12.4} {:>10.4} {:>9.1} {:>10} (sd {:.2e})", name, format!("{fo:?}"), format!("{init:?}"), m[0], m[1], m[2], m[3], m[4], paper, sd);
            }
        }
    }
}
