//! Set-up from a least-squares matrix `M` with `H = M'M` (the factor from
//! the QR factorisation of `M`, never from the formed `H`).

use super::*;

/// Workspace of the in-place QR of a least-squares matrix `M`.
#[derive(Debug, Clone, Default)]
pub(super) struct LsqWork {
    /// `M`, overwritten by its Householder factorisation (rows x n, column-major).
    pub(super) qr: Vec<f64>,
    /// The diagonal of `R` (n).
    pub(super) diag: Vec<f64>,
    /// `L = R'` with a positive diagonal (n x n, column-major).
    pub(super) lower: Vec<f64>,
}

impl DenseSolver {
    /// As [`DenseSolver::new`] for a Hessian given as `H = M'M` (a
    /// least-squares cost `|M x - b|^2 / 2`, as condensed MPC is): the factor
    /// comes from the QR factorisation of `M` and `H` is never factorised.
    /// The factor's condition number is sqrt(cond H), so problems whose formed
    /// `H` is numerically indefinite (the unstable pendulum at l = 80,
    /// cond H ~ 3e15) are still solved. `problem.h` is used for the
    /// objective and must be `M'M`.
    ///
    /// # Errors
    /// Those of [`DenseSolver::new`]; [`MpcError::Dimension`] if `M` does not
    /// have n columns and at least n rows; [`MpcError::Weight`] if `M` is
    /// numerically rank-deficient or `problem.h` is not `M'M`.
    pub fn from_least_squares(
        problem: &QpProblem,
        m: &DMatrix<f64>,
        settings: DenseSettings,
    ) -> Result<Self> {
        let n = problem.n();
        if m.ncols() != n || m.nrows() < n {
            return Err(MpcError::dim(
                "least-squares matrix M (columns; rows >= columns)",
                n,
                m.ncols(),
            ));
        }
        check::finite_matrix("least-squares matrix M", m)?;
        check_gram_diagonal(&problem.h, m)?;
        let r = m.clone().qr().r();
        // L = R' with a positive diagonal (flip the sign of rows of R).
        let mut lower = vec![0.0; n * n];
        for i in 0..n {
            let sign = if r[(i, i)] < 0.0 { -1.0 } else { 1.0 };
            for jc in i..n {
                // L[jc, i] = sign * R[i, jc], stored column-major (column i).
                lower[i * n + jc] = sign * r[(i, jc)];
            }
        }
        let mut s = Self::build(problem, settings, Some(&lower))?;
        s.lsq = LsqWork {
            qr: vec![0.0; m.nrows() * n],
            diag: vec![0.0; n],
            lower,
        };
        Ok(s)
    }

    /// Replaces `H = M'M` and `A` (same shapes) given the least-squares
    /// matrix `M` itself, and refactorises from the QR factorisation of `M`
    /// (Householder, in the workspace): the formed `h` is used only for the
    /// objective, never factorised. The warm start is kept as in
    /// [`QpSolver::update_matrices`]. This is the per-step update of
    /// nonlinear MPC, whose `M` changes every step.
    ///
    /// Does not allocate when `M` has the row count of the `M` given to
    /// [`DenseSolver::from_least_squares`] (the workspace is sized there; a
    /// solver built by [`DenseSolver::new`] sizes it on its first call).
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `M` does not have n columns and at least n
    /// rows or `h`, `a` have the wrong shapes; [`MpcError::NonFinite`];
    /// [`MpcError::Weight`] if `M` is numerically rank-deficient or `h` is not
    /// `M'M`. On error the solver is unchanged.
    pub fn update_least_squares(
        &mut self,
        m: &DMatrix<f64>,
        h: &DMatrix<f64>,
        a: &DMatrix<f64>,
    ) -> Result<()> {
        let n = self.n;
        let rows = m.nrows();
        if m.ncols() != n || rows < n {
            return Err(MpcError::dim(
                "least-squares matrix M (columns; rows >= columns)",
                format!("{n} columns, >= {n} rows"),
                format!("{} columns, {rows} rows", m.ncols()),
            ));
        }
        check::finite_matrix("least-squares matrix M", m)?;
        check::shape("QP Hessian H", h, n, n)?;
        check_gram_diagonal(h, m)?;
        let w = &mut self.lsq;
        if w.qr.len() != rows * n {
            // Only when the row count differs from construction.
            w.qr.resize(rows * n, 0.0);
        }
        w.diag.resize(n, 0.0);
        w.lower.resize(n * n, 0.0);
        w.qr.copy_from_slice(m.as_slice());
        crate::linalg::householder_r(&mut w.qr, rows, n, &mut w.diag);
        // L = R' with a positive diagonal: L[jc, i] = sign_i R[i, jc].
        for i in 0..n {
            let sign = if w.diag[i] < 0.0 { -1.0 } else { 1.0 };
            w.lower[i * n + i] = sign * w.diag[i];
            for jc in i + 1..n {
                w.lower[i * n + jc] = sign * w.qr[jc * rows + i];
            }
        }
        let lower = std::mem::take(&mut w.lower);
        let res = self.set_matrices(h, a, Some(&lower));
        self.lsq.lower = lower;
        res?;
        self.fac_active_lost();
        Ok(())
    }
}

/// Checks that `h` is `M'M` on the diagonal (the squared column norms of
/// `M`, to 1e-8 relative): a cheap guard against a stale or foreign `H`.
fn check_gram_diagonal(h: &DMatrix<f64>, m: &DMatrix<f64>) -> Result<()> {
    let k = h.ncols().min(h.nrows()).min(m.ncols());
    let scale = (0..k)
        .map(|j| h[(j, j)].abs())
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    for j in 0..k {
        let c = m.column(j).norm_squared();
        if (c - h[(j, j)]).abs() > 1e-8 * scale {
            return Err(MpcError::Weight {
                what: "QP Hessian H".into(),
                required: "H = M'M for the least-squares factorisation".into(),
                reason: format!("H[{j}][{j}] = {:e} but |M column {j}|^2 = {c:e}", h[(j, j)]),
            });
        }
    }
    Ok(())
}
