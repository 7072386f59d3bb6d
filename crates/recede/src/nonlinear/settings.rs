//! [`NonlinearMpcSettings`]: plain data from which a
//! [`NonlinearMpc`](super::NonlinearMpc) is built.

use crate::basis::BasisSpec;
use crate::error::{MpcError, Result};
use crate::integrate::IntegratorKind;
use crate::linear::{Constraints, QpPath, Weights};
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

/// The curvature model of the Gauss-Newton loop ([`Iterations::hessian`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hessian {
    /// `M'M` at every linearisation: pure Gauss-Newton. Enough when the
    /// tracking errors or the curvature of the predictions are small; slow
    /// (linear convergence, the line search cutting every step) when the
    /// neglected term `sum_i r_i grad^2 r_i` dominates.
    GaussNewton,
    /// `M'M` plus a correction for the neglected term, learnt from the
    /// change of the gradient between linearisations by the damped BFGS
    /// update (the default): superlinear convergence where Gauss-Newton
    /// crawls (the exothermic CSTR of issue 18: tens of kelvin of tracking
    /// error, a temperature nearly exponential in the coolant). The first
    /// linearisation of every control step is a Gauss-Newton one.
    #[default]
    Bfgs,
}

/// More than one linearisation per control step (beyond the thesis): a
/// globalised Gauss-Newton / SQP loop on the nonlinear cost.
///
/// Each iteration linearises about the present plan `U`, solves the
/// least-squares problem or QP for the step `dU`, and
///
/// - stops as **converged** when the step is small in scaled inputs,
///   `max_i |dU_i| / s_i <= step_tolerance · (1 + max_i |U_i| / s_i)`
///   (`s` the input scale), and the first-order residual (the gradient of
///   the Lagrangian of the subproblem at `dU = 0`, see
///   [`IterationStatus`](super::IterationStatus)) is at most
///   `residual_tolerance · (1 + J)`; the plan is `U + dU`;
/// - otherwise searches along `dU` (the minimiser of the subproblem with the
///   curvature model [`Iterations::hessian`]) for a decrease of the exact-penalty merit
///   function `phi(U) = J(U) + mu · v(U)`, `J` the cost the controller
///   minimises evaluated on the exact nonlinear prediction (tracking with
///   wrapped angles, input and move penalties), `v` the total violation of
///   the input, move and output limits (L1, in their units), `mu` raised as
///   needed so that `dU` is a descent direction of `phi` (Nocedal and
///   Wright, 18.36): `alpha = 1, 1/2, ...` (at most `max_backtracks`
///   halvings) until `phi(U + alpha dU) <= phi(U) + 1e-4 alpha D`, `D` the
///   predicted decrease of `phi`, to a round-off allowance of
///   `10 eps |phi(U)|` and with `phi(U + alpha dU) < phi(U)`; once the
///   residual test passes, an increase that a gradient error within the
///   residual tolerance explains is accepted too (at most
///   `2 residual_tolerance (1 + J) alpha |c|_1`, `c` the step's
///   coefficients: the difference-quotient model and the exact cost may
///   disagree by that much, and the loop is to reach the model's fixed
///   point); the accepted plan becomes the new `U`;
/// - stops as **stalled** when no step length is accepted (the plan is then
///   the last accepted one, or the one-linearisation step if none was), at
///   the **iteration limit** after `max_iterations` linearisations (the plan
///   is the last accepted one with its exact prediction), or as **failed**
///   when the QP is not solved.
///
/// With `max_iterations = 1` (the default, the thesis's real-time
/// iteration) the step is applied as it is, without a line search: the
/// status is then converged only if the step test passes, else the
/// iteration limit.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Iterations {
    /// Largest number of linearisations per control step. Default 1 (the thesis).
    pub max_iterations: usize,
    /// Relative step size (scaled inputs) at which the loop stops. Default 1e-6.
    pub step_tolerance: f64,
    /// Largest first-order residual, relative to `1 + J`, of a converged
    /// plan. Default 1e-6.
    pub residual_tolerance: f64,
    /// Largest number of step halvings of the line search. Default 30.
    pub max_backtracks: usize,
    /// The curvature model of the subproblems after the first linearisation.
    /// Default [`Hessian::Bfgs`].
    pub hessian: Hessian,
}

impl Default for Iterations {
    fn default() -> Self {
        Iterations {
            max_iterations: 1,
            step_tolerance: 1e-6,
            residual_tolerance: 1e-6,
            max_backtracks: 30,
            hessian: Hessian::Bfgs,
        }
    }
}

/// The outer loop of the stagewise QP path ([`NonlinearMpcSettings::shooting`],
/// scenario key `controller.shooting`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Shooting {
    /// Single shooting (the default, the thesis's outer loop): the nominal
    /// states are re-simulated from the measured state with the input plan
    /// at every linearisation, so the only iterates are the inputs and the
    /// defects are zero. Over a long horizon of an unstable plant the
    /// simulated nominal diverges and its linearisation is of no use.
    #[default]
    Single,
    /// Multiple shooting (stagewise path only): the states `xbar_1..xbar_{l-1}`
    /// are iterates too, the stages are linearised about `(xbar_k, ubar_k)`,
    /// the step is taken on states and inputs, and the defects
    /// `d_k = f(xbar_k, ubar_k) - xbar_{k+1}` go into the affine terms of
    /// the QP; the line search is on the cost plus an exact L1 penalty on
    /// the defects, and a converged plan has defects below the step
    /// tolerance (see [`Iterations`]). The state trajectory is warm-started
    /// across control steps (shifted, the new last states simulated).
    Multiple,
}

/// The units of [`NonlinearMpcSettings::perturbation`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PerturbationUnits {
    /// Relative to each input's scale (the default): the perturbation of a
    /// pulse on input `j` is `perturbation · s_j`; of a basis column,
    /// `perturbation` times the largest scale of the inputs it moves.
    #[default]
    InputScale,
    /// In control units (basis coefficients with a basis), whatever the
    /// input's scale (the thesis: a unit pulse).
    Absolute,
}

/// The nominal control history of the first control step (and after
/// [`Controller::reset`](crate::Controller::reset)).
#[derive(Debug, Clone, PartialEq, Default)]
pub enum InitialControl {
    /// Zero (the thesis).
    #[default]
    Zero,
    /// These `nu` controls, held over the control horizon (also the
    /// previous control `u(k-1)` of the move penalty and move limits).
    Hold(Vec<f64>),
    /// The trim of the first measured state: the controls `u` that hold
    /// `x(k)` steady, `min_u ||(x(k + Ts) - x(k)) / s_x||` over one sample
    /// of the prediction model with `u` held (Gauss-Newton with difference
    /// Jacobians from zero, or from the midpoint of finite input limits, at
    /// most 50 iterations; `s_x` the state scale), then as `Hold`.
    Trim,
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
    /// Perturbation size `eps` of the difference quotients, in the units
    /// `perturbation_units`. Default 1e-3 (of each input's scale).
    pub perturbation: f64,
    /// Relative to the input scale (default) or in control units (the
    /// thesis experiments set this with `perturbation = 1`).
    pub perturbation_units: PerturbationUnits,
    /// Input scales `s_u` (nu positive entries), or empty (the default) for
    /// derived ones: half the range of finite input limits, else
    /// `max(|u0|, 1)` for a held initial control `u0`, else 1. They set the
    /// relative perturbation and the step test of the iterations.
    pub input_scale: Vec<f64>,
    /// State scales `s_x` (nx positive entries), or empty for 1: they weight
    /// the equations of the trim solve ([`InitialControl::Trim`]).
    pub state_scale: Vec<f64>,
    /// The first nominal control history. Default zero (the thesis).
    pub initial_control: InitialControl,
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
    /// Which subproblem each linearisation solves (scenario key
    /// `controller.qp_path`): [`QpPath::Condensed`] (the sensitivity matrix
    /// from one perturbed trajectory per unknown, any basis),
    /// [`QpPath::Stagewise`] (stage Jacobians from perturbed one-step
    /// simulations, the Riccati solver of [`crate::qp::stagewise`]: pulses
    /// only, a one-step integrator, the Gauss-Newton Hessian), or
    /// [`QpPath::Auto`] (the default: stagewise from
    /// [`NONLINEAR_STAGEWISE_FROM_HORIZON`](super::NONLINEAR_STAGEWISE_FROM_HORIZON)
    /// steps on where it can represent the problem, else condensed). A
    /// forced stagewise path the problem does not fit is an
    /// [`MpcError::Setting`] naming `qp_path` and the setting in the way.
    pub qp_path: QpPath,
    /// The outer loop of the stagewise path (scenario key
    /// `controller.shooting`): [`Shooting::Single`] (the default, and the
    /// only loop of the condensed path) or [`Shooting::Multiple`]. Multiple
    /// shooting on the condensed path is an [`MpcError::Setting`] naming
    /// `shooting`.
    pub shooting: Shooting,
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
            perturbation: 1e-3,
            perturbation_units: PerturbationUnits::InputScale,
            input_scale: Vec::new(),
            state_scale: Vec::new(),
            initial_control: InitialControl::Zero,
            sensitivity: Sensitivity::Forward,
            basis: None,
            constraints: None,
            angle_outputs: Vec::new(),
            iterations: Iterations::default(),
            parallel: Parallelism::Auto,
            preview: true,
            qp_path: QpPath::Auto,
            shooting: Shooting::Single,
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
        if !(it.residual_tolerance.is_finite() && it.residual_tolerance >= 0.0) {
            return Err(MpcError::setting(
                "iterations.residual_tolerance",
                format!("must be finite and >= 0, got {}", it.residual_tolerance),
            ));
        }
        for (name, v) in [
            ("input_scale", &self.input_scale),
            ("state_scale", &self.state_scale),
        ] {
            if let Some(s) = v.iter().find(|s| !(s.is_finite() && **s > 0.0)) {
                return Err(MpcError::setting(
                    name,
                    format!("scales must be positive and finite, got {s}"),
                ));
            }
        }
        if let InitialControl::Hold(u) = &self.initial_control {
            if let Some(x) = u.iter().find(|x| !x.is_finite()) {
                return Err(MpcError::setting(
                    "initial_control",
                    format!("held controls must be finite, got {x}"),
                ));
            }
        }
        if let Some(b) = &self.basis {
            b.validate()?;
        }
        Ok(())
    }
}
