//! The error type of the `recede` crate.

use thiserror::Error;

/// Everything that can go wrong in `recede` when it is handed bad input.
///
/// Numerical outcomes of a solve that are not programming errors (a QP that is
/// infeasible, an iteration limit) are *statuses*, not errors: see
/// [`crate::qp::QpStatus`].
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MpcError {
    /// A matrix or vector has the wrong shape.
    #[error("dimension mismatch in {what}: expected {expected}, got {got}")]
    Dimension {
        /// Which matrix or vector, in words (e.g. "B (input matrix)").
        what: String,
        /// The expected shape, e.g. "4x1".
        expected: String,
        /// The shape that was supplied.
        got: String,
    },
    /// A value is NaN or infinite where a finite number is required.
    #[error("{what} contains a non-finite value at {index}")]
    NonFinite {
        /// Which matrix or vector.
        what: String,
        /// Where, e.g. `(2, 3)` or `[5]`.
        index: String,
    },
    /// A predicted trajectory of a nonlinear controller became NaN or
    /// infinite (e.g. a runaway prediction with too few integrator substeps).
    #[error(
        "{trajectory}: predicted output {output} is not finite at step {step} of the horizon \
         (input plan {plan:?})"
    )]
    NonFinitePrediction {
        /// Which trajectory: the nominal one, or the perturbed one of column h.
        trajectory: String,
        /// The prediction step (0 is the present sample).
        step: usize,
        /// The first non-finite output at that step.
        output: usize,
        /// The input plan the trajectory was propagated with (m·nu, time-major).
        plan: Vec<f64>,
    },
    /// A weighting matrix is not (semi-)definite as required.
    #[error("weight {what} is not {required}: {reason}")]
    Weight {
        /// Which weight (Q, R, S, ...).
        what: String,
        /// "positive definite" or "positive semi-definite".
        required: String,
        /// Why, e.g. "diagonal entry 2 is -1".
        reason: String,
    },
    /// A setting is out of its admissible range.
    #[error("invalid setting {name}: {reason}")]
    Setting {
        /// The name of the setting (field name).
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// Lower and upper bounds cross (lower > upper).
    #[error("inconsistent bounds in {what} at index {index}: lower {lower} > upper {upper}")]
    Bounds {
        /// Which bound vector.
        what: String,
        /// Index of the offending element.
        index: usize,
        /// The lower bound.
        lower: f64,
        /// The upper bound.
        upper: f64,
    },
    /// A noise covariance is not a covariance (not symmetric, not positive
    /// (semi-)definite).
    #[error("covariance {what} is not {required}: {reason}")]
    Covariance {
        /// Which covariance (e.g. "R (measurement noise covariance)").
        what: String,
        /// "symmetric positive definite" or "symmetric positive semi-definite".
        required: String,
        /// Why, e.g. "smallest eigenvalue is -1e-3".
        reason: String,
    },
    /// A system is not detectable (an estimator cannot converge), e.g. a
    /// disturbance model that the outputs cannot tell apart from the state.
    #[error("{what} is not detectable: {reason}")]
    NotDetectable {
        /// Which system (e.g. "plant augmented with input disturbances").
        what: String,
        /// Why: the mode and the PBH test value, or a count condition.
        reason: String,
    },
    /// A numerical routine failed (e.g. a Riccati iteration that does not converge).
    #[error("numerical failure in {what}: {reason}")]
    Numerical {
        /// Which routine.
        what: String,
        /// Why.
        reason: String,
    },
}

impl MpcError {
    /// Shorthand for a [`MpcError::Dimension`] error.
    pub fn dim(what: impl Into<String>, expected: impl ToString, got: impl ToString) -> Self {
        MpcError::Dimension {
            what: what.into(),
            expected: expected.to_string(),
            got: got.to_string(),
        }
    }

    /// Shorthand for a [`MpcError::Setting`] error.
    pub fn setting(name: impl Into<String>, reason: impl Into<String>) -> Self {
        MpcError::Setting {
            name: name.into(),
            reason: reason.into(),
        }
    }

    /// Shorthand for a [`MpcError::Numerical`] error.
    pub fn numerical(what: impl Into<String>, reason: impl Into<String>) -> Self {
        MpcError::Numerical {
            what: what.into(),
            reason: reason.into(),
        }
    }
}

/// Result alias used throughout the crate.
pub type Result<T, E = MpcError> = std::result::Result<T, E>;
