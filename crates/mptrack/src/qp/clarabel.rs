//! The Clarabel interior-point backend: the independent reference solver.
//!
//! A [`DenseQp`]
//!
//! ```text
//! minimize    1/2 x' P x + q' x
//! subject to  lb <= x <= ub,   l <= A x <= u
//! ```
//!
//! is handed to Clarabel in its conic standard form
//!
//! ```text
//! minimize    1/2 x' P_u x + q' x
//! subject to  A_c x + s = b,   s in K = {0}^{k_eq} x R_+^{k_in}
//! ```
//!
//! where `P_u` is the upper triangle of `(P + P')/2` in CSC form and every finite side
//! (`|value| < INF_BOUND`) gives one row of `A_c`:
//!
//! - an upper side `a' x <= u` gives the row `+a'` with `b = u`;
//! - a lower side `a' x >= l` gives the row `-a'` with `b = -l`;
//! - a two-sided constraint with `l == u` (a fixed variable or an equality row) gives a
//!   single zero-cone row `+a' x = u` instead of two opposite inequalities, whose slacks
//!   could not both be strictly positive (a known stall of interior-point methods).
//!
//! Here `a'` is the unit row `e_i'` for a bound and the row `A_r` for a general row.
//! Clarabel's dual `z` satisfies `P x + q + A_c' z = 0` with `z >= 0` on the inequality
//! rows, so the `+a'` row contributes `+z` and the `-a'` row `-z` to our multiplier of that
//! constraint, which is the sign convention of [`DenseQp::kkt_residual`].
//!
//! All quantities are those of the QP itself; this module knows nothing of their units.

use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};

use super::{ActiveSet, DenseQp, INF_BOUND, KktResidual, QpSolver, SolveInfo, SolveStatus};

/// Clarabel's absolute and relative duality-gap tolerance (`tol_gap_abs`, `tol_gap_rel`).
///
/// Clarabel's default is `1e-8`. On random dense QPs of the condensed size (n = 20..100,
/// up to 60 rows, Hessian scales 1e-3..1e3, condition numbers up to ~1e8), `1e-10` and
/// `1e-11` ended `Solved` every time, in 12-13 iterations against 11 for the default;
/// `1e-12` failed about 1% of the ill-conditioned cases and `1e-13` several percent
/// (Clarabel then stalls on its `1e-8` static KKT regularization and reports
/// `AlmostSolved` or `InsufficientProgress`). `1e-10` keeps two orders of margin.
/// Rounds of active-set correction in the polish.
const POLISH_ROUNDS: usize = 5;

/// Clarabel measures this in its equilibrated space: the unscaled residual of
/// [`DenseQp::kkt_residual`] is about `5e-10` on well-conditioned problems but can reach
/// `1e-6` when `P` is very ill-conditioned.
pub const GAP_TOL: f64 = 1e-10;

/// Clarabel's primal and dual feasibility tolerance (`tol_feas`); see [`GAP_TOL`].
pub const FEAS_TOL: f64 = 1e-10;

/// Clarabel's iteration limit (`max_iter`). A well-scaled QP needs 10 to 30.
pub const MAX_ITER: u32 = 200;

/// A side counts as active when its multiplier exceeds this fraction of the dual scale
/// `1 + max(|P x|_inf, |q|_inf)` (the scale of [`DenseQp::kkt_residual`]). At the
/// converged interior point an inactive side carries `z ≈ mu / s`, many orders below this.
/// A weakly active side (at its limit with a zero multiplier) is reported inactive.
pub const ACTIVE_DUAL_REL: f64 = 1e-6;

/// A side counts as active only when, besides [`ACTIVE_DUAL_REL`], its slack is below this
/// fraction of `1 + |side value|`. Converged active slacks are about `mu / z`, far below
/// this; an inactive side with a sizeable multiplier is impossible at the optimum.
pub const ACTIVE_SLACK_REL: f64 = 1e-6;

/// The constraint a row of `A_c` comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Origin {
    /// Simple bound on `x_i`.
    Bound(usize),
    /// General row `r` of `A`.
    Row(usize),
}

/// One row of `A_c x + s = b`: `sign * a' x + s = rhs`.
#[derive(Debug, Clone, Copy)]
struct ConicRow {
    /// Which bound or general row it encodes.
    origin: Origin,
    /// `+1` for an upper side (or an equality), `-1` for a lower side.
    sign: f64,
    /// `b`, the right-hand side: `u` for an upper side, `-l` for a lower side.
    rhs: f64,
    /// True for a zero-cone (equality) row.
    equality: bool,
}

/// The Clarabel backend of [`QpSolver`].
///
/// # Memory
/// **Allocates on every solve**: each call to [`QpSolver::solve`] builds the sparse
/// conic data and a new `clarabel::solver::DefaultSolver` (which factors its own KKT
/// system). This is the reference backend, used to check our own solver and for
/// comparisons; it is not meant for the allocation-free control loop.
///
/// # Warm start
/// The `warm` argument is ignored: an interior-point method starts from the central path
/// and gains nothing from an active-set guess.
///
/// # Results of a failed solve
/// When Clarabel ran, `x` and the multipliers are its final iterate whatever the status
/// (for `Infeasible` that iterate is Clarabel's unnormalized certificate, not a
/// solution). When the input was refused (a NaN anywhere, an infinite entry in `P`, `q`
/// or `A`, or dimensions that differ from those given to [`ClarabelSolver::new`]), the
/// status is `NumericalError`, `x` and the multipliers are NaN, and so are the objective
/// and the residuals.
#[derive(Debug, Clone)]
pub struct ClarabelSolver {
    /// Number of variables `n`.
    n: usize,
    /// Number of general rows `m`.
    m: usize,
    /// `x`, primal solution of the last solve, n.
    x: Vec<f64>,
    /// `y_b`, multipliers of the simple bounds (sign of [`DenseQp::kkt_residual`]), n.
    y_bounds: Vec<f64>,
    /// `y_r`, multipliers of the general rows, m.
    y_rows: Vec<f64>,
    /// Active set of the last solve (all zero unless the solve reached `Solved`).
    active: ActiveSet,
}

impl ClarabelSolver {
    /// A solver for problems with `n` variables and `m` general rows.
    pub fn new(n: usize, m: usize) -> Self {
        Self {
            n,
            m,
            x: vec![0.0; n],
            y_bounds: vec![0.0; n],
            y_rows: vec![0.0; m],
            active: ActiveSet {
                bounds: vec![0; n],
                rows: vec![0; m],
            },
        }
    }

    /// True when every array of `qp` has the dimensions this solver was created for.
    fn dimensions_match(&self, qp: &DenseQp) -> bool {
        let (n, m) = (self.n, self.m);
        qp.p.shape() == (n, n)
            && qp.q.len() == n
            && qp.lb.len() == n
            && qp.ub.len() == n
            && qp.a.shape() == (m, n)
            && qp.l.len() == m
            && qp.u.len() == m
    }

    /// Marks the last result as refused input: NaN iterate, empty active set.
    fn refuse(&mut self, started: Instant) -> SolveInfo {
        self.x.fill(f64::NAN);
        self.y_bounds.fill(f64::NAN);
        self.y_rows.fill(f64::NAN);
        self.clear_active();
        SolveInfo {
            status: SolveStatus::NumericalError,
            iterations: 0,
            objective: f64::NAN,
            kkt: KktResidual {
                primal: f64::NAN,
                dual: f64::NAN,
                complementarity: f64::NAN,
            },
            solve_time: started.elapsed(),
        }
    }

    fn clear_active(&mut self) {
        self.active.bounds.fill(0);
        self.active.rows.fill(0);
    }

    /// The rows of `A_c x + s = b`, equalities first (the cone order Clarabel requires).
    fn conic_rows(qp: &DenseQp) -> Vec<ConicRow> {
        let finite = |v: f64| v.abs() < INF_BOUND;
        let mut eq = Vec::new();
        let mut ineq = Vec::new();
        let sides = (0..qp.n())
            .map(|i| (Origin::Bound(i), qp.lb[i], qp.ub[i]))
            .chain((0..qp.m()).map(|r| (Origin::Row(r), qp.l[r], qp.u[r])));
        for (origin, lo, hi) in sides {
            if finite(lo) && finite(hi) && lo == hi {
                eq.push(ConicRow {
                    origin,
                    sign: 1.0,
                    rhs: hi,
                    equality: true,
                });
                continue;
            }
            if finite(hi) {
                ineq.push(ConicRow {
                    origin,
                    sign: 1.0,
                    rhs: hi,
                    equality: false,
                });
            }
            if finite(lo) {
                ineq.push(ConicRow {
                    origin,
                    sign: -1.0,
                    rhs: -lo,
                    equality: false,
                });
            }
        }
        eq.extend(ineq);
        eq
    }

    /// Maps Clarabel's status onto ours.
    ///
    /// `AlmostSolved` (Clarabel stopped on its *reduced* tolerances, about `1e-4`
    /// feasibility, after failing to make progress) is deliberately **not** `Solved`: a
    /// reference backend must be exact or say it is not, so it maps to `NumericalError`
    /// with every other failure. `DualInfeasible` (unbounded below) can only happen when
    /// `P` is not positive definite, a breach of the [`DenseQp`] contract, so it is a
    /// `NumericalError` too.
    fn map_status(status: SolverStatus) -> SolveStatus {
        match status {
            SolverStatus::Solved => SolveStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                SolveStatus::Infeasible
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => SolveStatus::MaxIterations,
            _ => SolveStatus::NumericalError,
        }
    }

    /// Fills the active set from the stored solution (see [`ACTIVE_DUAL_REL`]).
    fn mark_active(&mut self, qp: &DenseQp, rows: &[ConicRow]) {
        self.clear_active();
        let n = self.n;
        let mut px_max: f64 = 0.0;
        for i in 0..n {
            let px: f64 = (0..n).map(|j| qp.p[(i, j)] * self.x[j]).sum();
            px_max = px_max.max(px.abs());
        }
        let dual_scale = 1.0 + px_max.max(qp.q.amax());
        for row in rows {
            let (y, ax, side) = match row.origin {
                Origin::Bound(i) => (self.y_bounds[i], self.x[i], &mut self.active.bounds[i]),
                Origin::Row(r) => {
                    let ax: f64 = (0..n).map(|j| qp.a[(r, j)] * self.x[j]).sum();
                    (self.y_rows[r], ax, &mut self.active.rows[r])
                }
            };
            if row.equality {
                // Always active; the side is the sign of the multiplier.
                *side = if y < 0.0 { -1 } else { 1 };
                continue;
            }
            // The slack of this side: u - a'x (upper) or a'x - l (lower).
            let slack = row.rhs - row.sign * ax;
            let on_this_side = y * row.sign > ACTIVE_DUAL_REL * dual_scale;
            if on_this_side && slack <= ACTIVE_SLACK_REL * (1.0 + row.rhs.abs()) {
                *side = if row.sign > 0.0 { 1 } else { -1 };
            }
        }
    }
}

impl ClarabelSolver {
    /// Solution polishing (as OSQP does): guess the active sides from the interior-point
    /// solution (a side is active when its scaled multiplier exceeds its scaled slack),
    /// solve the equality-constrained KKT system `[P N; N' 0] [x; z] = [-q; b_A]` by LU
    /// (`N` holds the active normals `sign a`, so `P x + q + N z = 0`),
    /// and keep the result if it is feasible, has multipliers of the right sign and a
    /// smaller KKT residual. An interior point stops at a distance ~ mu / y from weakly
    /// active sides and ~ cond(P) tol from the optimum; the polished point does not.
    fn polish(&mut self, qp: &DenseQp, rows: &[ConicRow], kkt: &mut KktResidual) {
        let n = self.n;
        let px_max = (0..n)
            .map(|i| (0..n).map(|j| qp.p[(i, j)] * self.x[j]).sum::<f64>().abs())
            .fold(0.0, f64::max);
        let dual_scale = 1.0 + px_max.max(qp.q.amax());
        // Active sides: (normal a, sign, rhs) with sign * a'x = rhs on the side.
        let mut act: Vec<(Origin, f64, f64)> = Vec::new();
        for row in rows {
            let (y, ax) = match row.origin {
                Origin::Bound(i) => (self.y_bounds[i], self.x[i]),
                Origin::Row(r) => (
                    self.y_rows[r],
                    (0..n).map(|j| qp.a[(r, j)] * self.x[j]).sum(),
                ),
            };
            let slack = (row.rhs - row.sign * ax).max(0.0) / (1.0 + row.rhs.abs());
            if row.equality || (y * row.sign).max(0.0) / dual_scale > slack {
                act.push((row.origin, row.sign, row.rhs));
            }
        }
        // A few rounds of a primal-dual active-set correction: drop sides whose multiplier
        // has the wrong sign, add sides the polished point violates.
        for _ in 0..POLISH_ROUNDS {
            let k = act.len();
            if k > n {
                return;
            }
            let mut kk = nalgebra::DMatrix::<f64>::zeros(n + k, n + k);
            let mut rhs = nalgebra::DVector::<f64>::zeros(n + k);
            kk.view_mut((0, 0), (n, n)).copy_from(&qp.p);
            for i in 0..n {
                rhs[i] = -qp.q[i];
            }
            for (c, (origin, sign, b)) in act.iter().enumerate() {
                for j in 0..n {
                    let a = match origin {
                        Origin::Bound(i) => f64::from(u8::from(*i == j)),
                        Origin::Row(r) => qp.a[(*r, j)],
                    };
                    kk[(n + c, j)] = sign * a;
                    kk[(j, n + c)] = sign * a;
                }
                rhs[n + c] = *b;
            }
            let Some(sol) = kk.lu().solve(&rhs) else {
                return;
            };
            if !sol.iter().all(|v| v.is_finite()) {
                return;
            }
            let x: Vec<f64> = sol.rows(0, n).iter().copied().collect();
            let mut yb = vec![0.0; n];
            let mut yr = vec![0.0; self.m];
            // P x + q + sign a z = 0: z >= 0 is needed on inequality sides.
            let mut wrong_sign = Vec::new();
            for (c, (origin, sign, _)) in act.iter().enumerate() {
                let z = sol[n + c];
                let equality = rows.iter().any(|r| r.equality && r.origin == *origin);
                if !equality && z < -ACTIVE_DUAL_REL * dual_scale {
                    wrong_sign.push(c);
                }
                match origin {
                    Origin::Bound(i) => yb[*i] += sign * z,
                    Origin::Row(r) => yr[*r] += sign * z,
                }
            }
            let mut violated = Vec::new();
            for row in rows {
                let ax: f64 = match row.origin {
                    Origin::Bound(i) => x[i],
                    Origin::Row(r) => (0..n).map(|j| qp.a[(r, j)] * x[j]).sum(),
                };
                let in_set = act
                    .iter()
                    .any(|(o, sg, _)| *o == row.origin && *sg == row.sign);
                if !in_set && row.sign * ax - row.rhs > ACTIVE_SLACK_REL * (1.0 + row.rhs.abs()) {
                    violated.push((row.origin, row.sign, row.rhs));
                }
            }
            if wrong_sign.is_empty() && violated.is_empty() {
                let polished = qp.kkt_residual(&x, &yb, &yr);
                if polished.max() < kkt.max() {
                    self.x.copy_from_slice(&x);
                    self.y_bounds.copy_from_slice(&yb);
                    self.y_rows.copy_from_slice(&yr);
                    *kkt = polished;
                }
                return;
            }
            for c in wrong_sign.into_iter().rev() {
                act.remove(c);
            }
            act.extend(violated);
        }
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn solve(&mut self, qp: &DenseQp, _warm: Option<&ActiveSet>) -> SolveInfo {
        let started = Instant::now();
        if !self.dimensions_match(qp) {
            return self.refuse(started);
        }
        let data_finite =
            qp.p.iter()
                .chain(qp.q.iter())
                .chain(qp.a.iter())
                .all(|v| v.is_finite());
        let sides_not_nan = qp
            .lb
            .iter()
            .chain(qp.ub.iter())
            .chain(qp.l.iter())
            .chain(qp.u.iter())
            .all(|v| !v.is_nan());
        if !data_finite || !sides_not_nan {
            return self.refuse(started);
        }
        let n = self.n;

        // P_u: upper triangle of the symmetric part, column by column, exact zeros dropped.
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            for i in 0..=j {
                let v = 0.5 * (qp.p[(i, j)] + qp.p[(j, i)]);
                if v != 0.0 {
                    rowval.push(i);
                    nzval.push(v);
                }
            }
            colptr.push(nzval.len());
        }
        let p_u = CscMatrix::new(n, n, colptr, rowval, nzval);

        // A_c and b, in the row order of `rows` (row indices ascend within each column).
        let rows = Self::conic_rows(qp);
        let k = rows.len();
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            for (idx, row) in rows.iter().enumerate() {
                let coef = match row.origin {
                    Origin::Bound(i) => {
                        if i == j {
                            1.0
                        } else {
                            0.0
                        }
                    }
                    Origin::Row(r) => qp.a[(r, j)],
                };
                if coef != 0.0 {
                    rowval.push(idx);
                    nzval.push(row.sign * coef);
                }
            }
            colptr.push(nzval.len());
        }
        let a_c = CscMatrix::new(k, n, colptr, rowval, nzval);
        let b: Vec<f64> = rows.iter().map(|r| r.rhs).collect();
        let k_eq = rows.iter().filter(|r| r.equality).count();
        let mut cones = Vec::with_capacity(2);
        if k_eq > 0 {
            cones.push(SupportedConeT::ZeroConeT(k_eq));
        }
        if k > k_eq {
            cones.push(SupportedConeT::NonnegativeConeT(k - k_eq));
        }

        let q: Vec<f64> = qp.q.iter().copied().collect();
        // Clarabel 0.11 can cycle to its iteration limit on small, well-conditioned QPs when
        // it equilibrates (upstream issue oxfordcontrol/Clarabel.rs#217): retry without.
        let mut iterations = 0;
        let mut solver = None;
        for equilibrate in [true, false] {
            let settings = DefaultSettings {
                verbose: false,
                max_iter: MAX_ITER,
                tol_gap_abs: GAP_TOL,
                tol_gap_rel: GAP_TOL,
                tol_feas: FEAS_TOL,
                equilibrate_enable: equilibrate,
                ..DefaultSettings::default()
            };
            let mut sv = match DefaultSolver::new(&p_u, &q, &a_c, &b, &cones, settings) {
                Ok(s) => s,
                Err(_) => return self.refuse(started),
            };
            sv.solve();
            iterations += sv.solution.iterations as usize;
            let st = Self::map_status(sv.solution.status);
            solver = Some(sv);
            if matches!(st, SolveStatus::Solved | SolveStatus::Infeasible) {
                break;
            }
        }
        let solver = solver.expect("the loop runs at least once");
        let sol = &solver.solution;
        let status = Self::map_status(sol.status);

        self.x.copy_from_slice(&sol.x);
        self.y_bounds.fill(0.0);
        self.y_rows.fill(0.0);
        for (row, z) in rows.iter().zip(&sol.z) {
            let y = row.sign * z;
            match row.origin {
                Origin::Bound(i) => self.y_bounds[i] += y,
                Origin::Row(r) => self.y_rows[r] += y,
            }
        }
        let mut kkt = qp.kkt_residual(&self.x, &self.y_bounds, &self.y_rows);
        if status == SolveStatus::Solved {
            self.polish(qp, &rows, &mut kkt);
            self.mark_active(qp, &rows);
        } else {
            self.clear_active();
        }

        SolveInfo {
            status,
            iterations,
            objective: qp.objective(&self.x),
            kkt,
            solve_time: started.elapsed(),
        }
    }

    fn x(&self) -> &[f64] {
        &self.x
    }

    fn y_bounds(&self) -> &[f64] {
        &self.y_bounds
    }

    fn y_rows(&self) -> &[f64] {
        &self.y_rows
    }

    fn active_set(&self, out: &mut ActiveSet) {
        out.bounds.clone_from(&self.active.bounds);
        out.rows.clone_from(&self.active.rows);
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::{DMatrix, DVector};

    use super::*;

    /// Solution and multiplier accuracy against the closed-form values. Clarabel stops at
    /// a relative gap and feasibility of `GAP_TOL = 1e-10`; on these O(1) problems the
    /// primal-dual iterate is then within about `1e-9` of the optimum, so `1e-7` leaves
    /// two orders of margin without hiding a wrong sign or a missing constraint.
    const SOL_TOL: f64 = 1e-7;

    /// Bound on the relative KKT residual reported for a `Solved` problem: a little
    /// above Clarabel's own stopping tolerance, which is measured in its scaled space.
    const KKT_TOL: f64 = 1e-8;

    fn assert_close(got: &[f64], want: &[f64], tol: f64, what: &str) {
        assert_eq!(got.len(), want.len(), "{what}: length");
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            assert!((g - w).abs() <= tol, "{what}[{i}]: got {g}, want {w}");
        }
    }

    fn solve(qp: &DenseQp) -> (ClarabelSolver, SolveInfo) {
        let mut s = ClarabelSolver::new(qp.n(), qp.m());
        let info = s.solve(qp, None);
        (s, info)
    }

    /// `P = [[4, 1], [1, 2]]`, `q = [1, 1]`, no constraints: `x* = -P^{-1} q` with
    /// `P^{-1} = [[2, -1], [-1, 4]] / 7`, so `x* = (-1/7, -3/7)` and
    /// `f* = -q'P^{-1}q / 2 = -2/7`.
    #[test]
    fn unconstrained_matches_closed_form() {
        let mut qp = DenseQp::zeros(2, 0);
        qp.p = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 2.0]);
        qp.q = DVector::from_vec(vec![1.0, 1.0]);
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[-1.0 / 7.0, -3.0 / 7.0], SOL_TOL, "x");
        assert!((info.objective + 2.0 / 7.0).abs() <= SOL_TOL);
        assert!(info.kkt.max() <= KKT_TOL, "{:?}", info.kkt);
    }

    /// `min (x1 - 1)^2 + (x2 - 2)^2` (`P = 2I`, `q = (-2, -4)`) with `x1 <= 0.5`,
    /// `x2 >= 3` and an inactive `x1 >= -10`: the optimum is the corner `(0.5, 3)`.
    /// Stationarity `2 x + q + y = 0` gives `y1 = 2 - 1 = 1` (upper side, positive) and
    /// `y2 = 4 - 6 = -2` (lower side, negative); `f* = 1.25 - 5 = -3.75`.
    #[test]
    fn active_bounds_have_the_right_multipliers() {
        let mut qp = DenseQp::zeros(2, 0);
        qp.p = DMatrix::from_diagonal_element(2, 2, 2.0);
        qp.q = DVector::from_vec(vec![-2.0, -4.0]);
        qp.ub[0] = 0.5;
        qp.lb[0] = -10.0;
        qp.lb[1] = 3.0;
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[0.5, 3.0], SOL_TOL, "x");
        assert_close(s.y_bounds(), &[1.0, -2.0], SOL_TOL, "y_bounds");
        assert!((info.objective + 3.75).abs() <= SOL_TOL);
        assert!(info.kkt.max() <= KKT_TOL, "{:?}", info.kkt);
        let mut act = ActiveSet::default();
        s.active_set(&mut act);
        assert_eq!(act.bounds, vec![1, -1]);
        assert!(act.rows.is_empty());
    }

    /// `min |x - (2, 2)|^2 / 2` with `0 <= x1 + x2 <= 1`: the projection of `(2, 2)` onto
    /// the half-plane is `(0.5, 0.5)`; stationarity `x - (2, 2) + (1, 1) y = 0` gives
    /// `y = 1.5` on the upper side; `f* = 0.25 - 2 = -1.75`.
    #[test]
    fn active_upper_row() {
        let mut qp = DenseQp::zeros(2, 1);
        qp.p = DMatrix::identity(2, 2);
        qp.q = DVector::from_vec(vec![-2.0, -2.0]);
        qp.a = DMatrix::from_row_slice(1, 2, &[1.0, 1.0]);
        qp.l[0] = 0.0;
        qp.u[0] = 1.0;
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[0.5, 0.5], SOL_TOL, "x");
        assert_close(s.y_rows(), &[1.5], SOL_TOL, "y_rows");
        assert_close(s.y_bounds(), &[0.0, 0.0], SOL_TOL, "y_bounds");
        assert!((info.objective + 1.75).abs() <= SOL_TOL);
        let mut act = ActiveSet::default();
        s.active_set(&mut act);
        assert_eq!(act.rows, vec![1]);
        assert_eq!(act.bounds, vec![0, 0]);
    }

    /// `min |x|^2 / 2` with `x1 + 2 x2 >= 5`: the closest point of the line to the origin
    /// is `5 a / |a|^2 = (1, 2)`; stationarity `x + a y = 0` gives `y = -1` (lower
    /// side); `f* = 5/2`.
    #[test]
    fn active_lower_row() {
        let mut qp = DenseQp::zeros(2, 1);
        qp.p = DMatrix::identity(2, 2);
        qp.a = DMatrix::from_row_slice(1, 2, &[1.0, 2.0]);
        qp.l[0] = 5.0;
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[1.0, 2.0], SOL_TOL, "x");
        assert_close(s.y_rows(), &[-1.0], SOL_TOL, "y_rows");
        assert!((info.objective - 2.5).abs() <= SOL_TOL);
        let mut act = ActiveSet::default();
        s.active_set(&mut act);
        assert_eq!(act.rows, vec![-1]);
    }

    /// `lb = ub` fixes a variable (one zero-cone row): `min |x|^2 / 2 - x2` with `x1 = 1`
    /// gives `x = (1, 1)` and `y1 = -x1 = -1`, reported as the lower side.
    #[test]
    fn fixed_variable_is_an_equality() {
        let mut qp = DenseQp::zeros(2, 0);
        qp.p = DMatrix::identity(2, 2);
        qp.q = DVector::from_vec(vec![0.0, -1.0]);
        qp.lb[0] = 1.0;
        qp.ub[0] = 1.0;
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[1.0, 1.0], SOL_TOL, "x");
        assert_close(s.y_bounds(), &[-1.0, 0.0], SOL_TOL, "y_bounds");
        let mut act = ActiveSet::default();
        s.active_set(&mut act);
        assert_eq!(act.bounds, vec![-1, 0]);
    }

    /// Sides at or beyond `INF_BOUND` are dropped: `x <= 1e30` must not bind.
    #[test]
    fn infinite_sides_are_skipped() {
        let mut qp = DenseQp::zeros(1, 1);
        qp.p = DMatrix::from_element(1, 1, 1.0);
        qp.q = DVector::from_element(1, -3.0);
        qp.ub[0] = INF_BOUND;
        qp.lb[0] = -INF_BOUND;
        qp.a = DMatrix::from_element(1, 1, 1.0);
        qp.u[0] = 2.0 * INF_BOUND;
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[3.0], SOL_TOL, "x");
    }

    /// `x <= 0` and `x >= 1` as two general rows admit no point.
    #[test]
    fn contradictory_rows_are_infeasible() {
        let mut qp = DenseQp::zeros(1, 2);
        qp.p = DMatrix::from_element(1, 1, 1.0);
        qp.a = DMatrix::from_element(2, 1, 1.0);
        qp.u[0] = 0.0;
        qp.l[1] = 1.0;
        let (mut s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::Infeasible);
        let mut act = ActiveSet::default();
        s.active_set(&mut act);
        assert_eq!(act.rows, vec![0, 0]);

        // The same solver then solves a feasible problem: nothing carries over.
        // `min (x - 2)^2 / 2` with `x <= 1` and `x >= 0`: x = 1, y = 1 on row 0.
        qp.q[0] = -2.0;
        qp.u[0] = 1.0;
        qp.l[1] = 0.0;
        let info = s.solve(&qp, None);
        assert_eq!(info.status, SolveStatus::Solved);
        assert_close(s.x(), &[1.0], SOL_TOL, "x");
        assert_close(s.y_rows(), &[1.0, 0.0], SOL_TOL, "y_rows");
        s.active_set(&mut act);
        assert_eq!(act.rows, vec![1, 0]);
    }

    #[test]
    fn nan_input_is_a_numerical_error() {
        let mut qp = DenseQp::zeros(2, 0);
        qp.p = DMatrix::identity(2, 2);
        qp.q[1] = f64::NAN;
        let (s, info) = solve(&qp);
        assert_eq!(info.status, SolveStatus::NumericalError);
        assert!(s.x().iter().all(|v| v.is_nan()));

        let mut qp = DenseQp::zeros(2, 0);
        qp.p = DMatrix::identity(2, 2);
        qp.lb[0] = f64::NAN;
        assert_eq!(solve(&qp).1.status, SolveStatus::NumericalError);
    }

    #[test]
    fn dimension_mismatch_is_a_numerical_error() {
        let mut qp = DenseQp::zeros(3, 1);
        qp.p = DMatrix::identity(3, 3);
        let mut s = ClarabelSolver::new(2, 1);
        let info = s.solve(&qp, None);
        assert_eq!(info.status, SolveStatus::NumericalError);
        assert!(info.objective.is_nan());

        // Internally inconsistent problem: q shorter than P.
        let mut qp = DenseQp::zeros(2, 0);
        qp.p = DMatrix::identity(3, 3);
        let mut s = ClarabelSolver::new(2, 0);
        assert_eq!(s.solve(&qp, None).status, SolveStatus::NumericalError);
    }

    #[test]
    fn status_mapping() {
        use SolverStatus as C;
        assert_eq!(ClarabelSolver::map_status(C::Solved), SolveStatus::Solved);
        assert_eq!(
            ClarabelSolver::map_status(C::AlmostSolved),
            SolveStatus::NumericalError
        );
        for st in [C::PrimalInfeasible, C::AlmostPrimalInfeasible] {
            assert_eq!(ClarabelSolver::map_status(st), SolveStatus::Infeasible);
        }
        for st in [C::MaxIterations, C::MaxTime] {
            assert_eq!(ClarabelSolver::map_status(st), SolveStatus::MaxIterations);
        }
        for st in [
            C::DualInfeasible,
            C::NumericalError,
            C::InsufficientProgress,
        ] {
            assert_eq!(ClarabelSolver::map_status(st), SolveStatus::NumericalError);
        }
    }
}
