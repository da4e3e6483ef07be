//! `krigopt reproduce calibrate`: the fidelity calibration of issue 17. Which reading of the
//! paper's (unavailable) block diagram do its numbers support?
//!
//! 1. [`knobs`]: the reconstruction's uncertain choices, each bounded by the sentence of the
//!    paper or of docs/microgrid-notes.md that allows it.
//! 2. [`objective`]: the mismatch with Table 3 (J at the paper's twelve best controllers
//!    against the J it reports for them).
//! 3. [`search`]: krigopt's own run loop minimises the mismatch over the knobs, in a run folder
//!    that stops and resumes like any run.
//! 4. [`heldout`]: checks that were never in the objective (Table 4, Table 2's means and
//!    spreads, where the optima lie after re-optimisation), for the literal and the calibrated
//!    model, and the verdict.
//! 5. [`report`]: the Markdown files REPRODUCTION.md includes, written from those numbers.
//!
//! The calibrated model is written as a preset: `calibrated.toml` (an `[evaluator]` table for
//! `krigopt run --config`) and `calibrated.sets` (the same keys as `--set` flags for
//! `krigopt reproduce`). It is a set of config values and nothing else.

pub mod heldout;
pub mod knobs;
pub mod objective;
pub mod report;
pub mod search;

use crate::{write_atomic, ReproduceError, Settings};
use serde_json::{json, Map, Value};
use std::time::Instant;

/// The calibration's own settings (the Table 2 protocol of the held-out re-optimisation comes
/// from [`Settings`]: `runs`, `budget`, `initial`, `repeats`, `realizations`).
#[derive(Clone, Debug, PartialEq)]
pub struct CalibrationSettings {
    /// Trials of the search, the literal warm start included.
    pub budget: usize,
    /// Initial space-filling design of the search.
    pub initial: usize,
    /// Calibration seeds per J.
    pub realizations: usize,
    /// Seed of the search.
    pub seed: u64,
}

impl Default for CalibrationSettings {
    fn default() -> Self {
        CalibrationSettings {
            budget: 200,
            initial: 40,
            realizations: 64,
            seed: 1,
        }
    }
}

/// Keys of a preset that differ from the microgrid's defaults
/// ([`crate::Microgrid::defaults`]), so the preset lists only what the calibration changed.
pub fn preset_keys(defaults: &Map<String, Value>, map: &Map<String, Value>) -> Map<String, Value> {
    let default = defaults;
    map.iter()
        .filter(|(k, v)| default.get(k.as_str()) != Some(v))
        .map(|(k, v)| (k.clone(), v.clone()))
        .collect()
}

/// Runs the calibration: the search, the held-out checks of the literal and the calibrated
/// model, and the report files. Returns the summary printed on stdout.
pub fn calibrate(
    settings: &Settings,
    calib: &CalibrationSettings,
) -> Result<Value, ReproduceError> {
    krigopt::kriging::sequential_linear_algebra();
    let started = Instant::now();
    let load_start = crate::load_average();
    let out = &settings.out;
    if let Some(k) = settings
        .sets
        .keys()
        .find(|k| knobs::controlled_keys().contains(&k.as_str()))
    {
        return Err(ReproduceError::Usage(format!(
            "--set {k}: a calibration knob sets this key; the calibration searches it"
        )));
    }
    // The base must be a valid model before any work.
    let microgrid = &settings.microgrid;
    let defaults = microgrid.defaults();
    objective::model_config(microgrid, &settings.sets, "fopid").map_err(ReproduceError::Usage)?;
    let targets = objective::paper_targets();
    let spec = search::SearchSpec {
        budget: calib.budget,
        initial: calib.initial,
        realizations: calib.realizations,
        seed: calib.seed,
        threads: settings.workers,
        base: settings.sets.clone(),
        targets: targets.clone(),
        microgrid: microgrid.clone(),
    };
    let found = search::search(&spec, &search::search_dir(out))?;

    // The fit before and after, on the calibration seeds, and on three more disjoint seed sets
    // of the same size: how much the mismatch owes to the seeds.
    let literal_x = knobs::literal();
    let maps = [
        knobs::config_map(defaults, &settings.sets, &literal_x).map_err(ReproduceError::Run)?,
        knobs::config_map(defaults, &settings.sets, &found.best_x).map_err(ReproduceError::Run)?,
    ];
    let all_seeds = objective::calibration_seeds(4 * calib.realizations);
    let mut fits = Vec::new();
    let mut seed_spread = Vec::new();
    for map in &maps {
        let mut per_set = Vec::new();
        for k in 0..4 {
            let seeds = &all_seeds[k * calib.realizations..(k + 1) * calib.realizations];
            let f = objective::fit(microgrid, map, &targets, seeds, settings.workers)
                .map_err(ReproduceError::Run)?;
            per_set.push(f.mismatch);
            if k == 0 {
                fits.push(f);
            }
        }
        seed_spread.push(per_set);
    }

    // Held out.
    let heldout_seeds = heldout::heldout_seeds(settings);
    let paper_xs = heldout::paper_spline_controllers();
    let same = found.best_x == literal_x;
    let mut variants = Vec::new();
    for (name, map) in [("literal", &maps[0]), ("calibrated", &maps[1])] {
        if name == "calibrated" && same {
            eprintln!("calibrate: the best trial is the literal model; its held-out checks are the literal ones");
            break;
        }
        eprintln!("calibrate: held-out checks of the {name} model");
        let t4 = heldout::table4_at(microgrid, map, &paper_xs, &heldout_seeds, settings.workers)?;
        let re = heldout::reoptimize(settings, map, &out.join("heldout").join(name))?;
        let m = heldout::metrics(&t4, &re);
        variants.push(report::Variant {
            name,
            t4_paper: t4,
            reopt: re,
            metrics: m,
        });
    }
    let wall = started.elapsed().as_secs_f64();

    let preset = preset_keys(defaults, &maps[1]);
    let r = report::Report {
        settings,
        calib,
        targets: &targets,
        literal_x: &literal_x,
        found: &found,
        fits: &fits,
        seed_spread: &seed_spread,
        variants: &variants,
        preset: &preset,
        wall,
        load_start,
    };
    let files = r.write()?;
    let summary = json!({
        "out_dir": out.display().to_string(),
        "files": files,
        "mismatch_literal": fits[0].mismatch,
        "mismatch_calibrated": fits[1].mismatch,
        "best_trial": found.best_trial,
        "calibrated_knobs": knobs::KNOBS.iter().zip(&found.best_x).map(|(k, v)| (k.name.to_string(), json!(v))).collect::<Map<_, _>>(),
        "preset": preset,
        "search_trials": found.trials,
        "search_trials_computed": found.computed,
        "search_wall_time": found.wall,
        "metrics": variants.iter().map(|v| (v.name.to_string(), serde_json::to_value(&v.metrics).unwrap_or(Value::Null))).collect::<Map<_, _>>(),
        "clearly_better": r.clearly_better(),
        "wall_time": wall,
    });
    write_atomic(
        &out.join("summary.json"),
        serde_json::to_string_pretty(&summary)
            .unwrap_or_default()
            .as_bytes(),
    )?;
    eprintln!(
        "calibrate: mismatch {} (literal) → {} (calibrated); wrote {} files in {} ({wall:.1} s)",
        crate::fmt_sig(fits[0].mismatch),
        crate::fmt_sig(fits[1].mismatch),
        files.len(),
        out.display()
    );
    Ok(summary)
}
