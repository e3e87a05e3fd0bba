//! The [`SimdLevel::Avx512`](super::SimdLevel::Avx512) kernels: x86-64 with AVX-512F, AVX2
//! and FMA (eight f64 lanes). Compiled only on x86-64 without `--cfg mptrack_portable`.
//!
//! Every function here is `unsafe` with `#[target_feature]`: the caller (the dispatch in
//! [`super`]) must have checked that the CPU has AVX-512F, AVX2 and FMA, which the level's
//! detection does once. The Cholesky kernel fuses multiply-adds and so differs from the
//! portable reference in rounding only. The other operations of this level, the TVLQR's
//! Riccati step among them, are the AVX2 kernels (the dispatch's table in [`super`]).

use std::arch::x86_64::*;

use super::Pivot;
use super::{avx2, portable};

/// The panel update of [`portable::panel_rows`] with AVX-512 and fused multiply-add for
/// the rows `i0..i0 + 8 m`, all strictly below the panel's diagonal block (`i0 >= j0 +
/// 4`): sixteen rows (two vectors per column, eight accumulators) at a time, then eight.
/// Each entry gets `c -= L[j, k] L[i, k]` one `k` at a time, fused: it differs from the
/// reference order in rounding only.
///
/// # Safety
/// The CPU must support AVX-512F and FMA. (`i0 + 8 m <= n` and the data's length are
/// asserted.)
#[target_feature(enable = "avx512f,fma")]
unsafe fn panel_rows(data: &mut [f64], n: usize, j0: usize, i0: usize, m: usize) {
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

/// The blocked factorisation with the fused AVX-512 panel kernel below the diagonal block
/// (the diagonal block and a remainder of fewer than eight rows take the AVX2 kernel).
///
/// # Safety
/// The CPU must support AVX-512F, FMA and AVX2.
#[target_feature(enable = "avx512f,avx2,fma")]
pub(crate) unsafe fn cholesky_lower(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    portable::cholesky_blocked(
        data,
        n,
        tol,
        |d, n, j0, i0| {
            // The diagonal block (i0 = j0, four rows that exist since the panel has four
            // columns), then eight rows at a time, then four, then single rows.
            // SAFETY: AVX2, AVX-512F and FMA are guaranteed by the caller; j0 + 4 <= n.
            unsafe { avx2::panel_rows(d, n, j0, i0, 1) };
            let i1 = i0 + 4;
            let m8 = (n - i1) / 8;
            // SAFETY: i1 + 8 m8 <= n and i1 = j0 + 4.
            unsafe { panel_rows(d, n, j0, i1, m8) };
            let i2 = i1 + 8 * m8;
            let m4 = (n - i2) / 4;
            // SAFETY: i2 + 4 m4 <= n.
            unsafe { avx2::panel_rows(d, n, j0, i2, m4) };
            portable::panel_rows(d, n, j0, i2 + 4 * m4);
        },
        true,
    )
}
