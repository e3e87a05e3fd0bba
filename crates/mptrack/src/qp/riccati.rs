//! The condensed Hessian `P = 2H` of [`super::condense`] as a Riccati factorisation, never
//! formed (issue 10).
//!
//! With `U = [u(t)', ..., u(t+N-1)']'` and `x(t) = 0`, past inputs `0` (the affine terms,
//! `x(t)` and `tau_hat` only change `q`), the cost of eq. 8 is the quadratic form
//!
//! ```text
//! J(U) = U' H U = sum_{k=1..N} x_k' Q x_k + sum_{k=0..N-1} ( u_k' R0 u_k
//!                 + sum_{i=1..M} ||Delta^i u_k||^2_Ri ),     x_{k+1} = A_k x_k + B_k u_k,
//! Delta^i u_k = sum_{l=0..i} (-1)^l C(i, l) u_{k-l}           (u_{-1} = ... = u_{-M} = 0)
//! ```
//!
//! so `P = 2H` is the Hessian of `J`, `P U` its gradient, and `P^{-1} b` the minimiser of
//! `J(U) - b'U`: an LQ problem in the augmented state `z_k = [x_k; s_k]`,
//! `s_k = [u_{k-1}; ...; u_{k-M}]` (dimension `NX + NU M`), whose shift register
//! `s_{k+1} = [u_k; s_k minus its last block]` is a re-indexing, not a product.
//!
//! # Factorisation (backward Riccati recursion)
//! The value function is `V_k(z) = z' P_k z` with `P_N = [Q 0; 0 0]`. At stage `k` the
//! stage cost plus `V_{k+1}` is a quadratic form `G` in `y = [u_k; s_k]` (blocks `y_0 = u_k`,
//! `y_j = u_{k-j}`, `j = 1..M`) and `x_k`; with `P_{k+1} = [Pxx Pxs_j; . Pss_ij]` (blocks
//! over `s_{k+1}`, whose block `j` is `y_j`, `j < M`) and `W_ab = diag(R0 [a = b = 0] +
//! sum_i R_i c_ia c_ib)` the difference weights between lags `a`, `b` (`c_il = (-1)^l C(i, l)`):
//!
//! ```text
//! G_xx    = Q + A' Pxx A
//! G_xy0   = A' (Pxx B + Pxs_0),        G_xyj = A' Pxs_j (0 < j < M),   G_xyM = 0
//! G_yayb  = Pss_ab + [a = 0] B'Pxs_b + [b = 0] Pxs_a'B + [a = b = 0] B'Pxx B + W_ab
//! Rbar_k  = G_y0y0 = L_k L_k'           (a non-positive pivot: P is not positive definite)
//! Shat_k  = L_k^{-1} [G_xy0', G_y0y1, ..., G_y0yM]        (NU x (NX + NU M))
//! P_k     = G_zz - Shat_k' Shat_k                          (z = [x; y_1; ...; y_M])
//! ```
//!
//! This is block Gaussian elimination of `P` from the last stage to the first, so all
//! pivots `Rbar_k` are positive definite exactly when `P` is.
//!
//! # Solve
//! `P U = b` is the LQ problem with the linear stage terms `-b_k' u_k`. The backward pass
//! carries `V_k(z) = z'P_k z + 2 p_k' z` (`p_N = 0`): with `g_y0 = B'px + ps_0 - b_k / 2`,
//! `g_yj = ps_j`, `g_x = A'px`, it stores `ghat_k = L_k^{-1} g_y0` and sets
//! `p_k = g_z - Shat_k' ghat_k`; the forward rollout from `z_0 = 0` is
//! `u_k = -L_k^{-T} (Shat_k z_k + ghat_k)`, `x_{k+1} = A_k x_k + B_k u_k`. Trailing stages
//! with `b_k = 0` have `p = 0` and `ghat = 0` and are skipped.
//!
//! # Product
//! `P U = grad J`: simulate `x_k` forward, run the adjoint `lambda_N = Q x_N`,
//! `lambda_k = Q x_k + A_k' lambda_{k+1}` backward, `(P U)_k = 2 B_k' lambda_{k+1} +
//! 2 sum_{a,b} W_ab u_{k+a-b}` (over the lags that stay inside the horizon).
//!
//! # Slack block
//! `RiccatiHessian::with_tail` appends `T` variables with the Hessian `d I` after `U`
//! (the slacks of soft state rows, `d = 2 rho`): `P = blockdiag(P_U, d I)`.
//!
//! # Diagonal
//! `factor` also computes `max_i P_ii` (the scale of the active-set method's dual guard)
//! from the Lyapunov cost-to-go `Pl_N = Q`, `Pl_k = Q + A_k' Pl_{k+1} A_k`:
//! `P_(u_k, u_k) = 2 (B_k' Pl_{k+1} B_k + sum_{a <= min(M, N-1-k)} W_aa)`. Both `A'P A`
//! products run over the nonzeros of `A_k` (eq. 3: 13 of 36).
//!
//! Cost per stage: factor `O((NX + NU M)^2 NU + NX^3)`, solve and product `O(NX^2 +
//! NU (NX + NU M))`: all `O(N)`, against the `O(N^2)` Hessian, `O(N^3)` Cholesky and `O(N^2)`
//! solves and products of the dense path.
//!
//! # Memory
//! [`RiccatiHessian::new`] allocates everything; `factor`, `solve_in_place` and `mul`
//! allocate nothing (`dense_into`, a check, does).

use nalgebra::{SMatrix, SVector};

use super::condense::CondenseSpec;
use super::hessian::NotPositiveDefinite;

/// Relative pivot tolerance of [`RiccatiHessian::factor`]: a pivot of `Rbar_k` at or below
/// this fraction of its diagonal entry before elimination is rejected (the same relative
/// threshold as the dense factorisation of `gi`).
pub(crate) const PIVOT_REL_TOL: f64 = 1e-13;

/// The Hessian `P = 2H` of the condensed QP for given stages, held as its Riccati
/// factorisation (module doc).
#[derive(Debug, Clone)]
pub struct RiccatiHessian<const NX: usize, const NU: usize> {
    /// Number of stages `N`.
    horizon: usize,
    /// Difference order `M`.
    order: usize,
    /// `diag Q`.
    q: SVector<f64, NX>,
    /// `W_ab`, `(M+1) x (M+1)` lags, diagonal NU each, row-major `a (M+1) + b`.
    w: Vec<SVector<f64, NU>>,
    /// `A_k`, `k = 0..N-1` (copies of the last `factor` call).
    a: Vec<SMatrix<f64, NX, NX>>,
    /// Nonzeros `(row, col, value)` of `A_k`, capacity NX² each.
    a_nz: Vec<Vec<(usize, usize, f64)>>,
    /// Number `T` and Hessian `d` of the trailing diagonal block.
    tail: usize,
    tail_diag: f64,
    /// `max_i P_ii` of the last `factor`, once computed (`None` until asked for: only the
    /// solver's dual guard needs it, and only when a multiplier grows large).
    max_diag: Option<f64>,
    /// The failing pivot of the last `factor`, if it failed.
    failure: Option<NotPositiveDefinite>,
    /// `B_k`, `k = 0..N-1`.
    b: Vec<SMatrix<f64, NX, NU>>,
    /// `L_k`, lower Cholesky factor of `Rbar_k` with `1 / L_k[i, i]` on the diagonal, N.
    l: Vec<SMatrix<f64, NU, NU>>,
    /// `Shat_k` x-part, `L_k^{-1} G_xy0'`, NU×NX, N.
    sx: Vec<SMatrix<f64, NU, NX>>,
    /// `Shat_k` s-part, `L_k^{-1} G_y0y(j+1)`, NU×NU, `M` per stage (stage-major).
    ss: Vec<SMatrix<f64, NU, NU>>,
    /// Whether the last `factor` succeeded.
    factored: bool,
    /// `P_{k+1}` during the recursion: `Pxx` NX×NX, `Pxs_j` NX×NU (M), `Pss_ij` NU×NU (M²).
    pxx: SMatrix<f64, NX, NX>,
    pxs: Vec<SMatrix<f64, NX, NU>>,
    pss: Vec<SMatrix<f64, NU, NU>>,
    /// `G_xyj`, NX×NU, `j = 0..M`, and `G_yayb`, NU×NU, `(M+1)²` (row-major).
    gxy: Vec<SMatrix<f64, NX, NU>>,
    gyy: Vec<SMatrix<f64, NU, NU>>,
    /// `ps_j`, the s-part of `p_k` in the solve, NU, M.
    ps: Vec<SVector<f64, NU>>,
    /// `x_k` of the product, NX, N+1.
    xs: Vec<SVector<f64, NX>>,
}

/// `A' P A` for symmetric `P`, over the nonzeros `nz` of `A`: `X = P A` by columns
/// (`X_:c += v P_:r`), then `A'P A = X'A` by columns (`(X'A)_:c += v (X')_:r`).
#[inline(always)]
fn sandwich<const NX: usize>(
    p: &SMatrix<f64, NX, NX>,
    nz: &[(usize, usize, f64)],
) -> SMatrix<f64, NX, NX> {
    let mut x = SMatrix::<f64, NX, NX>::zeros();
    for &(r, c, v) in nz {
        let src = p.column(r).into_owned();
        x.column_mut(c).axpy(v, &src, 1.0);
    }
    let xt = x.transpose();
    let mut y = SMatrix::<f64, NX, NX>::zeros();
    for &(r, c, v) in nz {
        let src = xt.column(r).into_owned();
        y.column_mut(c).axpy(v, &src, 1.0);
    }
    y
}

/// Binomial coefficients with alternating sign, `(-1)^l C(i, l)`, `l = 0..=i`.
fn diff_coefs(i: usize) -> Vec<f64> {
    let mut c = vec![1.0];
    for l in 1..=i {
        let prev = c[l - 1];
        c.push(-prev * (i + 1 - l) as f64 / l as f64);
    }
    c
}

/// Lower Cholesky factor of the symmetric `m` (lower triangle read) with the reciprocal
/// pivots on the diagonal; `Err((i, d))` on a pivot `d <= PIVOT_REL_TOL |m_ii|`.
fn chol_inv_diag<const NU: usize>(
    m: &SMatrix<f64, NU, NU>,
) -> Result<SMatrix<f64, NU, NU>, (usize, f64)> {
    let mut l = SMatrix::<f64, NU, NU>::zeros();
    for j in 0..NU {
        let mut d = m[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !d.is_finite() || d <= PIVOT_REL_TOL * m[(j, j)].abs() {
            return Err((j, d));
        }
        let ljj = d.sqrt();
        l[(j, j)] = 1.0 / ljj;
        for i in j + 1..NU {
            let mut s = m[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / ljj;
        }
    }
    Ok(l)
}

/// `x <- L^{-1} x` for `L` from [`chol_inv_diag`].
#[inline(always)]
fn l_solve<const NU: usize, const C: usize>(l: &SMatrix<f64, NU, NU>, x: &mut SMatrix<f64, NU, C>) {
    for c in 0..C {
        for i in 0..NU {
            let mut s = x[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * x[(k, c)];
            }
            x[(i, c)] = s * l[(i, i)];
        }
    }
}

/// `x <- L^{-T} x` for `L` from [`chol_inv_diag`].
#[inline(always)]
fn lt_solve<const NU: usize>(l: &SMatrix<f64, NU, NU>, x: &mut SVector<f64, NU>) {
    for i in (0..NU).rev() {
        let mut s = x[i];
        for k in i + 1..NU {
            s -= l[(k, i)] * x[k];
        }
        x[i] = s * l[(i, i)];
    }
}

impl<const NX: usize, const NU: usize> RiccatiHessian<NX, NU> {
    /// Allocates the workspace for the Hessian of `spec` (`q`, `r0`, `r_diff`, `horizon`;
    /// bounds and rows are not used).
    pub fn new(spec: &CondenseSpec<NX, NU>) -> Self {
        Self::with_tail(spec, 0, 1.0)
    }

    /// [`RiccatiHessian::new`] with `tail` more variables after `U` whose Hessian is
    /// `tail_diag I` (module doc; `tail_diag > 0`).
    pub(crate) fn with_tail(spec: &CondenseSpec<NX, NU>, tail: usize, tail_diag: f64) -> Self {
        assert!(
            tail == 0 || tail_diag > 0.0,
            "the slack Hessian must be positive"
        );
        let nn = spec.horizon;
        let m = spec.order();
        let mut w = vec![SVector::<f64, NU>::zeros(); (m + 1) * (m + 1)];
        w[0] += spec.r0;
        for (oi, r) in spec.r_diff.iter().enumerate() {
            let cf = diff_coefs(oi + 1);
            for (la, ca) in cf.iter().enumerate() {
                for (lb, cb) in cf.iter().enumerate() {
                    w[la * (m + 1) + lb] += r * (ca * cb);
                }
            }
        }
        Self {
            horizon: nn,
            order: m,
            q: spec.q,
            w,
            a: vec![SMatrix::zeros(); nn],
            a_nz: (0..nn).map(|_| Vec::with_capacity(NX * NX)).collect(),
            tail,
            tail_diag,
            max_diag: None,
            failure: None,
            b: vec![SMatrix::zeros(); nn],
            l: vec![SMatrix::zeros(); nn],
            sx: vec![SMatrix::zeros(); nn],
            ss: vec![SMatrix::zeros(); nn * m],
            factored: false,
            pxx: SMatrix::zeros(),
            pxs: vec![SMatrix::zeros(); m],
            pss: vec![SMatrix::zeros(); m * m],
            gxy: vec![SMatrix::zeros(); m + 1],
            gyy: vec![SMatrix::zeros(); (m + 1) * (m + 1)],
            ps: vec![SVector::zeros(); m],
            xs: vec![SVector::zeros(); nn + 1],
        }
    }

    /// Number of variables `n = NU N + T` (`T` trailing slack variables).
    pub fn n(&self) -> usize {
        NU * self.horizon + self.tail
    }

    /// `max_i P_ii` of the last [`RiccatiHessian::factor`] (module doc), computed on the
    /// first call after it (a backward pass over the stages, about a third of the
    /// factorisation's time) and kept.
    ///
    /// # Memory
    /// Allocates nothing.
    pub(crate) fn max_diag(&mut self) -> f64 {
        match self.max_diag {
            Some(d) => d,
            None => {
                let d = self.diagonal();
                self.max_diag = Some(d);
                d
            }
        }
    }

    /// Forms the dense `P` (n×n, column-major into `out`) column by column with
    /// [`RiccatiHessian::mul`]: `O(N^2)`, for checks (the optimizer forms `P` on demand with
    /// `Condenser::hessian_into` instead).
    ///
    /// # Memory
    /// Allocates two n-vectors.
    pub fn dense_into(&mut self, out: &mut nalgebra::DMatrix<f64>) {
        let n = self.n();
        assert!(out.nrows() == n && out.ncols() == n);
        let mut e = vec![0.0; n];
        let mut col = vec![0.0; n];
        for j in 0..n {
            e[j] = 1.0;
            self.mul(&e, &mut col);
            out.column_mut(j).copy_from_slice(&col);
            e[j] = 0.0;
        }
    }

    /// Difference order `M`.
    pub fn order(&self) -> usize {
        self.order
    }

    /// Whether the last [`RiccatiHessian::factor`] succeeded.
    pub fn is_factored(&self) -> bool {
        self.factored
    }

    /// The stages of the last [`RiccatiHessian::factor`]: `(A_k, B_k)`, N each.
    pub fn stages(&self) -> (&[SMatrix<f64, NX, NX>], &[SMatrix<f64, NX, NU>]) {
        (&self.a, &self.b)
    }

    /// Copies the stages `A_k`, `B_k` (`k = 0..N-1`, at least N each) and runs the backward
    /// Riccati recursion (module doc). Fails, naming the variable `NU k + i` of the first
    /// failing pivot, when `P` is not (numerically) positive definite; the product
    /// [`RiccatiHessian::mul`] works either way.
    ///
    /// # Memory
    /// Allocates nothing.
    pub fn factor(
        &mut self,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
    ) -> Result<(), NotPositiveDefinite> {
        let nn = self.horizon;
        assert!(a.len() >= nn && b.len() >= nn, "need N stages");
        self.a.copy_from_slice(&a[..nn]);
        self.b.copy_from_slice(&b[..nn]);
        self.factored = false;
        for k in 0..nn {
            let nz = &mut self.a_nz[k];
            nz.clear();
            for c in 0..NX {
                for r in 0..NX {
                    let v = a[k][(r, c)];
                    if v != 0.0 {
                        nz.push((r, c, v));
                    }
                }
            }
        }
        self.max_diag = None;
        let res = self.recursion();
        self.failure = res.err();
        self.factored = res.is_ok();
        res
    }

    /// `max_i P_ii` over `U` and the trailing block (module doc).
    fn diagonal(&self) -> f64 {
        let mut max_diag: f64 = if self.tail > 0 { self.tail_diag } else { 0.0 };
        let nn = self.horizon;
        let m1 = self.order + 1;
        let qd = SMatrix::<f64, NX, NX>::from_diagonal(&self.q);
        let mut pl = qd;
        for k in (0..nn).rev() {
            let bpb = self.b[k].tr_mul(&(pl * self.b[k]));
            for i in 0..NU {
                let mut d = bpb[(i, i)];
                for la in 0..m1.min(nn - k) {
                    d += self.w[la * m1 + la][i];
                }
                max_diag = max_diag.max((2.0 * d).abs());
            }
            if k > 0 {
                pl = qd + sandwich(&pl, &self.a_nz[k]);
            }
        }
        max_diag
    }

    /// The backward Riccati recursion over the stored stages (module doc).
    fn recursion(&mut self) -> Result<(), NotPositiveDefinite> {
        let nn = self.horizon;
        let m = self.order;
        let m1 = m + 1;
        let qd = SMatrix::<f64, NX, NX>::from_diagonal(&self.q);
        // P_N = [Q 0; 0 0].
        self.pxx = qd;
        self.pxs.fill(SMatrix::zeros());
        self.pss.fill(SMatrix::zeros());
        for k in (0..nn).rev() {
            let (ak, bk) = (&self.a[k], &self.b[k]);
            // G over x and y = [u_k; s_k].
            let pb = self.pxx * bk;
            let t0 = if m > 0 { pb + self.pxs[0] } else { pb };
            self.gxy[0] = ak.tr_mul(&t0);
            for j in 1..m {
                self.gxy[j] = ak.tr_mul(&self.pxs[j]);
            }
            if m > 0 {
                // y_M = u_{k-M} leaves the shift register.
                self.gxy[m] = SMatrix::zeros();
            }
            for ya in 0..m1 {
                for yb in ya..m1 {
                    let mut g = SMatrix::<f64, NU, NU>::from_diagonal(&self.w[ya * m1 + yb]);
                    if ya < m && yb < m {
                        g += self.pss[ya * m + yb];
                    }
                    if ya == 0 {
                        if yb == 0 {
                            g += bk.tr_mul(&t0);
                            if m > 0 {
                                g += self.pxs[0].tr_mul(bk);
                            }
                        } else if yb < m {
                            g += bk.tr_mul(&self.pxs[yb]);
                        }
                    }
                    self.gyy[ya * m1 + yb] = g;
                    if yb != ya {
                        self.gyy[yb * m1 + ya] = g.transpose();
                    }
                }
            }
            let lk = chol_inv_diag(&self.gyy[0]).map_err(|(i, d)| NotPositiveDefinite {
                pivot: NU * k + i,
                value: d,
            })?;
            self.l[k] = lk;
            let mut sx = self.gxy[0].transpose();
            l_solve(&lk, &mut sx);
            self.sx[k] = sx;
            for j in 0..m {
                let mut s = self.gyy[j + 1];
                l_solve(&lk, &mut s);
                self.ss[k * m + j] = s;
            }
            if k == 0 {
                break;
            }
            // P_k = G_zz - Shat' Shat, z = [x; y_1..y_M]; Q applies at k >= 1.
            let gxx = qd + sandwich(&self.pxx, &self.a_nz[k]);
            let pxx = gxx - sx.tr_mul(&sx);
            self.pxx = (pxx + pxx.transpose()) * 0.5;
            for j in 0..m {
                let s = &self.ss[k * m + j];
                self.pxs[j] = self.gxy[j + 1] - sx.tr_mul(s);
            }
            for i in 0..m {
                for j in i..m {
                    let v = self.gyy[(i + 1) * m1 + j + 1]
                        - self.ss[k * m + i].tr_mul(&self.ss[k * m + j]);
                    self.pss[i * m + j] = v;
                    if j != i {
                        self.pss[j * m + i] = v.transpose();
                    }
                }
            }
        }
        Ok(())
    }

    /// `b <- P^{-1} b` (n = NU N) with the factorisation of the last successful
    /// [`RiccatiHessian::factor`] (module doc). Trailing stages with `b_k = 0` cost nothing.
    ///
    /// # Panics
    /// If the last `factor` failed or was never called.
    ///
    /// # Memory
    /// Allocates nothing (the s-part of `p_k` lives in the workspace, hence `&mut self`).
    pub fn solve_in_place(&mut self, b: &mut [f64]) {
        assert!(self.factored, "solve_in_place needs a successful factor");
        let nn = self.horizon;
        let m = self.order;
        assert_eq!(b.len(), self.n());
        let (b, bt) = b.split_at_mut(NU * nn);
        for v in bt.iter_mut() {
            *v /= self.tail_diag;
        }
        let Some(last) = b.iter().rposition(|v| *v != 0.0) else {
            return;
        };
        let kl = last / NU;
        // Backward pass: ghat_k into b_k.
        let mut px = SVector::<f64, NX>::zeros();
        self.ps.fill(SVector::zeros());
        for k in (0..=kl).rev() {
            let bk = &self.b[k];
            let mut g = bk.tr_mul(&px);
            if m > 0 {
                g += self.ps[0];
            }
            for i in 0..NU {
                g[i] -= 0.5 * b[NU * k + i];
            }
            l_solve(&self.l[k], &mut g);
            b[NU * k..NU * k + NU].copy_from_slice(g.as_slice());
            if k == 0 {
                break;
            }
            px = self.a[k].tr_mul(&px) - self.sx[k].tr_mul(&g);
            for j in 0..m {
                let next = if j + 1 < m {
                    self.ps[j + 1]
                } else {
                    SVector::zeros()
                };
                self.ps[j] = next - self.ss[k * m + j].tr_mul(&g);
            }
        }
        // Forward rollout from z_0 = 0; s_k is read back from the solved inputs.
        let mut x = SVector::<f64, NX>::zeros();
        for k in 0..nn {
            let mut v = self.sx[k] * x;
            for i in 0..NU {
                v[i] += b[NU * k + i];
            }
            for j in 0..m.min(k) {
                let at = NU * (k - 1 - j);
                let s = SVector::<f64, NU>::from_column_slice(&b[at..at + NU]);
                v += self.ss[k * m + j] * s;
            }
            lt_solve(&self.l[k], &mut v);
            let u = -v;
            b[NU * k..NU * k + NU].copy_from_slice(u.as_slice());
            if k + 1 < nn {
                x = self.a[k] * x + self.b[k] * u;
            }
        }
    }

    /// `out = P x` (n each) for the stages of the last [`RiccatiHessian::factor`] call, in
    /// `O(N)` (module doc).
    ///
    /// # Memory
    /// Allocates nothing (the states live in the workspace, hence `&mut self`).
    pub fn mul(&mut self, x: &[f64], out: &mut [f64]) {
        let nn = self.horizon;
        let m1 = self.order + 1;
        assert!(x.len() == self.n() && out.len() == self.n());
        let (x, xt) = x.split_at(NU * nn);
        let (out, ot) = out.split_at_mut(NU * nn);
        for (o, v) in ot.iter_mut().zip(xt) {
            *o = self.tail_diag * v;
        }
        let u = |k: usize| SVector::<f64, NU>::from_column_slice(&x[NU * k..NU * k + NU]);
        self.xs[0] = SVector::zeros();
        for k in 0..nn {
            self.xs[k + 1] = self.a[k] * self.xs[k] + self.b[k] * u(k);
        }
        let mut lambda = self.q.component_mul(&self.xs[nn]);
        for k in (0..nn).rev() {
            let g = self.b[k].tr_mul(&lambda) * 2.0;
            out[NU * k..NU * k + NU].copy_from_slice(g.as_slice());
            if k > 0 {
                lambda = self.q.component_mul(&self.xs[k]) + self.a[k].tr_mul(&lambda);
            }
        }
        // Input and difference costs: the stage cost at stage j couples u_{j-a}, u_{j-b}.
        for j in 0..nn {
            for la in 0..m1.min(j + 1) {
                let mut acc = SVector::<f64, NU>::zeros();
                for lb in 0..m1.min(j + 1) {
                    acc += self.w[la * m1 + lb].component_mul(&u(j - lb));
                }
                let at = NU * (j - la);
                for i in 0..NU {
                    out[at + i] += 2.0 * acc[i];
                }
            }
        }
    }
}

impl<const NX: usize, const NU: usize> super::hessian::HessianOperator for RiccatiHessian<NX, NU> {
    fn name(&self) -> &'static str {
        "riccati"
    }

    fn n(&self) -> usize {
        RiccatiHessian::n(self)
    }

    /// The factorisation is made before the solve ([`RiccatiHessian::factor`]); `qp.p` is
    /// not read.
    fn prepare(&mut self, qp: &super::DenseQp) -> Result<(), NotPositiveDefinite> {
        assert_eq!(qp.n(), RiccatiHessian::n(self), "dimensions of the QP");
        match self.failure {
            Some(e) => Err(e),
            None if self.factored => Ok(()),
            None => Err(NotPositiveDefinite {
                pivot: 0,
                value: f64::NAN,
            }),
        }
    }

    fn solve_in_place(&mut self, b: &mut [f64], _start: usize) {
        RiccatiHessian::solve_in_place(self, b)
    }

    fn mul(&mut self, _qp: &super::DenseQp, x: &[f64], out: &mut [f64]) {
        RiccatiHessian::mul(self, x, out)
    }

    fn max_diag(&mut self, _qp: &super::DenseQp) -> f64 {
        RiccatiHessian::max_diag(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::condense::Condenser;
    use crate::qp::hessian::cholesky_in_place;
    use nalgebra::{DMatrix, DVector};
    use proptest::prelude::*;

    const NX: usize = 6;
    const NU: usize = 2;

    /// Both sides of every comparison are sums of the same products in another order:
    /// with `gamma_n = n eps / (1 - n eps)` the classical bound on such a sum is
    /// `gamma_n |P| |x|`. The structured side also carries the states, so the constant is
    /// taken for the depth of the recursion chains (N stages of NX-term products), and
    /// `MUL_SAFETY` covers the two orders of summation together.
    const MUL_SAFETY: f64 = 16.0;
    /// Backward-stable solves (Cholesky and the Riccati recursion, which is a block
    /// Cholesky): residual `|P z - b| <= c n eps |P| |z|`; `SOLVE_SAFETY` is that `c` for
    /// both factorisations and the residual product together.
    const SOLVE_SAFETY: f64 = 64.0;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    fn spec(nn: usize, q: [f64; NX], r0: [f64; NU], r_diff: &[[f64; NU]]) -> CondenseSpec<NX, NU> {
        CondenseSpec {
            horizon: nn,
            q: SVector::from(q),
            r0: SVector::from(r0),
            r_diff: r_diff.iter().map(|r| SVector::from(*r)).collect(),
            u_min: SVector::from_element(-1.0),
            u_max: SVector::from_element(1.0),
            du: None,
            state_rows: Vec::new(),
            mixed_rows: Vec::new(),
        }
    }

    /// Random stages `A = rho I + spread R`, `B` random; `rho > 1` makes them unstable.
    #[allow(clippy::type_complexity)]
    fn random_stages(
        seed: &mut u64,
        nn: usize,
        rho: f64,
        spread: f64,
    ) -> (Vec<SMatrix<f64, NX, NX>>, Vec<SMatrix<f64, NX, NU>>) {
        let a = (0..nn)
            .map(|_| SMatrix::identity() * rho + SMatrix::from_fn(|_, _| spread * lcg(seed)))
            .collect();
        let b = (0..nn)
            .map(|_| SMatrix::from_fn(|_, _| lcg(seed)))
            .collect();
        (a, b)
    }

    /// The paper test's stages (eq. 3 in the world frame along its reference), first `nn`.
    #[allow(clippy::type_complexity)]
    fn paper_stages(nn: usize) -> (Vec<SMatrix<f64, NX, NX>>, Vec<SMatrix<f64, NX, NU>>) {
        use crate::linearize::Frame;
        use crate::model::KinematicParams;
        use crate::optimizer::{OptimizerSettings, TrajectoryOptimizer};
        use crate::reference::{PAPER_SEGMENTS, Reference};
        let p = KinematicParams::default();
        let segs = PAPER_SEGMENTS.to_vec();
        let settings = OptimizerSettings {
            frame: Frame::World,
            ..Default::default()
        };
        let r = Reference::from_segments([0.0; 3], &segs, settings.dt, p.wheelbase).unwrap();
        let mut opt = TrajectoryOptimizer::new(settings, p).unwrap();
        let x0 = SVector::from([0.0, 0.0, 0.0, 0.0, 20.0, 0.0]);
        opt.build(&r, 0.0, &x0, &[]).unwrap();
        let (a, b, _) = opt.stages();
        (a[..nn].to_vec(), b[..nn].to_vec())
    }

    fn paper_spec(nn: usize, order: usize) -> CondenseSpec<NX, NU> {
        let diffs = [[1.0, 1.0], [0.5, 2.0], [0.3, 0.7]];
        spec(
            nn,
            [10.0, 10.0, 10.0, 0.0, 10.0, 0.0],
            [0.1, 0.1],
            &diffs[..order],
        )
    }

    fn dense_p(
        sp: &CondenseSpec<NX, NU>,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
    ) -> DMatrix<f64> {
        let nn = sp.horizon;
        let mut cd = Condenser::new(sp.clone());
        let mut qp = cd.new_qp();
        let c = vec![SVector::zeros(); nn];
        let tau = vec![SVector::zeros(); nn + 1];
        cd.condense(a, b, &c, &SVector::zeros(), &tau, &[], &mut qp);
        qp.p
    }

    fn inf_norm(p: &DMatrix<f64>) -> f64 {
        p.row_iter()
            .map(|r| r.iter().map(|v| v.abs()).sum::<f64>())
            .fold(0.0, f64::max)
    }

    /// Checks `mul` against the dense `P x` and `solve_in_place` against the dense Cholesky
    /// solve, for a random `x` and a random `b` and for unit vectors.
    fn check_case(
        sp: &CondenseSpec<NX, NU>,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        seed: &mut u64,
        what: &str,
    ) {
        let n = sp.n();
        let p = dense_p(sp, a, b);
        let mut rh = RiccatiHessian::new(sp);
        rh.factor(a, b).unwrap_or_else(|e| panic!("{what}: {e:?}"));
        let pn = inf_norm(&p);
        let eps = f64::EPSILON;
        // Product.
        let x = DVector::from_fn(n, |_, _| lcg(seed));
        let want = &p * &x;
        let mut got = vec![0.0; n];
        rh.mul(x.as_slice(), &mut got);
        let err = (DVector::from_column_slice(&got) - &want).amax();
        let tol = MUL_SAFETY * (n + NX * sp.horizon) as f64 * eps * pn * x.amax();
        assert!(err <= tol, "{what}: mul error {err:e} > {tol:e}");
        // The diagonal scale and the dense form, to the same accuracy as the product.
        let pmax = (0..n).fold(0.0f64, |m, i| m.max(p[(i, i)].abs()));
        let derr = (rh.max_diag() - pmax).abs();
        assert!(
            derr <= tol / x.amax(),
            "{what}: max_diag {} vs {pmax}",
            rh.max_diag()
        );
        let mut formed = DMatrix::zeros(n, n);
        rh.dense_into(&mut formed);
        let ferr = (&formed - &p).amax();
        assert!(ferr <= tol / x.amax(), "{what}: dense_into error {ferr:e}");
        // Solve: residual and distance to the dense Cholesky solution.
        let mut l = p.clone();
        cholesky_in_place(&mut l, 1e-13).unwrap();
        let l = l.lower_triangle();
        let eig = p.clone().symmetric_eigen().eigenvalues;
        let cond = eig.max() / eig.min();
        let mut rhs: Vec<DVector<f64>> = vec![DVector::from_fn(n, |_, _| lcg(seed))];
        for i in [0, n / 2, n - 1] {
            let mut e = DVector::zeros(n);
            e[i] = 1.0;
            rhs.push(e);
        }
        for bv in rhs {
            let zd = l
                .solve_lower_triangular(&bv)
                .and_then(|y| l.transpose().solve_upper_triangular(&y))
                .expect("dense solve");
            let mut z = bv.as_slice().to_vec();
            rh.solve_in_place(&mut z);
            let z = DVector::from_vec(z);
            let res = (&p * &z - &bv).amax();
            let rtol = SOLVE_SAFETY * n as f64 * eps * pn * z.amax();
            assert!(res <= rtol, "{what}: residual {res:e} > {rtol:e}");
            let dist = (&z - &zd).amax() / zd.amax();
            let dtol = SOLVE_SAFETY * n as f64 * eps * cond;
            assert!(
                dist <= dtol,
                "{what}: distance {dist:e} > {dtol:e} (cond {cond:e})"
            );
        }
    }

    #[test]
    fn paper_stages_match_dense_hessian_for_orders_0_to_3() {
        let mut seed = 3;
        for order in 0..=3 {
            for nn in [1, 2, 7, 50] {
                let (a, b) = paper_stages(nn);
                let sp = paper_spec(nn, order);
                check_case(&sp, &a, &b, &mut seed, &format!("paper N={nn} M={order}"));
            }
        }
    }

    #[test]
    fn random_stable_and_unstable_stages_match_dense_hessian() {
        let mut seed = 19;
        for order in 0..=3 {
            for nn in [1, 2, 7, 50] {
                for (rho, spread, kind) in [(0.9, 0.05, "stable"), (1.02, 0.05, "unstable")] {
                    let (a, b) = random_stages(&mut seed, nn, rho, spread);
                    let q = [1.0, 0.5, 2.0, 0.0, 1.0, 0.3];
                    let diffs = [[1.0, 0.2], [0.4, 1.5], [0.1, 0.9]];
                    let sp = spec(nn, q, [0.05, 0.2], &diffs[..order]);
                    check_case(&sp, &a, &b, &mut seed, &format!("{kind} N={nn} M={order}"));
                }
            }
        }
    }

    #[test]
    fn singular_hessian_is_rejected_like_the_dense_cholesky() {
        // R0 = 0, M = 0 and B_3 = 0: u_3 enters no cost, so P has a zero row and column.
        let nn = 7;
        let mut seed = 5;
        let (a, mut b) = random_stages(&mut seed, nn, 0.9, 0.05);
        b[3] = SMatrix::zeros();
        let sp = spec(nn, [1.0; NX], [0.0; NU], &[]);
        let mut rh = RiccatiHessian::new(&sp);
        let err = rh.factor(&a, &b).unwrap_err();
        assert_eq!(err.pivot / NU, 3, "{err:?}");
        assert!(!rh.is_factored());
        let mut p = dense_p(&sp, &a, &b);
        assert!(cholesky_in_place(&mut p, 1e-13).is_err());
        // With R0 > 0 the same stages are fine.
        let sp = spec(nn, [1.0; NX], [0.1; NU], &[]);
        assert!(RiccatiHessian::new(&sp).factor(&a, &b).is_ok());
    }

    #[test]
    fn trailing_diagonal_block_is_appended() {
        let nn = 7;
        let (a, b) = paper_stages(nn);
        let sp = paper_spec(nn, 1);
        let (tail, d) = (3, 0.7);
        let mut plain = RiccatiHessian::new(&sp);
        let mut aug = RiccatiHessian::with_tail(&sp, tail, d);
        plain.factor(&a, &b).unwrap();
        aug.factor(&a, &b).unwrap();
        let n = sp.n();
        assert_eq!(aug.n(), n + tail);
        let mut seed = 9;
        let x: Vec<f64> = (0..n + tail).map(|_| lcg(&mut seed)).collect();
        let (mut o1, mut o2) = (vec![0.0; n], vec![0.0; n + tail]);
        plain.mul(&x[..n], &mut o1);
        aug.mul(&x, &mut o2);
        // The same operations on the U part; the tail is one product each.
        assert_eq!(&o2[..n], &o1[..]);
        for i in 0..tail {
            assert_eq!(o2[n + i], d * x[n + i]);
        }
        let mut z1 = x[..n].to_vec();
        let mut z2 = x.clone();
        plain.solve_in_place(&mut z1);
        aug.solve_in_place(&mut z2);
        assert_eq!(&z2[..n], &z1[..]);
        for i in 0..tail {
            assert_eq!(z2[n + i], x[n + i] / d);
        }
        assert!(aug.max_diag() >= d && aug.max_diag() == plain.max_diag().max(d));
    }

    /// The active-set method on the structured operator equals it on the dense Cholesky
    /// factor (same iterations on the same QP; the two factorisations round differently,
    /// so the solutions agree to `cond(P) n eps`, not bitwise), and a failed factorisation
    /// is a `NumericalError` status like a failed dense Cholesky.
    #[test]
    fn goldfarb_idnani_on_the_operator_equals_the_dense_solver() {
        use crate::qp::gi::{GiSettings, GoldfarbIdnani};
        use crate::qp::{QpSolver, SolveStatus};
        let nn = 50;
        let (a, b) = paper_stages(nn);
        for order in 0..=3 {
            let sp = paper_spec(nn, order);
            let mut cd = Condenser::new(sp.clone());
            let mut qp = cd.new_qp();
            let c = vec![SVector::zeros(); nn];
            let mut seed = 31;
            let tau: Vec<SVector<f64, NX>> = (0..=nn)
                .map(|k| SVector::from_fn(|i, _| (k as f64) * 0.3 * (i as f64) + lcg(&mut seed)))
                .collect();
            cd.condense(&a, &b, &c, &SVector::zeros(), &tau, &[], &mut qp);
            let mut dense = GoldfarbIdnani::new(qp.n(), qp.m());
            let id = dense.solve(&qp, None);
            let mut rh = RiccatiHessian::new(&sp);
            rh.factor(&a, &b).unwrap();
            let mut ric = GoldfarbIdnani::with_hessian(rh, qp.m(), GiSettings::default());
            let ir = ric.solve(&qp, None);
            assert_eq!(ir.status, SolveStatus::Solved, "M = {order}");
            assert_eq!(id.status, SolveStatus::Solved, "M = {order}");
            assert_eq!(ir.iterations, id.iterations, "M = {order}");
            assert!(
                ric.n_active() > 0,
                "M = {order}: some bounds must be active"
            );
            let eig = qp.p.clone().symmetric_eigen().eigenvalues;
            let tol = SOLVE_SAFETY * qp.n() as f64 * f64::EPSILON * eig.max() / eig.min();
            let scale = 1.0 + dense.x().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let d = ric
                .x()
                .iter()
                .zip(dense.x())
                .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
            assert!(d / scale <= tol, "M = {order}: {d:e} > {tol:e}");
            assert_eq!(ric.name(), "riccati");
        }
        // R0 = 0, M = 0, B_3 = 0: the factorisation fails; the solve reports it.
        let mut b0 = b.clone();
        b0[3] = SMatrix::zeros();
        let sp = spec(nn, [1.0; NX], [0.0; NU], &[]);
        let mut rh = RiccatiHessian::new(&sp);
        assert!(rh.factor(&a, &b0).is_err());
        let qp = Condenser::new(sp).new_qp();
        let mut ric = GoldfarbIdnani::with_hessian(rh, qp.m(), GiSettings::default());
        assert_eq!(ric.solve(&qp, None).status, SolveStatus::NumericalError);
    }

    #[test]
    fn zero_right_hand_side_gives_zero() {
        let (a, b) = paper_stages(10);
        let mut rh = RiccatiHessian::new(&paper_spec(10, 2));
        rh.factor(&a, &b).unwrap();
        let mut z = vec![0.0; 20];
        rh.solve_in_place(&mut z);
        assert!(z.iter().all(|v| *v == 0.0));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(24))]

        #[test]
        fn structured_operator_equals_dense_on_random_problems(
            seed0 in any::<u64>(),
            nn in 1usize..20,
            order in 0usize..=3,
            rho in 0.8f64..1.05,
        ) {
            let mut seed = seed0;
            let (a, b) = random_stages(&mut seed, nn, rho, 0.1);
            let q: [f64; NX] = std::array::from_fn(|_| lcg(&mut seed).abs());
            let r0: [f64; NU] = std::array::from_fn(|_| 0.01 + lcg(&mut seed).abs());
            let diffs: Vec<[f64; NU]> = (0..order)
                .map(|_| std::array::from_fn(|_| lcg(&mut seed).abs()))
                .collect();
            let sp = spec(nn, q, r0, &diffs);
            check_case(&sp, &a, &b, &mut seed, "proptest");
        }
    }
}
