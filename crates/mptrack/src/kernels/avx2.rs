//! The [`SimdLevel::Avx2Fma`](super::SimdLevel::Avx2Fma) kernels: x86-64 with AVX2 and FMA
//! (four f64 lanes). Compiled only on x86-64 without `--cfg mptrack_portable`.
//!
//! Every function here is `unsafe` with `#[target_feature]`: the caller (the dispatch in
//! [`super`]) must have checked that the CPU has AVX2 and FMA, which the level's detection
//! does once. The Cholesky panel, the forward solve, the matrix-vector product and the
//! condensed Hessian do exactly the operations of the portable reference in its order (no
//! fused multiply-add): bitwise equal to it. The backward solve's dot products fuse
//! (differ from the unfused reference in rounding only). The Riccati step is
//! `riccati.rs`'s, on this file's four-lane vectors: bitwise the fused portable step.

use std::arch::x86_64::*;

use super::riccati::{self, V4};
use super::{GainMatrix, NU, NX, Pivot, RiccatiFixed, RiccatiWork, StageRows, portable};

/// [`portable::panel_rows`] for the rows `i0..i0 + 4 m` with AVX2, four rows per vector;
/// the four accumulators (one per panel column) stay in registers over the whole sum. With
/// `i0 = j0` the first block is the panel's diagonal block, of which only the entries on
/// and below the diagonal are stored.
///
/// # Safety
/// The CPU must support AVX2. (`i0 + 4 m <= n` and the data's length are asserted.)
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn panel_rows(data: &mut [f64], n: usize, j0: usize, i0: usize, m: usize) {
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

/// The blocked factorisation with the AVX2 panel kernel, compiled for AVX2 throughout.
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn cholesky_lower(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    portable::cholesky_blocked(
        data,
        n,
        tol,
        |d, n, j0, i0| {
            // From the diagonal block on (i0 = j0): its rows are below n since the panel has
            // four columns.
            let m = (n - i0) / 4;
            // SAFETY: AVX2 is guaranteed by the caller and i0 + 4 m <= n.
            unsafe { panel_rows(d, n, j0, i0, m) };
            portable::panel_rows(d, n, j0, i0 + 4 * m);
        },
        true,
    )
}

/// [`portable::forward_solve`] compiled for AVX2 (the same operations).
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn forward_solve(
    l: &[f64],
    n: usize,
    inv_diag: &[f64],
    b: &mut [f64],
    start: usize,
) {
    portable::forward_solve(l, n, inv_diag, b, start)
}

/// [`portable::backward_solve_with`] with the four dot products of a block in AVX2
/// registers (one load of the tail for four columns), fused multiply-add.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn backward_solve(l: &[f64], n: usize, inv_diag: &[f64], b: &mut [f64]) {
    portable::backward_solve_with(l, n, inv_diag, b, |c, x| {
        // SAFETY: the caller guarantees AVX2 and FMA.
        unsafe { dot4(c, x) }
    })
}

/// `[c0 . x, c1 . x, c2 . x, c3 . x]`, all of `x`'s length: four lanes per accumulator,
/// fused, then the horizontal sums and a scalar tail.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
unsafe fn dot4(c: [&[f64]; 4], x: &[f64]) -> [f64; 4] {
    let len = x.len();
    assert!(c.iter().all(|ci| ci.len() == len));
    let mut acc = [_mm256_setzero_pd(); 4];
    let mut i = 0;
    while i + 4 <= len {
        // SAFETY: i + 4 <= len, the length of x and of every c[k] (asserted).
        unsafe {
            let xv = _mm256_loadu_pd(x.as_ptr().add(i));
            for k in 0..4 {
                acc[k] = _mm256_fmadd_pd(_mm256_loadu_pd(c[k].as_ptr().add(i)), xv, acc[k]);
            }
        }
        i += 4;
    }
    // Horizontal sums of the four accumulators into one vector [s0, s1, s2, s3].
    let t0 = _mm256_hadd_pd(acc[0], acc[1]);
    let t1 = _mm256_hadd_pd(acc[2], acc[3]);
    let sum = _mm256_add_pd(
        _mm256_permute2f128_pd::<0x20>(t0, t1),
        _mm256_permute2f128_pd::<0x31>(t0, t1),
    );
    let mut out = [0.0; 4];
    // SAFETY: `out` holds four f64.
    unsafe { _mm256_storeu_pd(out.as_mut_ptr(), sum) };
    for j in i..len {
        for k in 0..4 {
            out[k] += c[k][j] * x[j];
        }
    }
    out
}

/// [`portable::mat_vec`] compiled for AVX2 (the same operations).
///
/// # Safety
/// The CPU must support AVX2.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn mat_vec(m: &[f64], n: usize, x: &[f64], out: &mut [f64]) {
    portable::mat_vec(m, n, x, out)
}

/// [`portable::tracking_columns`] with AVX2, fused into one pass per block column: four
/// stacked rows at a time, `T <- T A_{j+1}` and `H_ij = T_i B_j` are formed in registers
/// and stored once (no zero fill, no copy, no second pass). Every entry gets the same
/// operations in the same order as the portable form (no fused multiply-add), so the
/// result is bitwise the same.
///
/// # Safety
/// The CPU must support AVX2. (The lengths are asserted.)
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn tracking_columns<const NX: usize, const NU: usize>(
    nn: usize,
    tc: &mut [f64],
    pd: &mut [f64],
    a_nz: &[Vec<(usize, usize, f64)>],
    b_nz: &[Vec<(usize, usize, f64)>],
) {
    let n = NU * nn;
    assert!(pd.len() == n * n && tc.len() == NX * n);
    assert!(a_nz.len() >= nn && b_nz.len() >= nn);
    assert!(
        a_nz.iter()
            .chain(b_nz)
            .flatten()
            .all(|&(r, cc, _)| r < NX && cc < NX)
    );
    let tp = tc.as_mut_ptr();
    let pp = pd.as_mut_ptr();
    for j in (0..nn.saturating_sub(1)).rev() {
        let lo = NU * (j + 1);
        let (a_nz, b_nz) = (&a_nz[j + 1], &b_nz[j]);
        let mut e = lo;
        while e + 4 <= n {
            // SAFETY: rows e..e+4 <= n of the NX columns of `tc` (NX n long; r, cc < NX
            // asserted) and of the n columns of `pd` (n n long); the mirror writes rows < n
            // of columns < n.
            unsafe {
                let mut tnew = [_mm256_setzero_pd(); NX];
                for &(r, cc, v) in a_nz {
                    let x = _mm256_loadu_pd(tp.add(r * n + e));
                    tnew[cc] = _mm256_add_pd(tnew[cc], _mm256_mul_pd(x, _mm256_set1_pd(v)));
                }
                for (cc, t) in tnew.iter().enumerate() {
                    _mm256_storeu_pd(tp.add(cc * n + e), *t);
                }
                for c in 0..NU {
                    let mut h = _mm256_setzero_pd();
                    for &(r, cc, v) in b_nz {
                        if cc == c {
                            h = _mm256_add_pd(h, _mm256_mul_pd(tnew[r], _mm256_set1_pd(v)));
                        }
                    }
                    let col = NU * j + c;
                    _mm256_storeu_pd(pp.add(col * n + e), h);
                    let mut hv = [0.0; 4];
                    _mm256_storeu_pd(hv.as_mut_ptr(), h);
                    for (q, hq) in hv.iter().enumerate() {
                        *pp.add((e + q) * n + col) = *hq;
                    }
                }
            }
            e += 4;
        }
        for e in e..n {
            let mut tnew = [0.0; NX];
            for &(r, cc, v) in a_nz {
                tnew[cc] += tc[r * n + e] * v;
            }
            for (cc, t) in tnew.iter().enumerate() {
                tc[cc * n + e] = *t;
            }
            for c in 0..NU {
                let mut h = 0.0;
                for &(r, cc, v) in b_nz {
                    if cc == c {
                        h += tnew[r] * v;
                    }
                }
                let col = NU * j + c;
                pd[col * n + e] = h;
                pd[e * n + col] = h;
            }
        }
    }
}

/// Four f64 lanes in an AVX2 register: the [`V4`] of this level (fused multiply-add).
///
/// A value of this type exists only inside [`riccati_step`] and [`riccati_sweep`] below
/// (the type is private to this file), which require AVX2 and FMA: that is what makes the
/// intrinsics in its methods sound. The methods are `#[inline(always)]` so that they are
/// compiled into those functions, with their features.
#[derive(Clone, Copy)]
struct Avx2(__m256d);

impl V4 for Avx2 {
    const FUSED: bool = true;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        // SAFETY (this and every method below): AVX2 and FMA, see the type's doc.
        Self(unsafe { _mm256_set1_pd(x) })
    }
    #[inline(always)]
    fn load(p: &[f64; 4]) -> Self {
        // SAFETY: `p` holds four f64; unaligned load.
        Self(unsafe { _mm256_loadu_pd(p.as_ptr()) })
    }
    #[inline(always)]
    fn store(self, p: &mut [f64; 4]) {
        // SAFETY: `p` holds four f64; unaligned store.
        unsafe { _mm256_storeu_pd(p.as_mut_ptr(), self.0) }
    }
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        Self(unsafe { _mm256_add_pd(self.0, b.0) })
    }
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        Self(unsafe { _mm256_sub_pd(self.0, b.0) })
    }
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        Self(unsafe { _mm256_mul_pd(self.0, b.0) })
    }
    #[inline(always)]
    fn madd(self, a: Self, b: Self) -> Self {
        Self(unsafe { _mm256_fmadd_pd(a.0, b.0, self.0) })
    }
    #[inline(always)]
    fn nmadd(self, a: Self, b: Self) -> Self {
        Self(unsafe { _mm256_fnmadd_pd(a.0, b.0, self.0) })
    }
    #[inline(always)]
    fn finite(self) -> bool {
        // `x - x` is 0 for finite x and NaN otherwise; NaN compares unordered.
        unsafe {
            let d = _mm256_sub_pd(self.0, self.0);
            _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_EQ_OQ>(d, _mm256_setzero_pd())) == 0xf
        }
    }
    #[inline(always)]
    fn zip(self, b: Self) -> (Self, Self) {
        unsafe {
            // [a0 b0 a2 b2], [a1 b1 a3 b3], then the 128-bit halves recombined.
            let lo = _mm256_unpacklo_pd(self.0, b.0);
            let hi = _mm256_unpackhi_pd(self.0, b.0);
            (
                Self(_mm256_permute2f128_pd::<0x20>(lo, hi)),
                Self(_mm256_permute2f128_pd::<0x31>(lo, hi)),
            )
        }
    }
}

/// One structured Riccati step ([`riccati::step`]) in AVX2 registers with fused
/// multiply-add: bitwise the portable step with `F = true` (the same operations in the same
/// order; `mul_add` is correctly rounded either way).
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn riccati_step(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    st: &StageRows,
    gain: &mut [[f64; NU]; 2 * NX],
) -> bool {
    riccati::step::<Avx2>(ws, f, st, gain)
}

/// The backward sweep ([`riccati::sweep`]), the whole loop compiled for AVX2 and FMA.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn riccati_sweep(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    stages: &[StageRows],
    gains: &mut [GainMatrix],
) -> Result<(), usize> {
    riccati::sweep::<Avx2>(ws, f, stages, gains)
}

/// [`portable::sin_cos_into`] fused, compiled for AVX2 and FMA (LLVM vectorises the
/// straight-line polynomial four angles at a time): bitwise the portable one with `F =
/// true`.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[target_feature(enable = "avx2,fma")]
pub(crate) unsafe fn sin_cos(x: &[f64], s: &mut [f64], c: &mut [f64]) {
    portable::sin_cos_into::<true>(x, s, c)
}
