//! Plants for recede: the inverted pendulum on a cart (Appendix A), the
//! Quanser 3DOF helicopter (Chapter 5), and (to come) the guided parafoil,
//! wind profiles and a LIDAR wind sensor.
#![deny(missing_docs)]

pub mod error;
pub mod helicopter;
pub mod pendulum;

pub use error::{PlantError, Result};

/// The README's library example, compiled and run as a doctest.
#[doc = include_str!("../../../README.md")]
#[cfg(doctest)]
pub struct ReadmeExample;
