//! The calibration's objective: the mismatch between a model and the paper's Table 3, i.e. J
//! at the paper's twelve best controllers (Table 3's parameters) against the J the paper
//! reports for them (Table 2's J_min, the "best found expected minima").
//!
//! mismatch = sqrt(mean_i r_i²), r_i = clamp(ln(J_model,i / J_paper,i), −ln 1e3, +ln 1e3).
//!
//! - J_model,i is the mean over a fixed set of calibration seeds ([`calibration_seeds`]),
//!   the same for every knob vector (common random numbers: two knob vectors differ in their
//!   model, not in their noise), and disjoint from the seeds of the optimizations and of the
//!   reproduction's re-evaluations.
//! - The cap keeps a limit-cycling or blown-up point (an unstable realization counts as
//!   J = `unstable_penalty` = 1e3) from giving an infinite objective: a point a thousand times
//!   off is as wrong as one that never settles.

use crate::microgrid::{Microgrid, Model};
use serde_json::{Map, Value};

/// The cap of |ln(J_model / J_paper)|: a factor 1e3.
pub const LOG_CAP: f64 = 6.907_755_278_982_137;

/// One point of the fit: a controller of a Table 3 row and the J to match there.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Row id ([`crate::runs::ROWS`]).
    pub row: &'static str,
    pub controller: &'static str,
    pub x: Vec<f64>,
    pub j: f64,
}

/// The paper's twelve points: Table 3's parameters with Table 2's J_min (PID rows first).
pub fn paper_targets() -> Vec<Target> {
    let mut t = Vec::new();
    for controller in crate::runs::CONTROLLERS {
        for row in ["exp", "gauss", "lin", "spherical", "spline", "ga"] {
            if let (Some(x), Some(s)) = (
                crate::paper::table3(row, controller),
                crate::paper::table2(row, controller),
            ) {
                t.push(Target {
                    row,
                    controller,
                    x: x.to_vec(),
                    j: s.j_min,
                });
            }
        }
    }
    t
}

/// The seeds of every calibration evaluation: replicates of a run seed that neither the
/// optimizations (1..=runs) nor the reproduction's common seeds use.
pub fn calibration_seeds(n: usize) -> Vec<u64> {
    const BASE: u64 = 0x6361_6c69_6272_6174; // "calibrat"
    (0..n as u64)
        .map(|r| krigopt::optimizer::replicate_seed(BASE, 0, r))
        .collect()
}

/// The capped log-ratio of a model J against a target J.
pub fn log_ratio(j_model: f64, j_target: f64) -> f64 {
    if j_model.is_nan() {
        return LOG_CAP;
    }
    (j_model / j_target).ln().clamp(-LOG_CAP, LOG_CAP)
}

/// The fit of one model at the targets.
#[derive(Clone, Debug, PartialEq)]
pub struct Fit {
    /// Mean J per target.
    pub j: Vec<f64>,
    /// Share of unstable realizations per target.
    pub unstable: Vec<f64>,
    /// Capped log-ratios per target.
    pub log_ratios: Vec<f64>,
    /// RMS of the log-ratios: the mismatch.
    pub mismatch: f64,
}

impl Fit {
    /// Builds the fit from model J values (and unstable shares) at the targets.
    pub fn of(targets: &[Target], j: Vec<f64>, unstable: Vec<f64>) -> Fit {
        let log_ratios: Vec<f64> = j
            .iter()
            .zip(targets)
            .map(|(&jm, t)| log_ratio(jm, t.j))
            .collect();
        let n = log_ratios.len().max(1) as f64;
        let mismatch = (log_ratios.iter().map(|r| r * r).sum::<f64>() / n).sqrt();
        Fit {
            j,
            unstable,
            log_ratios,
            mismatch,
        }
    }
}

/// The microgrid model of a config map for one controller.
pub fn model_config(
    microgrid: &Microgrid,
    map: &Map<String, Value>,
    controller: &str,
) -> Result<Model, String> {
    microgrid.controller_model(map, controller)
}

/// Mean outputs (J, ise, isu, max_abs_df, unstable share) of one controller x under a config
/// map over `seeds`. The one place the calibration simulates.
pub fn mean_outputs(
    microgrid: &Microgrid,
    map: &Map<String, Value>,
    controller: &str,
    x: &[f64],
    seeds: &[u64],
) -> Result<[f64; 5], String> {
    model_config(microgrid, map, controller)?.mean_of(x, seeds)
}

/// The fit of the model `map` at `targets`, each J the mean over `seeds`; the targets are
/// shared out over `threads` threads (the result does not depend on how many).
pub fn fit(
    microgrid: &Microgrid,
    map: &Map<String, Value>,
    targets: &[Target],
    seeds: &[u64],
    threads: usize,
) -> Result<Fit, String> {
    // One model per controller, shared by the threads (each evaluation takes an instance of
    // its own): the plugin validates and describes a configuration once, not once per target.
    let mut models: Vec<(&str, Model)> = Vec::new();
    for t in targets {
        if !models.iter().any(|(c, _)| *c == t.controller) {
            models.push((t.controller, model_config(microgrid, map, t.controller)?));
        }
    }
    let outs = parallel_map(targets.len(), threads, |i| {
        let t = &targets[i];
        match models.iter().find(|(c, _)| *c == t.controller) {
            Some((_, model)) => model.mean_of(&t.x, seeds),
            None => Err(format!("no model of the {} controller", t.controller)),
        }
    });
    let mut j = Vec::with_capacity(targets.len());
    let mut unstable = Vec::with_capacity(targets.len());
    for o in outs {
        let o = o?;
        j.push(o[0]);
        unstable.push(o[4]);
    }
    Ok(Fit::of(targets, j, unstable))
}

/// `f(0..n)` on up to `threads` threads, results in index order; each index is taken by the
/// next free thread (the costs differ: an unstable point stops early).
pub fn parallel_map<T: Send>(n: usize, threads: usize, f: impl Fn(usize) -> T + Sync) -> Vec<T> {
    use std::sync::atomic::{AtomicUsize, Ordering};
    let threads = threads.clamp(1, n.max(1));
    if threads == 1 {
        return (0..n).map(f).collect();
    }
    let next = AtomicUsize::new(0);
    let mut slots: Vec<Option<T>> = (0..n).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..threads)
            .map(|_| {
                scope.spawn(|| {
                    let mut got = Vec::new();
                    loop {
                        let i = next.fetch_add(1, Ordering::Relaxed);
                        if i >= n {
                            return got;
                        }
                        got.push((i, f(i)));
                    }
                })
            })
            .collect();
        for h in handles {
            // A panicking closure is a bug: propagate it to the caller's thread.
            let got = h.join().unwrap_or_else(|p| std::panic::resume_unwind(p));
            for (i, v) in got {
                slots[i] = Some(v);
            }
        }
    });
    slots.into_iter().flatten().collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::knobs;
    use crate::microgrid::test_plugin;

    #[test]
    fn the_targets_are_the_papers_twelve_points() {
        let t = paper_targets();
        assert_eq!(t.len(), 12);
        // Spot checks against the paper's Tables 2 and 3.
        let spline_pid = t
            .iter()
            .find(|t| t.row == "spline" && t.controller == "pid")
            .unwrap();
        assert_eq!(spline_pid.x, vec![3.712, 1.391, 0.333]);
        assert_eq!(spline_pid.j, 0.01392);
        let ga_fopid = t
            .iter()
            .find(|t| t.row == "ga" && t.controller == "fopid")
            .unwrap();
        assert_eq!(ga_fopid.x, vec![1.703, 2.166, 1.310, 0.992, 0.654]);
        assert_eq!(ga_fopid.j, 0.00421);
    }

    #[test]
    fn log_ratios_are_capped_both_ways() {
        assert_eq!(log_ratio(1e3, 1e-3), LOG_CAP);
        assert_eq!(log_ratio(1e-9, 1.0), -LOG_CAP);
        assert_eq!(log_ratio(f64::INFINITY, 1.0), LOG_CAP);
        assert_eq!(log_ratio(f64::NAN, 1.0), LOG_CAP);
        assert!((log_ratio(2.0, 1.0) - 2f64.ln()).abs() < 1e-15);
        assert!((LOG_CAP - 1e3f64.ln()).abs() < 1e-15);
        // An unstable realization's penalty (1e3) against any paper J is capped.
        assert_eq!(log_ratio(1e3, 0.00382), LOG_CAP);
    }

    #[test]
    fn the_mismatch_is_the_rms_of_the_log_ratios() {
        let t = paper_targets();
        let j: Vec<f64> = t
            .iter()
            .enumerate()
            .map(|(i, t)| t.j * (if i % 2 == 0 { 2.0 } else { 0.5 }))
            .collect();
        let f = Fit::of(&t, j, vec![0.0; 12]);
        assert!((f.mismatch - 2f64.ln()).abs() < 1e-12, "{}", f.mismatch);
    }

    /// A synthetic "paper" table generated by a model gives mismatch 0 at that model, and a
    /// positive mismatch at another; the threads do not change the value.
    #[test]
    fn a_table_generated_by_the_model_is_fitted_exactly_by_it() {
        let mg = test_plugin();
        let seeds = calibration_seeds(4);
        let mut v = knobs::literal();
        v[8] = 0.5; // storage_rate: the FOPID points are stable there
        let map = knobs::config_map(mg.defaults(), &Map::new(), &v).unwrap();
        // Two points per controller keep the test quick.
        let mut targets: Vec<Target> = paper_targets()
            .into_iter()
            .filter(|t| t.row == "spline" || t.row == "gauss")
            .collect();
        for t in targets.iter_mut() {
            t.j = mean_outputs(&mg, &map, t.controller, &t.x, &seeds).unwrap()[0];
        }
        let one = fit(&mg, &map, &targets, &seeds, 1).unwrap();
        assert_eq!(one.mismatch, 0.0);
        let two = fit(&mg, &map, &targets, &seeds, 2).unwrap();
        assert_eq!(one, two);
        let literal = knobs::config_map(mg.defaults(), &Map::new(), &knobs::literal()).unwrap();
        let other = fit(&mg, &literal, &targets, &seeds, 2).unwrap();
        assert!(other.mismatch > 0.01, "{}", other.mismatch);
    }

    /// The literal model's mismatch computed two ways: through [`fit`], and from one
    /// `krigopt_microgrid::simulate` call per seed with the formula written out here.
    #[test]
    fn the_literal_mismatch_equals_a_direct_simulation() {
        let mg = test_plugin();
        let seeds = calibration_seeds(3);
        let map = knobs::config_map(mg.defaults(), &Map::new(), &knobs::literal()).unwrap();
        let targets: Vec<Target> = paper_targets()
            .into_iter()
            .filter(|t| t.row == "spline" || t.row == "exp")
            .collect();
        let f = fit(&mg, &map, &targets, &seeds, 2).unwrap();
        let mut sq = 0.0;
        for t in &targets {
            let cfg = krigopt_microgrid::Config {
                controller: match t.controller {
                    "pid" => krigopt_microgrid::config::ControllerKind::Pid,
                    _ => krigopt_microgrid::config::ControllerKind::Fopid,
                },
                ..krigopt_microgrid::Config::default()
            };
            let js: Vec<f64> = seeds
                .iter()
                .map(|&s| krigopt_microgrid::simulate(&cfg, &t.x, s).unwrap().j)
                .collect();
            let mean = js.iter().sum::<f64>() / js.len() as f64;
            let r = (mean / t.j).ln().clamp(-(1e3f64.ln()), 1e3f64.ln());
            sq += r * r;
        }
        let direct = (sq / targets.len() as f64).sqrt();
        assert!(
            (direct - f.mismatch).abs() <= 1e-12 * direct,
            "{direct} vs {}",
            f.mismatch
        );
    }
}
