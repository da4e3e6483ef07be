//! One trial's replicates combined into what is told: the mean objective, the mean and spread
//! of every output, and the first failure (which fails the trial). Shared by the run loop and
//! `krigopt eval`, so both report a point the same way.

use crate::params::Params;
use krigopt_evaluators::EvalError;

/// One evaluation of one replicate.
#[derive(Clone, Debug)]
pub struct ReplicateOutcome {
    pub replicate: u64,
    pub seed: u64,
    pub outcome: Result<Vec<f64>, EvalError>,
    pub wall_time: f64,
}

impl ReplicateOutcome {
    /// The objective (output `objective`, 0 unless `objectives` names another) and the named
    /// observations (every other output), or why the replicate has none.
    pub fn value(&self, outputs: &[String], objective: usize) -> Result<(f64, Params), String> {
        match &self.outcome {
            Ok(v) if v.is_empty() => Err("the evaluator returned no values".to_string()),
            Ok(v) => match v.get(objective) {
                Some(y) if y.is_finite() => Ok((*y, observations(outputs, v, objective))),
                Some(y) if objective == 0 => Err(format!("non-finite objective ({y})")),
                y => Err(format!(
                    "non-finite objective '{}' ({})",
                    outputs.get(objective).map_or("?", String::as_str),
                    y.copied().unwrap_or(f64::NAN)
                )),
            },
            Err(e) => Err(e.to_string()),
        }
    }
}

/// The observations (the outputs other than the objective) by name.
fn observations(outputs: &[String], v: &[f64], objective: usize) -> Params {
    Params(
        outputs
            .iter()
            .zip(v)
            .enumerate()
            .filter(|(k, _)| *k != objective)
            .map(|(_, (n, x))| (n.clone(), *x))
            .collect(),
    )
}

/// A mean and the sample standard deviation (n − 1; 0 for one value).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spread {
    pub mean: f64,
    pub std: f64,
}

impl Spread {
    /// Values summed in order and divided once, as the engine has always told the mean (so a
    /// trial's y is bit-identical to earlier versions').
    pub fn of(values: &[f64]) -> Spread {
        let n = values.len().max(1) as f64;
        let mean = values.iter().sum::<f64>() / n;
        let std = match values.len() {
            0 | 1 => 0.0,
            k => {
                let ss: f64 = values.iter().map(|v| (v - mean) * (v - mean)).sum();
                (ss / (k - 1) as f64).sqrt()
            }
        };
        Spread { mean, std }
    }
}

/// What a trial's replicates add up to.
#[derive(Clone, Debug, PartialEq)]
pub struct Combined {
    /// The first failure (named by replicate when there are several); `None` when every
    /// replicate has a value.
    pub failure: Option<String>,
    /// The objective's mean and spread over the replicates (when none failed).
    pub y: Option<Spread>,
    /// Each observation's mean and spread, in the problem's order (when none failed).
    pub outputs: Vec<(String, Spread)>,
    /// Seconds spent in the replicates' evaluations.
    pub wall_time: f64,
}

impl Combined {
    /// `objective` indexes `outputs` (0: the first output, the default).
    pub fn of(replicates: &[ReplicateOutcome], outputs: &[String], objective: usize) -> Combined {
        let several = replicates.len() > 1;
        let mut ys = Vec::with_capacity(replicates.len());
        let mut obs: Vec<Params> = Vec::new();
        let mut failure = None;
        for r in replicates {
            match r.value(outputs, objective) {
                Ok((y, o)) => {
                    ys.push(y);
                    obs.push(o);
                }
                Err(m) => {
                    failure.get_or_insert_with(|| match several {
                        true => format!("replicate {}: {m}", r.replicate),
                        false => m,
                    });
                }
            }
        }
        let wall_time = replicates.iter().map(|r| r.wall_time).sum();
        if failure.is_some() {
            return Combined {
                failure,
                y: None,
                outputs: Vec::new(),
                wall_time,
            };
        }
        let names: Vec<String> = outputs
            .iter()
            .enumerate()
            .filter(|(k, _)| *k != objective)
            .map(|(_, n)| n.clone())
            .collect();
        let per_output = names
            .iter()
            .map(|name| {
                let values: Vec<f64> = obs.iter().filter_map(|o| o.get(name)).collect();
                (name.clone(), Spread::of(&values))
            })
            .filter(|(name, _)| obs.iter().all(|o| o.get(name).is_some()))
            .collect();
        Combined {
            failure: None,
            y: Some(Spread::of(&ys)),
            outputs: per_output,
            wall_time,
        }
    }

    /// The observations' means by name.
    pub fn output_means(&self) -> Params {
        Params(
            self.outputs
                .iter()
                .map(|(n, s)| (n.clone(), s.mean))
                .collect(),
        )
    }

    /// Every output's mean in the declared order of `outputs`, the objective's at `objective`
    /// (NaN for an output some replicate did not report); what the optimizer is told.
    pub fn values(&self, outputs: &[String], objective: usize) -> Option<Vec<f64>> {
        let y = self.y?;
        if outputs.is_empty() {
            return Some(vec![y.mean]);
        }
        Some(
            outputs
                .iter()
                .enumerate()
                .map(|(k, name)| match k == objective {
                    true => y.mean,
                    false => self
                        .outputs
                        .iter()
                        .find(|(n, _)| n == name)
                        .map_or(f64::NAN, |(_, s)| s.mean),
                })
                .collect(),
        )
    }

    /// The observations' spreads by name.
    pub fn output_stds(&self) -> Params {
        Params(
            self.outputs
                .iter()
                .map(|(n, s)| (n.clone(), s.std))
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rep(r: u64, v: Result<Vec<f64>, EvalError>) -> ReplicateOutcome {
        ReplicateOutcome {
            replicate: r,
            seed: r,
            outcome: v,
            wall_time: 0.5,
        }
    }

    #[test]
    fn mean_and_sample_spread_of_the_replicates() {
        let names: Vec<String> = ["J", "ise"].map(String::from).to_vec();
        let c = Combined::of(
            &[
                rep(0, Ok(vec![1.0, 10.0])),
                rep(1, Ok(vec![2.0, 20.0])),
                rep(2, Ok(vec![3.0, 30.0])),
            ],
            &names,
            0,
        );
        assert_eq!(c.failure, None);
        assert_eq!(
            c.y,
            Some(Spread {
                mean: 2.0,
                std: 1.0
            })
        );
        assert_eq!(
            c.outputs,
            vec![(
                "ise".into(),
                Spread {
                    mean: 20.0,
                    std: 10.0
                }
            )]
        );
        assert_eq!(c.wall_time, 1.5);
        // One replicate: no spread.
        let one = Combined::of(&[rep(0, Ok(vec![4.0, 1.0]))], &names, 0);
        assert_eq!(
            one.y,
            Some(Spread {
                mean: 4.0,
                std: 0.0
            })
        );
    }

    #[test]
    fn the_first_failure_fails_the_trial_named_by_replicate() {
        let names = vec!["y".to_string()];
        let c = Combined::of(
            &[
                rep(0, Ok(vec![1.0])),
                rep(1, Ok(vec![f64::NAN])),
                rep(2, Err(EvalError::Failed("diverged".into()))),
            ],
            &names,
            0,
        );
        assert_eq!(
            c.failure.as_deref(),
            Some("replicate 1: non-finite objective (NaN)")
        );
        assert!(c.y.is_none());
        let single = Combined::of(
            &[rep(0, Err(EvalError::Failed("diverged".into())))],
            &names,
            0,
        );
        assert_eq!(single.failure.as_deref(), Some("diverged"));
        let empty = Combined::of(&[rep(0, Ok(vec![]))], &names, 0);
        assert_eq!(
            empty.failure.as_deref(),
            Some("the evaluator returned no values")
        );
    }

    #[test]
    fn a_named_objective_and_every_output_in_declared_order() {
        let names: Vec<String> = ["J", "ise", "g"].map(String::from).to_vec();
        let c = Combined::of(
            &[
                rep(0, Ok(vec![1.0, 10.0, -1.0])),
                rep(1, Ok(vec![3.0, 20.0, -3.0])),
            ],
            &names,
            1,
        );
        assert_eq!(c.y.map(|s| s.mean), Some(15.0));
        assert_eq!(c.values(&names, 1), Some(vec![2.0, 15.0, -2.0]));
        assert_eq!(c.output_means().get("J"), Some(2.0));
        assert_eq!(c.output_means().get("ise"), None);
        let bad = Combined::of(&[rep(0, Ok(vec![1.0, f64::NAN, 0.0]))], &names, 1);
        assert_eq!(
            bad.failure.as_deref(),
            Some("non-finite objective 'ise' (NaN)")
        );
    }
}
