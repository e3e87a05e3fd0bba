//! Dense column-major kernels of the QP solver, with a vectorised path chosen at run time.
//!
//! The factorisation `P = L L'` is the largest single cost of a solve (`n^3 / 3` flops,
//! 0.33 Mflop at `n = 100`). [`cholesky_lower`] is a left-looking Cholesky blocked by
//! panels of four columns: the update of a panel by all finished columns to its left,
//!
//! ```text
//! L[i, j] -= sum_{k < j0} L[j, k] L[i, k]     j = j0..j0+3, i >= j
//! ```
//!
//! loads each `L[i, k]` once for the four columns (the unblocked form loads it once per
//! column). On x86-64 with AVX-512 and FMA the rows below the panel's diagonal block go
//! sixteen at a time (two vectors per column) with fused multiply-add, `c -= L[j, k]
//! L[i, k]` one `k` at a time; otherwise AVX2 runs four rows per instruction with every
//! entry seeing the same floating-point operations in the same order as the plain
//! column-by-column form ([`cholesky_lower_reference`]): the sum over `k` goes in groups
//! of four, `c -= ((l0 c0 + l1 c1) + l2 c2) + l3 c3`, then one at a time, no fused
//! multiply-add, so that the AVX2 and the scalar builds are bitwise identical (a test
//! checks it) and the fused one differs from them in rounding only (checked to
//! `FUSED_TOL`).
//!
//! # Memory
//! Nothing here allocates.

/// Factorisation failure at the given pivot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Pivot {
    /// Index of the failing pivot.
    pub index: usize,
    /// Its value.
    pub value: f64,
}

/// `true` when the AVX2 path may run (detected once, then cached by `std`). Only where the
/// dispatch exists: x86-64 without `--cfg mptrack_portable`.
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
#[inline]
fn has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2")
}

/// `true` when the AVX-512 path may run (AVX-512F, FMA and AVX2).
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
#[inline]
fn has_avx512() -> bool {
    std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("fma")
        && has_avx2()
}

/// Finishes column `j` of the factor (`d = L[j, j]` after all updates): fails on a pivot
/// that is NaN, infinite or `<= tol`, else `L[j, j] = sqrt(d)` and the entries below are
/// multiplied by `1 / sqrt(d)`.
#[inline(always)]
fn finish_column(data: &mut [f64], n: usize, j: usize, tol: f64) -> Result<(), Pivot> {
    let d = data[j * n + j];
    if d.is_nan() || d <= tol || d.is_infinite() {
        return Err(Pivot { index: j, value: d });
    }
    let s = d.sqrt();
    let inv = 1.0 / s;
    data[j * n + j] = s;
    for x in &mut data[j * n + j + 1..j * n + n] {
        *x *= inv;
    }
    Ok(())
}

/// The plain left-looking factorisation, column by column (the order of operations that
/// [`cholesky_lower`] reproduces). `data` is an n×n column-major matrix; its lower
/// triangle is read and overwritten with `L`, the strict upper triangle is untouched.
#[cfg(test)]
pub(crate) fn cholesky_lower_reference(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    for j in 0..n {
        let (left, right) = data.split_at_mut(j * n);
        let cj = &mut right[j..n];
        let len = n - j;
        let mut k = 0;
        while k + 4 <= j {
            let (l0, l1, l2, l3) = (
                left[k * n + j],
                left[(k + 1) * n + j],
                left[(k + 2) * n + j],
                left[(k + 3) * n + j],
            );
            let c0 = &left[k * n + j..k * n + j + len];
            let c1 = &left[(k + 1) * n + j..(k + 1) * n + j + len];
            let c2 = &left[(k + 2) * n + j..(k + 2) * n + j + len];
            let c3 = &left[(k + 3) * n + j..(k + 3) * n + j + len];
            for i in 0..len {
                cj[i] -= l0 * c0[i] + l1 * c1[i] + l2 * c2[i] + l3 * c3[i];
            }
            k += 4;
        }
        while k < j {
            let ljk = left[k * n + j];
            let ck = &left[k * n + j..k * n + j + len];
            for (x, y) in cj.iter_mut().zip(ck) {
                *x -= ljk * y;
            }
            k += 1;
        }
        finish_column(data, n, j, tol)?;
    }
    Ok(())
}

/// Group update of one entry: `c - (((l0 c0 + l1 c1) + l2 c2) + l3 c3)`.
#[inline(always)]
fn group(c: f64, l: &[f64; 4], x: [f64; 4]) -> f64 {
    c - (l[0] * x[0] + l[1] * x[1] + l[2] * x[2] + l[3] * x[3])
}

/// The panel update of columns `j0..j0+4` (all four exist) by the groups `k < j0`, rows
/// `i0..n` (`i0 >= j0 + 4`: strictly below the panel's diagonal block), scalar.
#[inline(always)]
fn panel_rows_scalar(data: &mut [f64], n: usize, j0: usize, i0: usize) {
    for i in i0..n {
        for c in 0..4 {
            let mut acc = data[(j0 + c) * n + i];
            let mut k = 0;
            while k + 4 <= j0 {
                let l = [
                    data[k * n + j0 + c],
                    data[(k + 1) * n + j0 + c],
                    data[(k + 2) * n + j0 + c],
                    data[(k + 3) * n + j0 + c],
                ];
                let x = [
                    data[k * n + i],
                    data[(k + 1) * n + i],
                    data[(k + 2) * n + i],
                    data[(k + 3) * n + i],
                ];
                acc = group(acc, &l, x);
                k += 4;
            }
            data[(j0 + c) * n + i] = acc;
        }
    }
}

/// [`panel_rows_scalar`] for the rows `i0..i0 + 4 m` with AVX2, four rows per vector; the
/// four accumulators (one per panel column) stay in registers over the whole sum. With
/// `i0 = j0` the first block is the panel's diagonal block, of which only the entries on
/// and below the diagonal are stored.
///
/// # Safety
/// The caller must have checked that the CPU supports AVX2, and `i0 + 4 m <= n`.
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
#[target_feature(enable = "avx2")]
unsafe fn panel_rows_avx2(data: &mut [f64], n: usize, j0: usize, i0: usize, m: usize) {
    use std::arch::x86_64::*;
    assert!(i0 + 4 * m <= n && (j0 + 4) * n <= data.len());
    let p = data.as_mut_ptr();
    for blk in 0..m {
        let i = i0 + 4 * blk;
        // SAFETY: every index below is < (j0 + 4) n <= data.len(): rows i..i+4 <= n of
        // columns k < j0 and j0..j0+4 (asserted above).
        unsafe {
            let mut acc = [
                _mm256_loadu_pd(p.add(j0 * n + i)),
                _mm256_loadu_pd(p.add((j0 + 1) * n + i)),
                _mm256_loadu_pd(p.add((j0 + 2) * n + i)),
                _mm256_loadu_pd(p.add((j0 + 3) * n + i)),
            ];
            let mut k = 0;
            while k + 4 <= j0 {
                let x0 = _mm256_loadu_pd(p.add(k * n + i));
                let x1 = _mm256_loadu_pd(p.add((k + 1) * n + i));
                let x2 = _mm256_loadu_pd(p.add((k + 2) * n + i));
                let x3 = _mm256_loadu_pd(p.add((k + 3) * n + i));
                for (c, a) in acc.iter_mut().enumerate() {
                    let j = j0 + c;
                    let l0 = _mm256_set1_pd(*p.add(k * n + j));
                    let l1 = _mm256_set1_pd(*p.add((k + 1) * n + j));
                    let l2 = _mm256_set1_pd(*p.add((k + 2) * n + j));
                    let l3 = _mm256_set1_pd(*p.add((k + 3) * n + j));
                    let s01 = _mm256_add_pd(_mm256_mul_pd(l0, x0), _mm256_mul_pd(l1, x1));
                    let s012 = _mm256_add_pd(s01, _mm256_mul_pd(l2, x2));
                    let s = _mm256_add_pd(s012, _mm256_mul_pd(l3, x3));
                    *a = _mm256_sub_pd(*a, s);
                }
                k += 4;
            }
            if i == j0 {
                for (c, a) in acc.iter().enumerate() {
                    let mut v = [0.0; 4];
                    _mm256_storeu_pd(v.as_mut_ptr(), *a);
                    for (r, vr) in v.iter().enumerate().skip(c) {
                        *p.add((j0 + c) * n + i + r) = *vr;
                    }
                }
            } else {
                for (c, a) in acc.iter().enumerate() {
                    _mm256_storeu_pd(p.add((j0 + c) * n + i), *a);
                }
            }
        }
    }
}

/// The panel update of [`panel_rows_scalar`] with AVX-512 and fused multiply-add for the
/// rows `i0..i0 + 8 m`, all strictly below the panel's diagonal block (`i0 >= j0 + 4`):
/// sixteen rows (two vectors per column, eight accumulators) at a time, then eight. Each
/// entry gets `c -= L[j, k] L[i, k]` one `k` at a time, fused: it differs from the
/// reference order in rounding only.
///
/// # Safety
/// The caller must have checked that the CPU supports AVX-512F, and `i0 + 8 m <= n`.
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
#[target_feature(enable = "avx512f,fma")]
unsafe fn panel_rows_avx512(data: &mut [f64], n: usize, j0: usize, i0: usize, m: usize) {
    use std::arch::x86_64::*;
    assert!(i0 + 8 * m <= n && (j0 + 4) * n <= data.len() && i0 >= j0 + 4);
    let p = data.as_mut_ptr();
    let mut blk = 0;
    while blk + 2 <= m {
        let i = i0 + 8 * blk;
        // SAFETY: every index below is < (j0 + 4) n <= data.len(): rows i..i+16 <= n of
        // columns k < j0 and j0..j0+4 (asserted above).
        unsafe {
            let mut lo = [_mm512_setzero_pd(); 4];
            let mut hi = [_mm512_setzero_pd(); 4];
            for c in 0..4 {
                lo[c] = _mm512_loadu_pd(p.add((j0 + c) * n + i));
                hi[c] = _mm512_loadu_pd(p.add((j0 + c) * n + i + 8));
            }
            for k in 0..j0 {
                let x0 = _mm512_loadu_pd(p.add(k * n + i));
                let x1 = _mm512_loadu_pd(p.add(k * n + i + 8));
                for c in 0..4 {
                    let l = _mm512_set1_pd(*p.add(k * n + j0 + c));
                    lo[c] = _mm512_fnmadd_pd(l, x0, lo[c]);
                    hi[c] = _mm512_fnmadd_pd(l, x1, hi[c]);
                }
            }
            for c in 0..4 {
                _mm512_storeu_pd(p.add((j0 + c) * n + i), lo[c]);
                _mm512_storeu_pd(p.add((j0 + c) * n + i + 8), hi[c]);
            }
        }
        blk += 2;
    }
    if blk < m {
        let i = i0 + 8 * blk;
        // SAFETY: as above, rows i..i+8 <= n.
        unsafe {
            let mut acc = [_mm512_setzero_pd(); 4];
            for c in 0..4 {
                acc[c] = _mm512_loadu_pd(p.add((j0 + c) * n + i));
            }
            for k in 0..j0 {
                let x = _mm512_loadu_pd(p.add(k * n + i));
                for c in 0..4 {
                    let l = _mm512_set1_pd(*p.add(k * n + j0 + c));
                    acc[c] = _mm512_fnmadd_pd(l, x, acc[c]);
                }
            }
            for c in 0..4 {
                _mm512_storeu_pd(p.add((j0 + c) * n + i), acc[c]);
            }
        }
    }
}

/// Inside the panel `j0..j0+4`: the single updates `k = j0..j-1` of column `j`, then its
/// pivot.
#[inline(always)]
fn finish_panel(data: &mut [f64], n: usize, j0: usize, tol: f64) -> Result<(), Pivot> {
    for c in 0..4 {
        let j = j0 + c;
        for k in j0..j {
            let ljk = data[k * n + j];
            let (left, right) = data.split_at_mut(j * n);
            let ck = &left[k * n + j..k * n + n];
            for (x, y) in right[j..n].iter_mut().zip(ck) {
                *x -= ljk * y;
            }
        }
        finish_column(data, n, j, tol)?;
    }
    Ok(())
}

/// The blocked factorisation (module doc), generic over the panel-row kernel.
#[inline(always)]
fn cholesky_blocked(
    data: &mut [f64],
    n: usize,
    tol: f64,
    rows: impl Fn(&mut [f64], usize, usize, usize),
    rows_from_diagonal: bool,
) -> Result<(), Pivot> {
    let mut j0 = 0;
    while j0 < n {
        let jb = (n - j0).min(4);
        // `rows(data, n, j0, i0)` updates the panel's rows from i0 on; with
        // `rows_from_diagonal` it also does the diagonal block (i0 = j0).
        if jb == 4 && rows_from_diagonal {
            rows(data, n, j0, j0);
            finish_panel(data, n, j0, tol)?;
        } else if jb == 4 {
            // Rows of the diagonal block, entries on or below the diagonal only.
            for c in 0..4 {
                let j = j0 + c;
                for i in j..j0 + 4 {
                    let mut acc = data[j * n + i];
                    let mut k = 0;
                    while k + 4 <= j0 {
                        let l = [
                            data[k * n + j],
                            data[(k + 1) * n + j],
                            data[(k + 2) * n + j],
                            data[(k + 3) * n + j],
                        ];
                        let x = [
                            data[k * n + i],
                            data[(k + 1) * n + i],
                            data[(k + 2) * n + i],
                            data[(k + 3) * n + i],
                        ];
                        acc = group(acc, &l, x);
                        k += 4;
                    }
                    data[j * n + i] = acc;
                }
            }
            rows(data, n, j0, j0 + 4);
            finish_panel(data, n, j0, tol)?;
        } else {
            // The last one to three columns: the plain form.
            for j in j0..n {
                let (left, right) = data.split_at_mut(j * n);
                let cj = &mut right[j..n];
                let len = n - j;
                let mut k = 0;
                while k + 4 <= j {
                    let l = [
                        left[k * n + j],
                        left[(k + 1) * n + j],
                        left[(k + 2) * n + j],
                        left[(k + 3) * n + j],
                    ];
                    for i in 0..len {
                        let x = [
                            left[k * n + j + i],
                            left[(k + 1) * n + j + i],
                            left[(k + 2) * n + j + i],
                            left[(k + 3) * n + j + i],
                        ];
                        cj[i] = group(cj[i], &l, x);
                    }
                    k += 4;
                }
                while k < j {
                    let ljk = left[k * n + j];
                    for (x, y) in cj.iter_mut().zip(&left[k * n + j..k * n + n]) {
                        *x -= ljk * y;
                    }
                    k += 1;
                }
                finish_column(data, n, j, tol)?;
            }
        }
        j0 += jb;
    }
    Ok(())
}

/// In-place lower Cholesky factor of the n×n column-major `data` (lower triangle read and
/// overwritten, strict upper triangle untouched), failing on a pivot `<= tol`. Bitwise
/// equal to [`cholesky_lower_reference`] except on the fused AVX-512 path (module doc).
pub(crate) fn cholesky_lower(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    assert_eq!(data.len(), n * n);
    #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
    if has_avx512() {
        // SAFETY: AVX-512F, FMA and AVX2 were detected.
        return unsafe { cholesky_avx512(data, n, tol) };
    }
    #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
    if has_avx2() {
        // SAFETY: AVX2 was detected.
        return unsafe { cholesky_avx2(data, n, tol) };
    }
    cholesky_blocked(data, n, tol, panel_rows_scalar, false)
}

/// [`cholesky_blocked`] with the fused AVX-512 panel kernel below the diagonal block (the
/// diagonal block and a remainder of fewer than eight rows take the AVX2 kernel).
///
/// # Safety
/// The CPU must support AVX-512F, FMA and AVX2.
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
#[target_feature(enable = "avx512f,avx2,fma")]
unsafe fn cholesky_avx512(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    cholesky_blocked(
        data,
        n,
        tol,
        |d, n, j0, i0| {
            // The diagonal block (i0 = j0, four rows that exist since the panel has four
            // columns), then eight rows at a time, then four, then single rows.
            // SAFETY: AVX2, AVX-512F and FMA were detected by the caller; j0 + 4 <= n.
            unsafe { panel_rows_avx2(d, n, j0, i0, 1) };
            let i1 = i0 + 4;
            let m8 = (n - i1) / 8;
            // SAFETY: i1 + 8 m8 <= n and i1 = j0 + 4.
            unsafe { panel_rows_avx512(d, n, j0, i1, m8) };
            let i2 = i1 + 8 * m8;
            let m4 = (n - i2) / 4;
            // SAFETY: i2 + 4 m4 <= n.
            unsafe { panel_rows_avx2(d, n, j0, i2, m4) };
            panel_rows_scalar(d, n, j0, i2 + 4 * m4);
        },
        true,
    )
}

/// [`cholesky_blocked`] with the AVX2 panel kernel, compiled for AVX2 throughout.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
#[target_feature(enable = "avx2")]
unsafe fn cholesky_avx2(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    cholesky_blocked(
        data,
        n,
        tol,
        |d, n, j0, i0| {
            // From the diagonal block on (i0 = j0): its rows are below n since the panel has
            // four columns.
            let m = (n - i0) / 4;
            // SAFETY: AVX2 was detected by the caller and i0 + 4 m <= n.
            unsafe { panel_rows_avx2(d, n, j0, i0, m) };
            panel_rows_scalar(d, n, j0, i0 + 4 * m);
        },
        true,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// A random SPD matrix `G G' + n I` with a marker in the strict upper triangle.
    fn spd(n: usize, seed: &mut u64) -> Vec<f64> {
        let g: Vec<f64> = (0..n * n).map(|_| lcg(seed)).collect();
        let mut m = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                let mut s = 0.0;
                for k in 0..n {
                    s += g[k * n + i] * g[k * n + j];
                }
                m[j * n + i] = if i >= j {
                    s + if i == j { n as f64 } else { 0.0 }
                } else {
                    -7.0
                };
            }
        }
        m
    }

    /// The fused kernel sums each entry's at most n products in another order with one
    /// rounding fewer per product: a relative difference of at most about `n eps` times
    /// the growth `max |L| / min diag L`, which is below 10 for these `G G' + n I`
    /// (n <= 101: 1e-13); 10× margin.
    const FUSED_TOL: f64 = 1e-12;

    #[test]
    fn blocked_factor_is_bitwise_the_reference_factor_and_keeps_the_upper_triangle() {
        let mut seed = 3;
        for n in [1, 2, 3, 4, 5, 7, 8, 9, 12, 13, 20, 31, 50, 100, 101] {
            let m = spd(n, &mut seed);
            let (mut a, mut b, mut c) = (m.clone(), m.clone(), m.clone());
            cholesky_lower_reference(&mut a, n, 1e-13).expect("SPD");
            cholesky_lower(&mut b, n, 1e-13).expect("SPD");
            cholesky_blocked(&mut c, n, 1e-13, panel_rows_scalar, false).expect("SPD");
            assert!(
                a.iter().zip(&c).all(|(x, y)| x.to_bits() == y.to_bits()),
                "n = {n}"
            );
            // The AVX2 kernel is bitwise the reference; the fused AVX-512 one (the
            // dispatch's choice where the CPU has it) agrees to rounding.
            #[cfg(all(target_arch = "x86_64", not(mptrack_portable)))]
            if has_avx2() {
                let mut d = m.clone();
                // SAFETY: AVX2 was detected.
                unsafe { cholesky_avx2(&mut d, n, 1e-13) }.expect("SPD");
                assert!(
                    a.iter().zip(&d).all(|(x, y)| x.to_bits() == y.to_bits()),
                    "AVX2, n = {n}"
                );
            }
            let scale = a.iter().fold(0.0f64, |s, x| s.max(x.abs()));
            for j in 0..n {
                for i in j..n {
                    let (x, y) = (a[j * n + i], b[j * n + i]);
                    assert!((x - y).abs() <= FUSED_TOL * scale, "n = {n}, ({i}, {j})");
                }
                for i in 0..j {
                    assert_eq!(b[j * n + i], -7.0, "upper ({i}, {j}) of n = {n} changed");
                }
            }
        }
    }

    #[test]
    fn blocked_factor_reports_the_failing_pivot() {
        let n = 9;
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            m[i * n + i] = if i == 6 { -1.0 } else { 1.0 };
        }
        let e = cholesky_lower(&mut m, n, 1e-13).unwrap_err();
        assert_eq!(e.index, 6);
        assert_eq!(e.value, -1.0);
    }
}
