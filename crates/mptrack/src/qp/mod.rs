//! Dense strictly convex quadratic programs and the solver seam.
//!
//! ```text
//! minimize    1/2 x' P x + q' x
//! subject to  lb <= x <= ub          (simple bounds, n)
//!             l  <= A x <= u         (general rows, m)
//! ```
//!
//! `P` is symmetric positive definite (strict convexity, Proposition 1 of the paper); a
//! missing side is `±INFINITY` (written `±1e30` in files). The condensed trajectory
//! optimization of eqs. 5-8 has `P = 2H`, `q = 2F`. Nothing here knows about vehicles.
//!
//! Backends implement [`QpSolver`]: [`gi::GoldfarbIdnani`] (ours, allocation-free after
//! setup) and, with the cargo feature `clarabel`, `clarabel::ClarabelSolver` (the
//! independent reference backend). `GoldfarbIdnani<riccati::RiccatiHessian>` is the same
//! active-set method on the structured factorisation of the condensed Hessian, which the
//! trajectory optimizer factors from its stages (`optimizer.solver = "riccati"`).

#[cfg(feature = "clarabel")]
pub mod clarabel;
pub mod condense;
pub mod gi;
pub mod hessian;
pub mod riccati;
mod triangular;

use std::time::Duration;

use nalgebra::{DMatrix, DVector};

/// Bounds at or beyond this magnitude are treated as missing (infinite).
pub const INF_BOUND: f64 = 1e30;

/// A dense QP with simple bounds and general two-sided rows.
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQp {
    /// `P`, n×n symmetric positive definite (full storage).
    pub p: DMatrix<f64>,
    /// `q`, n.
    pub q: DVector<f64>,
    /// Lower bounds on x, n (`-INFINITY` for none).
    pub lb: DVector<f64>,
    /// Upper bounds on x, n (`INFINITY` for none).
    pub ub: DVector<f64>,
    /// General constraint rows `A`, m×n.
    pub a: DMatrix<f64>,
    /// Lower sides of the rows, m.
    pub l: DVector<f64>,
    /// Upper sides of the rows, m.
    pub u: DVector<f64>,
}

impl DenseQp {
    /// An all-zero problem with `n` unbounded variables and `m` free rows.
    pub fn zeros(n: usize, m: usize) -> Self {
        Self {
            p: DMatrix::zeros(n, n),
            q: DVector::zeros(n),
            lb: DVector::from_element(n, f64::NEG_INFINITY),
            ub: DVector::from_element(n, f64::INFINITY),
            a: DMatrix::zeros(m, n),
            l: DVector::from_element(m, f64::NEG_INFINITY),
            u: DVector::from_element(m, f64::INFINITY),
        }
    }

    /// Number of variables `n`.
    pub fn n(&self) -> usize {
        self.q.len()
    }

    /// Number of general rows `m`.
    pub fn m(&self) -> usize {
        self.l.len()
    }

    /// Number of finite one-sided inequalities (bounds and row sides).
    pub fn inequalities(&self) -> usize {
        let fin = |v: &DVector<f64>| v.iter().filter(|x| x.abs() < INF_BOUND).count();
        fin(&self.lb) + fin(&self.ub) + fin(&self.l) + fin(&self.u)
    }

    /// The objective `1/2 x'Px + q'x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let n = self.n();
        let mut f = 0.0;
        for j in 0..n {
            let col = self.p.column(j);
            let mut px = 0.0;
            for i in 0..n {
                px += col[i] * x[i];
            }
            f += x[j] * (0.5 * px + self.q[j]);
        }
        f
    }

    /// Largest violation of any bound or row side at `x` (0 when feasible).
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        let mut v: f64 = 0.0;
        for i in 0..self.n() {
            v = v.max(self.lb[i] - x[i]).max(x[i] - self.ub[i]);
        }
        for r in 0..self.m() {
            let ax: f64 = (0..self.n()).map(|j| self.a[(r, j)] * x[j]).sum();
            v = v.max(self.l[r] - ax).max(ax - self.u[r]);
        }
        v
    }

    /// Relative KKT residual of a primal-dual pair. `y_bounds` (n) and `y_rows` (m) are
    /// the multipliers in the sign convention `P x + q + y_bounds + A' y_rows = 0`, with
    /// `y > 0` on an active upper side and `y < 0` on an active lower side.
    ///
    /// Returns the largest of: stationarity `|P x + q + y_b + A'y_r|_inf / (1 + max(|P x|_inf,
    /// |q|_inf))`, primal violation `/ (1 + |x|_inf)`, and the complementarity and dual-sign
    /// residuals (a multiplier on an inactive side times its slack, scaled like stationarity).
    pub fn kkt_residual(&self, x: &[f64], y_bounds: &[f64], y_rows: &[f64]) -> KktResidual {
        let mut work_n = vec![0.0; self.n()];
        let mut work_m = vec![0.0; self.m()];
        self.kkt_residual_into(x, y_bounds, y_rows, &mut work_n, &mut work_m)
            .0
    }

    /// [`DenseQp::kkt_residual`] without allocating, together with the objective
    /// `1/2 x'Px + q'x` (they share the product `Px`); `work_n` and `work_m` are scratch
    /// of length n and m.
    pub(crate) fn kkt_residual_into(
        &self,
        x: &[f64],
        y_bounds: &[f64],
        y_rows: &[f64],
        work_n: &mut [f64],
        work_m: &mut [f64],
    ) -> (KktResidual, f64) {
        // work_n = P x
        mat_vec(self.p.as_slice(), self.n(), x, work_n);
        self.kkt_residual_px_into(x, y_bounds, y_rows, work_n, work_m)
    }

    /// [`DenseQp::kkt_residual_into`] with the product `P x` given in `work_n` on entry
    /// (from a Hessian operator that does not form `P`: `hessian::HessianOperator`); `self.p`
    /// is not read.
    pub(crate) fn kkt_residual_px_into(
        &self,
        x: &[f64],
        y_bounds: &[f64],
        y_rows: &[f64],
        work_n: &mut [f64],
        work_m: &mut [f64],
    ) -> (KktResidual, f64) {
        let n = self.n();
        let m = self.m();
        let px_max = work_n.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let mut objective = 0.0;
        for i in 0..n {
            objective += x[i] * (0.5 * work_n[i] + self.q[i]);
        }
        for i in 0..n {
            work_n[i] += self.q[i] + y_bounds[i];
        }
        work_m.fill(0.0);
        for j in 0..n {
            let col = self.a.column(j);
            let mut s = 0.0;
            for r in 0..m {
                work_m[r] += col[r] * x[j];
                s += col[r] * y_rows[r];
            }
            work_n[j] += s;
        }
        let scale_d = 1.0 + px_max.max(self.q.amax());
        let x_max = x.iter().fold(0.0f64, |a, b| a.max(b.abs()));
        let dual = work_n.iter().fold(0.0f64, |a, b| a.max(b.abs())) / scale_d;
        let mut viol: f64 = 0.0;
        let mut comp: f64 = 0.0;
        let mut one = |y: f64, val: f64, lo: f64, hi: f64| {
            viol = viol.max(lo - val).max(val - hi);
            let c = if y > 0.0 {
                if hi < INF_BOUND {
                    y * (hi - val).abs()
                } else {
                    y * scale_d
                }
            } else if y < 0.0 {
                if lo > -INF_BOUND {
                    -y * (val - lo).abs()
                } else {
                    -y * scale_d
                }
            } else {
                0.0
            };
            comp = comp.max(c);
        };
        for i in 0..n {
            one(y_bounds[i], x[i], self.lb[i], self.ub[i]);
        }
        for r in 0..m {
            one(y_rows[r], work_m[r], self.l[r], self.u[r]);
        }
        (
            KktResidual {
                primal: viol / (1.0 + x_max),
                dual,
                complementarity: comp / (scale_d * (1.0 + x_max)),
            },
            objective,
        )
    }
}

/// `out = M x` for the column-major n×n `m` (column axpys, [`crate::kernels`] at the
/// current [`crate::kernels::level`]; the same operations at every level): the product
/// `P x` of the KKT residual and of [`hessian::DenseCholesky`].
pub(crate) fn mat_vec(m: &[f64], n: usize, x: &[f64], out: &mut [f64]) {
    crate::kernels::mat_vec(crate::kernels::level(), m, n, x, out)
}

/// The parts of the relative KKT residual (see [`DenseQp::kkt_residual`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct KktResidual {
    /// Scaled largest constraint violation.
    pub primal: f64,
    /// Scaled stationarity residual.
    pub dual: f64,
    /// Scaled complementarity residual.
    pub complementarity: f64,
}

impl KktResidual {
    /// The largest part; NaN if any part is NaN (`f64::max` would drop it, and a NaN
    /// residual must never pass a tolerance test: fuzz finding 13).
    pub fn max(&self) -> f64 {
        let parts = [self.primal, self.dual, self.complementarity];
        if parts.iter().any(|v| v.is_nan()) {
            return f64::NAN;
        }
        parts.iter().fold(0.0f64, |a, &b| a.max(b))
    }
}

/// Outcome of a solve.
#[non_exhaustive]
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SolveStatus {
    /// The unique optimum was found to the solver's tolerance.
    Solved,
    /// The iteration limit was reached first; the iterate is not optimal.
    MaxIterations,
    /// The constraints admit no point (a certificate was found).
    Infeasible,
    /// Factorization or step failure (for example a Hessian that is not positive definite).
    #[default]
    NumericalError,
}

impl SolveStatus {
    /// Lower-case name, as written in files.
    pub fn as_str(&self) -> &'static str {
        match self {
            SolveStatus::Solved => "solved",
            SolveStatus::MaxIterations => "max_iterations",
            SolveStatus::Infeasible => "infeasible",
            SolveStatus::NumericalError => "numerical_error",
        }
    }
}

/// Report of a solve.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SolveInfo {
    /// Outcome.
    pub status: SolveStatus,
    /// Iterations (active-set changes for our solver, interior-point iterations for Clarabel).
    pub iterations: usize,
    /// Objective `1/2 x'Px + q'x` at the returned point.
    pub objective: f64,
    /// Relative KKT residual at the returned point.
    pub kkt: KktResidual,
    /// Wall-clock time of the solve.
    pub solve_time: Duration,
}

/// A warm start: the active set of a previous solution.
///
/// Entry `i` (bounds first, then rows) is `-1` for an active lower side, `+1` for an
/// active upper side, `0` for inactive.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct ActiveSet {
    /// Side of each bound, n.
    pub bounds: Vec<i8>,
    /// Side of each row, m.
    pub rows: Vec<i8>,
}

/// A dense QP solver.
///
/// # Memory
/// Implementations document whether `solve` allocates; ours does not after `new`.
pub trait QpSolver: Send {
    /// A short name (`own`, `clarabel`, `riccati`).
    fn name(&self) -> &'static str;
    /// Solves `qp`. `warm` is an optional active-set guess; a solver may ignore it.
    /// The problem's dimensions must equal the ones the solver was created for.
    fn solve(&mut self, qp: &DenseQp, warm: Option<&ActiveSet>) -> SolveInfo;
    /// Primal solution of the last solve, n.
    fn x(&self) -> &[f64];
    /// Multipliers of the bounds (sign convention of [`DenseQp::kkt_residual`]), n.
    fn y_bounds(&self) -> &[f64];
    /// Multipliers of the rows, m.
    fn y_rows(&self) -> &[f64];
    /// Active set of the last solution.
    fn active_set(&self, out: &mut ActiveSet);
}

/// Which backend to use.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SolverKind {
    /// Our dual active-set solver ([`gi::GoldfarbIdnani`]) on the dense condensed QP.
    Own,
    /// Clarabel's interior-point method (`clarabel::ClarabelSolver`; needs the cargo
    /// feature `clarabel`, see [`SolverKind::available`]).
    Clarabel,
    /// Our dual active-set solver on the Riccati factorisation of the condensed Hessian
    /// ([`riccati::RiccatiHessian`]): `P` is not formed. Only the trajectory optimizer,
    /// which has the stages, builds it; on a bare [`DenseQp`] ([`SolverKind::build`]) it is
    /// the dense [`SolverKind::Own`]. The default: the same answers as `Own` (to rounding),
    /// about half its time at N = 50 and O(N) instead of O(N^3) (docs/performance.md).
    #[default]
    Riccati,
}

impl SolverKind {
    /// Whether this build has the backend (Clarabel needs the feature `clarabel`).
    pub fn available(self) -> bool {
        match self {
            SolverKind::Own | SolverKind::Riccati => true,
            SolverKind::Clarabel => cfg!(feature = "clarabel"),
        }
    }

    /// A solver of this kind for problems with `n` variables and `m` rows. A backend this
    /// build lacks ([`SolverKind::available`], checked by `OptimizerSettings::validate`)
    /// gives our solver, and so does `Riccati`, which needs the stages of a trajectory
    /// optimization (the optimizer builds it itself).
    pub fn build(self, n: usize, m: usize) -> Box<dyn QpSolver> {
        match self {
            SolverKind::Own | SolverKind::Riccati => Box::new(gi::GoldfarbIdnani::new(n, m)),
            #[cfg(feature = "clarabel")]
            SolverKind::Clarabel => Box::new(clarabel::ClarabelSolver::new(n, m)),
            #[cfg(not(feature = "clarabel"))]
            SolverKind::Clarabel => Box::new(gi::GoldfarbIdnani::new(n, m)),
        }
    }

    /// Lower-case name.
    pub fn as_str(self) -> &'static str {
        match self {
            SolverKind::Own => "own",
            SolverKind::Clarabel => "clarabel",
            SolverKind::Riccati => "riccati",
        }
    }
}
