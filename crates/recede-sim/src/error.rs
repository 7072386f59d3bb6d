//! The error type of `recede-sim` (provisional; merged with the report branch).

use std::path::PathBuf;
use thiserror::Error;

/// Errors of simulation, scenarios and reports.
#[derive(Debug, Error)]
pub enum SimError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A scenario file is malformed.
    #[error("{}:{line}: key `{key}`: {reason}", path.display())]
    Scenario {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// The key (dotted path).
        key: String,
        /// What is wrong.
        reason: String,
    },
    /// A controller failed during a run.
    #[error("at t = {t} s: {source}")]
    At {
        /// Simulation time.
        t: f64,
        /// The cause.
        source: recede::MpcError,
    },
    /// A core-library error.
    #[error(transparent)]
    Mpc(#[from] recede::MpcError),
    /// A plant error.
    #[error(transparent)]
    Plant(#[from] recede_plants::PlantError),
}

/// Result alias of this crate.
pub type Result<T, E = SimError> = std::result::Result<T, E>;
