//! The paper's genetic-algorithm baseline (Pan & Das §IV, Table 2): MATLAB's `ga` with its
//! default operators, population 10, 15 generations (150 evaluations), 2 elites, crossover
//! fraction 0.8, as an ask/tell strategy in the unit cube.
//!
//! One generation, following the MATLAB Global Optimization Toolbox documentation ("How the
//! Genetic Algorithm Works", and the reference pages of `fitscalingrank`,
//! `selectionstochunif`, `crossoverscattered` and `mutationgaussian`):
//!
//! 1. **Rank scaling** (`fitscalingrank`): the member of rank `r` (1 = best score) gets the
//!    expectation `1/√r`, scaled so the expectations sum to the number of parents needed.
//! 2. **Stochastic-uniform selection** (`selectionstochunif`): lay the expectations out on a
//!    line of length 1, step along it with equal steps `1/nParents` from a uniformly random
//!    start in the first step; each step picks the member whose section it lands in. The picks
//!    are then shuffled (as MATLAB does, so that pairing does not follow rank order).
//! 3. **Children**: `EliteCount` elites (the best members, copied unchanged); of the remaining
//!    `P − E`, `round(CrossoverFraction·(P − E))` crossover children and the rest mutation
//!    children. With the defaults: 2 elites, `round(0.8·8) = 6` crossover, 2 mutation, so
//!    `nParents = 2·6 + 2 = 14`.
//! 4. **Scattered crossover** (`crossoverscattered`): each coordinate comes from the first or
//!    the second parent with probability ½ (a random binary mask).
//! 5. **Gaussian mutation** (`mutationgaussian`, Scale 1, Shrink 1): add `N(0, σ_k²)` to each
//!    coordinate with `σ_k = Scale·(1 − Shrink·g/G)·range_k`; in the unit cube `range_k = 1`.
//!    Children are clipped to `[0, 1]` so bounds are respected. (MATLAB itself switches to
//!    `mutationadaptfeasible` when a problem has bounds; the paper names no mutation function,
//!    and docs/design.md asks for the shrinking Gaussian, so we keep `mutationgaussian` and clip.)
//!
//! The initial population is uniform in the cube (MATLAB's default creation,
//! `gacreationuniform`) unless the caller supplies one (e.g. an SLHD); a partial initial
//! population is completed with uniform points, as MATLAB does with a partial
//! `InitialPopulationMatrix`.
//!
//! Counting: the paper runs "10 populations for 15 generations (so that the total number of
//! function evaluations is 150)", so the initial population is generation 0 of 15 and every
//! member of every generation, elites included, is evaluated: exactly `P·G` evaluations. For a
//! stochastic objective that also gives each elite a fresh sample; its new score replaces the
//! old. The mutation schedule uses `g` = the index of the generation being bred (1..G−1) over
//! `G`, so σ shrinks from 14/15 to 1/15 and never reaches zero.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use serde_json::json;

use super::ProposalContext;
use crate::sampling::{shuffle, standard_normal};

/// The GA's settings; the defaults are MATLAB `ga`'s as the paper uses them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GaSettings {
    /// Members per generation (MATLAB `PopulationSize`; paper: 10).
    pub population_size: usize,
    /// Generations including the initial population (paper: 15, so 150 evaluations).
    pub generations: usize,
    /// Best members copied unchanged into the next generation (MATLAB `EliteCount`; paper: 2).
    pub elite_count: usize,
    /// Share of the non-elite children made by crossover (MATLAB `CrossoverFraction`; 0.8).
    pub crossover_fraction: f64,
    /// `mutationgaussian` Scale: σ at generation 0, as a fraction of the range (1).
    pub mutation_scale: f64,
    /// `mutationgaussian` Shrink: how far σ shrinks by the last generation, in [0, 1] (1).
    pub mutation_shrink: f64,
}

impl Default for GaSettings {
    fn default() -> Self {
        GaSettings {
            population_size: 10,
            generations: 15,
            elite_count: 2,
            crossover_fraction: 0.8,
            mutation_scale: 1.0,
            mutation_shrink: 1.0,
        }
    }
}

/// Invalid GA settings or initial population.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum GaError {
    #[error("ga.population_size must be at least 1, found 0")]
    ZeroPopulation,
    #[error("ga.generations must be at least 1, found 0")]
    ZeroGenerations,
    #[error("ga.elite_count must be at most population_size = {population}, found {elite}")]
    TooManyElites { elite: usize, population: usize },
    #[error("ga.crossover_fraction must be in [0, 1], found {0}")]
    CrossoverFraction(f64),
    #[error("ga.mutation_scale must be finite and >= 0, found {0}")]
    MutationScale(f64),
    #[error("ga.mutation_shrink must be in [0, 1], found {0}")]
    MutationShrink(f64),
    #[error("the GA needs at least one input, found dim = 0")]
    NoInputs,
    #[error("initial population has {found} points, more than population_size = {population}")]
    TooManyInitial { found: usize, population: usize },
    #[error("initial population point {index} has {found} values, the problem has {expected}")]
    InitialLength {
        index: usize,
        found: usize,
        expected: usize,
    },
    #[error(
        "initial population point {index}: x[{coord}] = {value} is not in the unit cube [0, 1]"
    )]
    InitialOutside {
        index: usize,
        coord: usize,
        value: f64,
    },
}

impl GaSettings {
    /// Checks every setting; the optimizer calls this when it reads a configuration.
    pub fn validate(&self) -> Result<(), GaError> {
        if self.population_size == 0 {
            return Err(GaError::ZeroPopulation);
        }
        if self.generations == 0 {
            return Err(GaError::ZeroGenerations);
        }
        if self.elite_count > self.population_size {
            return Err(GaError::TooManyElites {
                elite: self.elite_count,
                population: self.population_size,
            });
        }
        if !(0.0..=1.0).contains(&self.crossover_fraction) {
            return Err(GaError::CrossoverFraction(self.crossover_fraction));
        }
        if !(self.mutation_scale.is_finite() && self.mutation_scale >= 0.0) {
            return Err(GaError::MutationScale(self.mutation_scale));
        }
        if !(0.0..=1.0).contains(&self.mutation_shrink) {
            return Err(GaError::MutationShrink(self.mutation_shrink));
        }
        Ok(())
    }

    /// Children per generation `(elites, crossover, mutation)`; out-of-range settings are
    /// clamped here so that an unvalidated [`Ga`] still never panics.
    pub fn child_counts(&self) -> (usize, usize, usize) {
        let pop = self.population_size;
        let elites = self.elite_count.min(pop);
        let rest = pop - elites;
        let cf = if self.crossover_fraction.is_nan() {
            0.0
        } else {
            self.crossover_fraction.clamp(0.0, 1.0)
        };
        // f64::round rounds halves away from zero, as MATLAB's round does.
        let xover = ((cf * rest as f64).round() as usize).min(rest);
        (elites, xover, rest - xover)
    }

    /// Parents selected per generation: two per crossover child, one per mutation child.
    pub fn parents_needed(&self) -> usize {
        let (_, xover, mutate) = self.child_counts();
        2 * xover + mutate
    }

    /// The mutation σ (unit-cube units) used to breed generation `g` (0-based):
    /// `Scale·(1 − Shrink·g/G)`, never negative.
    pub fn mutation_sigma(&self, g: usize) -> f64 {
        let gens = self.generations.max(1) as f64;
        (self.mutation_scale * (1.0 - self.mutation_shrink * g as f64 / gens)).max(0.0)
    }
}

/// A member's score as told. (An enum rather than `Option<Option<f64>>`, which JSON cannot
/// round-trip: `Some(None)` and `None` both become `null`.)
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
enum Score {
    Pending,
    Failed,
    Value(f64),
}

impl Score {
    /// The value used for ranking: failures (and anything not told) rank last.
    fn key(self) -> f64 {
        match self {
            Score::Value(v) => v,
            Score::Failed | Score::Pending => f64::INFINITY,
        }
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct Member {
    x: Vec<f64>,
    /// The trial number it was handed out as (None: not yet proposed).
    trial: Option<u64>,
    score: Score,
    /// The summed constraint violation of its result (0: feasible or unconstrained).
    #[serde(default)]
    violation: f64,
}

/// The GA as an ask/tell strategy. The whole state is plain data, so it goes into a
/// checkpoint; together with the caller's generator it resumes bit for bit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Ga {
    settings: GaSettings,
    dim: usize,
    /// 0-based index of the current generation.
    generation: usize,
    /// The current generation (empty until the first `propose` creates it).
    members: Vec<Member>,
    /// Caller-supplied initial points, used when generation 0 is created.
    initial: Vec<Vec<f64>>,
    /// The best value told so far and its point.
    best: Option<(Vec<f64>, f64)>,
}

impl Ga {
    /// A GA that will start from a uniform random population.
    ///
    /// The settings are not checked here (call [`GaSettings::validate`] or use
    /// [`Ga::try_new`]); out-of-range values are clamped so nothing panics.
    pub fn new(settings: GaSettings, dim: usize) -> Ga {
        Ga {
            settings,
            dim,
            generation: 0,
            members: Vec::new(),
            initial: Vec::new(),
            best: None,
        }
    }

    /// [`Ga::new`] with the settings and the dimension checked.
    pub fn try_new(settings: GaSettings, dim: usize) -> Result<Ga, GaError> {
        settings.validate()?;
        if dim == 0 {
            return Err(GaError::NoInputs);
        }
        Ok(Ga::new(settings, dim))
    }

    /// A GA whose generation 0 starts with the given unit-cube points (e.g. an SLHD); if there
    /// are fewer than `population_size`, the rest are uniform random.
    pub fn with_initial_population(
        settings: GaSettings,
        dim: usize,
        population: Vec<Vec<f64>>,
    ) -> Result<Ga, GaError> {
        let mut ga = Ga::try_new(settings, dim)?;
        if population.len() > ga.settings.population_size {
            return Err(GaError::TooManyInitial {
                found: population.len(),
                population: ga.settings.population_size,
            });
        }
        for (index, x) in population.iter().enumerate() {
            if x.len() != dim {
                return Err(GaError::InitialLength {
                    index,
                    found: x.len(),
                    expected: dim,
                });
            }
            if let Some((coord, &value)) = x
                .iter()
                .enumerate()
                .find(|(_, v)| !(0.0..=1.0).contains(*v))
            {
                return Err(GaError::InitialOutside {
                    index,
                    coord,
                    value,
                });
            }
        }
        ga.initial = population;
        Ok(ga)
    }

    pub fn settings(&self) -> &GaSettings {
        &self.settings
    }

    /// Up to `n` points of the current generation that have not been handed out yet (at most
    /// `ctx.remaining` when the budget is bounded). Point `i` becomes trial
    /// `ctx.next_trial + i`.
    ///
    /// Generation 0 is created at the first call; a fully scored generation is bred into the
    /// next at the call after its last result. While some of the generation's points are still
    /// out, the GA cannot breed and returns fewer points, possibly none; after the last
    /// generation it returns none.
    pub fn propose(
        &mut self,
        ctx: &ProposalContext,
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f64>> {
        let cap = n.min(ctx.remaining.unwrap_or(usize::MAX));
        // Nothing is created or bred for a request of zero points, so that how often the
        // caller polls does not change when the generator is used.
        if cap == 0 || self.is_done() {
            return Vec::new();
        }
        if self.members.is_empty() {
            self.create_initial(rng);
        } else if self.generation_scored() {
            self.breed(rng);
        }
        let mut out: Vec<Vec<f64>> = Vec::new();
        let discrete = ctx.space.filter(|s| s.is_discrete());
        for m in self.members.iter_mut().filter(|m| m.trial.is_none()) {
            if out.len() == cap {
                break;
            }
            if let Some(space) = discrete {
                // A member is a valid point; one that rounding made equal to a known point is
                // drawn again, uniformly (the member's genome is the point evaluated).
                let taken = |x: &Vec<f64>, out: &[Vec<f64>]| {
                    ctx.evaluated.iter().any(|e| &e.x == x)
                        || ctx.pending.contains(x)
                        || out.contains(x)
                };
                let mut x = space.snap(&m.x);
                for _ in 0..100 {
                    if !taken(&x, &out) {
                        break;
                    }
                    let u: Vec<f64> = (0..self.dim).map(|_| rng.random::<f64>()).collect();
                    x = space.snap(&u);
                }
                m.x = x;
            }
            m.trial = Some(ctx.next_trial + out.len() as u64);
            out.push(m.x.clone());
        }
        out
    }

    /// Records the result of a trial this GA handed out in the current generation; anything
    /// else (warm-start points, another strategy's trials, a repeated result) is ignored.
    /// `None` or a non-finite value is a failure and ranks last.
    pub fn observe(&mut self, trial: u64, y: Option<f64>) {
        self.observe_constrained(trial, y, 0.0);
    }

    /// [`Ga::observe`] for a constrained problem: `violation` is the result's summed
    /// constraint violation. Members are ranked by Deb's feasibility rules
    /// (`feasibility::merit`), and the best is the best feasible result.
    pub fn observe_constrained(&mut self, trial: u64, y: Option<f64>, violation: f64) {
        let Some(m) = self
            .members
            .iter_mut()
            .find(|m| m.trial == Some(trial) && m.score == Score::Pending)
        else {
            return;
        };
        m.score = match y {
            Some(v) if v.is_finite() => Score::Value(v),
            _ => Score::Failed,
        };
        m.violation = if violation.is_finite() {
            violation
        } else {
            0.0
        };
        if m.violation > 0.0 {
            return;
        }
        if let Score::Value(v) = m.score {
            if self.best.as_ref().is_none_or(|(_, b)| v < *b) {
                self.best = Some((m.x.clone(), v));
            }
        }
    }

    /// 0-based index of the current generation (0 = the initial population).
    pub fn generation(&self) -> usize {
        self.generation
    }

    /// The lowest value told so far and its unit-cube point. For a noisy objective this is the
    /// luckiest sample, not a mean.
    pub fn best(&self) -> Option<(Vec<f64>, f64)> {
        self.best.clone()
    }

    /// True once the last generation is completely scored (or the settings allow no
    /// evaluations at all).
    pub fn is_done(&self) -> bool {
        let s = &self.settings;
        s.population_size == 0
            || s.generations == 0
            || (self.generation + 1 >= s.generations
                && !self.members.is_empty()
                && self.generation_scored())
    }

    /// Generation, progress, best, mean score of the generation and the mutation σ that bred it.
    pub fn diagnostics(&self) -> serde_json::Value {
        let values: Vec<f64> = self
            .members
            .iter()
            .filter_map(|m| match m.score {
                Score::Value(v) => Some(v),
                _ => None,
            })
            .collect();
        let mean = if values.is_empty() {
            None
        } else {
            Some(values.iter().sum::<f64>() / values.len() as f64)
        };
        let failed = self
            .members
            .iter()
            .filter(|m| m.score == Score::Failed)
            .count();
        json!({
            "generation": self.generation,
            "generations": self.settings.generations,
            "population": self.members.len(),
            "handed_out": self.members.iter().filter(|m| m.trial.is_some()).count(),
            "told": self.members.iter().filter(|m| m.score != Score::Pending).count(),
            "failed": failed,
            "mean_score": mean,
            "best": self.best.as_ref().map(|(x, y)| json!({"x": x, "y": y})),
            "mutation_sigma": if self.generation == 0 {
                None
            } else {
                Some(self.settings.mutation_sigma(self.generation))
            },
            "done": self.is_done(),
        })
    }

    fn generation_scored(&self) -> bool {
        self.members.iter().all(|m| m.score != Score::Pending)
    }

    fn create_initial(&mut self, rng: &mut ChaCha8Rng) {
        let mut pop: Vec<Vec<f64>> = std::mem::take(&mut self.initial);
        pop.truncate(self.settings.population_size);
        while pop.len() < self.settings.population_size {
            pop.push((0..self.dim).map(|_| rng.random::<f64>()).collect());
        }
        self.members = pop.into_iter().map(new_member).collect();
    }

    /// Breeds the next generation from the fully scored current one.
    fn breed(&mut self, rng: &mut ChaCha8Rng) {
        let scores: Vec<f64> = match self.members.iter().any(|m| m.violation > 0.0) {
            false => self.members.iter().map(|m| m.score.key()).collect(),
            // Deb's rules: feasible by value, then infeasible by violation.
            true => {
                let told: Vec<(Option<f64>, f64)> = self
                    .members
                    .iter()
                    .map(|m| match m.score {
                        Score::Value(v) => (Some(v), m.violation),
                        _ => (None, 0.0),
                    })
                    .collect();
                super::feasibility::merit(&told)
                    .into_iter()
                    .map(|v| v.unwrap_or(f64::INFINITY))
                    .collect()
            }
        };
        let order = rank_order(&scores);
        let (elites, xover, _mutate) = self.settings.child_counts();
        let n_parents = self.settings.parents_needed();
        let expectation = rank_scaling(&scores, n_parents);
        let mut parents = stochastic_uniform(&expectation, n_parents, rng);
        shuffle(&mut parents, rng);

        let pop = &self.members;
        let mut next: Vec<Vec<f64>> = Vec::with_capacity(self.settings.population_size);
        next.extend(order.iter().take(elites).map(|&i| pop[i].x.clone()));
        for pair in parents[..2 * xover].chunks_exact(2) {
            let (a, b) = (&pop[pair[0]].x, &pop[pair[1]].x);
            next.push(
                a.iter()
                    .zip(b)
                    .map(|(&u, &v)| if rng.random::<f64>() < 0.5 { u } else { v })
                    .collect(),
            );
        }
        let g = self.generation + 1;
        let sigma = self.settings.mutation_sigma(g);
        for &p in &parents[2 * xover..] {
            next.push(
                pop[p]
                    .x
                    .iter()
                    .map(|&v| (v + sigma * standard_normal(rng)).clamp(0.0, 1.0))
                    .collect(),
            );
        }
        self.members = next.into_iter().map(new_member).collect();
        self.generation = g;
    }
}

fn new_member(x: Vec<f64>) -> Member {
    Member {
        x,
        trial: None,
        score: Score::Pending,
        violation: 0.0,
    }
}

/// Member indices from best to worst score. Non-finite scores (failures) count as `+∞`; the
/// sort is stable, so ties keep member order and the ranking does not depend on the order in
/// which results arrived.
pub fn rank_order(scores: &[f64]) -> Vec<usize> {
    let key = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| key(scores[a]).total_cmp(&key(scores[b])));
    order
}

/// MATLAB `fitscalingrank`: the member of rank `r` (1 = best) gets expectation `1/√r`, scaled
/// so the expectations sum to `n_parents`. Returned per member (same order as `scores`).
pub fn rank_scaling(scores: &[f64], n_parents: usize) -> Vec<f64> {
    let order = rank_order(scores);
    let mut e = vec![0.0; scores.len()];
    for (r, &i) in order.iter().enumerate() {
        e[i] = 1.0 / ((r + 1) as f64).sqrt();
    }
    let total: f64 = e.iter().sum();
    if total > 0.0 {
        let f = n_parents as f64 / total;
        e.iter_mut().for_each(|v| *v *= f);
    }
    e
}

/// MATLAB `selectionstochunif` (stochastic universal sampling): `n_parents` equally spaced
/// pointers, the first uniform in `[0, 1/n_parents)`, on the wheel of cumulative normalised
/// expectations; each pointer selects the member whose section it falls in. Member `i` is
/// selected `⌊e_i⌋` or `⌈e_i⌉` times when the expectations sum to `n_parents`. Parents come out
/// in member order; the caller shuffles them.
pub fn stochastic_uniform(
    expectation: &[f64],
    n_parents: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<usize> {
    let total: f64 = expectation.iter().map(|e| e.max(0.0)).sum();
    if n_parents == 0 || expectation.is_empty() || !(total > 0.0 && total.is_finite()) {
        return Vec::new();
    }
    // Normalising by the actual sum (MATLAB divides by nParents, equal in exact arithmetic)
    // keeps the wheel's end at 1 whatever the rounding.
    let mut acc = 0.0;
    let wheel: Vec<f64> = expectation
        .iter()
        .map(|e| {
            acc += e.max(0.0);
            acc / total
        })
        .collect();
    let step = 1.0 / n_parents as f64;
    let mut position = rng.random::<f64>() * step;
    let mut j = 0;
    let last = wheel.len() - 1;
    let mut parents = Vec::with_capacity(n_parents);
    for _ in 0..n_parents {
        while j < last && position >= wheel[j] {
            j += 1;
        }
        parents.push(j);
        position += step;
    }
    parents
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    fn ctx(dim: usize, next_trial: u64) -> ProposalContext<'static> {
        ProposalContext {
            dim,
            evaluated: &[],
            pending: &[],
            next_trial,
            remaining: None,
            budget: None,
            space: None,
            constraints: &[],
        }
    }

    fn sphere(x: &[f64]) -> f64 {
        x.iter().map(|v| (v - 0.3) * (v - 0.3)).sum()
    }

    fn rastrigin(x: &[f64]) -> f64 {
        x.iter()
            .map(|u| {
                let v = -5.12 + 10.24 * u;
                v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos() + 10.0
            })
            .sum()
    }

    /// Runs a GA to the end asking `batch` at a time; returns every proposal and the best of
    /// generation 0.
    fn run(
        ga: &mut Ga,
        f: fn(&[f64]) -> f64,
        batch: usize,
        r: &mut ChaCha8Rng,
    ) -> (Vec<Vec<f64>>, f64) {
        let dim = ga.dim;
        let mut all = Vec::new();
        let mut trial = 0u64;
        let mut gen0_best = f64::INFINITY;
        loop {
            let pts = ga.propose(&ctx(dim, trial), batch, r);
            if pts.is_empty() {
                break;
            }
            for (i, x) in pts.iter().enumerate() {
                let y = f(x);
                if ga.generation() == 0 {
                    gen0_best = gen0_best.min(y);
                }
                ga.observe(trial + i as u64, Some(y));
            }
            trial += pts.len() as u64;
            all.extend(pts);
        }
        (all, gen0_best)
    }

    #[test]
    fn defaults_follow_matlab_and_the_paper() {
        let s = GaSettings::default();
        assert_eq!(s.child_counts(), (2, 6, 2));
        assert_eq!(s.parents_needed(), 14);
        assert!(s.validate().is_ok());
        assert!((s.mutation_sigma(0) - 1.0).abs() < 1e-15);
        assert!((s.mutation_sigma(14) - 1.0 / 15.0).abs() < 1e-15);
        let parsed: GaSettings = serde_json::from_str(r#"{"elite_count": 1}"#).unwrap();
        assert_eq!(parsed.elite_count, 1);
        assert_eq!(parsed.population_size, 10);
    }

    #[test]
    fn exactly_150_proposals_in_15_generations() {
        for batch in [10, 100, 3, 1] {
            let mut ga = Ga::new(GaSettings::default(), 5);
            let (all, _) = run(&mut ga, sphere, batch, &mut rng(1));
            assert_eq!(all.len(), 150, "batch {batch}");
            assert_eq!(ga.generation(), 14);
            assert!(ga.is_done());
            assert!(all
                .iter()
                .all(|x| x.len() == 5 && x.iter().all(|v| (0.0..=1.0).contains(v))));
            assert!(ga.propose(&ctx(5, 150), 10, &mut rng(2)).is_empty());
        }
    }

    #[test]
    fn whole_generation_at_once_then_nothing_until_scored() {
        let mut ga = Ga::new(GaSettings::default(), 2);
        let mut r = rng(3);
        let a = ga.propose(&ctx(2, 0), 4, &mut r);
        assert_eq!(a.len(), 4);
        let b = ga.propose(&ctx(2, 4), 20, &mut r);
        assert_eq!(b.len(), 6);
        assert!(ga.propose(&ctx(2, 10), 10, &mut r).is_empty());
        for t in 0..9 {
            ga.observe(t, Some(t as f64));
        }
        // Unknown trials (e.g. warm-start points) are ignored.
        ga.observe(1000, Some(-1.0));
        assert!(ga.propose(&ctx(2, 10), 10, &mut r).is_empty());
        assert_eq!(ga.generation(), 0);
        ga.observe(9, None);
        let next = ga.propose(&ctx(2, 10), 10, &mut r);
        assert_eq!(next.len(), 10);
        assert_eq!(ga.generation(), 1);
        assert_eq!(ga.best().unwrap().1, 0.0);
        // The budget caps what is handed out.
        let mut ga = Ga::new(GaSettings::default(), 2);
        let c = ProposalContext {
            remaining: Some(3),
            ..ctx(2, 0)
        };
        assert_eq!(ga.propose(&c, 10, &mut r).len(), 3);
    }

    #[test]
    fn elites_are_carried_over_unchanged_and_failures_rank_last() {
        let mut ga = Ga::new(GaSettings::default(), 3);
        let mut r = rng(11);
        let g0 = ga.propose(&ctx(3, 0), 10, &mut r);
        // The two lowest sphere values are elites, except member 0 which fails.
        let mut ys: Vec<Option<f64>> = g0.iter().map(|x| Some(sphere(x))).collect();
        ys[0] = None;
        for (t, y) in ys.iter().enumerate() {
            ga.observe(t as u64, *y);
        }
        let mut ranked: Vec<usize> = (1..10).collect();
        ranked.sort_by(|&a, &b| ys[a].unwrap().total_cmp(&ys[b].unwrap()));
        let g1 = ga.propose(&ctx(3, 10), 10, &mut r);
        assert_eq!(g1[0], g0[ranked[0]]);
        assert_eq!(g1[1], g0[ranked[1]]);
        // Every member fails: still breeds without panicking.
        for t in 10..20 {
            ga.observe(t, Some(f64::NAN));
        }
        assert_eq!(ga.propose(&ctx(3, 20), 10, &mut r).len(), 10);
        assert_eq!(ga.diagnostics()["generation"], 2);
    }

    #[test]
    fn same_seed_same_run_and_checkpoint_resumes() {
        let mut a = Ga::new(GaSettings::default(), 4);
        let mut b = Ga::new(GaSettings::default(), 4);
        let (pa, _) = run(&mut a, sphere, 10, &mut rng(9));
        let (pb, _) = run(&mut b, sphere, 10, &mut rng(9));
        assert_eq!(pa, pb);
        assert_eq!(a.best(), b.best());
        let (pc, _) = run(
            &mut Ga::new(GaSettings::default(), 4),
            sphere,
            10,
            &mut rng(10),
        );
        assert_ne!(pa, pc);

        // Stop after generation 3 is scored, checkpoint GA + generator as JSON, resume.
        let mut ga = Ga::new(GaSettings::default(), 4);
        let mut r = rng(9);
        let mut trial = 0;
        for _ in 0..4 {
            let pts = ga.propose(&ctx(4, trial), 10, &mut r);
            for (i, x) in pts.iter().enumerate() {
                ga.observe(trial + i as u64, Some(sphere(x)));
            }
            trial += pts.len() as u64;
        }
        assert_eq!((ga.generation(), trial), (3, 40));
        let saved = serde_json::to_string(&(&ga, &r)).unwrap();
        let (mut ga2, mut r2): (Ga, ChaCha8Rng) = serde_json::from_str(&saved).unwrap();
        assert_eq!(ga2, ga);
        let (rest1, _) = run(&mut ga, sphere, 10, &mut r);
        let (rest2, _) = run(&mut ga2, sphere, 10, &mut r2);
        assert_eq!(rest1, rest2);
        assert_eq!(pa[trial as usize..], rest1[..]);
    }

    #[test]
    fn results_told_out_of_order_breed_the_same_generation() {
        let mut a = Ga::new(GaSettings::default(), 3);
        let mut b = a.clone();
        let (mut ra, mut rb) = (rng(4), rng(4));
        let pa = a.propose(&ctx(3, 0), 10, &mut ra);
        let pb = b.propose(&ctx(3, 0), 10, &mut rb);
        assert_eq!(pa, pb);
        // Equal values too, so the tie-break must not depend on arrival order.
        let y = |x: &[f64]| (sphere(x) * 4.0).round();
        for t in 0..10 {
            a.observe(t, Some(y(&pa[t as usize])));
        }
        for t in [7u64, 2, 9, 0, 5, 1, 8, 3, 6, 4] {
            b.observe(t, Some(y(&pb[t as usize])));
        }
        assert_eq!(a, b);
        assert_eq!(
            a.propose(&ctx(3, 10), 10, &mut ra),
            b.propose(&ctx(3, 10), 10, &mut rb)
        );
    }

    #[test]
    fn best_improves_on_the_initial_population() {
        let mut gain_sphere = 0;
        let (mut r0, mut r1) = (0.0, 0.0);
        for seed in 0..20 {
            let mut ga = Ga::new(GaSettings::default(), 5);
            let (_, g0) = run(&mut ga, sphere, 10, &mut rng(seed));
            let best = ga.best().unwrap().1;
            assert!(best <= g0);
            if best < g0 {
                gain_sphere += 1;
            }
            let mut ga = Ga::new(GaSettings::default(), 5);
            let (_, g0) = run(&mut ga, rastrigin, 10, &mut rng(seed));
            let best = ga.best().unwrap().1;
            assert!(best <= g0);
            r0 += g0;
            r1 += best;
        }
        assert_eq!(gain_sphere, 20);
        assert!(r1 < 0.8 * r0, "rastrigin: initial {r0}, final {r1}");
    }

    #[test]
    fn initial_population_is_used_and_checked() {
        let given = vec![vec![0.5, 0.5], vec![0.25, 0.75]];
        let mut ga = Ga::with_initial_population(GaSettings::default(), 2, given.clone()).unwrap();
        let g0 = ga.propose(&ctx(2, 0), 10, &mut rng(0));
        assert_eq!(g0.len(), 10);
        assert_eq!(g0[..2], given[..]);
        assert!(matches!(
            Ga::with_initial_population(GaSettings::default(), 2, vec![vec![0.5]; 11]),
            Err(GaError::TooManyInitial { .. })
        ));
        assert_eq!(
            Ga::with_initial_population(GaSettings::default(), 2, vec![vec![0.5, 1.5]])
                .unwrap_err()
                .to_string(),
            "initial population point 0: x[1] = 1.5 is not in the unit cube [0, 1]"
        );
        assert!(matches!(
            Ga::with_initial_population(GaSettings::default(), 2, vec![vec![0.5]]),
            Err(GaError::InitialLength { .. })
        ));
        let bad = GaSettings {
            elite_count: 11,
            ..GaSettings::default()
        };
        assert!(matches!(bad.validate(), Err(GaError::TooManyElites { .. })));
        assert!(Ga::try_new(GaSettings::default(), 0).is_err());
        // Unvalidated nonsense still runs without panicking.
        let odd = GaSettings {
            elite_count: 50,
            crossover_fraction: f64::NAN,
            mutation_shrink: 3.0,
            ..GaSettings::default()
        };
        let (all, _) = run(&mut Ga::new(odd, 2), sphere, 10, &mut rng(0));
        assert_eq!(all.len(), 150);
    }

    #[test]
    fn rank_scaling_sums_to_the_parents_and_favours_the_best() {
        let scores = [
            3.0,
            f64::NAN,
            -1.0,
            2.0,
            2.0,
            10.0,
            f64::INFINITY,
            0.5,
            7.0,
            1.0,
        ];
        let e = rank_scaling(&scores, 14);
        assert!((e.iter().sum::<f64>() - 14.0).abs() < 1e-12);
        // Best (index 2) gets the most; ratio of rank 1 to rank 4 is sqrt(4) = 2.
        let order = rank_order(&scores);
        assert_eq!(order[0], 2);
        assert_eq!(&order[8..], &[1, 6]);
        assert!((e[order[0]] / e[order[3]] - 2.0).abs() < 1e-12);
        // Ties are broken by member index.
        assert!(order.iter().position(|&i| i == 3) < order.iter().position(|&i| i == 4));
        assert!(e.iter().all(|&v| v > 0.0));
    }

    #[test]
    fn stochastic_uniform_selects_floor_or_ceil_of_the_expectation() {
        let mut r = rng(21);
        for trial in 0..500 {
            let scores: Vec<f64> = (0..10).map(|_| r.random::<f64>()).collect();
            let n = 1 + trial % 20;
            let e = rank_scaling(&scores, n);
            let parents = stochastic_uniform(&e, n, &mut r);
            assert_eq!(parents.len(), n);
            let mut counts = [0usize; 10];
            parents.iter().for_each(|&p| counts[p] += 1);
            for i in 0..10 {
                let (lo, hi) = (e[i].floor() as usize, e[i].ceil() as usize);
                assert!(
                    counts[i] == lo || counts[i] == hi,
                    "member {i}: expectation {}, selected {}",
                    e[i],
                    counts[i]
                );
            }
        }
        assert!(stochastic_uniform(&[], 3, &mut r).is_empty());
        assert!(stochastic_uniform(&[1.0], 0, &mut r).is_empty());
    }

    #[test]
    fn polar_method_gives_standard_normals() {
        let mut r = rng(8);
        let n = 20000;
        let xs: Vec<f64> = (0..n).map(|_| standard_normal(&mut r)).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64;
        assert!(mean.abs() < 0.03, "mean {mean}");
        assert!((var - 1.0).abs() < 0.05, "variance {var}");
        let within1 = xs.iter().filter(|x| x.abs() < 1.0).count() as f64 / n as f64;
        assert!((within1 - 0.6827).abs() < 0.015, "P(|z|<1) = {within1}");
    }

    #[test]
    fn diagnostics_report_progress() {
        let mut ga = Ga::new(GaSettings::default(), 2);
        let (_, _) = run(&mut ga, sphere, 10, &mut rng(0));
        let d = ga.diagnostics();
        assert_eq!(d["generation"], 14);
        assert_eq!(d["done"], true);
        assert_eq!(d["told"], 10);
        assert!(d["best"]["y"].as_f64().unwrap() < 0.05);
        assert!((d["mutation_sigma"].as_f64().unwrap() - 1.0 / 15.0).abs() < 1e-15);
        assert!(d["mean_score"].as_f64().is_some());
    }
}
