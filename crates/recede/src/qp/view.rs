//! [`QpView`]: a borrowed view of the QP a controller solved in its last step.

use nalgebra::DMatrix;

/// A borrowed view of a constrained controller's QP
/// (`min 1/2 z'Hz + f'z`, `lb <= z <= ub`, `bl <= A z <= bu`).
#[derive(Debug, Clone, Copy)]
pub struct QpView<'a> {
    /// Hessian.
    pub h: &'a DMatrix<f64>,
    /// Constraint rows.
    pub a: &'a DMatrix<f64>,
    /// Linear term of the last step.
    pub f: &'a [f64],
    /// Variable lower bounds of the last step.
    pub lb: &'a [f64],
    /// Variable upper bounds.
    pub ub: &'a [f64],
    /// Row lower bounds.
    pub bl: &'a [f64],
    /// Row upper bounds.
    pub bu: &'a [f64],
    /// Name of the QP backend.
    pub backend: &'static str,
}
