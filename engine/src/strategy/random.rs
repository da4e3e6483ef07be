//! Uniform random search: the baseline every model-based strategy must beat.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use super::ProposalContext;

/// Independent uniform points in the unit cube. It keeps no state: the caller's generator is
/// the only source of randomness, so a checkpoint of the generator is a checkpoint of the
/// strategy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RandomSearch;

impl RandomSearch {
    /// `n` points drawn uniformly from `[0, 1)^d`, `d = ctx.dim`, coordinate by coordinate in
    /// row order. History and pending points are ignored (that is the point of the baseline);
    /// the caller decides `n`, including any cap from the budget.
    pub fn propose(
        &mut self,
        ctx: &ProposalContext,
        n: usize,
        rng: &mut ChaCha8Rng,
    ) -> Vec<Vec<f64>> {
        let points = (0..n)
            .map(|_| (0..ctx.dim).map(|_| rng.random::<f64>()).collect())
            .collect();
        ctx.snap_all(points)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn ctx(dim: usize) -> ProposalContext<'static> {
        ProposalContext {
            dim,
            evaluated: &[],
            pending: &[],
            next_trial: 0,
            remaining: None,
            budget: None,
            space: None,
            constraints: &[],
        }
    }

    #[test]
    fn uniform_points_in_the_cube_deterministic_per_seed() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let pts = RandomSearch.propose(&ctx(3), 2000, &mut rng);
        assert_eq!(pts.len(), 2000);
        assert!(pts
            .iter()
            .all(|p| p.len() == 3 && p.iter().all(|v| (0.0..1.0).contains(v))));
        // Each coordinate's mean is near 1/2 (standard error 1/sqrt(12·2000) ≈ 0.0065).
        for j in 0..3 {
            let m = pts.iter().map(|p| p[j]).sum::<f64>() / 2000.0;
            assert!((m - 0.5).abs() < 0.03, "mean {m}");
        }
        let again = RandomSearch.propose(&ctx(3), 2000, &mut ChaCha8Rng::seed_from_u64(5));
        assert_eq!(pts, again);
        assert!(RandomSearch.propose(&ctx(3), 0, &mut rng).is_empty());
        let s = serde_json::to_string(&RandomSearch).unwrap();
        assert_eq!(
            serde_json::from_str::<RandomSearch>(&s).unwrap(),
            RandomSearch
        );
    }
}
