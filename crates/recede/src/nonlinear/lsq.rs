//! Dense least squares `min ||M z - b||` by Householder QR in a
//! preallocated workspace (the unconstrained solve, 7.51 / B.28 / B.32).
//!
//! `M` changes every control step in nonlinear MPC, so the factorisation is
//! redone each time; it never forms `M'M`. A numerically rank-deficient `M`
//! (possible only with a singular `R`) falls back to the SVD pseudoinverse,
//! the minimum-norm solution of (3.35-3.40) (that fallback allocates).

use crate::error::Result;
use crate::linalg::pinv_of;
use nalgebra::{DMatrix, DVector};

/// Workspace of [`LeastSquares::solve`] for a fixed shape.
#[derive(Debug, Clone)]
pub(crate) struct LeastSquares {
    qr: DMatrix<f64>,
    rhs: DVector<f64>,
    diag: DVector<f64>,
}

impl LeastSquares {
    /// Workspace for `rows x cols` problems (`rows >= cols`).
    pub(crate) fn new(rows: usize, cols: usize) -> Self {
        LeastSquares {
            qr: DMatrix::zeros(rows, cols),
            rhs: DVector::zeros(rows),
            diag: DVector::zeros(cols),
        }
    }

    /// Writes the least-squares solution of `m z = b` into `z`.
    ///
    /// # Errors
    /// [`crate::MpcError::Numerical`] if the SVD fallback fails.
    pub(crate) fn solve(
        &mut self,
        m: &DMatrix<f64>,
        b: &DVector<f64>,
        z: &mut DVector<f64>,
    ) -> Result<()> {
        let (rows, cols) = m.shape();
        self.qr.copy_from(m);
        self.rhs.copy_from(b);
        let a = &mut self.qr;
        // Householder: column k is reflected onto -sign(a_kk)·||a_k:|| e_k.
        for k in 0..cols {
            let norm = a.view((k, k), (rows - k, 1)).norm();
            if norm == 0.0 {
                self.diag[k] = 0.0;
                continue;
            }
            let alpha = if a[(k, k)] > 0.0 { -norm } else { norm };
            // v = a_k: - alpha e_k, stored in place; v'v = 2 norm (norm + |a_kk|).
            a[(k, k)] -= alpha;
            let vtv = a.view((k, k), (rows - k, 1)).norm_squared();
            for j in k + 1..cols {
                let mut s = 0.0;
                for i in k..rows {
                    s += a[(i, k)] * a[(i, j)];
                }
                let f = 2.0 * s / vtv;
                for i in k..rows {
                    a[(i, j)] -= f * a[(i, k)];
                }
            }
            let mut s = 0.0;
            for i in k..rows {
                s += a[(i, k)] * self.rhs[i];
            }
            let f = 2.0 * s / vtv;
            for i in k..rows {
                self.rhs[i] -= f * a[(i, k)];
            }
            self.diag[k] = alpha;
        }
        let dmax = self.diag.amax();
        let tol = rows.max(cols) as f64 * f64::EPSILON * dmax;
        if dmax == 0.0 || self.diag.iter().any(|d| d.abs() <= tol) {
            let p = pinv_of("least-squares matrix M (rank-deficient fallback)", m)?;
            z.gemv(1.0, &p, b, 0.0);
            return Ok(());
        }
        // Back substitution R z = Q'b (R: diag and the strict upper triangle of qr).
        for k in (0..cols).rev() {
            let mut s = self.rhs[k];
            for j in k + 1..cols {
                s -= a[(k, j)] * z[j];
            }
            z[k] = s / self.diag[k];
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_pseudoinverse() {
        // An overdetermined full-rank problem: QR and SVD give the same
        // solution to round-off (condition number ~ 10, so 1e-12 is ample).
        let m = DMatrix::from_fn(7, 3, |i, j| {
            ((i * 3 + j) as f64 * 0.7).sin() + (i == j) as u8 as f64
        });
        let b = DVector::from_fn(7, |i, _| (i as f64).cos());
        let mut ls = LeastSquares::new(7, 3);
        let mut z = DVector::zeros(3);
        ls.solve(&m, &b, &mut z).unwrap();
        let want = crate::linalg::pinv(&m).unwrap() * &b;
        assert!((&z - &want).amax() < 1e-12, "{z} vs {want}");
    }

    #[test]
    fn rank_deficient_gives_minimum_norm() {
        // Two equal columns: z1 + z2 = 2 is solved by the minimum-norm [1, 1].
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let b = DVector::from_row_slice(&[2.0, 2.0]);
        let mut ls = LeastSquares::new(2, 2);
        let mut z = DVector::zeros(2);
        ls.solve(&m, &b, &mut z).unwrap();
        assert!(
            (z[0] - 1.0).abs() < 1e-12 && (z[1] - 1.0).abs() < 1e-12,
            "{z}"
        );
    }
}
