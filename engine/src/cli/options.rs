//! Strategy and kriging options shared by `run` and `serve`, from flags and from the
//! configuration file (docs/cli.md "Configuration file": flags override the file).

use super::config::FileConfig;
use super::Failure;
use crate::design::Design;
use crate::kriging::{Correlation, Regression};
use crate::optimizer::{OptimizerConfig, StrategyConfig};
use crate::strategy::candidate::CandidateSettings;
use crate::strategy::ei::{Acquisition, EiSettings};
use crate::strategy::ga::GaSettings;
use crate::strategy::surrogate::{SurrogateSettings, YTransform};
use clap::Args;
use krigopt_evaluators::RunDefaults;

#[derive(Args, Debug, Clone, Default)]
pub struct StrategyArgs {
    /// candidate | ei | lcb | ga | random [default: candidate]
    #[arg(long)]
    pub strategy: Option<String>,
    /// Correlation family [default: gauss, with matern52 fitted beside it and the more likely
    /// model used (`[kriging] alternative_correlations`); naming a family here fits only it
    /// unless that key is given; the paper preset: gauss alone].
    #[arg(long, value_parser = parse_correlation)]
    pub correlation: Option<Correlation>,
    /// default | paper (docs/design.md, candidate-point strategy) [default: default]
    #[arg(long)]
    pub preset: Option<String>,
    /// constant | linear | quadratic [default: constant]
    #[arg(long, value_parser = parse_regression)]
    pub regression: Option<Regression>,
    /// Output transform before the kriging fit: none | median-cap | log [default: median-cap]
    #[arg(long)]
    pub y_transform: Option<String>,
    /// Data growth (fraction) since the last full theta search that triggers a new one; in
    /// between, kriging is refitted at the last theta. 0 searches at every step [default: 0.1].
    #[arg(long)]
    pub theta_refit_growth: Option<f64>,
    /// Points of the initial design [default: the evaluator's run_defaults, else 2(d+1)].
    #[arg(long)]
    pub initial: Option<usize>,
    /// Total evaluations, initial design included [default: run_defaults, else 150].
    #[arg(long)]
    pub budget: Option<usize>,
    /// Initial design: slhd | lhs [default: slhd]
    #[arg(long)]
    pub design: Option<String>,
    /// Seed of the run [default: 1].
    #[arg(long)]
    pub seed: Option<u64>,
}

fn parse_correlation(s: &str) -> Result<Correlation, String> {
    s.parse()
}

fn parse_regression(s: &str) -> Result<Regression, String> {
    s.parse()
}

/// The resolved strategy section (what `config.toml` records).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StrategySection {
    pub strategy: String,
    pub preset: String,
    pub correlation: String,
    pub regression: String,
    pub y_transform: String,
    pub theta_refit_growth: f64,
    /// Families fitted beside `correlation`, the most likely model used (empty: only it).
    #[serde(default)]
    pub alternative_correlations: Vec<String>,
    /// The theta search, boxmin or bfgs (empty: the preset's; not written then).
    #[serde(default, skip_serializing_if = "String::is_empty")]
    pub optimizer: String,
    pub initial: usize,
    pub budget: usize,
    pub design: String,
    pub seed: u64,
}

impl StrategyArgs {
    /// Flags over the file's `[strategy]`/`[kriging]` keys over the defaults.
    pub fn resolve(
        &self,
        file: &FileConfig,
        dim: usize,
        defaults: &RunDefaults,
    ) -> Result<StrategySection, Failure> {
        let s = &file.strategy;
        let k = &file.kriging;
        let pick = |flag: &Option<String>, key: &Option<String>, default: &str| {
            flag.clone()
                .or_else(|| key.clone())
                .unwrap_or_else(|| default.to_string())
        };
        let section = StrategySection {
            strategy: pick(&self.strategy, &s.name, "candidate"),
            preset: pick(&self.preset, &s.preset, "default"),
            correlation: self
                .correlation
                .map(|c| c.name().to_string())
                .or_else(|| k.correlation.clone())
                .unwrap_or_else(|| "gauss".into()),
            regression: self
                .regression
                .map(|r| r.name().to_string())
                .or_else(|| k.regression.clone())
                .unwrap_or_else(|| "constant".into()),
            y_transform: pick(&self.y_transform, &k.y_transform, "median-cap"),
            theta_refit_growth: self
                .theta_refit_growth
                .or(k.theta_refit_growth)
                .unwrap_or(SurrogateSettings::default().theta_refit_growth),
            // A named family is a choice: it is fitted alone unless alternatives are named too.
            alternative_correlations: match &k.alternative_correlations {
                Some(list) => list.clone(),
                None if self.correlation.is_some() || k.correlation.is_some() => Vec::new(),
                None => default_alternatives(&pick(&self.preset, &s.preset, "default")),
            },
            optimizer: k.optimizer.clone().unwrap_or_default(),
            initial: self
                .initial
                .or(s.initial)
                .or(defaults.initial)
                .unwrap_or(2 * (dim + 1)),
            budget: self.budget.or(s.budget).or(defaults.budget).unwrap_or(150),
            design: pick(&self.design, &s.design, "slhd"),
            seed: self.seed.or(s.seed).unwrap_or(1),
        };
        // Validate every name now, with the flag or key it came from.
        section.optimizer_config()?;
        Ok(section)
    }
}

/// The alternative families of a preset when none are configured: the default preset's
/// (matern52), none for the paper's.
pub fn default_alternatives(preset: &str) -> Vec<String> {
    match preset {
        "paper" => Vec::new(),
        _ => SurrogateSettings::default()
            .alternative_correlations
            .iter()
            .map(|c| c.name().to_string())
            .collect(),
    }
}

impl StrategySection {
    pub fn optimizer_config(&self) -> Result<OptimizerConfig, Failure> {
        let usage = |m: String| Failure::Usage(m);
        let correlation: Correlation = self
            .correlation
            .parse()
            .map_err(|e| usage(format!("--correlation / [kriging] correlation: {e}")))?;
        let regression: Regression = self
            .regression
            .parse()
            .map_err(|e| usage(format!("--regression / [kriging] regression: {e}")))?;
        let y_transform: YTransform = self
            .y_transform
            .parse()
            .map_err(|e| usage(format!("--y-transform / [kriging] y_transform: {e}")))?;
        let alternative_correlations = self
            .alternative_correlations
            .iter()
            .map(|name| name.parse::<Correlation>())
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| usage(format!("[kriging] alternative_correlations: {e}")))?;
        if !(self.theta_refit_growth.is_finite() && self.theta_refit_growth >= 0.0) {
            return Err(usage(format!(
                "--theta-refit-growth / [kriging] theta_refit_growth: expected a number >= 0, found {}",
                self.theta_refit_growth
            )));
        }
        let design: Design = self
            .design
            .parse()
            .map_err(|e| usage(format!("--design / [strategy] design: {e}")))?;
        let candidate = match self.preset.as_str() {
            "default" => CandidateSettings::default(),
            "paper" => CandidateSettings::paper(),
            other => {
                return Err(usage(format!(
                "--preset / [strategy] preset: unknown preset '{other}', expected default or paper"
            )))
            }
        };
        // The preset decides the kriging details the flags do not name (the paper: DACE's
        // nugget only); the flags decide trend, correlation and output transform.
        let mut surrogate = SurrogateSettings {
            regression,
            correlation,
            y_transform,
            theta_refit_growth: self.theta_refit_growth,
            alternative_correlations,
            ..candidate.surrogate.clone()
        };
        if !self.optimizer.is_empty() {
            surrogate.optimizer = self
                .optimizer
                .parse()
                .map_err(|e| usage(format!("[kriging] optimizer: {e}")))?;
        }
        let strategy = match self.strategy.as_str() {
            "candidate" => StrategyConfig::Candidate(CandidateSettings {
                surrogate,
                ..candidate
            }),
            "ei" => StrategyConfig::Ei(EiSettings {
                surrogate,
                ..EiSettings::default()
            }),
            "lcb" => StrategyConfig::Ei(EiSettings {
                acquisition: Acquisition::Lcb { kappa: 2.0 },
                surrogate,
                ..EiSettings::default()
            }),
            "ga" => StrategyConfig::Ga(GaSettings::default()),
            "random" => StrategyConfig::Random,
            other => {
                return Err(usage(format!(
                    "--strategy / [strategy] name: unknown strategy '{other}', expected candidate, ei, lcb, ga or random"
                )))
            }
        };
        if self.budget == 0 {
            return Err(usage("--budget must be at least 1".into()));
        }
        if !matches!(strategy, StrategyConfig::Ga(_)) && self.initial > self.budget {
            return Err(usage(format!(
                "--initial {} is larger than --budget {}",
                self.initial, self.budget
            )));
        }
        Ok(OptimizerConfig {
            initial: self.initial,
            budget: Some(self.budget),
            design,
            design_best_of: 1,
            strategy,
            seed: self.seed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cli::config::KrigingTable;
    use crate::kriging::Optimizer;

    fn families(args: &StrategyArgs, kriging: KrigingTable) -> Result<Vec<Correlation>, String> {
        let file = FileConfig {
            kriging,
            ..FileConfig::default()
        };
        let section = args
            .resolve(&file, 3, &RunDefaults::default())
            .map_err(|f| f.message().to_string())?;
        match section.optimizer_config().map(|c| c.strategy) {
            Ok(StrategyConfig::Candidate(c)) => Ok(c.surrogate.alternative_correlations),
            _ => Err("not a candidate strategy".into()),
        }
    }

    /// Matérn 5/2 is compared with gauss only when no family is named: a named family (flag
    /// or key) is fitted alone, the paper preset fits one family, the key decides when given.
    #[test]
    fn alternative_families_follow_what_the_user_named() {
        let none = StrategyArgs::default();
        assert_eq!(
            families(&none, KrigingTable::default()),
            Ok(vec![Correlation::Matern52])
        );
        let flag = StrategyArgs {
            correlation: Some(Correlation::Gauss),
            ..StrategyArgs::default()
        };
        assert_eq!(families(&flag, KrigingTable::default()), Ok(vec![]));
        let key = KrigingTable {
            correlation: Some("exp".into()),
            ..KrigingTable::default()
        };
        assert_eq!(families(&none, key), Ok(vec![]));
        let paper = StrategyArgs {
            preset: Some("paper".into()),
            ..StrategyArgs::default()
        };
        assert_eq!(families(&paper, KrigingTable::default()), Ok(vec![]));
        let listed = KrigingTable {
            alternative_correlations: Some(vec!["matern32".into(), "exp".into()]),
            ..KrigingTable::default()
        };
        assert_eq!(
            families(&flag, listed),
            Ok(vec![Correlation::Matern32, Correlation::Exp])
        );
        let bad = KrigingTable {
            alternative_correlations: Some(vec!["maternn".into()]),
            ..KrigingTable::default()
        };
        let e = families(&none, bad).unwrap_err();
        assert!(
            e.contains("[kriging] alternative_correlations") && e.contains("maternn"),
            "{e}"
        );
    }

    /// `[kriging] optimizer` sets the strategies' theta search; unset, the preset decides
    /// (the paper's is boxmin); a wrong name names the key.
    #[test]
    fn the_optimizer_key_sets_the_theta_search() {
        let search = |preset: Option<&str>, key: Option<&str>| -> Result<Optimizer, String> {
            let args = StrategyArgs {
                preset: preset.map(Into::into),
                ..StrategyArgs::default()
            };
            let file = FileConfig {
                kriging: KrigingTable {
                    optimizer: key.map(Into::into),
                    ..KrigingTable::default()
                },
                ..FileConfig::default()
            };
            let section = args
                .resolve(&file, 3, &RunDefaults::default())
                .map_err(|f| f.message().to_string())?;
            match section.optimizer_config().map(|c| c.strategy) {
                Ok(StrategyConfig::Candidate(c)) => Ok(c.surrogate.optimizer),
                _ => Err("not a candidate strategy".into()),
            }
        };
        assert_eq!(
            search(None, None),
            Ok(SurrogateSettings::default().optimizer)
        );
        assert_eq!(search(Some("paper"), None), Ok(Optimizer::Boxmin));
        assert_eq!(search(None, Some("bfgs")), Ok(Optimizer::Bfgs));
        assert_eq!(search(Some("paper"), Some("bfgs")), Ok(Optimizer::Bfgs));
        let e = search(None, Some("lbfgs")).unwrap_err();
        assert!(
            e.contains("[kriging] optimizer") && e.contains("lbfgs"),
            "{e}"
        );
    }
}
