//! Initial designs in the unit cube `[0, 1]^d`.
//!
//! The paper (Pan & Das, §IV, Fig. 3) starts the kriging loop from a *symmetric* Latin hypercube
//! (SLHD): a compromise between a plain Latin hypercube, which may leave large holes, and an
//! optimised space-filling design, which is expensive to build. We build the SLHD of Ye, Li &
//! Sudjianto, "Algorithmic construction of optimal symmetric Latin hypercube designs", J. Stat.
//! Plan. Inference 90 (2000), in the simple randomised form pySOT uses (no optimisation
//! step; our optional best-of-k maximin selection takes its place).
//!
//! Every design is redrawn until `rank([1, S]) = d + 1`, so that at least a linear trend can be
//! fitted to it (the kriging regression matrix `F` of degree 1 must have full column rank).
//!
//! All randomness comes from the caller's [`ChaCha8Rng`], so a design is a pure function of the
//! seed and the arguments.

use std::fmt;
use std::str::FromStr;

use crate::sampling::shuffle;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// How many draws [`initial_design`] makes for one valid design before it gives up.
///
/// Once `n` is large enough for the rank to be possible, a random draw is rank deficient with
/// small probability (for an SLHD at the minimum `n = 2d` it happens when two top-half columns
/// come out parallel); 1000 draws make a spurious failure astronomically unlikely while keeping
/// a truly hopeless request (which the size checks should already have caught) cheap.
pub const MAX_REDRAWS: usize = 1000;

/// Relative tolerance of the rank check: a column counts as independent when its component
/// orthogonal to the previous columns is longer than `RANK_RTOL` times the column itself.
///
/// Rounding leaves residuals of order `n·eps ≈ 1e-14` in an exactly dependent column; any design
/// whose trend matrix is closer to singular than 1e-10 would make the kriging regression
/// useless anyway, so it is rejected as well.
pub const RANK_RTOL: f64 = 1e-10;

/// The kind of initial design.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Design {
    /// Symmetric Latin hypercube (Ye, Li & Sudjianto 2000), the paper's choice.
    #[default]
    Slhd,
    /// Plain Latin hypercube: one uniformly random point in each cell of every column.
    Lhs,
}

impl Design {
    /// The name used in configuration files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Design::Slhd => "slhd",
            Design::Lhs => "lhs",
        }
    }

    /// The smallest number of points for which `rank([1, S]) = d + 1` is possible.
    ///
    /// A plain LHS needs `d + 1` points. An SLHD needs `2d`: its rows come in pairs mirrored
    /// about the centre of the cube, so after centring each pair contributes one direction
    /// (`x` and `−x`), the middle row of an odd design contributes none, and the centred columns
    /// are orthogonal to the column of ones. Hence `rank([1, S]) = 1 + rank(S − ½) ≤ 1 + ⌊n/2⌋`.
    pub fn min_points(self, d: usize) -> usize {
        match self {
            Design::Slhd => (2 * d).max(d + 1),
            Design::Lhs => d + 1,
        }
    }
}

impl fmt::Display for Design {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Design {
    type Err = DesignError;

    /// Parses `"slhd"` or `"lhs"` (case-insensitive, surrounding whitespace ignored).
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_lowercase().as_str() {
            "slhd" => Ok(Design::Slhd),
            "lhs" => Ok(Design::Lhs),
            _ => Err(DesignError::UnknownKind(s.to_string())),
        }
    }
}

/// Why no design could be produced.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum DesignError {
    #[error("unknown design '{0}': expected 'slhd' or 'lhs'")]
    UnknownKind(String),
    #[error("an initial design needs at least one input, found d = 0")]
    NoInputs,
    #[error(
        "a {kind} design in d = {d} dimensions needs at least {min} points so that \
         rank([1, S]) = d + 1 = {rank}, found n = {n}"
    )]
    TooFewPoints {
        kind: Design,
        n: usize,
        d: usize,
        min: usize,
        rank: usize,
    },
    #[error("best_of must be at least 1, found 0")]
    ZeroBestOf,
    #[error(
        "no {kind} design with n = {n} points in d = {d} dimensions reached rank([1, S]) = d + 1 \
         in {tries} draws"
    )]
    RankNotReached {
        kind: Design,
        n: usize,
        d: usize,
        tries: usize,
    },
}

/// An `n`-point design of the given kind in `[0, 1]^d` with `rank([1, S]) = d + 1`.
///
/// Each candidate design is redrawn (up to [`MAX_REDRAWS`] times) until it passes the rank
/// check. With `best_of = k > 1`, `k` valid designs are drawn and the one with the largest
/// minimum pairwise distance (maximin) is kept; ties keep the earliest, so `best_of = 1` returns
/// exactly the first valid draw and a larger `k` is never worse than it.
///
/// Errors: `d = 0`, `best_of = 0`, `n` below [`Design::min_points`] (the rank is then
/// impossible, not merely unlikely), or no valid draw within the redraw limit.
pub fn initial_design(
    kind: Design,
    n: usize,
    d: usize,
    best_of: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Vec<f64>>, DesignError> {
    if d == 0 {
        return Err(DesignError::NoInputs);
    }
    if best_of == 0 {
        return Err(DesignError::ZeroBestOf);
    }
    let min = kind.min_points(d);
    if n < min {
        return Err(DesignError::TooFewPoints {
            kind,
            n,
            d,
            min,
            rank: d + 1,
        });
    }
    let mut best: Option<(f64, Vec<Vec<f64>>)> = None;
    for _ in 0..best_of {
        let design = valid_draw(kind, n, d, rng)?;
        let dist = min_pairwise_distance(&design);
        // Strictly greater: ties keep the earlier draw.
        if best.as_ref().is_none_or(|(b, _)| dist > *b) {
            best = Some((dist, design));
        }
    }
    // best_of >= 1, so at least one draw was stored.
    best.map(|(_, s)| s).ok_or(DesignError::ZeroBestOf)
}

/// One draw that passes the rank check, or an error after [`MAX_REDRAWS`] failures.
fn valid_draw(
    kind: Design,
    n: usize,
    d: usize,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Vec<f64>>, DesignError> {
    for _ in 0..MAX_REDRAWS {
        let s = match kind {
            Design::Slhd => symmetric_latin_hypercube(n, d, rng),
            Design::Lhs => latin_hypercube(n, d, rng),
        };
        if trend_rank(&s) == d + 1 {
            return Ok(s);
        }
    }
    Err(DesignError::RankNotReached {
        kind,
        n,
        d,
        tries: MAX_REDRAWS,
    })
}

/// The integer levels `1..=n` of a symmetric Latin hypercube, row by row (`n` rows of `d`).
///
/// Construction (Ye, Li & Sudjianto 2000, as in pySOT's `SymmetricLatinHypercube`):
/// - the first column is `1, 2, ..., n` (any column may be fixed: permuting rows does not change
///   the design as a point set);
/// - for each other column `j` and each top-half row `i < ⌊n/2⌋`, the level is `i + 1` or
///   `n − i` with probability ½ each; the top half of the column is then shuffled;
/// - the bottom half mirrors the top: `row[n − 1 − i] = n + 1 − row[i]`;
/// - for odd `n` the middle row sits at the middle level `(n + 1)/2` in every column.
///
/// Each pair `{i + 1, n − i}` appears once in the top half (after the shuffle, in some row) and
/// its mirror in the bottom half, so every column is a permutation of `1..=n` (Latin), and the
/// design is symmetric about the centre of the cube.
pub fn symmetric_latin_hypercube_levels(
    n: usize,
    d: usize,
    rng: &mut ChaCha8Rng,
) -> Vec<Vec<usize>> {
    let mut rows = vec![vec![0usize; d]; n];
    let half = n / 2;
    for (i, row) in rows.iter_mut().enumerate() {
        if d > 0 {
            row[0] = i + 1;
        }
    }
    if n % 2 == 1 {
        rows[half].iter_mut().for_each(|v| *v = half + 1);
    }
    let mut column = vec![0usize; half];
    for j in 1..d {
        for (i, c) in column.iter_mut().enumerate() {
            *c = if rng.random::<f64>() < 0.5 {
                i + 1
            } else {
                n - i
            };
        }
        shuffle(&mut column, rng);
        for (i, &c) in column.iter().enumerate() {
            rows[i][j] = c;
        }
    }
    for i in 0..half {
        for j in 0..d {
            rows[n - 1 - i][j] = n + 1 - rows[i][j];
        }
    }
    rows
}

/// A symmetric Latin hypercube of `n` points in `[0, 1]^d` (no rank check; see
/// [`initial_design`]).
///
/// Level `l ∈ 1..=n` maps to the centre of its cell, `(l − 0.5)/n`. pySOT instead maps levels
/// onto the bounds including the corners, `(l − 1)/(n − 1)`. We use cell centres because (a) the
/// design is then a Latin hypercube in the usual sense, exactly one point in each of the `n`
/// equal cells `[(l−1)/n, l/n)` of every coordinate, like [`latin_hypercube`]; (b) it never
/// evaluates a box corner or face, where simulation models are most often at their limits
/// (e.g. a controller gain of exactly zero); (c) it is defined for `n = 1`. Symmetry about the
/// centre ½ holds with either map. The integer levels are available from
/// [`symmetric_latin_hypercube_levels`] for a caller who wants pySOT's mapping.
pub fn symmetric_latin_hypercube(n: usize, d: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let nf = n as f64;
    symmetric_latin_hypercube_levels(n, d, rng)
        .into_iter()
        .map(|row| row.into_iter().map(|l| (l as f64 - 0.5) / nf).collect())
        .collect()
}

/// A plain Latin hypercube of `n` points in `[0, 1]^d` (no rank check): in every column each of
/// the `n` cells `[k/n, (k+1)/n)` holds exactly one point, placed uniformly at random in it; the
/// columns' cell orders are independent random permutations.
pub fn latin_hypercube(n: usize, d: usize, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
    let nf = n as f64;
    let mut rows = vec![vec![0.0; d]; n];
    let mut perm: Vec<usize> = (0..n).collect();
    for j in 0..d {
        for (k, p) in perm.iter_mut().enumerate() {
            *p = k;
        }
        shuffle(&mut perm, rng);
        for (i, row) in rows.iter_mut().enumerate() {
            // random::<f64>() is in [0, 1), so the point stays inside its cell; the min guards
            // against (k + u)/n rounding up to the next cell's edge.
            let v = (perm[i] as f64 + rng.random::<f64>()) / nf;
            row[j] = v.min(1.0);
        }
    }
    rows
}

/// The numerical rank of `[1, S]` for a design `S` (rows are points): the number of columns of
/// `[1, S]` that are linearly independent of the columns before them.
///
/// Modified Gram–Schmidt with one re-orthogonalisation pass ("twice is enough"), which keeps the
/// basis orthogonal to working precision even for nearly dependent columns. A column is
/// accepted when its residual exceeds [`RANK_RTOL`] times its original norm; rejected columns
/// are skipped, so the count is the rank. Cost `O(n d²)`, trivial next to a kriging fit.
pub fn trend_rank(s: &[Vec<f64>]) -> usize {
    let n = s.len();
    let d = s.first().map_or(0, |r| r.len());
    let mut basis: Vec<Vec<f64>> = Vec::with_capacity(d + 1);
    let mut col = vec![0.0; n];
    for j in 0..=d {
        for (i, c) in col.iter_mut().enumerate() {
            *c = if j == 0 {
                1.0
            } else {
                s[i].get(j - 1).copied().unwrap_or(0.0)
            };
        }
        let norm0 = norm(&col);
        if norm0 == 0.0 || !norm0.is_finite() {
            continue;
        }
        for _pass in 0..2 {
            for q in &basis {
                let dot: f64 = q.iter().zip(&col).map(|(a, b)| a * b).sum();
                col.iter_mut().zip(q).for_each(|(c, qi)| *c -= dot * qi);
            }
        }
        let r = norm(&col);
        if r > RANK_RTOL * norm0 {
            basis.push(col.iter().map(|c| c / r).collect());
        }
    }
    basis.len()
}

/// The smallest Euclidean distance between two rows (`+∞` for fewer than two rows).
pub fn min_pairwise_distance(s: &[Vec<f64>]) -> f64 {
    let mut best = f64::INFINITY;
    for (i, a) in s.iter().enumerate() {
        for b in &s[i + 1..] {
            let d2: f64 = a.iter().zip(b).map(|(x, y)| (x - y) * (x - y)).sum();
            best = best.min(d2);
        }
    }
    best.sqrt()
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rng(seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(seed)
    }

    /// Each column has exactly one point in each of the n cells [k/n, (k+1)/n).
    fn assert_latin(s: &[Vec<f64>], n: usize, d: usize) {
        assert_eq!(s.len(), n);
        for j in 0..d {
            let mut seen = vec![false; n];
            for row in s {
                assert_eq!(row.len(), d);
                let v = row[j];
                assert!((0.0..=1.0).contains(&v), "{v} outside the cube");
                let cell = ((v * n as f64).floor() as usize).min(n - 1);
                assert!(!seen[cell], "column {j}: cell {cell} holds two points");
                seen[cell] = true;
            }
            assert!(seen.iter().all(|&b| b));
        }
    }

    #[test]
    fn slhd_is_latin_and_symmetric_for_odd_and_even_n() {
        for &(n, d) in &[
            (12, 5),
            (13, 5),
            (2, 1),
            (3, 1),
            (7, 3),
            (10, 5),
            (50, 5),
            (1, 3),
        ] {
            let mut r = rng(n as u64 * 31 + d as u64);
            let s = symmetric_latin_hypercube(n, d, &mut r);
            assert_latin(&s, n, d);
            for i in 0..n {
                for j in 0..d {
                    let mirror = 1.0 - s[n - 1 - i][j];
                    assert!(
                        (s[i][j] - mirror).abs() < 1e-15,
                        "n={n}: row {i} is not the mirror of row {}",
                        n - 1 - i
                    );
                }
            }
            if n % 2 == 1 {
                assert!(s[n / 2].iter().all(|&v| (v - 0.5).abs() < 1e-15));
            }
            // First column is the levels in order.
            for (i, row) in s.iter().enumerate() {
                assert!((row[0] - (i as f64 + 0.5) / n as f64).abs() < 1e-15);
            }
        }
    }

    #[test]
    fn slhd_levels_follow_the_construction() {
        let mut r = rng(7);
        let n = 9;
        let lv = symmetric_latin_hypercube_levels(n, 4, &mut r);
        for j in 0..4 {
            for i in 0..n / 2 {
                // The top half holds one of each pair {k + 1, n − k}.
                let v = lv[i][j];
                assert!(v >= 1 && v <= n && v != n / 2 + 1);
                assert_eq!(lv[n - 1 - i][j], n + 1 - v);
            }
            assert_eq!(lv[n / 2][j], n / 2 + 1);
        }
    }

    #[test]
    fn lhs_is_latin() {
        for &(n, d) in &[(1, 1), (6, 5), (11, 2), (50, 5)] {
            let s = latin_hypercube(n, d, &mut rng(n as u64));
            assert_latin(&s, n, d);
        }
    }

    #[test]
    fn initial_designs_reach_full_trend_rank() {
        for kind in [Design::Slhd, Design::Lhs] {
            for d in 1..=6 {
                let n = kind.min_points(d);
                for seed in 0..20 {
                    let s = initial_design(kind, n, d, 1, &mut rng(seed)).unwrap();
                    assert_eq!(s.len(), n);
                    assert_eq!(trend_rank(&s), d + 1, "{kind} n={n} d={d} seed={seed}");
                }
            }
        }
        let s = initial_design(Design::Slhd, 50, 5, 1, &mut rng(1)).unwrap();
        assert_latin(&s, 50, 5);
    }

    #[test]
    fn rank_check_detects_dependence() {
        // A point on a line in 2-D: rank([1, S]) = 2 < 3.
        let line: Vec<Vec<f64>> = (0..5)
            .map(|i| vec![i as f64 / 4.0, i as f64 / 4.0])
            .collect();
        assert_eq!(trend_rank(&line), 2);
        // A constant column is dependent on the ones column.
        let flat = vec![vec![0.5, 0.1], vec![0.5, 0.9], vec![0.5, 0.3]];
        assert_eq!(trend_rank(&flat), 2);
        let good = vec![vec![0.0, 0.0], vec![1.0, 0.0], vec![0.0, 1.0]];
        assert_eq!(trend_rank(&good), 3);
        // Tiny perturbation within rounding is still dependent.
        let mut nearly = line.clone();
        nearly[2][1] += 1e-15;
        assert_eq!(trend_rank(&nearly), 2);
        assert_eq!(trend_rank(&[]), 0);
    }

    #[test]
    fn a_symmetric_design_of_n_below_2d_is_rank_deficient() {
        // Why min_points(Slhd) is 2d: whatever the draw, an SLHD with n = d + 1 < 2d points is
        // rank deficient.
        for seed in 0..50 {
            let s = symmetric_latin_hypercube(6, 5, &mut rng(seed));
            assert!(trend_rank(&s) <= 1 + 3);
        }
    }

    #[test]
    fn same_seed_same_design() {
        for kind in [Design::Slhd, Design::Lhs] {
            let a = initial_design(kind, 12, 5, 3, &mut rng(42)).unwrap();
            let b = initial_design(kind, 12, 5, 3, &mut rng(42)).unwrap();
            assert_eq!(a, b);
            let c = initial_design(kind, 12, 5, 3, &mut rng(43)).unwrap();
            assert_ne!(a, c);
        }
    }

    #[test]
    fn best_of_k_is_never_worse_than_the_first_draw() {
        for kind in [Design::Slhd, Design::Lhs] {
            for seed in 0..20 {
                let first = initial_design(kind, 12, 5, 1, &mut rng(seed)).unwrap();
                let best = initial_design(kind, 12, 5, 10, &mut rng(seed)).unwrap();
                assert!(min_pairwise_distance(&best) >= min_pairwise_distance(&first));
                assert_eq!(trend_rank(&best), 6);
            }
        }
        // And over many seeds it is strictly better on average.
        let (mut a, mut b) = (0.0, 0.0);
        for seed in 0..20 {
            a += min_pairwise_distance(
                &initial_design(Design::Lhs, 12, 5, 1, &mut rng(seed)).unwrap(),
            );
            b += min_pairwise_distance(
                &initial_design(Design::Lhs, 12, 5, 10, &mut rng(seed)).unwrap(),
            );
        }
        assert!(b > a);
    }

    #[test]
    fn impossible_requests_are_clear_errors() {
        let e = initial_design(Design::Slhd, 6, 5, 1, &mut rng(0)).unwrap_err();
        assert_eq!(
            e,
            DesignError::TooFewPoints {
                kind: Design::Slhd,
                n: 6,
                d: 5,
                min: 10,
                rank: 6
            }
        );
        assert!(e.to_string().contains("at least 10 points"), "{e}");
        assert!(matches!(
            initial_design(Design::Lhs, 5, 5, 1, &mut rng(0)),
            Err(DesignError::TooFewPoints { min: 6, .. })
        ));
        assert!(initial_design(Design::Lhs, 6, 5, 1, &mut rng(0)).is_ok());
        assert!(initial_design(Design::Slhd, 10, 5, 1, &mut rng(0)).is_ok());
        assert_eq!(
            initial_design(Design::Slhd, 0, 1, 1, &mut rng(0)).unwrap_err(),
            DesignError::TooFewPoints {
                kind: Design::Slhd,
                n: 0,
                d: 1,
                min: 2,
                rank: 2
            }
        );
        assert_eq!(
            initial_design(Design::Lhs, 1, 1, 1, &mut rng(0))
                .unwrap_err()
                .to_string(),
            "a lhs design in d = 1 dimensions needs at least 2 points so that rank([1, S]) = d \
             + 1 = 2, found n = 1"
        );
        assert_eq!(
            initial_design(Design::Slhd, 5, 0, 1, &mut rng(0)),
            Err(DesignError::NoInputs)
        );
        assert_eq!(
            initial_design(Design::Slhd, 5, 2, 0, &mut rng(0)),
            Err(DesignError::ZeroBestOf)
        );
    }

    #[test]
    fn design_kind_parses_and_serialises() {
        assert_eq!("slhd".parse::<Design>().unwrap(), Design::Slhd);
        assert_eq!(" LHS ".parse::<Design>().unwrap(), Design::Lhs);
        let e = "sobol".parse::<Design>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown design 'sobol': expected 'slhd' or 'lhs'"
        );
        assert_eq!(serde_json::to_string(&Design::Slhd).unwrap(), "\"slhd\"");
        assert_eq!(
            serde_json::from_str::<Design>("\"lhs\"").unwrap(),
            Design::Lhs
        );
        assert_eq!(Design::default(), Design::Slhd);
        assert_eq!(Design::Lhs.to_string(), "lhs");
    }
}
