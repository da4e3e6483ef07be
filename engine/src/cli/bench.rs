//! `krigopt bench NAME`: benchmarks whose output is a table.
//!
//! Timings on shared machines are noisy, so every figure is the median of several repetitions
//! and is also given as a ratio to a baseline measured in the same run.

use super::Failure;
use crate::kriging::{fit, KrigingSpec, PredictWorkspace, ThetaChoice, ThetaSearch, TrainingSet};
use crate::table::write_csv;
use crate::testdata::sinquad5_dataset;
use clap::{Args, ValueEnum};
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
}

pub fn run(args: &BenchArgs) -> Result<(), Failure> {
    match args.name {
        BenchName::Kriging => kriging(args),
        BenchName::Step => step(args),
        BenchName::Strategies => super::bench_strategies::run(
            args.seeds,
            args.budget,
            args.only.as_deref(),
            args.problems.as_deref(),
        ),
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
        "| n | fit ms | ψ evals | µs per ψ | fit / Cholesky | predict+MSE ms | predict ms | µs per point (with MSE) | RMSE |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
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
        let mut ws = PredictWorkspace::default();
        let mut y = vec![0.0; N_TEST];
        let mut mse = vec![0.0; N_TEST];
        let pm_ms = median_ms(args.repeats, || {
            model.predict_batch(&data.x_test, &mut y, Some(&mut mse), &mut ws);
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
            "| {n} | {fit_ms:.2} | {evals} | {:.1} | {:.0}× | {pm_ms:.2} | {p_ms:.2} | {:.2} | {rmse:.4} |",
            fit_ms * 1e3 / evals as f64,
            fit_ms / chol_ms,
            pm_ms * 1e3 / N_TEST as f64,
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
    data: &crate::testdata::Dataset,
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

/// One adaptive step of the default candidate strategy at n = 150 told points in 5-D:
/// the theta refit (boxmin, ~55 likelihood evaluations), scoring 500·d candidates, and the
/// whole `ask(1)`, single-threaded.
fn step(args: &BenchArgs) -> Result<(), Failure> {
    use crate::optimizer::{Optimizer, OptimizerConfig, Outcome, StrategyConfig};
    use crate::space::Space;
    use crate::strategy::candidate::CandidateSettings;
    use crate::strategy::surrogate::SurrogateSettings;
    let n = 150;
    let data = sinquad5_dataset(n, 1, 5);
    let space = Space::from_bounds(&crate::testdata::SINQUAD5_BOUNDS)
        .map_err(|e| Failure::Run(e.to_string()))?;
    let config = OptimizerConfig {
        initial: 0,
        budget: None,
        design: crate::design::Design::Slhd,
        design_best_of: 1,
        strategy: StrategyConfig::Candidate(CandidateSettings::default()),
        seed: 1,
    };
    let mut opt = Optimizer::new(space.clone(), config).map_err(|e| Failure::Run(e.to_string()))?;
    // Skip the design: tell n points directly (warm start), so the step sees n observations.
    for i in 0..n {
        let x = &data.x[i * 5..(i + 1) * 5];
        opt.tell_new(x, Outcome::Value(data.y[i]))
            .map_err(|e| Failure::Run(e.to_string()))?;
    }
    while opt.design_remaining() > 0 {
        for a in opt.ask(opt.design_remaining()) {
            let y = crate::testdata::sinquad5(&a.x);
            opt.tell(a.trial, Outcome::Value(y))
                .map_err(|e| Failure::Run(e.to_string()))?;
        }
    }
    let told = opt.evaluations();
    let u: Vec<Vec<f64>> = opt.trials().iter().map(|t| t.u.clone()).collect();
    let y: Vec<f64> = opt
        .trials()
        .iter()
        .map(|t| match t.status {
            crate::optimizer::Status::Ok { y } => y,
            _ => f64::NAN,
        })
        .collect();
    let surrogate = SurrogateSettings::default();
    let fit_ms = median_ms(args.repeats, || {
        let _ = surrogate.fit(&u, &y, 1);
    });
    let step_ms = median_ms(args.repeats, || {
        let mut o = opt.clone();
        let _ = o.ask(1);
    });
    let chol_ms = cholesky_baseline_ms(told, args.repeats);
    println!("one adaptive step of the default candidate strategy, d = 5, {told} observations,");
    println!(
        "single-threaded; median of {} runs; baseline: one faer Cholesky at n = {told}.\n",
        args.repeats
    );
    println!("| part | ms | × Cholesky |");
    println!("|---|---|---|");
    println!(
        "| theta refit (boxmin) + GLS | {fit_ms:.2} | {:.0}× |",
        fit_ms / chol_ms
    );
    println!(
        "| candidate scoring (2500 candidates) | {:.2} | {:.0}× |",
        step_ms - fit_ms,
        (step_ms - fit_ms) / chol_ms
    );
    println!(
        "| whole ask(1) | {step_ms:.2} | {:.0}× |",
        step_ms / chol_ms
    );
    println!("| Cholesky baseline | {chol_ms:.3} | 1× |");
    Ok(())
}
