//! # recede-sim: simulation, experiments and reports for recede
//!
//! Data flows one way: a [`scenario`] (plain data) builds a [`plant`] and a
//! controller; the simulator ([`sim`]) steps them and records a result;
//! [`output`] writes it as CSV; [`experiments`] reproduce the thesis and
//! [`report`] turns their results into `results.json`, SVG figures
//! ([`plot`]) and a self-contained `index.html`. [`error`] holds the crate's
//! one error type.
#![deny(missing_docs)]

pub mod atomic;
pub mod bench;
pub mod error;
pub mod experiments;
pub mod helicopter;
pub mod interrupt;
pub mod link;
pub mod output;
pub mod parafoil;
pub mod plant;
pub mod plot;
pub mod qpseq;
pub mod realtime;
pub mod report;
pub mod scenario;
pub mod sim;

mod numfmt;

pub use error::{Result, SimError};
