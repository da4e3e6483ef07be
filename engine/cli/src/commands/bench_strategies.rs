//! `krigopt bench strategies`: optimization quality on the built-in test functions.
//!
//! For each problem and strategy, `seeds` independent runs of `budget` evaluations; the table
//! gives the median (and quartiles) of the best value found, beside pySOT 0.3's best medians on
//! the same problems at 150 evaluations (the reference the issue gives), and the engine's own
//! time per adaptive step.

use super::Failure;
use krigopt::kriging::{Correlation, Regression};
use krigopt::optimizer::{Optimizer, OptimizerConfig, Outcome, StrategyConfig};
use krigopt::space::{Dimension, Space};
use krigopt::strategy::candidate::CandidateSettings;
use krigopt::strategy::ei::EiSettings;
use krigopt::strategy::ga::GaSettings;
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

/// hartmann6's global minimum is −3.32237 and its best local one −3.20316 (Hartmann 1973's
/// six-dimensional function; the values of Dixon & Szegő's test set). A run that ends below
/// this lies in the global basin. The median hides how many runs end in the local basin
/// (its upper quartile sits on −3.203 once a quarter of them do), so the table counts them.
const HARTMANN6_GLOBAL_BASIN: f64 = -3.3;

/// How many of `bests` (hartmann6's best values of the runs) lie in its global basin.
fn global_basin_runs(bests: &[f64]) -> usize {
    bests
        .iter()
        .filter(|&&b| b < HARTMANN6_GLOBAL_BASIN)
        .count()
}

/// What one run measured.
#[derive(Clone, Copy, Debug)]
pub struct RunStats {
    /// Best value found.
    pub best: f64,
    /// Engine seconds spent in `ask` after the first design.
    pub ask_seconds: f64,
    /// Adaptive points asked.
    pub steps: usize,
    /// Adaptive steps whose diagnostics say theta was searched.
    pub searches: usize,
}

/// One run of `budget` evaluations, one point per step. The strategy is told the objective
/// plus `shift`; `best` is the true objective's (the told best minus `shift`), so runs with
/// different shifts compare directly: for a strategy that does not depend on where the
/// objective's zero lies, they differ only by the seed noise that rounding starts.
pub fn one_run(
    problem: &str,
    strategy: &StrategyConfig,
    budget: usize,
    seed: u64,
    shift: f64,
) -> Result<RunStats, String> {
    let factory = builtin(problem, None).map_err(|e| e.to_string())?;
    let mut eval = factory.create().map_err(|e| e.to_string())?;
    let p = factory.problem();
    let space = Space::new(
        p.inputs
            .iter()
            .map(|i| Dimension::continuous(&i.name, i.lower, i.upper))
            .collect(),
    )
    .map_err(|e| e.to_string())?;
    let d = space.dim();
    let config = OptimizerConfig::new(strategy.clone(), 2 * (d + 1), Some(budget), seed);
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
            opt.tell(a.trial, Outcome::Value(y + shift))
                .map_err(|e| e.to_string())?;
        }
    }
    let best = opt
        .best()
        .and_then(|t| match t.status {
            krigopt::optimizer::Status::Ok { y } => Some(y - shift),
            _ => None,
        })
        .unwrap_or(f64::NAN);
    let searches = opt
        .trials()
        .iter()
        .filter(|t| t.diagnostics.contains("\"theta_searched\":true"))
        .count();
    Ok(RunStats {
        best,
        ask_seconds: ask_time,
        steps,
        searches,
    })
}

/// The default candidate settings with `key=value` overrides (dotted paths into the settings'
/// JSON form, values in JSON, e.g. `surrogate.theta_refit_growth=0` or `sigmas=[0.2,0.1]`).
pub fn tweaked_default(tweaks: &[String]) -> Result<CandidateSettings, Failure> {
    let mut v = serde_json::to_value(CandidateSettings::default())
        .map_err(|e| Failure::Run(e.to_string()))?;
    for t in tweaks {
        let (path, value) = t
            .split_once('=')
            .ok_or_else(|| Failure::Usage(format!("--tweak {t}: expected KEY=VALUE")))?;
        let value: serde_json::Value = serde_json::from_str(value)
            .unwrap_or_else(|_| serde_json::Value::String(value.to_string()));
        let mut slot = &mut v;
        for key in path.split('.') {
            slot = slot
                .get_mut(key)
                .ok_or_else(|| Failure::Usage(format!("--tweak {t}: no setting '{key}'")))?;
        }
        *slot = value;
    }
    serde_json::from_value(v).map_err(|e| Failure::Usage(format!("--tweak: {e}")))
}

fn quantile(sorted: &[f64], q: f64) -> f64 {
    let pos = q * (sorted.len() - 1) as f64;
    let (lo, hi) = (pos.floor() as usize, pos.ceil() as usize);
    sorted[lo] + (sorted[hi] - sorted[lo]) * (pos - lo as f64)
}

/// What `bench strategies` runs.
pub struct StrategiesArgs<'a> {
    pub seeds: usize,
    pub first_seed: u64,
    pub budget: usize,
    /// Only strategies whose name contains this text.
    pub filter: Option<&'a str>,
    /// Only these problems (comma-separated).
    pub problems: Option<&'a str>,
    /// Overrides of the default candidate settings: adds a row "candidate, tweaked".
    pub tweaks: &'a [String],
    /// Also print every run's best value (and searches/steps) on stderr.
    pub per_seed: bool,
    /// A constant added to every objective value the strategies are told (the table shows the
    /// objective's own values): what an offset in the objective does to each strategy.
    pub shift: f64,
}

pub fn run(args: &StrategiesArgs<'_>) -> Result<(), Failure> {
    let (seeds, budget, filter, problems) = (args.seeds, args.budget, args.filter, args.problems);
    if !args.shift.is_finite() {
        return Err(Failure::Usage(format!(
            "--shift {}: expected a finite number",
            args.shift
        )));
    }
    // A named family is fitted alone (no likelihood choice between families).
    let with_corr = |c: Correlation| {
        let mut s = CandidateSettings::default();
        s.surrogate.correlation = c;
        s.surrogate.alternative_correlations.clear();
        StrategyConfig::Candidate(s)
    };
    let nugget = |c: Correlation, r: Regression| {
        let mut s = CandidateSettings::default();
        s.surrogate.correlation = c;
        s.surrogate.alternative_correlations.clear();
        s.surrogate.regression = r;
        s.surrogate.nugget = krigopt::kriging::Nugget::Fitted {
            initial: 1e-6,
            lower: 1e-10,
            upper: 1.0,
            scan: true,
        };
        StrategyConfig::Candidate(s)
    };
    let strategies: Vec<(String, StrategyConfig)> = vec![
        (
            "candidate (default: gauss or matern52 by likelihood)".into(),
            StrategyConfig::Candidate(CandidateSettings::default()),
        ),
        (
            "candidate, gauss only".into(),
            with_corr(Correlation::Gauss),
        ),
        (
            "candidate, matern52 only".into(),
            with_corr(Correlation::Matern52),
        ),
        (
            "candidate, previous default (gauss only, max(7, d) failures at every scale)".into(),
            {
                let mut s = CandidateSettings {
                    wide_step_failures: None,
                    ..Default::default()
                };
                s.surrogate.alternative_correlations.clear();
                StrategyConfig::Candidate(s)
            },
        ),
        ("candidate, spline".into(), with_corr(Correlation::Spline)),
        ("candidate, exp".into(), with_corr(Correlation::Exp)),
        (
            "candidate, fitted nugget".into(),
            nugget(Correlation::Gauss, Regression::Constant),
        ),
        ("candidate, jitter 1e-6".into(), {
            let mut s = CandidateSettings::default();
            s.surrogate.nugget = krigopt::kriging::Nugget::Fixed { value: 1e-6 };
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
        (
            "candidate, older schedule (3 sizes, max(5,d), 5 halvings, no polish)".into(),
            StrategyConfig::Candidate(CandidateSettings {
                sigmas: vec![0.2, 0.1, 0.05],
                min_failures_to_shrink: 5,
                wide_step_failures: None,
                shrinks_to_restart: 5,
                polish_steps: 0,
                ..Default::default()
            }),
        ),
        (
            "candidate, 500·d candidates".into(),
            StrategyConfig::Candidate(CandidateSettings {
                perturbed_per_dim: 500,
                ..Default::default()
            }),
        ),
        ("candidate, no median capping".into(), {
            let mut s = CandidateSettings::default();
            s.surrogate.y_transform = krigopt::strategy::surrogate::YTransform::None;
            StrategyConfig::Candidate(s)
        }),
        ("candidate, search theta every step".into(), {
            let mut s = CandidateSettings::default();
            s.surrogate.theta_refit_growth = 0.0;
            StrategyConfig::Candidate(s)
        }),
        ("ei".into(), StrategyConfig::Ei(EiSettings::default())),
        ("ga".into(), StrategyConfig::Ga(GaSettings::default())),
        ("random".into(), StrategyConfig::Random),
    ];
    let mut strategies = strategies;
    if !args.tweaks.is_empty() {
        let s = tweaked_default(args.tweaks)?;
        strategies.insert(
            0,
            (
                format!("candidate, tweaked: {}", args.tweaks.join(" ")),
                StrategyConfig::Candidate(s),
            ),
        );
    }
    let last_seed = args.first_seed + seeds as u64 - 1;
    println!(
        "best value after {budget} evaluations, median [q25, q75] over seeds {}–{last_seed}",
        args.first_seed
    );
    println!("(SLHD of 2(d+1) points; pySOT column: pySOT 0.3 best median at 150 evaluations)");
    if args.shift != 0.0 {
        println!(
            "(the strategies were told every objective value plus {}; the table gives the \
             objective's own)",
            args.shift
        );
    }
    println!();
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
            for seed in args.first_seed..=last_seed {
                let r =
                    one_run(problem, strategy, budget, seed, args.shift).map_err(Failure::Run)?;
                if args.per_seed {
                    eprintln!(
                        "{name} | {problem} | seed {seed} | best {} | theta searched at {} of {} steps",
                        r.best, r.searches, r.steps
                    );
                }
                bests.push(r.best);
                time += r.ask_seconds;
                steps += r.steps;
            }
            bests.sort_by(f64::total_cmp);
            print!(
                " {:.4} [{:.3}, {:.3}]",
                quantile(&bests, 0.5),
                quantile(&bests, 0.25),
                quantile(&bests, 0.75)
            );
            if problem == "hartmann6" {
                print!(" {}/{} global", global_basin_runs(&bests), bests.len());
            }
            print!(" |");
            use std::io::Write;
            let _ = std::io::stdout().flush();
        }
        println!(" {:.2} |", time * 1e3 / steps.max(1) as f64);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_shift_is_told_to_the_strategy_and_taken_off_the_reported_best() {
        // Random search never looks at the values, so its points are the same whatever the
        // shift; the best it reports must be the objective's own (branin's optimum 0.397887
        // bounds it from below), not the told value.
        let plain = one_run("branin", &StrategyConfig::Random, 40, 7, 0.0).unwrap();
        let shifted = one_run("branin", &StrategyConfig::Random, 40, 7, 1e4).unwrap();
        assert!(
            plain.best >= 0.397887 && plain.best < 50.0,
            "{}",
            plain.best
        );
        assert!(
            (shifted.best - plain.best).abs() < 1e-9,
            "{} against {}",
            shifted.best,
            plain.best
        );
    }

    #[test]
    fn hartmann6_runs_are_counted_in_its_global_basin_below_its_local_minimum() {
        // The built-in's values at the published global minimiser and at the minimiser of the
        // best local basin (−3.20316).
        let f = builtin("hartmann6", None).unwrap();
        let mut e = f.create().unwrap();
        let global = [0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573];
        let at_global = e.evaluate(&global, 0).unwrap()[0];
        assert!((at_global + 3.32237).abs() < 1e-4, "{at_global}");
        let local = [0.40465, 0.88244, 0.84610, 0.57399, 0.13893, 0.03850];
        let at_local = e.evaluate(&local, 0).unwrap()[0];
        assert!((at_local + 3.20316).abs() < 1e-3, "{at_local}");
        assert_eq!(
            global_basin_runs(&[at_global, at_local, -3.30001, -3.29999]),
            2
        );
    }

    #[test]
    fn a_shift_that_is_not_a_finite_number_is_refused() {
        for shift in [f64::NAN, f64::INFINITY] {
            let args = StrategiesArgs {
                seeds: 1,
                first_seed: 1,
                budget: 10,
                filter: None,
                problems: None,
                tweaks: &[],
                per_seed: false,
                shift,
            };
            match run(&args) {
                Err(Failure::Usage(m)) => assert!(m.contains("--shift"), "{m}"),
                other => panic!("{shift}: expected a usage error, got {other:?}"),
            }
        }
    }
}
