//! The [`Controller`] trait shared by linear and nonlinear MPC.

use crate::error::Result;
use crate::qp::{QpStatus, QpView};

/// Statistics of one control computation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolveStats {
    /// QP iterations (0 for an unconstrained solve).
    pub iterations: usize,
    /// QP status (`Solved` for an unconstrained solve).
    pub status: QpStatus,
    /// Wall time of the computation, seconds (measured by the controller).
    pub solve_time: f64,
    /// Largest slack of a softened output constraint (0 when none was relaxed).
    pub max_relaxation: f64,
    /// How many output constraints were relaxed.
    pub relaxed: usize,
}

impl Default for SolveStats {
    fn default() -> Self {
        SolveStats {
            iterations: 0,
            status: QpStatus::Solved,
            solve_time: 0.0,
            max_relaxation: 0.0,
            relaxed: 0,
        }
    }
}

/// Result of one call to [`Controller::control`]. Borrows the controller's
/// buffers, so a control step does not allocate.
#[derive(Debug, Clone, Copy)]
pub struct ControlOutput<'a> {
    /// The controls to apply, time-major: `N` vectors of `nu` (the first `nu`
    /// entries are `u(k)`).
    pub u: &'a [f64],
    /// The optimal control history `U` (m·nu, time-major).
    pub plan: &'a [f64],
    /// The predicted outputs `Y` over the horizon (l·ny, time-major).
    pub predicted: &'a [f64],
    /// Solve statistics.
    pub stats: SolveStats,
}

/// A receding-horizon controller.
///
/// `reference` is the stacked output reference over the prediction horizon
/// (`l·ny`, time-major, starting at `y(k)`), or just `ny` values, which are
/// then held over the horizon. `disturbance` is the stacked measured
/// disturbance preview (`l·nv`) or empty for none.
pub trait Controller: Send {
    /// Number of states the controller expects.
    fn nx(&self) -> usize;
    /// Number of inputs it returns per control.
    fn nu(&self) -> usize;
    /// Number of outputs it tracks.
    fn ny(&self) -> usize;
    /// Prediction horizon l (steps).
    fn horizon(&self) -> usize;
    /// Sample time Ts (s).
    fn dt(&self) -> f64;
    /// Controls applied per solve (N).
    fn applied(&self) -> usize {
        1
    }

    /// Computes the control for state `x` at time `t`.
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`] if `x`, `reference` or `disturbance` have
    /// the wrong length, [`crate::MpcError::NonFinite`] for NaN or infinite input.
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<ControlOutput<'_>>;

    /// Forgets the warm start and the previous control (e.g. after a jump).
    fn reset(&mut self);

    /// The QP of the last step, for controllers that solve one with fixed
    /// `H` and `A` (used to record QP sequences); `None` by default.
    fn last_qp(&self) -> Option<QpView<'_>> {
        None
    }
}
