//! Linear MPC (Chapter 3, Appendix B.1.1).
//!
//! - [`condense`]: `Psi`, `Theta`, `Phi`, `Lambda` (3.6-3.14).
//! - [`cost`]: weights and the least-squares / QP form of the cost (3.15-3.30).
//! - [`controller`]: the [`LinearMpc`] controller.
//! - [`stagewise`]: the stagewise (Riccati interior-point) QP path, [`QpPath`].

pub mod condense;
pub mod constraints;
pub mod controller;
pub mod cost;
pub mod stagewise;

/// Re-exported from [`crate::qp`], where it lives (kept for downstream code).
pub use crate::qp::QpView;
pub use condense::Prediction;
pub use constraints::{BoundSchedule, Constraints, PerStepChannels, SoftPenalty};
pub use controller::{LinearMpc, LinearMpcSettings};
pub use cost::{Formulation, Weights};
pub use stagewise::QpPath;
