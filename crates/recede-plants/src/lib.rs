//! Plants for recede: the inverted pendulum on a cart (Appendix A), the
//! Quanser 3DOF helicopter (Chapter 5), and the guided parafoil (Chapters 8,
//! 9) with its wind profiles and LIDAR wind sensor.
#![deny(missing_docs)]

pub mod cstr;
pub mod error;
pub mod helicopter;
pub mod lidar;
pub mod parafoil;
pub mod pendulum;
mod random;
pub mod wind;

pub use error::{PlantError, Result};

/// The README's library example, compiled and run as a doctest.
#[doc = include_str!("../../../README.md")]
#[cfg(doctest)]
pub struct ReadmeExample;
