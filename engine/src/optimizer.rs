//! The ask/tell state machine: trials, the pending set, the budget, failures and the best.
//!
//! `ask(n)` hands out up to `n` trials: first the points of the initial design, then the
//! strategy's proposals (which see every told trial and every pending point). `tell` records a
//! result for an asked trial, in any order; `tell_new` records a point that was never asked
//! (warm start). The optimizer does no I/O and is a plain serialisable value, so a checkpoint
//! of it resumes the exact random stream.
//!
//! Determinism: with the same seed, configuration and results told in the same order, the
//! same trials are proposed bit for bit. The strategy sees told trials sorted by trial number,
//! so the model does not depend on the order results arrived in; only the step-size schedule
//! of the candidate strategy (which counts successes as results arrive) and which results have
//! arrived when a point is asked can make asynchronous runs differ.

use crate::design::{initial_design, Design};
use crate::pareto::{MultiObjective, ParetoArchive};
pub use crate::seeds::{replicate_seed, trial_seed};
use crate::space::{Kind, Space, SpaceError};
use crate::strategy::candidate::{Candidate, CandidateSettings};
use crate::strategy::ei::{EiSettings, ExpectedImprovement};
use crate::strategy::ga::{Ga, GaSettings};
use crate::strategy::random::RandomSearch;
use crate::strategy::{Evaluated, ProposalContext};
use krigopt_evaluators::roles::OutputRoles;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Which strategy proposes points after the initial design, with its settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum StrategyConfig {
    Candidate(CandidateSettings),
    Ei(EiSettings),
    Ga(GaSettings),
    Random,
    /// Expected improvement and candidate steps in turn ([`StrategyState::EiCandidate`]), the
    /// default with several objectives (docs/design.md, "Several objectives").
    EiCandidate {
        ei: EiSettings,
        candidate: CandidateSettings,
    },
}

impl OptimizerConfig {
    /// A configuration with the given strategy, design size, budget and seed, and the rest at
    /// its default: the SLHD design (first draw), minimised, the first output the objective,
    /// no constraints, no reference point. Callers change the rest with struct update syntax
    /// (`OptimizerConfig { roles, ..OptimizerConfig::new(..) }`), so a new field is given its
    /// default here once instead of in every test and bench.
    pub fn new(strategy: StrategyConfig, initial: usize, budget: Option<usize>, seed: u64) -> Self {
        OptimizerConfig {
            initial,
            budget,
            design: Design::Slhd,
            design_best_of: 1,
            strategy,
            seed,
            direction: Direction::Minimize,
            roles: OutputRoles::default(),
            reference: None,
        }
    }
}

impl StrategyConfig {
    pub fn name(&self) -> &'static str {
        match self {
            StrategyConfig::Candidate(_) => "candidate",
            StrategyConfig::Ei(_) => "ei",
            StrategyConfig::Ga(_) => "ga",
            StrategyConfig::Random => "random",
            StrategyConfig::EiCandidate { .. } => "ei-candidate",
        }
    }
}

/// Everything that determines a run's proposals.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct OptimizerConfig {
    /// Points of the initial design (ignored by the GA, which starts from its own population).
    pub initial: usize,
    /// Total number of trials (initial design included); None for unbounded.
    pub budget: Option<usize>,
    pub design: Design,
    /// Draw this many valid designs and keep the maximin one (1 = first draw).
    pub design_best_of: usize,
    pub strategy: StrategyConfig,
    pub seed: u64,
    /// Whether the objective is minimised (the engine's own sense) or maximised.
    #[serde(default)]
    pub direction: Direction,
    /// Which outputs are the objective and which are constraints (default: the first output,
    /// no constraints).
    #[serde(default)]
    pub roles: OutputRoles,
    /// The hypervolume's reference point of a run with several objectives, in the objectives'
    /// own units (`[problem] reference`); None: derived from the front (docs/design.md,
    /// "Several objectives"). It changes no proposal, only what the summary reports.
    #[serde(default)]
    pub reference: Option<Vec<f64>>,
}

/// Which way the objective is better.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    #[default]
    Minimize,
    Maximize,
}

impl Direction {
    /// The factor that turns the objective into the value the engine minimises.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Minimize => 1.0,
            Direction::Maximize => -1.0,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Direction::Minimize => "minimize",
            Direction::Maximize => "maximize",
        }
    }

    /// Whether the objective value `y` is strictly better than `best` (a tie is not: the
    /// earliest trial stays the best). Every consumer that ranks told values (user units)
    /// compares through this or [`Direction::best_first`], never with a raw `<`.
    pub fn improves(self, y: f64, best: f64) -> bool {
        self.sign() * y < self.sign() * best
    }

    /// Orders two objective values best first (a sort of trials by quality).
    pub fn best_first(self, a: f64, b: f64) -> std::cmp::Ordering {
        (self.sign() * a).total_cmp(&(self.sign() * b))
    }
}

/// When a run stops before its budget (docs/cli.md, "Stopping rules"). None of them changes
/// which points are proposed, so a stopped run is a prefix of the unstopped one.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StopRules {
    /// Stop once the best objective reaches this value (in the objective's own direction).
    pub target: Option<f64>,
    /// Stop once this many seconds of wall time are spent (all sessions of the run).
    pub max_wall_time: Option<f64>,
    /// Stop when the best improved by less than `rel_tol` (relative) over the last
    /// `evaluations` adaptive evaluations.
    pub stall: Option<Stall>,
    /// Stop once this many trials failed in all.
    pub max_failures: Option<usize>,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stall {
    pub evaluations: usize,
    pub rel_tol: f64,
}

/// Why no further trial is handed out.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// Every evaluation of the budget is used (or the GA ran its generations).
    Budget,
    Target,
    WallTime,
    Stall,
    MaxFailures,
    /// A discrete space has no unused point left.
    Exhausted,
}

impl StopReason {
    pub fn name(self) -> &'static str {
        match self {
            StopReason::Budget => "budget",
            StopReason::Target => "target",
            StopReason::WallTime => "wall_time",
            StopReason::Stall => "stall",
            StopReason::MaxFailures => "max_failures",
            StopReason::Exhausted => "exhausted",
        }
    }
}

/// The strategy's state.
#[derive(Clone, Debug, Serialize, Deserialize)]
enum StrategyState {
    Candidate(Box<Candidate>),
    Ei(ExpectedImprovement),
    Ga(Box<Ga>),
    Random(RandomSearch),
    /// EI and the candidate steps in turn, EI first; `steps` counts the proposals made so far,
    /// so the turn is part of the checkpointed state. EI (ParEGO proper) covers the front, the
    /// extremes included, where the candidate steps alone lost its ends on BraninCurrin; the
    /// candidate steps' multi-scale perturbations of the scalarisation's incumbent follow a
    /// long valley to the optimum, where EI, whose candidates are one Gaussian cloud of σ = 0.1
    /// around the incumbent, crept (the microgrid's FOPID: docs/microgrid.md, "The ISE–ISDCO
    /// front").
    EiCandidate {
        ei: ExpectedImprovement,
        candidate: Box<Candidate>,
        steps: u64,
    },
}

/// Where a trial came from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Origin {
    Design,
    Strategy,
    /// Told without being asked (`tell_new`, `--warm-start`).
    WarmStart,
    /// A fresh design after the candidate strategy's step collapsed (a restart).
    Restart,
}

impl Origin {
    /// The name the journal records.
    pub fn name(self) -> &'static str {
        match self {
            Origin::Design => "design",
            Origin::Strategy => "strategy",
            Origin::WarmStart => "warm_start",
            Origin::Restart => "restart",
        }
    }

    /// Whether the trial is a point of a space-filling design (initial or restart).
    pub fn is_design(self) -> bool {
        matches!(self, Origin::Design | Origin::Restart)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Status {
    Pending,
    Ok { y: f64 },
    Failed { message: String },
}

/// One trial: a point, its seed, and what became of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub id: u64,
    /// User units.
    pub x: Vec<f64>,
    /// Unit cube.
    pub u: Vec<f64>,
    pub seed: u64,
    pub origin: Origin,
    pub status: Status,
    /// What the strategy reported when it proposed the point (JSON text), e.g. theta, psi,
    /// weight and step scale of the candidate strategy.
    pub diagnostics: String,
    /// Every output of the result in the problem's declared order (`roles.outputs`), the
    /// objective among them; empty while pending, for a failure, or when only `y` was told.
    pub outputs: Vec<f64>,
    /// The noise variance of the told value, in the objective's units squared, when it was
    /// measured: for a mean of k replicates with sample variance s², s²/k (`run --repeats`,
    /// serve's `y_var` or `replicates`). The nugget mode `replicates` puts it on the
    /// surrogate's diagonal; `best_predicted` uses it. None: not measured.
    pub y_var: Option<f64>,
}

/// What `ask` hands out.
#[derive(Clone, Debug, PartialEq)]
pub struct Asked {
    pub trial: u64,
    pub x: Vec<f64>,
    pub seed: u64,
}

/// A result to tell.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// The objective alone (no other output known).
    Value(f64),
    /// Every output in the problem's declared order (`OutputRoles::outputs`); the objective is
    /// the one at `roles.objective()`. A missing or non-finite objective or constraint output
    /// fails the trial with a message naming it.
    Outputs(Vec<f64>),
    Failed(String),
}

/// Why a `tell` was refused. Codes match docs/protocol.md.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum TellError {
    #[error("unknown trial {trial}: {}", if *asked == 0 { "no trials were asked".to_string() } else { format!("trials 0..{} were asked", asked - 1) })]
    UnknownTrial { trial: u64, asked: u64 },
    #[error("trial {0} was already told")]
    AlreadyTold(u64),
    #[error(transparent)]
    BadPoint(#[from] SpaceError),
    #[error("the noise variance of trial {trial} is {value}; it must be a finite number >= 0")]
    BadVariance { trial: u64, value: f64 },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Phase {
    InitialDesign,
    Adaptive,
    Done,
}

impl Phase {
    pub fn name(self) -> &'static str {
        match self {
            Phase::InitialDesign => "initial_design",
            Phase::Adaptive => "adaptive",
            Phase::Done => "done",
        }
    }
}

#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("{0}")]
    Design(String),
    #[error("budget {budget} is smaller than the initial design ({initial} points)")]
    BudgetBelowDesign { budget: usize, initial: usize },
    #[error(
        "the GA cannot optimize several objectives ({objectives}): it ranks one fitness per \
         generation; use --strategy candidate, ei or random"
    )]
    GaMultiObjective { objectives: String },
    #[error("[problem] reference: {0}")]
    Reference(String),
    #[error("seed: {0}")]
    Seed(String),
}

/// The ask/tell optimizer.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Optimizer {
    config: OptimizerConfig,
    space: Space,
    rng: ChaCha8Rng,
    trials: Vec<Trial>,
    /// Design points not handed out yet (unit cube), in order.
    design_queue: Vec<Vec<f64>>,
    /// Where the queued design points come from (the initial design or a restart).
    queue_origin: Origin,
    /// Restarts so far.
    restarts: usize,
    strategy: StrategyState,
    stop: StopRules,
    /// Set when an ask found no unused point of a discrete space.
    exhausted: bool,
    /// A run with several objectives: their Pareto archive and ParEGO scalarisation.
    multi: Option<MultiObjective>,
}

impl Optimizer {
    pub fn new(space: Space, config: OptimizerConfig) -> Result<Self, ConfigError> {
        let dim = space.dim();
        crate::seeds::check_run_seed(config.seed).map_err(ConfigError::Seed)?;
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        let is_ga = matches!(config.strategy, StrategyConfig::Ga(_));
        let initial = if is_ga { 0 } else { config.initial };
        if let Some(b) = config.budget {
            if b < initial {
                return Err(ConfigError::BudgetBelowDesign { budget: b, initial });
            }
        }
        let multi = (config.roles.objectives.len() > 1)
            .then(|| MultiObjective::new(config.roles.objectives.clone()));
        if let Some(m) = &multi {
            let names = || {
                let n: Vec<String> = m.indices().iter().map(|&k| config.roles.name(k)).collect();
                n.join(", ")
            };
            if is_ga {
                return Err(ConfigError::GaMultiObjective {
                    objectives: names(),
                });
            }
            if let Some(r) = &config.reference {
                if r.len() != m.count() {
                    return Err(ConfigError::Reference(format!(
                        "{} values given for {} objectives ({})",
                        r.len(),
                        m.count(),
                        names()
                    )));
                }
                if let Some(v) = r.iter().find(|v| !v.is_finite()) {
                    return Err(ConfigError::Reference(format!(
                        "expected finite numbers, found {v}"
                    )));
                }
            }
        } else if config.reference.is_some() {
            return Err(ConfigError::Reference(
                "a reference point needs several objectives (objectives = [...])".into(),
            ));
        }
        let design_queue = if initial > 0 {
            initial_design(
                config.design,
                initial,
                dim,
                config.design_best_of.max(1),
                &mut rng,
            )
            .map_err(|e| ConfigError::Design(e.to_string()))?
        } else {
            Vec::new()
        };
        let strategy = match &config.strategy {
            StrategyConfig::Candidate(s) => {
                let mut s = s.clone();
                if multi.is_some() {
                    // ParEGO draws new weights every step, so the best scalarised point moves
                    // from step to step: a trust region around it would chase a moving target.
                    s.local = None;
                    // The late phase's LogEI was measured on one objective only.
                    s.late = None;
                }
                StrategyState::Candidate(Box::new(Candidate::new(s, dim, initial)))
            }
            StrategyConfig::Ei(s) => StrategyState::Ei(ExpectedImprovement::new(s.clone(), dim)),
            StrategyConfig::Ga(s) => StrategyState::Ga(Box::new(Ga::new(s.clone(), dim))),
            StrategyConfig::Random => StrategyState::Random(RandomSearch),
            StrategyConfig::EiCandidate { ei, candidate } => {
                let mut c = candidate.clone();
                if multi.is_some() {
                    // As for the candidate strategy: no trust region on a moving target.
                    c.local = None;
                }
                // Every other step is EI's already: the candidate half keeps no late phase of
                // LogEI steps (ei-candidate was measured without one).
                c.late = None;
                StrategyState::EiCandidate {
                    ei: ExpectedImprovement::new(ei.clone(), dim),
                    candidate: Box::new(Candidate::new(c, dim, initial)),
                    steps: 0,
                }
            }
        };
        Ok(Optimizer {
            config,
            space,
            rng,
            trials: Vec::new(),
            design_queue,
            queue_origin: Origin::Design,
            restarts: 0,
            strategy,
            stop: StopRules::default(),
            exhausted: false,
            multi,
        })
    }

    /// The multi-objective layer of a run with several objectives (None: one objective).
    pub fn multi_objective(&self) -> Option<&MultiObjective> {
        self.multi.as_ref()
    }

    /// The Pareto archive of a run with several objectives.
    pub fn pareto(&self) -> Option<&ParetoArchive> {
        self.multi.as_ref().map(|m| m.archive())
    }

    /// A successful trial's objectives as the evaluator returned them (several objectives).
    pub fn objective_values(&self, trial: u64) -> Option<Vec<f64>> {
        let m = self.multi.as_ref()?;
        let t = self.trial(trial)?;
        match t.status {
            Status::Ok { .. } => m.values(&t.outputs, 1.0),
            _ => None,
        }
    }

    pub fn config(&self) -> &OptimizerConfig {
        &self.config
    }

    pub fn space(&self) -> &Space {
        &self.space
    }

    pub fn trials(&self) -> &[Trial] {
        &self.trials
    }

    pub fn trial(&self, id: u64) -> Option<&Trial> {
        self.trials.get(id as usize)
    }

    /// How many points the strategy proposes best at once: a whole generation for the GA
    /// (it cannot breed before one is scored), otherwise None.
    pub fn natural_batch(&self) -> Option<usize> {
        match &self.strategy {
            StrategyState::Ga(g) => Some(g.settings().population_size),
            _ => None,
        }
    }

    /// Restarts (fresh designs after a collapsed step) so far.
    pub fn restarts(&self) -> usize {
        self.restarts
    }

    /// Design points not handed out yet.
    pub fn design_remaining(&self) -> usize {
        self.design_queue.len()
    }

    /// Changes the budget (to extend a finished or stopped run). Trials already asked stay as
    /// they are; a budget below them would be meaningless, so it is raised to them.
    pub fn set_budget(&mut self, budget: Option<usize>) {
        self.config.budget = budget.map(|b| b.max(self.trials.len()));
    }

    /// Trials asked or told so far (what counts against the budget).
    pub fn used(&self) -> usize {
        self.trials.len()
    }

    pub fn pending(&self) -> Vec<u64> {
        self.trials
            .iter()
            .filter(|t| t.status == Status::Pending)
            .map(|t| t.id)
            .collect()
    }

    pub fn evaluations(&self) -> usize {
        self.trials
            .iter()
            .filter(|t| t.status != Status::Pending)
            .count()
    }

    pub fn failures(&self) -> usize {
        self.trials
            .iter()
            .filter(|t| matches!(t.status, Status::Failed { .. }))
            .count()
    }

    /// A trial's constraint values, in the order of the roles' constraints (empty when
    /// unconstrained or when the trial has no outputs).
    fn constraint_values(&self, t: &Trial) -> Vec<f64> {
        let cs = &self.config.roles.constraints;
        if cs.is_empty() || t.outputs.is_empty() {
            return Vec::new();
        }
        cs.iter()
            .map(|c| t.outputs.get(c.index).copied().unwrap_or(f64::NAN))
            .collect()
    }

    /// The summed constraint violation of trial `id` (0: feasible, or unconstrained; +inf for
    /// a trial that is not a success).
    pub fn violation(&self, id: u64) -> f64 {
        let Some(t) = self.trial(id) else {
            return f64::INFINITY;
        };
        if !matches!(t.status, Status::Ok { .. }) {
            return f64::INFINITY;
        }
        let cs = &self.config.roles.constraints;
        if cs.is_empty() {
            return 0.0;
        }
        crate::strategy::feasibility::violation(cs, &self.constraint_values(t))
    }

    /// Whether trial `id` succeeded and satisfies every constraint.
    pub fn is_feasible(&self, id: u64) -> bool {
        self.violation(id) == 0.0
    }

    /// Whether the problem has constraints.
    pub fn constrained(&self) -> bool {
        self.config.roles.constrained()
    }

    /// The best feasible trial (lowest y, highest when maximising; the earliest on ties).
    /// With constraints only feasible trials count: None while no trial is feasible.
    /// With several objectives: the member of the Pareto front best in the first objective
    /// (the archive holds feasible trials only).
    pub fn best(&self) -> Option<&Trial> {
        if let Some(m) = &self.multi {
            let mut best: Option<(u64, f64)> = None;
            for member in m.archive().members() {
                let v = member.values[0];
                if best.is_none_or(|(_, b)| v < b) {
                    best = Some((member.trial, v));
                }
            }
            return best.and_then(|(id, _)| self.trial(id));
        }
        let sign = self.config.direction.sign();
        let mut best: Option<(&Trial, f64)> = None;
        for t in &self.trials {
            if let Status::Ok { y } = t.status {
                if !self.is_feasible(t.id) {
                    continue;
                }
                let v = sign * y;
                if best.is_none_or(|(_, b)| v < b) {
                    best = Some((t, v));
                }
            }
        }
        best.map(|b| b.0)
    }

    /// The stopping rules (they never change what is proposed).
    pub fn stop_rules(&self) -> &StopRules {
        &self.stop
    }

    /// Replaces the stopping rules (a resumed run may be given new ones).
    pub fn set_stop_rules(&mut self, rules: StopRules) {
        self.stop = rules;
    }

    /// Why no further trial would be handed out now, `elapsed` seconds into the run; None
    /// while the run goes on.
    pub fn stop_reason(&self, elapsed: f64) -> Option<StopReason> {
        if self.remaining() == Some(0) || self.strategy_finished() {
            return Some(StopReason::Budget);
        }
        if self.exhausted {
            return Some(StopReason::Exhausted);
        }
        let sign = self.config.direction.sign();
        let best = self.best().and_then(|t| match t.status {
            Status::Ok { y } => Some(y),
            _ => None,
        });
        if let (Some(target), Some(b)) = (self.stop.target, best) {
            if sign * b <= sign * target {
                return Some(StopReason::Target);
            }
        }
        if self.stop.max_failures.is_some_and(|m| self.failures() >= m) {
            return Some(StopReason::MaxFailures);
        }
        if let Some(st) = self.stop.stall {
            if self.stalled(st) {
                return Some(StopReason::Stall);
            }
        }
        if self.stop.max_wall_time.is_some_and(|t| elapsed >= t) {
            return Some(StopReason::WallTime);
        }
        None
    }

    /// The best (minimised) value after each told adaptive trial, in trial order, and whether
    /// the last `evaluations` of them improved it by less than `rel_tol`.
    fn stalled(&self, st: Stall) -> bool {
        let sign = self.config.direction.sign();
        let mut best = f64::INFINITY;
        let mut history = Vec::new();
        for t in &self.trials {
            match &t.status {
                Status::Ok { y } if self.is_feasible(t.id) => best = best.min(sign * y),
                Status::Ok { .. } => {}
                Status::Failed { .. } => {}
                Status::Pending => continue,
            }
            if t.origin == Origin::Strategy {
                history.push(best);
            }
        }
        if st.evaluations == 0 || history.len() <= st.evaluations {
            return false;
        }
        let before = history[history.len() - 1 - st.evaluations];
        let now = history[history.len() - 1];
        if !before.is_finite() {
            return false;
        }
        before - now <= st.rel_tol * before.abs().max(1e-300)
    }

    /// Whether no further trial will be handed out (the budget, a stopping rule at `elapsed`
    /// seconds, or an exhausted space).
    pub fn stopped(&self, elapsed: f64) -> bool {
        self.stop_reason(elapsed).is_some()
    }

    fn remaining(&self) -> Option<usize> {
        self.config
            .budget
            .map(|b| b.saturating_sub(self.trials.len()))
    }

    pub fn is_done(&self) -> bool {
        let spent = self.remaining() == Some(0) || self.strategy_finished();
        spent && self.pending().is_empty()
    }

    /// Whether the budget is spent (no more trials will be handed out).
    pub fn budget_spent(&self) -> bool {
        self.remaining() == Some(0) || self.strategy_finished()
    }

    fn strategy_finished(&self) -> bool {
        matches!(&self.strategy, StrategyState::Ga(g) if g.is_done())
    }

    pub fn phase(&self) -> Phase {
        if self.is_done() {
            Phase::Done
        } else if !self.design_queue.is_empty()
            || self
                .trials
                .iter()
                .any(|t| t.origin.is_design() && t.status == Status::Pending)
        {
            Phase::InitialDesign
        } else {
            Phase::Adaptive
        }
    }

    /// The strategy's latest diagnostics (theta of the last model, ...), as JSON text.
    pub fn last_diagnostics(&self) -> Option<&str> {
        self.trials
            .iter()
            .rev()
            .find(|t| t.origin == Origin::Strategy && !t.diagnostics.is_empty())
            .map(|t| t.diagnostics.as_str())
    }

    fn push_trial(&mut self, u: Vec<f64>, origin: Origin, diagnostics: String) -> Asked {
        let id = self.trials.len() as u64;
        let x = self.space.from_unit(&u);
        let seed = trial_seed(self.config.seed, id);
        self.trials.push(Trial {
            id,
            x: x.clone(),
            u,
            seed,
            origin,
            status: Status::Pending,
            diagnostics,
            outputs: Vec::new(),
            y_var: None,
        });
        Asked { trial: id, x, seed }
    }

    /// Hands out up to `n` new trials. Fewer (possibly none) come back when the budget is
    /// spent, when the strategy cannot propose before pending results arrive (the GA
    /// between generations), or when a discrete space has no unused point left.
    ///
    /// On a space with integer or ordinal inputs every point is snapped to a valid one, and a
    /// point that rounding made equal to a trial already asked is drawn again: the strategy is
    /// asked once more, then a uniformly random unused point is taken.
    pub fn ask(&mut self, n: usize) -> Vec<Asked> {
        let n = n.min(self.remaining().unwrap_or(usize::MAX));
        let mut out = Vec::with_capacity(n);
        while out.len() < n {
            if !self.design_queue.is_empty() {
                let u = self.design_queue.remove(0);
                let Some(u) = self.admit(u, false) else {
                    self.exhausted = true;
                    break;
                };
                out.push(self.push_trial(u, self.queue_origin, String::new()));
                continue;
            }
            if self.maybe_restart() {
                continue;
            }
            let want = n - out.len();
            let proposals = self.propose(want);
            if proposals.is_empty() {
                break;
            }
            let ga = matches!(self.strategy, StrategyState::Ga(_));
            for (u, diag) in proposals {
                let diag = if diag.is_null() {
                    String::new()
                } else {
                    diag.to_string()
                };
                // The GA snaps (and redraws) its own members, which it must keep in step with
                // the trials it is told about.
                let Some(u) = self.admit(u, !ga) else {
                    self.exhausted = true;
                    return out;
                };
                out.push(self.push_trial(u, Origin::Strategy, diag));
            }
        }
        out
    }

    /// Whether the snapped point `u` is already a trial's.
    fn is_taken(&self, u: &[f64]) -> bool {
        self.trials.iter().any(|t| t.u == u)
    }

    /// `u` snapped to a valid point (continuous spaces: unchanged), drawn again when rounding
    /// made it a duplicate: by the strategy (`retry`), else uniformly among unused points.
    /// `None` when no unused point is left.
    fn admit(&mut self, u: Vec<f64>, retry: bool) -> Option<Vec<f64>> {
        if !self.space.is_discrete() {
            return Some(u);
        }
        let u = self.space.snap(&u);
        if !self.is_taken(&u) {
            return Some(u);
        }
        if retry {
            for _ in 0..4 {
                let again = self.propose(1).into_iter().next().map(|(u, _)| u);
                match again {
                    Some(v) => {
                        let v = self.space.snap(&v);
                        if !self.is_taken(&v) {
                            return Some(v);
                        }
                    }
                    None => break,
                }
            }
        }
        self.unused_point()
    }

    /// A uniformly random valid point no trial has, when there is one.
    fn unused_point(&mut self) -> Option<Vec<f64>> {
        use rand::Rng;
        let d = self.space.dim();
        for _ in 0..2000 {
            let u: Vec<f64> = (0..d).map(|_| self.rng.random::<f64>()).collect();
            let u = self.space.snap(&u);
            if !self.is_taken(&u) {
                return Some(u);
            }
        }
        // Nearly exhausted: walk the grid of a small discrete space.
        let total = self.space.cardinality()?;
        if total > 1e6 {
            return None;
        }
        let sizes: Vec<usize> = self
            .space
            .free_dims()
            .map(|dim| match &dim.kind {
                Kind::Integer => (dim.upper - dim.lower) as usize + 1,
                Kind::Ordinal { levels } => levels.len(),
                Kind::Continuous => 1,
            })
            .collect();
        for k in 0..total as usize {
            let mut rest = k;
            let u: Vec<f64> = sizes
                .iter()
                .map(|&m| {
                    let i = rest % m;
                    rest /= m;
                    (i as f64 + 0.5) / m as f64
                })
                .collect();
            let u = self.space.snap(&u);
            if !self.is_taken(&u) {
                return Some(u);
            }
        }
        None
    }

    /// A candidate-strategy restart: a fresh design when the step has collapsed and the budget
    /// still has room for a whole design plus at least one adaptive point.
    fn maybe_restart(&mut self) -> bool {
        let initial = self.config.initial;
        let room = self.remaining().unwrap_or(usize::MAX);
        let StrategyState::Candidate(c) = &mut self.strategy else {
            return false;
        };
        if initial == 0 || !c.wants_restart() || room <= initial {
            return false;
        }
        let dim = self.space.dim();
        match initial_design(
            self.config.design,
            initial,
            dim,
            self.config.design_best_of.max(1),
            &mut self.rng,
        ) {
            Ok(design) => {
                c.restart(self.trials.len() as u64);
                self.design_queue = design;
                self.queue_origin = Origin::Restart;
                self.restarts += 1;
                true
            }
            Err(_) => false,
        }
    }

    fn propose(&mut self, n: usize) -> Vec<(Vec<f64>, serde_json::Value)> {
        let sign = self.config.direction.sign();
        // Several objectives: this step's ParEGO scalar of every successful trial, under a
        // weight vector drawn now (the random strategy needs none, and draws none). Infeasible
        // trials keep their true scalar (normalised by the feasible trials' ranges) and their
        // constraint values `g`: the strategies' constraint models and Deb's rules keep the
        // search feasible, as with one objective.
        let mut weights: Option<Vec<f64>> = None;
        let mut scalar_of: std::collections::HashMap<u64, f64> = Default::default();
        if let (Some(m), false) = (
            &self.multi,
            matches!(self.strategy, StrategyState::Random(_)),
        ) {
            let roles = &self.config.roles;
            let successes: Vec<(u64, &[f64], bool)> = self
                .trials
                .iter()
                .filter(|t| matches!(t.status, Status::Ok { .. }))
                .map(|t| {
                    (
                        t.id,
                        t.outputs.as_slice(),
                        roles.violation(&t.outputs) <= 0.0,
                    )
                })
                .collect();
            let (w, scalars) = m.scalarised(&successes, sign, &mut self.rng);
            scalar_of.extend(scalars);
            weights = Some(w);
        }
        let mut evaluated: Vec<Evaluated> = self
            .trials
            .iter()
            .filter_map(|t| match &t.status {
                Status::Pending => None,
                // Strategies minimise: a maximised objective reaches them negated.
                Status::Ok { y } => Some(Evaluated {
                    trial: t.id,
                    x: t.u.clone(),
                    y: match &weights {
                        Some(_) => scalar_of.get(&t.id).copied(),
                        None => Some(sign * *y),
                    },
                    g: self.constraint_values(t),
                    // A trial's measured variance is that of its first objective's value; the
                    // ParEGO scalar is a max over normalised objectives, whose variance it is
                    // not, so with several objectives the scalarised model gets none (the
                    // nugget mode `replicates` falls back to its fitted floor).
                    y_var: match &weights {
                        Some(_) => None,
                        None => t.y_var,
                    },
                }),
                Status::Failed { .. } => Some(Evaluated {
                    trial: t.id,
                    x: t.u.clone(),
                    y: None,
                    g: Vec::new(),
                    y_var: None,
                }),
            })
            .collect();
        evaluated.sort_by_key(|e| e.trial);
        let pending: Vec<Vec<f64>> = self
            .trials
            .iter()
            .filter(|t| t.status == Status::Pending)
            .map(|t| t.u.clone())
            .collect();
        let ctx = ProposalContext {
            dim: self.space.dim(),
            evaluated: &evaluated,
            pending: &pending,
            next_trial: self.trials.len() as u64,
            remaining: self.remaining(),
            budget: self.config.budget,
            space: Some(&self.space),
            constraints: &self.config.roles.constraints,
        };
        let rng = &mut self.rng;
        let proposals = match &mut self.strategy {
            StrategyState::Candidate(c) => c.propose(&ctx, n, rng),
            StrategyState::Ei(e) => e.propose(&ctx, n, rng),
            StrategyState::EiCandidate {
                ei,
                candidate,
                steps,
            } => {
                let turn = *steps;
                *steps += 1;
                if turn % 2 == 0 {
                    ei.propose(&ctx, n, rng)
                } else {
                    candidate.propose(&ctx, n, rng)
                }
            }
            StrategyState::Ga(g) => g
                .propose(&ctx, n, rng)
                .into_iter()
                .map(|u| (u, serde_json::Value::Null))
                .collect(),
            StrategyState::Random(r) => r
                .propose(&ctx, n, rng)
                .into_iter()
                .map(|u| (u, serde_json::Value::Null))
                .collect(),
        };
        match weights {
            None => proposals,
            // The step's weights go into each proposal's diagnostics (the journal).
            Some(w) => proposals
                .into_iter()
                .map(|(u, mut diag)| {
                    match &mut diag {
                        serde_json::Value::Object(o) => {
                            o.insert("parego_weights".into(), serde_json::json!(w));
                        }
                        _ => diag = serde_json::json!({ "parego_weights": w }),
                    }
                    (u, diag)
                })
                .collect(),
        }
    }

    /// Records the result of an asked trial. A non-finite value is a failure
    /// ("non-finite objective").
    pub fn tell(&mut self, trial: u64, outcome: Outcome) -> Result<(), TellError> {
        self.tell_with_variance(trial, outcome, None)
    }

    /// [`tell`](Self::tell) with the noise variance of the value (`y_var`: for a mean of k
    /// replicates, their sample variance over k), kept with the trial for the nugget mode
    /// `replicates` and `best_predicted`. Ignored for a failure; refused when not a finite
    /// number ≥ 0 (nothing is recorded then).
    pub fn tell_with_variance(
        &mut self,
        trial: u64,
        outcome: Outcome,
        y_var: Option<f64>,
    ) -> Result<(), TellError> {
        let asked = self.trials.len() as u64;
        if let Some(v) = y_var.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(TellError::BadVariance { trial, value: v });
        }
        let t = self
            .trials
            .get_mut(trial as usize)
            .ok_or(TellError::UnknownTrial { trial, asked })?;
        if t.status != Status::Pending {
            return Err(TellError::AlreadyTold(trial));
        }
        let roles = &self.config.roles;
        t.status = match outcome {
            Outcome::Value(_) if roles.objectives.len() > 1 => Status::Failed {
                message: format!(
                    "the result has one value; this run has {} objectives ({}): tell every \
                     output",
                    roles.objectives.len(),
                    roles
                        .objectives
                        .iter()
                        .map(|&k| roles.name(k))
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            },
            Outcome::Value(_) if !roles.constraints.is_empty() => Status::Failed {
                message: format!(
                    "the result has no value for the constraint output '{}' (only the \
                     objective was told)",
                    roles.constraints[0].output
                ),
            },
            Outcome::Value(y) if y.is_finite() => Status::Ok { y },
            Outcome::Value(_) => Status::Failed {
                message: "non-finite objective".into(),
            },
            Outcome::Outputs(values) => match roles.missing(&values) {
                Some(message) => Status::Failed { message },
                None => {
                    let y = values[roles.objective()];
                    t.outputs = values;
                    Status::Ok { y }
                }
            },
            Outcome::Failed(m) => Status::Failed { message: m },
        };
        let sign = self.config.direction.sign();
        let y = match &t.status {
            Status::Ok { y } => Some(sign * *y),
            _ => None,
        };
        t.y_var = y.and(y_var);
        if let Some(m) = &mut self.multi {
            // Only feasible successes enter the front; a proposal that joins it is a success
            // of the candidate strategy's step schedule.
            let joined = y.is_some()
                && self.config.roles.violation(&t.outputs) <= 0.0
                && m.observe(trial, &t.outputs, sign);
            match &mut self.strategy {
                StrategyState::Candidate(c) => c.observe_front(trial, joined),
                StrategyState::EiCandidate { candidate, .. } => {
                    candidate.observe_front(trial, joined)
                }
                _ => {}
            }
            return Ok(());
        }
        let violation = self.violation(trial);
        match &mut self.strategy {
            // The step schedule counts an infeasible result as no success.
            StrategyState::Candidate(c) => c.observe(trial, y.filter(|_| violation == 0.0)),
            StrategyState::EiCandidate { candidate, .. } => {
                candidate.observe(trial, y.filter(|_| violation == 0.0))
            }
            StrategyState::Ga(g) => g.observe_constrained(trial, y, violation),
            StrategyState::Ei(_) | StrategyState::Random(_) => {}
        }
        Ok(())
    }

    /// Records a point that was never asked (warm start); it gets the next trial number and
    /// counts against the budget.
    pub fn tell_new(&mut self, x: &[f64], outcome: Outcome) -> Result<u64, TellError> {
        self.tell_new_with_variance(x, outcome, None)
    }

    /// [`tell_new`](Self::tell_new) with the value's noise variance (see
    /// [`tell_with_variance`](Self::tell_with_variance)).
    pub fn tell_new_with_variance(
        &mut self,
        x: &[f64],
        outcome: Outcome,
        y_var: Option<f64>,
    ) -> Result<u64, TellError> {
        if let Some(v) = y_var.filter(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(TellError::BadVariance {
                trial: self.trials.len() as u64,
                value: v,
            });
        }
        self.space.check(x)?;
        let u = self.space.to_unit(x);
        let asked = self.push_trial(u, Origin::WarmStart, String::new());
        // Keep the user's exact coordinates (the unit-cube round trip may move the last bit).
        self.trials[asked.trial as usize].x = x.to_vec();
        self.tell_with_variance(asked.trial, outcome, y_var)?;
        Ok(asked.trial)
    }

    /// The pending trials, to hand out again after a resume (same x, same seed).
    pub fn pending_trials(&self) -> Vec<Asked> {
        self.trials
            .iter()
            .filter(|t| t.status == Status::Pending)
            .map(|t| Asked {
                trial: t.id,
                x: t.x.clone(),
                seed: t.seed,
            })
            .collect()
    }
}

#[cfg(test)]
#[path = "optimizer_outputs_tests.rs"]
mod outputs_tests;

#[cfg(test)]
#[path = "optimizer_pareto_tests.rs"]
mod pareto_tests;

#[cfg(test)]
mod tests {
    use super::*;

    fn random_optimizer() -> Optimizer {
        let space = Space::from_bounds(&[(0.0, 1.0), (0.0, 1.0)]).unwrap();
        let config = OptimizerConfig::new(StrategyConfig::Random, 0, None, 1);
        Optimizer::new(space, config).unwrap()
    }

    /// A told variance stays with its trial (and through a checkpoint's encoding); a failure
    /// drops it; a negative or non-finite one is refused and records nothing.
    #[test]
    fn a_told_variance_is_kept_with_its_trial() {
        let mut opt = random_optimizer();
        let asked = opt.ask(3);
        opt.tell_with_variance(asked[0].trial, Outcome::Value(1.0), Some(0.25))
            .unwrap();
        opt.tell_with_variance(asked[1].trial, Outcome::Failed("x".into()), Some(0.5))
            .unwrap();
        for bad in [-1.0, f64::NAN, f64::INFINITY] {
            let e = opt
                .tell_with_variance(asked[2].trial, Outcome::Value(2.0), Some(bad))
                .unwrap_err();
            assert!(matches!(e, TellError::BadVariance { trial, .. } if trial == asked[2].trial));
            assert!(e.to_string().contains("finite number >= 0"), "{e}");
        }
        assert_eq!(opt.trial(asked[2].trial).unwrap().status, Status::Pending);
        let warm = opt
            .tell_new_with_variance(&[0.5, 0.5], Outcome::Value(3.0), Some(0.0))
            .unwrap();
        let vars: Vec<Option<f64>> = opt.trials().iter().map(|t| t.y_var).collect();
        assert_eq!(vars, vec![Some(0.25), None, None, Some(0.0)]);
        assert_eq!(warm, 3);
        let bytes = crate::checkpoint::encode(&opt).unwrap();
        let back: Optimizer =
            crate::checkpoint::decode(&bytes, std::path::Path::new("c.bin")).unwrap();
        let again: Vec<Option<f64>> = back.trials().iter().map(|t| t.y_var).collect();
        assert_eq!(again, vars);
    }
}
