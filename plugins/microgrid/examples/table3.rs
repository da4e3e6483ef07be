//! J at the paper's Table 3 points (best spline-kriging PID and FOPID), mean over seeds 0..9,
//! under both integral conventions and both initial states.
//!
//! `cargo run --release -p krigopt-microgrid --example table3`

use krigopt_microgrid::config::{ControllerKind, Du, FoIntegral, Initial};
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

    // How much the reconstruction choices move J at the same points (seeds 0..9).
    println!();
    println!("sensitivity (equilibrium start, fo_integral = ora unless noted):");
    let variants: [(&str, Config); 5] = [
        ("default", Config::default()),
        (
            "du = rate",
            Config {
                du: Du::Rate,
                ..Config::default()
            },
        ),
        (
            "noise_hold = 0.01",
            Config {
                noise_hold: 0.01,
                ..Config::default()
            },
        ),
        (
            "noise = false",
            Config {
                noise: false,
                ..Config::default()
            },
        ),
        (
            "T_ic x 0.995",
            Config {
                t_ic: 0.004 * 0.995,
                ..Config::default()
            },
        ),
    ];
    for (name, kind, x, _) in &points {
        for (label, base) in &variants {
            let cfg = Config {
                controller: *kind,
                ..base.clone()
            };
            let outs = simulate_many(&cfg, x, &seeds).expect("valid point");
            let m = mean_outputs(&outs);
            println!(
                "{name:<6} {label:<20} J {:>10.6}  ise {:>10.4e}  isu {:>9.4}",
                m[0], m[1], m[2]
            );
        }
    }
}
