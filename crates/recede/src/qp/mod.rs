//! Quadratic programming: the [`QpSolver`] trait and its implementations.
//!
//! Problem form (dense):
//!
//! ```text
//! minimise    1/2 x' H x + f' x
//! subject to  lb <= x <= ub           (simple bounds)
//!             bl <= A x <= bu         (general constraints)
//! ```
//!
//! Any bound may be infinite. `H` must be symmetric positive semi-definite
//! (the built-in solver requires positive definite).

use crate::error::Result;
use nalgebra::{DMatrix, DVector};

mod backend;
#[cfg(feature = "clarabel")]
pub mod clarabel;
pub mod dense;
mod kkt;
#[cfg(feature = "osqp")]
pub mod osqp;
pub mod soft;
pub mod stagewise;
mod view;

/// The instruction set of this machine, detected on first use (the QP
/// solvers dispatch their hot loops on it).
pub(crate) fn arch() -> pulp::Arch {
    static ARCH: std::sync::OnceLock<pulp::Arch> = std::sync::OnceLock::new();
    *ARCH.get_or_init(pulp::Arch::new)
}

pub use backend::{make_solver, Backend};
#[cfg(feature = "clarabel")]
pub use clarabel::{ClarabelSettings, ClarabelSolver};
pub use dense::{ConstraintKind, ConstraintRef, DenseSettings, DenseSolver, Infeasibility, Side};
pub use kkt::{kkt_residuals, KktResiduals};
#[cfg(feature = "osqp")]
pub use osqp::{OsqpSettings, OsqpSolver};
pub use soft::{SoftRow, SoftenedProblem};
pub use view::QpView;

/// A dense QP, as plain data. Solvers are built from it and own copies.
#[derive(Debug, Clone, PartialEq)]
pub struct QpProblem {
    /// Hessian `H` (n x n, symmetric).
    pub h: DMatrix<f64>,
    /// Linear term `f` (n).
    pub f: DVector<f64>,
    /// General constraint matrix `A` (m x n); m may be 0.
    pub a: DMatrix<f64>,
    /// Lower bounds of `A x` (m); `-inf` for none.
    pub bl: DVector<f64>,
    /// Upper bounds of `A x` (m); `+inf` for none.
    pub bu: DVector<f64>,
    /// Lower bounds of `x` (n); `-inf` for none.
    pub lb: DVector<f64>,
    /// Upper bounds of `x` (n); `+inf` for none.
    pub ub: DVector<f64>,
}

impl QpProblem {
    /// An unconstrained problem `min 1/2 x'Hx + f'x` with infinite bounds and no rows.
    pub fn unconstrained(h: DMatrix<f64>, f: DVector<f64>) -> Self {
        let n = f.len();
        QpProblem {
            h,
            f,
            a: DMatrix::zeros(0, n),
            bl: DVector::zeros(0),
            bu: DVector::zeros(0),
            lb: DVector::from_element(n, f64::NEG_INFINITY),
            ub: DVector::from_element(n, f64::INFINITY),
        }
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.f.len()
    }

    /// Number of general constraint rows.
    pub fn m(&self) -> usize {
        self.a.nrows()
    }

    /// Checks shapes, NaN and crossing bounds.
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`], [`crate::MpcError::NonFinite`], [`crate::MpcError::Bounds`].
    pub fn validate(&self) -> Result<()> {
        use crate::check;
        let n = self.n();
        let m = self.m();
        check::shape("QP Hessian H", &self.h, n, n)?;
        check::finite_matrix("QP Hessian H", &self.h)?;
        check::finite("QP linear term f", self.f.as_slice())?;
        check::shape("QP constraint matrix A", &self.a, m, n)?;
        check::finite_matrix("QP constraint matrix A", &self.a)?;
        check::len("QP lower bounds lb", self.lb.as_slice(), n)?;
        check::len("QP row bounds bl", self.bl.as_slice(), m)?;
        check::bounds("QP variable bounds", self.lb.as_slice(), self.ub.as_slice())?;
        check::bounds("QP row bounds", self.bl.as_slice(), self.bu.as_slice())?;
        Ok(())
    }
}

/// Outcome of a solve. Not converging is a status, not an error.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum QpStatus {
    /// Solved to the solver's tolerance.
    Solved,
    /// The constraints admit no point (primal infeasible).
    Infeasible,
    /// The objective is unbounded below (only possible with a singular H).
    Unbounded,
    /// The iteration limit was reached; the solution is the last iterate.
    MaxIterations,
    /// A numerical breakdown (e.g. a singular factorisation), or progress
    /// stalled at the round-off floor above the tolerance.
    NumericalError,
}

impl QpStatus {
    /// True for [`QpStatus::Solved`].
    pub fn is_solved(self) -> bool {
        self == QpStatus::Solved
    }
}

/// Statistics of one solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpInfo {
    /// Outcome.
    pub status: QpStatus,
    /// Iterations the solver took (active-set changes, IPM or ADMM iterations).
    pub iterations: usize,
    /// Objective value `1/2 x'Hx + f'x` at the returned point.
    pub objective: f64,
}

/// A QP solver: set up once, then update the data in place and solve repeatedly
/// with a warm start. Object-safe so a controller can hold `Box<dyn QpSolver>`.
pub trait QpSolver: Send {
    /// Short name of the backend ("builtin", "clarabel", "osqp").
    fn name(&self) -> &'static str;

    /// Number of variables.
    fn n(&self) -> usize;

    /// Number of general constraint rows.
    fn m(&self) -> usize;

    /// Replaces the linear term `f`.
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`] or [`crate::MpcError::NonFinite`].
    fn update_linear(&mut self, f: &[f64]) -> Result<()>;

    /// Replaces all bounds (`lb`, `ub` on x; `bl`, `bu` on `A x`).
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`], [`crate::MpcError::Bounds`].
    fn update_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) -> Result<()>;

    /// Replaces `H` and `A` (same shapes); refactorises. Used by nonlinear MPC,
    /// whose sensitivities change every step.
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`], [`crate::MpcError::NonFinite`], or a
    /// [`crate::MpcError::Weight`] if the new `H` is not positive definite where required.
    fn update_matrices(&mut self, h: &DMatrix<f64>, a: &DMatrix<f64>) -> Result<()>;

    /// Replaces `H = M'M` and `A` given the least-squares matrix `M` too (a
    /// cost `|M x - b|^2 / 2`, as condensed MPC is). Solvers that factorise
    /// `H` (the built-in one) refactorise from the QR of `M`, whose condition
    /// number is sqrt(cond H), and use `h` only for the objective; the default
    /// passes `h` and `a` to [`QpSolver::update_matrices`].
    ///
    /// # Errors
    /// As [`QpSolver::update_matrices`]; the built-in solver also rejects an
    /// `M` of the wrong shape, a numerically rank-deficient `M` or an `h` that
    /// is not `M'M`.
    fn update_least_squares(
        &mut self,
        m: &DMatrix<f64>,
        h: &DMatrix<f64>,
        a: &DMatrix<f64>,
    ) -> Result<()> {
        let _ = m;
        self.update_matrices(h, a)
    }

    /// Supplies a primal starting point for the next solve (e.g. the shifted
    /// previous solution). Solvers that cannot use it ignore it.
    fn warm_start(&mut self, x: &[f64]);

    /// Solves the current problem, warm-started from the previous solve (its
    /// active set and solution) or from [`QpSolver::warm_start`].
    fn solve(&mut self) -> QpInfo;

    /// The primal solution of the last solve.
    fn solution(&self) -> &[f64];

    /// The working (active) set of the last solve, written into `out`
    /// (cleared first). Solvers without one (interior point, ADMM) leave it empty.
    fn active_set_into(&self, out: &mut Vec<ConstraintRef>) {
        out.clear();
    }

    /// Starts the next solve from this working set instead of the previous
    /// one (e.g. the previous active set shifted by one sample in time, which
    /// the caller knows and the solver does not). Dependent constraints and
    /// infinite sides are skipped. Solvers without a working set ignore it.
    fn set_active_set(&mut self, _active: &[ConstraintRef]) {}

    /// Lagrange multipliers of the last solve: first the n simple bounds, then
    /// the m rows. Sign convention: positive for an active upper bound,
    /// negative for an active lower bound, so that `H x + f + A' y_rows + y_bounds = 0`.
    fn multipliers(&self) -> &[f64];
}
