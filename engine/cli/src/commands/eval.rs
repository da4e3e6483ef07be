//! `krigopt eval`: evaluate one point with any evaluator and print what it gave.
//!
//! The point of the command is to answer "what does my simulator say at this x?" without
//! starting a run, and to replay one trial of a run exactly. So the evaluator is chosen and
//! configured exactly as for `run` (the same flattened [`EvaluatorArgs`], config file and
//! `--set`), and the seeds are the ones a run would use:
//!
//! - replicate `r` gets `replicate_seed(--seed, --trial, r)` ([`replicate_seed`]), with
//!   `--trial` 0 by default. So `krigopt eval --seed S --trial T --repeats R --x X` evaluates
//!   with exactly the seeds trial T of `krigopt run --seed S --repeats R` used; with the
//!   default trial 0 it reproduces a run's first trial. A deterministic evaluator ignores seeds.
//! - the printed `y` is the mean of the replicates' objective (the output the configuration's
//!   `objectives` names, else the evaluator's declared objective, else the first output) and
//!   `outputs` the means of the other outputs, as a run tells them; with several objectives
//!   `objectives` maps each objective's name to its mean; if any replicate fails, the evaluation fails (as a run
//!   fails the trial), `y` is null and the exit status is 1.
//!
//! stdout gets one JSON document:
//! `{"x":[...], "seed":S, "trial":T, "status":"ok"|"failed", "message":null|"...", "y":...,
//!   "outputs":{...}, "replicates":[{"replicate":0, "seed":..., "y":..., "outputs":{...},
//!   "status":"ok", "message":null, "wall_time":...}, ...]}`.
//!
//! `--trace FILE.csv` records replicate 0 again through the evaluator's trace entry (plugin ABI
//! 1.1 `trace`, protocol `trace`), with the same point and seed, and adds
//! `"trace":{"file", "plot", "samples", "columns", "seed"}` to the document; a trace that cannot
//! be recorded is `"trace":{"error":...}` and exit status 1.

use super::args::EvaluatorArgs;
use super::Failure;
use clap::Args;
use krigopt::evaluate::evaluate_point;
use krigopt::optimizer::replicate_seed;
use krigopt::settings::evaluator::{build_factory, problem_at, space_of, Hosting};
use krigopt::settings::outputs::roles_of;
use krigopt::trace;
use krigopt_evaluators::Problem;
use std::path::{Path, PathBuf};

#[derive(Args, Debug)]
pub struct EvalArgs {
    #[command(flatten)]
    pub evaluator: EvaluatorArgs,
    /// The point, one value per input in the problem's order, comma-separated (user units).
    #[arg(long = "x", value_name = "V1,V2,...", allow_hyphen_values = true)]
    pub x: String,
    /// Run seed the replicate seeds derive from (as `run --seed`) [default: the config file's
    /// [strategy] seed, else 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Evaluations of the point (their mean is printed) [default: the config file's [run]
    /// repeats, else the evaluator's run_defaults, else 1].
    #[arg(long)]
    pub repeats: Option<usize>,
    /// The trial number whose seeds to use, to replay trial T of a run with the same --seed.
    #[arg(long, default_value_t = 0)]
    pub trial: u64,
    /// Also record the time series of replicate 0 (same point and seed) into FILE.csv, and
    /// their plot beside it (FILE.svg); for evaluators that declare traces.
    #[arg(long, value_name = "FILE.csv")]
    pub trace: Option<PathBuf>,
    /// With --trace: keep every N-th sample of the evaluator's own sampling.
    #[arg(long, value_name = "N", default_value_t = 1, requires = "trace")]
    pub trace_every: usize,
}

/// Parses `--x` against the problem: the right number of finite values, each inside its bounds.
fn parse_point(text: &str, problem: &Problem) -> Result<Vec<f64>, Failure> {
    let usage = Failure::Usage;
    let cells: Vec<&str> = text.split(',').map(str::trim).collect();
    let d = problem.dim();
    let names = || {
        problem
            .inputs
            .iter()
            .map(|i| i.name.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    if cells.len() != d {
        return Err(usage(format!(
            "--x {text}: expected {d} values (the inputs {}), found {}",
            names(),
            cells.len()
        )));
    }
    let mut x = Vec::with_capacity(d);
    for (k, (cell, input)) in cells.iter().zip(&problem.inputs).enumerate() {
        let v: f64 = cell.parse().map_err(|_| {
            usage(format!(
                "--x {text}: value {} ('{cell}', input {}) is not a number",
                k + 1,
                input.name
            ))
        })?;
        if !v.is_finite() {
            return Err(usage(format!(
                "--x {text}: value {} (input {}) is {v}, expected a finite number",
                k + 1,
                input.name
            )));
        }
        if v < input.lower || v > input.upper {
            return Err(usage(format!(
                "--x {text}: value {} (input {}) is {v}, outside its bounds [{}, {}]",
                k + 1,
                input.name,
                input.lower,
                input.upper
            )));
        }
        x.push(v);
    }
    Ok(x)
}

pub fn run(args: &EvalArgs) -> Result<(), Failure> {
    let ev = &args.evaluator.overrides();
    let file = ev.file()?;
    let choice = ev.choice(&file)?;
    let options = ev.options(&file)?;
    let timeout = ev.timeout(&file)?;
    // One point: one instance (one exec worker), and worker stderr goes to ours (no log dir).
    let hosting = Hosting {
        workers: 1,
        timeout,
        log_dir: None,
        isolate: ev.isolate(&file),
        working_dir: None,
    };
    let factory = build_factory(&choice, &options, file.problem.as_ref(), hosting)?;
    let problem = factory.problem().clone();
    let x = parse_point(&args.x, &problem)?;
    // The space and the output roles as a run resolves them: a point the run could not ask
    // (outside a narrowed box, off an integer or a level, not at a fixed value) is refused,
    // and `y` is the run's objective.
    let source = ev.config.as_deref();
    let space = space_of(&problem, file.problem.as_ref(), source)
        .map_err(|e| Failure::Usage(e.to_string()))?;
    if let Err(e) = space.check(&x) {
        let whose = match source {
            Some(p) => format!("the problem of {}", p.display()),
            None => "the evaluator's inputs".to_string(),
        };
        return Err(Failure::Usage(format!("--x {}: {e} ({whose})", args.x)));
    }
    let roles = roles_of(&problem, file.problem.as_ref(), &problem_at(source))
        .map_err(|e| Failure::Usage(e.to_string()))?;
    let seed = krigopt::seeds::check_run_seed(args.seed.or(file.strategy.seed).unwrap_or(1))
        .map_err(|m| Failure::Usage(format!("--seed / [strategy] seed: {m}")))?;
    let repeats = args
        .repeats
        .or(file.run.repeats)
        .or(problem.run_defaults.repeats)
        .unwrap_or(1);
    if repeats == 0 {
        return Err(Failure::Usage(
            "--repeats 0: expected at least 1 evaluation".into(),
        ));
    }
    if args.trace.is_some() && problem.traces.is_empty() {
        return Err(Failure::Usage(format!(
            "--trace: {} declares no traces (`krigopt plugin info` lists what an evaluator \
             records)",
            choice.display_name()
        )));
    }
    if let Some(f) = args
        .trace
        .as_ref()
        .filter(|f| f.extension().is_some_and(|e| e == "svg"))
    {
        return Err(Failure::Usage(format!(
            "--trace {}: expected the CSV file's name (the plot is written beside it as .svg)",
            f.display()
        )));
    }
    if args.trace_every == 0 {
        return Err(Failure::Usage(
            "--trace-every 0: expected at least 1 (keep every sample)".into(),
        ));
    }
    let point = evaluate_point(
        factory.as_ref(),
        &problem,
        &roles,
        &x,
        seed,
        args.trial,
        repeats,
    )
    .map_err(|e| Failure::Run(e.0))?;
    let (mut doc, mut failure) = (point.document, point.failure);
    if let Some(file) = &args.trace {
        let rseed = replicate_seed(seed, args.trial, 0);
        match trace::record(factory.as_ref(), &x, rseed, args.trace_every) {
            Ok(t) => {
                let svg = write_trace(&t, file, &choice.display_name(), args.trial, rseed)?;
                doc["trace"] = serde_json::json!({
                    "file": file.display().to_string(),
                    "plot": svg.map(|p| p.display().to_string()),
                    "samples": t.len(),
                    "columns": t.columns.iter().map(|c| c.spec.name.clone()).collect::<Vec<_>>(),
                    "seed": rseed,
                });
            }
            Err(m) => {
                doc["trace"] = serde_json::json!({ "error": m });
                failure.get_or_insert(m);
            }
        }
    }
    super::plugin::print_json(&doc)?;
    match failure {
        Some(m) => Err(Failure::Run(format!("the evaluation failed: {m}"))),
        None => Ok(()),
    }
}

/// Writes the trace's CSV to `file` and its plot beside it (the same name with `.svg`);
/// returns the plot's path when there was something to draw.
fn write_trace(
    t: &krigopt_evaluators::Trace,
    file: &Path,
    problem: &str,
    trial: u64,
    seed: u64,
) -> Result<Option<PathBuf>, Failure> {
    let io = |p: &Path, e: std::io::Error| Failure::Run(format!("--trace {}: {e}", p.display()));
    std::fs::write(file, trace::to_csv(t)).map_err(|e| io(file, e))?;
    let note = format!(
        "trial {trial}, replicate 0 (seed {seed}): {} samples",
        t.len()
    );
    let Some(svg) = krigopt_report::trace_svg(t, &format!("Trace: {problem}"), &note) else {
        return Ok(None);
    };
    let plot = file.with_extension("svg");
    std::fs::write(&plot, svg).map_err(|e| io(&plot, e))?;
    Ok(Some(plot))
}

#[cfg(test)]
mod tests {
    use super::*;
    use krigopt_evaluators::{Input, RunDefaults};
    use serde_json::Value;

    fn problem() -> Problem {
        Problem {
            inputs: vec![
                Input {
                    name: "a".into(),
                    lower: -1.0,
                    upper: 1.0,
                    ..Default::default()
                },
                Input {
                    name: "b".into(),
                    lower: 0.0,
                    upper: 2.0,
                    ..Default::default()
                },
            ],
            outputs: vec!["f".into()],
            stochastic: false,
            run_defaults: RunDefaults::default(),
            config: Value::Null,
            traces: Vec::new(),
            objectives: Vec::new(),
            constraints: Vec::new(),
        }
    }

    fn usage_message(r: Result<Vec<f64>, Failure>) -> String {
        match r {
            Err(Failure::Usage(m)) => m,
            other => panic!("expected a usage error, got {other:?}"),
        }
    }

    #[test]
    fn parses_a_point_and_names_what_is_wrong() {
        let p = problem();
        assert_eq!(parse_point("-0.5, 1.5", &p).unwrap(), vec![-0.5, 1.5]);
        let m = usage_message(parse_point("0.1", &p));
        assert!(
            m.contains("--x") && m.contains("expected 2") && m.contains("found 1"),
            "{m}"
        );
        let m = usage_message(parse_point("0,3", &p));
        assert!(m.contains("input b") && m.contains("[0, 2]"), "{m}");
        let m = usage_message(parse_point("0,zz", &p));
        assert!(m.contains("not a number"), "{m}");
        let m = usage_message(parse_point("nan,1", &p));
        assert!(m.contains("finite"), "{m}");
        let m = usage_message(parse_point("", &p));
        assert!(m.contains("found 1"), "{m}");
    }
}
