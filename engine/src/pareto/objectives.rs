//! The optimizer's multi-objective layer: which outputs are the objectives, the Pareto archive
//! of the run, and the ParEGO scalar every strategy step searches.
//!
//! Each step draws a fresh weight vector from the simplex lattice with the run's RNG, normalises
//! every successful trial's objectives by the ranges observed so far and folds them with the
//! augmented Chebyshev function ([`super::parego`]); the strategy (candidate points, EI) fits
//! its kriging model to those scalars as it would to one objective. The archive is updated as
//! results arrive and checkpointed with the optimizer, so a resumed run continues bit for bit.

use super::archive::ParetoArchive;
use super::parego::{draw_weights, scalarise_by};
use rand::Rng;
use serde::{Deserialize, Serialize};

pub use krigopt_evaluators::roles::MAX_OBJECTIVES;

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MultiObjective {
    /// The objectives' positions in a trial's output vector.
    indices: Vec<usize>,
    archive: ParetoArchive,
}

impl MultiObjective {
    /// `indices` of two or three objectives among the outputs.
    pub fn new(indices: Vec<usize>) -> Self {
        MultiObjective {
            indices,
            archive: ParetoArchive::new(),
        }
    }

    pub fn count(&self) -> usize {
        self.indices.len()
    }

    pub fn indices(&self) -> &[usize] {
        &self.indices
    }

    pub fn archive(&self) -> &ParetoArchive {
        &self.archive
    }

    /// The objectives of an output vector in the minimised sense (`sign` = the direction's
    /// factor); `None` when one is missing or not finite.
    pub fn values(&self, outputs: &[f64], sign: f64) -> Option<Vec<f64>> {
        self.indices
            .iter()
            .map(|&k| outputs.get(k).copied().filter(|v| v.is_finite()))
            .map(|v| v.map(|v| sign * v))
            .collect()
    }

    /// Records a successful trial's outputs; returns whether it joined the front.
    pub fn observe(&mut self, trial: u64, outputs: &[f64], sign: f64) -> bool {
        match self.values(outputs, sign) {
            Some(v) => self.archive.insert(trial, &v),
            None => false,
        }
    }

    /// The scalar of each successful trial for this step: a weight vector drawn with `rng`,
    /// then ParEGO's normalised augmented Chebyshev value of every `(trial, outputs, feasible)`
    /// given (outputs in the problem's order, `sign` the direction's factor). The ranges of
    /// the normalisation are those of the feasible trials (of all, while none is feasible);
    /// infeasible trials get their true scalar too, since the constraint models, not the
    /// scalar, keep the search feasible. Returns the weights and the scalars in the order of
    /// `trials`.
    pub fn scalarised<R: Rng + ?Sized>(
        &self,
        trials: &[(u64, &[f64], bool)],
        sign: f64,
        rng: &mut R,
    ) -> (Vec<f64>, Vec<(u64, f64)>) {
        let weights = draw_weights(self.count(), rng);
        let mut ids = Vec::with_capacity(trials.len());
        let mut rows = Vec::with_capacity(trials.len());
        let mut reference = Vec::new();
        for (id, outputs, feasible) in trials {
            if let Some(v) = self.values(outputs, sign) {
                ids.push(*id);
                if *feasible {
                    reference.push(v.clone());
                }
                rows.push(v);
            }
        }
        let scalars = scalarise_by(&rows, &reference, &weights);
        (weights, ids.into_iter().zip(scalars).collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn values_pick_and_sign_the_objectives() {
        let m = MultiObjective::new(vec![2, 0]);
        assert_eq!(m.values(&[1.0, 9.0, 3.0], 1.0), Some(vec![3.0, 1.0]));
        assert_eq!(m.values(&[1.0, 9.0, 3.0], -1.0), Some(vec![-3.0, -1.0]));
        assert_eq!(m.values(&[1.0, 9.0], 1.0), None, "a missing objective");
        assert_eq!(m.values(&[f64::NAN, 9.0, 3.0], 1.0), None);
    }

    #[test]
    fn the_archive_follows_the_outputs() {
        let mut m = MultiObjective::new(vec![0, 1]);
        assert!(m.observe(0, &[2.0, 2.0, 100.0], 1.0));
        assert!(m.observe(1, &[1.0, 3.0, -100.0], 1.0));
        assert!(
            !m.observe(2, &[3.0, 3.0, -1e9], 1.0),
            "dominated; output 2 is no objective"
        );
        assert!(m.observe(3, &[0.5, 0.5, 0.0], 1.0));
        assert_eq!(m.archive().trials(), vec![3]);
    }

    #[test]
    fn scalars_are_parego_values_under_the_drawn_weights() {
        let m = MultiObjective::new(vec![0, 1]);
        let a = [0.0, 10.0];
        let b = [10.0, 0.0];
        let c = [5.0, 5.0];
        let trials: Vec<(u64, &[f64], bool)> = vec![(4, &a, true), (7, &b, true), (9, &c, true)];
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let (w, s) = m.scalarised(&trials, 1.0, &mut rng);
        assert_eq!(s.iter().map(|p| p.0).collect::<Vec<_>>(), vec![4, 7, 9]);
        // Normalised (0,1), (1,0), (0.5,0.5); by hand with the drawn weights.
        let by_hand =
            |f: [f64; 2]| (w[0] * f[0]).max(w[1] * f[1]) + 0.05 * (w[0] * f[0] + w[1] * f[1]);
        for (got, f) in s.iter().zip([[0.0, 1.0], [1.0, 0.0], [0.5, 0.5]]) {
            assert!((got.1 - by_hand(f)).abs() < 1e-15);
        }
        // The same seed draws the same weights: the step is reproducible.
        let (w2, _) = m.scalarised(&trials, 1.0, &mut ChaCha8Rng::seed_from_u64(2));
        assert_eq!(w, w2);
    }

    #[test]
    fn feasible_trials_set_the_normalisation() {
        let m = MultiObjective::new(vec![0, 1]);
        let a = [0.0, 10.0];
        let b = [10.0, 0.0];
        // Infeasible, far outside the feasible ranges: normalised (3, -1) by (a, b)'s ranges.
        let c = [30.0, -10.0];
        let trials: Vec<(u64, &[f64], bool)> = vec![(1, &a, true), (2, &b, true), (3, &c, false)];
        let (w, s) = m.scalarised(&trials, 1.0, &mut ChaCha8Rng::seed_from_u64(5));
        let by_hand =
            |f: [f64; 2]| (w[0] * f[0]).max(w[1] * f[1]) + 0.05 * (w[0] * f[0] + w[1] * f[1]);
        for (got, f) in s.iter().zip([[0.0, 1.0], [1.0, 0.0], [3.0, -1.0]]) {
            assert!((got.1 - by_hand(f)).abs() < 1e-15, "{got:?} vs {f:?}");
        }
        // None feasible: the ranges of all trials.
        let none: Vec<(u64, &[f64], bool)> = vec![(1, &a, false), (3, &c, false)];
        let (w, s) = m.scalarised(&none, 1.0, &mut ChaCha8Rng::seed_from_u64(5));
        let by_hand =
            |f: [f64; 2]| (w[0] * f[0]).max(w[1] * f[1]) + 0.05 * (w[0] * f[0] + w[1] * f[1]);
        for (got, f) in s.iter().zip([[0.0, 1.0], [1.0, 0.0]]) {
            assert!((got.1 - by_hand(f)).abs() < 1e-15, "{got:?} vs {f:?}");
        }
    }
}
