//! A branch-free `exp` for slices, written so the compiler vectorises it.
//!
//! The likelihood evaluates `exp` once per pair of training sites (n²/2 calls per ψ); the
//! scalar libm call, opaque to the optimiser, dominated the theta search. This version uses the
//! classical reduction `exp(x) = 2^k·exp(r)`, `k = round(x/ln 2)`, `r = x − k·ln 2` with a
//! two-part ln 2 (Cody & Waite 1980), and a degree-11 polynomial on |r| ≤ ln2/2: the Chebyshev
//! least-squares fit of eˣ there (computed with mpmath at 50 digits, coefficients rounded to
//! double), whose error with the rounded coefficients is 1.7e-17 relative, a sixth of an ulp.
//! Horner's rule uses fused multiply-adds: the polynomial is the bulk of the work of a
//! correlation fill, and eleven FMAs are less than half the operations of the degree-13 Taylor
//! series with separate multiplies and adds that it replaces (measured: the ψ fill at n = 150
//! went from 28 to 17 µs).
//!
//! Every step is plain arithmetic or a bit operation, so a loop over a slice becomes SIMD code
//! in callers compiled with FMA (the correlation fill is dispatched at run time to such copies).
//! [`exp`] itself dispatches the same way for scalar callers; [`exp_inline`] is for loops inside
//! code already compiled with FMA. Both give identical bits: an FMA is correctly rounded whether
//! the instruction or libm computes it.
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
/// Degree 11 down to 2 of the polynomial (the constant and linear coefficients are 1).
const POLY: [f64; 10] = [
    2.511_003_760_596_377_7e-8,
    2.763_263_963_904_103e-7,
    2.755_724_091_857_897e-6,
    2.480_148_548_232_849_4e-5,
    1.984_126_989_004_711_3e-4,
    1.388_888_895_231_477_5e-3,
    8.333_333_333_319_601e-3,
    4.166_666_666_648_81e-2,
    1.666_666_666_666_668e-1,
    5.000_000_000_000_019e-1,
];

/// `exp(x)` for scalar callers: runs the FMA copy of [`exp_inline`] where the CPU has FMA.
#[inline]
pub fn exp(x: f64) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports FMA.
            return unsafe { exp_fma(x) };
        }
    }
    exp_inline(x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn exp_fma(x: f64) -> f64 {
    exp_inline(x)
}

/// `exp(x)`, always inlined: for loops in functions compiled with FMA, where it vectorises.
/// Elsewhere each `mul_add` is a libm call (correct, but slow): use [`exp`] there.
#[inline(always)]
pub fn exp_inline(x: f64) -> f64 {
    #[allow(clippy::manual_clamp)] // clamp() does not vectorise: it checks min <= max
    let xc = x.max(-708.0).min(709.0);
    let kf = xc.mul_add(LOG2E, ROUND_MAGIC);
    let k_bits = kf.to_bits().wrapping_sub(ROUND_MAGIC.to_bits());
    let k = kf - ROUND_MAGIC;
    let r = (-k).mul_add(LN2_LO, (-k).mul_add(LN2_HI, xc));
    let mut p = POLY[0];
    for &c in &POLY[1..] {
        p = p.mul_add(r, c);
    }
    p = p.mul_add(r, 1.0);
    p = p.mul_add(r, 1.0);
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
pub fn exp_in_place(values: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU supports FMA.
            unsafe { exp_in_place_fma(values) };
            return;
        }
    }
    exp_in_place_inline(values)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn exp_in_place_fma(values: &mut [f64]) {
    exp_in_place_inline(values)
}

#[inline(always)]
fn exp_in_place_inline(values: &mut [f64]) {
    for v in values.iter_mut() {
        *v = exp_inline(*v);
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
