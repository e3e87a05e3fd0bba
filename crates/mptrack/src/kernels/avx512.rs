//! The [`SimdLevel::Avx512`](super::SimdLevel::Avx512) kernels: x86-64 with AVX-512F, AVX2
//! and FMA (eight f64 lanes). Compiled only on x86-64 without `--cfg mptrack_portable`.
//!
//! Every function here is `unsafe` with `#[target_feature]`: the caller (the dispatch in
//! [`super`]) must have checked that the CPU has AVX-512F, AVX2 and FMA, which the level's
//! detection does once. Both kernels fuse multiply-adds and so differ from the portable
//! reference in rounding only. The other operations of this level are the AVX2 kernels
//! (the dispatch's table in [`super`]).

use std::arch::x86_64::*;

use super::{GainMatrix, NU, NX, Pivot, RiccatiFixed, RiccatiWork, StageMatrix};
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

/// [`portable::riccati_step`] with AVX-512 intrinsics and fused multiply-add: one register
/// per padded column, every block product `L R` as broadcasts of `R`'s entries times `L`'s
/// columns (two partial sums per column), `A'` gathered from `a` by rows.
///
/// # Safety
/// The CPU must support AVX-512F and FMA.
#[target_feature(enable = "avx512f,fma")]
pub(crate) unsafe fn riccati_step(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    a: &[[f64; NX]; NX],
    gain: &mut [[f64; NU]; 2 * NX],
) -> bool {
    // Loads and stores of whole padded columns (8 lanes, in bounds of a `Col`).
    macro_rules! ld {
        ($c:expr) => {{
            let c: &[f64; 8] = &$c;
            // SAFETY: a `Col` holds eight f64.
            unsafe { _mm512_loadu_pd(c.as_ptr()) }
        }};
    }
    macro_rules! st {
        ($c:expr, $v:expr) => {{
            let c: &mut [f64; 8] = &mut $c;
            // SAFETY: a `Col` holds eight f64.
            unsafe { _mm512_storeu_pd(c.as_mut_ptr(), $v) }
        }};
    }
    // `sum_s l[s] r[s]` for a column `r` in memory (6 entries), two partial sums.
    macro_rules! col_prod {
        ($l:expr, $r:expr) => {{
            let r: &[f64] = &$r[..NX];
            let l = &$l;
            let e = _mm512_mul_pd(l[0], _mm512_set1_pd(r[0]));
            let o = _mm512_mul_pd(l[1], _mm512_set1_pd(r[1]));
            let e = _mm512_fmadd_pd(l[2], _mm512_set1_pd(r[2]), e);
            let o = _mm512_fmadd_pd(l[3], _mm512_set1_pd(r[3]), o);
            let e = _mm512_fmadd_pd(l[4], _mm512_set1_pd(r[4]), e);
            let o = _mm512_fmadd_pd(l[5], _mm512_set1_pd(r[5]), o);
            _mm512_add_pd(e, o)
        }};
    }
    let ad: &[f64] = a.as_flattened();
    // Columns of A (entry (s, j) at ad[6 j + s]) are read as scalars; the rows of A
    // (the columns of A') are gathered: lane c of row r is ad[6 c + r].
    let idx = _mm512_set_epi64(0, 0, 30, 24, 18, 12, 6, 0);
    let mut at = [_mm512_setzero_pd(); NX];
    for (r, v) in at.iter_mut().enumerate() {
        // SAFETY: lanes 0..6 read ad[r + 6 c] < 36; lanes 6, 7 are masked off.
        *v = unsafe {
            _mm512_mask_i64gather_pd::<8>(_mm512_setzero_pd(), 0x3f, idx, ad.as_ptr().add(r))
        };
    }
    let mask = ld!(f.c);
    let mut p11 = [_mm512_setzero_pd(); NX];
    let mut p21 = [_mm512_setzero_pd(); NX];
    for s in 0..NX {
        p11[s] = ld!(ws.p11[s]);
        p21[s] = ld!(ws.p21[s]);
    }
    // W11 = P11 A + P12 C, X21 = P21 A + P22 C (dense: the zeros of A cost less than
    // branches that would skip them).
    for j in 0..NX {
        let aj = &ad[NX * j..NX * j + NX];
        let cj = _mm512_set1_pd(f.c[j]);
        let w = _mm512_fmadd_pd(ld!(ws.p12[j]), cj, col_prod!(p11, aj));
        let x = _mm512_fmadd_pd(ld!(ws.p22[j]), cj, col_prod!(p21, aj));
        st!(ws.w11[j], w);
        st!(ws.x21[j], x);
    }
    // X11 = A' W11 + C X21, X12 = A' P12 + C P22.
    for j in 0..NX {
        let x11 = _mm512_fmadd_pd(mask, ld!(ws.x21[j]), col_prod!(at, ws.w11[j]));
        let x12 = _mm512_fmadd_pd(mask, ld!(ws.p22[j]), col_prod!(at, ws.p12[j]));
        st!(ws.x11[j], x11);
        st!(ws.x12[j], x12);
    }
    // P11 B, G2' = P21 B, G1' = A' P11 B + C G2'.
    let mut pb = [_mm512_setzero_pd(); NU];
    let mut g1 = [_mm512_setzero_pd(); NU];
    let mut g2 = [_mm512_setzero_pd(); NU];
    for u in 0..NU {
        pb[u] = col_prod!(p11, f.b[u]);
        g2[u] = col_prod!(p21, f.b[u]);
        st!(ws.pb[u], pb[u]);
    }
    for u in 0..NU {
        g1[u] = _mm512_fmadd_pd(mask, g2[u], col_prod!(at, ws.pb[u]));
    }
    // S = Rbar + B' P11 B (symmetric: one off-diagonal entry).
    let b0 = ld!(f.b[0]);
    let b1 = ld!(f.b[1]);
    let s00 = f.r[0] + _mm512_reduce_add_pd(_mm512_mul_pd(b0, pb[0]));
    let s11 = f.r[1] + _mm512_reduce_add_pd(_mm512_mul_pd(b1, pb[1]));
    let s01 = _mm512_reduce_add_pd(_mm512_mul_pd(b0, pb[1]));
    let det = s00 * s11 - s01 * s01;
    if !(det.is_finite() && det > 0.0 && s00 > 0.0) {
        return false;
    }
    let inv = 1.0 / det;
    let s_inv = [[s11 * inv, -s01 * inv], [-s01 * inv, s00 * inv]];
    // K1' = G1' S^{-1}, K2' = G2' S^{-1}.
    let mut k1 = [_mm512_setzero_pd(); NU];
    let mut k2 = [_mm512_setzero_pd(); NU];
    let zero = _mm512_setzero_pd();
    let mut bad: __mmask8 = 0;
    for u in 0..NU {
        let (i0, i1) = (_mm512_set1_pd(s_inv[0][u]), _mm512_set1_pd(s_inv[1][u]));
        k1[u] = _mm512_fmadd_pd(g1[1], i1, _mm512_mul_pd(g1[0], i0));
        k2[u] = _mm512_fmadd_pd(g2[1], i1, _mm512_mul_pd(g2[0], i0));
        // `x - x` is 0 for finite x and NaN otherwise; NaN compares unequal.
        bad |= _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(_mm512_sub_pd(k1[u], k1[u]), zero);
        bad |= _mm512_cmp_pd_mask::<_CMP_NEQ_UQ>(_mm512_sub_pd(k2[u], k2[u]), zero);
        st!(ws.k1[u], k1[u]);
        st!(ws.k2[u], k2[u]);
    }
    if bad != 0 {
        return false;
    }
    for j in 0..NX {
        for u in 0..NU {
            gain[j][u] = ws.k1[u][j];
            gain[NX + j][u] = ws.k2[u][j];
        }
    }
    // P_k = Qbar + Az' P Az - G' K; column j of G1' K1 is sum_u G1'[:, u] K1'[j, u].
    for j in 0..NX {
        let (k10, k11) = (_mm512_set1_pd(ws.k1[0][j]), _mm512_set1_pd(ws.k1[1][j]));
        let (k20, k21) = (_mm512_set1_pd(ws.k2[0][j]), _mm512_set1_pd(ws.k2[1][j]));
        let c11 = _mm512_add_pd(ld!(ws.x11[j]), ld!(f.q_x[j]));
        let c11 = _mm512_fnmadd_pd(g1[1], k11, _mm512_fnmadd_pd(g1[0], k10, c11));
        let c12 = _mm512_fnmadd_pd(g1[1], k21, _mm512_fnmadd_pd(g1[0], k20, ld!(ws.x12[j])));
        let c21 = _mm512_fnmadd_pd(g2[1], k11, _mm512_fnmadd_pd(g2[0], k10, ld!(ws.x21[j])));
        let c22 = _mm512_add_pd(ld!(ws.p22[j]), ld!(f.q_v[j]));
        let c22 = _mm512_fnmadd_pd(g2[1], k21, _mm512_fnmadd_pd(g2[0], k20, c22));
        st!(ws.p11[j], c11);
        st!(ws.p12[j], c12);
        st!(ws.p21[j], c21);
        st!(ws.p22[j], c22);
    }
    true
}

/// The backward sweep with [`riccati_step`], the whole loop (and `a_of`, inlined) compiled
/// for AVX-512F, AVX2 and FMA.
///
/// # Safety
/// The CPU must support AVX-512F, AVX2 and FMA.
#[target_feature(enable = "avx512f,avx2,fma")]
pub(crate) unsafe fn riccati_sweep(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    gains: &mut [GainMatrix],
    a_of: impl FnMut(usize) -> StageMatrix,
) -> Result<(), usize> {
    portable::riccati_sweep_with(ws, f, gains, a_of, |ws, f, a, g| {
        // SAFETY: the caller guarantees AVX-512F and FMA.
        unsafe { riccati_step(ws, f, a, g) }
    })
}
