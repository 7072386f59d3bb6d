//! Settings of the built-in dense dual active-set solver.

use crate::error::{MpcError, Result};

/// Settings of [`super::DenseSolver`]. Plain data; check with [`DenseSettings::validate`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct DenseSettings {
    /// Primal feasibility tolerance, relative: a constraint `a'x >= b` counts
    /// as violated when `b - a'x > primal_tol * max(1, |b|)`. Default `1e-9`.
    pub primal_tol: f64,
    /// Linear-dependence tolerance: a constraint whose normal `a` has a
    /// component outside the span of the active normals (in the `H^{-1}`
    /// metric) smaller than `dependence_tol * |a|` is treated as dependent
    /// on the active set. Default `1e-10`.
    pub dependence_tol: f64,
    /// Iteration limit (constraint additions plus removals) of one solve; `0`
    /// means the automatic `10 (n + m) + 100`. Reaching it returns
    /// [`crate::qp::QpStatus::MaxIterations`]. Default `0`.
    pub max_iter: usize,
    /// Warm start each solve from the previous active set. When `false`, every
    /// solve starts cold from the unconstrained minimiser. Default `true`.
    pub warm_start: bool,
    /// After this many consecutive zero-length (degenerate) steps the solver
    /// switches to a smallest-index rule for choosing the constraint to add
    /// (Bland-type anti-cycling) until a step of positive length is taken.
    /// Default `8`.
    pub degenerate_switch: usize,
}

impl Default for DenseSettings {
    fn default() -> Self {
        DenseSettings {
            primal_tol: 1e-9,
            dependence_tol: 1e-10,
            max_iter: 0,
            warm_start: true,
            degenerate_switch: 8,
        }
    }
}

impl DenseSettings {
    /// Checks every field's range.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the first bad field: `primal_tol` and
    /// `dependence_tol` must be finite and in `[0, 1)`.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("primal_tol", self.primal_tol),
            ("dependence_tol", self.dependence_tol),
        ] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err(MpcError::setting(
                    name,
                    format!("must be finite and in [0, 1), got {v}"),
                ));
            }
        }
        Ok(())
    }

    /// The iteration limit for a problem with n variables and m rows.
    pub fn iteration_limit(&self, n: usize, m: usize) -> usize {
        if self.max_iter == 0 {
            10 * (n + m) + 100
        } else {
            self.max_iter
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert!(DenseSettings::default().validate().is_ok());
        let s = DenseSettings {
            primal_tol: f64::NAN,
            ..Default::default()
        };
        match s.validate() {
            Err(MpcError::Setting { name, .. }) => assert_eq!(name, "primal_tol"),
            other => panic!("{other:?}"),
        }
    }
}
