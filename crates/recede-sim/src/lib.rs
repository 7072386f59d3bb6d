//! recede-sim: closed-loop simulation, scenarios, the thesis experiments and
//! the report.
#![deny(missing_docs)]

pub mod error;
pub mod output;
pub mod plant;
pub mod scenario;
pub mod sim;

pub use error::{Result, SimError};
