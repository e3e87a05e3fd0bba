//! Goldfarb-Idnani dual active-set method for dense strictly convex QPs.
//!
//! Solves `min 1/2 x'Px + q'x` subject to `lb <= x <= ub`, `l <= A x <= u` with `P`
//! symmetric positive definite (D. Goldfarb, A. Idnani, "A numerically stable dual method
//! for solving strictly convex quadratic programs", Math. Programming 27, 1983).
//!
//! Every side is written as `n_i' x >= b_i` (a lower side: `n = a`, `b = l`; an upper side:
//! `n = -a`, `b = -u`). The method starts from the unconstrained minimum
//! `x0 = -P^{-1} q` and always holds an optimum of the problem restricted to the active
//! set `A` with multipliers `u >= 0` (dual feasibility), adding the most violated side:
//!
//! ```text
//! pick the most violated side p (row-normalised); if none: optimal
//! w = P^{-1} n_p,  r = S^{-1} N_A' w (dual direction),  z = w - W r (primal direction)
//! t1 = min { u_j / r_j : r_j > 0 } (partial step, drops j),  t2 = -s_p / z'n_p (full step)
//! t = min(t1, t2);  t = inf => infeasible
//! x += t z,  u_A -= t r,  u_p += t;  add p (full step) or drop j (partial step)
//! ```
//!
//! We use the range-space form of the linear algebra: with `P = L L'` we keep the columns
//! `W = P^{-1} N_A` and the Cholesky factor of the Schur matrix `S = N_A' P^{-1} N_A`
//! (q×q). A new side costs two triangular solves (`O(n^2)`, less for a bound `e_i`, whose
//! forward solve starts at row i) plus `O(n q)`; the QR form of the original paper costs
//! `O(n^2)` Givens work on a dense `n×n` matrix per change, which dominates when few sides
//! are active, as in trajectory optimization. Adding a side appends a row to the factor
//! of `S` (`l = L_S^{-1} v`, `l_pp^2 = n_p'z`, which also detects dependence); dropping one
//! downdates that factor by Givens rotations (`O(q^2)`). A warm start adds a guessed active set, solves the
//! equality-constrained problem in closed form (`u = S^{-1}(b_A - N_A' x0)`,
//! `x = x0 + W u`) and drops guesses with negative multipliers until the invariant holds.
//! The final point is polished the same way on the optimal active set.
//!
//! The result is exact up to rounding: a strictly convex QP has one optimum (Proposition 1),
//! and this method finds it in finitely many steps. Infeasibility is detected when no step
//! can restore a violated side (`t = inf`).
//!
//! The method touches `P` only through `P^{-1} b` and `P x` ([`super::hessian`]'s
//! [`HessianOperator`]): the default [`DenseCholesky`] factorises the dense `qp.p`; `super::riccati::RiccatiHessian`
//! is the structured factorisation of the condensed Hessian (no `qp.p` needed).
//!
//! # Memory
//! [`GoldfarbIdnani::new`] allocates all work storage; [`QpSolver::solve`] allocates nothing.

use std::time::Instant;

use nalgebra::{DMatrix, DVector};

use super::hessian::{DenseCholesky, HessianOperator, NotPositiveDefinite};
use super::triangular;
use super::{ActiveSet, DenseQp, INF_BOUND, KktResidual, QpSolver, SolveInfo, SolveStatus};

/// Tolerances and limits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GiSettings {
    /// A side counts as violated when `n'x - b < -feas_tol (1 + |b|)` (row-normalised).
    /// Default 1e-12: two orders above the rounding of `n'x` for the sizes used here.
    pub feas_tol: f64,
    /// A side is linearly dependent on the active set when its Schur complement
    /// `n_p' z = n_p' P^{-1} n_p - v' S^{-1} v` (`v = N_A' P^{-1} n_p`, `r = S^{-1} v`) is at
    /// most `dep_tol` times its rounding bound `(q + 1) eps (n_p' P^{-1} n_p + |r|'|v| +
    /// |r|'|S||r|)`. For a side that is a combination `n_p = N_A a` of the active normals the
    /// computed complement is `a'v - a'S S^{-1} v` (the errors of `P^{-1} n_p` cancel, as
    /// `S` is formed from the same solves), so it is within that bound; a side whose
    /// complement is above it is independent in the data as given, however small the
    /// complement is relative to `n_p' P^{-1} n_p` (a badly conditioned `P` makes it tiny:
    /// fuzz finding 7). Default 100.
    pub dep_tol: f64,
    /// Largest number of add/drop steps. Default `10 (n + m) + 100`.
    pub max_iterations: Option<usize>,
    /// `Solved` is reported only when the relative KKT residual is at most this.
    /// Default 1e-9.
    pub kkt_tol: f64,
    /// A multiplier above `dual_limit (1 + |q|_inf + max_i P_ii)` means the constraints
    /// are (numerically) inconsistent: the dual is unbounded, so the primal is infeasible.
    /// Default 1e10.
    pub dual_limit: f64,
}

impl Default for GiSettings {
    fn default() -> Self {
        Self {
            feas_tol: 1e-12,
            dep_tol: 100.0,
            max_iterations: None,
            kkt_tol: 1e-9,
            dual_limit: 1e10,
        }
    }
}

/// Relative residual below which a side counts as a combination of the active normals
/// ([`GoldfarbIdnani`]'s span test): `sqrt(eps)`, the accuracy of the combination's
/// coefficients `r = S^{-1} v` when `S` has a condition number up to `1 / sqrt(eps)`.
const SPAN_TOL: f64 = 1.5e-8;

/// Whether a residual meets its tolerance; false for NaN (fuzz finding 13: a NaN residual
/// passed `residual > tol` as a success).
fn within(residual: f64, tol: f64) -> bool {
    residual <= tol
}

/// Our dense QP solver. See the module documentation. `H` is the Hessian operator: the
/// dense Cholesky factor of `qp.p` by default.
#[derive(Debug, Clone)]
pub struct GoldfarbIdnani<H = DenseCholesky> {
    settings: GiSettings,
    n: usize,
    m: usize,
    /// `P^{-1}` and `P x`: the Cholesky factor `L` of `P` by default.
    hess: H,
    /// `W = P^{-1} N_A`, active columns only, n×n storage.
    w: DMatrix<f64>,
    /// `S = N_A' P^{-1} N_A`, q×q used, n×n storage.
    s: DMatrix<f64>,
    /// `L_S`, lower Cholesky factor of `S`, q×q used, n×n storage.
    ls: DMatrix<f64>,
    /// Active constraint ids (bounds `0..n`, rows `n..n+m`), up to n.
    active: Vec<usize>,
    /// Side of each active constraint: +1 upper, -1 lower.
    side: Vec<i8>,
    /// Multipliers `u >= 0` of the active sides.
    u: Vec<f64>,
    /// Whether constraint i is active (bounds then rows).
    is_active: Vec<bool>,
    /// `x0 = -P^{-1} q`, unconstrained minimum, n.
    x0: DVector<f64>,
    /// `x`, primal iterate, n.
    x: DVector<f64>,
    /// Copies of the iterate and its multipliers before the final polish.
    x_iter: DVector<f64>,
    u_iter: Vec<f64>,
    /// `z`, primal step direction, n.
    z: DVector<f64>,
    /// `w_p = P^{-1} n_p`, n.
    wp: DVector<f64>,
    /// `v = N_A' w_p`, then `r = S^{-1} v` (dual direction), n.
    rv: DVector<f64>,
    /// Work vector, n.
    tmp: DVector<f64>,
    /// `1 / |a_r|` per row, m.
    row_inv_norm: DVector<f64>,
    /// Multipliers in the public sign convention: bounds n, rows m.
    y_bounds: DVector<f64>,
    y_rows: DVector<f64>,
    /// Work for the residual: n and m.
    res_n: DVector<f64>,
    res_m: DVector<f64>,
}

impl GoldfarbIdnani {
    /// A solver for `n` variables and `m` rows with default settings.
    pub fn new(n: usize, m: usize) -> Self {
        Self::with_settings(n, m, GiSettings::default())
    }

    /// A solver with the given settings.
    pub(crate) fn with_settings(n: usize, m: usize, settings: GiSettings) -> Self {
        Self::with_hessian(DenseCholesky::new(n), m, settings)
    }
}

impl<H: HessianOperator> GoldfarbIdnani<H> {
    /// A solver on the Hessian operator `hess` (its `n` variables) and `m` rows.
    pub(crate) fn with_hessian(hess: H, m: usize, settings: GiSettings) -> Self {
        let n = hess.n();
        Self {
            settings,
            n,
            m,
            hess,
            w: DMatrix::zeros(n, n),
            s: DMatrix::zeros(n, n),
            ls: DMatrix::zeros(n, n),
            active: Vec::with_capacity(n),
            side: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            is_active: vec![false; n + m],
            x0: DVector::zeros(n),
            x: DVector::zeros(n),
            x_iter: DVector::zeros(n),
            u_iter: Vec::with_capacity(n),
            z: DVector::zeros(n),
            wp: DVector::zeros(n),
            rv: DVector::zeros(n),
            tmp: DVector::zeros(n),
            row_inv_norm: DVector::zeros(m),
            y_bounds: DVector::zeros(n),
            y_rows: DVector::zeros(m),
            res_n: DVector::zeros(n),
            res_m: DVector::zeros(m),
        }
    }

    /// The Hessian operator.
    pub fn hessian(&self) -> &H {
        &self.hess
    }

    /// The Hessian operator, to factorise it before a solve (`riccati`).
    pub(crate) fn hessian_mut(&mut self) -> &mut H {
        &mut self.hess
    }

    /// The primal solution of the last solve (n) and the Hessian operator, together (for
    /// a product `P x` at the solution).
    pub(crate) fn solution_and_hessian_mut(&mut self) -> (&[f64], &mut H) {
        (self.x.as_slice(), &mut self.hess)
    }

    /// Number of active sides at the last solution.
    pub fn n_active(&self) -> usize {
        self.active.len()
    }

    /// `b` of side `sd` of constraint `c` in the `n'x >= b` form.
    fn rhs(&self, qp: &DenseQp, c: usize, sd: i8) -> f64 {
        let n = self.n;
        match (c < n, sd > 0) {
            (true, true) => -qp.ub[c],
            (true, false) => qp.lb[c],
            (false, true) => -qp.u[c - n],
            (false, false) => qp.l[c - n],
        }
    }

    /// `n'v` for side `sd` of constraint `c`.
    fn normal_dot(&self, qp: &DenseQp, c: usize, sd: i8, v: &[f64]) -> f64 {
        let n = self.n;
        let val = if c < n {
            v[c]
        } else {
            let r = c - n;
            let mut s = 0.0;
            for (k, vk) in v.iter().enumerate() {
                s += qp.a[(r, k)] * vk;
            }
            s
        };
        if sd > 0 { -val } else { val }
    }

    /// `w_p = P^{-1} n_p` for side `sd` of constraint `c`.
    fn compute_wp(&mut self, qp: &DenseQp, c: usize, sd: i8) {
        let n = self.n;
        let sign = if sd > 0 { -1.0 } else { 1.0 };
        let wp = self.wp.as_mut_slice();
        let start = if c < n {
            wp.fill(0.0);
            wp[c] = sign;
            c
        } else {
            let r = c - n;
            for (k, wk) in wp.iter_mut().enumerate() {
                *wk = sign * qp.a[(r, k)];
            }
            0
        };
        self.hess.solve_in_place(wp, start);
    }

    /// `v = N_A' w_p` into `rv[0..q]`.
    fn active_dots(&mut self, qp: &DenseQp) {
        for i in 0..self.active.len() {
            let (c, sd) = (self.active[i], self.side[i]);
            self.rv[i] = self.normal_dot(qp, c, sd, self.wp.as_slice());
        }
    }

    /// `rv[0..q] <- S^{-1} rv[0..q]` with the factor `L_S` (`S = L_S L_S'`).
    fn schur_solve(&mut self) {
        let q = self.active.len();
        let rv = &mut self.rv.as_mut_slice()[..q];
        triangular::lower_solve(&self.ls, rv);
        triangular::lower_transpose_solve(&self.ls, rv);
    }

    /// `z = w_p - W r`.
    fn primal_direction(&mut self) {
        let n = self.n;
        self.z.copy_from(&self.wp);
        for k in 0..self.active.len() {
            let rk = self.rv[k];
            if rk != 0.0 {
                let col = &self.w.as_slice()[k * n..k * n + n];
                for (zi, wi) in self.z.iter_mut().zip(col) {
                    *zi -= rk * wi;
                }
            }
        }
    }

    /// The rounding bound of the Schur complement of the side `p` about to be added, times
    /// `dep_tol` (see [`GiSettings::dep_tol`]), with `v = N_A' w_p` in `self.tmp` and
    /// `r = S^{-1} v` in `self.rv`.
    fn dependence_floor(&self, spp: f64) -> f64 {
        let q = self.active.len();
        let mut bound = spp.abs();
        for i in 0..q {
            let ri = self.rv[i].abs();
            let mut sr = 0.0;
            for j in 0..q {
                sr += self.s[(i, j)].abs() * self.rv[j].abs();
            }
            bound += ri * (self.tmp[i].abs() + sr);
        }
        self.settings.dep_tol * f64::EPSILON * (q + 1) as f64 * bound
    }

    /// Whether side `(c, sd)` is in the span of the active normals in the original space:
    /// `|n_p - N_A r|_inf <= SPAN_TOL (|n_p|_inf + sum_i |r_i| |n_i|_inf)` with the dual
    /// direction `r = S^{-1} N_A' P^{-1} n_p` in `self.rv` (for `n_p = N_A a`, `r = a`).
    /// Unlike the Schur complement this does not depend on the conditioning of `P`: a side
    /// nearly parallel to the active set in the `P^{-1}` metric only (fuzz finding 7) is
    /// independent here.
    fn in_active_span(&mut self, qp: &DenseQp, c: usize, sd: i8) -> bool {
        let n = self.n;
        let sign = |sd: i8| if sd > 0 { -1.0 } else { 1.0 };
        let res = self.res_n.as_mut_slice();
        res.fill(0.0);
        let mut scale = 0.0;
        let add = |res: &mut [f64], c: usize, coef: f64| -> f64 {
            if c < n {
                res[c] += coef;
                coef.abs()
            } else {
                let mut big = 0.0f64;
                for (j, rj) in res.iter_mut().enumerate() {
                    let a = qp.a[(c - n, j)];
                    *rj += coef * a;
                    big = big.max(a.abs());
                }
                coef.abs() * big
            }
        };
        scale += add(res, c, sign(sd));
        for i in 0..self.active.len() {
            let coef = -self.rv[i] * sign(self.side[i]);
            scale += add(res, self.active[i], coef);
        }
        let resid = res.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        resid <= SPAN_TOL * scale
    }

    /// Appends side `(c, sd)` with `w_p` in `self.wp` and `v = N_A'w_p` in `self.tmp`.
    /// Returns false (and changes nothing) if its Schur complement `d = s_pp - v'S^{-1}v`
    /// is not above `floor` (0 when the caller has decided that the side is independent;
    /// then only a `d` that has no square root is refused).
    fn add_constraint(&mut self, qp: &DenseQp, c: usize, sd: i8, mult: f64, floor: f64) -> bool {
        let n = self.n;
        let q = self.active.len();
        if q >= n {
            return false;
        }
        let spp = self.normal_dot(qp, c, sd, self.wp.as_slice());
        // l = L_S^{-1} v, l_pp^2 = s_pp - l'l.
        let mut ll = 0.0;
        for i in 0..q {
            let mut s = self.tmp[i];
            for k in 0..i {
                s -= self.ls[(i, k)] * self.ls[(q, k)];
            }
            let li = s / self.ls[(i, i)];
            self.ls[(q, i)] = li;
            ll += li * li;
        }
        let d = spp - ll;
        if d.is_nan() || d <= floor {
            return false;
        }
        self.ls[(q, q)] = d.sqrt();
        for i in 0..q {
            self.s[(i, q)] = self.tmp[i];
            self.s[(q, i)] = self.tmp[i];
        }
        self.s[(q, q)] = spp;
        self.w.column_mut(q).copy_from(&self.wp);
        self.active.push(c);
        self.side.push(sd);
        self.u.push(mult);
        self.is_active[c] = true;
        true
    }

    /// Drops the active side at position `k`: removes column k of `W`, row and column k of
    /// `S`, and downdates the factor `L_S` in `O(q (q - k))`. Deleting row k of `L_S`
    /// leaves `M` with `M M' = S` less row and column k, triangular but for one entry
    /// above the diagonal in each row from k on; Givens rotations of neighbouring columns
    /// (orthogonal, so `M G G' M' = M M'`) remove those entries one by one. Refactoring `S`
    /// instead costs `O(q^3)` per drop, which made long horizons with many active bounds
    /// cost seconds per solve (fuzz finding 12).
    fn drop_constraint(&mut self, k: usize) {
        let n = self.n;
        let q = self.active.len();
        self.is_active[self.active[k]] = false;
        self.active.remove(k);
        self.side.remove(k);
        self.u.remove(k);
        // Remove column k of W and row/column k of S.
        let wd = self.w.as_mut_slice();
        wd.copy_within((k + 1) * n..q * n, k * n);
        for col in 0..q {
            for row in k..q - 1 {
                self.s[(row, col)] = self.s[(row + 1, col)];
            }
        }
        for col in k..q - 1 {
            for row in 0..q - 1 {
                self.s[(row, col)] = self.s[(row, col + 1)];
            }
        }
        // L_S without row k: rows k..q-2 take rows k+1..q-1 (columns 0..=i+1).
        for i in k..q - 1 {
            for j in 0..=i + 1 {
                self.ls[(i, j)] = self.ls[(i + 1, j)];
            }
        }
        // Rotate columns (j, j+1) to zero the entry (j, j+1), j = k..q-2.
        for j in k..q - 1 {
            let a = self.ls[(j, j)];
            let b = self.ls[(j, j + 1)];
            let r = a.hypot(b);
            let (c, sn) = (a / r, b / r);
            self.ls[(j, j)] = r;
            self.ls[(j, j + 1)] = 0.0;
            for i in j + 1..q - 1 {
                let (x, y) = (self.ls[(i, j)], self.ls[(i, j + 1)]);
                self.ls[(i, j)] = c * x + sn * y;
                self.ls[(i, j + 1)] = c * y - sn * x;
            }
        }
    }

    /// Equality-constrained optimum on the active set:
    /// `u = S^{-1}(b_A - N_A' x0)`, `x = x0 + W u`.
    fn solve_on_active_set(&mut self, qp: &DenseQp) {
        let q = self.active.len();
        for i in 0..q {
            let (c, sd) = (self.active[i], self.side[i]);
            self.rv[i] = self.rhs(qp, c, sd) - self.normal_dot(qp, c, sd, self.x0.as_slice());
        }
        self.schur_solve();
        let n = self.n;
        self.x.copy_from(&self.x0);
        for k in 0..q {
            self.u[k] = self.rv[k];
            let col = &self.w.as_slice()[k * n..k * n + n];
            for (xi, wi) in self.x.iter_mut().zip(col) {
                *xi += self.rv[k] * wi;
            }
        }
    }

    /// One step of iterative refinement of the equality-constrained optimum on the active
    /// set, for the residuals `r_d = P x + q - N_A u` and `r_p = b_A - N_A' x`: the
    /// correction solves the same KKT system, `S du = r_p + N_A' P^{-1} r_d`,
    /// `dx = W du - P^{-1} r_d`. The range-space solve loses about `|S| |u| eps` in
    /// `N_A' x` when `S` is badly conditioned although the KKT system is not (a `P` with a
    /// wide spread of eigenvalues); the residuals are formed from the data, so one step
    /// recovers what the rounding of `S u` lost (fuzz finding 7).
    fn refine_on_active_set(&mut self, qp: &DenseQp) {
        let n = self.n;
        let q = self.active.len();
        let w = self.tmp.as_mut_slice();
        self.hess.mul(qp, self.x.as_slice(), w);
        for (wi, qi) in w.iter_mut().zip(qp.q.iter()) {
            *wi += qi;
        }
        // r_d: subtract N_A u, side by side (bounds are unit normals).
        for k in 0..q {
            let (c, sd) = (self.active[k], self.side[k]);
            let uk = self.u[k];
            let sign = if sd > 0 { -1.0 } else { 1.0 };
            if c < n {
                w[c] -= sign * uk;
            } else {
                let r = c - n;
                for (j, wj) in w.iter_mut().enumerate() {
                    *wj -= sign * qp.a[(r, j)] * uk;
                }
            }
        }
        self.hess.solve_in_place(w, 0);
        for k in 0..q {
            let (c, sd) = (self.active[k], self.side[k]);
            self.rv[k] = self.rhs(qp, c, sd) - self.normal_dot(qp, c, sd, self.x.as_slice())
                + self.normal_dot(qp, c, sd, self.tmp.as_slice());
        }
        self.schur_solve();
        for i in 0..n {
            self.x[i] -= self.tmp[i];
        }
        for k in 0..q {
            self.u[k] += self.rv[k];
            let col = &self.w.as_slice()[k * n..k * n + n];
            for (xi, wi) in self.x.iter_mut().zip(col) {
                *xi += self.rv[k] * wi;
            }
        }
    }

    /// The most violated side: (constraint, side), violation row-normalised.
    fn most_violated(&self, qp: &DenseQp) -> Option<(usize, i8)> {
        let n = self.n;
        let tol = self.settings.feas_tol;
        let mut best: Option<(usize, i8)> = None;
        let mut worst = 0.0;
        for i in 0..n {
            if self.is_active[i] {
                continue;
            }
            let xi = self.x[i];
            let lo = xi - qp.lb[i];
            let hi = qp.ub[i] - xi;
            if lo < -tol * (1.0 + qp.lb[i].abs()) && lo < worst {
                worst = lo;
                best = Some((i, -1));
            }
            if hi < -tol * (1.0 + qp.ub[i].abs()) && hi < worst {
                worst = hi;
                best = Some((i, 1));
            }
        }
        for r in 0..self.m {
            if self.is_active[n + r] {
                continue;
            }
            let (lr, ur) = (qp.l[r], qp.u[r]);
            if lr <= -INF_BOUND && ur >= INF_BOUND {
                continue;
            }
            let mut ax = 0.0;
            for k in 0..n {
                ax += qp.a[(r, k)] * self.x[k];
            }
            let s = self.row_inv_norm[r];
            let lo = (ax - lr) * s;
            let hi = (ur - ax) * s;
            if lo < -tol * (1.0 + lr.abs() * s) && lo < worst {
                worst = lo;
                best = Some((n + r, -1));
            }
            if hi < -tol * (1.0 + ur.abs() * s) && hi < worst {
                worst = hi;
                best = Some((n + r, 1));
            }
        }
        best
    }

    fn reset(&mut self) {
        for &c in &self.active {
            self.is_active[c] = false;
        }
        self.active.clear();
        self.side.clear();
        self.u.clear();
    }

    /// Factorises `P` and computes the unconstrained minimum `x0 = -P^{-1} q`.
    fn factor(&mut self, qp: &DenseQp) -> Result<(), NotPositiveDefinite> {
        self.hess.prepare(qp)?;
        for (x, q) in self.x0.iter_mut().zip(qp.q.iter()) {
            *x = -q;
        }
        self.hess.solve_in_place(self.x0.as_mut_slice(), 0);
        Ok(())
    }

    fn finish(
        &mut self,
        qp: &DenseQp,
        status: SolveStatus,
        iters: usize,
        t0: Instant,
    ) -> SolveInfo {
        let n = self.n;
        self.y_bounds.fill(0.0);
        self.y_rows.fill(0.0);
        for (i, &c) in self.active.iter().enumerate() {
            let y = if self.side[i] > 0 {
                self.u[i]
            } else {
                -self.u[i]
            };
            if c < n {
                self.y_bounds[c] = y;
            } else {
                self.y_rows[c - n] = y;
            }
        }
        self.hess
            .mul(qp, self.x.as_slice(), self.res_n.as_mut_slice());
        let (kkt, objective) = qp.kkt_residual_px_into(
            self.x.as_slice(),
            self.y_bounds.as_slice(),
            self.y_rows.as_slice(),
            self.res_n.as_mut_slice(),
            self.res_m.as_mut_slice(),
        );
        SolveInfo {
            status,
            iterations: iters,
            objective,
            kkt,
            solve_time: t0.elapsed(),
        }
    }

    /// No side is violated: polish on the active set (the exact equality-constrained
    /// optimum, which puts active sides exactly on their bounds), keep whichever of the
    /// polished and the iterated point has the smaller KKT residual, and report `Solved`
    /// only if that residual meets `kkt_tol` (an ill-conditioned active set can make both
    /// inaccurate: then `NumericalError`).
    fn finish_optimal(&mut self, qp: &DenseQp, iters: usize, t0: Instant) -> SolveInfo {
        self.x_iter.copy_from(&self.x);
        self.u_iter.clear();
        self.u_iter.extend_from_slice(&self.u);
        self.solve_on_active_set(qp);
        for ui in self.u.iter_mut() {
            *ui = ui.max(0.0);
        }
        let mut polished = self.finish(qp, SolveStatus::Solved, iters, t0);
        if !within(polished.kkt.max(), self.settings.kkt_tol) {
            self.refine_on_active_set(qp);
            for ui in self.u.iter_mut() {
                *ui = ui.max(0.0);
            }
            polished = self.finish(qp, SolveStatus::Solved, iters, t0);
        }
        let mut info = polished;
        if !within(polished.kkt.max(), self.settings.kkt_tol) {
            std::mem::swap(&mut self.x, &mut self.x_iter);
            std::mem::swap(&mut self.u, &mut self.u_iter);
            let iterated = self.finish(qp, SolveStatus::Solved, iters, t0);
            if iterated.kkt.max() < polished.kkt.max() || polished.kkt.max().is_nan() {
                info = iterated;
            } else {
                std::mem::swap(&mut self.x, &mut self.x_iter);
                std::mem::swap(&mut self.u, &mut self.u_iter);
                info = self.finish(qp, SolveStatus::Solved, iters, t0);
            }
        }
        // NaN-safe: a non-finite residual or iterate is never `Solved`.
        if !within(info.kkt.max(), self.settings.kkt_tol) || !self.x.iter().all(|v| v.is_finite()) {
            info.status = SolveStatus::NumericalError;
        }
        info
    }

    fn finish_dims(&mut self, t0: Instant) -> SolveInfo {
        SolveInfo {
            status: SolveStatus::NumericalError,
            iterations: 0,
            objective: f64::NAN,
            kkt: KktResidual {
                primal: f64::INFINITY,
                dual: f64::INFINITY,
                complementarity: f64::INFINITY,
            },
            solve_time: t0.elapsed(),
        }
    }
}

impl<H: HessianOperator + Send> QpSolver for GoldfarbIdnani<H> {
    fn name(&self) -> &'static str {
        self.hess.name()
    }

    fn solve(&mut self, qp: &DenseQp, warm: Option<&ActiveSet>) -> SolveInfo {
        let t0 = Instant::now();
        let (n, m) = (self.n, self.m);
        self.reset();
        self.x.fill(0.0);
        if qp.n() != n || qp.m() != m {
            return self.finish_dims(t0);
        }
        // Crossed sides make the problem infeasible outright (and would otherwise hide
        // behind an active opposite side).
        let crossed = (0..n).any(|i| qp.lb[i] > qp.ub[i]) || (0..m).any(|r| qp.l[r] > qp.u[r]);
        if crossed {
            return self.finish(qp, SolveStatus::Infeasible, 0, t0);
        }
        if self.factor(qp).is_err() || !self.x0.iter().all(|v| v.is_finite()) {
            return self.finish(qp, SolveStatus::NumericalError, 0, t0);
        }
        for r in 0..m {
            let nrm = qp.a.row(r).norm();
            self.row_inv_norm[r] = if nrm > 0.0 { 1.0 / nrm } else { 0.0 };
        }
        let max_iter = self.settings.max_iterations.unwrap_or(10 * (n + m) + 100);
        // The dual guard `dual_limit (1 + |q|_inf + max_i P_ii)` is at least `cap_floor`;
        // `max_i P_ii` is asked for only when a multiplier passes that floor.
        let cap_floor = self.settings.dual_limit * (1.0 + qp.q.amax());
        let mut dual_cap: Option<f64> = None;
        let mut iters = 0;
        self.x.copy_from(&self.x0);
        // Warm start: add the guessed sides, then drop those with negative multipliers.
        if let Some(ws) = warm {
            let guess = ws
                .bounds
                .iter()
                .enumerate()
                .chain(ws.rows.iter().enumerate().map(|(r, s)| (n + r, s)));
            for (c, &sd) in guess {
                if sd == 0 || self.active.len() >= n || c >= n + m {
                    continue;
                }
                let b = self.rhs(qp, c, sd);
                if !b.is_finite() || b.abs() >= INF_BOUND {
                    continue;
                }
                self.compute_wp(qp, c, sd);
                self.active_dots(qp);
                let q = self.active.len();
                self.tmp.rows_mut(0, q).copy_from(&self.rv.rows(0, q));
                self.schur_solve();
                let spp = self.normal_dot(qp, c, sd, self.wp.as_slice());
                let floor = self.dependence_floor(spp);
                self.add_constraint(qp, c, sd, 0.0, floor);
            }
            loop {
                self.solve_on_active_set(qp);
                let mut worst = 0.0;
                let mut k_drop = None;
                for (i, &ui) in self.u.iter().enumerate() {
                    if ui < worst {
                        worst = ui;
                        k_drop = Some(i);
                    }
                }
                match k_drop {
                    Some(k) => {
                        self.drop_constraint(k);
                        iters += 1;
                    }
                    None => break,
                }
            }
        }
        loop {
            let Some((p, sd)) = self.most_violated(qp) else {
                return self.finish_optimal(qp, iters, t0);
            };
            let bp = self.rhs(qp, p, sd);
            self.compute_wp(qp, p, sd);
            let spp = self.normal_dot(qp, p, sd, self.wp.as_slice());
            let mut u_plus = 0.0;
            loop {
                iters += 1;
                if iters > max_iter {
                    return self.finish(qp, SolveStatus::MaxIterations, iters, t0);
                }
                let q = self.active.len();
                self.active_dots(qp);
                self.tmp.rows_mut(0, q).copy_from(&self.rv.rows(0, q));
                self.schur_solve();
                self.primal_direction();
                // Partial (dual) step length.
                let mut t1 = f64::INFINITY;
                let mut k_drop = usize::MAX;
                for i in 0..q {
                    let ri = self.rv[i];
                    if ri > 0.0 {
                        let ti = self.u[i] / ri;
                        if ti < t1 {
                            t1 = ti;
                            k_drop = i;
                        }
                    }
                }
                // Full (primal) step length; z'n_p is the Schur complement of p.
                let zn = self.normal_dot(qp, p, sd, self.z.as_slice());
                // With n sides active (a vertex) every further side is dependent in exact
                // arithmetic, whatever the rounded Schur complement says.
                // A side is dependent when its Schur complement is within rounding and it
                // is in the span of the active normals; a complement within rounding of
                // a side outside that span (a badly conditioned metric) still gives a step.
                let dependent = q >= n
                    || zn.is_nan()
                    || zn <= 0.0
                    || (zn <= self.dependence_floor(spp) && self.in_active_span(qp, p, sd));
                let s_p = self.normal_dot(qp, p, sd, self.x.as_slice()) - bp;
                let t2 = if dependent { f64::INFINITY } else { -s_p / zn };
                let t = t1.min(t2);
                if !t.is_finite() {
                    return self.finish(qp, SolveStatus::Infeasible, iters, t0);
                }
                if t2.is_finite() {
                    for i in 0..n {
                        self.x[i] += t * self.z[i];
                    }
                }
                for i in 0..q {
                    self.u[i] -= t * self.rv[i];
                }
                u_plus += t;
                let u_max = self.u.iter().fold(u_plus, |m, &v| m.max(v));
                let beyond_cap = u_max > cap_floor
                    && u_max
                        > *dual_cap.get_or_insert_with(|| {
                            self.settings.dual_limit * (1.0 + qp.q.amax() + self.hess.max_diag(qp))
                        });
                if beyond_cap {
                    // The dual ascent direction is (numerically) a ray: infeasible.
                    return self.finish(qp, SolveStatus::Infeasible, iters, t0);
                }
                if t2 <= t1 {
                    if !self.add_constraint(qp, p, sd, u_plus, 0.0) {
                        return self.finish(qp, SolveStatus::NumericalError, iters, t0);
                    }
                    break;
                }
                self.u[k_drop] = 0.0;
                self.drop_constraint(k_drop);
            }
        }
    }

    fn x(&self) -> &[f64] {
        self.x.as_slice()
    }

    fn y_bounds(&self) -> &[f64] {
        self.y_bounds.as_slice()
    }

    fn y_rows(&self) -> &[f64] {
        self.y_rows.as_slice()
    }

    fn active_set(&self, out: &mut ActiveSet) {
        out.bounds.clear();
        out.bounds.resize(self.n, 0);
        out.rows.clear();
        out.rows.resize(self.m, 0);
        for (i, &c) in self.active.iter().enumerate() {
            if c < self.n {
                out.bounds[c] = self.side[i];
            } else {
                out.rows[c - self.n] = self.side[i];
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::hessian::check_positive_definite;

    /// A dual active-set method is exact up to rounding; problems here have condition
    /// numbers below ~1e3, so 1e-10 leaves three orders of margin over accumulated rounding.
    const EXACT_TOL: f64 = 1e-10;
    /// The issue's requirement on the relative KKT residual.
    const KKT_TOL: f64 = 1e-9;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// Products of `q <= 12` terms of entries below 10 in magnitude, accumulated over a
    /// few dozen orthogonal rotations: rounding stays below `1e3 q eps |S|`.
    const DOWNDATE_TOL: f64 = 1e3 * 12.0 * f64::EPSILON;

    #[test]
    fn dropping_sides_downdates_the_schur_factor() {
        // Random SPD P (n = 12), rows active on both sides of random normals: after every
        // add and every drop (first, middle, last), L_S L_S' = S over the active set, and
        // the factor equals the Cholesky factor of S recomputed from scratch.
        let (n, m) = (12, 12);
        let mut seed = 7u64;
        let g = DMatrix::from_fn(n, n, |_, _| lcg(&mut seed));
        let mut qp = DenseQp::zeros(n, m);
        qp.p = &g * g.transpose() + DMatrix::identity(n, n);
        for r in 0..m {
            for j in 0..n {
                qp.a[(r, j)] = lcg(&mut seed);
            }
        }
        let mut gi = GoldfarbIdnani::new(n, m);
        gi.factor(&qp).unwrap();
        let check = |gi: &GoldfarbIdnani| {
            let q = gi.active.len();
            let l = DMatrix::from_fn(q, q, |i, j| if i >= j { gi.ls[(i, j)] } else { 0.0 });
            let s = DMatrix::from_fn(q, q, |i, j| gi.s[(i, j)]);
            let scale = s.amax().max(1.0);
            let err = (&l * l.transpose() - &s).amax() / scale;
            assert!(err <= DOWNDATE_TOL, "L L' - S: {err:e} at q = {q}");
            if q > 0 {
                let fresh = s.clone().cholesky().expect("S is SPD").l();
                let err = (&l - fresh).amax() / scale.sqrt();
                assert!(err <= DOWNDATE_TOL, "L vs fresh factor: {err:e} at q = {q}");
            }
        };
        for r in 0..m - 2 {
            gi.compute_wp(&qp, n + r, if r % 2 == 0 { 1 } else { -1 });
            gi.active_dots(&qp);
            let q = gi.active.len();
            gi.tmp.rows_mut(0, q).copy_from(&gi.rv.rows(0, q));
            gi.schur_solve();
            assert!(gi.add_constraint(&qp, n + r, if r % 2 == 0 { 1 } else { -1 }, 0.0, 0.0));
            check(&gi);
        }
        for k in [0, 4, 6, 2, 0] {
            gi.drop_constraint(k);
            check(&gi);
        }
        let last = gi.active.len() - 1;
        gi.drop_constraint(last);
        check(&gi);
    }

    #[test]
    fn two_variable_problem_with_known_solution() {
        // min (x0 - 1)^2 + (x1 - 2)^2 = 1/2 x'(2I)x - [2, 4]'x + 5, s.t. x0 + x1 <= 2, x1 <= 1.5.
        // By hand: the row is active; on x0 + x1 = 2 the closest point to (1, 2) is
        // (0.5, 1.5), which also touches x1 <= 1.5 with zero multiplier.
        // Row multiplier: P x + q + y a = 0 => 2*0.5 - 2 + y = 0 => y = 1.
        let mut qp = DenseQp::zeros(2, 1);
        qp.p[(0, 0)] = 2.0;
        qp.p[(1, 1)] = 2.0;
        qp.q[0] = -2.0;
        qp.q[1] = -4.0;
        qp.ub[1] = 1.5;
        qp.a[(0, 0)] = 1.0;
        qp.a[(0, 1)] = 1.0;
        qp.u[0] = 2.0;
        let mut s = GoldfarbIdnani::new(2, 1);
        let info = s.solve(&qp, None);
        assert_eq!(info.status, SolveStatus::Solved);
        assert!((s.x()[0] - 0.5).abs() < EXACT_TOL && (s.x()[1] - 1.5).abs() < EXACT_TOL);
        let y_total = s.y_rows()[0] + s.y_bounds()[1];
        assert!(
            (y_total - 1.0).abs() < EXACT_TOL,
            "{:?} {:?}",
            s.y_rows(),
            s.y_bounds()
        );
        assert!(info.kkt.max() < KKT_TOL);
    }

    #[test]
    fn detects_infeasible_rows_and_crossed_bounds() {
        let mut qp = DenseQp::zeros(2, 2);
        qp.p.fill_with_identity();
        // x0 + x1 >= 3 and x0 + x1 <= 1 written as two rows.
        for r in 0..2 {
            qp.a[(r, 0)] = 1.0;
            qp.a[(r, 1)] = 1.0;
        }
        qp.l[0] = 3.0;
        qp.u[1] = 1.0;
        let mut s = GoldfarbIdnani::new(2, 2);
        assert_eq!(s.solve(&qp, None).status, SolveStatus::Infeasible);
        let mut qp2 = DenseQp::zeros(1, 0);
        qp2.p[(0, 0)] = 1.0;
        qp2.lb[0] = 1.0;
        qp2.ub[0] = 0.0;
        assert_eq!(
            GoldfarbIdnani::new(1, 0).solve(&qp2, None).status,
            SolveStatus::Infeasible
        );
    }

    #[test]
    fn indefinite_hessian_is_a_numerical_error_status() {
        let mut qp = DenseQp::zeros(2, 0);
        qp.p[(0, 0)] = 1.0;
        qp.p[(1, 1)] = -1.0;
        let info = GoldfarbIdnani::new(2, 0).solve(&qp, None);
        assert_eq!(info.status, SolveStatus::NumericalError);
        assert!(check_positive_definite(&qp.p).is_err());
    }

    /// Brute force: enumerate every assignment of (inactive, lower, upper) to the sides,
    /// solve the KKT system of each, keep the feasible one with valid multiplier signs.
    /// Independent of the active-set logic under test (plain Gaussian elimination).
    fn brute_force(qp: &DenseQp) -> Option<Vec<f64>> {
        let n = qp.n();
        let m = qp.m();
        let total = n + m;
        let mut best: Option<(f64, Vec<f64>)> = None;
        for code in 0..3usize.pow(total as u32) {
            let mut sides = vec![0i8; total];
            let mut cc = code;
            for s in sides.iter_mut() {
                *s = (cc % 3) as i8 - 1;
                cc /= 3;
            }
            let act: Vec<usize> = (0..total).filter(|&i| sides[i] != 0).collect();
            if act.len() > n {
                continue;
            }
            let k = n + act.len();
            let mut mat = DMatrix::<f64>::zeros(k, k);
            let mut rhs = DVector::<f64>::zeros(k);
            mat.view_mut((0, 0), (n, n)).copy_from(&qp.p);
            for i in 0..n {
                rhs[i] = -qp.q[i];
            }
            for (j, &c) in act.iter().enumerate() {
                let row: Vec<f64> = if c < n {
                    (0..n).map(|i| if i == c { 1.0 } else { 0.0 }).collect()
                } else {
                    (0..n).map(|i| qp.a[(c - n, i)]).collect()
                };
                for i in 0..n {
                    mat[(i, n + j)] = row[i];
                    mat[(n + j, i)] = row[i];
                }
                let b = match (c < n, sides[c] > 0) {
                    (true, true) => qp.ub[c],
                    (true, false) => qp.lb[c],
                    (false, true) => qp.u[c - n],
                    (false, false) => qp.l[c - n],
                };
                if !b.is_finite() {
                    continue;
                }
                rhs[n + j] = b;
            }
            let Some(sol) = mat.lu().solve(&rhs) else {
                continue;
            };
            let x: Vec<f64> = sol.rows(0, n).iter().copied().collect();
            // y has the sign convention P x + q + N y = 0 with the KKT built as P x + N y = -q.
            let signs_ok = act.iter().enumerate().all(|(j, &c)| {
                let y = sol[n + j];
                if sides[c] > 0 { y >= -1e-9 } else { y <= 1e-9 }
            });
            if signs_ok && qp.max_violation(&x) < 1e-9 {
                let f = qp.objective(&x);
                if best.as_ref().is_none_or(|(bf, _)| f < *bf - 1e-12) {
                    best = Some((f, x));
                }
            }
        }
        best.map(|b| b.1)
    }

    fn random_qp(seed: &mut u64, n: usize, m: usize) -> DenseQp {
        let mut qp = DenseQp::zeros(n, m);
        let g = DMatrix::from_fn(n, n, |_, _| lcg(seed));
        qp.p = &g * g.transpose() + DMatrix::identity(n, n) * 0.5;
        qp.q = DVector::from_fn(n, |_, _| 3.0 * lcg(seed));
        for i in 0..n {
            if lcg(seed) > -0.3 {
                qp.lb[i] = -0.5 - lcg(seed).abs();
            }
            if lcg(seed) > -0.3 {
                qp.ub[i] = 0.5 + lcg(seed).abs();
            }
        }
        qp.a = DMatrix::from_fn(m, n, |_, _| lcg(seed));
        for r in 0..m {
            qp.u[r] = 0.3 + lcg(seed).abs();
            if lcg(seed) > 0.0 {
                qp.l[r] = -0.3 - lcg(seed).abs();
            }
        }
        qp
    }

    #[test]
    fn matches_brute_force_enumeration_on_random_problems() {
        let mut seed = 42;
        let mut s = GoldfarbIdnani::new(3, 2);
        for case in 0..60 {
            let qp = random_qp(&mut seed, 3, 2);
            let reference = brute_force(&qp).expect("random problems here contain x = 0");
            let info = s.solve(&qp, None);
            assert_eq!(info.status, SolveStatus::Solved, "case {case}");
            for i in 0..3 {
                assert!((s.x()[i] - reference[i]).abs() < EXACT_TOL, "case {case}");
            }
            assert!(info.kkt.max() < KKT_TOL, "case {case}: {:?}", info.kkt);
        }
    }

    #[test]
    fn warm_start_reaches_the_same_optimum() {
        let mut seed = 5;
        let mut s = GoldfarbIdnani::new(8, 4);
        let mut ws = ActiveSet::default();
        for case in 0..40 {
            let qp = random_qp(&mut seed, 8, 4);
            let cold = s.solve(&qp, None);
            let x_cold: Vec<f64> = s.x().to_vec();
            s.active_set(&mut ws);
            // An exact guess, then a perturbed guess (flip some entries).
            let exact = s.solve(&qp, Some(&ws));
            assert_eq!(exact.status, cold.status, "case {case}");
            let x_exact: Vec<f64> = s.x().to_vec();
            for (b, v) in ws.bounds.iter_mut().enumerate() {
                if b % 3 == 0 {
                    *v = if *v == 0 { 1 } else { 0 };
                }
            }
            let wrong = s.solve(&qp, Some(&ws));
            assert_eq!(wrong.status, cold.status, "case {case}");
            for i in 0..8 {
                assert!((x_exact[i] - x_cold[i]).abs() < EXACT_TOL, "case {case}");
                assert!((s.x()[i] - x_cold[i]).abs() < EXACT_TOL, "case {case}");
            }
        }
    }
}
