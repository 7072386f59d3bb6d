//! The error type of the `recede-sim` crate.

use std::path::PathBuf;

use thiserror::Error;

/// Everything that can go wrong in `recede-sim`: file I/O, plotting,
/// JSON, scenario parsing, CSV data, the plant link and errors of the
/// `recede` library.
#[derive(Debug, Error)]
pub enum SimError {
    /// Reading or writing a file (or creating a directory) failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file or directory concerned.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A figure could not be drawn or is malformed (e.g. a bad file name).
    #[error("{}: cannot draw figure: {reason}", path.display())]
    Plot {
        /// The SVG file that was being written.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// A run failed or is inconsistent (a drop that never lands, a study
    /// case that failed).
    #[error("experiment `{id}`: {reason}")]
    Experiment {
        /// The experiment's id.
        id: String,
        /// What is wrong.
        reason: String,
    },
    /// JSON (de)serialisation failed.
    #[error("JSON error: {0}")]
    Json(#[from] serde_json::Error),
    /// The MPC library rejected its input.
    #[error("MPC error: {0}")]
    Mpc(#[from] recede::MpcError),
    /// A scenario file has a bad entry.
    #[error("{}", located(path, *line, key, reason))]
    Scenario {
        /// The scenario file.
        path: PathBuf,
        /// The 1-based line of the offending entry (0 when unknown).
        line: usize,
        /// The key (dotted path, e.g. `controller.horizon`).
        key: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A controller failed during a run.
    #[error("at t = {t} s: {source}")]
    At {
        /// Simulation time (s).
        t: f64,
        /// The cause.
        #[source]
        source: recede::MpcError,
    },
    /// A plant rejected its parameters.
    #[error("plant: {0}")]
    Plant(#[from] recede_plants::PlantError),
    /// A plant-link datagram is malformed (counted and dropped by the link ends).
    #[error("malformed datagram: {reason}")]
    Datagram {
        /// What is wrong with it.
        reason: String,
    },
    /// The plant link failed (socket set-up, no plant answering, a fault).
    #[error("plant link {addr}: {reason}")]
    Link {
        /// The address concerned.
        addr: String,
        /// What went wrong.
        reason: String,
    },
    /// A plant-link datagram failed authentication (counted and dropped).
    #[error("unauthenticated datagram: {reason}")]
    LinkAuth {
        /// What is wrong (no tag, wrong tag, tag on an unkeyed link).
        reason: String,
    },
    /// A plant-link key file is unusable.
    #[error("{}: link key: {reason}", path.display())]
    LinkKey {
        /// The key file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// An output file name is not a plain file name inside the output
    /// directory (a path, `..`, absolute, NUL, too long).
    #[error("output name {name:?}: {reason}")]
    OutputName {
        /// The name as given.
        name: String,
        /// Why it is refused.
        reason: String,
    },
    /// A run setting (rate, duration, timeout, budget) is out of its range.
    #[error("invalid setting `{name}`: {reason}")]
    Setting {
        /// The setting's name (field name, e.g. `duration`).
        name: String,
        /// What is wrong, with the admissible range and the value given.
        reason: String,
    },
    /// A CSV data file (e.g. a wind profile) could not be read or parsed.
    #[error("{}: CSV error: {reason}", path.display())]
    Csv {
        /// The CSV file.
        path: PathBuf,
        /// What went wrong (with the record number where known).
        reason: String,
    },
    /// A recorded QP-sequence file (`mpc-qp-sequence/v1`) is malformed.
    #[error("{}: QP sequence: {reason}", path.display())]
    QpFile {
        /// The file.
        path: PathBuf,
        /// What is wrong (which QP, which field).
        reason: String,
    },
}

impl SimError {
    /// Wraps an I/O error with the path it concerns.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        SimError::Io {
            path: path.into(),
            source,
        }
    }
}

/// The result type of `recede-sim`.
pub type Result<T, E = SimError> = std::result::Result<T, E>;

/// `file:line: key `k`: reason`, leaving out the line when it is unknown
/// (0) and the key when there is none (an error of the whole file).
fn located(path: &std::path::Path, line: usize, key: &str, reason: &str) -> String {
    let mut s = path.display().to_string();
    if line > 0 {
        s.push_str(&format!(":{line}"));
    }
    if !key.is_empty() {
        s.push_str(&format!(": key `{key}`"));
    }
    s.push_str(": ");
    s.push_str(reason);
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_name_the_path() {
        let e = SimError::io(
            "/tmp/x.svg",
            std::io::Error::new(std::io::ErrorKind::NotFound, "gone"),
        );
        assert_eq!(e.to_string(), "/tmp/x.svg: gone");
        let e = SimError::Scenario {
            path: "s.toml".into(),
            line: 7,
            key: "controller.horizon".into(),
            reason: "must be positive".into(),
        };
        assert_eq!(
            e.to_string(),
            "s.toml:7: key `controller.horizon`: must be positive"
        );
        // Line unknown (a missing top-level table) and no key (the whole file).
        let e = SimError::Scenario {
            path: "s.toml".into(),
            line: 0,
            key: "plant".into(),
            reason: "missing".into(),
        };
        assert_eq!(e.to_string(), "s.toml: key `plant`: missing");
        let e = SimError::Scenario {
            path: "s.toml".into(),
            line: 0,
            key: String::new(),
            reason: "too large".into(),
        };
        assert_eq!(e.to_string(), "s.toml: too large");
    }
}
