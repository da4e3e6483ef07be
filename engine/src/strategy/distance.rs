//! Distances from candidate points to the points a strategy must keep away from (evaluated,
//! failed and pending trials), shared by the candidate strategy, EI and the polishing step.

/// Smallest Euclidean distance from `x` to any point of `set` (∞ for an empty set).
pub fn min_distance(x: &[f64], set: &[Vec<f64>]) -> f64 {
    set.iter()
        .map(|s| s.iter().zip(x).map(|(a, b)| (a - b) * (a - b)).sum::<f64>())
        .fold(f64::INFINITY, f64::min)
        .sqrt()
}

/// [`min_distance`] of every candidate, with the known points stored coordinate-major so the
/// inner loop runs over points (vectorised; ~4x faster than row by row at 150 points in 5-D).
pub fn min_distances(cands: &[Vec<f64>], avoid: &[Vec<f64>]) -> Vec<f64> {
    let m = avoid.len();
    if m == 0 {
        return vec![f64::INFINITY; cands.len()];
    }
    let d = avoid[0].len();
    let mut cols = vec![0.0; d * m];
    for (j, a) in avoid.iter().enumerate() {
        for (k, v) in a.iter().enumerate() {
            cols[k * m + j] = *v;
        }
    }
    let mut acc = vec![0.0; m];
    cands
        .iter()
        .map(|c| {
            acc.iter_mut().for_each(|a| *a = 0.0);
            for (k, ck) in c.iter().enumerate() {
                for (a, v) in acc.iter_mut().zip(&cols[k * m..(k + 1) * m]) {
                    let t = ck - v;
                    *a += t * t;
                }
            }
            acc.iter().copied().fold(f64::INFINITY, f64::min).sqrt()
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn min_distances_match_the_row_by_row_distance() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let pts = |k: usize, rng: &mut ChaCha8Rng| -> Vec<Vec<f64>> {
            (0..k)
                .map(|_| (0..4).map(|_| rng.random::<f64>()).collect())
                .collect()
        };
        let cands = pts(50, &mut rng);
        let avoid = pts(37, &mut rng);
        let fast = min_distances(&cands, &avoid);
        for (c, f) in cands.iter().zip(&fast) {
            assert!((min_distance(c, &avoid) - f).abs() < 1e-12);
        }
        assert!(min_distances(&cands, &[]).iter().all(|v| v.is_infinite()));
    }
}
