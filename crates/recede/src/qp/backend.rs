//! Choosing a QP backend by name: the pluggable edge of the QP layer.

use super::{QpProblem, QpSolver};
use crate::error::{MpcError, Result};

/// A QP backend. Parses from (and serialises to) `"builtin"`, `"clarabel"`, `"osqp"`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// The built-in dense dual active-set solver ([`super::DenseSolver`]).
    #[default]
    Builtin,
    /// Clarabel, an interior-point solver (cargo feature `clarabel`).
    Clarabel,
    /// OSQP, an ADMM solver (cargo feature `osqp`).
    Osqp,
}

impl Backend {
    /// The name used by [`std::str::FromStr`] and serde.
    pub fn name(self) -> &'static str {
        match self {
            Backend::Builtin => "builtin",
            Backend::Clarabel => "clarabel",
            Backend::Osqp => "osqp",
        }
    }

    /// Whether this backend's feature was compiled in.
    pub fn is_available(self) -> bool {
        match self {
            Backend::Builtin => true,
            Backend::Clarabel => cfg!(feature = "clarabel"),
            Backend::Osqp => cfg!(feature = "osqp"),
        }
    }
}

impl std::fmt::Display for Backend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Backend {
    type Err = MpcError;

    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "builtin" => Ok(Backend::Builtin),
            "clarabel" => Ok(Backend::Clarabel),
            "osqp" => Ok(Backend::Osqp),
            other => Err(MpcError::setting(
                "backend",
                format!("unknown QP backend {other:?}; expected builtin, clarabel or osqp"),
            )),
        }
    }
}

/// Builds a solver of the chosen backend with its default settings.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use recede::qp::{make_solver, Backend, QpProblem};
/// let p = QpProblem::unconstrained(dmatrix![2.0], dvector![-2.0]);
/// let mut s = make_solver(Backend::Builtin, &p)?;
/// s.solve();
/// assert!((s.solution()[0] - 1.0).abs() < 1e-12);
/// # Ok::<(), recede::MpcError>(())
/// ```
///
/// # Errors
/// [`MpcError::Setting`] (name `backend`) if the backend's cargo feature is not
/// compiled in; otherwise the errors of the backend's constructor.
pub fn make_solver(backend: Backend, problem: &QpProblem) -> Result<Box<dyn QpSolver>> {
    match backend {
        Backend::Builtin => Ok(Box::new(super::DenseSolver::new(
            problem,
            super::DenseSettings::default(),
        )?)),
        #[cfg(feature = "clarabel")]
        Backend::Clarabel => Ok(Box::new(super::ClarabelSolver::new(
            problem,
            super::ClarabelSettings::default(),
        )?)),
        #[cfg(feature = "osqp")]
        Backend::Osqp => Ok(Box::new(super::OsqpSolver::new(
            problem,
            super::OsqpSettings::default(),
        )?)),
        #[allow(unreachable_patterns)]
        other => Err(MpcError::setting(
            "backend",
            format!(
                "the {other} QP backend is not compiled in (enable the cargo feature `{other}` of recede)"
            ),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_and_round_trips() {
        for b in [Backend::Builtin, Backend::Clarabel, Backend::Osqp] {
            assert_eq!(b.name().parse::<Backend>(), Ok(b));
        }
        assert_eq!(" OSQP ".parse::<Backend>(), Ok(Backend::Osqp));
        assert!(matches!(
            "gurobi".parse::<Backend>(),
            Err(MpcError::Setting { .. })
        ));
    }
}
