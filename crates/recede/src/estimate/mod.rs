//! State estimation: steady-state and time-varying Kalman filters, the
//! extended Kalman filter, and integrating disturbance models for
//! offset-free MPC.
//!
//! Every estimator works on the discrete-time model (see [`Noise`])
//!
//! ```text
//! x(k+1) = A x(k) + B u(k) + Bv v(k) + G w(k),   cov(w) = Qn
//! y(k)   = C x(k) + D u(k) + Dv v(k) + e(k),     cov(e) = Rn
//! ```
//!
//! (or its nonlinear counterpart for [`ExtendedKalman`]) and behind the
//! object-safe [`Estimator`] trait, in two steps per sample:
//!
//! - [`Estimator::update`] (measurement update, correction) with `y(k)`:
//!   `x(k|k-1) -> x(k|k)`;
//! - [`Estimator::predict`] (time update) with the applied `u(k)`:
//!   `x(k|k) -> x(k+1|k)`.
//!
//! # Filter and predictor forms: which estimate the controller uses
//!
//! - **Filter (current-estimator) form** ([`EstimatorForm::Filter`], the
//!   default): at time `k` the controller uses `x(k|k)`, i.e.
//!   `update(y(k))`, then `u(k) = controller(x(k|k))`, then `predict(u(k))`.
//!   The estimate contains the newest measurement; the control is computed
//!   after it arrives (MATLAB `kalman(..., 'current')`, the MPC Toolbox
//!   default).
//! - **Predictor (delayed) form** ([`EstimatorForm::Predictor`]): at time `k`
//!   the controller uses `x(k|k-1)`, built from `y(k-1)` and `u(k-1)`; the
//!   control can be computed before `y(k)` arrives (a one-sample
//!   computation budget). The recursion
//!   `x(k+1|k) = A x(k|k-1) + B u(k) + L (y(k) - C x(k|k-1))` with `L = A M`
//!   is the same pair update/predict; only the moment the controller reads
//!   [`Estimator::state`] differs (before `update`).
//!
//! # Offset-free tracking
//!
//! [`DisturbanceModel`] augments the model with integrating disturbances
//! (output or input); [`OffsetFree`] runs the augmented estimator in the
//! loop of a controller and feeds the disturbance estimate to the
//! controller's prediction (see `ARCHITECTURE.md`). Detectability of
//! the augmented model is checked ([`check_disturbance_detectable`]).
//! [`DisturbedDynamics`] does the same for a nonlinear model and the EKF.
//!
//! # Allocation
//!
//! Estimators allocate their workspace in `new`; `update` and `predict` do
//! not allocate.

// pub(crate): its Cholesky helpers serve nonlinear::curvature too.
pub(crate) mod covariance;
mod detect;
mod disturbance;
mod ekf;
mod kalman;
mod noise;
mod nonlinear_disturbance;
mod offset_free;
mod tv_kalman;

pub use detect::{check_detectable, check_disturbance_detectable, PBH_TOL};
pub use disturbance::{AugmentedModel, DisturbanceModel};
pub use ekf::{EkfSettings, ExtendedKalman, MAX_SUBSTEPS};
pub use kalman::{KalmanFilter, KalmanGain};
pub use noise::{covariance, Noise, DEFINITENESS_TOL, SYMMETRY_TOL};
pub use nonlinear_disturbance::{DisturbedDynamics, MAX_DISTURBED_INPUTS};
pub use offset_free::OffsetFree;
pub use tv_kalman::TimeVaryingKalman;

use crate::check;
use crate::error::Result;
use nalgebra::{DMatrix, DVectorView};

/// Iteration cap of the eigenvalue and singular-value iterations of the
/// checks here (nalgebra's default is no cap); not converging is a
/// [`crate::MpcError::Numerical`], never a hang.
pub const MAX_FACTOR_ITER: usize = 10_000;

/// Which estimate the controller uses at time `k` (module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum EstimatorForm {
    /// `x(k|k)`: update with `y(k)` first, then control (default).
    #[default]
    Filter,
    /// `x(k|k-1)`: control first, then update with `y(k)`.
    Predictor,
}

/// A state estimator (object-safe: a pluggable edge of the loop).
///
/// `update` and `predict` do not allocate. `u` is the input and `v` the
/// measured disturbance of the model (empty when `nv() == 0`); in `update`
/// they only enter through the feedthrough (`D`, `Dv`, or `g(x, u, v)`), so
/// with a feedthrough from `u` the input that acts at the measurement
/// instant must be known then.
pub trait Estimator: Send {
    /// Number of estimated states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Number of measured outputs.
    fn ny(&self) -> usize;
    /// Number of measured disturbance inputs (default 0).
    fn nv(&self) -> usize {
        0
    }
    /// Sample time (s).
    fn dt(&self) -> f64;

    /// Measurement update with `y(k)`: `x(k|k-1) -> x(k|k)`.
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`] or [`crate::MpcError::NonFinite`] for
    /// bad `y`, `u` or `v` (the estimate is then unchanged);
    /// [`crate::MpcError::Numerical`] if a covariance update breaks down.
    fn update(&mut self, y: &[f64], u: &[f64], v: &[f64]) -> Result<()>;

    /// Time update with the applied `u(k)`: `x(k|k) -> x(k+1|k)`. Without an
    /// `update` in between it propagates open loop (a missed measurement).
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`] or [`crate::MpcError::NonFinite`] for
    /// bad `u` or `v`; [`crate::MpcError::Numerical`] if a nonlinear model
    /// diverges.
    fn predict(&mut self, u: &[f64], v: &[f64]) -> Result<()>;

    /// The current estimate (`x(k|k)` after `update`, `x(k+1|k)` after
    /// `predict`).
    fn state(&self) -> &[f64];

    /// The error covariance of the current estimate.
    fn covariance(&self) -> &DMatrix<f64>;

    /// Restarts from the state `x` (and the initial covariance, where the
    /// filter has one) as an a-priori estimate.
    ///
    /// # Errors
    /// [`crate::MpcError::Dimension`] or [`crate::MpcError::NonFinite`].
    fn set_state(&mut self, x: &[f64]) -> Result<()>;
}

/// Length and finiteness checks of an update (`y` given) or predict.
pub(crate) fn check_inputs<E: Estimator + ?Sized>(
    est: &E,
    y: Option<&[f64]>,
    u: &[f64],
    v: &[f64],
) -> Result<()> {
    if let Some(y) = y {
        check::len("measurement y", y, est.ny())?;
        check::finite("measurement y", y)?;
    }
    check::len("input u", u, est.nu())?;
    check::finite("input u", u)?;
    check::len("measured disturbance v", v, est.nv())?;
    check::finite("measured disturbance v", v)
}

/// A column view of a slice (no copy).
pub(crate) fn vector(s: &[f64]) -> DVectorView<'_, f64> {
    DVectorView::from_slice(s, s.len())
}
