//! Many sums at once, each with the arithmetic of a plain sequential sum.
//!
//! A floating-point sum in a fixed order is a chain of dependent additions: each waits for the
//! previous one (about four cycles), so one long sum runs at a quarter of the adder's rate and
//! the compiler may not reorder it (that would change the result). The likelihood's gradient
//! sums over the pairs once per input, and batch prediction sums over the training sites three
//! times per predicted site. [`slice_sums`] computes [`CHAINS`] of those sums in the same pass,
//! each in its own order: the chains overlap, and every sum is bit-identical to
//! `slice.iter().map(..).sum::<f64>()` (which folds from −0.0 in increasing index).

/// Sums computed side by side.
pub(super) const CHAINS: usize = 4;

/// `out[s] = Σ_i term(s, i, data[s·len + i])` for the `out.len()` consecutive slices of `len`
/// values in `data`, each folded from −0.0 over increasing i, as `Iterator::sum` does.
#[inline(always)]
pub(super) fn slice_sums(
    data: &[f64],
    len: usize,
    out: &mut [f64],
    term: impl Fn(usize, usize, f64) -> f64,
) {
    let count = out.len();
    assert!(data.len() >= count * len, "{count} slices of {len} values");
    for s0 in (0..count).step_by(CHAINS) {
        let width = CHAINS.min(count - s0);
        // Past the last slice, the last again: computed, then dropped.
        let index: [usize; CHAINS] = std::array::from_fn(|k| s0 + k.min(width - 1));
        let slices: [&[f64]; CHAINS] = std::array::from_fn(|k| &data[index[k] * len..][..len]);
        let mut acc = [-0.0f64; CHAINS];
        for i in 0..len {
            for k in 0..CHAINS {
                acc[k] += term(index[k], i, slices[k][i]);
            }
        }
        out[s0..s0 + width].copy_from_slice(&acc[..width]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Values whose sums depend on the order of the additions (large and small magnitudes,
    /// both signs), from a fixed LCG.
    fn awkward(n: usize) -> Vec<f64> {
        let mut rng = crate::testdata::Lcg::new(7);
        (0..n)
            .map(|_| {
                let u = rng.uniform();
                let scale = 10f64.powi((rng.uniform() * 30.0) as i32 - 15);
                (u - 0.5) * scale
            })
            .collect()
    }

    #[test]
    fn every_sum_equals_the_sequential_sum_to_the_bit() {
        for (count, len) in [
            (1, 1),
            (1, 7),
            (3, 5),
            (4, 33),
            (5, 1),
            (10, 1000),
            (13, 64),
        ] {
            let data = awkward(count * len);
            let weights = awkward(len);
            let mut out = vec![f64::NAN; count];
            slice_sums(&data, len, &mut out, |_, i, v| weights[i] * v * v);
            for s in 0..count {
                let expected: f64 = data[s * len..(s + 1) * len]
                    .iter()
                    .zip(&weights)
                    .map(|(v, w)| w * v * v)
                    .sum();
                assert_eq!(
                    out[s].to_bits(),
                    expected.to_bits(),
                    "slice {s} of {count}×{len}"
                );
            }
            // Reordering does change these sums, so the test can tell.
            if len >= 1000 {
                let s = &data[..len];
                let forward: f64 = s.iter().sum();
                let backward: f64 = s.iter().rev().sum();
                assert_ne!(forward.to_bits(), backward.to_bits());
            }
        }
    }

    #[test]
    fn the_term_sees_its_slice_index() {
        let data = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        let mut out = [0.0; 3];
        slice_sums(&data, 2, &mut out, |s, _, v| v * (s + 1) as f64);
        assert_eq!(out, [3.0, 14.0, 33.0]);
    }

    #[test]
    fn empty_slices_sum_to_negative_zero_as_iterator_sum_does() {
        let mut out = [1.0; 2];
        slice_sums(&[], 0, &mut out, |_, _, v| v);
        let expected: f64 = std::iter::empty::<f64>().sum();
        assert_eq!(out[0].to_bits(), expected.to_bits());
        assert_eq!(out[1].to_bits(), expected.to_bits());
    }
}
