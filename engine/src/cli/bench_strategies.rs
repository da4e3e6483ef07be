//! `krigopt bench strategies`: optimization quality on the built-in test functions.
//!
//! For each problem and strategy, `seeds` independent runs of `budget` evaluations; the table
//! gives the median (and quartiles) of the best value found, beside pySOT 0.3's best medians on
//! the same problems at 150 evaluations (the reference the issue gives), and the engine's own
//! time per adaptive step.

use super::Failure;
use crate::kriging::{Correlation, Regression};
use crate::optimizer::{Optimizer, OptimizerConfig, Outcome, StrategyConfig};
use crate::space::{Dimension, Space};
use crate::strategy::candidate::CandidateSettings;
use crate::strategy::ei::EiSettings;
use crate::strategy::ga::GaSettings;
use krigopt_evaluators::builtin::builtin;
use krigopt_evaluators::EvaluatorFactory;
use std::time::Instant;

/// pySOT 0.3 (SRBF/DYCORS, SLHD), best medians at 150 evaluations (issue 3).
pub const PYSOT: [(&str, f64); 5] = [
    ("branin", 0.3981),
    ("hartmann6", -3.322),
    ("ackley", 0.0235),
    ("rastrigin", 5.60),
    ("rosenbrock", 10.3),
];

/// One run: best value found and engine seconds spent in `ask` after the design.
pub fn one_run(
    problem: &str,
    strategy: &StrategyConfig,
    budget: usize,
    seed: u64,
) -> Result<(f64, f64, usize), String> {
    let factory = builtin(problem, None).map_err(|e| e.to_string())?;
    let mut eval = factory.create().map_err(|e| e.to_string())?;
    let p = factory.problem();
    let space = Space::new(
        p.inputs
            .iter()
            .map(|i| Dimension {
                name: i.name.clone(),
                lower: i.lower,
                upper: i.upper,
            })
            .collect(),
    )
    .map_err(|e| e.to_string())?;
    let d = space.dim();
    let config = OptimizerConfig {
        initial: 2 * (d + 1),
        budget: Some(budget),
        design: crate::design::Design::Slhd,
        design_best_of: 1,
        strategy: strategy.clone(),
        seed,
    };
    let mut opt = Optimizer::new(space, config).map_err(|e| e.to_string())?;
    let mut ask_time = 0.0;
    let mut steps = 0;
    loop {
        let adaptive = opt.design_remaining() == 0;
        let t = Instant::now();
        let asked = opt.ask(1);
        if adaptive {
            ask_time += t.elapsed().as_secs_f64();
            steps += asked.len();
        }
        if asked.is_empty() {
            break;
        }
        for a in asked {
            let y = eval.evaluate(&a.x, a.seed).map_err(|e| e.to_string())?[0];
            opt.tell(a.trial, Outcome::Value(y))
                .map_err(|e| e.to_string())?;
        }
    }
    let best = opt
        .best()
        .and_then(|t| match t.status {
            crate::optimizer::Status::Ok { y } => Some(y),
            _ => None,
        })
        .unwrap_or(f64::NAN);
    Ok((best, ask_time, steps))
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

pub fn run(
    seeds: usize,
    budget: usize,
    filter: Option<&str>,
    problems: Option<&str>,
) -> Result<(), Failure> {
    let with_corr = |c: Correlation| {
        let mut s = CandidateSettings::default();
        s.surrogate.correlation = c;
        StrategyConfig::Candidate(s)
    };
    let nugget = |c: Correlation, r: Regression| {
        let mut s = CandidateSettings::default();
        s.surrogate.correlation = c;
        s.surrogate.regression = r;
        s.surrogate.nugget = crate::kriging::Nugget::Fitted {
            initial: 1e-6,
            lower: 1e-10,
            upper: 1.0,
            scan: true,
        };
        StrategyConfig::Candidate(s)
    };
    let strategies: Vec<(String, StrategyConfig)> = vec![
        (
            "candidate (default, gauss)".into(),
            with_corr(Correlation::Gauss),
        ),
        (
            "candidate, matern52".into(),
            with_corr(Correlation::Matern52),
        ),
        ("candidate, spline".into(), with_corr(Correlation::Spline)),
        ("candidate, exp".into(), with_corr(Correlation::Exp)),
        (
            "candidate, fitted nugget".into(),
            nugget(Correlation::Gauss, Regression::Constant),
        ),
        ("candidate, jitter 1e-6".into(), {
            let mut s = CandidateSettings::default();
            s.surrogate.nugget = crate::kriging::Nugget::Fixed { value: 1e-6 };
            StrategyConfig::Candidate(s)
        }),
        (
            "candidate, fitted nugget, exp".into(),
            nugget(Correlation::Exp, Regression::Constant),
        ),
        (
            "candidate, fitted nugget, quadratic".into(),
            nugget(Correlation::Gauss, Regression::Quadratic),
        ),
        ("candidate, 2 theta starts".into(), {
            let mut s = CandidateSettings::default();
            s.surrogate.extra_starts = 1;
            StrategyConfig::Candidate(s)
        }),
        (
            "candidate --preset paper".into(),
            StrategyConfig::Candidate(CandidateSettings::paper()),
        ),
        ("ei".into(), StrategyConfig::Ei(EiSettings::default())),
        ("ga".into(), StrategyConfig::Ga(GaSettings::default())),
        ("random".into(), StrategyConfig::Random),
    ];
    println!("best value after {budget} evaluations, median [q25, q75] over {seeds} seeds");
    println!("(SLHD of 2(d+1) points; pySOT column: pySOT 0.3 best median at 150 evaluations)\n");
    print!("| strategy |");
    for (p, _) in PYSOT {
        print!(" {p} |");
    }
    println!(" ms per adaptive step |");
    print!("|---|");
    for _ in PYSOT {
        print!("---|");
    }
    println!("---|");
    print!("| pySOT 0.3 |");
    for (_, v) in PYSOT {
        print!(" {v} |");
    }
    println!(" |");
    for (name, strategy) in &strategies {
        if filter.is_some_and(|f| !name.contains(f)) {
            continue;
        }
        print!("| {name} |");
        let mut time = 0.0;
        let mut steps = 0;
        for (problem, _) in PYSOT {
            if problems.is_some_and(|p| !p.split(',').any(|q| q == problem)) {
                print!(" – |");
                continue;
            }
            let mut bests = Vec::with_capacity(seeds);
            for seed in 1..=seeds as u64 {
                let (b, t, s) = one_run(problem, strategy, budget, seed).map_err(Failure::Run)?;
                bests.push(b);
                time += t;
                steps += s;
            }
            bests.sort_by(f64::total_cmp);
            print!(
                " {:.4} [{:.3}, {:.3}] |",
                quantile(&bests, 0.5),
                quantile(&bests, 0.25),
                quantile(&bests, 0.75)
            );
            use std::io::Write;
            let _ = std::io::stdout().flush();
        }
        println!(" {:.2} |", time * 1e3 / steps.max(1) as f64);
    }
    Ok(())
}
