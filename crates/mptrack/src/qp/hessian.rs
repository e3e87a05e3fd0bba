//! The Hessian `P` of a dense QP as the Goldfarb-Idnani method uses it
//! ([`super::gi::GoldfarbIdnani`]): `P^{-1} b` (range-space form) and `P x`, behind the
//! [`HessianOperator`] trait, with the dense implementation [`DenseCholesky`] (the Cholesky
//! factor `P = L L'` of `qp.p`, blocked and vectorised in [`crate::kernels`]). The other
//! implementation, `super::riccati::RiccatiHessian`, factors the condensed Hessian from
//! its stages without forming `qp.p`.
//!
//! # Memory
//! [`DenseCholesky::new`] allocates; [`DenseCholesky::factor`] and
//! [`HessianOperator::solve_in_place`] allocate nothing.

use nalgebra::DMatrix;

use super::DenseQp;

/// Factorisation failure of `P` at the given pivot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NotPositiveDefinite {
    /// Index of the failing pivot.
    pub pivot: usize,
    /// Its value (`<= tol`).
    pub value: f64,
}

/// In-place lower Cholesky factor of the symmetric matrix `m` (lower triangle read,
/// lower triangle overwritten with `L`, upper triangle left untouched). Fails on a pivot
/// below `rel_tol * max_diag`.
pub fn cholesky_in_place(m: &mut DMatrix<f64>, rel_tol: f64) -> Result<(), NotPositiveDefinite> {
    let n = m.nrows();
    let mut max_diag: f64 = 0.0;
    for i in 0..n {
        max_diag = max_diag.max(m[(i, i)].abs());
    }
    let tol = rel_tol * max_diag.max(f64::MIN_POSITIVE);
    // Left-looking, blocked by four columns, vectorised where the CPU allows
    // (`crate::kernels`).
    let level = crate::kernels::level();
    crate::kernels::cholesky_lower(level, m.as_mut_slice(), n, tol).map_err(|p| {
        NotPositiveDefinite {
            pivot: p.index,
            value: p.value,
        }
    })
}

/// Checks that `p` is positive definite (allocates a copy). The relative pivot tolerance
/// `1e-13` flags matrices whose condition number exceeds ~1e13.
pub(crate) fn check_positive_definite(p: &DMatrix<f64>) -> Result<(), NotPositiveDefinite> {
    let mut m = p.clone();
    cholesky_in_place(&mut m, 1e-13)
}

/// Relative pivot tolerance used by the solver's factorisation.
const CHOL_REL_TOL: f64 = 1e-13;

/// The dense Cholesky factor `P = L L'` with the two triangular solves of the solver, for
/// callers that need `P^{-1} b` outside a solve (benchmarks, `qp::riccati` comparisons).
///
/// # Memory
/// [`DenseCholesky::new`] allocates; `factor` and `solve_in_place` allocate nothing.
#[derive(Debug, Clone, Default)]
pub struct DenseCholesky {
    /// `L` (lower triangle), n×n.
    l: DMatrix<f64>,
    /// `1 / L[i, i]`, n.
    inv_diag: Vec<f64>,
}

impl DenseCholesky {
    /// Storage for an n×n factor.
    pub fn new(n: usize) -> Self {
        Self {
            l: DMatrix::zeros(n, n),
            inv_diag: vec![0.0; n],
        }
    }

    /// Factorises `p` (n×n, lower triangle read) with the solver's pivot tolerance.
    pub fn factor(&mut self, p: &DMatrix<f64>) -> Result<(), NotPositiveDefinite> {
        self.l.copy_from(p);
        cholesky_in_place(&mut self.l, CHOL_REL_TOL)?;
        for (i, d) in self.inv_diag.iter_mut().enumerate() {
            *d = 1.0 / self.l[(i, i)];
        }
        Ok(())
    }

    /// `b <- P^{-1} b` for `b` zero before index `start` (a unit vector `e_start`, say):
    /// the forward solve skips those rows.
    pub fn solve_in_place(&self, b: &mut [f64], start: usize) {
        // L y = b, then L' x = y (`crate::kernels`).
        let (level, n) = (crate::kernels::level(), self.l.nrows());
        let l = self.l.as_slice();
        crate::kernels::forward_solve(level, l, n, &self.inv_diag, b, start);
        crate::kernels::backward_solve(level, l, n, &self.inv_diag, b);
    }
}

/// The Hessian `P` as the method uses it: `P^{-1} b` and `P x` (range-space form).
pub trait HessianOperator {
    /// Short name of the backend that uses it (`own`, `riccati`).
    fn name(&self) -> &'static str;
    /// Number of variables `n`.
    fn n(&self) -> usize;
    /// Readies `P^{-1}` for a solve of `qp`: [`DenseCholesky`] factorises `qp.p`; an
    /// operator factorised before the solve only reports whether that succeeded.
    fn prepare(&mut self, qp: &DenseQp) -> Result<(), NotPositiveDefinite>;
    /// `b <- P^{-1} b` for `b` zero before index `start` (n). Only after a successful
    /// [`HessianOperator::prepare`].
    fn solve_in_place(&mut self, b: &mut [f64], start: usize);
    /// `out = P x` (n each).
    fn mul(&mut self, qp: &DenseQp, x: &[f64], out: &mut [f64]);
    /// `max_i |P_ii|` (asked for only when a multiplier grows large: an operator may
    /// compute it on demand).
    fn max_diag(&mut self, qp: &DenseQp) -> f64;
}

impl HessianOperator for DenseCholesky {
    fn name(&self) -> &'static str {
        "own"
    }

    fn n(&self) -> usize {
        self.inv_diag.len()
    }

    fn prepare(&mut self, qp: &DenseQp) -> Result<(), NotPositiveDefinite> {
        self.factor(&qp.p)
    }

    fn solve_in_place(&mut self, b: &mut [f64], start: usize) {
        DenseCholesky::solve_in_place(self, b, start)
    }

    fn mul(&mut self, qp: &DenseQp, x: &[f64], out: &mut [f64]) {
        super::mat_vec(qp.p.as_slice(), qp.n(), x, out)
    }

    fn max_diag(&mut self, qp: &DenseQp) -> f64 {
        (0..qp.n()).fold(0.0f64, |a, i| a.max(qp.p[(i, i)].abs()))
    }
}
