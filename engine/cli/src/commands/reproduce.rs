//! `krigopt reproduce table2|table3|table4|figures|all|calibrate`: the paper's experiments on
//! the microgrid model (see [`krigopt_paper`]) and the fidelity calibration
//! ([`krigopt_paper::calibrate`]). Thin: parse, open the microgrid plugin (found as `run
//! --plugin microgrid` finds it), call the library, print the summary document on stdout.

use super::Failure;
use clap::Args;
use krigopt::settings::evaluator::apply_sets;
use krigopt_paper::calibrate::CalibrationSettings;
use krigopt_paper::{self as reproduce, Microgrid, ReproduceError, Settings, Target};
use std::path::PathBuf;

#[derive(Args, Debug, Clone)]
pub struct ReproduceArgs {
    /// table2 | table3 | table4 | figures | all | calibrate
    #[arg(value_parser = parse_target)]
    pub target: Target,
    /// Independent runs per optimizer and controller (the paper: 30).
    #[arg(long, default_value_t = 30)]
    pub runs: usize,
    /// Output folder (tables, figures, and runs/ with one JSON file per finished run).
    #[arg(long, default_value = "reproduction")]
    pub out: PathBuf,
    /// Threads, each running whole optimizations [default: available cores].
    #[arg(long)]
    pub workers: Option<usize>,
    /// Microgrid config override, `key=value` (value parsed as JSON, else a string), e.g.
    /// `--set fo_integral=integer_times_ora`. `controller` is set by the reproduction.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Evaluations per run (the paper: 150). Smaller values are for quick checks only.
    #[arg(long, default_value_t = 150)]
    pub budget: usize,
    /// Initial SLHD points of the kriging runs (the paper: 50).
    #[arg(long, default_value_t = 50)]
    pub initial: usize,
    /// Realizations averaged per evaluation (the paper: 10).
    #[arg(long, default_value_t = 10)]
    pub repeats: usize,
    /// Realizations of every re-evaluation: Table 3's fresh J and Table 4 (at least 10).
    #[arg(long, default_value_t = 50)]
    pub realizations: usize,
    /// Controllers: both | pid | fopid.
    #[arg(long, default_value = "both")]
    pub controllers: String,
    /// A Markdown file whose `<!-- include: FILE -->` … `<!-- end include -->` blocks are
    /// refreshed from the output folder's files after the run (e.g. REPRODUCTION.md).
    #[arg(long, value_name = "FILE")]
    pub update_doc: Option<PathBuf>,
    /// calibrate: trials of the calibration search (the literal model's warm start included).
    #[arg(long, default_value_t = CalibrationSettings::default().budget)]
    pub calib_budget: usize,
    /// calibrate: initial space-filling design of the search.
    #[arg(long, default_value_t = CalibrationSettings::default().initial)]
    pub calib_initial: usize,
    /// calibrate: realizations averaged for each J of the objective.
    #[arg(long, default_value_t = CalibrationSettings::default().realizations)]
    pub calib_realizations: usize,
    /// calibrate: seed of the search.
    #[arg(long, default_value_t = CalibrationSettings::default().seed)]
    pub calib_seed: u64,
}

fn parse_target(s: &str) -> Result<Target, String> {
    s.parse()
}

pub fn run(args: &ReproduceArgs) -> Result<(), Failure> {
    let usage = |m: String| Failure::Usage(m);
    if args.runs == 0 {
        return Err(usage("--runs must be at least 1".into()));
    }
    if args.repeats == 0 {
        return Err(usage("--repeats must be at least 1".into()));
    }
    if args.realizations < 10 {
        return Err(usage(format!(
            "--realizations {}: at least 10 (docs/microgrid.md Table 4)",
            args.realizations
        )));
    }
    let controllers: Vec<&'static str> = match args.controllers.as_str() {
        "both" => vec!["pid", "fopid"],
        "pid" => vec!["pid"],
        "fopid" => vec!["fopid"],
        other => {
            return Err(usage(format!(
                "--controllers '{other}': expected both, pid or fopid"
            )))
        }
    };
    let mut sets = serde_json::Map::new();
    apply_sets(&mut sets, &args.sets)?;
    if sets.contains_key("controller") {
        return Err(usage(
            "--set controller: the reproduction runs both controllers; use --controllers".into(),
        ));
    }
    let workers = args.workers.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    // Every simulation goes through the plugin, found by name like `run --plugin microgrid`.
    let microgrid = Microgrid::open().map_err(|e| usage(e.to_string()))?;
    let settings = Settings {
        runs: args.runs,
        out: args.out.clone(),
        workers: workers.max(1),
        sets,
        budget: args.budget,
        initial: args.initial,
        repeats: args.repeats,
        realizations: args.realizations,
        controllers,
        microgrid,
    };
    let map = |e: ReproduceError| match e {
        ReproduceError::Usage(m) => Failure::Usage(m),
        ReproduceError::Run(m) if args.target == Target::Calibrate => Failure::Run(format!(
            "{m} (the search and the finished held-out runs are kept in {}; rerun the same \
             command to resume)",
            args.out.display()
        )),
        ReproduceError::Run(m) => Failure::Run(format!(
            "{m} (finished runs are kept in {}; rerun the same command to resume)",
            args.out.join("runs").display()
        )),
    };
    let summary = match args.target {
        Target::Calibrate => {
            if args.calib_realizations == 0 {
                return Err(usage("--calib-realizations must be at least 1".into()));
            }
            // Ctrl-C stops the search cleanly (its run folder resumes); a kill resumes too.
            krigopt::interrupt::install();
            let calib = CalibrationSettings {
                budget: args.calib_budget,
                initial: args.calib_initial,
                realizations: args.calib_realizations,
                seed: args.calib_seed,
            };
            reproduce::calibrate::calibrate(&settings, &calib).map_err(map)?
        }
        _ => reproduce::reproduce(args.target, &settings).map_err(map)?,
    };
    if let Some(doc) = &args.update_doc {
        let n = match args.target {
            Target::Calibrate => reproduce::update_document_subfolder(doc, &args.out),
            _ => reproduce::update_document(doc, &args.out),
        }
        .map_err(map)?;
        eprintln!(
            "reproduce: refreshed {n} included blocks in {}",
            doc.display()
        );
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&summary).unwrap_or_else(|_| summary.to_string())
    );
    Ok(())
}
