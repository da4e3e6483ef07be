//! Decimal text to `f64`, bit-identical to `str::parse::<f64>`, with a fast path for the plain
//! decimals data files are made of.
//!
//! `krigopt fit` reads thousands of numbers per file on its critical path. Most of them look
//! like `-8.0723385687` or `1.5e-3`: at most 19 digits, a decimal exponent of a few units. For
//! those, when the digits as an integer `w` are at most 2⁵³ and the power of ten `10^|e|` has
//! |e| ≤ 22, both `w` and `10^|e|` are exact doubles, so `w · 10^e` (or `w / 10^−e`) is one
//! correctly rounded IEEE operation and therefore the correctly rounded value of the decimal,
//! which is what `str::parse` returns (Clinger 1990, *How to read floating point numbers
//! accurately*, the "fast path"; the standard library takes the same path after a more general
//! scan). Everything else — more digits, larger exponents, `inf`, `nan`, a leading `.`, a
//! syntax error — goes to `str::parse`, so the results and the errors are the standard
//! library's in every case.

/// Exact powers of ten as doubles (10²² is the largest exactly representable one).
const POW10: [f64; 23] = [
    1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
    1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
];

/// `s.parse::<f64>()`, to the bit and with the same errors.
#[inline]
pub fn parse_f64(s: &str) -> Result<f64, std::num::ParseFloatError> {
    match fast_prefix(s.as_bytes()) {
        Some((v, len)) if len == s.len() => Ok(v),
        _ => s.parse(),
    }
}

/// The value of the number at the start of `b` and its length in bytes, when it has the form
/// `[+-]digits[.digits][(e|E)[+-]digits]` and Clinger's fast path applies (module docs); else
/// `None`. What follows the number is not looked at: a caller that takes the value must check
/// that the number ends where the field does (`parse_f64` of the field would give the same
/// value then).
#[inline]
pub fn fast_prefix(b: &[u8]) -> Option<(f64, usize)> {
    let mut i = 0;
    let negative = match b.first() {
        Some(b'-') => {
            i = 1;
            true
        }
        Some(b'+') => {
            i = 1;
            false
        }
        _ => false,
    };
    // The digits as one integer; at most 19 of them, so it cannot overflow a u64.
    let mut w: u64 = 0;
    let mut digits = 0usize;
    let int_start = i;
    while i < b.len() && b[i].is_ascii_digit() {
        w = w.wrapping_mul(10).wrapping_add(u64::from(b[i] - b'0'));
        i += 1;
    }
    if i == int_start {
        return None;
    }
    digits += i - int_start;
    let mut exponent: i64 = 0;
    if i < b.len() && b[i] == b'.' {
        i += 1;
        let frac_start = i;
        while i < b.len() && b[i].is_ascii_digit() {
            w = w.wrapping_mul(10).wrapping_add(u64::from(b[i] - b'0'));
            i += 1;
        }
        if i == frac_start {
            return None;
        }
        digits += i - frac_start;
        exponent -= (i - frac_start) as i64;
    }
    if digits > 19 {
        return None;
    }
    if i < b.len() && (b[i] == b'e' || b[i] == b'E') {
        i += 1;
        let exp_negative = match b.get(i) {
            Some(b'-') => {
                i += 1;
                true
            }
            Some(b'+') => {
                i += 1;
                false
            }
            _ => false,
        };
        let exp_start = i;
        let mut e: i64 = 0;
        while i < b.len() && b[i].is_ascii_digit() {
            if e < 1_000_000 {
                e = e * 10 + i64::from(b[i] - b'0');
            }
            i += 1;
        }
        if i == exp_start {
            return None;
        }
        exponent += if exp_negative { -e } else { e };
    }
    if w > (1u64 << 53) || !(-22..=22).contains(&exponent) {
        return None;
    }
    let m = w as f64;
    let v = if exponent < 0 {
        m / POW10[(-exponent) as usize]
    } else {
        m * POW10[exponent as usize]
    };
    Some((if negative { -v } else { v }, i))
}

#[cfg(test)]
fn fast_path(b: &[u8]) -> Option<f64> {
    fast_prefix(b).and_then(|(v, len)| (len == b.len()).then_some(v))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn same(s: &str) {
        let ours = parse_f64(s);
        let std = s.parse::<f64>();
        match (ours, std) {
            (Ok(a), Ok(b)) => assert_eq!(a.to_bits(), b.to_bits(), "'{s}': {a:e} vs {b:e}"),
            (Err(a), Err(b)) => assert_eq!(a, b, "'{s}'"),
            (a, b) => panic!("'{s}': {a:?} vs {b:?}"),
        }
    }

    #[test]
    fn hand_picked_cases_match_the_standard_library() {
        for s in [
            "0",
            "-0",
            "+0",
            "1",
            "-1",
            "0.1",
            "-0.0",
            "8.0723385687",
            "29.70224500967949",
            "1e22",
            "1e23",
            "1e-22",
            "1e-23",
            "9007199254740992",
            "9007199254740993",
            "9007199254740993.0",
            "0.35604886781547496",
            "123456789012345678",
            "1234567890123456789",
            "12345678901234567890",
            "1.5e-3",
            "1.5E+3",
            "2e0",
            "7.",
            ".5",
            "-.5",
            "1e",
            "1e+",
            "e5",
            "",
            "-",
            "+",
            "1.2.3",
            "1,5",
            " 1",
            "1 ",
            "inf",
            "-inf",
            "NaN",
            "nan",
            "infinity",
            "0x10",
            "1_000",
            "00000000000000000001",
            "0000000000000000000.1",
            "4.9e-324",
            "1.7976931348623157e308",
            "2.2250738585072014e-308",
            "1e-400",
            "1e400",
            "3.0000000000000004",
            "0.30000000000000004",
            "1e999999999999",
            "1e-999999999999",
        ] {
            same(s);
        }
    }

    #[test]
    fn random_decimals_match_the_standard_library_to_the_bit() {
        // Mantissas of 1 to 21 digits, a decimal point anywhere, exponents from −30 to 30:
        // both sides of every limit of the fast path.
        let mut rng = crate::testdata::Lcg::new(2024);
        let mut pick = |n: usize| (rng.uniform() * n as f64) as usize;
        let (trials, mut fast) = (200_000, 0);
        for _ in 0..trials {
            let len = 1 + pick(21);
            let mut s = String::new();
            match pick(4) {
                0 => s.push('-'),
                1 => s.push('+'),
                _ => {}
            }
            let point = pick(len + 2);
            for k in 0..len {
                if k == point && k > 0 {
                    s.push('.');
                }
                s.push(char::from(b'0' + pick(10) as u8));
            }
            if pick(2) == 0 {
                s.push(if pick(2) == 0 { 'e' } else { 'E' });
                match pick(3) {
                    0 => s.push('-'),
                    1 => s.push('+'),
                    _ => {}
                }
                s.push_str(&pick(31).to_string());
            }
            same(&s);
            fast += usize::from(fast_path(s.as_bytes()).is_some());
        }
        // Both paths were taken, many times each.
        assert!(
            fast > trials / 5 && fast < trials * 4 / 5,
            "{fast} of {trials}"
        );
    }

    #[test]
    fn shortest_round_trip_texts_read_back_exactly() {
        // What krigopt writes (zmij's shortest form) for values of every magnitude.
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut buffer = zmij::Buffer::new();
        for _ in 0..100_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = f64::from_bits(state);
            if v.is_finite() {
                let text = buffer.format(v).to_string();
                assert_eq!(parse_f64(&text).unwrap().to_bits(), v.to_bits(), "{text}");
            }
            // And values with few digits, the common case of data files.
            let short = (state % 10_000_000) as f64 / 1e4 - 500.0;
            same(buffer.format(short));
        }
    }
}
