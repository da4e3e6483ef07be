//! The exact hypervolume of a front (the Lebesgue measure of the region it dominates, bounded
//! by a reference point), and the reference point derived when none is given.
//!
//! Minimisation: a point `p` dominates the box `[p, r]`; a point with any coordinate at or
//! beyond the reference contributes nothing. Two objectives take the classic sweep
//! (O(n log n)); more slice the last objective and sum the lower-dimensional volumes of the
//! points below each slice (the "hypervolume by slicing objectives" idea of While, Hingston,
//! Barone & Huband, IEEE TEVC 10(1), 2006), O(n² log n) for three objectives: exact and fast
//! enough for fronts of a few hundred points, which is all a surrogate run produces.

/// Why a hypervolume could not be computed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum HypervolumeError {
    #[error("the reference point has {found} coordinates; the front has {expected} objectives")]
    Dimension { expected: usize, found: usize },
    #[error("point {index} of the front has {found} coordinates; expected {expected}")]
    PointDimension {
        index: usize,
        expected: usize,
        found: usize,
    },
    #[error("coordinate {coordinate} of {what} is not finite ({value})")]
    NotFinite {
        what: String,
        coordinate: usize,
        value: f64,
    },
    #[error("a hypervolume needs at least one objective")]
    Empty,
}

/// The hypervolume dominated by `points` (minimised objectives) and bounded by `reference`.
/// Dominated and duplicate points are allowed (they add nothing); points not strictly better
/// than the reference in every objective are ignored. An empty front has volume 0.
pub fn hypervolume(points: &[Vec<f64>], reference: &[f64]) -> Result<f64, HypervolumeError> {
    let d = reference.len();
    if d == 0 {
        return Err(HypervolumeError::Empty);
    }
    for (j, &r) in reference.iter().enumerate() {
        if !r.is_finite() {
            return Err(HypervolumeError::NotFinite {
                what: "the reference point".into(),
                coordinate: j,
                value: r,
            });
        }
    }
    let mut inside: Vec<&[f64]> = Vec::with_capacity(points.len());
    for (index, p) in points.iter().enumerate() {
        if p.len() != d {
            return Err(HypervolumeError::PointDimension {
                index,
                expected: d,
                found: p.len(),
            });
        }
        if let Some((j, &v)) = p.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(HypervolumeError::NotFinite {
                what: format!("point {index}"),
                coordinate: j,
                value: v,
            });
        }
        if p.iter().zip(reference).all(|(v, r)| v < r) {
            inside.push(p);
        }
    }
    Ok(volume(&mut inside, reference))
}

/// The volume of `points` (all strictly inside the reference box) in `reference.len()`
/// dimensions. Reorders `points`.
fn volume(points: &mut [&[f64]], reference: &[f64]) -> f64 {
    let d = reference.len();
    if points.is_empty() {
        return 0.0;
    }
    match d {
        1 => reference[0] - points.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min),
        2 => sweep_2d(points, reference),
        _ => {
            // Slice along the last objective: between consecutive values z_i < z_{i+1} the
            // dominated cross-section is the (d−1)-volume of the points with z ≤ z_i.
            let last = d - 1;
            points.sort_by(|a, b| a[last].total_cmp(&b[last]));
            let mut total = 0.0;
            for i in 0..points.len() {
                let lo = points[i][last];
                let hi = points.get(i + 1).map_or(reference[last], |p| p[last]);
                if hi <= lo {
                    continue;
                }
                let mut below: Vec<&[f64]> = points[..=i].to_vec();
                total += volume(&mut below, &reference[..last]) * (hi - lo);
            }
            total
        }
    }
}

/// Two objectives: sort by the first, keep the staircase of strictly falling second values,
/// and add its rectangles.
fn sweep_2d(points: &mut [&[f64]], reference: &[f64]) -> f64 {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let mut area = 0.0;
    let mut floor = reference[1];
    // Walk the staircase: each step that lowers the second objective adds the strip between
    // its first coordinate and the reference, of height (previous floor − its value).
    for p in points.iter() {
        if p[1] < floor {
            area += (reference[0] - p[0]) * (floor - p[1]);
            floor = p[1];
        }
    }
    area
}

/// The reference point used when a run gives none: the front's nadir pushed out by a tenth of
/// the front's extent in each objective, `r_j = nadir_j + 0.1·(nadir_j − ideal_j)`, i.e. 1.1 on
/// the front normalised to [0, 1]. This is BoTorch's `infer_reference_point` (scale 0.1,
/// `botorch.utils.multi_objective.hypervolume`), after the advice of Ishibuchi, Imada, Setoguchi
/// & Nojima, "How to specify a reference point in hypervolume calculation for fair performance
/// comparison", Evolutionary Computation 26(3), 2018 (a point slightly worse than the nadir, so
/// the extreme points of the front count). An objective of zero extent (one point) is pushed by
/// a tenth of its magnitude, or by 0.1 when it is 0. `None` for an empty front.
///
/// A derived point moves with the front, so hypervolumes with derived points compare only
/// within one run; benchmarks give the published reference point.
pub fn derived_reference(front: &[Vec<f64>]) -> Option<Vec<f64>> {
    let first = front.first()?;
    let d = first.len();
    let mut ideal = vec![f64::INFINITY; d];
    let mut nadir = vec![f64::NEG_INFINITY; d];
    for p in front {
        for j in 0..d.min(p.len()) {
            ideal[j] = ideal[j].min(p[j]);
            nadir[j] = nadir[j].max(p[j]);
        }
    }
    Some(
        (0..d)
            .map(|j| {
                let extent = nadir[j] - ideal[j];
                let extent = if extent > 0.0 {
                    extent
                } else if nadir[j] != 0.0 {
                    nadir[j].abs()
                } else {
                    1.0
                };
                nadir[j] + 0.1 * extent
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn hv(points: &[[f64; 2]], r: [f64; 2]) -> f64 {
        let p: Vec<Vec<f64>> = points.iter().map(|p| p.to_vec()).collect();
        hypervolume(&p, &r).unwrap()
    }

    #[test]
    fn two_objectives_by_hand() {
        // One point: the box (1,1)-(3,3) = 4.
        assert_eq!(hv(&[[1.0, 1.0]], [3.0, 3.0]), 4.0);
        // Staircase (1,3), (2,2), (3,1) to (4,4): columns 3·1 + 2·1 + 1·1 ... drawn by hand:
        // x∈[1,2) height 4−3 = 1, x∈[2,3) height 2, x∈[3,4) height 3: 1 + 2 + 3 = 6.
        assert_eq!(hv(&[[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]], [4.0, 4.0]), 6.0);
        // Order, a dominated point (2.5, 2.5), a duplicate and a point beyond the reference
        // (5, 0) change nothing.
        assert_eq!(
            hv(
                &[
                    [3.0, 1.0],
                    [2.5, 2.5],
                    [1.0, 3.0],
                    [2.0, 2.0],
                    [2.0, 2.0],
                    [5.0, 0.0]
                ],
                [4.0, 4.0]
            ),
            6.0
        );
        // A point on the reference's edge adds nothing.
        assert_eq!(hv(&[[1.0, 4.0]], [4.0, 4.0]), 0.0);
        assert_eq!(hv(&[], [4.0, 4.0]), 0.0);
    }

    #[test]
    fn three_objectives_by_hand() {
        let r = [2.0, 2.0, 2.0];
        // One point at the origin: the cube 2³ = 8.
        assert_eq!(hypervolume(&[vec![0.0, 0.0, 0.0]], &r).unwrap(), 8.0);
        // (0,1,1), (1,0,1), (1,1,0): each dominates a 2×1×1 slab, e.g. [0,2]×[1,2]×[1,2];
        // every pair and the triple share the unit cube [1,2]³. Inclusion–exclusion:
        // 3·2 − 3·1 + 1 = 4.
        let p = vec![
            vec![0.0, 1.0, 1.0],
            vec![1.0, 0.0, 1.0],
            vec![1.0, 1.0, 0.0],
        ];
        assert_eq!(hypervolume(&p, &r).unwrap(), 4.0);
    }

    /// The union of boxes estimated by sampling the reference box: an independent check of the
    /// exact value.
    fn monte_carlo(points: &[Vec<f64>], lower: &[f64], r: &[f64], n: usize, seed: u64) -> f64 {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let d = r.len();
        let box_volume: f64 = (0..d).map(|j| r[j] - lower[j]).product();
        let mut hits = 0usize;
        let mut z = vec![0.0; d];
        for _ in 0..n {
            for j in 0..d {
                z[j] = lower[j] + rng.random::<f64>() * (r[j] - lower[j]);
            }
            if points.iter().any(|p| p.iter().zip(&z).all(|(a, b)| a <= b)) {
                hits += 1;
            }
        }
        box_volume * hits as f64 / n as f64
    }

    #[test]
    fn random_fronts_match_monte_carlo() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for d in [2usize, 3] {
            for case in 0..4 {
                let n = 5 + 6 * case;
                let points: Vec<Vec<f64>> = (0..n)
                    .map(|_| (0..d).map(|_| rng.random::<f64>()).collect())
                    .collect();
                let r = vec![1.1; d];
                let exact = hypervolume(&points, &r).unwrap();
                let samples = 400_000;
                let mc = monte_carlo(&points, &vec![0.0; d], &r, samples, 11 + case as u64);
                // The estimator's standard error: V·sqrt(p(1−p)/N) with V = 1.1^d.
                let v: f64 = 1.1f64.powi(d as i32);
                let p = mc / v;
                let se = v * (p * (1.0 - p) / samples as f64).sqrt();
                assert!(
                    (exact - mc).abs() < 5.0 * se + 1e-12,
                    "d = {d}, n = {n}: exact {exact}, Monte Carlo {mc} ± {se}"
                );
            }
        }
    }

    #[test]
    fn sliced_3d_equals_2d_for_a_constant_objective() {
        // All points at z = 0 with reference z = 1: the 3-D volume is the 2-D area times 1.
        let flat = [[1.0, 3.0], [2.0, 2.0], [3.0, 1.0]];
        let p3: Vec<Vec<f64>> = flat.iter().map(|p| vec![p[0], p[1], 0.0]).collect();
        assert_eq!(hypervolume(&p3, &[4.0, 4.0, 1.0]).unwrap(), 6.0);
    }

    #[test]
    fn bad_input_is_named() {
        let e = hypervolume(&[vec![1.0, 2.0]], &[1.0, 2.0, 3.0]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "point 0 of the front has 2 coordinates; expected 3"
        );
        let e = hypervolume(&[vec![1.0, f64::NAN]], &[3.0, 3.0]).unwrap_err();
        assert!(e.to_string().contains("coordinate 1 of point 0"), "{e}");
        assert!(hypervolume(&[], &[]).is_err());
    }

    #[test]
    fn derived_reference_is_nadir_plus_a_tenth() {
        let front = vec![vec![0.0, 10.0], vec![2.0, 4.0], vec![4.0, 0.0]];
        // nadir (4, 10), ideal (0, 0): r = (4.4, 11).
        let r = derived_reference(&front).unwrap();
        assert!(
            (r[0] - 4.4).abs() < 1e-12 && (r[1] - 11.0).abs() < 1e-12,
            "{r:?}"
        );
        // One point (3, 0): extent 0, so 3 + 0.3 and 0 + 0.1.
        assert_eq!(
            derived_reference(&[vec![3.0, 0.0]]).unwrap(),
            vec![3.3, 0.1]
        );
        assert!(derived_reference(&[]).is_none());
        // Every point of the front lies strictly inside, so each one counts.
        let v = hypervolume(&front, &r).unwrap();
        let without_extreme = hypervolume(&front[..2], &r).unwrap();
        assert!(v > without_extreme);
    }
}
