//! A branch-free `exp` for slices, written so the compiler vectorises it.
//!
//! The likelihood evaluates `exp` once per pair of training sites (n²/2 calls per ψ); the
//! scalar libm call, opaque to the optimiser, dominated the theta search. This version uses the
//! classical reduction `exp(x) = 2^k·exp(r)`, `k = round(x/ln 2)`, `r = x − k·ln 2` with a
//! two-part ln 2 (Cody & Waite 1980), and a degree-13 Taylor polynomial on |r| ≤ ln2/2, whose
//! truncation error (< 5e-18 relative) is far below one ulp. Every step is plain arithmetic or
//! a bit operation, so a loop over a slice becomes SIMD code.
//!
//! Accuracy: within 2 ulp of the correctly rounded result on [−708, 709] (tested below);
//! results below `exp(−708)` are returned as 0, which no correlation can tell from a true
//! subnormal.

const LOG2E: f64 = std::f64::consts::LOG2_E;
/// ln 2 split so that `k·LN2_HI` is exact for |k| < 2^11.
const LN2_HI: f64 = 0.693_147_180_369_123_8;
const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
/// 1.5·2^52: adding it rounds a double to an integer held in the low mantissa bits.
const ROUND_MAGIC: f64 = 6_755_399_441_055_744.0;

/// `exp(x)` for one value (same arithmetic as [`exp_in_place`]).
#[inline(always)]
pub fn exp(x: f64) -> f64 {
    #[allow(clippy::manual_clamp)] // clamp() does not vectorise: it checks min <= max
    let xc = x.max(-708.0).min(709.0);
    let kf = xc * LOG2E + ROUND_MAGIC;
    let k_bits = kf.to_bits().wrapping_sub(ROUND_MAGIC.to_bits());
    let k = kf - ROUND_MAGIC;
    let r = (xc - k * LN2_HI) - k * LN2_LO;
    // Taylor series of e^r to degree 13 (Horner).
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let scale = f64::from_bits(k_bits.wrapping_add(1023).wrapping_shl(52));
    // Written as two selects (not an if/else-if chain) so that loops over it vectorise.
    let v = p * scale;
    let v = if x < -708.0 { 0.0 } else { v };
    if x > 709.0 {
        f64::INFINITY
    } else {
        v
    }
}

/// Replaces every value by its exponential.
#[inline]
pub fn exp_in_place(values: &mut [f64]) {
    for v in values.iter_mut() {
        *v = exp(*v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ulps(a: f64, b: f64) -> u64 {
        (a.to_bits() as i64 - b.to_bits() as i64).unsigned_abs()
    }

    #[test]
    fn within_two_ulp_of_libm() {
        let mut worst = 0;
        let mut x = -708.0;
        while x < 709.0 {
            worst = worst.max(ulps(exp(x), x.exp()));
            x += 0.0137;
        }
        for i in 0..100_000 {
            let x = -(i as f64) * 1e-4;
            worst = worst.max(ulps(exp(x), x.exp()));
        }
        assert!(worst <= 2, "worst error {worst} ulp");
    }

    #[test]
    fn edges() {
        assert_eq!(exp(0.0), 1.0);
        assert_eq!(exp(-800.0), 0.0);
        assert_eq!(exp(800.0), f64::INFINITY);
        assert_eq!(exp(f64::NEG_INFINITY), 0.0);
        let mut v = [0.0, -1.0, 1.0];
        exp_in_place(&mut v);
        assert_eq!(v[0], 1.0);
        assert!((v[1] - (-1f64).exp()).abs() < 1e-16);
    }
}
