//! The libFuzzer-free fuzz driver: `smoke TARGET|all SECONDS [SEED]`.
//!
//! Mutates the committed seeds of each target with a fixed-seed PRNG for SECONDS and prints
//! executions and any distinct panics; inputs that panicked are written to
//! `artifacts/<target>/smoke-crash-<n>` for replay with the cargo-fuzz target. Exit status 1
//! when something panicked.

use krigopt_fuzz::{smoke, target, TARGETS};
use std::path::Path;
use std::time::Duration;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: smoke protocol_line|config_file|checkpoint|all SECONDS [SEED]\n       \
                 smoke replay TARGET FILE...";
    if args.first().map(String::as_str) == Some("replay") {
        replay(&args[1..], usage);
    }
    let (Some(which), Some(secs)) = (args.first(), args.get(1)) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let Ok(secs) = secs.parse::<f64>() else {
        eprintln!("{usage}: SECONDS must be a number");
        std::process::exit(2);
    };
    let seed = match args.get(2).map(|s| s.parse::<u64>()) {
        None => 1,
        Some(Ok(s)) => s,
        Some(Err(_)) => {
            eprintln!("{usage}: SEED must be a whole number");
            std::process::exit(2);
        }
    };
    let targets: Vec<&str> = if which == "all" {
        TARGETS.to_vec()
    } else if TARGETS.contains(&which.as_str()) {
        vec![which.as_str()]
    } else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    let mut failed = false;
    for t in targets {
        let r = smoke(t, Duration::from_secs_f64(secs.max(0.0)), seed);
        println!(
            "{t}: {} executions in {secs} s (seed {seed}), pool {}, {} distinct panic(s)",
            r.executions,
            r.pool,
            r.crashes.len()
        );
        let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("artifacts")
            .join(t);
        for (i, (msg, input)) in r.crashes.iter().enumerate() {
            failed = true;
            let _ = std::fs::create_dir_all(&dir);
            let file = dir.join(format!("smoke-crash-{i}"));
            let _ = std::fs::write(&file, input);
            println!(
                "  panic: {msg}\n  input ({} bytes) in {}",
                input.len(),
                file.display()
            );
        }
    }
    if failed {
        std::process::exit(1);
    }
}

/// Runs TARGET once on each FILE (a panic shows as usual and ends the process with 101).
fn replay(args: &[String], usage: &str) -> ! {
    let Some(f) = args.first().and_then(|t| target(t)) else {
        eprintln!("{usage}");
        std::process::exit(2);
    };
    for file in &args[1..] {
        let data = match std::fs::read(file) {
            Ok(d) => d,
            Err(e) => {
                eprintln!("{file}: {e}");
                std::process::exit(2);
            }
        };
        f(&data);
        println!("{file}: ok");
    }
    std::process::exit(0);
}
