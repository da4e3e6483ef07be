//! The seeds of trials and replicates, derived from (run seed, trial, replicate).
//!
//! Every seed the engine writes into a message (ask results, evaluate / evaluate_batch / trace
//! requests, a one-shot evaluator's stdin, the journal) is below 2^53, so JavaScript, Go's
//! default JSON decoding, Python's `json` with `parse_int=float` and anything else that reads
//! numbers as doubles keeps it exact. Until issue 14 the seeds were full 64-bit values, which
//! such clients rounded; the derivation changed then, so a stochastic evaluator sees other
//! seeds than before for the same run seed (deterministic evaluators are unaffected).
//!
//! The derivation is a bijection of [0, 2^53) at every step after the run seed is reduced, so
//! within one run distinct trials always get distinct seeds, and distinct replicates of one
//! trial always get distinct seeds.

/// Seeds in messages are below this bound: 2^53, the first integer above which doubles skip
/// integers.
pub const SEED_LIMIT: u64 = 1 << 53;
const MASK: u64 = SEED_LIMIT - 1;

/// SplitMix64's finaliser: a bijective 64-bit mix (Steele, Lea & Flood 2014), used once to
/// spread a user's run seed (often 1, 2, 3, ...) over all 64 bits before the top 53 are kept.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The same xor-shift / odd-multiply structure as SplitMix64's finaliser, computed modulo
/// 2^53: `z ^ (z >> k)` is invertible on 53-bit values and multiplying by an odd number is
/// invertible modulo 2^53 (`wrapping_mul` then masking is multiplication modulo 2^53, since
/// 2^53 divides 2^64), so this is a permutation of [0, 2^53). The shifts are SplitMix64's scaled
/// to 53 bits.
fn mix53(mut z: u64) -> u64 {
    z &= MASK;
    z = ((z ^ (z >> 25)).wrapping_mul(0xBF58_476D_1CE4_E5B9)) & MASK;
    z = ((z ^ (z >> 22)).wrapping_mul(0x94D0_49BB_1331_11EB)) & MASK;
    z ^ (z >> 26)
}

/// The run seed reduced to 53 bits (its top 53 after a 64-bit mix: run seeds that differ in
/// any bit give unrelated keys).
fn run_key(run_seed: u64) -> u64 {
    mix64(run_seed) >> 11
}

/// The seed of trial `trial` in a run with seed `run_seed`: below [`SEED_LIMIT`], and distinct
/// for distinct trials (`trial < 2^53`) of one run.
pub fn trial_seed(run_seed: u64, trial: u64) -> u64 {
    mix53(run_key(run_seed) ^ (trial.wrapping_mul(0xD6E8_FEB8_6659_FD93) & MASK))
}

/// The seed of replicate `r` of a trial (`repeats`): derived from (run seed, trial,
/// replicate), so results do not depend on which worker evaluates what. Replicate 0 has the
/// trial's seed; below [`SEED_LIMIT`], and distinct for distinct replicates of one trial.
pub fn replicate_seed(run_seed: u64, trial: u64, replicate: u64) -> u64 {
    let t = trial_seed(run_seed, trial);
    if replicate == 0 {
        return t;
    }
    mix53(t ^ (replicate.wrapping_mul(0xA076_1D64_78BD_642F) & MASK))
}

/// Checks a run seed given by a user (`--seed`, `[strategy] seed`, ...): it is echoed in
/// messages (serve's `hello`, the summary, `config.toml`), so it too must be below 2^53.
pub fn check_run_seed(seed: u64) -> Result<u64, String> {
    if seed < SEED_LIMIT {
        Ok(seed)
    } else {
        Err(format!(
            "expected an integer below 2^53 = {SEED_LIMIT} (seeds appear in JSON messages, \
             and clients that read numbers as doubles cannot keep larger ones exact), found {seed}"
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashSet;

    /// The inverse of `z ↦ z ^ (z >> k)` on 53-bit values (each pass fixes k more bits).
    fn unshift(y: u64, k: u32) -> u64 {
        let mut z = y;
        for _ in 0..(53 / k + 1) {
            z = y ^ (z >> k);
        }
        z & MASK
    }

    /// The inverse of an odd `a` modulo 2^53 by Newton's iteration x ← x(2 − ax), which
    /// doubles the correct low bits each step (Dumas 2012, "On Newton–Raphson iteration for
    /// multiplicative inverses modulo prime powers").
    fn inverse_mod(a: u64) -> u64 {
        let a = a & MASK;
        let mut x = a; // correct to 3 bits for odd a
        for _ in 0..6 {
            x = x.wrapping_mul(2u64.wrapping_sub(a.wrapping_mul(x))) & MASK;
        }
        assert_eq!(a.wrapping_mul(x) & MASK, 1, "not an inverse");
        x
    }

    fn unmix53(y: u64) -> u64 {
        let z = unshift(y, 26);
        let z = unshift(
            z.wrapping_mul(inverse_mod(0x94D0_49BB_1331_11EB)) & MASK,
            22,
        );
        unshift(
            z.wrapping_mul(inverse_mod(0xBF58_476D_1CE4_E5B9)) & MASK,
            25,
        )
    }

    /// xorshift64* (Vigna 2016), so the sample needs no RNG crate and is the same everywhere.
    fn next(state: &mut u64) -> u64 {
        *state ^= *state >> 12;
        *state ^= *state << 25;
        *state ^= *state >> 27;
        state.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }

    #[test]
    fn mix53_is_a_permutation_of_53_bit_values() {
        // Exhaustive on a small range, an explicit inverse on a large random sample, and the
        // extremes.
        let mut state = 0x1234_5678_9abc_def1;
        let sample = (0..200_000u64)
            .chain((0..200_000).map(|_| next(&mut state) & MASK))
            .chain([MASK, MASK - 1, SEED_LIMIT / 2]);
        for z in sample {
            let y = mix53(z);
            assert!(y < SEED_LIMIT, "mix53({z}) = {y}");
            assert_eq!(unmix53(y), z, "mix53({z}) = {y} has no inverse");
        }
    }

    #[test]
    fn every_seed_is_below_2_pow_53_and_exact_as_a_double() {
        let mut state = 0x9e37_79b9_7f4a_7c15;
        let mut runs: Vec<u64> = (0..64)
            .chain([u64::MAX, u64::MAX - 1, SEED_LIMIT])
            .collect();
        runs.extend((0..64).map(|_| next(&mut state)));
        for &run in &runs {
            for trial in (0..300).chain([u64::MAX, SEED_LIMIT - 1, SEED_LIMIT]) {
                for r in 0..6 {
                    let s = replicate_seed(run, trial, r);
                    assert!(s < SEED_LIMIT, "seed({run}, {trial}, {r}) = {s}");
                    assert_eq!((s as f64) as u64, s, "seed({run}, {trial}, {r}) = {s}");
                }
                assert_eq!(replicate_seed(run, trial, 0), trial_seed(run, trial));
            }
        }
    }

    #[test]
    fn distinct_triples_give_distinct_seeds_in_a_large_sample() {
        // 200 run seeds (small ones, as users give them, and random ones) × 2000 trials × 4
        // replicates: 1.6 million seeds, where a random 53-bit function would collide with
        // probability about n²/2^54 ≈ 1.4e-4.
        let mut state = 0x0dd_b1a5_e5ba_d5ee;
        let mut runs: Vec<u64> = (1..=100).collect();
        runs.extend((0..100).map(|_| next(&mut state)));
        let mut seen = HashSet::with_capacity(1_700_000);
        for &run in &runs {
            for trial in 0..2000 {
                for r in 0..4 {
                    let s = replicate_seed(run, trial, r);
                    assert!(seen.insert(s), "seed {s} repeats at ({run}, {trial}, {r})");
                }
            }
        }
        // Within one run and one trial the derivation is a bijection, so these never collide.
        let one_run: HashSet<u64> = (0..1_000_000).map(|t| trial_seed(7, t)).collect();
        assert_eq!(one_run.len(), 1_000_000);
        let one_trial: HashSet<u64> = (0..100_000).map(|r| replicate_seed(7, 3, r)).collect();
        assert_eq!(one_trial.len(), 100_000);
    }

    #[test]
    fn seeds_spread_over_the_whole_range() {
        // Neighbouring trials and run seeds get unrelated seeds: the top bit is set about
        // half the time and every 53rd bit is used.
        let seeds: Vec<u64> = (1..=20u64)
            .flat_map(|run| (0..500).map(move |t| trial_seed(run, t)))
            .collect();
        let high = seeds.iter().filter(|&&s| s >> 52 == 1).count() as f64 / seeds.len() as f64;
        assert!(
            (0.47..0.53).contains(&high),
            "top bit set in {high} of the seeds"
        );
        let or = seeds.iter().fold(0, |a, &s| a | s);
        assert_eq!(or, MASK);
    }

    #[test]
    fn a_run_seed_must_be_below_2_pow_53() {
        assert_eq!(check_run_seed(SEED_LIMIT - 1), Ok(SEED_LIMIT - 1));
        let e = check_run_seed(SEED_LIMIT).unwrap_err();
        assert!(
            e.contains("9007199254740992") && e.contains("found 9007199254740992"),
            "{e}"
        );
    }
}
