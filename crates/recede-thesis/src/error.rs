//! The error type of the `recede-thesis` crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong while reproducing the thesis: the
/// simulator's errors, the library's, report files and the registry.
#[derive(Debug, Error)]
pub enum ThesisError {
    /// The simulator (scenarios, plants in the loop, plots, I/O) failed.
    #[error(transparent)]
    Sim(#[from] recede_sim::SimError),
    /// The MPC library rejected its input.
    #[error("MPC error: {0}")]
    Mpc(#[from] recede::MpcError),
    /// A plant rejected its parameters.
    #[error("plant: {0}")]
    Plant(#[from] recede_plants::PlantError),
    /// JSON (de)serialisation failed.
    #[error("JSON error: {0}")]
    Json(#[from] serde_json::Error),
    /// Reading or writing a file (or creating a directory) failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// An existing report file (e.g. `results.json`) does not have the
    /// expected form.
    #[error("{}: malformed report file: {reason}", path.display())]
    Report {
        /// The report file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An experiment record is inconsistent with the others (a repeated
    /// id, a figure name used twice), or an experiment failed.
    #[error("experiment `{id}`: {reason}")]
    Experiment {
        /// The experiment's id.
        id: String,
        /// What is wrong.
        reason: String,
    },
    /// An unknown experiment ID was requested.
    #[error("unknown experiment `{id}`; known: {known}")]
    UnknownExperiment {
        /// The requested ID.
        id: String,
        /// The known IDs, comma-separated.
        known: String,
    },
}

impl ThesisError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        ThesisError::Io {
            path: path.into(),
            source,
        }
    }
}

/// The result type of `recede-thesis`.
pub type Result<T, E = ThesisError> = std::result::Result<T, E>;
