//! The structured TVLQR step and sweep (`super::riccati_sweep`), written once over
//! four-lane vectors ([`V4`]): `portable.rs` implements [`V4`] with arrays (fused where
//! the target has FMA), `avx2.rs` with AVX2 registers and fused multiply-add. Both run
//! exactly the operations below in the same order, so the AVX2 level is bitwise the fused
//! portable one. This file holds no intrinsics.
//!
//! # The step
//!
//! `P = [P11 P12; P21 P22]` (6×6 blocks, each column padded to eight lanes, two vectors),
//! `Az = [A 0; C I]`, `Bz = [B; 0]` (`crate::lqr`). The structure used:
//!
//! - `A = A_fb(k)`: its rows `delta, v, alpha` are the lags, the same at every stage
//!   (`a33 = 1 - lambda_1 dt` plus the steering-rate term, `a44 = 1`, `a45 = dt`,
//!   `a55 = 1 - lambda_2 dt`); its rows `s, y, theta` ([`StageRows`]) are zero in the
//!   column `alpha`, and `A[y, s] = A[s, delta] = A[y, delta] = 0`, `A[y, y] = 1`
//!   (16 nonzeros, 4 of them constant). So `A' x` needs rows 0-3 in the low half and rows
//!   0-2, 4, 5 in the high half (9 of 12 vector multiply-adds), and column `j` of `P A`
//!   two (`j = 0, 3, 5`), three (`j = 1, 2`; in column 1 one is an addition) or four
//!   (`j = 4`, one an addition) columns of `P`.
//! - `B = b_1 e_delta e_1' + b_2 e_alpha e_2'` (eq. 3): `P11 B` is two columns of `P11`
//!   scaled, `S = Rbar + B' P11 B` three entries of it.
//! - `C` is a 0/1 diagonal: `C x` is a masked copy (`x` itself when `C = I`, the
//!   default), `P C` adds chosen columns.
//! - `P` is symmetric: `P12 = P21'` is copied, not computed.
//!
//! With `i = (delta, alpha) = (3, 5)`, `W11 = P11 A + P12 C`, `X21 = P21 A + P22 C`:
//!
//! ```text
//! S        = Rbar + [b_1^2 P11[3,3], b_1 b_2 P11[3,5]; ., b_2^2 P11[5,5]]
//! G2'[:,u] = b_u P21[:, i_u],   G1'[:,u] = b_u (A' P11[:, i_u] + C P21[:, i_u])
//! K1' = G1' S^-1,  K2' = G2' S^-1                      (K_k = [K1 K2])
//! P11 <- Qx + A' W11 + C X21 - G1' K1,   P21 <- X21 - G2' K1
//! P22 <- P22 + Qv - G2' K2,              P12 <- P21'
//! ```
//!
//! `S`, `G` and `K` are the recursion's dependency chain (`P_{k+1}` → `S` → `S^-1` → `K`
//! → `P_k`); they read only the columns 3 and 5 of `P11`, `P21`. The sweep computes them
//! for the next stage as soon as those columns are written (all of `P21`, then `P11`'s
//! columns 3 and 5), before the rest of this stage's update, so that the CPU overlaps the
//! chain (a division among its ~60 cycles) with the rest.

use super::{Block, Col, GainMatrix, NU, NX};

/// Rows `s, y, theta` of `A = A_fb(k)` (lane `j` holds column `j`; lanes 5-7 are zero):
/// what a stage contributes to the step.
pub(crate) type StageRows = [Col; 3];

/// Four f64 lanes with the operations of the step. `madd`/`nmadd` fuse when `FUSED`.
pub(crate) trait V4: Copy {
    /// Whether `madd`/`nmadd` round once (also chosen for the step's scalar operations).
    const FUSED: bool;
    /// All lanes `x`.
    fn splat(x: f64) -> Self;
    /// Four consecutive values.
    fn load(p: &[f64; 4]) -> Self;
    /// Stores the four lanes.
    fn store(self, p: &mut [f64; 4]);
    /// `self + b`.
    fn add(self, b: Self) -> Self;
    /// `self - b`.
    fn sub(self, b: Self) -> Self;
    /// `self * b`.
    fn mul(self, b: Self) -> Self;
    /// `self + a b`.
    fn madd(self, a: Self, b: Self) -> Self;
    /// `self - a b`.
    fn nmadd(self, a: Self, b: Self) -> Self;
    /// `true` if every lane is finite.
    fn finite(self) -> bool;
    /// The lanes of `self` and `b` interleaved: `([a0, b0, a1, b1], [a2, b2, a3, b3])`.
    fn zip(self, b: Self) -> (Self, Self);
}

/// `acc + a b` on scalars, fused as `V`'s vectors are (as `portable::madd`).
#[inline(always)]
fn smadd<V: V4>(acc: f64, a: f64, b: f64) -> f64 {
    if V::FUSED {
        super::portable::madd::<true>(acc, a, b)
    } else {
        super::portable::madd::<false>(acc, a, b)
    }
}

/// Half `h` (lanes `4h..4h + 4`) of a padded column.
#[inline(always)]
fn half(c: &Col, h: usize) -> &[f64; 4] {
    c[4 * h..4 * h + 4].try_into().expect("a Col has 8 lanes")
}

#[inline(always)]
fn half_mut(c: &mut Col, h: usize) -> &mut [f64; 4] {
    (&mut c[4 * h..4 * h + 4])
        .try_into()
        .expect("a Col has 8 lanes")
}

/// A padded column as two vectors.
#[derive(Clone, Copy)]
struct C2<V> {
    lo: V,
    hi: V,
}

impl<V: V4> C2<V> {
    #[inline(always)]
    fn load(c: &Col) -> Self {
        Self {
            lo: V::load(half(c, 0)),
            hi: V::load(half(c, 1)),
        }
    }
    #[inline(always)]
    fn store(self, c: &mut Col) {
        self.lo.store(half_mut(c, 0));
        self.hi.store(half_mut(c, 1));
    }
    #[inline(always)]
    fn add(self, b: Self) -> Self {
        Self {
            lo: self.lo.add(b.lo),
            hi: self.hi.add(b.hi),
        }
    }
    /// `self * x` (a scalar).
    #[inline(always)]
    fn scale(self, x: f64) -> Self {
        let x = V::splat(x);
        Self {
            lo: self.lo.mul(x),
            hi: self.hi.mul(x),
        }
    }
    /// Lane-wise product.
    #[inline(always)]
    fn mul(self, b: Self) -> Self {
        Self {
            lo: self.lo.mul(b.lo),
            hi: self.hi.mul(b.hi),
        }
    }
    /// `self + a x` (a scalar `x`).
    #[inline(always)]
    fn madd(self, a: Self, x: f64) -> Self {
        let x = V::splat(x);
        Self {
            lo: self.lo.madd(a.lo, x),
            hi: self.hi.madd(a.hi, x),
        }
    }
    /// `self - a x` (a scalar `x`).
    #[inline(always)]
    fn nmadd(self, a: Self, x: f64) -> Self {
        let x = V::splat(x);
        Self {
            lo: self.lo.nmadd(a.lo, x),
            hi: self.hi.nmadd(a.hi, x),
        }
    }
    /// `self - self`: zero where finite, NaN elsewhere (a sum of these is finite iff every
    /// term is).
    #[inline(always)]
    fn nan_unless_finite(self) -> Self {
        Self {
            lo: self.lo.sub(self.lo),
            hi: self.hi.sub(self.hi),
        }
    }
}

/// The stage-independent data of the step, padded.
#[derive(Debug, Clone)]
pub(crate) struct RiccatiFixed {
    /// `b_1 = B[delta, 0]`, `b_2 = B[alpha, 1]`, the only nonzeros of `B`.
    pub b: [f64; NU],
    /// `diag C` as 0/1.
    pub c: Col,
    /// `diag Qbar` over `x~` and over `v~`, as blocks.
    pub q_x: Block,
    pub q_v: Block,
    /// `diag Rbar`.
    pub r: [f64; NU],
    /// The lag entries of `A`, the same at every stage: `[a33, a45, a55]` (module doc).
    pub lags: [f64; 3],
}

/// Work storage of the step (all fixed-size).
#[derive(Debug, Clone)]
pub(crate) struct RiccatiWork {
    /// The blocks of the cost-to-go Hessian `P_{k+1}` (then `P_k`), `P12 = P21'` kept as
    /// a block of its own so that every product is a block times a block by columns.
    pub p11: Block,
    pub p12: Block,
    pub p21: Block,
    pub p22: Block,
    /// `W11 = P11 A + P12 C` and `X21 = P21 A + P22 C`, 6×6.
    pub w11: Block,
    pub x21: Block,
    /// `[G1'[:, 0], G1'[:, 1], G2'[:, 0], G2'[:, 1]]` of a stage and of the next one (the
    /// sweep alternates).
    pub g: [[Col; 2 * NU]; 2],
}

impl RiccatiWork {
    /// All zero.
    pub(crate) fn new() -> Self {
        let z = [[0.0; 8]; NX];
        Self {
            p11: z,
            p12: z,
            p21: z,
            p22: z,
            w11: z,
            x21: z,
            g: [[[0.0; 8]; 2 * NU]; 2],
        }
    }
}

/// What the step reads of `A`, in memory (its entries are memory operands of the
/// multiply-adds): the stage's rows `s, y, theta`, and the lag rows' halves that are not
/// zero (`a33 e3` in the low half of row 3, `e4 + a45 e5` and `a55 e5` in the high halves
/// of rows 4 and 5).
#[derive(Clone, Copy)]
struct Rows<'a> {
    st: &'a StageRows,
    lag: &'a [[f64; 4]; 3],
}

/// The nonzero halves of the lag rows ([`Rows`]).
#[inline(always)]
fn lag_rows(f: &RiccatiFixed) -> [[f64; 4]; 3] {
    [
        [0.0, 0.0, 0.0, f.lags[0]],
        [1.0, f.lags[1], 0.0, 0.0],
        [0.0, f.lags[2], 0.0, 0.0],
    ]
}

/// `init + A' x` for a padded column `x` (module doc: 9 of 12 vector multiply-adds).
#[inline(always)]
fn left<V: V4>(a: Rows<'_>, x: &Col, init: C2<V>) -> C2<V> {
    let r = |s: usize, h: usize| V::load(half(&a.st[s], h));
    let lo = init
        .lo
        .madd(r(0, 0), V::splat(x[0]))
        .madd(r(1, 0), V::splat(x[1]))
        .madd(r(2, 0), V::splat(x[2]))
        .madd(V::load(&a.lag[0]), V::splat(x[3]));
    let hi = init
        .hi
        .madd(r(0, 1), V::splat(x[0]))
        .madd(r(1, 1), V::splat(x[1]))
        .madd(r(2, 1), V::splat(x[2]))
        .madd(V::load(&a.lag[1]), V::splat(x[4]))
        .madd(V::load(&a.lag[2]), V::splat(x[5]));
    C2 { lo, hi }
}

/// Column `j` of `P A + Q C` (`st` the stage's rows, `lags` as in [`RiccatiFixed`], `c`
/// the mask of `C`), over the nonzeros of `A`'s column `j`: the kinematic rows have
/// `A[y, s] = A[s, delta] = A[y, delta] = 0` and `A[y, y] = 1` (`crate::lqr` checks them).
#[inline(always)]
fn right<V: V4>(p: &Block, q: &Block, st: &StageRows, lags: &[f64; 3], c: &Col, j: usize) -> C2<V> {
    let mut acc = match j {
        0 => C2::<V>::load(&p[0])
            .scale(st[0][0])
            .madd(C2::<V>::load(&p[2]), st[2][0]),
        1 => C2::<V>::load(&p[0])
            .scale(st[0][1])
            .add(C2::<V>::load(&p[1]))
            .madd(C2::<V>::load(&p[2]), st[2][1]),
        2 | 4 => {
            let acc = C2::<V>::load(&p[0])
                .scale(st[0][j])
                .madd(C2::<V>::load(&p[1]), st[1][j])
                .madd(C2::<V>::load(&p[2]), st[2][j]);
            if j == 4 {
                acc.add(C2::<V>::load(&p[4]))
            } else {
                acc
            }
        }
        3 => C2::<V>::load(&p[2])
            .scale(st[2][3])
            .madd(C2::<V>::load(&p[3]), lags[0]),
        _ => C2::<V>::load(&p[4])
            .scale(lags[1])
            .madd(C2::<V>::load(&p[5]), lags[2]),
    };
    if c[j] != 0.0 {
        // c_j = 1: the masked term is the column itself.
        acc = acc.add(C2::load(&q[j]));
    }
    acc
}

/// `S^-1` of `S = Rbar + B' P11 B` as `[s00, s01, s11]`, or `None` unless `S` is positive
/// definite with a finite determinant.
#[inline(always)]
fn s_inverse<V: V4>(p11: &Block, f: &RiccatiFixed) -> Option<[f64; 3]> {
    let [b1, b2] = f.b;
    let s00 = smadd::<V>(f.r[0], b1, b1 * p11[3][3]);
    let s01 = b1 * (b2 * p11[5][3]);
    let s11 = smadd::<V>(f.r[1], b2, b2 * p11[5][5]);
    let det = s00 * s11 - s01 * s01;
    if !(det.is_finite() && det > 0.0 && s00 > 0.0) {
        return None;
    }
    let inv = 1.0 / det;
    Some([s11 * inv, -s01 * inv, s00 * inv])
}

/// One step (module doc): reads `P_{k+1}` from `ws` and the stage's rows of `A`, writes
/// `K_k` into `gain` (column-major 2×12, `gain[c][u]`) and `P_k` into `ws`. Returns `false`
/// (with `ws` and `gain` unspecified) if `S` is not positive definite or `K_k` is not
/// finite.
#[inline(always)]
pub(crate) fn step<V: V4>(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    st: &StageRows,
    gain: &mut [[f64; NU]; 2 * NX],
) -> bool {
    let c_is_identity = all_on(f);
    let lag = lag_rows(f);
    let rows = Rows { st, lag: &lag };
    if !gain_of::<V>(ws, f, rows, gain, c_is_identity, 0) {
        return false;
    }
    update_first::<V>(ws, f, rows, 0, gain, c_is_identity);
    update_rest::<V>(ws, f, rows, 0, gain, c_is_identity);
    true
}

/// Whether every integrator is on (`C = I`): `C x` is then `x`, no product.
#[inline(always)]
fn all_on(f: &RiccatiFixed) -> bool {
    f.c[..NX].iter().all(|&c| c == 1.0)
}

/// `x`, or `C x` unless `C = I`.
#[inline(always)]
fn masked<V: V4>(f: &RiccatiFixed, c_is_identity: bool, x: C2<V>) -> C2<V> {
    if c_is_identity {
        x
    } else {
        C2::<V>::load(&f.c).mul(x)
    }
}

/// The recursion's dependency chain: `S`, `G` and `K_k` from the columns 3 and 5 of `P11`,
/// `P21` (`P_{k+1}`) and the stage's rows; `K_k` into `gain`, `G` into `ws.g[slot]`.
/// `false` unless `S` is positive definite and `K_k` finite.
#[inline(always)]
fn gain_of<V: V4>(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    rows: Rows<'_>,
    gain: &mut [[f64; NU]; 2 * NX],
    c_is_identity: bool,
    slot: usize,
) -> bool {
    let Some([i00, i01, i11]) = s_inverse::<V>(&ws.p11, f) else {
        return false;
    };
    // G2' = P21 B, G1' = A' P11 B + C P21 B. (No closures over vectors here and below: a
    // closure is compiled without the caller's target features, and the intrinsics in it
    // would not be inlined.)
    let p21 = [C2::<V>::load(&ws.p21[3]), C2::<V>::load(&ws.p21[5])];
    let g1 = [
        left(rows, &ws.p11[3], masked(f, c_is_identity, p21[0])).scale(f.b[0]),
        left(rows, &ws.p11[5], masked(f, c_is_identity, p21[1])).scale(f.b[1]),
    ];
    let g2 = [p21[0].scale(f.b[0]), p21[1].scale(f.b[1])];
    // K1' = G1' S^-1, K2' = G2' S^-1 (S^-1 symmetric: [s00 s01; s01 s11]).
    let k1 = [
        g1[0].scale(i00).madd(g1[1], i01),
        g1[0].scale(i01).madd(g1[1], i11),
    ];
    let k2 = [
        g2[0].scale(i00).madd(g2[1], i01),
        g2[0].scale(i01).madd(g2[1], i11),
    ];
    let check = k1[0]
        .nan_unless_finite()
        .add(k1[1].nan_unless_finite())
        .add(k2[0].nan_unless_finite().add(k2[1].nan_unless_finite()));
    if !check.lo.add(check.hi).finite() {
        return false;
    }
    // K_k into `gain` (column-major 2×12: gain[c] = [K1'[c, 0], K1'[c, 1]], c < 6, then
    // K2'): the two columns of K1' (K2') interleaved.
    let g: &mut [f64] = gain.as_flattened_mut();
    for (base, k) in [(0, &k1), (2 * NX, &k2)] {
        let (a, b) = k[0].lo.zip(k[1].lo);
        store_at(g, base, a);
        store_at(g, base + 4, b);
        let (c, _) = k[0].hi.zip(k[1].hi);
        store_at(g, base + 8, c);
    }
    let out = &mut ws.g[slot];
    g1[0].store(&mut out[0]);
    g1[1].store(&mut out[1]);
    g2[0].store(&mut out[2]);
    g2[1].store(&mut out[3]);
    true
}

/// Stores `v` at `g[at..at + 4]`.
#[inline(always)]
fn store_at<V: V4>(g: &mut [f64], at: usize, v: V) {
    v.store((&mut g[at..at + 4]).try_into().expect("4 lanes"));
}

/// Column `j` of the new `P11 = Qx + A' W11 + C X21 - G1' K1` (after [`update_first`]'s
/// products).
#[inline(always)]
fn new_p11_column<V: V4>(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    rows: Rows<'_>,
    slot: usize,
    gain: &[[f64; NU]; 2 * NX],
    c_is_identity: bool,
    j: usize,
) {
    let init = C2::<V>::load(&f.q_x[j]).add(masked(f, c_is_identity, C2::load(&ws.x21[j])));
    left(rows, &ws.w11[j], init)
        .nmadd(C2::load(&ws.g[slot][0]), gain[j][0])
        .nmadd(C2::load(&ws.g[slot][1]), gain[j][1])
        .store(&mut ws.p11[j]);
}

/// The first part of `P_k` (module doc): `W11`, `X21` from `P_{k+1}`; then all of
/// `P21 = X21 - G2' K1` and `P12 = P21'`, and the columns 3 and 5 of `P11`, which the next
/// stage's [`gain_of`] reads.
#[inline(always)]
fn update_first<V: V4>(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    rows: Rows<'_>,
    slot: usize,
    gain: &[[f64; NU]; 2 * NX],
    c_is_identity: bool,
) {
    for j in 0..NX {
        right::<V>(&ws.p11, &ws.p12, rows.st, &f.lags, &f.c, j).store(&mut ws.w11[j]);
        right::<V>(&ws.p21, &ws.p22, rows.st, &f.lags, &f.c, j).store(&mut ws.x21[j]);
    }
    for j in 0..NX {
        C2::<V>::load(&ws.x21[j])
            .nmadd(C2::load(&ws.g[slot][2]), gain[j][0])
            .nmadd(C2::load(&ws.g[slot][3]), gain[j][1])
            .store(&mut ws.p21[j]);
    }
    for j in 0..NX {
        for i in 0..NX {
            ws.p12[j][i] = ws.p21[i][j];
        }
    }
    new_p11_column::<V>(ws, f, rows, slot, gain, c_is_identity, 3);
    new_p11_column::<V>(ws, f, rows, slot, gain, c_is_identity, 5);
}

/// The rest of `P_k`: the columns 0, 1, 2, 4 of `P11` and `P22 <- P22 + Qv - G2' K2`.
#[inline(always)]
fn update_rest<V: V4>(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    rows: Rows<'_>,
    slot: usize,
    gain: &[[f64; NU]; 2 * NX],
    c_is_identity: bool,
) {
    for j in [0, 1, 2, 4] {
        new_p11_column::<V>(ws, f, rows, slot, gain, c_is_identity, j);
    }
    for j in 0..NX {
        C2::<V>::load(&ws.p22[j])
            .add(C2::load(&f.q_v[j]))
            .nmadd(C2::load(&ws.g[slot][2]), gain[NX + j][0])
            .nmadd(C2::load(&ws.g[slot][3]), gain[NX + j][1])
            .store(&mut ws.p22[j]);
    }
}

/// The backward sweep: for `k = N-1..0` (`N = gains.len() = stages.len()`), [`step`] with
/// `stages[k]` into `gains[k]`, from `P_N` in `ws` to `P_0`; `Err(k)` if stage `k` fails.
/// Software-pipelined: the next stage's gain (the dependency chain) is computed as soon as
/// the columns it reads are, between the two parts of this stage's update, so that the
/// CPU can overlap its latency with the rest of the update. The same operations as
/// [`step`] stage by stage (bitwise equal).
#[inline(always)]
pub(crate) fn sweep<V: V4>(
    ws: &mut RiccatiWork,
    f: &RiccatiFixed,
    stages: &[StageRows],
    gains: &mut [GainMatrix],
) -> Result<(), usize> {
    assert_eq!(stages.len(), gains.len());
    let n = gains.len();
    if n == 0 {
        return Ok(());
    }
    let c_is_identity = all_on(f);
    let lag = lag_rows(f);
    let rows_of = |k: usize| Rows {
        st: &stages[k],
        lag: &lag,
    };
    if !gain_of::<V>(
        ws,
        f,
        rows_of(n - 1),
        &mut gains[n - 1].data.0,
        c_is_identity,
        (n - 1) & 1,
    ) {
        return Err(n - 1);
    }
    for k in (0..n).rev() {
        let (head, tail) = gains.split_at_mut(k);
        let gain = &tail[0].data.0;
        let slot = k & 1;
        update_first::<V>(ws, f, rows_of(k), slot, gain, c_is_identity);
        if k > 0
            && !gain_of::<V>(
                ws,
                f,
                rows_of(k - 1),
                &mut head[k - 1].data.0,
                c_is_identity,
                slot ^ 1,
            )
        {
            return Err(k - 1);
        }
        update_rest::<V>(ws, f, rows_of(k), slot, gain, c_is_identity);
    }
    Ok(())
}
