//! # recede: Model Predictive Control
//!
//! recede computes receding-horizon controls for models
//! `x(k+1) = A x(k) + B u(k) + Bd v(k)`, `y(k) = C x(k) + D u(k) + Dd v(k)`
//! (linear MPC) or `xdot = f(x, u, v, t)` (nonlinear MPC by numerical
//! linearisation about a nominal trajectory). Over a prediction horizon of
//! `l` steps and a control horizon of `m <= l` controls it minimises
//!
//! ```text
//! J = ||Y - Yref||_Q^2 + ||U||_R^2 + ||Delta U||_S^2
//! ```
//!
//! with `Y = Psi x + Theta Lambda U + Phi V`, unconstrained (least squares,
//! gain `K0`) or subject to input, rate and output limits (a QP solved by
//! the built-in dual active-set solver or a peer backend).
//!
//! Modules: [`model`] (LTI models, ZOH, linearisation), [`linear`] (linear
//! MPC), [`qp`] (QP solvers), [`analysis`] (poles, LQR, margins),
//! [`basis`] (control-history bases), [`integrate`] (Euler, RK4, PC4),
//! [`nonlinear`] (nonlinear MPC), [`linalg`] (pseudoinverse, condition
//! numbers, iteration-capped SVD and eigendecompositions), [`estimate`]
//! (Kalman filters, EKF, disturbance models for offset-free tracking).
#![deny(missing_docs)]

pub mod analysis;
pub mod basis;
pub mod check;
pub mod controller;
pub mod error;
pub mod estimate;
pub mod integrate;
pub mod linalg;
pub mod linear;
pub mod model;
mod mpc_common;
pub mod nonlinear;
pub mod qp;
pub mod weights;

pub use controller::{ControlOutput, Controller, SolveStats};
pub use error::{MpcError, Result};
pub use model::{Dynamics, LinearModel};
/// The linear-algebra crate of the API (`DMatrix`, `dmatrix!`), re-exported so
/// users need not match its version.
pub use nalgebra;
