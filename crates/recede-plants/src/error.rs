//! The error type of `recede-plants`.

use thiserror::Error;

/// Errors of plant construction and data loading.
#[derive(Debug, Error)]
pub enum PlantError {
    /// A physical parameter is out of range.
    #[error("invalid parameter {name} = {value}: {reason}")]
    Parameter {
        /// Parameter name.
        name: String,
        /// The value supplied.
        value: f64,
        /// What is wrong.
        reason: String,
    },
    /// A wind-profile file is malformed.
    #[error("{}:{line}: {column}: {reason}", file.display())]
    WindFile {
        /// The file (or the name given to the text).
        file: std::path::PathBuf,
        /// The 1-based line (for an empty file, the line after the last).
        line: usize,
        /// The column: its 1-based number and name (`column 3 (w_east_ftps)`),
        /// or the missing column's name.
        column: String,
        /// What is wrong.
        reason: String,
    },
    /// A wind-profile file could not be read.
    #[error("{}: {source}", file.display())]
    Io {
        /// The file.
        file: std::path::PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A setting (of a wind generator, a sensor) is out of range.
    #[error("invalid setting {name}: {reason}")]
    Setting {
        /// The setting.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// An expression of a text model (`kind = "ode"`) does not compile.
    #[error("{item}: column {column}: {reason}")]
    Expression {
        /// Which expression, e.g. `rhs[1]` or `outputs[0]`.
        item: String,
        /// 1-based column in the expression text.
        column: usize,
        /// What is wrong.
        reason: String,
    },
    /// A matrix of a state-space model is malformed.
    #[error("matrix {name}: {reason}")]
    Matrix {
        /// The matrix (`a`, `b`, `c`, `d`).
        name: String,
        /// What is wrong (with the row and column).
        reason: String,
    },
    /// An error from the core library.
    #[error(transparent)]
    Mpc(#[from] recede::MpcError),
}

/// Result alias of this crate.
pub type Result<T, E = PlantError> = std::result::Result<T, E>;

/// Checks that a parameter is finite and positive (or non-negative when `allow_zero`).
///
/// # Errors
/// [`PlantError::Parameter`].
pub fn positive(name: &str, value: f64, allow_zero: bool) -> Result<()> {
    let ok = value.is_finite() && (value > 0.0 || (allow_zero && value == 0.0));
    if !ok {
        let req = if allow_zero {
            "non-negative"
        } else {
            "positive"
        };
        return Err(PlantError::Parameter {
            name: name.into(),
            value,
            reason: format!("must be finite and {req}"),
        });
    }
    Ok(())
}
