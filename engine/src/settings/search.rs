//! The strategy and kriging settings of a run or a serve session: what the user chose (flags
//! over the configuration file over the evaluator's run defaults over the preset), typed, and
//! the [`OptimizerConfig`] they build. `config.toml` records [`SearchSettings`], so a resumed
//! run rebuilds exactly the same optimizer.

use super::file::FileConfig;
use super::names::{Named, Preset, StrategyKind};
use super::nugget::NuggetMode;
use super::SettingsError;
use crate::design::Design;
use crate::kriging::{Correlation, Optimizer, Regression};
use crate::optimizer::{Direction, OptimizerConfig, StrategyConfig};
use crate::strategy::candidate::CandidateSettings;
use crate::strategy::ei::{Acquisition, EiSettings};
use crate::strategy::ga::GaSettings;
use crate::strategy::surrogate::{SurrogateSettings, YTransform};
use krigopt_evaluators::roles::OutputRoles;
use krigopt_evaluators::RunDefaults;
use serde_json::{json, Value};

/// What the user gave for each setting (`None`: not given). The command line fills one from its
/// flags; the configuration file's `[strategy]` and `[kriging]` tables give another.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SearchOverrides {
    pub strategy: Option<StrategyKind>,
    pub preset: Option<Preset>,
    pub correlation: Option<Correlation>,
    pub regression: Option<Regression>,
    pub y_transform: Option<YTransform>,
    pub theta_refit_growth: Option<f64>,
    pub alternative_correlations: Option<Vec<Correlation>>,
    /// The strategies' theta search (unset: the preset's).
    pub optimizer: Option<Optimizer>,
    /// The strategies' noise model (unset: the preset's).
    pub nugget: Option<NuggetMode>,
    pub initial: Option<usize>,
    pub budget: Option<usize>,
    pub design: Option<Design>,
    pub seed: Option<u64>,
    /// Whether the objective is minimised or maximised (`[problem] direction`).
    pub direction: Option<Direction>,
}

impl SearchOverrides {
    /// The settings a configuration file gives.
    pub fn from_file(file: &FileConfig) -> Self {
        let s = &file.strategy;
        let k = &file.kriging;
        SearchOverrides {
            strategy: s.name,
            preset: s.preset,
            correlation: k.correlation,
            regression: k.regression,
            y_transform: k.y_transform,
            theta_refit_growth: k.theta_refit_growth,
            alternative_correlations: k.alternative_correlations.clone(),
            optimizer: k.optimizer,
            nugget: k.nugget,
            initial: s.initial,
            budget: s.budget,
            design: s.design,
            seed: s.seed,
            direction: file.problem.as_ref().and_then(|p| p.direction),
        }
    }

    /// `self` where given, else `other`.
    pub fn or(self, other: SearchOverrides) -> SearchOverrides {
        SearchOverrides {
            strategy: self.strategy.or(other.strategy),
            preset: self.preset.or(other.preset),
            correlation: self.correlation.or(other.correlation),
            regression: self.regression.or(other.regression),
            y_transform: self.y_transform.or(other.y_transform),
            theta_refit_growth: self.theta_refit_growth.or(other.theta_refit_growth),
            alternative_correlations: self
                .alternative_correlations
                .or(other.alternative_correlations),
            optimizer: self.optimizer.or(other.optimizer),
            nugget: self.nugget.or(other.nugget),
            initial: self.initial.or(other.initial),
            budget: self.budget.or(other.budget),
            design: self.design.or(other.design),
            seed: self.seed.or(other.seed),
            direction: self.direction.or(other.direction),
        }
    }

    /// The strategy for the problem's output roles when neither a strategy nor a preset is
    /// named: expected improvement times the probability of feasibility for a constrained
    /// problem with one objective, EI and candidate steps in turn (`ei-candidate`, on ParEGO's
    /// scalarisation) with several objectives, the candidate method otherwise. Measured
    /// (docs/benchmarks.md, "Constraints" and "Several objectives"):
    ///
    /// - EI × PoF reached a better median than the candidate method on G24, G06 and Gomez #3
    ///   (gap to f* 0.011 against 0.18, 241 against 841, 0.10 against 0.94);
    /// - on BraninCurrin (20 seeds) EI alone lost no front at 100 evaluations where the
    ///   candidate steps alone, drawn around one scalarisation's incumbent, missed the front's
    ///   Currin end on 2, 5 and 3 seeds (budgets 30, 50, 100); on the microgrid's FOPID front
    ///   EI crept along the valley to the low-ISE end (least-J front member 1.34 times the
    ///   single-objective optimum, geometric mean over seeds 1–6) where the candidate steps
    ///   reached it (0.97). In turn they had the best BraninCurrin medians at 30, 50 and 100
    ///   evaluations (46.3, 51.8, 55.87 against EI's 43.3, 51.2, 55.51) and 1.07 on FOPID.
    pub fn for_roles(self, roles: &OutputRoles) -> Self {
        let several = roles.objectives.len() > 1;
        let structured = roles.constrained() || several;
        match (structured, self.strategy, self.preset) {
            (true, None, None) => SearchOverrides {
                strategy: Some(if several {
                    StrategyKind::EiCandidate
                } else {
                    StrategyKind::Ei
                }),
                ..self
            },
            _ => self,
        }
    }

    /// Resolves against the defaults: the evaluator's run defaults, then the preset's, then the
    /// design card's (docs/cli.md: initial 2(d+1), budget 150, seed 1).
    pub fn resolve(
        self,
        dim: usize,
        defaults: &RunDefaults,
    ) -> Result<SearchSettings, SettingsError> {
        let preset = self.preset.unwrap_or_default();
        let budget = self.budget.or(defaults.budget).unwrap_or(DEFAULT_BUDGET);
        let strategy = self.strategy.unwrap_or(StrategyKind::Candidate);
        let settings = SearchSettings {
            strategy,
            preset,
            correlation: self.correlation.unwrap_or(Correlation::Gauss),
            regression: self.regression.unwrap_or(Regression::Constant),
            y_transform: self.y_transform.unwrap_or(YTransform::MedianCap),
            theta_refit_growth: self
                .theta_refit_growth
                .unwrap_or(SurrogateSettings::default().theta_refit_growth),
            // A named family is a choice: it is fitted alone unless alternatives are named too.
            alternative_correlations: match self.alternative_correlations {
                Some(list) => list,
                None if self.correlation.is_some() => Vec::new(),
                None => default_alternatives(preset),
            },
            optimizer: self.optimizer,
            nugget: self.nugget,
            // An evaluator's default design shrinks when the budget cannot afford it.
            initial: self
                .initial
                .or(defaults.initial.map(|d| fitted_initial(d, budget, dim)))
                .unwrap_or_else(|| default_initial(strategy, preset, dim, budget)),
            budget,
            design: self.design.unwrap_or_default(),
            seed: self.seed.unwrap_or(1),
            direction: self.direction.unwrap_or_default(),
        };
        settings.optimizer_config()?;
        Ok(settings)
    }
}

/// The budget when neither the user nor the evaluator gives one (docs/cli.md).
const DEFAULT_BUDGET: usize = 150;

/// The alternative families of a preset when none are configured: the default preset's
/// (Matérn 5/2), none for Regis–Shoemaker (the paper fits one family).
pub fn default_alternatives(preset: Preset) -> Vec<Correlation> {
    match preset {
        Preset::RegisShoemaker => Vec::new(),
        Preset::Default => SurrogateSettings::default().alternative_correlations,
    }
}

/// The resolved strategy settings (what `config.toml` records in `[strategy]` and `[kriging]`).
#[derive(Clone, Debug, PartialEq)]
pub struct SearchSettings {
    pub strategy: StrategyKind,
    pub preset: Preset,
    pub correlation: Correlation,
    pub regression: Regression,
    pub y_transform: YTransform,
    pub theta_refit_growth: f64,
    /// Families fitted beside `correlation`, the most likely model used (empty: only it).
    pub alternative_correlations: Vec<Correlation>,
    /// The theta search; `None`: the preset's (and not written to `config.toml`, so a folder's
    /// settings stay what the user chose).
    pub optimizer: Option<Optimizer>,
    /// The noise model; `None`: the preset's (not written to `config.toml`).
    pub nugget: Option<NuggetMode>,
    pub initial: usize,
    pub budget: usize,
    pub design: Design,
    pub seed: u64,
    /// Recorded in `config.toml`'s `[problem]` table.
    pub direction: Direction,
}

impl SearchSettings {
    /// The `[strategy]` and `[kriging]` tables of `config.toml`, every choice by its canonical
    /// name; [`FileConfig`] reads them back ([`SearchOverrides::from_file`]).
    pub fn tables(&self) -> (Value, Value) {
        let names = |l: &[Correlation]| l.iter().map(|c| c.canonical()).collect::<Vec<_>>();
        let mut kriging = json!({
            "correlation": self.correlation.canonical(),
            "regression": self.regression.canonical(),
            "y_transform": self.y_transform.canonical(),
            "theta_refit_growth": self.theta_refit_growth,
            "alternative_correlations": names(&self.alternative_correlations),
        });
        if let Some(o) = self.optimizer {
            kriging["optimizer"] = json!(o.canonical());
        }
        match self.nugget {
            Some(NuggetMode::Value(v)) => kriging["nugget"] = json!(v),
            Some(m) => kriging["nugget"] = json!(m.canonical()),
            None => {}
        }
        (
            json!({
                "name": self.strategy.canonical(), "preset": self.preset.canonical(),
                "initial": self.initial, "budget": self.budget,
                "design": self.design.canonical(), "seed": self.seed,
            }),
            kriging,
        )
    }

    /// The default preset's noise model for a run whose trials are means of `repeats`
    /// evaluations of a stochastic simulator, when the user named none: `replicates` (each
    /// trial's replicate variance over its count on the diagonal, the fitted nugget its floor).
    /// The replicates measure the noise, so the model need not guess it. Measured with
    /// `bench/noise/run.py` (docs/benchmarks.md "Noise"; branin with N(0, σ²) noise, 3 repeats,
    /// 60 trials, 30 seeds): the true value at `best_predicted` fell from 0.747 to 0.553
    /// (σ = 3) and from 0.458 to 0.427 (σ = 1) against the jitter, at the best observed
    /// point from 1.12 to 0.856 and from 0.575 to 0.456. On the microgrid's default run (10 ×
    /// 150, 40 seeds) the two are level (re-evaluated J 0.000882 against 0.000875 in median,
    /// 0.000941 against 0.000940 in mean). Deterministic simulators and single draws
    /// (`repeats` 1) keep the preset's model; so does the paper preset (DACE's, as the paper
    /// used it), and a resumed run keeps what its folder recorded.
    pub fn with_replicate_noise(mut self, repeats: usize, stochastic: bool) -> Self {
        if self.nugget.is_none() && self.preset == Preset::Default && stochastic && repeats > 1 {
            self.nugget = Some(NuggetMode::Replicates);
        }
        self
    }

    /// The candidate-point settings of the preset.
    pub fn preset_settings(preset: Preset) -> CandidateSettings {
        match preset {
            Preset::Default => CandidateSettings::default(),
            Preset::RegisShoemaker => CandidateSettings::paper(),
        }
    }

    /// The optimizer these settings describe, or the first setting that cannot be used.
    pub fn optimizer_config(&self) -> Result<OptimizerConfig, SettingsError> {
        let usage = |m: String| SettingsError(m);
        if !(self.theta_refit_growth.is_finite() && self.theta_refit_growth >= 0.0) {
            return Err(usage(format!(
                "--theta-refit-growth / [kriging] theta_refit_growth: expected a number >= 0, found {}",
                self.theta_refit_growth
            )));
        }
        let candidate = Self::preset_settings(self.preset);
        // The preset decides the kriging details the flags do not name (the paper: DACE's
        // nugget only); the flags decide trend, correlation and output transform.
        let surrogate = SurrogateSettings {
            regression: self.regression,
            correlation: self.correlation,
            y_transform: self.y_transform,
            theta_refit_growth: self.theta_refit_growth,
            alternative_correlations: self.alternative_correlations.clone(),
            optimizer: self.optimizer.unwrap_or(candidate.surrogate.optimizer),
            ..candidate.surrogate.clone()
        };
        let surrogate = match self.nugget {
            Some(mode) => mode.apply(surrogate),
            None => surrogate,
        };
        let strategy = match self.strategy {
            StrategyKind::Candidate => StrategyConfig::Candidate(CandidateSettings {
                surrogate,
                ..candidate
            }),
            StrategyKind::Ei => StrategyConfig::Ei(EiSettings {
                surrogate,
                ..EiSettings::default()
            }),
            StrategyKind::Lcb => StrategyConfig::Ei(EiSettings {
                acquisition: Acquisition::Lcb { kappa: 2.0 },
                surrogate,
                ..EiSettings::default()
            }),
            StrategyKind::Ga => StrategyConfig::Ga(GaSettings::default()),
            StrategyKind::Random => StrategyConfig::Random,
            StrategyKind::EiCandidate => StrategyConfig::EiCandidate {
                ei: EiSettings {
                    surrogate: surrogate.clone(),
                    ..EiSettings::default()
                },
                candidate: CandidateSettings {
                    surrogate,
                    ..candidate
                },
            },
        };
        if self.budget == 0 {
            return Err(usage("--budget must be at least 1".into()));
        }
        crate::seeds::check_run_seed(self.seed)
            .map_err(|m| usage(format!("--seed / [strategy] seed: {m}")))?;
        if !matches!(strategy, StrategyConfig::Ga(_)) && self.initial > self.budget {
            return Err(usage(format!(
                "--initial {} is larger than --budget {}",
                self.initial, self.budget
            )));
        }
        Ok(OptimizerConfig {
            design: self.design,
            direction: self.direction,
            ..OptimizerConfig::new(strategy, self.initial, Some(self.budget), self.seed)
        })
    }
}

/// The least initial design of the default preset's candidate strategy (see [`default_initial`]).
pub const CANDIDATE_MIN_INITIAL: usize = 10;

/// The initial design when neither the user nor the evaluator gives one: the design card's
/// 2(d+1) points (Regis & Shoemaker 2007's SLHD size), raised to [`CANDIDATE_MIN_INITIAL`] for
/// the default preset's candidate strategy while that is at most a third of the budget (so
/// d ≤ 3 at budgets of 30 and more). Six points in two dimensions leave the first models, and
/// so the basin the candidate steps start refining, to chance: on COCO/BBOB (f1–f24, budget
/// 30·d, docs/benchmarks.md) every larger design beat 6 at d = 2 on every block of instances
/// (7 to 12 points, instances 3–7 and 8–12), and 10 points gave 0.330 / 0.335 / 0.319 on
/// instances 3–7 / 8–12 / 13–15 against 0.322 / 0.321 / 0.310; at d = 3, 10 against 8 gave
/// 0.299 / 0.283 against 0.285 / 0.280; at d = 5, 10, 12, 18 and 24 points were level
/// (0.233–0.245 on 3–7, 0.226–0.238 on 8–12). Odd sizes, whose symmetric design holds the
/// box's centre, scored higher still at d = 2 (9 points: 0.361 / 0.348), but the centre is
/// a property of the benchmark's optima, not of the method, so the size is even. EI, the
/// multi-objective default and the paper preset keep 2(d+1), as measured with them.
pub fn default_initial(strategy: StrategyKind, preset: Preset, dim: usize, budget: usize) -> usize {
    let card = 2 * (dim + 1);
    let raised = strategy == StrategyKind::Candidate
        && preset == Preset::Default
        && 3 * CANDIDATE_MIN_INITIAL <= budget;
    if raised {
        card.max(CANDIDATE_MIN_INITIAL)
    } else {
        card
    }
}

/// The initial design an evaluator's default (`run_defaults.initial`) shrinks to when the budget
/// cannot afford it: kept while it is at most half the budget, else the larger of 2(d+1) (the
/// engine's own default) and a third of the budget (the paper's ratio, 50 of 150), never more
/// than the budget.
pub fn fitted_initial(default: usize, budget: usize, dim: usize) -> usize {
    if 2 * default <= budget {
        return default;
    }
    (2 * (dim + 1)).max(budget / 3).min(default).min(budget)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::settings::file::KrigingTable;

    #[test]
    fn means_of_noisy_replicates_get_the_replicate_noise_model_unless_one_is_named() {
        let resolve = |o: SearchOverrides| o.resolve(2, &RunDefaults::default()).unwrap();
        let plain = resolve(SearchOverrides::default());
        assert_eq!(plain.nugget, None);
        let noisy = plain.clone().with_replicate_noise(3, true);
        assert_eq!(noisy.nugget, Some(NuggetMode::Replicates));
        // and the optimizer it builds models each trial's measured variance.
        let expected = NuggetMode::Replicates
            .apply(SurrogateSettings::default())
            .nugget;
        match noisy.optimizer_config().unwrap().strategy {
            StrategyConfig::Candidate(c) => {
                assert_eq!(c.surrogate.nugget, expected);
                assert!(c.surrogate.replicate_noise);
            }
            other => panic!("{other:?}"),
        }
        // Single draws, a deterministic simulator, a named model, the paper preset: unchanged.
        assert_eq!(plain.clone().with_replicate_noise(1, true).nugget, None);
        assert_eq!(plain.clone().with_replicate_noise(10, false).nugget, None);
        let named = resolve(SearchOverrides {
            nugget: Some(NuggetMode::Dace),
            ..SearchOverrides::default()
        });
        assert_eq!(
            named.with_replicate_noise(10, true).nugget,
            Some(NuggetMode::Dace)
        );
        let paper = resolve(SearchOverrides {
            preset: Some(Preset::RegisShoemaker),
            ..SearchOverrides::default()
        });
        assert_eq!(paper.with_replicate_noise(10, true).nugget, None);
    }

    #[test]
    fn the_candidate_strategy_starts_from_at_least_ten_points_where_the_budget_allows() {
        let c = StrategyKind::Candidate;
        // 2(d+1) from d = 4 on (10 at d = 4, 12 at d = 5); 10 below it.
        for (d, n) in [(1, 10), (2, 10), (3, 10), (4, 10), (5, 12), (10, 22)] {
            assert_eq!(default_initial(c, Preset::Default, d, 150), n, "d = {d}");
        }
        // The 10 points must be at most a third of the budget.
        assert_eq!(default_initial(c, Preset::Default, 2, 30), 10);
        assert_eq!(default_initial(c, Preset::Default, 2, 29), 6);
        // The paper preset and the other strategies keep the design card's 2(d+1).
        assert_eq!(default_initial(c, Preset::RegisShoemaker, 2, 150), 6);
        for s in [
            StrategyKind::Ei,
            StrategyKind::EiCandidate,
            StrategyKind::Random,
        ] {
            assert_eq!(default_initial(s, Preset::Default, 2, 150), 6);
        }
        // Through the resolution: no evaluator default, nothing given.
        let none = RunDefaults::default();
        let resolved = SearchOverrides::default().resolve(2, &none).unwrap();
        assert_eq!((resolved.initial, resolved.budget), (10, 150));
        let given = SearchOverrides {
            initial: Some(6),
            ..SearchOverrides::default()
        };
        assert_eq!(given.resolve(2, &none).unwrap().initial, 6);
    }

    #[test]
    fn a_default_design_shrinks_only_when_the_budget_cannot_afford_it() {
        // The microgrid: 50 initial points of 150.
        assert_eq!(fitted_initial(50, 150, 5), 50);
        assert_eq!(fitted_initial(50, 100, 5), 50);
        assert_eq!(fitted_initial(50, 60, 5), 20);
        assert_eq!(fitted_initial(50, 30, 5), 12);
        // Never more than the default or the budget.
        assert_eq!(fitted_initial(8, 10, 5), 8);
        assert_eq!(fitted_initial(50, 6, 5), 6);
    }

    /// Constraints make EI the default, several objectives `ei-candidate`; a named strategy or
    /// preset is kept, and a plain problem keeps the candidate method. The design follows the
    /// strategy and preset ([`default_initial`]): 10 points for the candidate strategy at
    /// d = 2, else 2(d+1).
    #[test]
    fn the_default_strategy_follows_the_output_roles() {
        use krigopt_evaluators::roles::ConstraintSpec;
        let outputs: Vec<String> = ["f", "g", "h"].map(String::from).to_vec();
        let c = || ConstraintSpec {
            output: "g".into(),
            lower: None,
            upper: Some(0.0),
        };
        let constrained = OutputRoles::resolve(&outputs, &[], &[c()], "t").unwrap();
        let two = OutputRoles::resolve(&outputs, &["f".into(), "h".into()], &[], "t").unwrap();
        let two_c = OutputRoles::resolve(&outputs, &["f".into(), "h".into()], &[c()], "t").unwrap();
        let plain = OutputRoles::resolve(&outputs, &[], &[], "t").unwrap();
        let none = SearchOverrides::default;
        let no = RunDefaults::default();
        let pick = |o: SearchOverrides, r: &OutputRoles| {
            let s = o.for_roles(r).resolve(2, &no).unwrap();
            (s.strategy, s.initial)
        };
        use StrategyKind::{Candidate, Ei, EiCandidate};
        assert_eq!(pick(none(), &constrained), (Ei, 6));
        assert_eq!(pick(none(), &two), (EiCandidate, 6));
        assert_eq!(pick(none(), &two_c), (EiCandidate, 6));
        assert_eq!(pick(none(), &plain), (Candidate, 10));
        let named = SearchOverrides {
            strategy: Some(Candidate),
            ..none()
        };
        assert_eq!(pick(named.clone(), &constrained), (Candidate, 10));
        assert_eq!(pick(named, &two), (Candidate, 10));
        let preset = SearchOverrides {
            preset: Some(Preset::RegisShoemaker),
            ..none()
        };
        assert_eq!(pick(preset.clone(), &two), (Candidate, 6));
        assert_eq!(pick(preset, &constrained), (Candidate, 6));
    }

    fn families(flags: SearchOverrides, kriging: KrigingTable) -> Result<Vec<Correlation>, String> {
        let file = FileConfig {
            kriging,
            ..FileConfig::default()
        };
        let settings = flags
            .or(SearchOverrides::from_file(&file))
            .resolve(3, &RunDefaults::default())
            .map_err(|f| f.to_string())?;
        match settings.optimizer_config().map(|c| c.strategy) {
            Ok(StrategyConfig::Candidate(c)) => Ok(c.surrogate.alternative_correlations),
            _ => Err("not a candidate strategy".into()),
        }
    }

    /// Matérn 5/2 is compared with gauss only when no family is named: a named family (flag
    /// or key) is fitted alone, the paper preset fits one family, the key decides when given.
    #[test]
    fn alternative_families_follow_what_the_user_named() {
        let none = SearchOverrides::default();
        assert_eq!(
            families(none.clone(), KrigingTable::default()),
            Ok(vec![Correlation::Matern52])
        );
        let flag = SearchOverrides {
            correlation: Some(Correlation::Gauss),
            ..SearchOverrides::default()
        };
        assert_eq!(families(flag.clone(), KrigingTable::default()), Ok(vec![]));
        let key = KrigingTable {
            correlation: Some(Correlation::Exp),
            ..KrigingTable::default()
        };
        assert_eq!(families(none.clone(), key), Ok(vec![]));
        let paper = SearchOverrides {
            preset: Some(Preset::RegisShoemaker),
            ..SearchOverrides::default()
        };
        assert_eq!(families(paper, KrigingTable::default()), Ok(vec![]));
        let listed = KrigingTable {
            alternative_correlations: Some(vec![Correlation::Matern32, Correlation::Exp]),
            ..KrigingTable::default()
        };
        assert_eq!(
            families(flag, listed),
            Ok(vec![Correlation::Matern32, Correlation::Exp])
        );
    }

    /// A misspelt family in the file is refused when the file is read, naming key and value.
    #[test]
    fn a_misspelt_family_names_its_key() {
        let v = serde_json::json!({"kriging": {"alternative_correlations": ["maternn"]}});
        let e = FileConfig::from_value(std::path::Path::new("c.toml"), &v)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("[kriging] alternative_correlations") && e.contains("maternn"),
            "{e}"
        );
    }

    /// `config.toml` round trip: canonical names out, the same settings back through the
    /// file reader; a folder written before the preset's rename (`paper`) still reads.
    #[test]
    fn settings_round_trip_through_the_config_file() {
        let s = SearchOverrides {
            preset: Some(Preset::RegisShoemaker),
            correlation: Some(Correlation::Spline),
            y_transform: Some(YTransform::MedianCap),
            ..SearchOverrides::default()
        }
        .resolve(5, &RunDefaults::default())
        .unwrap();
        let (strategy, kriging) = s.tables();
        assert_eq!(strategy["preset"], "regis-shoemaker");
        assert_eq!(kriging["y_transform"], "median-cap");
        let read = |strategy: Value| {
            let doc = json!({"strategy": strategy, "kriging": kriging.clone()});
            let file = FileConfig::from_value(std::path::Path::new("config.toml"), &doc).unwrap();
            SearchOverrides::from_file(&file)
                .resolve(5, &RunDefaults::default())
                .unwrap()
        };
        assert_eq!(read(strategy.clone()), s);
        let mut old = strategy;
        old["preset"] = json!("paper");
        assert_eq!(read(old), s);
    }

    /// `[kriging] nugget` (a name or a number) and the flag set the strategies' noise model,
    /// the flag over the key; unset, the preset's stays (the default's fitted jitter without
    /// replicate noise, the paper's DACE nugget); `config.toml` records it and reads it back.
    #[test]
    fn the_nugget_key_sets_the_noise_model() {
        use crate::kriging::Nugget;
        let surrogate = |flag: Option<NuggetMode>, key: Option<Value>, preset: Option<Preset>| {
            let mut doc = json!({"kriging": {}});
            if let Some(k) = key {
                doc["kriging"]["nugget"] = k;
            }
            let file = FileConfig::from_value(std::path::Path::new("c.toml"), &doc)
                .map_err(|e| e.to_string())?;
            let settings = SearchOverrides {
                nugget: flag,
                preset,
                ..SearchOverrides::default()
            }
            .or(SearchOverrides::from_file(&file))
            .resolve(3, &RunDefaults::default())
            .map_err(|e| e.to_string())?;
            match settings.optimizer_config().map(|c| c.strategy) {
                Ok(StrategyConfig::Candidate(c)) => Ok((c.surrogate, settings)),
                _ => Err("not a candidate strategy".to_string()),
            }
        };
        let (s, _) = surrogate(None, None, None).unwrap();
        assert_eq!(s.nugget, SurrogateSettings::default().nugget);
        assert!(!s.replicate_noise);
        let (s, _) = surrogate(None, None, Some(Preset::RegisShoemaker)).unwrap();
        assert_eq!(s.nugget, Nugget::Dace);
        let (s, settings) = surrogate(None, Some(json!("replicates")), None).unwrap();
        assert!(s.replicate_noise && matches!(s.nugget, Nugget::Fitted { scan: true, .. }));
        let (_, kriging) = settings.tables();
        assert_eq!(kriging["nugget"], "replicates");
        let (s, settings) = surrogate(None, Some(json!(1e-4)), None).unwrap();
        assert_eq!(s.nugget, Nugget::Fixed { value: 1e-4 });
        let (_, kriging) = settings.tables();
        assert_eq!(kriging["nugget"], 1e-4);
        // The recorded table reads back to the same settings.
        let doc = json!({"kriging": kriging});
        let file = FileConfig::from_value(std::path::Path::new("config.toml"), &doc).unwrap();
        assert_eq!(
            SearchOverrides::from_file(&file).nugget,
            Some(NuggetMode::Value(1e-4))
        );
        let (s, _) = surrogate(Some(NuggetMode::Dace), Some(json!("fit")), None).unwrap();
        assert_eq!(s.nugget, Nugget::Dace, "the flag wins");
        let e = surrogate(None, Some(json!("replicate")), None).unwrap_err();
        assert!(
            e.contains("[kriging] nugget") && e.contains("replicate"),
            "{e}"
        );
        let e = surrogate(None, Some(json!(-1.0)), None).unwrap_err();
        assert!(e.contains("[kriging] nugget"), "{e}");
    }

    /// `[kriging] optimizer` sets the strategies' theta search; unset, the preset decides
    /// (the paper's is boxmin); a wrong name names the key.
    #[test]
    fn the_optimizer_key_sets_the_theta_search() {
        let search = |preset: Option<Preset>, key: Option<&str>| -> Result<Optimizer, String> {
            let mut doc = json!({"kriging": {}});
            if let Some(k) = key {
                doc["kriging"]["optimizer"] = json!(k);
            }
            let file = FileConfig::from_value(std::path::Path::new("c.toml"), &doc)
                .map_err(|e| e.to_string())?;
            let settings = SearchOverrides {
                preset,
                ..SearchOverrides::default()
            }
            .or(SearchOverrides::from_file(&file))
            .resolve(3, &RunDefaults::default())
            .map_err(|e| e.to_string())?;
            match settings.optimizer_config().map(|c| c.strategy) {
                Ok(StrategyConfig::Candidate(c)) => Ok(c.surrogate.optimizer),
                _ => Err("not a candidate strategy".into()),
            }
        };
        let default = SurrogateSettings::default().optimizer;
        assert_eq!(search(None, None), Ok(default));
        assert_eq!(search(None, Some("bfgs")), Ok(Optimizer::Bfgs));
        assert_eq!(
            search(Some(Preset::RegisShoemaker), None),
            Ok(Optimizer::Boxmin)
        );
        let e = search(None, Some("newton")).unwrap_err();
        assert!(
            e.contains("[kriging] optimizer") && e.contains("newton"),
            "{e}"
        );
    }
}
