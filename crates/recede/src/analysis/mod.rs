//! Analysis of linear models and state-feedback loops (thesis 3.5.4).
//!
//! - [`poles`], [`closed_loop_poles`]: eigenvalues of `A` (3.65) and of
//!   `A - B K` (3.64, 3.66).
//! - [`dlqr`], [`lqr`]: discrete and continuous linear-quadratic regulators
//!   from the algebraic Riccati equations (DARE, CARE), the limits that the
//!   unconstrained MPC gain `K0 Psi` approaches (Figs 3-8, 3-9).
//! - [`SisoDiscrete`], [`freq_response_discrete`], [`bode`]: the frequency
//!   response of a single-input single-output discrete system, in particular
//!   the loop transfer `L(z) = K0 Psi (zI - A)^-1 B` (3.70).
//! - [`margins`]: gain and phase margins of such a loop over
//!   `0 <= w <= pi/dt`, including the end points.
//!
//! Complex numbers are nalgebra's re-export of `num_complex::Complex`,
//! re-exported here as [`Complex`].

mod freq;
mod margins;
mod poles;
mod riccati;

pub use freq::{bode, freq_response_discrete, Bode, FreqGrid, SisoDiscrete};
pub use margins::{margins, GainMargin, Margins, PhaseMargin};
pub use nalgebra::Complex;
pub use poles::{closed_loop_poles, poles, spectral_radius};
pub use riccati::{care_residual, dare_residual, dlqr, lqr, Lqr};
