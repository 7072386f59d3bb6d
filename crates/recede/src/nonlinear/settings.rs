//! [`NonlinearMpcSettings`]: plain data from which a
//! [`NonlinearMpc`](super::NonlinearMpc) is built.

use crate::basis::BasisSpec;
use crate::error::{MpcError, Result};
use crate::integrate::IntegratorKind;
use crate::linear::{Constraints, Weights};
use serde::{Deserialize, Serialize};

/// How the sensitivity columns `Theta[:, h]` are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sensitivity {
    /// One-sided differences `(Y(Ubar + eps d_h) - Ybar) / eps` (7.23-7.26,
    /// the thesis): one trajectory per unknown, error `O(eps)`.
    #[default]
    Forward,
    /// Central differences `(Y(Ubar + eps d_h) - Y(Ubar - eps d_h)) / (2 eps)`
    /// (beyond the thesis): two trajectories per unknown, error `O(eps^2)`.
    Central,
}

/// Whether the perturbed trajectories are computed on several threads (rayon).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Parallelism {
    /// Always on the calling thread.
    Sequential,
    /// Always on the rayon pool.
    Parallel,
    /// On the rayon pool when it has more than one thread and the work of
    /// one linearisation, estimated as `unknowns · (l - 1) · substeps · nx`,
    /// is at least [`AUTO_PARALLEL_WORK`] (the default).
    #[default]
    Auto,
}

/// The work estimate above which [`Parallelism::Auto`] goes parallel.
/// Measured on the pendulum swing-up (table-7-timing, 2 threads on a shared
/// machine): at work 1 520 (20 pulses, l = 20, one PC4 step per sample) the
/// rayon hand-off makes a control step slower (0.15 against 0.19 ms); at
/// 15 200 (ten substeps) the pool is 1.7 times faster (1.05 against 0.63 ms).
pub const AUTO_PARALLEL_WORK: usize = 10_000;

/// More than one linearisation per control step (beyond the thesis): a
/// Gauss-Newton loop on the nonlinear cost.
///
/// After a solve, the controller re-linearises about `U = Ubar + dU` and
/// solves again, until the step is small
/// (`max|dU| <= step_tolerance · (1 + max|U|)`), `max_iterations`
/// linearisations were made, or the true cost of the new nominal does not
/// drop below the previous one (then the step is halved up to three times;
/// if that fails the previous nominal is kept). The cost is the one the
/// controller minimises (tracking with wrapped angles, input and move
/// penalties); output limits enter only through their linearisation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Iterations {
    /// Largest number of linearisations per control step. Default 1 (the thesis).
    pub max_iterations: usize,
    /// Relative step size at which the loop stops. Default 1e-6.
    pub step_tolerance: f64,
}

impl Default for Iterations {
    fn default() -> Self {
        Iterations {
            max_iterations: 1,
            step_tolerance: 1e-6,
        }
    }
}

/// Settings of [`NonlinearMpc`](super::NonlinearMpc) (plain data).
#[derive(Debug, Clone, PartialEq)]
pub struct NonlinearMpcSettings {
    /// Sample time Ts (s). Default 0.1 (the thesis pendulum).
    pub dt: f64,
    /// Prediction horizon l (steps). Default 20.
    pub horizon: usize,
    /// Control horizon m <= l. Default 20.
    pub control_horizon: usize,
    /// Cost weights; `None` gives `Q = I(ny)`, `R = I(nu)`. A move weight
    /// `s` adds the delta-u penalty (B.19-B.29); `q_terminal` and
    /// `scale_held_control` act as in linear MPC.
    pub weights: Option<Weights>,
    /// Controls applied per solve, N. Default 1.
    pub applied: usize,
    /// Prediction integrator. Default PC4 (the thesis, RK4 start); a
    /// [`SecondOrderForm`](super::SecondOrderForm) model uses its second-order form.
    pub integrator: IntegratorKind,
    /// Integrator steps per sample (finer predictions). Default 1 (the thesis).
    pub substeps: usize,
    /// Perturbation size `eps` in control units (basis coefficients with a
    /// basis). Default 1 (the thesis's unit pulse).
    pub perturbation: f64,
    /// Forward (thesis) or central differences. Default forward.
    pub sensitivity: Sensitivity,
    /// Parametrisation of the perturbation `dU = Phi_b c` (7.29-7.32, B.30-B.38);
    /// `None` for pulses (one unknown per control).
    pub basis: Option<BasisSpec>,
    /// Limits; `None` for the unconstrained (least-squares, 7.51) controller,
    /// otherwise every step solves the QP (7.55).
    pub constraints: Option<Constraints>,
    /// Indices of outputs that are angles (rad): their tracking errors are
    /// wrapped to `[-pi, pi)`; predictions and sensitivities stay unwrapped.
    pub angle_outputs: Vec<usize>,
    /// Linearisations per step. Default: one (the thesis).
    pub iterations: Iterations,
    /// Threads for the perturbed trajectories. Default [`Parallelism::Auto`].
    pub parallel: Parallelism,
    /// Reference preview: `true` (default) tracks a stacked `l·ny` reference
    /// as given; `false` uses only its present value, held over the horizon
    /// (as [`LinearMpcSettings::preview`](crate::linear::LinearMpcSettings::preview)).
    pub preview: bool,
}

impl Default for NonlinearMpcSettings {
    fn default() -> Self {
        NonlinearMpcSettings {
            dt: 0.1,
            horizon: 20,
            control_horizon: 20,
            weights: None,
            applied: 1,
            integrator: IntegratorKind::Pc4,
            substeps: 1,
            perturbation: 1.0,
            sensitivity: Sensitivity::Forward,
            basis: None,
            constraints: None,
            angle_outputs: Vec::new(),
            iterations: Iterations::default(),
            parallel: Parallelism::Auto,
            preview: true,
        }
    }
}

impl NonlinearMpcSettings {
    /// Checks everything that does not need the model's dimensions.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(MpcError::setting(
                "dt",
                format!("sample time must be positive and finite, got {}", self.dt),
            ));
        }
        crate::mpc_common::check_horizons(self.horizon, self.control_horizon)?;
        crate::mpc_common::check_applied(self.applied, self.control_horizon)?;
        if self.substeps == 0 {
            return Err(MpcError::setting("substeps", "must be at least 1"));
        }
        if !(self.perturbation.is_finite() && self.perturbation > 0.0) {
            return Err(MpcError::setting(
                "perturbation",
                format!("must be positive and finite, got {}", self.perturbation),
            ));
        }
        let it = &self.iterations;
        if it.max_iterations == 0 {
            return Err(MpcError::setting(
                "iterations.max_iterations",
                "must be at least 1",
            ));
        }
        if !(it.step_tolerance.is_finite() && it.step_tolerance >= 0.0) {
            return Err(MpcError::setting(
                "iterations.step_tolerance",
                format!("must be finite and >= 0, got {}", it.step_tolerance),
            ));
        }
        if let Some(b) = &self.basis {
            b.validate()?;
        }
        Ok(())
    }
}
