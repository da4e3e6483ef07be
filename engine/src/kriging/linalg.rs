//! Small dense linear algebra of the GLS step that faer's in-place Cholesky does not cover:
//! the economy QR of `F̃` (p columns, p ≤ a few dozen), its reciprocal condition number (DACE's
//! `rcond` test) and `det(R)^(1/m)` from the Cholesky factor without under- or overflow; and
//! the two triangular solves with one right-hand side of a gradient ascent on the predictor
//! ([`solve_lower`], [`solve_upper`]), which faer's general solver, built for many
//! right-hand sides, does at half the speed for n ≈ 150.

/// In-place Householder QR of the column-major n×p matrix `a` (n ≥ p). On return the upper
/// triangle holds G (up to the signs of its rows, which no quantity of the model depends on);
/// `b` is overwritten by Qᵀb.
pub(super) fn householder_qr(a: &mut [f64], n: usize, p: usize, b: &mut [f64]) {
    for k in 0..p {
        let col = &a[k * n..(k + 1) * n];
        let norm = col[k..].iter().map(|v| v * v).sum::<f64>().sqrt();
        if norm == 0.0 {
            continue;
        }
        let alpha = if col[k] > 0.0 { -norm } else { norm };
        // v = x − αe₁, stored in place below the diagonal; vᵀv = 2(norm² − α x_k).
        let vk = col[k] - alpha;
        let vtv = 2.0 * (norm * norm - alpha * col[k]);
        a[k * n + k] = vk;
        let apply = |target: &mut [f64], v: &[f64]| {
            let s: f64 = v[k..].iter().zip(&target[k..]).map(|(x, y)| x * y).sum();
            let scale = 2.0 * s / vtv;
            for i in k..n {
                target[i] -= scale * v[i];
            }
        };
        let (head, tail) = a.split_at_mut((k + 1) * n);
        let v = &head[k * n..];
        for j in 0..p - k - 1 {
            apply(&mut tail[j * n..(j + 1) * n], v);
        }
        apply(b, v);
        a[k * n + k] = alpha;
        for i in k + 1..n {
            a[k * n + i] = 0.0;
        }
    }
}

/// Reciprocal 1-norm condition number of an upper-triangular p×p matrix (column-major),
/// computed exactly (p is small). Stands in for Matlab's `rcond` estimate in DACE's test.
pub(super) fn rcond_upper(g: &[f64], p: usize) -> f64 {
    let norm1 = |m: &[f64]| {
        (0..p)
            .map(|j| (0..p).map(|i| m[j * p + i].abs()).sum::<f64>())
            .fold(0.0, f64::max)
    };
    if (0..p).any(|i| g[i * p + i] == 0.0) {
        return 0.0;
    }
    // Inverse by back substitution, column by column.
    let mut inv = vec![0.0; p * p];
    for c in 0..p {
        for i in (0..=c).rev() {
            let mut s = if i == c { 1.0 } else { 0.0 };
            for j in i + 1..=c {
                s -= g[j * p + i] * inv[c * p + j];
            }
            inv[c * p + i] = s / g[i * p + i];
        }
    }
    let v = 1.0 / (norm1(g) * norm1(&inv));
    if v.is_finite() {
        v
    } else {
        0.0
    }
}

/// `det(R)^(1/m) = Π diag(C)^(2/m)` from the Cholesky factor (column-major n×n). DACE raises
/// each diagonal element to the power; here the product is formed first, with its power of two
/// taken out every 16 factors so it can neither underflow nor overflow (C's diagonal lies in
/// [√(10+m)ε, √2] for every nugget krigopt allows), and raised once: two `powf` instead of n,
/// a few per cent of a ψ evaluation, with the same value to rounding.
pub(super) fn det_root(c: &[f64], n: usize) -> f64 {
    let e = 2.0 / n as f64;
    let mut mantissa = 1.0f64;
    let mut exponent = 0i64;
    for i in 0..n {
        mantissa *= c[i * n + i];
        if i % 16 == 15 || i == n - 1 {
            if !mantissa.is_normal() {
                // Outside the documented range: DACE's order of operations.
                return (0..n).map(|i| c[i * n + i].powf(e)).product();
            }
            let bits = mantissa.to_bits();
            exponent += ((bits >> 52) & 0x7ff) as i64 - 1023;
            mantissa = f64::from_bits((bits & !(0x7ff << 52)) | (1023 << 52));
        }
    }
    mantissa.powf(e) * (exponent as f64 * e).exp2()
}

/// Solves `Cx = b` in place (`x` holds b on entry) for the lower-triangular n×n `c`
/// (column-major), column by column: after x_j is known, column j below the diagonal is
/// subtracted, an axpy over contiguous memory that vectorises.
pub(crate) fn solve_lower(c: &[f64], n: usize, x: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports the feature the copy is compiled for.
            unsafe { solve_lower_avx2(c, n, x) };
            return;
        }
    }
    solve_lower_generic(c, n, x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_lower_avx2(c: &[f64], n: usize, x: &mut [f64]) {
    solve_lower_generic(c, n, x)
}

/// Without FMA (Rust does not contract `a − b·c`), so every copy gives the same bits.
#[inline(always)]
fn solve_lower_generic(c: &[f64], n: usize, x: &mut [f64]) {
    assert!(c.len() >= n * n && x.len() >= n, "a {n}×{n} system");
    for j in 0..n {
        let col = &c[j * n..(j + 1) * n];
        let xj = x[j] / col[j];
        x[j] = xj;
        for (xi, &cij) in x[j + 1..n].iter_mut().zip(&col[j + 1..]) {
            *xi -= xj * cij;
        }
    }
}

/// Solves `Ux = b` in place for the upper-triangular n×n `u` (column-major), column by
/// column from the last, as [`solve_lower`]: for `U = Cᵀ` pass C's transpose, so that the
/// columns of U, C's rows, are contiguous.
pub(crate) fn solve_upper(u: &[f64], n: usize, x: &mut [f64]) {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: as above.
            unsafe { solve_upper_avx2(u, n, x) };
            return;
        }
    }
    solve_upper_generic(u, n, x)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn solve_upper_avx2(u: &[f64], n: usize, x: &mut [f64]) {
    solve_upper_generic(u, n, x)
}

#[inline(always)]
fn solve_upper_generic(u: &[f64], n: usize, x: &mut [f64]) {
    assert!(u.len() >= n * n && x.len() >= n, "a {n}×{n} system");
    for j in (0..n).rev() {
        let col = &u[j * n..j * n + j + 1];
        let xj = x[j] / col[j];
        x[j] = xj;
        for (xi, &uij) in x[..j].iter_mut().zip(&col[..j]) {
            *xi -= xj * uij;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Both solves recover a known x from b = Cx and b = Cᵀx (products computed here, entry by
    /// entry), for sizes around the chain width and the optimizer's n.
    #[test]
    fn the_triangular_solves_recover_a_known_solution() {
        for n in [1, 2, 3, 4, 5, 7, 150] {
            let mut c = vec![0.0f64; n * n];
            for j in 0..n {
                for i in j..n {
                    let t = ((i * 31 + j * 17) as f64 * 0.618_034).fract();
                    c[j * n + i] = if i == j {
                        1.0 + t
                    } else {
                        (t - 0.5) / n as f64
                    };
                }
            }
            let x: Vec<f64> = (0..n)
                .map(|i| (i as f64 * 0.414_214).fract() - 0.3)
                .collect();
            let mut b: Vec<f64> = (0..n)
                .map(|i| (0..=i).map(|j| c[j * n + i] * x[j]).sum())
                .collect();
            solve_lower(&c, n, &mut b);
            // U = Cᵀ: U's column j (column-major) is C's row j.
            let mut u = vec![0.0f64; n * n];
            for j in 0..n {
                for i in 0..=j {
                    u[j * n + i] = c[i * n + j];
                }
            }
            let mut bt: Vec<f64> = (0..n)
                .map(|i| (i..n).map(|j| c[i * n + j] * x[j]).sum())
                .collect();
            solve_upper(&u, n, &mut bt);
            for i in 0..n {
                assert!(
                    (b[i] - x[i]).abs() < 1e-13,
                    "n {n}, C: x[{i}] {} vs {}",
                    b[i],
                    x[i]
                );
                assert!(
                    (bt[i] - x[i]).abs() < 1e-13,
                    "n {n}, U: x[{i}] {} vs {}",
                    bt[i],
                    x[i]
                );
            }
        }
    }

    #[test]
    fn det_root_equals_the_product_of_powers() {
        // Diagonals across the whole range C can have, including long runs of tiny pivots
        // whose plain product would underflow.
        for (n, lo, hi) in [
            (1, 0.5f64, 0.5f64),
            (7, 0.3, 1.2),
            (150, 1e-7, 1.4),
            (400, 1e-7, 1e-6),
        ] {
            let mut c = vec![0.0f64; n * n];
            for i in 0..n {
                let t = (i as f64 * 0.618_034).fract();
                c[i * n + i] = lo * (hi / lo).powf(t);
            }
            let e = 2.0 / n as f64;
            let direct: f64 = (0..n).map(|i| c[i * n + i].powf(e)).product();
            let got = det_root(&c, n);
            assert!(
                (got - direct).abs() <= 1e-13 * direct,
                "n {n}: {got} vs {direct}"
            );
        }
    }

    #[test]
    fn householder_qr_reproduces_the_matrix() {
        let (n, p) = (5, 3);
        let a: Vec<f64> = (0..n * p)
            .map(|i| ((i * 7 + 3) % 11) as f64 - 4.5)
            .collect();
        let mut qr = a.clone();
        let mut b: Vec<f64> = (0..n).map(|i| i as f64).collect();
        let b0 = b.clone();
        householder_qr(&mut qr, n, p, &mut b);
        // GᵀG = AᵀA (Q orthogonal), and ‖Qᵀb‖ = ‖b‖.
        for i in 0..p {
            for j in 0..p {
                let ata: f64 = (0..n).map(|k| a[i * n + k] * a[j * n + k]).sum();
                let gtg: f64 = (0..=i.min(j)).map(|k| qr[i * n + k] * qr[j * n + k]).sum();
                assert!((ata - gtg).abs() < 1e-12, "{i},{j}: {ata} vs {gtg}");
            }
        }
        let nb: f64 = b.iter().map(|v| v * v).sum();
        let nb0: f64 = b0.iter().map(|v| v * v).sum();
        assert!((nb - nb0).abs() < 1e-12);
    }

    #[test]
    fn rcond_of_identity_and_singular() {
        assert_eq!(rcond_upper(&[1.0, 0.0, 0.0, 1.0], 2), 1.0);
        assert_eq!(rcond_upper(&[1.0, 0.0, 1.0, 0.0], 2), 0.0);
        let v = rcond_upper(&[1.0, 0.0, 0.0, 1e-12], 2);
        assert!(v < 1e-10);
    }
}
