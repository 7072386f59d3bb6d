//! The weights of an MPC cost and of softened limits: shared by the condensed
//! controllers (`linear`, `nonlinear`), their common step code and the
//! stagewise QP (`qp::stagewise`), so none of these imports a controller
//! module for them. Re-exported from [`crate::linear`].

use crate::check;
use crate::error::Result;
use nalgebra::DMatrix;

/// Weights of the MPC cost, per stage.
#[derive(Debug, Clone, PartialEq)]
pub struct Weights {
    /// Output weight `Q` (ny x ny), symmetric positive semi-definite.
    pub q: DMatrix<f64>,
    /// Input weight `R` (nu x nu), symmetric positive semi-definite.
    pub r: DMatrix<f64>,
    /// Move (delta-u) weight `S` (nu x nu), positive semi-definite; `None` for no penalty.
    pub s: Option<DMatrix<f64>>,
    /// Weight of the last prediction stage, replacing `q` there; `None` to use `q`.
    pub q_terminal: Option<DMatrix<f64>>,
    /// Scale the weight of the last (held) control by `l - m + 1`, the number
    /// of steps it is applied for (an option beyond 3.15-3.25). Default false (thesis).
    pub scale_held_control: bool,
}

impl Weights {
    /// Diagonal weights `Q = diag(q)`, `R = diag(r)`, no move penalty.
    ///
    /// ```
    /// let w = recede::linear::Weights::diagonal(&[1.0, 1.0, 1.0, 1.0], &[1.0]);
    /// assert_eq!(w.q.nrows(), 4);
    /// ```
    pub fn diagonal(q: &[f64], r: &[f64]) -> Self {
        Weights {
            q: DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(q)),
            r: DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(r)),
            s: None,
            q_terminal: None,
            scale_held_control: false,
        }
    }

    /// Adds a diagonal move penalty `S = diag(s)`.
    pub fn with_move_penalty(mut self, s: &[f64]) -> Self {
        self.s = Some(DMatrix::from_diagonal(
            &nalgebra::DVector::from_column_slice(s),
        ));
        self
    }

    /// Checks shapes and semi-definiteness against `ny` outputs and `nu` inputs.
    ///
    /// # Errors
    /// [`MpcError::Dimension`](crate::MpcError::Dimension), [`MpcError::NonFinite`](crate::MpcError::NonFinite) or [`MpcError::Weight`](crate::MpcError::Weight).
    pub fn validate(&self, ny: usize, nu: usize) -> Result<()> {
        check::weight("Q (output weight)", &self.q, ny, false)?;
        check::weight("R (input weight)", &self.r, nu, false)?;
        if let Some(s) = &self.s {
            check::weight("S (move weight)", s, nu, false)?;
        }
        if let Some(qt) = &self.q_terminal {
            check::weight("Q terminal (last-stage output weight)", qt, ny, false)?;
        }
        Ok(())
    }
}

/// Penalty of a softened output limit: `l1 · s + 1/2 quadratic · s^2` per
/// slack `s >= 0` (in output units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SoftPenalty {
    /// Exact (L1) weight; larger than the hard multipliers keeps feasible
    /// solutions unchanged. Default 1e5.
    pub l1: f64,
    /// Quadratic weight (> 0 for the built-in solver). Default 1e3.
    pub quadratic: f64,
}

impl Default for SoftPenalty {
    fn default() -> Self {
        SoftPenalty {
            l1: 1e5,
            quadratic: 1e3,
        }
    }
}
