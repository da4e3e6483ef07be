//! Time series of one evaluation (plugin ABI 1.1 `trace`, protocol `trace`): recording the
//! trace of a trial's replicate with the seed the run gave it, and writing it as CSV.
//!
//! Why a trace is recorded again rather than kept from the run: a trace is as long as the
//! simulation (the microgrid: 6000 samples of 8 series), so keeping one per evaluation would
//! make the journal the largest file of a run for the one trace anyone looks at. Evaluations are
//! reproducible from their seed (docs/protocol.md, "Seeds"), so recording the best trial's
//! replicate 0 again gives the very evaluation the run journaled, and the trace's outputs are
//! checked against it.

use crate::optimizer::{Optimizer, Status};
use krigopt_evaluators::{EvalError, EvaluatorFactory, Trace};

/// The files `krigopt run` writes for the best trial's trace.
pub const BEST_TRACE_CSV: &str = "best_trace.csv";
pub const BEST_TRACE_SVG: &str = "best_trace.svg";

/// Records the trace of evaluating `x` (user units) with `seed` on a fresh instance of
/// `factory`'s evaluator, keeping every `every`-th sample of its own sampling. Errors are
/// messages for the user: the evaluator declares no traces, the instance cannot be created,
/// the evaluation failed, or the columns do not match what the evaluator declared.
pub fn record(
    factory: &dyn EvaluatorFactory,
    x: &[f64],
    seed: u64,
    every: usize,
) -> Result<Trace, String> {
    let problem = factory.problem();
    if problem.traces.is_empty() {
        return Err("the evaluator declares no traces (its problem's `traces` is empty)".into());
    }
    if every == 0 {
        return Err("every: expected at least 1 (keep every sample), found 0".into());
    }
    let mut instance = factory
        .create()
        .map_err(|e| format!("cannot create an evaluator to record the trace: {e}"))?;
    let trace = instance.trace(x, seed, every).map_err(|e| match e {
        EvalError::Failed(m) => format!("the traced evaluation failed: {m}"),
        other => format!("the traced evaluation failed: {other}"),
    })?;
    let declared: Vec<&str> = problem.traces.iter().map(|t| t.name.as_str()).collect();
    check(&trace, &declared)?;
    Ok(trace)
}

/// The trace of a run's best trial: its first replicate, evaluated again with the seed the run
/// gave it.
pub struct BestTrace {
    pub trace: Trace,
    pub trial: u64,
    pub seed: u64,
    /// Set when the traced evaluation's objective differs from the one the run journaled for
    /// that replicate (an evaluator that is not reproducible from its seed).
    pub warning: Option<String>,
}

/// Records the trace of `optimizer`'s best trial, or `None` when there is no best trial or the
/// evaluator declares no traces. `repeats` is the run's replicates per trial: with one, the
/// trial's y is that replicate's objective, which the trace's outputs must reproduce.
pub fn best_trial(
    factory: &dyn EvaluatorFactory,
    optimizer: &Optimizer,
    repeats: usize,
) -> Option<Result<BestTrace, String>> {
    if factory.problem().traces.is_empty() {
        return None;
    }
    let best = optimizer.best()?;
    let y = match best.status {
        Status::Ok { y } => y,
        _ => return None,
    };
    Some(record(factory, &best.x, best.seed, 1).map(|trace| {
        let traced = trace.outputs.as_ref().and_then(|o| o.first().copied());
        let warning = match traced {
            Some(t) if repeats == 1 && t.to_bits() != y.to_bits() => Some(format!(
                "the traced evaluation of trial {} gave {t:?}, the run journaled {y:?} with the \
                 same point and seed: the evaluator is not reproducible from its seed",
                best.id
            )),
            _ => None,
        };
        BestTrace {
            trace,
            trial: best.id,
            seed: best.seed,
            warning,
        }
    }))
}

/// A trace must have the declared columns, in order, all of the same length.
fn check(trace: &Trace, declared: &[&str]) -> Result<(), String> {
    let got: Vec<&str> = trace.columns.iter().map(|c| c.spec.name.as_str()).collect();
    if got != declared {
        return Err(format!(
            "the trace's columns are [{}], expected the declared [{}]",
            got.join(", "),
            declared.join(", ")
        ));
    }
    let n = trace.len();
    if let Some(c) = trace.columns.iter().find(|c| c.values.len() != n) {
        return Err(format!(
            "trace column {} has {} samples, expected {n} as the first",
            c.spec.name,
            c.values.len()
        ));
    }
    Ok(())
}

/// The trace as CSV: a header of the series' names (units are in the problem's `traces`), then
/// one row per sample, each value in the shortest form that reads back to the same f64
/// ([`crate::table::write_csv`]), so a trace survives the file bit for bit (`NaN` is what
/// pandas and spreadsheets read as missing).
pub fn to_csv(trace: &Trace) -> String {
    let names: Vec<&str> = trace.columns.iter().map(|c| c.spec.name.as_str()).collect();
    crate::table::write_csv(&names, trace.len(), |i, j| trace.columns[j].values[i])
}

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_evaluators::{TraceColumn, TraceSpec};

    fn trace(cols: &[(&str, &[f64])]) -> Trace {
        Trace {
            columns: cols
                .iter()
                .map(|(n, v)| TraceColumn {
                    spec: TraceSpec {
                        name: n.to_string(),
                        unit: None,
                    },
                    values: v.to_vec(),
                })
                .collect(),
            outputs: None,
        }
    }

    #[test]
    fn csv_round_trips_every_value() {
        let t = trace(&[
            ("t", &[0.0, 0.01, 0.02]),
            ("df", &[0.1 + 0.2, -1e-300, f64::NAN]),
        ]);
        let csv = to_csv(&t);
        let mut lines = csv.lines();
        assert_eq!(lines.next(), Some("t,df"));
        let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[0][1].parse::<f64>().unwrap(), 0.1 + 0.2);
        assert_eq!(rows[1][1].parse::<f64>().unwrap(), -1e-300);
        assert!(rows[2][1].parse::<f64>().unwrap().is_nan());
        assert_eq!(rows[1][0].parse::<f64>().unwrap(), 0.01);
    }

    #[test]
    fn a_trace_must_match_its_declaration() {
        let t = trace(&[("t", &[0.0, 1.0]), ("u", &[1.0])]);
        let e = check(&t, &["t", "u"]).unwrap_err();
        assert!(e.contains("u has 1 samples, expected 2"), "{e}");
        let e = check(&t, &["t", "df"]).unwrap_err();
        assert!(e.contains("[t, u]") && e.contains("[t, df]"), "{e}");
        let ok = trace(&[("t", &[0.0, 1.0]), ("u", &[1.0, 2.0])]);
        assert!(check(&ok, &["t", "u"]).is_ok());
    }
}
