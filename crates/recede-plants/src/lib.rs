//! Plants for recede: the inverted pendulum on a cart (Appendix A), the
//! Quanser 3DOF helicopter (Chapter 5), and the guided parafoil (Chapters 8,
//! 9) with its wind profiles and LIDAR wind sensor.
#![deny(missing_docs)]

pub mod cstr;
pub mod error;
pub mod expr;
pub mod helicopter;
pub mod lidar;
pub mod ode;
pub mod parafoil;
pub mod pendulum;
mod random;
pub mod state_space;
pub mod wind;

pub use error::{PlantError, Result};
