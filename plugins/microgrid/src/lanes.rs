//! `V<L>`: L f64 lanes with elementwise arithmetic, the building block of the lane-parallel
//! simulation. Every operation is a tiny fixed-length loop that LLVM turns into one SIMD
//! instruction (SSE2 for L = 2, AVX2 for L = 4), and L = 1 is plain scalar code. Writing each
//! statement as a whole-vector operation, rather than one big per-lane loop body, keeps the
//! vectoriser from unrolling the lane loop and re-packing scalars.
//!
//! Each lane sees exactly the IEEE operations a scalar run would, in the same order, so the
//! lanes are bit-identical to single runs.

use std::ops::{Add, Mul, Neg, Sub};

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct V<const L: usize>(pub [f64; L]);

impl<const L: usize> V<L> {
    #[inline(always)]
    pub fn splat(v: f64) -> Self {
        V([v; L])
    }

    /// Elementwise max as a compare-select (one `vmaxpd`); NaN handling is irrelevant because
    /// a non-finite state ends the run.
    #[inline(always)]
    pub fn max(self, o: f64) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = if r[l] > o { r[l] } else { o };
        }
        V(r)
    }

    /// Elementwise min as a compare-select.
    #[inline(always)]
    pub fn min(self, o: f64) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = if r[l] < o { r[l] } else { o };
        }
        V(r)
    }

    /// Elementwise max of two vectors (compare-select).
    #[inline(always)]
    pub fn max_v(self, o: V<L>) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = if r[l] > o.0[l] { r[l] } else { o.0[l] };
        }
        V(r)
    }

    /// Elementwise min of two vectors (compare-select).
    #[inline(always)]
    pub fn min_v(self, o: V<L>) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = if r[l] < o.0[l] { r[l] } else { o.0[l] };
        }
        V(r)
    }

    /// Elementwise |x| (clears the sign bit; NaN stays NaN).
    #[inline(always)]
    pub fn abs(self) -> Self {
        let mut r = self.0;
        for l in 0..L {
            r[l] = r[l].abs();
        }
        V(r)
    }

    /// min(max(self, lo), hi).
    #[inline(always)]
    pub fn clamp(self, lo: f64, hi: f64) -> Self {
        self.max(lo).min(hi)
    }
}

// `r[l] = r[l] op x` is spelled out because the macro is generic over the operator token.
macro_rules! binop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const L: usize> $tr for V<L> {
            type Output = V<L>;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $f(self, o: V<L>) -> V<L> {
                let mut r = self.0;
                for l in 0..L {
                    r[l] = r[l] $op o.0[l];
                }
                V(r)
            }
        }
        impl<const L: usize> $tr<f64> for V<L> {
            type Output = V<L>;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $f(self, o: f64) -> V<L> {
                let mut r = self.0;
                for l in 0..L {
                    r[l] = r[l] $op o;
                }
                V(r)
            }
        }
        impl<const L: usize> $tr<V<L>> for f64 {
            type Output = V<L>;
            #[inline(always)]
            #[allow(clippy::assign_op_pattern)]
            fn $f(self, o: V<L>) -> V<L> {
                let mut r = o.0;
                for l in 0..L {
                    r[l] = self $op r[l];
                }
                V(r)
            }
        }
    };
}

binop!(Add, add, +);
binop!(Sub, sub, -);
binop!(Mul, mul, *);

impl<const L: usize> Neg for V<L> {
    type Output = V<L>;
    #[inline(always)]
    fn neg(self) -> V<L> {
        let mut r = self.0;
        for l in 0..L {
            r[l] = -r[l];
        }
        V(r)
    }
}
