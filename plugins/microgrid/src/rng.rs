//! The random-number generator of the disturbances: xoshiro256++ (Blackman & Vigna, "Scrambled
//! linear pseudorandom number generators", ACM TOMS 2021) seeded by SplitMix64 (Steele, Lea &
//! Flood, "Fast splittable pseudorandom number generators", OOPSLA 2014), as the xoshiro authors
//! recommend. Both are implemented here from their published definitions, so the stream of a
//! seed is fixed by this file alone and never changes with a dependency's version.
//!
//! One evaluation seed gives three independent streams (wind, solar, load): one SplitMix64 seeded
//! with the evaluation seed fills the 4-word states of the three xoshiro256++ generators in that
//! order.

/// SplitMix64: a 64-bit counter passed through a bijective mixer. Used only for seeding.
#[derive(Clone, Debug)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
}

/// xoshiro256++: 256-bit state, period 2^256 − 1, passes BigCrush; a handful of shifts, xors
/// and adds per draw, so the noise costs nothing next to the integration.
#[derive(Clone, Debug)]
pub struct Xoshiro256pp {
    s: [u64; 4],
}

impl Xoshiro256pp {
    /// From an explicit state (must not be all zero).
    pub fn from_state(s: [u64; 4]) -> Self {
        Xoshiro256pp { s }
    }

    /// Seeds from four SplitMix64 outputs (never all zero in practice: SplitMix64 is a
    /// bijection of a counter, four consecutive outputs cannot all be 0).
    pub fn from_splitmix(sm: &mut SplitMix64) -> Self {
        let s = [sm.next_u64(), sm.next_u64(), sm.next_u64(), sm.next_u64()];
        Xoshiro256pp { s }
    }

    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        let s = &mut self.s;
        let result = s[0].wrapping_add(s[3]).rotate_left(23).wrapping_add(s[0]);
        let t = s[1] << 17;
        s[2] ^= s[0];
        s[3] ^= s[1];
        s[1] ^= s[2];
        s[0] ^= s[3];
        s[2] ^= t;
        s[3] = s[3].rotate_left(45);
        result
    }

    /// Uniform on [0, 1) from the top 53 bits.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform on [−1, 1): the paper's φ ~ U(−1, 1).
    #[inline]
    pub fn next_sym(&mut self) -> f64 {
        2.0 * self.next_f64() - 1.0
    }
}

/// The three disturbance streams of one evaluation seed.
#[derive(Clone, Debug)]
pub struct NoiseStreams {
    pub wind: Xoshiro256pp,
    pub solar: Xoshiro256pp,
    pub load: Xoshiro256pp,
}

impl NoiseStreams {
    pub fn new(seed: u64) -> Self {
        let mut sm = SplitMix64::new(seed);
        let wind = Xoshiro256pp::from_splitmix(&mut sm);
        let solar = Xoshiro256pp::from_splitmix(&mut sm);
        let load = Xoshiro256pp::from_splitmix(&mut sm);
        NoiseStreams { wind, solar, load }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn splitmix64_reference_value() {
        // First output for seed 0, as published with the reference C implementation.
        let mut sm = SplitMix64::new(0);
        assert_eq!(sm.next_u64(), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn xoshiro256pp_first_output_by_hand() {
        // result = rotl(s0 + s3, 23) + s0 = rotl(5, 23) + 1 for s = [1, 2, 3, 4].
        let mut x = Xoshiro256pp::from_state([1, 2, 3, 4]);
        assert_eq!(x.next_u64(), (5u64 << 23) + 1);
    }

    #[test]
    fn uniform_range_and_mean() {
        let mut x = NoiseStreams::new(7).load;
        let n = 100_000;
        let mut sum = 0.0;
        for _ in 0..n {
            let v = x.next_sym();
            assert!((-1.0..1.0).contains(&v));
            sum += v;
        }
        // mean of U(-1,1) is 0 with std 1/sqrt(3n) ≈ 0.0018
        assert!((sum / n as f64).abs() < 0.01);
    }
}
