//! The saturation + rate limiter of docs/microgrid.md, for all lanes, with scalar forms for tests.

use crate::lanes::V;

/// Saturation bounds and rate bound of one unit.
#[derive(Clone, Copy, Debug)]
pub struct Limit {
    pub lo: f64,
    pub hi: f64,
    pub rate: f64,
}

/// The limiter of docs/microgrid.md: `s = clamp(raw, lo, hi); y = y_prev + clamp(s − y_prev, −r·h,
/// r·h)`, with `y_prev` the output at the last accepted step and h the time since it. With
/// `sat_first = false` the saturation comes after the rate limit instead (memory unsaturated).
/// Scalar form of the lane code the simulation runs (the same function, one lane).
pub fn limiter(raw: f64, y_prev: f64, lim: &Limit, h: f64, sat_first: bool) -> f64 {
    limiter_v(V([raw]), V([y_prev]), lim, h, sat_first, h == 0.0).0[0]
}

/// The limiter's memory after an accepted step of length dt: the (saturated) output for
/// sat→rate, the rate-limited but unsaturated signal for rate→sat. Scalar form of the lane code.
pub fn limiter_memory(raw: f64, y_prev: f64, lim: &Limit, dt: f64, sat_first: bool) -> f64 {
    limiter_memory_v(V([raw]), V([y_prev]), lim, dt, sat_first).0[0]
}

/// [`limiter_memory`] for all lanes.
#[inline(always)]
pub(super) fn limiter_memory_v<const L: usize>(
    raw: V<L>,
    y_prev: V<L>,
    lim: &Limit,
    dt: f64,
    sat_first: bool,
) -> V<L> {
    let pre = if sat_first {
        raw.clamp(lim.lo, lim.hi)
    } else {
        raw
    };
    let rh = lim.rate * dt;
    pre.max_v(y_prev - rh).min_v(y_prev + rh)
}

/// The limiter of all lanes. In the default order y lies between y_prev and s, both within
/// bounds, so no final clamp is needed; the other order clamps last. At stage
/// 0 (h = 0) the rate bound is zero and the output is the memory itself, so that case skips
/// the arithmetic.
#[inline(always)]
pub(super) fn limiter_v<const L: usize>(
    raw: V<L>,
    y_prev: V<L>,
    lim: &Limit,
    h: f64,
    sat_first: bool,
    stage0: bool,
) -> V<L> {
    if stage0 {
        return if sat_first {
            y_prev
        } else {
            y_prev.clamp(lim.lo, lim.hi)
        };
    }
    let pre = if sat_first {
        raw.clamp(lim.lo, lim.hi)
    } else {
        raw
    };
    let rh = lim.rate * h;
    // y_prev + clamp(s − y_prev, −r·h, r·h), written as clamp(s, y_prev − r·h, y_prev + r·h):
    // equal in exact arithmetic, and the window is known at the start of the step, so only two
    // compare-selects sit on the stage's critical path instead of a subtract, two compares and
    // an add.
    let y = pre.max_v(y_prev - rh).min_v(y_prev + rh);
    if sat_first {
        y
    } else {
        y.clamp(lim.lo, lim.hi)
    }
}
