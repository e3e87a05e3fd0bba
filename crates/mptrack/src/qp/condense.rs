//! Condensing of the LTV trajectory optimization into a dense QP (eqs. 5-8, Proposition 1).
//!
//! Prediction over `N` stages of `x(k+1) = A_k x(k) + B_k u(k) + c_k` (eq. 3 has `c_k = 0`):
//!
//! ```text
//! tau = A_bar x(t) + B_bar U + c_bar,    U = [u(t)', ..., u(t+N-1)']'            (eq. 5)
//! J   = ||tau - tau_hat||^2_Q + ||U||^2_R0 + sum_{i=1..M} ||Delta^i U||^2_Ri      (eq. 8)
//!     = U' H U + 2 F' U + Y
//! H   = R0 + sum_i E^i' R_i E^i + B_bar' Q B_bar
//! F'  = sum_i (sum_{j<i} E^j V_{i-j-1})' R_i E^i + (A_bar x(t) + c_bar - tau_hat)' Q B_bar
//! ```
//!
//! `Delta^{i+1} U = E Delta^i U + V_i` with `V_i = [-Delta^i u(t-1)', 0, ..., 0]'` (eq. 6) is
//! the i-th backward difference of the extended sequence `u(t-M), ..., u(t-1), U`:
//! `Delta^i u(t+k) = sum_{l=0..i} (-1)^l C(i, l) u(t+k-l)`. We assemble `E^i' R_i E^i` and the
//! carry-over terms from that binomial form, which equals eq. 7 term by term (a test builds
//! `E` and `V_i` literally and compares).
//!
//! `B_bar' Q B_bar` is never formed from the stacked matrices. With the cost-to-go
//! `P_N = Q`, `P_k = Q + A_k' P_{k+1} A_k` (so `P_k = sum_{l>=k} Phi(l,k)' Q Phi(l,k)`,
//! `Phi(l,k) = A_{l-1} ... A_k`) the blocks are
//!
//! ```text
//! H_ij = B_i' P_{i+1} Phi(i+1, j+1) B_j        (i >= j)
//! ```
//!
//! computed row by row with `T = B_i' P_{i+1}`, `T <- T A_{j+1}`: `O(N^2 nx^2 nu)` flops
//! (fewer: the products run over the nonzeros of `A_k`, `B_k`, found once per call)
//! and `O(N nx^2)` memory instead of the `O(N^3 nx nu^2)` of the stacked product. The
//! gradient uses the backward recursion `g_N = Q e_N`, `g_k = Q e_k + A_k' g_{k+1}`,
//! `F_j = B_j' g_{j+1}` with the free response error `e_k = x_free(k) - tau_hat(k)`.
//! State rows `g' x(k) <= h` use the same row recursion.
//!
//! The QP handed to a solver is `min 1/2 U' P U + q' U` with `P = 2H`, `q = 2F`.
//!
//! With `Condenser::set_form_hessian(false)` the Hessian is left to a structured
//! factorisation of the stages (`super::riccati`) and formed only on demand
//! (`Condenser::hessian_into`).
//!
//! # Memory
//! [`Condenser::new`] allocates everything; [`Condenser::condense`] allocates nothing.

use nalgebra::{DMatrix, SMatrix, SVector};

use super::DenseQp;

/// A polyhedral state constraint `g' x(t+k) <= h`, imposed for `k = 1..N`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateRow<const NX: usize> {
    /// `g`, the row.
    pub g: SVector<f64, NX>,
    /// `h`, the right-hand side.
    pub h: f64,
}

/// A two-sided mixed state-input row `lo <= g' x(t+k) + e' u(t+k) <= hi`, imposed for
/// `k = 0..N-1` (at `k = 0`, `x(t)` is given and the row bounds `u(t)` alone). With
/// `g = -lambda e_delta`, `e = lambda e_delta_in` it bounds the rate of a first-order lag,
/// `lambda (delta_in - delta)`, over each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MixedRow<const NX: usize, const NU: usize> {
    /// `g`, the state part.
    pub g: SVector<f64, NX>,
    /// `e`, the input part.
    pub e: SVector<f64, NU>,
    /// Lower bound (may be `-inf`).
    pub lo: f64,
    /// Upper bound (may be `+inf`).
    pub hi: f64,
}

/// Cost and constraint data that stay fixed between solves.
#[derive(Debug, Clone, PartialEq)]
pub struct CondenseSpec<const NX: usize, const NU: usize> {
    /// Number of stages `N`.
    pub horizon: usize,
    /// `diag Q`, applied to every stage `k = 0..N` of `tau - tau_hat`.
    pub q: SVector<f64, NX>,
    /// `diag R0`, per stage.
    pub r0: SVector<f64, NU>,
    /// `diag R_i`, `i = 1..M`, per stage; `M = r_diff.len()`.
    pub r_diff: Vec<SVector<f64, NU>>,
    /// Lower input bounds, per stage.
    pub u_min: SVector<f64, NU>,
    /// Upper input bounds, per stage.
    pub u_max: SVector<f64, NU>,
    /// Optional bounds on `u(t+k) - u(t+k-1)` (per step, not per second), `k = 0..N-1`,
    /// with `u(t-1)` the previous input.
    pub du: Option<(SVector<f64, NU>, SVector<f64, NU>)>,
    /// State rows `g' x(t+k) <= h`, `k = 1..N`.
    pub state_rows: Vec<StateRow<NX>>,
    /// Mixed rows `lo <= g' x(t+k) + e' u(t+k) <= hi`, `k = 0..N-1`, after the state rows.
    pub mixed_rows: Vec<MixedRow<NX, NU>>,
}

impl<const NX: usize, const NU: usize> CondenseSpec<NX, NU> {
    /// Number of decision variables `n = NU N`.
    pub fn n(&self) -> usize {
        NU * self.horizon
    }

    /// Number of general rows: rate rows (`NU N` if enabled), then state rows (`N` per
    /// row), then mixed rows (`N` per row).
    pub fn m(&self) -> usize {
        let rate = if self.du.is_some() {
            NU * self.horizon
        } else {
            0
        };
        rate + (self.state_rows.len() + self.mixed_rows.len()) * self.horizon
    }

    /// Difference order `M`.
    pub fn order(&self) -> usize {
        self.r_diff.len()
    }
}

/// The input coefficients of `g' x(k)` into row `row` of `m`: `g' Phi(k, j+1) B_j` at the
/// columns of `u_j`, `j < k` (the row recursion `T = g'`, `T <- T A_j`). Allocates nothing.
fn state_row_into<const NX: usize, const NU: usize>(
    g: &SVector<f64, NX>,
    k: usize,
    a: &[SMatrix<f64, NX, NX>],
    b: &[SMatrix<f64, NX, NU>],
    m: &mut DMatrix<f64>,
    row: usize,
) {
    let mut t = g.transpose();
    for j in (0..k).rev() {
        let coef = t * b[j];
        for cc in 0..NU {
            m[(row, NU * j + cc)] = coef[cc];
        }
        if j > 0 {
            t *= a[j];
        }
    }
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

/// The condensing workspace.
#[derive(Debug, Clone)]
pub struct Condenser<const NX: usize, const NU: usize> {
    spec: CondenseSpec<NX, NU>,
    /// The nonzeros (a band) of `2 (R0 + sum_i E^i' R_i E^i)`, n×n, the
    /// reference-independent part of `P = 2H`: column-major index and value.
    h_const_nz: Vec<(usize, f64)>,
    /// Coefficients `(-1)^l C(i, l)` per order `i = 1..M`.
    coefs: Vec<Vec<f64>>,
    /// `P_k`, cost-to-go Hessians, NX×NX, `k = 0..N`.
    p: Vec<SMatrix<f64, NX, NX>>,
    /// Free response `x_free(k) = Phi(k,0) x(t) + sum_j Phi(k,j+1) c_j`, `k = 0..N`.
    x_free: Vec<SVector<f64, NX>>,
    /// Constant `Y` of the last condensed cost.
    constant: f64,
    /// Nonzeros `(row, col, value)` of `A_k` and `B_k`, capacity NX² and NX NU per stage.
    a_nz: Vec<Vec<(usize, usize, f64)>>,
    b_nz: Vec<Vec<(usize, usize, f64)>>,
    /// `T_i`, `i = 0..N-1`, stacked by columns: NX columns of length `n = NU N`
    /// (`t_cols[r n + NU i + u] = T_i[u, r]`), and the next `T A`, same shape.
    t_cols: Vec<f64>,
    t_next: Vec<f64>,
    /// One column of `H_ij` over all `i`, n.
    h_col: Vec<f64>,
    /// Whether [`Condenser::condense`] writes `P` (default); off when a structured
    /// factorisation of the stages replaces it (`qp::riccati`).
    form_hessian: bool,
}

impl<const NX: usize, const NU: usize> Condenser<NX, NU> {
    /// Allocates the workspace for `spec` and precomputes the reference-independent Hessian.
    pub fn new(spec: CondenseSpec<NX, NU>) -> Self {
        let n = spec.n();
        let nn = spec.horizon;
        let mut h_const = DMatrix::zeros(n, n);
        for k in 0..nn {
            for c in 0..NU {
                h_const[(NU * k + c, NU * k + c)] += spec.r0[c];
            }
        }
        let coefs: Vec<Vec<f64>> = (1..=spec.order()).map(diff_coefs).collect();
        for (oi, r) in spec.r_diff.iter().enumerate() {
            let cf = &coefs[oi];
            for k in 0..nn {
                for (l, cl) in cf.iter().enumerate() {
                    if l > k {
                        continue;
                    }
                    for (l2, cl2) in cf.iter().enumerate() {
                        if l2 > k {
                            continue;
                        }
                        for c in 0..NU {
                            h_const[(NU * (k - l) + c, NU * (k - l2) + c)] += r[c] * cl * cl2;
                        }
                    }
                }
            }
        }
        h_const.scale_mut(2.0);
        let h_const_nz = (0..n * n)
            .filter(|&at| h_const.as_slice()[at] != 0.0)
            .map(|at| (at, h_const.as_slice()[at]))
            .collect();
        Self {
            h_const_nz,
            p: vec![SMatrix::zeros(); nn + 1],
            x_free: vec![SVector::zeros(); nn + 1],
            coefs,
            a_nz: (0..nn).map(|_| Vec::with_capacity(NX * NX)).collect(),
            b_nz: (0..nn).map(|_| Vec::with_capacity(NX * NU)).collect(),
            t_cols: vec![0.0; NX * n],
            t_next: vec![0.0; NX * n],
            h_col: vec![0.0; n],
            form_hessian: true,
            constant: 0.0,
            spec,
        }
    }

    /// Whether [`Condenser::condense`] forms `P` (`true`, the default) or leaves `qp.p`
    /// untouched (`false`: then [`Condenser::hessian_into`] forms it on demand).
    pub(crate) fn set_form_hessian(&mut self, on: bool) {
        self.form_hessian = on;
    }

    /// See [`Condenser::set_form_hessian`].
    pub(crate) fn forms_hessian(&self) -> bool {
        self.form_hessian
    }

    /// The fixed data.
    pub fn spec(&self) -> &CondenseSpec<NX, NU> {
        &self.spec
    }

    /// A QP of the right dimensions with the fixed parts filled in (bounds, rate rows).
    pub fn new_qp(&self) -> DenseQp {
        let (n, m) = (self.spec.n(), self.spec.m());
        let mut qp = DenseQp::zeros(n, m);
        for k in 0..self.spec.horizon {
            for c in 0..NU {
                qp.lb[NU * k + c] = self.spec.u_min[c];
                qp.ub[NU * k + c] = self.spec.u_max[c];
            }
        }
        if self.spec.du.is_some() {
            for k in 0..self.spec.horizon {
                for c in 0..NU {
                    let row = NU * k + c;
                    qp.a[(row, NU * k + c)] = 1.0;
                    if k > 0 {
                        qp.a[(row, NU * (k - 1) + c)] = -1.0;
                    }
                }
            }
        }
        qp
    }

    /// The constant `Y` of the last condensed cost (`J = U'HU + 2F'U + Y`).
    pub fn constant(&self) -> f64 {
        self.constant
    }

    /// Free response of the last call, `k = 0..N`.
    pub fn free_response(&self) -> &[SVector<f64, NX>] {
        &self.x_free
    }

    /// Fills `qp` (created by [`Condenser::new_qp`]) for the stages `(a, b, c)` (N each), the
    /// initial state `x0`, the reference `tau_hat` (N+1) and the previous inputs
    /// `u_prev = [u(t-1), u(t-2), ...]` (at least M entries; missing ones are zero).
    ///
    /// # Memory
    /// Allocates nothing.
    #[allow(clippy::too_many_arguments)]
    pub fn condense(
        &mut self,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        c: &[SVector<f64, NX>],
        x0: &SVector<f64, NX>,
        tau_hat: &[SVector<f64, NX>],
        u_prev: &[SVector<f64, NU>],
        qp: &mut DenseQp,
    ) {
        let nn = self.spec.horizon;
        assert!(a.len() >= nn && b.len() >= nn && c.len() >= nn && tau_hat.len() > nn);
        // Free response and the constant part of the tracking cost.
        self.x_free[0] = *x0;
        for k in 0..nn {
            self.x_free[k + 1] = a[k] * self.x_free[k] + c[k];
        }
        let mut y = 0.0;
        for k in 0..=nn {
            let e = self.x_free[k] - tau_hat[k];
            y += e.dot(&self.spec.q.component_mul(&e));
        }
        if self.form_hessian {
            self.hessian_into(a, b, &mut qp.p);
        }
        // Gradient of the tracking part: g_k = Q e_k + A_k' g_{k+1}, F_j = B_j' g_{j+1}.
        let mut g = self.spec.q.component_mul(&(self.x_free[nn] - tau_hat[nn]));
        for j in (0..nn).rev() {
            let fj = b[j].transpose() * g;
            for cc in 0..NU {
                qp.q[NU * j + cc] = 2.0 * fj[cc];
            }
            let e = self.x_free[j] - tau_hat[j];
            g = self.spec.q.component_mul(&e) + a[j].transpose() * g;
        }
        // Carry-over terms of the difference costs: the past part d of each difference.
        let past = |idx: usize| -> SVector<f64, NU> {
            u_prev.get(idx).copied().unwrap_or_else(SVector::zeros)
        };
        for (oi, r) in self.spec.r_diff.iter().enumerate() {
            let cf = &self.coefs[oi];
            let order = cf.len() - 1;
            for k in 0..order.min(nn) {
                // d = sum over l > k of coef_l u(t+k-l) = coef_l u_prev[l-k-1].
                let mut d = SVector::<f64, NU>::zeros();
                for (l, cl) in cf.iter().enumerate().skip(k + 1) {
                    d += past(l - k - 1) * *cl;
                }
                for (l, cl) in cf.iter().enumerate().take(k + 1) {
                    for cc in 0..NU {
                        qp.q[NU * (k - l) + cc] += 2.0 * r[cc] * d[cc] * cl;
                    }
                }
                y += d.dot(&r.component_mul(&d));
            }
        }
        self.constant = y;
        // General rows: rate rows first (only their sides move), then state rows.
        let mut row = 0;
        if let Some((lo, hi)) = self.spec.du {
            let u1 = past(0);
            for k in 0..nn {
                for cc in 0..NU {
                    let shift = if k == 0 { u1[cc] } else { 0.0 };
                    qp.l[row] = lo[cc] + shift;
                    qp.u[row] = hi[cc] + shift;
                    row += 1;
                }
            }
        }
        for sr in &self.spec.state_rows {
            for k in 1..=nn {
                // g' x(k) = g' x_free(k) + sum_{j<k} g' Phi(k, j+1) B_j u_j.
                state_row_into(&sr.g, k, a, b, &mut qp.a, row);
                for j in k..nn {
                    for cc in 0..NU {
                        qp.a[(row, NU * j + cc)] = 0.0;
                    }
                }
                qp.l[row] = f64::NEG_INFINITY;
                qp.u[row] = sr.h - sr.g.dot(&self.x_free[k]);
                row += 1;
            }
        }
        for mr in &self.spec.mixed_rows {
            for k in 0..nn {
                // g' x(k) + e' u(k) = g' x_free(k) + sum_{j<k} g' Phi(k, j+1) B_j u_j + e' u_k.
                state_row_into(&mr.g, k, a, b, &mut qp.a, row);
                for cc in 0..NU {
                    qp.a[(row, NU * k + cc)] = mr.e[cc];
                }
                for j in k + 1..nn {
                    for cc in 0..NU {
                        qp.a[(row, NU * j + cc)] = 0.0;
                    }
                }
                let shift = mr.g.dot(&self.x_free[k]);
                qp.l[row] = mr.lo - shift;
                qp.u[row] = mr.hi - shift;
                row += 1;
            }
        }
    }

    /// Writes `P = 2H` of the stages `(a, b)` (N each) into `p` (n×n): what
    /// [`Condenser::condense`] does when it forms the Hessian.
    ///
    /// # Memory
    /// Allocates nothing.
    pub(crate) fn hessian_into(
        &mut self,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        p: &mut DMatrix<f64>,
    ) {
        let nn = self.spec.horizon;
        assert!(a.len() >= nn && b.len() >= nn);
        assert!(p.nrows() == self.spec.n() && p.ncols() == self.spec.n());
        let q = SMatrix::<f64, NX, NX>::from_diagonal(&self.spec.q);
        // Cost-to-go P_k.
        self.p[nn] = q;
        for k in (0..nn).rev() {
            let pa = self.p[k + 1] * a[k];
            self.p[k] = q + a[k].transpose() * pa;
        }
        // Sparsity patterns of the stages: vehicle models give A_k, B_k with few nonzeros
        // (eq. 3: 13 of 36 and 2 of 12), and the row recursion below is the hot loop.
        for k in 0..nn {
            self.a_nz[k].clear();
            self.b_nz[k].clear();
            for cc in 0..NX {
                for r in 0..NX {
                    let v = a[k][(r, cc)];
                    if v != 0.0 {
                        self.a_nz[k].push((r, cc, v));
                    }
                }
                for r in 0..NU {
                    let v = b[k][(cc, r)];
                    if v != 0.0 {
                        self.b_nz[k].push((cc, r, v));
                    }
                }
            }
        }
        // Hessian P = 2H = 2 B_bar' Q B_bar + 2 h_const (h_const is stored doubled): the
        // tracking part is written into every entry, then the band of h_const is added
        // (`x + h = h + x` in floating point, so this equals `h_const + tracking`).
        self.hessian_tracking_part(b, p.as_mut_slice());
        let pd = p.as_mut_slice();
        for &(at, v) in &self.h_const_nz {
            pd[at] += v;
        }
    }

    /// Writes `2 B_bar' Q B_bar` into every entry of the column-major n×n `pd`, block
    /// column by block column
    /// (module doc): the rows `T_i = 2 B_i' P_{i+1} Phi(i+1, j+1)`, `i > j`, are stacked by
    /// columns (`t_cols`, NX columns of length n), so that `T <- T A_{j+1}` and
    /// `H_ij = T_i B_j` are axpys over all `i > j` at once. Every entry gets the same
    /// operations in the same order as the row-by-row form (a test compares bitwise).
    fn hessian_tracking_part(&mut self, b: &[SMatrix<f64, NX, NU>], pd: &mut [f64]) {
        let nn = self.spec.horizon;
        let n = NU * nn;
        assert!(pd.len() == n * n && self.t_cols.len() == NX * n);
        let tc = &mut self.t_cols;
        // The block diagonal H_ii = T_i B_i, and the rows T_i stacked by columns.
        for i in 0..nn {
            let t: SMatrix<f64, NU, NX> = (b[i].transpose() * self.p[i + 1]) * 2.0;
            let hii = t * b[i];
            set_block(pd, n, i, i, &hii);
            for r in 0..NX {
                for u in 0..NU {
                    tc[r * n + NU * i + u] = t[(u, r)];
                }
            }
        }
        // The block columns below the diagonal (`crate::kernels`; bitwise the same at
        // every level).
        crate::kernels::tracking_columns::<NX, NU>(
            crate::kernels::level(),
            nn,
            tc,
            pd,
            &self.a_nz,
            &self.b_nz,
            &mut self.t_next,
            &mut self.h_col,
        );
    }

    /// Step-by-step simulation of the LTV model under `u` (stage-major, `NU N`) into
    /// `out` (N+1 states): the nominal trajectory `tau`.
    pub fn simulate(
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        c: &[SVector<f64, NX>],
        x0: &SVector<f64, NX>,
        u: &[f64],
        out: &mut [SVector<f64, NX>],
    ) {
        out[0] = *x0;
        for k in 0..out.len() - 1 {
            let uk = SVector::<f64, NU>::from_fn(|i, _| u[NU * k + i]);
            out[k + 1] = a[k] * out[k] + b[k] * uk + c[k];
        }
    }
}

/// Writes the R×C block `blk` at block position `(bi, bj)` of the column-major n×n `m`.
fn set_block<const R: usize, const C: usize>(
    m: &mut [f64],
    n: usize,
    bi: usize,
    bj: usize,
    blk: &SMatrix<f64, R, C>,
) {
    for jj in 0..C {
        let col = &mut m[(C * bj + jj) * n + R * bi..(C * bj + jj) * n + R * bi + R];
        for (ii, v) in col.iter_mut().enumerate() {
            *v = blk[(ii, jj)];
        }
    }
}

/// Adds the R×C block `blk` at block position `(bi, bj)` of the column-major n×n `m`.
#[cfg(test)]
fn add_block<const R: usize, const C: usize>(
    m: &mut [f64],
    n: usize,
    bi: usize,
    bj: usize,
    blk: &SMatrix<f64, R, C>,
) {
    for jj in 0..C {
        let col = &mut m[(C * bj + jj) * n + R * bi..(C * bj + jj) * n + R * bi + R];
        for (ii, v) in col.iter_mut().enumerate() {
            *v += blk[(ii, jj)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DVector;

    const NX: usize = 3;
    const NU: usize = 2;

    /// The recursion and the stacked products sum the same terms in another order:
    /// relative agreement to ~1e3 ulps at these sizes.
    const REL_TOL: f64 = 1e-11;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Builds J = ||tau - tau_hat||_Q^2 + ||U||_R0^2 + sum ||Delta^i U||_Ri^2 literally with
    /// the stacked A_bar, B_bar, E and V_i of the paper, independently of the recursion.
    #[allow(clippy::type_complexity)]
    fn stacked_reference(
        spec: &CondenseSpec<NX, NU>,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
        c: &[SVector<f64, NX>],
        x0: &SVector<f64, NX>,
        tau_hat: &[SVector<f64, NX>],
        u_prev: &[SVector<f64, NU>],
    ) -> (DMatrix<f64>, DVector<f64>, f64) {
        let nn = spec.horizon;
        let n = NU * nn;
        let nt = NX * (nn + 1);
        let mut bbar = DMatrix::zeros(nt, n);
        let mut free = DVector::zeros(nt);
        let mut x = *x0;
        free.rows_mut(0, NX).copy_from(&x);
        for k in 0..nn {
            x = a[k] * x + c[k];
            free.rows_mut(NX * (k + 1), NX).copy_from(&x);
        }
        for j in 0..nn {
            let mut w = b[j];
            for k in (j + 1)..=nn {
                bbar.view_mut((NX * k, NU * j), (NX, NU)).copy_from(&w);
                if k < nn {
                    w = a[k] * w;
                }
            }
        }
        let mut qbig = DMatrix::zeros(nt, nt);
        for k in 0..=nn {
            for i in 0..NX {
                qbig[(NX * k + i, NX * k + i)] = spec.q[i];
            }
        }
        let mut that = DVector::zeros(nt);
        for k in 0..=nn {
            that.rows_mut(NX * k, NX).copy_from(&tau_hat[k]);
        }
        let e0 = &free - &that;
        let mut h = bbar.transpose() * &qbig * &bbar;
        let mut f = bbar.transpose() * &qbig * &e0;
        let mut y = (e0.transpose() * &qbig * &e0)[0];
        for k in 0..nn {
            for cc in 0..NU {
                h[(NU * k + cc, NU * k + cc)] += spec.r0[cc];
            }
        }
        // E and V_i of eq. 6: Delta^{i+1} U = E Delta^i U + V_i, V_i = [-Delta^i u(t-1); 0].
        let mut e = DMatrix::<f64>::identity(n, n);
        for k in 1..nn {
            for cc in 0..NU {
                e[(NU * k + cc, NU * (k - 1) + cc)] = -1.0;
            }
        }
        // Differences of the past: hist[i] = Delta^i u(t-1) needs u(t-1..t-1-i).
        let m = spec.order();
        let past = |l: usize| u_prev.get(l).copied().unwrap_or_else(SVector::zeros);
        let delta_past = |i: usize| -> SVector<f64, NU> {
            // Delta^i u(t-1) = sum_l (-1)^l C(i,l) u(t-1-l)
            let cf = diff_coefs(i);
            cf.iter().enumerate().map(|(l, cl)| past(l) * *cl).sum()
        };
        for i in 1..=m {
            let ri = spec.r_diff[i - 1];
            let mut rbig = DMatrix::zeros(n, n);
            for k in 0..nn {
                for cc in 0..NU {
                    rbig[(NU * k + cc, NU * k + cc)] = ri[cc];
                }
            }
            let mut ei = DMatrix::<f64>::identity(n, n);
            for _ in 0..i {
                ei = &e * ei;
            }
            // sum_{j=0}^{i-1} E^j V_{i-j-1}
            let mut s = DVector::zeros(n);
            for j in 0..i {
                let mut v = DVector::zeros(n);
                let dp = delta_past(i - j - 1);
                for cc in 0..NU {
                    v[cc] = -dp[cc];
                }
                let mut ej = DMatrix::<f64>::identity(n, n);
                for _ in 0..j {
                    ej = &e * ej;
                }
                s += ej * v;
            }
            h += ei.transpose() * &rbig * &ei;
            f += ei.transpose() * &rbig * &s;
            y += (s.transpose() * &rbig * &s)[0];
        }
        (h, f, y)
    }

    /// A random test case: spec, A_k, B_k, c_k, x0, tau_hat, u_prev.
    type Case = (
        CondenseSpec<NX, NU>,
        Vec<SMatrix<f64, NX, NX>>,
        Vec<SMatrix<f64, NX, NU>>,
        Vec<SVector<f64, NX>>,
        SVector<f64, NX>,
        Vec<SVector<f64, NX>>,
        Vec<SVector<f64, NU>>,
    );

    fn random_case(seed: &mut u64, nn: usize, order: usize) -> Case {
        let spec = CondenseSpec {
            horizon: nn,
            q: SVector::from_fn(|_, _| lcg(seed).abs()),
            r0: SVector::from_fn(|_, _| 0.1 + lcg(seed).abs()),
            r_diff: (0..order)
                .map(|_| SVector::from_fn(|_, _| lcg(seed).abs()))
                .collect(),
            u_min: SVector::from_element(-1.0),
            u_max: SVector::from_element(1.0),
            du: None,
            state_rows: vec![StateRow {
                g: SVector::from_fn(|_, _| lcg(seed)),
                h: 0.7,
            }],
            mixed_rows: vec![MixedRow {
                g: SVector::from_fn(|_, _| lcg(seed)),
                e: SVector::from_fn(|_, _| lcg(seed)),
                lo: -0.3,
                hi: 0.4,
            }],
        };
        let a = (0..nn)
            .map(|_| SMatrix::identity() + SMatrix::from_fn(|_, _| 0.3 * lcg(seed)))
            .collect();
        let b = (0..nn)
            .map(|_| SMatrix::from_fn(|_, _| lcg(seed)))
            .collect();
        let c = (0..nn)
            .map(|_| SVector::from_fn(|_, _| 0.1 * lcg(seed)))
            .collect();
        let x0 = SVector::from_fn(|_, _| lcg(seed));
        let tau = (0..=nn)
            .map(|_| SVector::from_fn(|_, _| lcg(seed)))
            .collect();
        let up = (0..order)
            .map(|_| SVector::from_fn(|_, _| lcg(seed)))
            .collect();
        (spec, a, b, c, x0, tau, up)
    }

    fn rel_diff(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
        (a - b).amax() / (1.0 + b.amax())
    }

    #[test]
    fn recursion_equals_stacked_products_for_orders_0_to_3() {
        let mut seed = 7;
        for order in 0..=3 {
            let (spec, a, b, c, x0, tau, up) = random_case(&mut seed, 9, order);
            let (h, f, y) = stacked_reference(&spec, &a, &b, &c, &x0, &tau, &up);
            let mut cd = Condenser::new(spec);
            let mut qp = cd.new_qp();
            cd.condense(&a, &b, &c, &x0, &tau, &up, &mut qp);
            assert!(rel_diff(&(&qp.p * 0.5), &h) < REL_TOL, "H order {order}");
            let fq = &qp.q * 0.5;
            assert!(
                (&fq - &f).amax() / (1.0 + f.amax()) < REL_TOL,
                "F order {order}"
            );
            assert!(
                (cd.constant() - y).abs() / (1.0 + y.abs()) < REL_TOL,
                "Y order {order}"
            );
        }
    }

    /// The Hessian of the earlier row-by-row loop (`t <- t A_{j+1}`, `H_ij = t B_j` for one
    /// `i` at a time), from the condenser's `P_k` and `h_const`.
    fn rowwise_hessian(
        cd: &Condenser<NX, NU>,
        a: &[SMatrix<f64, NX, NX>],
        b: &[SMatrix<f64, NX, NU>],
    ) -> DMatrix<f64> {
        let nn = cd.spec.horizon;
        let n = NU * nn;
        let mut p = DMatrix::zeros(n, n);
        for &(at, v) in &cd.h_const_nz {
            p.as_mut_slice()[at] = v;
        }
        let pd = p.as_mut_slice();
        for i in 0..nn {
            let mut t: SMatrix<f64, NU, NX> = (b[i].transpose() * cd.p[i + 1]) * 2.0;
            add_block(pd, n, i, i, &(t * b[i]));
            for j in (0..i).rev() {
                let mut tn = SMatrix::<f64, NU, NX>::zeros();
                for cc in 0..NX {
                    for r in 0..NX {
                        let v = a[j + 1][(r, cc)];
                        if v != 0.0 {
                            for u in 0..NU {
                                tn[(u, cc)] += t[(u, r)] * v;
                            }
                        }
                    }
                }
                t = tn;
                let mut hij = SMatrix::<f64, NU, NU>::zeros();
                for r in 0..NX {
                    for cc in 0..NU {
                        let v = b[j][(r, cc)];
                        if v != 0.0 {
                            for u in 0..NU {
                                hij[(u, cc)] += t[(u, r)] * v;
                            }
                        }
                    }
                }
                add_block(pd, n, i, j, &hij);
                add_block(pd, n, j, i, &hij.transpose());
            }
        }
        p
    }

    #[test]
    fn column_blocked_hessian_is_bitwise_the_rowwise_hessian() {
        let mut seed = 17;
        for (nn, order) in [(1, 0), (2, 1), (9, 2), (30, 3)] {
            let (spec, mut a, b, c, x0, tau, up) = random_case(&mut seed, nn, order);
            // Exact zeros as in the vehicle models, so that the nonzero lists matter.
            for ak in a.iter_mut() {
                ak[(1, 0)] = 0.0;
                ak[(2, 1)] = 0.0;
            }
            let mut cd = Condenser::new(spec);
            let mut qp = cd.new_qp();
            cd.condense(&a, &b, &c, &x0, &tau, &up, &mut qp);
            let reference = rowwise_hessian(&cd, &a, &b);
            let same =
                qp.p.iter()
                    .zip(reference.iter())
                    .all(|(x, y)| x.to_bits() == y.to_bits());
            assert!(same, "N = {nn}");
        }
    }

    #[test]
    fn hessian_on_demand_equals_the_condensed_one() {
        let mut seed = 23;
        let (spec, a, b, c, x0, tau, up) = random_case(&mut seed, 9, 2);
        let mut cd = Condenser::new(spec.clone());
        let mut full = cd.new_qp();
        cd.condense(&a, &b, &c, &x0, &tau, &up, &mut full);
        let mut lazy_cd = Condenser::new(spec);
        lazy_cd.set_form_hessian(false);
        assert!(!lazy_cd.forms_hessian());
        let mut lazy = lazy_cd.new_qp();
        lazy_cd.condense(&a, &b, &c, &x0, &tau, &up, &mut lazy);
        // Everything but P is the same; P is untouched (still the zeros of new_qp).
        assert!(lazy.p.iter().all(|v| *v == 0.0));
        assert_eq!(
            (&lazy.q, &lazy.a, &lazy.l, &lazy.u),
            (&full.q, &full.a, &full.l, &full.u)
        );
        assert_eq!(lazy_cd.constant(), cd.constant());
        lazy_cd.hessian_into(&a, &b, &mut lazy.p);
        assert_eq!(lazy, full, "the same operations: bitwise the same P");
    }

    #[test]
    fn cost_and_state_rows_match_simulation() {
        let mut seed = 11;
        let (spec, a, b, c, x0, tau, up) = random_case(&mut seed, 8, 2);
        let q = spec.q;
        let mut cd = Condenser::new(spec.clone());
        let mut qp = cd.new_qp();
        cd.condense(&a, &b, &c, &x0, &tau, &up, &mut qp);
        let u: Vec<f64> = (0..qp.n()).map(|_| lcg(&mut seed)).collect();
        let mut traj = vec![SVector::zeros(); 9];
        Condenser::<NX, NU>::simulate(&a, &b, &c, &x0, &u, &mut traj);
        // J from the simulated trajectory, term by term.
        let mut j = 0.0;
        for k in 0..=8 {
            let e = traj[k] - tau[k];
            j += e.dot(&q.component_mul(&e));
        }
        let ext: Vec<SVector<f64, NU>> = up
            .iter()
            .rev()
            .copied()
            .chain((0..8).map(|k| SVector::from_fn(|i, _| u[NU * k + i])))
            .collect();
        for k in 0..8 {
            let uk = ext[up.len() + k];
            j += uk.dot(&spec.r0.component_mul(&uk));
        }
        // Differences computed by repeated differencing of the extended sequence.
        let mut seq = ext.clone();
        for (i, r) in spec.r_diff.iter().enumerate() {
            seq = (1..seq.len()).map(|k| seq[k] - seq[k - 1]).collect();
            let off = up.len() - (i + 1);
            for k in 0..8 {
                let d = seq[off + k];
                j += d.dot(&r.component_mul(&d));
            }
        }
        let jq = qp.objective(&u) + cd.constant();
        assert!((jq - j).abs() / (1.0 + j.abs()) < REL_TOL, "{jq} vs {j}");
        // State rows: A U <= u equals g' x(k) <= h.
        for k in 1..=8 {
            let row = k - 1;
            let au: f64 = (0..qp.n()).map(|jj| qp.a[(row, jj)] * u[jj]).sum();
            let lhs = spec.state_rows[0].g.dot(&traj[k]);
            let want = lhs - spec.state_rows[0].h;
            let got = au - qp.u[row];
            assert!((want - got).abs() < REL_TOL * (1.0 + want.abs()), "row {k}");
        }
        // Mixed rows, after the state rows: l <= A U <= u equals lo <= g' x(k) + e' u(k) <= hi.
        let mr = spec.mixed_rows[0];
        for k in 0..8 {
            let row = 8 + k;
            let au: f64 = (0..qp.n()).map(|jj| qp.a[(row, jj)] * u[jj]).sum();
            let uk = SVector::<f64, NU>::from_fn(|i, _| u[NU * k + i]);
            let value = mr.g.dot(&traj[k]) + mr.e.dot(&uk);
            let tol = REL_TOL * (1.0 + value.abs());
            assert!(
                ((value - mr.hi) - (au - qp.u[row])).abs() < tol,
                "upper side, k = {k}"
            );
            assert!(
                ((value - mr.lo) - (au - qp.l[row])).abs() < tol,
                "lower side, k = {k}"
            );
        }
        assert_eq!(qp.m(), 16);
    }
}
