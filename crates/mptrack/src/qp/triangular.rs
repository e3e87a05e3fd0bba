//! Triangular solves with the leading `q×q` block of a lower-triangular factor `L` held in
//! a larger matrix (the Schur factor `L_S` of [`super::gi`], `q` the active-set size):
//! `L y = b` by columns and `L' x = y` by rows, in place, `b` of length `q`. The dense
//! Cholesky factor of the Hessian has its own, vectorised solves in [`crate::kernels`].
//!
//! # Memory
//! Both solves allocate nothing.

use nalgebra::DMatrix;

/// `b <- L^{-1} b` with the leading `b.len()` block of the lower triangle of `l`
/// (column-oriented forward substitution).
pub(crate) fn lower_solve(l: &DMatrix<f64>, b: &mut [f64]) {
    let q = b.len();
    for j in 0..q {
        let yj = b[j] / l[(j, j)];
        b[j] = yj;
        for i in j + 1..q {
            b[i] -= yj * l[(i, j)];
        }
    }
}

/// `b <- L'^{-1} b` with the leading `b.len()` block of the lower triangle of `l`
/// (row-oriented backward substitution on `L'`, reading `L` by columns).
pub(crate) fn lower_transpose_solve(l: &DMatrix<f64>, b: &mut [f64]) {
    let q = b.len();
    for i in (0..q).rev() {
        let mut s = b[i];
        for k in i + 1..q {
            s -= l[(k, i)] * b[k];
        }
        b[i] = s / l[(i, i)];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Solves with a small factor whose entries are integers, against `L L' x = b` formed
    /// by hand: every product and sum is exact in binary floating point but the divisions,
    /// so the residual is a few ulps of `b`.
    #[test]
    fn both_solves_invert_l_l_transpose_on_the_leading_block() {
        // 3×3 leading block of a 4×4 storage; the last row and column must not be read.
        #[rustfmt::skip]
        let rows = [
            2.0, 0.0, 0.0, 0.0,
            1.0, 3.0, 0.0, 0.0,
            -1.0, 2.0, 4.0, 0.0,
            f64::NAN, f64::NAN, f64::NAN, f64::NAN,
        ];
        let l = DMatrix::from_row_slice(4, 4, &rows);
        let x = [1.0, -2.0, 0.5];
        let lt_x: Vec<f64> = (0..3)
            .map(|i| (i..3).map(|k| l[(k, i)] * x[k]).sum())
            .collect();
        let mut b: Vec<f64> = (0..3)
            .map(|i| (0..=i).map(|k| l[(i, k)] * lt_x[k]).sum())
            .collect();
        lower_solve(&l, &mut b);
        for (yi, want) in b.iter().zip(&lt_x) {
            assert!((yi - want).abs() <= 8.0 * f64::EPSILON * want.abs().max(1.0));
        }
        lower_transpose_solve(&l, &mut b);
        for (xi, want) in b.iter().zip(&x) {
            assert!((xi - want).abs() <= 16.0 * f64::EPSILON * want.abs().max(1.0));
        }
    }
}
