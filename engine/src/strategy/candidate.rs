//! The candidate-point strategy of the paper (after Regis & Shoemaker 2007, "A stochastic RBF
//! method for the global optimization of expensive functions", and MATSuMoTo's CANDglob), with
//! the DYCORS perturbation schedule of Regis & Shoemaker 2013.
//!
//! Each proposal draws candidates around the best point of the current cycle (each coordinate
//! perturbed with probability P by a Gaussian step whose standard deviation is drawn per
//! coordinate from `scale·{0.2, 0.1, 0.05, 0.02, 0.01, 0.005}`; the paper: `{0.2, 0.1, 0.05}`),
//! optionally plus uniform candidates, and picks the
//! candidate with the lowest `w·V + (1−w)·D`: V the min–max scaled kriging prediction, D the
//! min–max scaled negated distance to every evaluated, failed and pending point. The weight w
//! cycles through `1, .75, .5, .25, 0`; at w = 1 the choice is polished by a few gradient
//! steps on the prediction. The step scale doubles after 3 successes (improvement above
//! `1e-3·|best|`) and halves after `max(7, d)` failures, 12 at the scales 1 and 1/2 (the
//! paper: `max(5, d)` throughout); after 4
//! halvings without a success (the paper: 5) the strategy asks for a restart from a fresh
//! design. Theta is searched only when the cycle's data has grown by `theta_refit_growth`
//! since the last search; in between the model is refitted at that theta.
//!
//! The default preset adds a local phase ([`super::local`]): once the step scale is at most
//! 1/4, the w = 1 step is the minimiser of a local kriging mean in a trust region around the
//! incumbent, which reaches the precision the candidates (kept `min_distance` from every known
//! point) cannot. And a late phase ([`super::late`]): from 0.85 of the budget, or from 0.3 of it
//! while the global model predicts its most recent points (leave-one-out), the steps the local
//! phase does not take maximise the global model's log expected improvement.

use super::distance::min_distances;
use super::late::{LateSettings, LateSteps};
use super::local::{LocalSettings, TrustRegion};
use super::surrogate::{Surrogate, SurrogateSettings, ThetaMemory};
use super::{feasibility, Evaluated, ProposalContext};
use crate::kriging::{Correlation, PredictWorkspace};
use crate::sampling::standard_normal as normal;
use krigopt_evaluators::roles::Constraint;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The probability that a coordinate is perturbed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Perturbation {
    /// DYCORS: `P_k = max(min(20/d, 1)·(1 − ln k / ln(N − n0)), min(1, 1/d))`.
    Dycors,
    /// The paper (MATSuMoTo): 1 for d ≤ 5, else max(0.1, 5/d).
    Paper,
    Fixed {
        p: f64,
    },
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateSettings {
    /// Perturbed candidates per input (500 → 500·d candidates).
    pub perturbed_per_dim: usize,
    /// Uniform candidates per input (0 by default; the paper uses 500).
    pub uniform_per_dim: usize,
    pub perturbation: Perturbation,
    /// Step standard deviations (unit-cube fractions) drawn per coordinate.
    pub sigmas: Vec<f64>,
    /// The weight cycle of the score `w·V + (1−w)·D`.
    pub weights: Vec<f64>,
    /// The improvement on the cycle's best that counts as a success, relative to `|best|`:
    /// a result `v` is a success when `v < best − success_tolerance·|best|` (Regis &
    /// Shoemaker's 1e-3 in both presets). A relative tolerance depends on where the
    /// objective's zero lies: told the objective plus 1e4, every improvement below about 10
    /// is a failure (`bench strategies --shift 1e4`: rastrigin5 5.97 → 11.9, ackley5 0.0114
    /// → 0.0057). 0 (any new best is a success) makes the schedule independent of the
    /// offset, but the default keeps 1e-3: ignoring improvements below 1e-3·|best| is what
    /// restarts hartmann6 runs stuck in its local basin (76 and 77 of 100 runs end in the
    /// global basin on seeds 1–100 and 101–200, against 64 and 66 with 0). docs/benchmarks.md
    /// "Offset objectives".
    pub success_tolerance: f64,
    pub successes_to_expand: usize,
    /// Failures before the step shrinks; None means max(min_failures_to_shrink, d).
    pub failures_to_shrink: Option<usize>,
    /// The floor of the default failure tolerance (the paper: 5).
    #[serde(default = "default_min_failures")]
    pub min_failures_to_shrink: usize,
    /// Failures before a halving while the step scale is at least `wide_step_scale` (`None`:
    /// the same count as at every scale). A longer stay at the largest steps lets a run hop
    /// between basins before it starts to refine one. A count above the usual one is capped
    /// at a tenth of the adaptive budget (so a 30-evaluation run refines as before).
    #[serde(default)]
    pub wide_step_failures: Option<usize>,
    /// The smallest scale that counts as wide (0.5: the full step and its first halving).
    #[serde(default = "default_wide_step_scale")]
    pub wide_step_scale: f64,

    /// Halvings without a success before a restart.
    pub shrinks_to_restart: usize,
    pub restarts: bool,
    /// Projected-gradient steps on the kriging prediction that polish the chosen candidate at
    /// the pure-exploitation weight (w = 1; the first step is the largest step size times the
    /// scale, halved whenever it fails); 0 keeps the candidate as drawn.
    #[serde(default)]
    pub polish_steps: usize,
    /// The local phase ([`super::local`]): at the pure-exploitation weight, the minimiser of a
    /// local kriging model's mean in a trust region around the incumbent replaces the
    /// candidate choice (which stays the fallback when the phase has nothing to propose).
    /// The candidate steps alone cannot get closer than `min_distance` to a known point, so
    /// on smooth basins they stall at about that resolution (COCO/BBOB f1 reached 0.61 of its
    /// targets, egobox 0.95); the trust region's distance floor shrinks with its radius.
    /// None (the paper preset): the candidate steps only. (Boxed: it would make
    /// `StrategyConfig::Candidate` much larger than the other variants.)
    #[serde(default)]
    pub local: Option<Box<LocalSettings>>,
    /// The late phase ([`super::late`]): in the last part of the budget, the maximiser of the
    /// global model's log expected improvement replaces the steps it names. None (the paper
    /// preset): no late phase.
    #[serde(default)]
    pub late: Option<LateSettings>,
    /// Candidates closer than this (unit cube) to a known point are excluded.
    pub min_distance: f64,
    pub surrogate: SurrogateSettings,
}

fn default_wide_step_scale() -> f64 {
    CandidateSettings::default().wide_step_scale
}

fn default_min_failures() -> usize {
    CandidateSettings::default().min_failures_to_shrink
}

impl Default for CandidateSettings {
    /// docs/design.md "default" (the prototype study's DYCORS-like configuration:
    /// perturbations of the best point only, DYCORS probability, weights 1, .75, .5, .25, 0,
    /// median capping, restarts), with these departures, each measured with
    /// `krigopt bench strategies --first-seed S --seeds 10 --tweak ...` on seeds 1–40 (four
    /// 10-seed blocks; medians of branin / hartmann6 / ackley5 / rastrigin5 / rosenbrock5, the
    /// README has the tables):
    ///
    /// - **100·d candidates** instead of 500·d (pySOT's count; the study's C9 found them as
    ///   good): no quality change beyond seed noise, the scoring 5x cheaper.
    /// - **Six step sizes `{0.2, 0.1, 0.05, 0.02, 0.01, 0.005}` and 7 failures before a
    ///   halving** (instead of three sizes and max(5, d)): the step stays large longer, so
    ///   rastrigin5 keeps hopping between basins (blocks of the old settings 15.4 / 16.4 /
    ///   15.9 / 13.4, new 9.95 / 9.45 / 14.4 / 6.97), while the small sizes keep ackley5's
    ///   refinement (0.014 / 0.022 / 0.016 / 0.014; 10 failures or a 0.3 size gave ackley5
    ///   0.035 to 0.09).
    /// - **Polishing the w = 1 choice** by 20 projected-gradient steps on the prediction:
    ///   runs in the global hartmann6 basin converge instead of stopping at −3.26 to −3.30
    ///   (hartmann6 −3.3218 / −3.3223 / −3.3220 / −3.3223 with the above, −3.289 / −3.3223 /
    ///   −3.2952 / −3.3223 without either), rosenbrock5 2.1 to 2.7 instead of 2.4 to 4.4.
    ///   Alone (with the old step settings) it made rastrigin5 worse (22 / 18).
    /// - **Restart after 4 halvings without success** instead of 5: a run stuck in hartmann6's
    ///   local basin (−3.203) starts its next cycle ~7 evaluations earlier.
    /// - **12 failures per halving at the wide scales 1 and 1/2** (7 below), together with
    ///   the surrogate's choice between gauss and Matérn 5/2 by likelihood
    ///   ([`SurrogateSettings::alternative_correlations`]). Measured on 100-seed blocks,
    ///   where a median moves far less than on 10 seeds (rastrigin5's 10-seed medians moved
    ///   between 7 and 14 for one setting): rastrigin5 9.95 → 5.97 on seeds 1–100 and
    ///   9.96 → 6.55 on seeds 101–200; ackley5 0.0172 → 0.0171 and 0.0217 → 0.0190;
    ///   rosenbrock5 2.35 → 2.83 and 2.53 → 3.15; hartmann6 runs in the global basin 69 → 66
    ///   and 69 → 69 of 100. Either change alone does less: Matérn 5/2 alone with 12 failures
    ///   reaches rastrigin5 5.34 but leaves some rosenbrock5 runs above 100 (its 10-seed
    ///   median on seeds 1–10 was 25); gauss alone with 12 to 15 failures, ackley5 0.07–0.11.
    ///   The wide count is capped at a tenth of the adaptive budget, so short runs (30
    ///   evaluations) refine as soon as before.
    /// - **The local phase** ([`LocalSettings`], issue 19): COCO/BBOB egobox subset 0.234 →
    ///   0.259 (f1 sphere 0.61 → 0.96); `bench strategies --seeds 100` ackley5 0.0171 →
    ///   0.0137, rastrigin5 5.97 → 5.97, rosenbrock5 2.83 → 2.97, hartmann6 in the global basin
    ///   71 → 65 of 100 (the restart deferral keeps some local-basin runs refining). Its
    ///   local model with a quadratic trend at d ≤ 3 ([`super::local::LocalTrend`]): BBOB
    ///   0.259 → 0.270, its smooth group 0.372 → 0.391; branin unchanged, the other four
    ///   (d ≥ 5) take the same path as before. The variants tried are in
    ///   `LocalSettings::default`'s comment.
    /// - **The late phase** ([`LateSettings`], issue 19): from 0.85 of the budget, every step
    ///   the local phase does not take is the maximiser of the global model's LogEI, and the
    ///   cycle is not restarted: COCO/BBOB egobox subset 0.270 → 0.274, its smooth group 0.391
    ///   → 0.400; unseen instances 8–12 0.261 → 0.263; `bench strategies` rosenbrock5 2.97 →
    ///   2.42, the others unchanged. An earlier start gains more on BBOB (from 0.3: 0.277,
    ///   smooth 0.446) but doubles rastrigin5. The variants tried are in
    ///   `LateSettings::default`'s comment.
    /// - **The late phase's early start** ([`super::late::EarlyStart`]): from 0.3 of the
    ///   budget while the leave-one-out residuals of the model's last 5 sites are within 0.2
    ///   of the modelled values' spread (restarts held while it is): egobox subset 0.274 →
    ///   0.284, smooth 0.400 → 0.434; unseen instances 8–12 0.263 → 0.275, smooth 0.401 →
    ///   0.423; `bench strategies` ackley5 0.0124 → 0.0114, rosenbrock5 2.42 → 1.61, the
    ///   others unchanged. With the late phase's cheaper search (20·d + 20·d points, 2 + 1
    ///   ascents of 25 evaluations; `LateSettings::default`): 0.283, smooth 0.428; unseen
    ///   0.273 / 0.420; all 360 problems 0.251; ackley5 0.0114, rastrigin5 5.9700,
    ///   rosenbrock5 1.91.
    fn default() -> Self {
        CandidateSettings {
            perturbed_per_dim: 100,
            uniform_per_dim: 0,
            perturbation: Perturbation::Dycors,
            sigmas: vec![0.2, 0.1, 0.05, 0.02, 0.01, 0.005],
            weights: vec![1.0, 0.75, 0.5, 0.25, 0.0],
            success_tolerance: 1e-3,
            successes_to_expand: 3,
            failures_to_shrink: None,
            min_failures_to_shrink: 7,
            wide_step_failures: Some(12),
            wide_step_scale: 0.5,
            shrinks_to_restart: 4,
            restarts: true,
            polish_steps: 20,
            local: Some(Box::default()),
            late: Some(LateSettings::default()),
            min_distance: 1e-3,
            surrogate: SurrogateSettings::default(),
        }
    }
}

impl CandidateSettings {
    /// Pan & Das as written: 500·d perturbed plus 500·d uniform candidates, the paper's P,
    /// MATSuMoTo's three step sizes and schedule (max(5, d) failures, restart after 5
    /// halvings), no polishing, DACE's kriging exactly (no jitter) refitted by boxmin at every
    /// step, as the paper used it.
    pub fn paper() -> Self {
        CandidateSettings {
            perturbed_per_dim: 500,
            uniform_per_dim: 500,
            perturbation: Perturbation::Paper,
            sigmas: vec![0.2, 0.1, 0.05],
            min_failures_to_shrink: 5,
            wide_step_failures: None,
            shrinks_to_restart: 5,
            polish_steps: 0,
            local: None,
            late: None,
            surrogate: SurrogateSettings {
                nugget: crate::kriging::Nugget::Dace,
                // DACE's search, whatever the default preset's is (the reproduction relies on
                // the paper preset staying bit for bit).
                optimizer: crate::kriging::Optimizer::Boxmin,
                theta_lower: 1e-3,
                theta_upper: 1e2,
                theta0: 1.0,
                theta_refit_growth: 0.0,
                alternative_correlations: Vec::new(),
                ..SurrogateSettings::default()
            },
            ..Default::default()
        }
    }
}

/// The state of the strategy (serialisable for checkpoints).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Candidate {
    pub settings: CandidateSettings,
    dim: usize,
    /// Size of the initial design (n0 of DYCORS).
    design_size: usize,
    scale: f64,
    successes: usize,
    failures: usize,
    shrinks_without_success: usize,
    weight_index: usize,
    /// Adaptive proposals made so far (all cycles): the k of DYCORS.
    proposals: usize,
    /// Trials this strategy proposed, in increasing order.
    proposed: Vec<u64>,
    /// Trials from this number on belong to the current cycle (restarts start a new one).
    cycle_start: u64,
    cycle_best: Option<f64>,
    restarts_done: usize,
    /// Theta of the last full search (reused until the data grows by `theta_refit_growth`).
    theta_memory: Option<ThetaMemory>,
    /// Evaluations after the initial design (None: unbounded), known from the first proposal.
    adaptive_budget: Option<usize>,
    /// The local phase's trust region (see `CandidateSettings::local`).
    #[serde(default)]
    trust_region: TrustRegion,
    /// Each constraint model's theta memory (empty when unconstrained).
    #[serde(default)]
    constraint_memory: feasibility::Memories,
    /// Whether the last proposal's model predicted its latest sites (the late phase's early
    /// start, [`super::late::confident`]): while it does, restarts are held as in the phase.
    #[serde(default)]
    late_confident: bool,
}

/// What one proposal did, for the journal.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CandidateDiagnostics {
    /// The correlation family of the model (the likelihood's choice among the surrogate's
    /// families; None without a model).
    pub correlation: Option<Correlation>,
    pub theta: Vec<f64>,
    pub psi: f64,
    pub weight: f64,
    pub sigma_scale: f64,
    pub probability: f64,
    pub candidates: usize,
    pub predicted: f64,
    pub cycle: usize,
    /// Whether theta was searched at this step (false: refitted at the last searched theta).
    pub theta_searched: bool,
    /// The trust region's radius when the point is a local-phase step (None: a candidate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub local_radius: Option<f64>,
    /// ln EI of the point when it is a late-phase step (None: not one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub late_log_ei: Option<f64>,
}

impl Candidate {
    pub fn new(settings: CandidateSettings, dim: usize, design_size: usize) -> Self {
        Candidate {
            settings,
            dim,
            design_size,
            scale: 1.0,
            successes: 0,
            failures: 0,
            shrinks_without_success: 0,
            weight_index: 0,
            proposals: 0,
            proposed: Vec::new(),
            cycle_start: 0,
            cycle_best: None,
            restarts_done: 0,
            theta_memory: None,
            adaptive_budget: None,
            trust_region: TrustRegion::default(),
            constraint_memory: Vec::new(),
            late_confident: false,
        }
    }

    fn failures_to_shrink(&self) -> usize {
        let usual = self
            .settings
            .failures_to_shrink
            .unwrap_or(self.dim.max(self.settings.min_failures_to_shrink));
        let wide = self.scale >= self.settings.wide_step_scale;
        match self.settings.wide_step_failures {
            Some(f) if wide && f > usual => {
                // At most a tenth of the adaptive budget: a short run has no room to hop
                // between basins, it must refine.
                let room = self.adaptive_budget.map_or(f, |b| b / 10);
                f.min(room).max(usual)
            }
            Some(f) if wide => f,
            _ => usual,
        }
    }

    /// The perturbation probability for the next proposal.
    pub fn probability(&self, adaptive_budget: Option<usize>) -> f64 {
        let d = self.dim as f64;
        match &self.settings.perturbation {
            Perturbation::Fixed { p } => *p,
            Perturbation::Paper => {
                if self.dim <= 5 {
                    1.0
                } else {
                    (5.0 / d).max(0.1)
                }
            }
            Perturbation::Dycors => match adaptive_budget {
                Some(n) if n > 1 => {
                    let k = (self.proposals + 1) as f64;
                    let p = (20.0 / d).min(1.0) * (1.0 - k.ln() / (n as f64).ln());
                    p.max((1.0 / d).min(1.0))
                }
                Some(_) => (20.0 / d).min(1.0),
                None => (5.0 / d).min(1.0),
            },
        }
    }

    /// Whether the step has collapsed and a fresh design would serve better.
    pub fn wants_restart(&self) -> bool {
        self.settings.restarts
            && self.shrinks_without_success >= self.settings.shrinks_to_restart
            && !self.late_holds_restarts()
    }

    /// Whether the late phase has begun and forbids restarts (see `LateSettings::restarts`).
    fn late_holds_restarts(&self) -> bool {
        let budget = self.adaptive_budget.map(|a| a + self.design_size);
        let next = self.proposed.last().map_or(0, |t| t + 1);
        self.settings.late.as_ref().is_some_and(|l| {
            !l.restarts
                && (l.active(next, budget)
                    || (self.late_confident && l.early_possible(next, budget)))
        })
    }

    /// Starts a new cycle whose trials begin at `first_trial` (the fresh design's).
    pub fn restart(&mut self, first_trial: u64) {
        self.scale = 1.0;
        self.successes = 0;
        self.failures = 0;
        self.shrinks_without_success = 0;
        self.weight_index = 0;
        self.cycle_start = first_trial;
        self.cycle_best = None;
        self.restarts_done += 1;
        self.theta_memory = None;
        self.trust_region.reset();
        self.constraint_memory.clear();
    }

    /// A told result. Results of the strategy's own proposals drive the step schedule.
    pub fn observe(&mut self, trial: u64, y: Option<f64>) {
        if trial < self.cycle_start {
            return;
        }
        let own = self.proposed.binary_search(&trial).is_ok();
        let before = self.cycle_best;
        if let Some(v) = y {
            if before.is_none_or(|b| v < b) {
                self.cycle_best = Some(v);
            }
        }
        if !own {
            return;
        }
        let local_improved = match &self.settings.local {
            Some(s) => self.trust_region.observe(s, trial, y) && s.defer_restart,
            None => false,
        };
        let success = match (y, before) {
            (Some(v), Some(b)) => v < b - self.settings.success_tolerance * b.abs(),
            (Some(_), None) => true,
            (None, _) => false,
        };
        self.step_schedule(success);
        if local_improved {
            // The basin is still being refined: its cycle goes on.
            self.shrinks_without_success = 0;
        }
    }

    /// Records a result of a run with several objectives, where "better" is not one number:
    /// a point of this strategy that joined the Pareto front is a success, any other result a
    /// failure (Knowles 2006's ParEGO has no step schedule; this keeps the candidate
    /// strategy's own). Trials of earlier cycles and points it did not propose are ignored.
    pub fn observe_front(&mut self, trial: u64, joined: bool) {
        if trial < self.cycle_start || self.proposed.binary_search(&trial).is_err() {
            return;
        }
        self.step_schedule(joined);
    }

    /// The step-size schedule: successes double the step, failures halve it.
    fn step_schedule(&mut self, success: bool) {
        if success {
            self.successes += 1;
            self.failures = 0;
            self.shrinks_without_success = 0;
            if self.successes >= self.settings.successes_to_expand {
                self.scale = (self.scale * 2.0).min(1.0);
                self.successes = 0;
            }
        } else {
            self.failures += 1;
            self.successes = 0;
            if self.failures >= self.failures_to_shrink() {
                self.scale *= 0.5;
                self.failures = 0;
                self.shrinks_without_success += 1;
            }
        }
    }

    /// Proposes up to `n` points (unit cube). Returns the points and one diagnostics record
    /// per point.
    pub fn propose(
        &mut self,
        ctx: &ProposalContext<'_>,
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<(Vec<f64>, serde_json::Value)> {
        let d = self.dim;
        let CycleData {
            mut xs,
            mut ys,
            vars,
            best,
        } = cycle_data(ctx.evaluated, self.cycle_start, ctx.constraints);
        let best_value = ys.iter().copied().reduce(f64::min);
        // The incumbent in the model's scale (the transforms keep the minimum's rank).
        let fmin_model = (self.settings.surrogate.y_transform.apply(&ys).into_iter())
            .fold(f64::INFINITY, f64::min);
        let discrete = ctx.space.is_some_and(|s| s.is_discrete());
        // Every known point repels candidates: evaluated (any cycle, failed too) and pending.
        let mut avoid: Vec<Vec<f64>> = ctx.evaluated.iter().map(|e| e.x.clone()).collect();
        avoid.extend(ctx.pending.iter().cloned());
        let adaptive_budget = ctx.budget.map(|b| b.saturating_sub(self.design_size));
        self.adaptive_budget = adaptive_budget;

        let seed = rng.random::<u64>();
        let fitted = self
            .settings
            .surrogate
            .fit_with_memory_and_noise(&xs, &ys, Some(&vars), seed, &mut self.theta_memory)
            .ok()
            .flatten();
        // One model per constraint, on the cycle's successful trials (no believer values:
        // pending points only repel through the distance criterion).
        let cycle: Vec<Evaluated> = ctx
            .evaluated
            .iter()
            .filter(|e| e.trial >= self.cycle_start)
            .cloned()
            .collect();
        let mut constraint_models = feasibility::ConstraintModels::fit(
            &self.settings.surrogate,
            ctx.constraints,
            &cycle,
            seed,
            &mut self.constraint_memory,
        );
        let mut model = match fitted {
            Some(base) => {
                // Believer values for pending points.
                if ctx.pending.is_empty() {
                    Some(base)
                } else {
                    let mut bx = xs.clone();
                    let mut by = ys.clone();
                    for p in ctx.pending {
                        bx.push(p.clone());
                        by.push(base.model.predict(p));
                    }
                    let refit = self.settings.surrogate.refit_with(&base, &bx, &by).ok();
                    if refit.is_some() {
                        xs = bx;
                        ys = by;
                    }
                    refit.or(Some(base))
                }
            }
            None => None,
        };

        // Whether the model has shown it predicts the objective, for an early late phase
        // (judged once per call, on the model before any believer points).
        let confident = match (&self.settings.late, &model) {
            (Some(l), Some(m)) if l.early_possible(ctx.next_trial, ctx.budget) => l
                .early
                .as_ref()
                .is_some_and(|e| super::late::confident(e, m)),
            _ => false,
        };
        self.late_confident = confident;
        let mut out = Vec::with_capacity(n);
        let mut ws = PredictWorkspace::default();
        for i in 0..n {
            let p = self.probability(adaptive_budget);
            let w = self.settings.weights[self.weight_index % self.settings.weights.len()];
            let center = best.clone().unwrap_or_else(|| vec![0.5; d]);
            // On a discrete space the candidates are valid points, so the model and the
            // distance criterion judge what would be evaluated.
            let cands = ctx.snap_all(self.candidates(&center, p, rng));
            let farthest = model.is_none().then(|| pick_farthest(&cands, &avoid, rng));
            let trial = ctx.next_trial + i as u64;
            // Like the local model, LogEI sees only the objective, on a continuous space.
            let late = (self.settings.late.as_ref()).filter(|l| {
                let early = confident
                    && l.early_possible(trial, ctx.budget)
                    && (l.early.as_ref()).is_some_and(|e| e.wide_weight.is_none_or(|ww| w > ww));
                (l.active(trial, ctx.budget) || early)
                    && !discrete
                    && ctx.constraints.is_empty()
                    && fmin_model.is_finite()
            });
            let mut local_step = None;
            let local_settings = (self.settings.local.as_ref())
                // The local model knows only the objective: a constrained problem keeps the
                // candidate steps, which are scored by predicted feasibility.
                .filter(|ls| {
                    w >= 1.0
                        && !discrete
                        && ctx.constraints.is_empty()
                        && self.scale <= ls.max_step_scale
                        && !late.is_some_and(|l| l.steps == LateSteps::Every)
                });
            if let (Some(ls), Some(b)) = (local_settings, &best) {
                let best_y = best_value.unwrap_or(f64::INFINITY);
                local_step = self.trust_region.propose(
                    ls,
                    &self.settings.surrogate,
                    b,
                    best_y,
                    ctx.evaluated,
                    &avoid,
                    seed ^ (i as u64 + 1),
                );
                if let Some(p) = &local_step {
                    self.trust_region
                        .record(ctx.next_trial + i as u64, best_y, p);
                }
            }
            let mut late_step = None;
            if let (Some(l), Some(m), None) = (late, &model, &local_step) {
                late_step = super::late::propose(l, m, fmin_model, &cands, &center, &avoid, rng);
            }
            let taken = match (&local_step, &late_step) {
                (Some(p), _) => Some((p.x.clone(), p.predicted)),
                (None, Some(p)) => Some((p.x.clone(), p.predicted)),
                (None, None) => None,
            };
            // The candidate step is scored and polished only when neither phase took the step.
            // Scoring and polishing draw nothing from rng, and the one draw without a model
            // (the farthest candidate) was made above, so every run keeps its sequence.
            let (x, predicted) = match taken {
                Some(step) => step,
                None => self.candidate_step(
                    ctx,
                    &cands,
                    model.as_ref(),
                    farthest,
                    w,
                    &avoid,
                    constraint_models.as_mut(),
                    &mut ws,
                ),
            };
            let diag = CandidateDiagnostics {
                correlation: model.as_ref().map(|m| m.model.correlation),
                theta: model.as_ref().map(|m| m.theta.clone()).unwrap_or_default(),
                psi: model.as_ref().map_or(f64::NAN, |m| m.psi),
                weight: w,
                sigma_scale: self.scale,
                probability: p,
                candidates: cands.len(),
                predicted,
                cycle: self.restarts_done,
                local_radius: local_step.as_ref().and(self.trust_region.radius()),
                late_log_ei: late_step.as_ref().map(|p| p.log_ei),
                theta_searched: i == 0 && model.as_ref().is_some_and(|m| m.searched),
            };
            self.weight_index += 1;
            self.proposals += 1;
            self.proposed.push(ctx.next_trial + i as u64);
            avoid.push(x.clone());
            if i + 1 < n {
                if let Some(m) = &model {
                    xs.push(x.clone());
                    ys.push(predicted);
                    if let Ok(r) = self.settings.surrogate.refit_with(m, &xs, &ys) {
                        model = Some(r);
                    } else {
                        xs.pop();
                        ys.pop();
                    }
                }
            }
            out.push((
                x,
                serde_json::to_value(&diag).unwrap_or(serde_json::Value::Null),
            ));
        }
        out
    }

    /// The candidate step of weight `w`: the candidate with the best score (the farthest one,
    /// `farthest`, without a model), polished on the prediction at w = 1, and its prediction.
    #[allow(clippy::too_many_arguments)]
    fn candidate_step(
        &self,
        ctx: &ProposalContext<'_>,
        cands: &[Vec<f64>],
        model: Option<&Surrogate>,
        farthest: Option<usize>,
        w: f64,
        avoid: &[Vec<f64>],
        mut constraint_models: Option<&mut feasibility::ConstraintModels<'_>>,
        ws: &mut PredictWorkspace,
    ) -> (Vec<f64>, f64) {
        let predicted_feasibility = constraint_models.as_mut().map(|c| c.predict(cands));
        let (choice, mut predicted) = match model {
            Some(m) => score_and_pick(
                cands,
                m,
                avoid,
                w,
                self.settings.min_distance,
                predicted_feasibility.as_deref(),
                ws,
            ),
            None => (farthest.unwrap_or(0), f64::NAN),
        };
        let mut x = cands[choice].clone();
        let Some(m) = model.filter(|_| w >= 1.0 && self.settings.polish_steps > 0) else {
            return (x, predicted);
        };
        let constraint_models = constraint_models.as_deref();
        let first = self.scale * self.settings.sigmas.iter().copied().fold(0.0, f64::max);
        // With constraints the descent stays where every model predicts feasibility (a step
        // that leaves it fails and halves), so it stops at the predicted boundary, where
        // constrained optima lie.
        let (px, pv) = polish(
            m,
            x.clone(),
            predicted,
            first,
            self.settings.polish_steps,
            avoid,
            self.settings.min_distance,
            constraint_models,
        );
        if !constraint_models.is_none_or(|c| c.violation_at(&px) == 0.0) {
            // The start was not predicted feasible (no candidate was): kept as drawn.
        } else if ctx.space.is_some_and(|s| s.is_discrete()) {
            // Snapped again, the polished point is kept only if it still stays clear of every
            // known point.
            let px = ctx.snap(px);
            let clear =
                min_distances(std::slice::from_ref(&px), avoid)[0] >= self.settings.min_distance;
            if px != x && clear {
                predicted = m.model.predict(&px);
                x = px;
            }
        } else {
            (x, predicted) = (px, pv);
        }
        (x, predicted)
    }

    fn candidates(&self, center: &[f64], p: f64, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
        let d = self.dim;
        let n_pert = self.settings.perturbed_per_dim * d;
        let n_unif = self.settings.uniform_per_dim * d;
        let mut cands = Vec::with_capacity(n_pert + n_unif);
        let scale = self.scale;
        for _ in 0..n_pert {
            let mut x = center.to_vec();
            let mut moved = false;
            for xj in x.iter_mut() {
                if rng.random::<f64>() < p {
                    let s = self.settings.sigmas[rng.random_range(0..self.settings.sigmas.len())];
                    *xj = (*xj + scale * s * normal(rng)).clamp(0.0, 1.0);
                    moved = true;
                }
            }
            if !moved {
                // DYCORS: at least one coordinate is perturbed.
                let j = rng.random_range(0..d);
                let s = self.settings.sigmas[rng.random_range(0..self.settings.sigmas.len())];
                x[j] = (x[j] + scale * s * normal(rng)).clamp(0.0, 1.0);
            }
            cands.push(x);
        }
        for _ in 0..n_unif {
            cands.push((0..d).map(|_| rng.random::<f64>()).collect());
        }
        cands
    }
}

/// The current cycle's successful trials: points, values, measured noise variances (0 where
/// none was measured) and the best point (by Deb's rules when constrained: the best feasible,
/// else the least violating).
struct CycleData {
    xs: Vec<Vec<f64>>,
    ys: Vec<f64>,
    vars: Vec<f64>,
    best: Option<Vec<f64>>,
}

fn cycle_data(evaluated: &[Evaluated], cycle_start: u64, constraints: &[Constraint]) -> CycleData {
    let mut xs = Vec::new();
    let mut ys = Vec::new();
    let mut vars = Vec::new();
    let mut best: Option<(f64, Vec<f64>)> = None;
    let cycle: Vec<&Evaluated> = evaluated
        .iter()
        .filter(|e| e.trial >= cycle_start)
        .collect();
    for e in &cycle {
        if let Some(y) = e.y {
            xs.push(e.x.clone());
            ys.push(y);
            // A value without a measured variance is taken as exact (the nugget its floor).
            vars.push(e.y_var.unwrap_or(0.0));
            if best.as_ref().is_none_or(|(b, _)| y < *b) {
                best = Some((y, e.x.clone()));
            }
        }
    }
    let best = if constraints.is_empty() {
        best.map(|b| b.1)
    } else {
        let rows: Vec<Evaluated> = cycle.into_iter().cloned().collect();
        feasibility::deb_best(constraints, &rows).map(|e| e.x.clone())
    };
    CycleData { xs, ys, vars, best }
}

/// The candidate minimising `w·V + (1−w)·D` among those not too close to a known point.
/// With constraint predictions, only candidates predicted feasible are scored; when none is,
/// the one with the least predicted violation is taken (docs/design.md, "Constrained
/// search"). Returns its index and its prediction.
fn score_and_pick(
    cands: &[Vec<f64>],
    model: &Surrogate,
    avoid: &[Vec<f64>],
    w: f64,
    min_dist: f64,
    feasible: Option<&[feasibility::Feasibility]>,
    ws: &mut PredictWorkspace,
) -> (usize, f64) {
    let flat: Vec<f64> = cands.iter().flatten().copied().collect();
    let mut v = vec![0.0; cands.len()];
    model.model.predict_batch(&flat, &mut v, None, ws);
    let dist = min_distances(cands, avoid);
    let ok: Vec<usize> = (0..cands.len()).filter(|&i| dist[i] >= min_dist).collect();
    let pool: Vec<usize> = if ok.is_empty() {
        (0..cands.len()).collect()
    } else {
        ok
    };
    let pool = match feasible {
        Some(f) => feasibility::feasible_pool(&pool, f),
        None => pool,
    };
    let (vmin, vmax) = min_max(pool.iter().map(|&i| v[i]));
    let (dmin, dmax) = min_max(pool.iter().map(|&i| dist[i]));
    let scaled = |val: f64, lo: f64, hi: f64| {
        if hi > lo {
            (val - lo) / (hi - lo)
        } else {
            1.0
        }
    };
    let mut best = pool[0];
    let mut best_score = f64::INFINITY;
    for &i in &pool {
        let vs = scaled(v[i], vmin, vmax);
        // Negated distance, min–max scaled: far points score low.
        let ds = if dmax > dmin {
            (dmax - dist[i]) / (dmax - dmin)
        } else {
            1.0
        };
        let s = w * vs + (1.0 - w) * ds;
        if s < best_score {
            best_score = s;
            best = i;
        }
    }
    (best, v[best])
}

/// Projected gradient descent on the prediction from `x` (step halves when it fails); with
/// constraint models, a point predicted infeasible counts as no improvement.
#[allow(clippy::too_many_arguments)]
fn polish(
    m: &Surrogate,
    x: Vec<f64>,
    value: f64,
    step: f64,
    steps: usize,
    avoid: &[Vec<f64>],
    min_dist: f64,
    constraints: Option<&feasibility::ConstraintModels<'_>>,
) -> (Vec<f64>, f64) {
    super::polish::projected_descent(
        x,
        value,
        step,
        steps,
        avoid,
        min_dist,
        |x| m.model.predict_with_gradients(x).dy,
        |x| match constraints {
            Some(c) if c.violation_at(x) > 0.0 => f64::INFINITY,
            _ => m.model.predict(x),
        },
    )
}

/// Without a model (too few points), the candidate farthest from every known point.
fn pick_farthest(cands: &[Vec<f64>], avoid: &[Vec<f64>], rng: &mut ChaCha8Rng) -> usize {
    if avoid.is_empty() {
        return rng.random_range(0..cands.len());
    }
    let mut best = 0;
    let mut best_d = f64::NEG_INFINITY;
    for (i, d) in min_distances(cands, avoid).into_iter().enumerate() {
        if d > best_d {
            best_d = d;
            best = i;
        }
    }
    best
}

fn min_max(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
        (lo.min(v), hi.max(v))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn dycors_probability_schedule() {
        let mut c = Candidate::new(CandidateSettings::default(), 5, 12);
        // k = 1: min(20/5, 1) = 1.
        assert_eq!(c.probability(Some(138)), 1.0);
        c.proposals = 137; // k = 138 = N − n0: the floor min(1, 1/d) = 0.2.
        assert!((c.probability(Some(138)) - 0.2).abs() < 1e-12);
        c.proposals = 9; // k = 10
        let expected = (1.0 - 10f64.ln() / 138f64.ln()).max(0.2);
        assert!((c.probability(Some(138)) - expected).abs() < 1e-12);
        assert_eq!(c.probability(None), 1.0);
        let c = Candidate::new(CandidateSettings::paper(), 10, 50);
        assert_eq!(c.probability(Some(100)), 0.5);
    }

    /// The step schedule's state after each result of `values` (plus `shift`), every one of
    /// them the strategy's own proposal.
    fn schedule_trace(
        settings: CandidateSettings,
        values: &[Option<f64>],
        shift: f64,
    ) -> Vec<(f64, usize, usize, usize)> {
        let mut c = Candidate::new(settings, 2, 6);
        c.proposed = (0..values.len() as u64).collect();
        (values.iter().enumerate())
            .map(|(t, v)| {
                c.observe(t as u64, v.map(|v| v + shift));
                (c.scale, c.successes, c.failures, c.shrinks_without_success)
            })
            .collect()
    }

    #[test]
    fn a_zero_success_tolerance_makes_the_step_schedule_independent_of_the_offset() {
        // A run that improves by 1/64 at every third result and fails in between. The values
        // and 1e4 plus them are exact in binary, so a shifted run sees the same differences.
        let values: Vec<Option<f64>> = (0..60)
            .map(|k| match k % 3 {
                0 => Some(1.0 - (k / 3) as f64 / 64.0),
                1 => Some(2.0),
                _ => None,
            })
            .collect();
        let zero = || CandidateSettings {
            success_tolerance: 0.0,
            ..CandidateSettings::default()
        };
        let plain = schedule_trace(zero(), &values, 0.0);
        for shift in [1e4, -1e4, 1024.0] {
            assert_eq!(
                schedule_trace(zero(), &values, shift),
                plain,
                "offset {shift}"
            );
        }
        // Every new best is a success: the scale never halves, however small the step.
        assert!(plain.iter().all(|s| s.0 == 1.0 && s.3 == 0));
        // Regis & Shoemaker's relative rule (both presets) counts the same improvements as
        // successes near zero, and as failures once 1e4 is added (1e-3·|best| ≈ 10 > 1/64).
        for settings in [CandidateSettings::default(), CandidateSettings::paper()] {
            let near_zero = schedule_trace(settings.clone(), &values, 0.0);
            assert!(near_zero.iter().all(|s| s.3 == 0));
            let shifted = schedule_trace(settings, &values, 1e4);
            assert!(shifted.last().is_some_and(|s| s.0 < 1.0 && s.3 > 0));
        }
    }

    #[test]
    fn step_schedule_doubles_halves_and_asks_for_restart() {
        // The paper's schedule: max(5, d) failures, restart after 5 halvings.
        let mut c = Candidate::new(CandidateSettings::paper(), 2, 6);
        c.observe(0, Some(10.0));
        c.proposed = (1..200).collect();
        c.scale = 0.25;
        // Three successes double the scale.
        c.observe(1, Some(9.0));
        c.observe(2, Some(8.0));
        c.observe(3, Some(7.0));
        assert_eq!(c.scale, 0.5);
        // An improvement below 1e-3·|best| is a failure; max(5, d) = 5 failures halve.
        for t in 4..9 {
            c.observe(t, Some(7.0 - 1e-5));
        }
        assert_eq!(c.scale, 0.25);
        for t in 9..29 {
            c.observe(t, None);
        }
        assert_eq!(c.shrinks_without_success, 5);
        assert!(c.wants_restart());
        c.restart(100);
        assert!(!c.wants_restart());
        assert_eq!(c.scale, 1.0);
        assert_eq!(c.cycle_best, None);
        // The default: 12 failures at the wide scales 1 and 1/2, then max(7, d) per
        // halving, restart after 4 halvings: 12 + 12 + 7 + 7 = 38 failures.
        let mut c = Candidate::new(CandidateSettings::default(), 2, 6);
        c.proposed = (0..200).collect();
        c.observe(0, Some(1.0));
        let mut t = 1;
        let mut fail = |c: &mut Candidate, k: u64| {
            for _ in 0..k {
                c.observe(t, None);
                t += 1;
            }
        };
        fail(&mut c, 11);
        assert_eq!(c.scale, 1.0);
        fail(&mut c, 1);
        assert_eq!(c.scale, 0.5);
        fail(&mut c, 12);
        assert_eq!(c.scale, 0.25);
        fail(&mut c, 13);
        assert_eq!((c.scale, c.wants_restart()), (0.125, false));
        fail(&mut c, 1);
        assert_eq!((c.scale, c.wants_restart()), (0.0625, true));
        // A new cycle starts at the full step with the longer tolerance again.
        c.restart(100);
        c.proposed = (100..200).collect();
        c.observe(100, Some(1.0));
        for t in 101..112 {
            c.observe(t, None);
        }
        assert_eq!(c.scale, 1.0);
        c.observe(112, None);
        assert_eq!(c.scale, 0.5);
        // In a 30-evaluation run (24 adaptive) the wide scales get the usual 7 failures.
        let mut c = Candidate::new(CandidateSettings::default(), 2, 6);
        c.adaptive_budget = Some(24);
        c.proposed = (0..100).collect();
        c.observe(0, Some(1.0));
        for t in 1..8 {
            c.observe(t, None);
        }
        assert_eq!(c.scale, 0.5);
    }

    #[test]
    fn polish_lowers_the_prediction_and_keeps_away_from_known_points() {
        let x: Vec<Vec<f64>> = (0..30)
            .map(|i| vec![(i as f64 * 0.37) % 1.0, (i as f64 * 0.61) % 1.0])
            .collect();
        let y: Vec<f64> = x
            .iter()
            .map(|r| (r[0] - 0.3).powi(2) + (r[1] - 0.6).powi(2))
            .collect();
        // No capping: (0.8, 0.1) lies above the median, where a capped model is flat.
        let settings = SurrogateSettings {
            y_transform: super::super::surrogate::YTransform::None,
            ..SurrogateSettings::default()
        };
        let m = settings.fit(&x, &y, 1).unwrap().unwrap();
        let start = vec![0.8, 0.1];
        let v0 = m.model.predict(&start);
        let (p, v) = polish(&m, start, v0, 0.2, 20, &x, 1e-3, None);
        assert!(v < v0 && (v - m.model.predict(&p)).abs() < 1e-12);
        assert!(p.iter().all(|c| (0.0..=1.0).contains(c)));
        assert!(crate::strategy::distance::min_distance(&p, &x) >= 1e-3);
        assert!(
            (p[0] - 0.3).abs() < 0.1 && (p[1] - 0.6).abs() < 0.1,
            "{p:?}"
        );
    }

    /// Runs the strategy on a 2-d quadratic (minimum 5 at (0.3, 0.7), an offset like
    /// COCO/BBOB's) for `budget` evaluations after a 6-point design; returns the best gap.
    fn gap_on_quadratic(settings: CandidateSettings, budget: usize) -> f64 {
        run_on_quadratic(settings, budget).0
    }

    /// [`gap_on_quadratic`] and each adaptive step's diagnostics, by trial.
    fn run_on_quadratic(
        settings: CandidateSettings,
        budget: usize,
    ) -> (f64, Vec<(u64, CandidateDiagnostics)>) {
        let f = |x: &[f64]| 5.0 + (x[0] - 0.3).powi(2) + 3.0 * (x[1] - 0.7).powi(2);
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let mut evaluated: Vec<Evaluated> = (0..6)
            .map(|i| {
                let x = vec![rng.random::<f64>(), rng.random::<f64>()];
                Evaluated {
                    trial: i,
                    y: Some(f(&x)),
                    x,
                    g: Vec::new(),
                    y_var: None,
                }
            })
            .collect();
        let mut c = Candidate::new(settings, 2, 6);
        for e in &evaluated {
            c.observe(e.trial, e.y);
        }
        let mut diags = Vec::new();
        while evaluated.len() < budget {
            let ctx = ProposalContext {
                dim: 2,
                evaluated: &evaluated,
                pending: &[],
                next_trial: evaluated.len() as u64,
                remaining: Some(budget - evaluated.len()),
                budget: Some(budget),
                space: None,
                constraints: &[],
            };
            let (x, diag) = c.propose(&ctx, 1, &mut rng).remove(0);
            let trial = evaluated.len() as u64;
            diags.push((trial, serde_json::from_value(diag).unwrap()));
            let y = Some(f(&x));
            c.observe(trial, y);
            evaluated.push(Evaluated {
                trial,
                x,
                y,
                g: Vec::new(),
                y_var: None,
            });
        }
        let gap = evaluated
            .iter()
            .filter_map(|e| e.y)
            .fold(f64::INFINITY, f64::min)
            - 5.0;
        (gap, diags)
    }

    /// From the phase's start on, every step is either a local-phase step or a LogEI step
    /// (never a candidate step), before the early start's floor none is a LogEI step, and
    /// between the two the model of this quadratic predicts its points, so LogEI starts early;
    /// and the run still reaches the local phase's precision. Without the early start, no LogEI
    /// step comes before `start`.
    #[test]
    fn the_late_phase_takes_every_step_the_local_phase_leaves() {
        let budget = 60;
        let (gap, diags) = run_on_quadratic(CandidateSettings::default(), budget);
        let late_settings = LateSettings::default();
        let start = (late_settings.start * budget as f64).ceil() as u64;
        let floor = (late_settings.early.as_ref().unwrap().floor * budget as f64).ceil() as u64;
        let (mut late, mut local, mut early) = (0, 0, 0);
        for (trial, d) in &diags {
            if *trial < floor {
                assert_eq!(d.late_log_ei, None, "trial {trial}");
            } else if *trial < start {
                early += d.late_log_ei.is_some() as usize;
            } else {
                assert!(
                    d.late_log_ei.is_some() != d.local_radius.is_some(),
                    "trial {trial}: {d:?}"
                );
                late += d.late_log_ei.is_some() as usize;
                local += d.local_radius.is_some() as usize;
            }
        }
        assert!(late > 3, "{late} LogEI steps, {local} local steps");
        assert!(early > 3, "{early} early LogEI steps");
        assert!(gap < 1e-8, "{gap:e}");
        let fixed = CandidateSettings {
            late: Some(LateSettings {
                early: None,
                ..LateSettings::default()
            }),
            ..CandidateSettings::default()
        };
        let (gap, diags) = run_on_quadratic(fixed, budget);
        assert!(diags
            .iter()
            .all(|(t, d)| *t >= start || d.late_log_ei.is_none()));
        assert!(gap < 1e-8, "{gap:e}");
        let (_, diags) = run_on_quadratic(
            CandidateSettings {
                late: None,
                ..CandidateSettings::default()
            },
            budget,
        );
        assert!(diags.iter().all(|(_, d)| d.late_log_ei.is_none()));
        assert_eq!(CandidateSettings::paper().late, None);
    }

    /// A collapsed step schedule asks for a restart before the late phase, not in it (nor in
    /// its early start while the model is confident).
    #[test]
    fn the_late_phase_holds_restarts() {
        let mut c = Candidate::new(CandidateSettings::default(), 2, 6);
        c.adaptive_budget = Some(94);
        c.shrinks_without_success = c.settings.shrinks_to_restart;
        // The phase starts at trial `start·100` of this 100-evaluation run.
        let first = (LateSettings::default().start * 100.0).ceil() as u64;
        c.proposed = (6..first - 1).collect();
        assert!(
            c.wants_restart(),
            "the next trial {} is before the phase",
            first - 1
        );
        c.proposed.push(first - 1);
        assert!(
            !c.wants_restart(),
            "the next trial {first} is in the late phase"
        );
        // Before the phase, a model that predicted its latest sites (the early start) holds
        // them too, from the early start's floor on only.
        c.proposed = (6..40).collect();
        assert!(c.wants_restart(), "not confident");
        c.late_confident = true;
        assert!(
            !c.wants_restart(),
            "confident, trial 40 is past the floor 30"
        );
        c.proposed = (6..20).collect();
        assert!(
            c.wants_restart(),
            "confident, but trial 20 is before the floor"
        );
        c.settings.late = None;
        assert!(c.wants_restart());
    }

    /// The candidate steps keep 1e-3 from known points, which bounds their precision on a
    /// smooth basin (a gap of order 1e-6 at best); the local phase goes far below it.
    #[test]
    fn the_local_phase_reaches_precision_the_candidate_steps_cannot() {
        // Both without the late phase, whose LogEI steps reach that precision too.
        let without = gap_on_quadratic(
            CandidateSettings {
                local: None,
                late: None,
                ..CandidateSettings::default()
            },
            60,
        );
        let with = gap_on_quadratic(
            CandidateSettings {
                late: None,
                ..CandidateSettings::default()
            },
            60,
        );
        assert!(with < 1e-8, "with the local phase: {with:e}");
        assert!(with < 1e-2 * without, "{with:e} vs {without:e}");
        assert_eq!(CandidateSettings::paper().local, None);
    }

    #[test]
    fn candidates_stay_in_the_cube_and_move_at_least_one_coordinate() {
        let c = Candidate::new(CandidateSettings::default(), 3, 8);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let center = [0.99, 0.01, 0.5];
        let cands = c.candidates(&center, 0.0, &mut rng);
        assert_eq!(cands.len(), 3 * c.settings.perturbed_per_dim);
        for x in &cands {
            assert!(x.iter().all(|v| (0.0..=1.0).contains(v)));
            let moved = x.iter().zip(&center).filter(|(a, b)| a != b).count();
            assert_eq!(moved, 1, "P = 0 still perturbs exactly one coordinate");
        }
    }
}
