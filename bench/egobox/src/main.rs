//! Fits egobox-gp 0.37 to a training CSV with the defaults the krigopt speed target names
//! (constant mean, squared-exponential correlation, `n_start(0)`, or the number of extra starts
//! given as a third argument: egobox's default is 10), predicts the rows of a second CSV with
//! variances, and prints to stderr the fit time (its own timer, from before reading the files
//! to the end of the fit), the whole time and the RMSE against the predict file's last column.
//! Files as `krigopt bench kriging --write-data DIR` or `krigopt bench surrogate --write-data
//! DIR` write them.

use egobox_gp::correlation_models::SquaredExponentialCorr;
use egobox_gp::mean_models::ConstantMean;
use egobox_gp::GaussianProcess;
use linfa::prelude::*;
use ndarray::{Array1, Array2};
use std::time::Instant;

/// Inputs (all columns but the last) and the last column of a CSV with a header row.
fn read(path: &str) -> Result<(Array2<f64>, Array1<f64>), String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{path}: {e}"))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let row: Result<Vec<f64>, _> = line.split(',').map(str::parse).collect();
        rows.push(row.map_err(|e| format!("{path}:{}: {e}", i + 1))?);
    }
    let d = rows.first().ok_or(format!("{path}: no data rows"))?.len() - 1;
    if let Some(i) = rows.iter().position(|r| r.len() != d + 1) {
        return Err(format!("{path}:{}: expected {} cells", i + 2, d + 1));
    }
    let x = Array2::from_shape_fn((rows.len(), d), |(i, j)| rows[i][j]);
    let y = Array1::from_iter(rows.iter().map(|r| r[d]));
    Ok((x, y))
}

fn run(train: &str, predict: &str, n_start: usize) -> Result<(), String> {
    let started = Instant::now();
    let (xt, yt) = read(train)?;
    let (xp, yp) = read(predict)?;
    let gp = GaussianProcess::<f64, ConstantMean, SquaredExponentialCorr>::params(
        ConstantMean::default(),
        SquaredExponentialCorr::default(),
    )
    .n_start(n_start)
    .fit(&Dataset::new(xt, yt))
    .map_err(|e| format!("fit: {e}"))?;
    let fitted = started.elapsed();
    let y = gp.predict(&xp).map_err(|e| format!("predict: {e}"))?;
    let var = gp
        .predict_var(&xp)
        .map_err(|e| format!("predict_var: {e}"))?;
    let rmse = ((&y - &yp).mapv(|e| e * e).sum() / yp.len() as f64).sqrt();
    eprintln!(
        "fit {:.2} ms total {:.2} ms rmse {rmse} var0 {}",
        fitted.as_secs_f64() * 1e3,
        started.elapsed().as_secs_f64() * 1e3,
        var[0]
    );
    Ok(())
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (train, predict, n_start) = match args.as_slice() {
        [_, train, predict] => (train, predict, Ok(0)),
        [_, train, predict, n] => (train, predict, n.parse::<usize>()),
        _ => {
            eprintln!("usage: egobox-compare TRAIN.csv PREDICT.csv [N_START (default 0)]");
            std::process::exit(2);
        }
    };
    let Ok(n_start) = n_start else {
        eprintln!("egobox-compare: N_START must be a whole number");
        std::process::exit(2);
    };
    if let Err(e) = run(train, predict, n_start) {
        eprintln!("egobox-compare: {e}");
        std::process::exit(1);
    }
}
