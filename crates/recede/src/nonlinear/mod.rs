//! Nonlinear MPC by numerical linearisation about a nominal trajectory
//! (Chapter 7, Appendix B.1.2 and B.2).
//!
//! Each control step, from the present state `x(k)`:
//!
//! 1. the **nominal** control history `Ubar` is the previous plan shifted by
//!    the N applied controls (last value held; at the start the
//!    [`InitialControl`]: zero, held controls, or the trim); the model
//!    is propagated with the chosen integrator to the nominal outputs
//!    `Ybar = [y(k); ...; y(k+l-1)]` (7.18-7.22; the control is held after
//!    step m-1);
//! 2. one **perturbed trajectory** per unknown: `Ubar + eps·d_h` with `d_h` a
//!    unit pulse (7.23) or a column of the basis matrix (7.29-7.30) gives the
//!    sensitivity column `Theta[:, h] = (Y_h - Ybar)/eps` (7.24-7.26, 7.31);
//!    central differences are an option;
//! 3. the perturbation `dU = Phi_b c` solves the least-squares problem
//!    `[Sq Theta; Sr Phi_b; Ss Gamma Phi_b] c = [Sq E; -Sr Ubar; Ss (T u(k-1) - Gamma Ubar)]`
//!    (7.51, B.28, B.32) with `E = Yref - Ybar` (angle entries wrapped to
//!    `[-pi, pi)`), or, with limits, the QP (7.55, B.29, B.38)
//!    `Ymin - Ybar <= Theta c <= Ymax - Ybar`, `Umin - Ubar <= Phi_b c <= Umax - Ubar`
//!    (plus move limits, and soft output limits as in linear MPC);
//! 4. `U = Ubar + dU`; the first N controls are applied. Optionally the
//!    loop 1-3 is repeated about `U` with a line search on an exact-penalty
//!    merit function (globalised Gauss-Newton / SQP, [`Iterations`]);
//!    [`NonlinearMpc::status`] says whether it converged ([`IterationStatus`]).
//!
//! Perturbations are relative to each input's scale by default
//! ([`PerturbationUnits`]); a prediction that becomes NaN or infinite is a
//! [`MpcError::NonFinitePrediction`](crate::MpcError::NonFinitePrediction)
//! naming the trajectory, the step, the output and the input plan (inside a
//! line search, a rejected step length).
//!
//! The cost and the QP are those of [`crate::linear::cost::Formulation`]
//! with the decision variable `c`, `G = Theta`, `Gu = Phi_b` and `Ubar` in
//! the place of `Ux x`; the QP stage is the linear controller's, with `H` and
//! `A` updated each step.
//!
//! # The QP path
//!
//! [`NonlinearMpcSettings::qp_path`] chooses the subproblem: the condensed
//! one above (the sensitivity matrix of `n` perturbed trajectories, `O(l^2)`
//! integration steps and a dense least-squares problem or QP per
//! linearisation, any basis), or the stagewise one (pulses only): the stage
//! Jacobians `A_k`, `B_k`, `C_k`, `D_k` of the discrete step along the
//! nominal by `nx + nu` perturbed one-step simulations per sample, handed
//! with multiple-shooting offsets to the Riccati interior point of
//! [`crate::qp::stagewise`] (`O(l)` per linearisation, so long horizons are
//! possible; the Gauss-Newton Hessian, a one-step integrator). The outer
//! loop (line search on the nonlinear cost, [`IterationStatus`]) is the
//! same; [`NonlinearMpc::qp_path`] says which path a controller took and
//! [`NonlinearMpc::stage_jacobians`] returns the stage matrices.
//!
//! The stagewise path's outer loop is single shooting by default (the
//! nominal re-simulated from the measured state at every linearisation);
//! [`NonlinearMpcSettings::shooting`] = [`Shooting::Multiple`] makes the
//! states over the horizon iterates too (the stages linearised about their
//! own states, the defects in the QP's affine terms, a line search on the
//! cost plus an L1 penalty on the defects, converged only with the defects
//! below the step tolerance, the state plan warm-started across steps), so
//! that long horizons of unstable plants, whose simulated nominal diverges,
//! are possible too ([`NonlinearMpc::shooting_defect`],
//! [`NonlinearMpc::planned_states`]).
//!
//! # Plugging in a plant model
//!
//! Any [`Dynamics`](crate::Dynamics) model that is `Sync` is a
//! [`PredictionModel`]; its `output` is `y = g(t, x, u, v)`, its `nv()` the
//! number of disturbance inputs. A second-order model
//! ([`SecondOrder`](crate::integrate::SecondOrder), `qddot = f(q, qdot, u)`)
//! is wrapped in [`SecondOrderForm`] to be integrated by the second-order
//! methods (7.61-7.72). The controller owns the model
//! ([`NonlinearMpc::model_mut`] changes it between steps).
//!
//! # Disturbance preview
//!
//! Two ways, per step: hand [`Controller::control`](crate::Controller::control)
//! a time-indexed preview `V = [v(k); ...; v(k+l-1)]` (l·nv), or leave that
//! slice empty and build the controller with
//! [`NonlinearMpc::with_preview`] and a [`DisturbancePreview`]: a function
//! `v(t, x)` of time and of the *predicted* state, evaluated at the start of
//! each prediction step of every trajectory (e.g. wind against predicted
//! altitude: `|t, x, v| { let (n, e) = wind.at(-x[2]); v[0] = n; v[1] = e; }`).
//! [`NonlinearMpc::preview_mut`] replaces its data between steps (e.g. a new
//! LIDAR measurement). With neither, `v = 0`.
//!
//! # Changing the horizon
//!
//! [`NonlinearMpc::reconfigure`] rebuilds the workspace for new settings
//! (e.g. a horizon that shrinks near the ground, another terminal weight)
//! and keeps the previous plan as the next nominal.
//!
//! # Allocation and threads
//!
//! All workspace (one integrator and buffer set per perturbed trajectory) is
//! allocated at construction; a control step does not allocate on the
//! sequential path. The perturbed trajectories are independent and run on
//! the rayon pool when [`Parallelism`] says so.
//!
//! # Differences from the D.2 listing
//!
//! The listing stacks `y(k+1), ..., y(k+l)`; recede stacks
//! `y(k), ..., y(k+l-1)` as in linear MPC (3.10), so that on a linear
//! model `Theta` equals linear MPC's `Theta Lambda`. The listing wraps the
//! predicted angle (and, by a typo, the cart position) before differencing;
//! recede differences unwrapped predictions and wraps only the error.

mod controller;
mod curvature;
mod lsq;
mod model;
mod predict;
mod settings;
mod stagewise;
mod status;
#[cfg(test)]
mod tests;
mod trim;

pub use controller::{wrap_angle, NonlinearMpc};
pub use model::{
    DisturbancePreview, NoPreview, PredictionModel, SecondOrderForm, SecondOrderStepper,
    StateLayout,
};
pub use settings::{
    Hessian, InitialControl, Iterations, NonlinearMpcSettings, Parallelism, PerturbationUnits,
    Sensitivity, Shooting, AUTO_PARALLEL_WORK,
};
pub use stagewise::{StageJacobians, NONLINEAR_STAGEWISE_FROM_HORIZON};
pub use status::IterationStatus;
