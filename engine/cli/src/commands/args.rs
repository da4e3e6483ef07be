//! Flags shared by several commands, and what they become: the library's override structs
//! (the first of the two stages: flags as the user typed them → the library's typed requests).

use clap::Args;
use krigopt::design::Design;
use krigopt::kriging::{Correlation, Regression};
use krigopt::optimizer::{Direction, Stall};
use krigopt::settings::evaluator::EvaluatorOverrides;
use krigopt::settings::names::{Preset, StrategyKind};
use krigopt::settings::nugget::NuggetMode;
use krigopt::settings::search::SearchOverrides;
use krigopt::settings::stop::StopOverrides;
use krigopt::strategy::surrogate::YTransform;
use std::path::PathBuf;

/// The strategy and kriging flags of `run` and `serve` ([`SearchOverrides`]).
#[derive(Args, Debug, Clone, Default)]
pub struct StrategyArgs {
    /// Strategy after the initial design [default: candidate].
    #[arg(long, value_enum)]
    pub strategy: Option<StrategyKind>,
    /// Correlation family [default: gauss, with matern52 fitted beside it and the more likely
    /// model used (`[kriging] alternative_correlations`); naming a family here fits only it
    /// unless that key is given; the regis-shoemaker preset: gauss alone].
    #[arg(long, value_enum)]
    pub correlation: Option<Correlation>,
    /// Candidate-point settings (docs/design.md) [default: default]; `paper` is an alias of
    /// regis-shoemaker.
    #[arg(long, value_enum)]
    pub preset: Option<Preset>,
    /// Kriging trend [default: constant].
    #[arg(long, value_enum)]
    pub regression: Option<Regression>,
    /// Output transform before the kriging fit [default: median-cap].
    #[arg(long, value_enum)]
    pub y_transform: Option<YTransform>,
    /// Data growth (fraction) since the last full theta search that triggers a new one; in
    /// between, kriging is refitted at the last theta. 0 searches at every step [default: 0.1].
    #[arg(long)]
    pub theta_refit_growth: Option<f64>,
    /// The surrogate's noise model (`[kriging] nugget`): dace (interpolation), a number (a
    /// fixed nugget), jitter (the default preset's small fitted nugget), fit (one noise level
    /// fitted with theta) or replicates (each trial's replicate variance over its count on the
    /// diagonal, the fitted nugget its floor) [default: the preset's: jitter, or replicates
    /// when `run` averages --repeats > 1 draws of a stochastic evaluator; regis-shoemaker:
    /// dace].
    #[arg(long)]
    pub nugget: Option<NuggetMode>,
    /// Points of the initial design [default: the evaluator's run_defaults, else 2(d+1), at
    /// least 10 for the default candidate strategy when the budget is at least 30].
    #[arg(long)]
    pub initial: Option<usize>,
    /// Total evaluations, initial design included [default: run_defaults, else 150].
    #[arg(long)]
    pub budget: Option<usize>,
    /// Initial design [default: slhd].
    #[arg(long, value_enum)]
    pub design: Option<Design>,
    /// Seed of the run [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
    /// Maximise the objective instead of minimising it (`[problem] direction = "maximize"`).
    #[arg(long)]
    pub maximize: bool,
}

impl StrategyArgs {
    pub fn overrides(&self) -> SearchOverrides {
        SearchOverrides {
            strategy: self.strategy,
            preset: self.preset,
            correlation: self.correlation,
            regression: self.regression,
            y_transform: self.y_transform,
            theta_refit_growth: self.theta_refit_growth,
            alternative_correlations: None,
            optimizer: None,
            nugget: self.nugget,
            initial: self.initial,
            budget: self.budget,
            design: self.design,
            seed: self.seed,
            direction: self.maximize.then_some(Direction::Maximize),
        }
    }
}

/// The evaluator flags of `run` and `eval` ([`EvaluatorOverrides`]).
#[derive(Args, Debug, Clone, Default)]
pub struct EvaluatorArgs {
    /// A plugin by name (searched in KRIGOPT_PLUGIN_PATH, next to krigopt, ../lib/krigopt) or
    /// path [default evaluator: the microgrid plugin].
    #[arg(long, value_name = "NAME|PATH", group = "evaluator")]
    pub plugin: Option<String>,
    /// An external program speaking the exec protocol (docs/protocol.md), run as `sh -c CMD`.
    #[arg(long, value_name = "CMD", group = "evaluator")]
    pub exec: Option<String>,
    /// An external program run once per evaluation (one JSON line in, a result out).
    #[arg(long, value_name = "CMD", group = "evaluator")]
    pub exec_oneshot: Option<String>,
    /// A built-in test function: branin, hartmann6, ackley, rastrigin, rosenbrock, sphere,
    /// branin_currin (two objectives).
    #[arg(long, value_name = "NAME", group = "evaluator")]
    pub builtin: Option<String>,
    /// Configuration file (TOML, or JSON if it ends in .json).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Evaluator option override, `key=value` (value parsed as JSON, else a string).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Seconds allowed for one evaluation (exec, one-shot and --isolate plugin evaluators).
    #[arg(long, value_name = "SECS")]
    pub eval_timeout: Option<f64>,
    /// Run the plugin in worker processes of its own (`krigopt worker`): a plugin that crashes,
    /// hangs past --eval-timeout or exits fails one trial (retried once on a fresh worker)
    /// instead of ending the run. Costs a pipe round trip per evaluation.
    #[arg(long)]
    pub isolate: bool,
}

impl EvaluatorArgs {
    pub fn overrides(&self) -> EvaluatorOverrides {
        EvaluatorOverrides {
            plugin: self.plugin.clone(),
            exec: self.exec.clone(),
            exec_oneshot: self.exec_oneshot.clone(),
            builtin: self.builtin.clone(),
            config: self.config.clone(),
            sets: self.sets.clone(),
            eval_timeout: self.eval_timeout,
            isolate: self.isolate,
        }
    }
}

/// The stopping rules of `run` and `serve` ([`StopOverrides`]); they never change which points
/// are proposed, so a resumed run may be given new ones.
#[derive(Args, Debug, Clone, Default)]
pub struct StopArgs {
    /// Stop once the best objective reaches this value (in the objective's direction).
    #[arg(long, value_name = "Y", allow_hyphen_values = true)]
    pub target: Option<f64>,
    /// Stop once this many seconds of wall time are spent (all sessions of the run).
    #[arg(long, value_name = "SECS")]
    pub max_wall_time: Option<f64>,
    /// Stop when the best improved by less than REL_TOL (relative) over the last N adaptive
    /// evaluations, e.g. `--stall 20,1e-3`.
    #[arg(long, value_name = "N,REL_TOL", value_parser = parse_stall)]
    pub stall: Option<Stall>,
    /// Stop once this many trials have failed in all.
    #[arg(long, value_name = "N")]
    pub max_failures: Option<usize>,
}

fn parse_stall(s: &str) -> Result<Stall, String> {
    krigopt::settings::stop::parse_stall(s)
}

impl StopArgs {
    pub fn overrides(&self) -> StopOverrides {
        StopOverrides {
            target: self.target,
            max_wall_time: self.max_wall_time,
            stall: self.stall,
            max_failures: self.max_failures,
        }
    }
}
