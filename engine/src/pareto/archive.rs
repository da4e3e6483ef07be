//! The Pareto archive: the non-dominated trials of a run, kept as results arrive.
//!
//! The archive is a function of the *set* of successful trials, not of the order they were told
//! in: a point enters when no member dominates or equals it, and evicts the members it
//! dominates; of two trials with equal objective vectors the one with the lower trial number is
//! kept. It is a plain serialisable value, so it goes into a checkpoint with the optimizer.

use serde::{Deserialize, Serialize};

/// Whether `a` Pareto-dominates `b` (minimisation): no worse in every objective and better in
/// at least one.
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    let mut better = false;
    for (x, y) in a.iter().zip(b) {
        if x > y {
            return false;
        }
        if x < y {
            better = true;
        }
    }
    better
}

/// One member: a trial and its objective vector (minimised sense).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Member {
    pub trial: u64,
    pub values: Vec<f64>,
}

/// The non-dominated set, ordered by trial number.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ParetoArchive {
    members: Vec<Member>,
}

impl ParetoArchive {
    pub fn new() -> Self {
        Self::default()
    }

    /// Offers trial `trial` with objective vector `values`; returns whether it joined the
    /// front. Non-finite values never join (a caller records such trials as failures).
    pub fn insert(&mut self, trial: u64, values: &[f64]) -> bool {
        if values.iter().any(|v| !v.is_finite()) {
            return false;
        }
        for m in &self.members {
            if dominates(&m.values, values) {
                return false;
            }
            if m.values.as_slice() == values && m.trial < trial {
                return false;
            }
        }
        self.members
            .retain(|m| !(dominates(values, &m.values) || m.values.as_slice() == values));
        let at = self.members.partition_point(|m| m.trial < trial);
        self.members.insert(
            at,
            Member {
                trial,
                values: values.to_vec(),
            },
        );
        true
    }

    pub fn members(&self) -> &[Member] {
        &self.members
    }

    pub fn len(&self) -> usize {
        self.members.len()
    }

    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// The members' trial numbers, ascending.
    pub fn trials(&self) -> Vec<u64> {
        self.members.iter().map(|m| m.trial).collect()
    }

    /// The members' objective vectors (minimised sense), in trial order.
    pub fn points(&self) -> Vec<Vec<f64>> {
        self.members.iter().map(|m| m.values.clone()).collect()
    }

    pub fn contains(&self, trial: u64) -> bool {
        self.members
            .binary_search_by_key(&trial, |m| m.trial)
            .is_ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::seq::SliceRandom;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn dominance_by_hand() {
        assert!(dominates(&[1.0, 2.0], &[1.0, 3.0]));
        assert!(dominates(&[0.0, 0.0], &[1.0, 1.0]));
        assert!(
            !dominates(&[1.0, 2.0], &[1.0, 2.0]),
            "equal is not dominance"
        );
        assert!(!dominates(&[1.0, 3.0], &[2.0, 2.0]), "a trade-off");
        assert!(!dominates(&[2.0, 2.0], &[1.0, 3.0]));
    }

    #[test]
    fn a_small_front_by_hand() {
        let mut a = ParetoArchive::new();
        assert!(a.insert(0, &[3.0, 3.0]));
        assert!(a.insert(1, &[1.0, 4.0]), "a trade-off joins");
        assert!(a.insert(2, &[2.0, 2.0]), "dominates trial 0");
        assert_eq!(a.trials(), vec![1, 2]);
        assert!(!a.insert(3, &[2.5, 2.5]), "dominated by trial 2");
        assert!(!a.insert(4, &[2.0, 2.0]), "equal to trial 2, later");
        assert!(!a.insert(5, &[1.0, f64::NAN]));
        assert_eq!(a.trials(), vec![1, 2]);
    }

    /// The front computed the slow way: every point no other point dominates, and of equal
    /// points the lowest trial number.
    fn brute_force(points: &[(u64, Vec<f64>)]) -> Vec<u64> {
        let mut out: Vec<u64> = points
            .iter()
            .filter(|(t, p)| {
                !points
                    .iter()
                    .any(|(s, q)| dominates(q, p) || (q == p && s < t))
            })
            .map(|(t, _)| *t)
            .collect();
        out.sort();
        out
    }

    #[test]
    fn properties_on_random_streams() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for case in 0..60 {
            let d = 2 + case % 2;
            let n = 1 + (case * 7) % 80;
            // Coarse values make ties and duplicates common.
            let points: Vec<(u64, Vec<f64>)> = (0..n as u64)
                .map(|t| {
                    let p = (0..d)
                        .map(|_| (rng.random::<f64>() * 6.0).floor())
                        .collect();
                    (t, p)
                })
                .collect();
            let mut order = points.clone();
            order.shuffle(&mut rng);
            let mut a = ParetoArchive::new();
            for (t, p) in &order {
                a.insert(*t, p);
            }
            // No member dominates another, and members are distinct vectors.
            for m in a.members() {
                for o in a.members() {
                    assert!(!dominates(&m.values, &o.values), "case {case}");
                    if m.trial != o.trial {
                        assert_ne!(m.values, o.values, "case {case}");
                    }
                }
            }
            // Every evaluated point is dominated by or equal to a member.
            for (_, p) in &points {
                assert!(
                    a.members()
                        .iter()
                        .any(|m| dominates(&m.values, p) || &m.values == p),
                    "case {case}: {p:?} not covered"
                );
            }
            // The archive is the brute-force front, whatever the order of insertion.
            assert_eq!(a.trials(), brute_force(&points), "case {case}");
        }
    }

    #[test]
    fn serde_round_trip() {
        let mut a = ParetoArchive::new();
        a.insert(4, &[0.1, 0.7]);
        a.insert(9, &[0.3, 0.2]);
        let text = serde_json::to_string(&a).unwrap();
        let back: ParetoArchive = serde_json::from_str(&text).unwrap();
        assert_eq!(back, a);
        let bytes = bincode::serde::encode_to_vec(&a, bincode::config::standard()).unwrap();
        let (back, _): (ParetoArchive, usize) =
            bincode::serde::decode_from_slice(&bytes, bincode::config::standard()).unwrap();
        assert_eq!(back, a);
    }
}
