//! `krigopt bench surrogate`: the surrogate-accuracy panel ([`krigopt::surrogate_panel`]).
//!
//! `--write-data DIR` writes every set as `train_<name>.csv` and `test_<name>.csv` (input
//! columns, then `y`; the test file's `y` is the true value, so `krigopt fit --predict` reports
//! the RMSE), for the side-by-side comparison with other tools (`bench/egobox/panel.sh`,
//! docs/benchmarks.md). The table lists the sets.

use super::Failure;
use krigopt::surrogate_panel::{PanelData, N_TEST, PANEL};
use krigopt::table::write_csv;
use std::path::Path;

pub fn run(write_data: Option<&Path>) -> Result<(), Failure> {
    println!(
        "surrogate panel: {} sets, {N_TEST} uniform test points each\n",
        PANEL.len()
    );
    println!("| set | function | d | n | n/d | train seed | test seed |");
    println!("|---|---|---|---|---|---|---|");
    for set in PANEL {
        let d = set.function.dim();
        println!(
            "| {} | {:?} | {d} | {} | {} | {} | {} |",
            set.name,
            set.function,
            set.n,
            set.n / d,
            set.seed,
            set.seed + 1000
        );
        if let Some(dir) = write_data {
            write_set(dir, &set.generate())?;
        }
    }
    if let Some(dir) = write_data {
        println!("\nwritten to {}", dir.display());
    }
    Ok(())
}

fn write_set(dir: &Path, data: &PanelData) -> Result<(), Failure> {
    std::fs::create_dir_all(dir)
        .map_err(|e| Failure::Run(format!("{}: cannot create: {e}", dir.display())))?;
    let f = data.set.function;
    let d = f.dim();
    let mut names: Vec<&str> = f.inputs().iter().map(|(name, _, _)| *name).collect();
    names.push("y");
    let train = write_csv(&names, data.y.len(), |i, j| {
        if j < d {
            data.x[i * d + j]
        } else {
            data.y[i]
        }
    });
    let test = write_csv(&names, data.y_test.len(), |i, j| {
        if j < d {
            data.x_test[i * d + j]
        } else {
            data.y_test[i]
        }
    });
    for (file, text) in [
        (format!("train_{}.csv", data.set.name), train),
        (format!("test_{}.csv", data.set.name), test),
    ] {
        let path = dir.join(file);
        std::fs::write(&path, text)
            .map_err(|e| Failure::Run(format!("{}: cannot write: {e}", path.display())))?;
    }
    Ok(())
}
