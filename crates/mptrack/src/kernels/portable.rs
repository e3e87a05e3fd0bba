//! The portable reference kernels: plain Rust, no intrinsics, compiled for every target.
//!
//! They are the [`SimdLevel::Portable`](super::SimdLevel::Portable) level, the fallback on
//! CPUs without AVX2 and FMA, the only level under `--cfg mptrack_portable` and on targets
//! other than x86-64, and the reference that every other level is tested against. Several
//! of them are also the bodies that `avx2.rs` compiles with AVX2 enabled (`#[inline(always)]`
//! bodies inside a `#[target_feature]` function): the same operations in the same order, so
//! those levels are bitwise equal to this one.
//!
//! Fused multiply-add: [`madd`] is `a.mul_add(b, acc)` where the target has FMA
//! ([`FMA`]: `target_feature = "fma"` or aarch64, whose FPU always fuses), `acc + a b`
//! otherwise (without the instruction `mul_add` is a slow library call). The Cholesky panel
//! and the condensed Hessian keep unfused products on every target: they are the bitwise
//! reference of the hand-written AVX2 kernels, which do not fuse.

use super::Pivot;
use super::riccati::V4;

/// `true` where the target has fused multiply-add in hardware (x86-64 built with
/// `target_feature = "fma"`, for example `-C target-cpu=native`; every aarch64).
pub(crate) const FMA: bool = cfg!(any(target_feature = "fma", target_arch = "aarch64"));

/// `acc + a b`, fused when `F` (a correctly rounded `mul_add`, so the fused form gives the
/// same bits whether the instruction or the library computes it).
#[inline(always)]
pub(crate) fn madd<const F: bool>(acc: f64, a: f64, b: f64) -> f64 {
    if F { a.mul_add(b, acc) } else { acc + a * b }
}

// ---------------------------------------------------------------------------------------
// Cholesky (`super::cholesky_lower`)
// ---------------------------------------------------------------------------------------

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
/// the blocked kernels reproduce). `data` is an n×n column-major matrix; its lower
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
pub(crate) fn panel_rows(data: &mut [f64], n: usize, j0: usize, i0: usize) {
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

/// The blocked factorisation (module doc of [`super`]), generic over the panel-row kernel
/// `rows(data, n, j0, i0)`, which updates the panel's rows from `i0` on; with
/// `rows_from_diagonal` it also does the diagonal block (`i0 = j0`).
#[inline(always)]
pub(crate) fn cholesky_blocked(
    data: &mut [f64],
    n: usize,
    tol: f64,
    rows: impl Fn(&mut [f64], usize, usize, usize),
    rows_from_diagonal: bool,
) -> Result<(), Pivot> {
    let mut j0 = 0;
    while j0 < n {
        let jb = (n - j0).min(4);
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

/// The portable factorisation: [`cholesky_blocked`] with the scalar panel kernel.
pub(crate) fn cholesky_lower(data: &mut [f64], n: usize, tol: f64) -> Result<(), Pivot> {
    cholesky_blocked(data, n, tol, panel_rows, false)
}

// ---------------------------------------------------------------------------------------
// Triangular solves (`super::forward_solve`, `super::backward_solve`)
// ---------------------------------------------------------------------------------------

/// `L y = b` in place (`super::forward_solve`); `l` is the n×n column-major factor.
#[inline(always)]
pub(crate) fn forward_solve(l: &[f64], n: usize, inv_diag: &[f64], b: &mut [f64], start: usize) {
    let ld = &l[..n * n];
    let mut j = start;
    while j + 4 <= n {
        let c = [
            &ld[j * n..j * n + n],
            &ld[(j + 1) * n..(j + 1) * n + n],
            &ld[(j + 2) * n..(j + 2) * n + n],
            &ld[(j + 3) * n..(j + 3) * n + n],
        ];
        let y0 = b[j] * inv_diag[j];
        let y1 = (b[j + 1] - c[0][j + 1] * y0) * inv_diag[j + 1];
        let y2 = (b[j + 2] - (c[0][j + 2] * y0 + c[1][j + 2] * y1)) * inv_diag[j + 2];
        let y3 = (b[j + 3] - ((c[0][j + 3] * y0 + c[1][j + 3] * y1) + c[2][j + 3] * y2))
            * inv_diag[j + 3];
        b[j] = y0;
        b[j + 1] = y1;
        b[j + 2] = y2;
        b[j + 3] = y3;
        let lo = j + 4;
        let (c0, c1, c2, c3) = (&c[0][lo..], &c[1][lo..], &c[2][lo..], &c[3][lo..]);
        for (i, bi) in b[lo..n].iter_mut().enumerate() {
            *bi -= ((c0[i] * y0 + c1[i] * y1) + c2[i] * y2) + c3[i] * y3;
        }
        j += 4;
    }
    while j < n {
        let yj = b[j] * inv_diag[j];
        b[j] = yj;
        let col = &ld[j * n + j + 1..j * n + n];
        for (bi, li) in b[j + 1..n].iter_mut().zip(col) {
            *bi -= yj * li;
        }
        j += 1;
    }
}

/// `L' x = y` in place (`super::backward_solve`), generic over the four dot products of a
/// block with the solved tail, `dot4(c, x) = [c0 . x, c1 . x, c2 . x, c3 . x]`.
#[inline(always)]
pub(crate) fn backward_solve_with(
    l: &[f64],
    n: usize,
    inv_diag: &[f64],
    b: &mut [f64],
    dot4: impl Fn([&[f64]; 4], &[f64]) -> [f64; 4],
) {
    let ld = &l[..n * n];
    let mut hi = n;
    while hi >= 4 {
        let i = hi - 4;
        let col = |r: usize| &ld[r * n..r * n + n];
        let tail = &b[hi..n];
        let d = dot4(
            [
                &col(i)[hi..n],
                &col(i + 1)[hi..n],
                &col(i + 2)[hi..n],
                &col(i + 3)[hi..n],
            ],
            tail,
        );
        let x3 = (b[i + 3] - d[3]) * inv_diag[i + 3];
        let x2 = (b[i + 2] - d[2] - col(i + 2)[i + 3] * x3) * inv_diag[i + 2];
        let x1 =
            (b[i + 1] - d[1] - (col(i + 1)[i + 2] * x2 + col(i + 1)[i + 3] * x3)) * inv_diag[i + 1];
        let x0 = (b[i] - d[0] - ((col(i)[i + 1] * x1 + col(i)[i + 2] * x2) + col(i)[i + 3] * x3))
            * inv_diag[i];
        b[i] = x0;
        b[i + 1] = x1;
        b[i + 2] = x2;
        b[i + 3] = x3;
        hi = i;
    }
    for i in (0..hi).rev() {
        let col = &ld[i * n + i + 1..i * n + n];
        b[i] = (b[i] - dot(col, &b[i + 1..n])) * inv_diag[i];
    }
}

/// The portable backward solve: [`backward_solve_with`] on four [`dot`]s.
pub(crate) fn backward_solve(l: &[f64], n: usize, inv_diag: &[f64], b: &mut [f64]) {
    backward_solve_with(l, n, inv_diag, b, |c, x| {
        [dot(c[0], x), dot(c[1], x), dot(c[2], x), dot(c[3], x)]
    })
}

/// `a . b` with eight independent partial sums (fused where the target has [`FMA`]): the
/// backward solves are chains of dot products, and one accumulator would make them wait
/// on the adder's latency.
#[inline(always)]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] = madd::<FMA>(acc[k], x[k], y[k]);
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail = madd::<FMA>(tail, *x, *y);
    }
    (((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]))) + tail
}

// ---------------------------------------------------------------------------------------
// Matrix-vector product (`super::mat_vec`)
// ---------------------------------------------------------------------------------------

/// `out = M x` by column axpys (fused where the target has [`FMA`]).
#[inline(always)]
pub(crate) fn mat_vec(m: &[f64], n: usize, x: &[f64], out: &mut [f64]) {
    let out = &mut out[..n];
    out.fill(0.0);
    for (col, xj) in m.chunks_exact(n).zip(x) {
        for (o, c) in out.iter_mut().zip(col) {
            *o = madd::<FMA>(*o, *c, *xj);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Condensed Hessian (`super::tracking_columns`)
// ---------------------------------------------------------------------------------------

/// The block columns of the condensed tracking Hessian below its block diagonal
/// (`super::tracking_columns`), column by column of `A` over its nonzeros, with the work
/// columns `t_next` (`NX n`) and `h_col` (`n`).
#[allow(clippy::too_many_arguments)]
pub(crate) fn tracking_columns<const NX: usize, const NU: usize>(
    nn: usize,
    tc: &mut [f64],
    pd: &mut [f64],
    a_nz: &[Vec<(usize, usize, f64)>],
    b_nz: &[Vec<(usize, usize, f64)>],
    t_next: &mut [f64],
    h_col: &mut [f64],
) {
    let n = NU * nn;
    for j in (0..nn.saturating_sub(1)).rev() {
        let lo = NU * (j + 1);
        // T <- T A_{j+1} on the rows i > j, column by column of A over its nonzeros.
        let tn = &mut *t_next;
        for cc in 0..NX {
            tn[cc * n + lo..cc * n + n].fill(0.0);
        }
        for &(r, cc, v) in &a_nz[j + 1] {
            let (src, dst) = (r * n, cc * n);
            for e in lo..n {
                tn[dst + e] += tc[src + e] * v;
            }
        }
        for cc in 0..NX {
            tc[cc * n + lo..cc * n + n].copy_from_slice(&tn[cc * n + lo..cc * n + n]);
        }
        // H_ij = T_i B_j for all i > j: column NU j + c of P below the block diagonal,
        // and its mirror in row NU j + c.
        for c in 0..NU {
            let h = &mut *h_col;
            h[lo..n].fill(0.0);
            for &(r, cc, v) in &b_nz[j] {
                if cc == c {
                    for e in lo..n {
                        h[e] += tc[r * n + e] * v;
                    }
                }
            }
            let col = NU * j + c;
            pd[col * n + lo..col * n + n].copy_from_slice(&h[lo..n]);
            for e in lo..n {
                pd[e * n + col] = h[e];
            }
        }
    }
}

// ---------------------------------------------------------------------------------------
// Structured Riccati step (`super::riccati`): its four-lane vectors
// ---------------------------------------------------------------------------------------

/// Four lanes in an array: the portable [`V4`], fused when `F`.
#[derive(Clone, Copy)]
pub(crate) struct Lanes<const F: bool>([f64; 4]);

impl<const F: bool> Lanes<F> {
    #[inline(always)]
    fn map(a: Self, b: Self, op: impl Fn(f64, f64) -> f64) -> Self {
        Self(std::array::from_fn(|i| op(a.0[i], b.0[i])))
    }
}

impl<const F: bool> V4 for Lanes<F> {
    const FUSED: bool = F;
    #[inline(always)]
    fn splat(x: f64) -> Self {
        Self([x; 4])
    }
    #[inline(always)]
    fn load(p: &[f64; 4]) -> Self {
        Self(*p)
    }
    #[inline(always)]
    fn store(self, p: &mut [f64; 4]) {
        *p = self.0;
    }
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        Self::map(self, b, |x, y| x + y)
    }
    #[inline(always)]
    fn sub(self, b: Self) -> Self {
        Self::map(self, b, |x, y| x - y)
    }
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        Self::map(self, b, |x, y| x * y)
    }
    #[inline(always)]
    fn madd(self, a: Self, b: Self) -> Self {
        Self(std::array::from_fn(|i| {
            madd::<F>(self.0[i], a.0[i], b.0[i])
        }))
    }
    #[inline(always)]
    fn nmadd(self, a: Self, b: Self) -> Self {
        // acc + (-a) b: exactly acc - a b, unfused or fused.
        Self(std::array::from_fn(|i| {
            madd::<F>(self.0[i], -a.0[i], b.0[i])
        }))
    }
    #[inline(always)]
    fn finite(self) -> bool {
        self.0.iter().all(|x| x.is_finite())
    }
    #[inline(always)]
    fn zip(self, b: Self) -> (Self, Self) {
        let (a, b) = (self.0, b.0);
        (
            Self([a[0], b[0], a[1], b[1]]),
            Self([a[2], b[2], a[3], b[3]]),
        )
    }
}

// ---------------------------------------------------------------------------------------
// Sines and cosines of many angles (`super::sin_cos`)
// ---------------------------------------------------------------------------------------

/// Largest `|x|` the polynomial path takes; beyond it (and for non-finite `x`) the library's
/// `sin_cos` (the quadrant `n` must stay below `2^20` for the exact reduction).
pub(crate) const SIN_COS_POLY_MAX: f64 = 1e5;

/// `(sin x, cos x)`: `x = n pi/2 + r`, `|r| <= pi/4`, `n` the nearest integer to
/// `x 2/pi`, by a three-part (Cody-Waite) reduction whose first two products are exact
/// (`PIO2_1`, `PIO2_2` have 33 significant bits and `|n| < 2^20`); then the Taylor series
/// of `sin r` to `r^15` and of `cos r` to `r^16` (truncation below 0.3 eps on `|r| <=
/// pi/4`), and the quadrant `n mod 4` from the low bits of the rounding sum. Within a few
/// ulp of the library's (tested); straight-line code that vectorises, fused when `F`.
#[inline(always)]
pub(crate) fn sin_cos_one<const F: bool>(x: f64) -> (f64, f64) {
    // pi/2 = PIO2_1 + PIO2_2 + PIO2_3 (66 bits in the first two, exact products with n).
    const PIO2_1: f64 = 1.570_796_326_734_125_6;
    const PIO2_2: f64 = 6.077_100_506_303_966e-11;
    const PIO2_3: f64 = 2.022_266_248_795_950_6e-21;
    // 1.5 2^52: adding it rounds to an integer (ties to even) for |t| < 2^51.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    // 1/n! for the series.
    const S: [f64; 7] = [
        -0.166_666_666_666_666_66,
        0.008_333_333_333_333_333,
        -0.000_198_412_698_412_698_4,
        2.755_731_922_398_589_3e-6,
        -2.505_210_838_544_172e-8,
        1.605_904_383_682_161_3e-10,
        -7.647_163_731_819_816e-13,
    ];
    const C: [f64; 8] = [
        -0.5,
        0.041_666_666_666_666_664,
        -0.001_388_888_888_888_889,
        2.480_158_730_158_73e-5,
        -2.755_731_922_398_589e-7,
        2.087_675_698_786_81e-9,
        -1.147_074_559_772_972_5e-11,
        4.779_477_332_387_385e-14,
    ];
    let t = madd::<F>(ROUND, x, std::f64::consts::FRAC_2_PI);
    let n = t - ROUND;
    let q = t.to_bits() & 3;
    let r = madd::<F>(madd::<F>(madd::<F>(x, -n, PIO2_1), -n, PIO2_2), -n, PIO2_3);
    let r2 = r * r;
    let mut ps = S[6];
    for &c in S[..6].iter().rev() {
        ps = madd::<F>(c, ps, r2);
    }
    let sin_r = madd::<F>(r, r * r2, ps);
    let mut pc = C[7];
    for &c in C[..7].iter().rev() {
        pc = madd::<F>(c, pc, r2);
    }
    let cos_r = madd::<F>(1.0, r2, pc);
    // Quadrant q: (sin, cos) = (S, C), (C, -S), (-S, -C), (-C, S).
    let (s0, c0) = if q & 1 == 0 {
        (sin_r, cos_r)
    } else {
        (cos_r, sin_r)
    };
    let s = f64::from_bits(s0.to_bits() ^ ((q & 2) << 62));
    let c = f64::from_bits(c0.to_bits() ^ (((q + 1) & 2) << 62));
    (s, c)
}

/// `s[i] = sin x[i]`, `c[i] = cos x[i]` ([`sin_cos_one`], the library beyond
/// [`SIN_COS_POLY_MAX`]).
#[inline(always)]
pub(crate) fn sin_cos_into<const F: bool>(x: &[f64], s: &mut [f64], c: &mut [f64]) {
    assert!(s.len() == x.len() && c.len() == x.len());
    for ((xi, si), ci) in x.iter().zip(s.iter_mut()).zip(c.iter_mut()) {
        (*si, *ci) = sin_cos_one::<F>(*xi);
    }
    // Rare: a second pass keeps the first one branch-free.
    for ((xi, si), ci) in x.iter().zip(s.iter_mut()).zip(c.iter_mut()) {
        if xi.is_nan() || xi.abs() > SIN_COS_POLY_MAX {
            (*si, *ci) = xi.sin_cos();
        }
    }
}
