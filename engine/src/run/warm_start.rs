//! `--warm-start FILE.csv`: points evaluated beforehand, told as trials that were never asked.

use crate::optimizer::{Optimizer, Outcome};
use crate::settings::SettingsError;
use crate::table::Table;
use std::path::Path;

/// Tells the rows of a CSV (input columns named like the problem's, in its order, then the
/// objective) as trials that were not asked. A non-finite objective is told as a failed trial
/// (a point known to break the simulator); the returned notes say so, one per row.
pub fn warm_start(opt: &mut Optimizer, path: &Path) -> Result<Vec<String>, SettingsError> {
    let usage = SettingsError;
    let t = Table::read(path, true).map_err(|e| usage(e.to_string()))?;
    let d = opt.space().dim();
    if let Some(budget) = opt.config().budget {
        if t.rows >= budget {
            return Err(usage(format!(
                "{}: {} rows, but the budget is {budget} evaluations: the warm start would spend \
                 all of it (raise --budget above the number of rows)",
                path.display(),
                t.rows
            )));
        }
    }
    if t.cols() != d + 1 {
        return Err(usage(format!(
            "{}: {} columns, expected the {d} inputs ({}) and the objective",
            path.display(),
            t.cols(),
            opt.space()
                .dims()
                .iter()
                .map(|x| x.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    for (j, dim) in opt.space().dims().iter().enumerate() {
        if t.header[j] != dim.name {
            return Err(usage(format!(
                "{}: column {} is '{}', expected input '{}'",
                path.display(),
                j + 1,
                t.header[j],
                dim.name
            )));
        }
    }
    let mut notes = Vec::new();
    for i in 0..t.rows {
        let row = t.row(i);
        let y = row[d];
        let outcome = if y.is_finite() {
            Outcome::Value(y)
        } else {
            notes.push(format!(
                "{}:{}: the objective is {y}; the point is told as a failed trial",
                path.display(),
                t.lines[i]
            ));
            Outcome::Failed("non-finite objective (warm start)".into())
        };
        opt.tell_new(&row[..d], outcome)
            .map_err(|e| usage(format!("{}:{}: {e}", path.display(), t.lines[i])))?;
    }
    Ok(notes)
}
