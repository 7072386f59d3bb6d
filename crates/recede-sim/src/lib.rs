//! # recede-sim: simulation, experiments and reports for recede
//!
//! This crate turns the results of closed-loop runs into a report:
//! [`plot`] describes figures as plain data and writes them as SVG,
//! [`report`] records each experiment (our numbers beside the thesis
//! numbers) and writes `results.json` and a self-contained `index.html`.
//! [`error`] holds the crate's one error type.
#![deny(missing_docs)]

pub mod error;
pub mod plot;
pub mod report;

mod numfmt;

pub use error::{Result, SimError};
