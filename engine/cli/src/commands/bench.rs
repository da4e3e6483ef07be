//! `krigopt bench NAME`: benchmarks whose output is a table.
//!
//! Timings on shared machines are noisy, so every figure is the median of several repetitions
//! and is also given as a ratio to a baseline measured in the same run.

use super::Failure;
use clap::{Args, ValueEnum};
use krigopt::kriging::{
    fit, fit_with, FitOptions, KrigingSpec, PredictWorkspace, ThetaChoice, ThetaSearch, TrainingSet,
};
use krigopt::table::write_csv;
use krigopt::testdata::sinquad5_dataset;
use std::path::PathBuf;
use std::time::Instant;

#[derive(Clone, Copy, Debug, ValueEnum)]
pub enum BenchName {
    /// Kriging fit and predict on sinquad5 (d = 5, n ∈ {50, 150, 400}, 2000 predictions).
    Kriging,
    /// Optimization quality of every strategy on the built-in test functions.
    Strategies,
    /// Engine overhead of one adaptive step (refit + candidate scoring) at n = 150, d = 5.
    Step,
    /// The surrogate-accuracy panel: ten sets of standard test functions (docs/benchmarks.md);
    /// `--write-data DIR` writes them as CSV.
    Surrogate,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    pub name: BenchName,
    /// Repetitions per measurement (the median is reported).
    #[arg(long, default_value_t = 7)]
    pub repeats: usize,
    /// Also write the benchmark's data sets as CSV (train_N.csv, predict_N.csv) to this folder,
    /// so other tools can be measured on the same data.
    #[arg(long, value_name = "DIR")]
    pub write_data: Option<PathBuf>,
    /// `strategies`: independent runs per problem and strategy.
    #[arg(long, default_value_t = 10)]
    pub seeds: usize,
    /// `strategies`: evaluations per run.
    #[arg(long, default_value_t = 150)]
    pub budget: usize,
    /// `strategies`: only strategies whose name contains this text.
    #[arg(long)]
    pub only: Option<String>,
    /// `strategies`: only these problems (comma-separated).
    #[arg(long)]
    pub problems: Option<String>,
    /// `strategies`: the first seed (seeds first_seed .. first_seed + seeds − 1).
    #[arg(long, default_value_t = 1)]
    pub first_seed: u64,
    /// `strategies` (and `step`): add a row of (`step`: measure) the default candidate strategy
    /// with this setting changed
    /// (KEY=VALUE, dotted path into the settings' JSON, JSON value; repeatable), e.g.
    /// `--tweak surrogate.theta_refit_growth=0 --tweak perturbed_per_dim=500`.
    #[arg(long)]
    pub tweak: Vec<String>,
    /// `strategies`: also print each run's best value on stderr.
    #[arg(long)]
    pub per_seed: bool,
    /// `strategies`: add this constant to every objective value the strategies are told (the
    /// table still gives the objective's own values), e.g. `--shift 1e4`: a strategy that does
    /// not depend on where the objective's zero lies gives the rows it gives without it, up
    /// to the seed noise that rounding starts.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub shift: f64,
}

pub fn run(args: &BenchArgs) -> Result<(), Failure> {
    match args.name {
        BenchName::Kriging => kriging(args),
        BenchName::Step => step(args),
        BenchName::Surrogate => super::bench_surrogate::run(args.write_data.as_deref()),
        BenchName::Strategies => {
            super::bench_strategies::run(&super::bench_strategies::StrategiesArgs {
                seeds: args.seeds,
                first_seed: args.first_seed,
                budget: args.budget,
                filter: args.only.as_deref(),
                problems: args.problems.as_deref(),
                tweaks: &args.tweak,
                per_seed: args.per_seed,
                shift: args.shift,
            })
        }
    }
}

fn median_ms(repeats: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..repeats.max(1))
        .map(|_| {
            let s = Instant::now();
            f();
            s.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

fn kriging(args: &BenchArgs) -> Result<(), Failure> {
    const N_TEST: usize = 2000;
    println!("kriging on sinquad5, d = 5, gauss correlation, constant trend, theta by boxmin");
    println!(
        "from 1 in [1e-3, 1e2]; {N_TEST} predictions; median of {} runs.",
        args.repeats
    );
    println!(
        "baseline: one faer Cholesky (allocating, Par::Seq) of an n×n SPD matrix, same run.\n"
    );
    println!(
        "| n | fit ms | ψ evals | µs per ψ | fit / Cholesky | fit ms, 2 threads | predict+MSE ms | predict+MSE ms, 2 threads | predict ms | µs per point (with MSE) | RMSE |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for n in [50usize, 150, 400] {
        let data = sinquad5_dataset(n, N_TEST, 3);
        if let Some(dir) = &args.write_data {
            write_data(dir, n, &data)?;
        }
        let spec = KrigingSpec::default();
        let choice = ThetaChoice::Search(ThetaSearch::dace_default(5));
        let train =
            TrainingSet::new(&data.x, &data.y, 5).map_err(|e| Failure::Run(e.to_string()))?;
        let (model, report) =
            fit(&train, &spec, &choice).map_err(|e| Failure::Run(e.to_string()))?;
        let fit_ms = median_ms(args.repeats, || {
            let t = TrainingSet::new(&data.x, &data.y, 5).expect("validated above");
            let _ = fit(&t, &spec, &choice);
        });
        // boxmin's paired evaluations on two threads (same result, see kriging::concurrent).
        let fit2_ms = median_ms(args.repeats, || {
            let t = TrainingSet::new(&data.x, &data.y, 5).expect("validated above");
            let _ = fit_with(&t, &spec, &choice, FitOptions { threads: 2 });
        });
        let mut ws = PredictWorkspace::default();
        let mut y = vec![0.0; N_TEST];
        let mut mse = vec![0.0; N_TEST];
        let pm_ms = median_ms(args.repeats, || {
            model.predict_batch(&data.x_test, &mut y, Some(&mut mse), &mut ws);
        });
        let pm2_ms = median_ms(args.repeats, || {
            model.predict_batch_parallel(&data.x_test, &mut y, Some(&mut mse), 2);
        });
        let p_ms = median_ms(args.repeats, || {
            model.predict_batch(&data.x_test, &mut y, None, &mut ws);
        });
        model.predict_batch(&data.x_test, &mut y, Some(&mut mse), &mut ws);
        let rmse = (y
            .iter()
            .zip(&data.y_test)
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / N_TEST as f64)
            .sqrt();
        let chol_ms = cholesky_baseline_ms(n, args.repeats);
        let evals = report.evaluations;
        println!(
            "| {n} | {fit_ms:.2} | {evals} | {:.1} | {:.0}× | {fit2_ms:.2} | {pm_ms:.2} | {pm2_ms:.2} | {p_ms:.2} | {:.2} | {rmse:.4} |",
            fit_ms * 1e3 / evals as f64,
            fit_ms / chol_ms,
            pm_ms * 1e3 / N_TEST as f64,
        );
    }
    gradient_search_table(args, N_TEST)
}

/// The gradient search (`krigopt fit`'s default) beside boxmin on the same data: time, ψ,
/// RMSE, and the cost of one ψ with and without its gradient.
fn gradient_search_table(args: &BenchArgs, n_test: usize) -> Result<(), Failure> {
    use krigopt::kriging::likelihood::Likelihood;
    use krigopt::kriging::GradientSearch;
    println!(
        "\nthe gradient search (bfgs, `krigopt fit`'s default: θ in [1e-6, 1e2]) beside boxmin:\n"
    );
    println!("| n | boxmin ms | bfgs ms | bfgs ms, 2 threads | bfgs evals | µs per ψ | µs per ψ + gradient | ψ boxmin | ψ bfgs | RMSE boxmin | RMSE bfgs |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let run_err = |e: krigopt::kriging::KrigingError| Failure::Run(e.to_string());
    for n in [50usize, 150, 400] {
        let data = sinquad5_dataset(n, n_test, 3);
        let train = TrainingSet::new(&data.x, &data.y, 5).map_err(run_err)?;
        let spec = KrigingSpec::default();
        let boxmin = ThetaChoice::Search(ThetaSearch::dace_default(5));
        let bfgs = ThetaChoice::Gradient(GradientSearch::default_for(5));
        let rmse = |choice: &ThetaChoice| -> Result<(f64, f64, usize), Failure> {
            let (model, report) = fit(&train, &spec, choice).map_err(run_err)?;
            let mut y = vec![0.0; n_test];
            model.predict_batch(&data.x_test, &mut y, None, &mut PredictWorkspace::default());
            let e = y
                .iter()
                .zip(&data.y_test)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>();
            Ok(((e / n_test as f64).sqrt(), report.psi, report.evaluations))
        };
        let (rb, pb, _) = rmse(&boxmin)?;
        let (rg, pg, evals) = rmse(&bfgs)?;
        let time = |choice: &ThetaChoice, threads: usize| {
            median_ms(args.repeats, || {
                let _ = fit_with(&train, &spec, choice, FitOptions { threads });
            })
        };
        let (tb, tg, tg2) = (time(&boxmin, 1), time(&bfgs, 1), time(&bfgs, 2));
        let mut lik = Likelihood::new(&train, &spec).map_err(run_err)?;
        let params = [0.2; 5];
        let mut grad = [0.0; 5];
        let _ = lik.log_psi_and_gradient(&params, &mut grad);
        let psi_us = median_ms(args.repeats, || {
            for _ in 0..10 {
                let _ = lik.psi(&params);
            }
        }) * 100.0;
        let grad_us = median_ms(args.repeats, || {
            for _ in 0..10 {
                let _ = lik.log_psi_and_gradient(&params, &mut grad);
            }
        }) * 100.0;
        println!(
            "| {n} | {tb:.2} | {tg:.2} | {tg2:.2} | {evals} | {psi_us:.1} | {grad_us:.1} | {pb:.6} | {pg:.6} | {rb:.4} | {rg:.4} |"
        );
    }
    Ok(())
}

/// Time of one allocating faer Cholesky of an n×n SPD matrix (a Gaussian kernel matrix).
fn cholesky_baseline_ms(n: usize, repeats: usize) -> f64 {
    use faer::{Mat, Side};
    let a = Mat::from_fn(n, n, |i, j| {
        let d = (i as f64 - j as f64) / n as f64;
        (-10.0 * d * d).exp() + if i == j { 1e-3 } else { 0.0 }
    });
    // Many factorizations per sample so the figure is above timer resolution.
    let inner = (2_000_000 / (n * n * n / 3 + 1)).clamp(1, 1000);
    median_ms(repeats, || {
        for _ in 0..inner {
            let l = a.llt(Side::Lower);
            std::hint::black_box(&l);
        }
    }) / inner as f64
}

fn write_data(
    dir: &std::path::Path,
    n: usize,
    data: &krigopt::testdata::Dataset,
) -> Result<(), Failure> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Failure::Run(format!("{}: cannot create: {e}", dir.display())))?;
    let names = ["x1", "x2", "x3", "x4", "x5", "y"];
    let train = write_csv(&names, data.y.len(), |i, j| {
        if j < 5 {
            data.x[i * 5 + j]
        } else {
            data.y[i]
        }
    });
    let predict = write_csv(&names, data.y_test.len(), |i, j| {
        if j < 5 {
            data.x_test[i * 5 + j]
        } else {
            data.y_test[i]
        }
    });
    for (file, text) in [
        (format!("train_{n}.csv"), train),
        (format!("predict_{n}.csv"), predict),
    ] {
        let path = dir.join(file);
        std::fs::write(&path, text)
            .map_err(|e| Failure::Run(format!("{}: cannot write: {e}", path.display())))?;
    }
    Ok(())
}

/// One adaptive step of the default candidate strategy at n = 150 told points in 5-D,
/// single-threaded: the step that searches theta (boxmin, ~60 likelihood evaluations), the
/// typical step that refits at the remembered theta (one Cholesky), their parts, and the mean
/// over whole 150-evaluation runs of the 5-D test problems (where searches happen only when the
/// data has grown by `theta_refit_growth` since the last one).
fn step(args: &BenchArgs) -> Result<(), Failure> {
    use krigopt::optimizer::{Optimizer, OptimizerConfig, Outcome, StrategyConfig};
    use krigopt::space::Space;
    use krigopt::strategy::candidate::CandidateSettings;
    let run_err = |e: String| Failure::Run(e);
    let n = 150;
    let data = sinquad5_dataset(n, 1, 5);
    let space = Space::from_bounds(&krigopt::testdata::SINQUAD5_BOUNDS)
        .map_err(|e| Failure::Run(e.to_string()))?;
    // `--tweak` changes the default settings here as in `bench strategies`.
    let settings = if args.tweak.is_empty() {
        CandidateSettings::default()
    } else {
        super::bench_strategies::tweaked_default(&args.tweak)?
    };
    let config = OptimizerConfig::new(StrategyConfig::Candidate(settings.clone()), 0, None, 1);
    let mut opt =
        Optimizer::new(space.clone(), config.clone()).map_err(|e| Failure::Run(e.to_string()))?;
    // Skip the design: tell n points directly (warm start), so the step sees n observations.
    for i in 0..n {
        let x = &data.x[i * 5..(i + 1) * 5];
        opt.tell_new(x, Outcome::Value(data.y[i]))
            .map_err(|e| Failure::Run(e.to_string()))?;
    }
    let told = opt.evaluations();
    let u: Vec<Vec<f64>> = opt.trials().iter().map(|t| t.u.clone()).collect();
    let y: Vec<f64> = opt
        .trials()
        .iter()
        .map(|t| match t.status {
            krigopt::optimizer::Status::Ok { y } => y,
            _ => f64::NAN,
        })
        .collect();
    let surrogate = &settings.surrogate;
    // Parts: the theta search + GLS, and the refit at a remembered theta.
    let search_ms = median_ms(args.repeats, || {
        let _ = surrogate.fit(&u, &y, 1);
    });
    let mut memory = None;
    surrogate
        .fit_with_memory(&u, &y, 1, &mut memory)
        .map_err(|e| run_err(e.to_string()))?;
    let fixed_ms = median_ms(args.repeats, || {
        let mut m = memory.clone();
        let _ = surrogate.fit_with_memory(&u, &y, 1, &mut m);
    });
    // Whole ask(1): the first step after the warm start searches theta; the next one (n + 1
    // observations, below the growth threshold) reuses it. The clone is not timed.
    let ask_ms = |o: &Optimizer| {
        let mut t: Vec<f64> = (0..args.repeats.max(1))
            .map(|_| {
                let mut c = o.clone();
                let s = Instant::now();
                std::hint::black_box(c.ask(1));
                s.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        t.sort_by(f64::total_cmp);
        t[t.len() / 2]
    };
    let searched_of = |o: &Optimizer| {
        o.trials()
            .last()
            .is_some_and(|t| t.diagnostics.contains("\"theta_searched\":true"))
    };
    let search_step_ms = ask_ms(&opt);
    let mut probe = opt.clone();
    let a = probe.ask(1);
    let first_searched = searched_of(&probe);
    for t in a {
        let v = krigopt::testdata::sinquad5(&t.x);
        probe
            .tell(t.trial, Outcome::Value(v))
            .map_err(|e| Failure::Run(e.to_string()))?;
    }
    let fixed_step_ms = ask_ms(&probe);
    probe.ask(1);
    let second_searched = searched_of(&probe);
    if !first_searched || second_searched {
        return Err(Failure::Run(format!(
            "bench step: expected a searching step then a fixed-theta step, found searched = \
             {first_searched}, {second_searched}"
        )));
    }
    // The same step in the late phase (`CandidateSettings::late`): in a run with a budget
    // of n + 10 the trial n + 1 is past 0.85 of it, so the step maximises LogEI.
    let late_step_ms = if settings.late.is_some() {
        let mut late = Optimizer::new(
            space.clone(),
            OptimizerConfig {
                budget: Some(n + 10),
                ..config.clone()
            },
        )
        .map_err(|e| Failure::Run(e.to_string()))?;
        for i in 0..n {
            late.tell_new(&data.x[i * 5..(i + 1) * 5], Outcome::Value(data.y[i]))
                .map_err(|e| Failure::Run(e.to_string()))?;
        }
        for t in late.ask(1) {
            let v = krigopt::testdata::sinquad5(&t.x);
            late.tell(t.trial, Outcome::Value(v))
                .map_err(|e| Failure::Run(e.to_string()))?;
        }
        let mut check = late.clone();
        check.ask(1);
        let is_late = check.trials().last().is_some_and(|t| {
            t.diagnostics.contains("\"late_log_ei\"")
                && !t.diagnostics.contains("\"theta_searched\":true")
        });
        if !is_late {
            return Err(Failure::Run(
                "bench step: expected a late-phase step at the remembered theta".into(),
            ));
        }
        Some(ask_ms(&late))
    } else {
        None
    };
    let chol_ms = cholesky_baseline_ms(told, args.repeats);
    let n_cands = settings.perturbed_per_dim * 5 + settings.uniform_per_dim * 5;

    // Whole runs: mean engine time per adaptive step.
    let problems = ["ackley", "rastrigin", "rosenbrock"];
    let run_seeds = 1..=3u64;
    let strategy = StrategyConfig::Candidate(settings.clone());
    let (mut secs, mut steps, mut searches) = (0.0, 0, 0);
    for p in problems {
        for seed in run_seeds.clone() {
            let r =
                super::bench_strategies::one_run(p, &strategy, 150, seed, 0.0).map_err(run_err)?;
            secs += r.ask_seconds;
            steps += r.steps;
            searches += r.searches;
        }
    }
    let mean_ms = secs * 1e3 / steps.max(1) as f64;

    println!("adaptive steps of the default candidate strategy, d = 5, single-threaded;");
    println!(
        "median of {} runs; ratios to one faer Cholesky at n = {told} in the same run.",
        args.repeats
    );
    println!(
        "theta is searched ({}) when the data has grown by {}% since the last",
        surrogate.optimizer,
        surrogate.theta_refit_growth * 100.0
    );
    println!("search, and otherwise refitted at the last searched theta.\n");
    println!("| part, n = {told} | ms | × Cholesky |");
    println!("|---|---|---|");
    let row = |name: &str, ms: f64| {
        println!("| {name} | {ms:.3} | {:.1}× |", ms / chol_ms);
    };
    let families: Vec<&str> = std::iter::once(surrogate.correlation)
        .chain(surrogate.alternative_correlations.iter().copied())
        .map(|c| c.name())
        .collect();
    row(
        &format!(
            "theta search ({}) + GLS, {}",
            surrogate.optimizer,
            families.join(" and ")
        ),
        search_ms,
    );
    row(
        "refit at the remembered theta (one Cholesky) + GLS",
        fixed_ms,
    );
    row(
        &format!("candidate generation + scoring ({n_cands} candidates)"),
        fixed_step_ms - fixed_ms,
    );
    row("whole ask(1), step that searches theta", search_step_ms);
    row("whole ask(1), typical step (theta reused)", fixed_step_ms);
    if let Some(ms) = late_step_ms {
        row(
            "whole ask(1), late-phase LogEI step (theta reused, budget n + 10)",
            ms,
        );
    }
    row(
        &format!(
            "mean ask(1) over whole 150-evaluation runs ({}, seeds 1–3; {searches} of {steps} steps searched)",
            problems.join(", ")
        ),
        mean_ms,
    );
    row("Cholesky baseline", chol_ms);
    Ok(())
}
