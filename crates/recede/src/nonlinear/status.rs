//! [`IterationStatus`]: what the linearisation loop of one control step of
//! [`NonlinearMpc`](super::NonlinearMpc) achieved.

use crate::qp::QpStatus;

/// The outcome of the Gauss-Newton / SQP loop of the last control step
/// ([`NonlinearMpc::status`](super::NonlinearMpc::status)).
///
/// `step_norm` is the step of the last linearisation in scaled inputs,
/// `max_i |dU_i| / s_i`; `first_order_residual` is `max_j |(B c)_j|` at
/// that linearisation, with `B` the subproblem's Hessian model (`M'M`, `M`
/// the least-squares matrix, or its quasi-Newton correction, see
/// [`Hessian`](super::Hessian)) and `c` the step coefficients: without
/// limits it is half the largest entry of the gradient of the cost with
/// respect to the coefficients (`B c = M'b`), with limits half the gradient
/// of the Lagrangian with the QP's multipliers; it vanishes exactly at a
/// stationary point of the difference-quotient model. Both are in the units of the coefficients
/// (the inputs, for pulses).
///
/// With multiple shooting ([`Shooting::Multiple`](super::Shooting)) the
/// step norm is the larger of the input step and the state step (state
/// scaled), the residual is `max |H p|` with `H` the stagewise QP's
/// Gauss-Newton Hessian and `p` the step on states and inputs, and
/// converged also requires the defects below the step tolerance
/// ([`NonlinearMpc::shooting_defect`](super::NonlinearMpc::shooting_defect)).
///
/// [`SolveStats::status`](crate::SolveStats) stays the status of the last
/// subproblem (least squares or QP), except that a Gauss-Newton loop
/// (`max_iterations > 1`) that did not converge reports
/// [`QpStatus::MaxIterations`] there (stalled or at the limit).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IterationStatus {
    /// No control step yet.
    NotRun,
    /// The step test and the residual test passed.
    Converged {
        /// Linearisations made.
        iterations: usize,
        /// Scaled step of the last linearisation.
        step_norm: f64,
        /// First-order residual of the last linearisation.
        first_order_residual: f64,
    },
    /// `max_iterations` linearisations were made without convergence (always
    /// so for a real-time iteration, `max_iterations = 1`, unless its step
    /// passes the tests).
    IterationLimit {
        /// Linearisations made.
        iterations: usize,
        /// Scaled step of the last linearisation.
        step_norm: f64,
        /// First-order residual of the last linearisation.
        first_order_residual: f64,
    },
    /// The line search found no step length that decreases the merit
    /// function (the difference-quotient step is no descent direction, or
    /// the cost is flat to round-off).
    Stalled {
        /// Linearisations made.
        iterations: usize,
        /// Scaled step of the last linearisation.
        step_norm: f64,
        /// First-order residual of the last linearisation.
        first_order_residual: f64,
    },
    /// The QP of a linearisation was not solved (its status).
    Failed {
        /// Linearisations made.
        iterations: usize,
        /// The QP status.
        qp: QpStatus,
    },
}

impl IterationStatus {
    /// True only for [`IterationStatus::Converged`].
    pub fn is_converged(&self) -> bool {
        matches!(self, IterationStatus::Converged { .. })
    }

    /// Linearisations made (0 before the first step).
    pub fn iterations(&self) -> usize {
        match *self {
            IterationStatus::NotRun => 0,
            IterationStatus::Converged { iterations, .. }
            | IterationStatus::IterationLimit { iterations, .. }
            | IterationStatus::Stalled { iterations, .. }
            | IterationStatus::Failed { iterations, .. } => iterations,
        }
    }
}
