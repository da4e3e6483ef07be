//! Random draws shared by designs and strategies, written out so the exact sequence of draws
//! from the caller's generator (and so every design and proposal) is fixed by this crate, not
//! by a dependency's implementation choices.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// A standard normal deviate by Marsaglia's polar method: draw `(u, v)` uniform in the square
/// `[-1, 1)²` until `0 < s = u² + v² < 1`, then `u·√(−2 ln s / s)` is N(0, 1). The method yields
/// two independent deviates; we use one and discard the other, so there is no cached spare to
/// carry in the checkpointed state and each call's draws depend only on the generator.
pub fn standard_normal(rng: &mut ChaCha8Rng) -> f64 {
    loop {
        let u = 2.0 * rng.random::<f64>() - 1.0;
        let v = 2.0 * rng.random::<f64>() - 1.0;
        let s = u * u + v * v;
        if s > 0.0 && s < 1.0 {
            return u * (-2.0 * s.ln() / s).sqrt();
        }
    }
}

/// Fisher–Yates shuffle driven by the caller's generator.
pub fn shuffle<T>(v: &mut [T], rng: &mut ChaCha8Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}
