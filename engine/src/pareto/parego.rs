//! ParEGO's scalarisation (Knowles, "ParEGO: a hybrid algorithm with on-line landscape
//! approximation for expensive multiobjective optimization problems", IEEE TEVC 10(1), 2006):
//! at every step the objectives are normalised to [0, 1] by the ranges observed so far and
//! folded into one value with the augmented Chebyshev function under a weight vector drawn
//! from a simplex lattice. The single-objective strategies then search that value; over many
//! steps the changing weights spread the points along the front.

use rand::Rng;

/// The augmentation coefficient ρ of the augmented Chebyshev function (Knowles 2006, eq. 2).
pub const RHO: f64 = 0.05;

/// The fewest weight vectors the lattice should hold: Knowles uses s = 10 for two objectives
/// (11 vectors) and s = 4 for three (15 vectors), the smallest s with at least 11 vectors in
/// each case.
pub const MIN_WEIGHTS: usize = 11;

/// The lattice parameter s for `k` objectives: the smallest s whose simplex lattice has at
/// least [`MIN_WEIGHTS`] vectors (10 for k = 2, 4 for k = 3).
pub fn lattice_parameter(k: usize) -> usize {
    let mut s = 1;
    while lattice_count(s, k) < MIN_WEIGHTS {
        s += 1;
    }
    s
}

/// The number of vectors of the lattice `{λ : λ_j ∈ {0, 1/s, …, 1}, Σ λ_j = 1}`, C(s+k−1, k−1).
fn lattice_count(s: usize, k: usize) -> usize {
    if k <= 1 {
        return 1;
    }
    let mut c: usize = 1;
    for i in 1..k {
        c = c * (s + i) / i;
    }
    c
}

/// Every weight vector of the simplex lattice for `k` objectives with s =
/// [`lattice_parameter`]`(k)`, in lexicographic order of the integer numerators.
pub fn lattice_weights(k: usize) -> Vec<Vec<f64>> {
    let s = lattice_parameter(k);
    let mut out = Vec::new();
    let mut current = Vec::with_capacity(k);
    fill(k, s, s, &mut current, &mut out);
    out
}

fn fill(k: usize, s: usize, left: usize, current: &mut Vec<usize>, out: &mut Vec<Vec<f64>>) {
    if current.len() + 1 == k {
        current.push(left);
        out.push(current.iter().map(|&l| l as f64 / s as f64).collect());
        current.pop();
        return;
    }
    for l in 0..=left {
        current.push(l);
        fill(k, s, left - l, current, out);
        current.pop();
    }
}

/// One weight vector of the lattice, drawn uniformly with the run's RNG.
pub fn draw_weights<R: Rng + ?Sized>(k: usize, rng: &mut R) -> Vec<f64> {
    let mut all = lattice_weights(k);
    let i = rng.random_range(0..all.len());
    all.swap_remove(i)
}

/// Each objective mapped to [0, 1] by the range observed over `values` (rows are points,
/// columns objectives). An objective of zero spread maps to 0.
pub fn normalise(values: &[Vec<f64>]) -> Vec<Vec<f64>> {
    normalise_by(values, values)
}

/// Each objective of `values` mapped by the range observed over `reference` (the range of
/// `values` itself when `reference` is empty), so points outside that range fall outside
/// [0, 1]. With constraints the reference is the feasible trials: an infeasible region's
/// objective values (a diverged simulation, say) must not squeeze the feasible ones together.
pub fn normalise_by(values: &[Vec<f64>], reference: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let reference = if reference.is_empty() {
        values
    } else {
        reference
    };
    let Some(first) = reference.first() else {
        return Vec::new();
    };
    let k = first.len();
    let mut lo = vec![f64::INFINITY; k];
    let mut hi = vec![f64::NEG_INFINITY; k];
    for v in reference {
        for j in 0..k {
            lo[j] = lo[j].min(v[j]);
            hi[j] = hi[j].max(v[j]);
        }
    }
    values
        .iter()
        .map(|v| {
            (0..k)
                .map(|j| {
                    let spread = hi[j] - lo[j];
                    if spread > 0.0 {
                        (v[j] - lo[j]) / spread
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

/// The augmented Chebyshev function `max_j λ_j f_j + ρ Σ_j λ_j f_j` (Knowles 2006, eq. 2).
pub fn augmented_chebyshev(f: &[f64], weights: &[f64], rho: f64) -> f64 {
    let mut max = f64::NEG_INFINITY;
    let mut sum = 0.0;
    for (v, w) in f.iter().zip(weights) {
        let t = w * v;
        max = max.max(t);
        sum += t;
    }
    max + rho * sum
}

/// ParEGO's scalar for every point: normalise by the observed ranges, then the augmented
/// Chebyshev function with `weights` and ρ = [`RHO`].
pub fn scalarise(values: &[Vec<f64>], weights: &[f64]) -> Vec<f64> {
    scalarise_by(values, values, weights)
}

/// ParEGO's scalar for every point of `values`, normalised by the ranges of `reference`
/// ([`normalise_by`]).
pub fn scalarise_by(values: &[Vec<f64>], reference: &[Vec<f64>], weights: &[f64]) -> Vec<f64> {
    normalise_by(values, reference)
        .iter()
        .map(|f| augmented_chebyshev(f, weights, RHO))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pareto::dominates;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn knowles_lattices() {
        // Knowles 2006: s = 10 gives 11 vectors for two objectives, s = 4 gives 15 for three.
        assert_eq!(lattice_parameter(2), 10);
        assert_eq!(lattice_parameter(3), 4);
        let w2 = lattice_weights(2);
        assert_eq!(w2.len(), 11);
        assert_eq!(w2[0], vec![0.0, 1.0]);
        assert_eq!(w2[10], vec![1.0, 0.0]);
        assert!((w2[3][0] - 0.3).abs() < 1e-15 && (w2[3][1] - 0.7).abs() < 1e-15);
        let w3 = lattice_weights(3);
        assert_eq!(w3.len(), 15);
        for w in w2.iter().chain(&w3) {
            assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12, "{w:?}");
            assert!(w.iter().all(|&v| v >= 0.0));
        }
        // All distinct.
        for (i, a) in w3.iter().enumerate() {
            for b in &w3[i + 1..] {
                assert_ne!(a, b);
            }
        }
    }

    #[test]
    fn chebyshev_by_hand() {
        // λ = (0.3, 0.7), f = (1, 0.5): max(0.3, 0.35) + 0.05·(0.3 + 0.35) = 0.3825.
        let v = augmented_chebyshev(&[1.0, 0.5], &[0.3, 0.7], RHO);
        assert!((v - 0.3825).abs() < 1e-15, "{v}");
        // Normalisation: objective 0 spans [2, 6], objective 1 is constant.
        let n = normalise(&[vec![2.0, 5.0], vec![6.0, 5.0], vec![3.0, 5.0]]);
        assert_eq!(n, vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.25, 0.0]]);
        let s = scalarise(
            &[vec![0.0, 10.0], vec![10.0, 0.0], vec![5.0, 5.0]],
            &[0.5, 0.5],
        );
        // Normalised (0,1), (1,0), (0.5,0.5): 0.5 + 0.05·0.5, same, 0.25 + 0.05·0.5.
        assert!((s[0] - 0.525).abs() < 1e-15 && (s[1] - 0.525).abs() < 1e-15);
        assert!((s[2] - 0.275).abs() < 1e-15);
    }

    #[test]
    fn the_minimiser_of_the_scalar_is_pareto_optimal() {
        // With ρ > 0 and positive weights the augmented Chebyshev function is strictly
        // monotone, so its minimiser over a set is never dominated (Miettinen 1999, thm 3.4.6).
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for _ in 0..200 {
            let pts: Vec<Vec<f64>> = (0..30)
                .map(|_| {
                    vec![
                        rng.random::<f64>(),
                        rng.random::<f64>(),
                        rng.random::<f64>(),
                    ]
                })
                .collect();
            let w = draw_weights(3, &mut rng);
            let s = scalarise(&pts, &w);
            let best = (0..pts.len())
                .min_by(|&a, &b| s[a].total_cmp(&s[b]))
                .unwrap();
            assert!(
                !pts.iter().any(|q| dominates(q, &pts[best])),
                "weights {w:?}: the minimiser is dominated"
            );
        }
    }

    #[test]
    fn draws_cover_the_lattice_and_follow_the_seed() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let all = lattice_weights(2);
        let mut seen = vec![false; all.len()];
        for _ in 0..500 {
            let w = draw_weights(2, &mut rng);
            let i = all.iter().position(|a| *a == w).unwrap();
            seen[i] = true;
        }
        assert!(seen.iter().all(|&s| s));
        let a: Vec<_> = (0..5)
            .map(|_| draw_weights(2, &mut ChaCha8Rng::seed_from_u64(9)))
            .collect();
        assert!(a.windows(2).all(|p| p[0] == p[1]));
    }
}
