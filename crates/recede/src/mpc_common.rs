//! What linear and nonlinear MPC share: the checks of horizons and applied
//! controls, default weights, and the step scaffolding of
//! [`Controller::control`](crate::Controller::control): loading the state,
//! the reference and the disturbance preview, shifting the plan by the
//! applied controls (last control held, (3.43)), and the output of a step.
//!
//! This module is part of the two controllers (it may use the linear cost's
//! [`Weights`]); nothing outside them imports it.
//!
//! Each controller keeps only what differs: how the decision variable is
//! predicted and solved for (condensed matrices and a fixed QP in
//! [`crate::linear`]; a nominal trajectory, sensitivities and a QP updated
//! every step in [`crate::nonlinear`]). This is the construct/execute split
//! of ModelPredictiveControl.jl, with the parts common to both here.

use crate::check;
use crate::controller::{ControlOutput, SolveStats};
use crate::error::{MpcError, Result};
use crate::weights::Weights;
use nalgebra::{DMatrix, DVector};

/// Checks `1 <= m <= l` (prediction horizon `l`, control horizon `m`).
///
/// # Errors
/// [`MpcError::Setting`] naming `horizon` or `control_horizon`.
pub fn check_horizons(horizon: usize, control_horizon: usize) -> Result<()> {
    if horizon == 0 {
        return Err(MpcError::setting("horizon", "must be at least 1"));
    }
    if control_horizon == 0 || control_horizon > horizon {
        return Err(MpcError::setting(
            "control_horizon",
            format!("must be in 1..={horizon} (the horizon), got {control_horizon}"),
        ));
    }
    Ok(())
}

/// Checks the controls applied per solve: `1 <= N <= m`.
///
/// # Errors
/// [`MpcError::Setting`] naming `applied`.
pub(crate) fn check_applied(applied: usize, control_horizon: usize) -> Result<()> {
    if applied == 0 || applied > control_horizon {
        return Err(MpcError::setting(
            "applied",
            format!(
                "controls applied per solve must be in 1..={control_horizon} (the control horizon), got {applied}"
            ),
        ));
    }
    Ok(())
}

/// The default weights `Q = I(ny)`, `R = I(nu)`, no move penalty.
pub(crate) fn default_weights(ny: usize, nu: usize) -> Weights {
    Weights {
        q: DMatrix::identity(ny, ny),
        r: DMatrix::identity(nu, nu),
        s: None,
        q_terminal: None,
        scale_held_control: false,
    }
}

/// The weights of the settings, filled in with [`default_weights`] when
/// empty (so that the controller's settings report what it uses).
pub(crate) fn weights_or_default(weights: &mut Option<Weights>, ny: usize, nu: usize) -> Weights {
    weights
        .get_or_insert_with(|| default_weights(ny, nu))
        .clone()
}

/// Writes the plan `src` shifted by `shift` entries into `dst` (same
/// length, a multiple of `nu`), each entry beyond the end holding the last
/// control: the shift of the previous plan by the applied controls (3.43).
pub(crate) fn shift_hold(src: &[f64], dst: &mut [f64], shift: usize, nu: usize) {
    let n = src.len();
    for (i, d) in dst.iter_mut().enumerate() {
        let j = if i + shift < n {
            i + shift
        } else {
            n - nu + i % nu
        };
        *d = src[j];
    }
}

/// The per-step buffers both controllers keep: the reference over the
/// horizon, the plan, the predicted outputs and the previous control
/// (allocated once; a step writes into them).
#[derive(Debug, Clone)]
pub(crate) struct StepBuffers {
    pub(crate) nx: usize,
    pub(crate) nu: usize,
    pub(crate) ny: usize,
    pub(crate) nv: usize,
    /// Prediction horizon l.
    pub(crate) horizon: usize,
    /// Controls applied per solve, N.
    pub(crate) applied: usize,
    /// `Yref` (l·ny).
    pub(crate) yref: DVector<f64>,
    /// The plan `U` (m·nu).
    pub(crate) u_full: DVector<f64>,
    /// The predicted outputs `Y` (l·ny).
    pub(crate) y_pred: DVector<f64>,
    /// `u(k-1)` of the move penalty (nu).
    pub(crate) u_prev: DVector<f64>,
    /// Reference preview: a stacked `l·ny` reference is used as given
    /// (true), or only its first `ny` values, held over the horizon (false).
    pub(crate) preview: bool,
}

impl StepBuffers {
    /// Buffers for `(nx, nu, ny, nv)` over `l` outputs and `m` controls.
    pub(crate) fn new(
        (nx, nu, ny, nv): (usize, usize, usize, usize),
        l: usize,
        m: usize,
        applied: usize,
    ) -> Self {
        StepBuffers {
            nx,
            nu,
            ny,
            nv,
            horizon: l,
            applied,
            yref: DVector::zeros(l * ny),
            u_full: DVector::zeros(m * nu),
            y_pred: DVector::zeros(l * ny),
            u_prev: DVector::zeros(nu),
            preview: true,
        }
    }

    /// The buffers with reference preview on or off (see [`StepBuffers::preview`]).
    pub(crate) fn with_preview(mut self, preview: bool) -> Self {
        self.preview = preview;
        self
    }

    /// Checks the state `x` (nx, finite) and loads the reference: `ny`
    /// values held over the horizon, or `l·ny` stacked (of which, with
    /// preview off, only the present `ny` values are used, held).
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`] naming `state x` or
    /// `reference`.
    pub(crate) fn load_reference(&mut self, x: &[f64], reference: &[f64]) -> Result<()> {
        let (ny, l) = (self.ny, self.horizon);
        check::len("state x", x, self.nx)?;
        check::finite("state x", x)?;
        if reference.len() == ny || (!self.preview && reference.len() == l * ny) {
            let now = &reference[..ny];
            for i in 0..l {
                self.yref.rows_mut(i * ny, ny).copy_from_slice(now);
            }
        } else if reference.len() == l * ny {
            self.yref.copy_from_slice(reference);
        } else {
            return Err(MpcError::dim(
                "reference",
                format!("{ny} (held) or {} (l·ny)", l * ny),
                reference.len(),
            ));
        }
        check::finite("reference", reference)
    }

    /// Loads a time-indexed disturbance preview (`l·nv`) into `v`; returns
    /// whether there was one. An empty slice (or a model without
    /// disturbance inputs) means none.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`] naming
    /// `disturbance preview`.
    pub(crate) fn load_preview(&self, disturbance: &[f64], v: &mut [f64]) -> Result<bool> {
        let (nv, l) = (self.nv, self.horizon);
        if nv == 0 || disturbance.is_empty() {
            return Ok(false);
        }
        if disturbance.len() != l * nv {
            return Err(MpcError::dim(
                "disturbance preview",
                format!("0 or {} (l·nv)", l * nv),
                disturbance.len(),
            ));
        }
        check::finite("disturbance preview", disturbance)?;
        v.copy_from_slice(disturbance);
        Ok(true)
    }

    /// Sets `u(k-1)` of the move penalty.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`].
    pub(crate) fn set_previous_control(&mut self, u: &[f64]) -> Result<()> {
        check::len("previous control u(k-1)", u, self.nu)?;
        check::finite("previous control u(k-1)", u)?;
        self.u_prev.copy_from_slice(u);
        Ok(())
    }

    /// Ends a step: the last applied control becomes `u(k-1)` and the output
    /// borrows the plan and the prediction.
    pub(crate) fn output(&mut self, mut stats: SolveStats, solve_time: f64) -> ControlOutput<'_> {
        let nu = self.nu;
        let n_apply = self.applied * nu;
        self.u_prev.copy_from(&self.u_full.rows(n_apply - nu, nu));
        stats.solve_time = solve_time;
        ControlOutput {
            u: &self.u_full.as_slice()[..n_apply],
            plan: self.u_full.as_slice(),
            predicted: self.y_pred.as_slice(),
            stats,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shift_hold_moves_the_plan_and_holds_the_last_control() {
        // Two inputs, three steps, shifted by one step (2 entries).
        let src = [1.0, 10.0, 2.0, 20.0, 3.0, 30.0];
        let mut dst = [0.0; 6];
        shift_hold(&src, &mut dst, 2, 2);
        assert_eq!(dst, [2.0, 20.0, 3.0, 30.0, 3.0, 30.0]);
        shift_hold(&src, &mut dst, 6, 2);
        assert_eq!(dst, [3.0, 30.0, 3.0, 30.0, 3.0, 30.0]);
    }

    #[test]
    fn references_and_previews_are_checked() {
        let mut b = StepBuffers::new((2, 1, 2, 1), 3, 2, 1);
        b.load_reference(&[0.0, 0.0], &[1.0, 2.0]).unwrap();
        assert_eq!(b.yref.as_slice(), &[1.0, 2.0, 1.0, 2.0, 1.0, 2.0]);
        assert!(b.load_reference(&[0.0], &[1.0, 2.0]).is_err());
        assert!(b.load_reference(&[0.0, 0.0], &[1.0, 2.0, 3.0]).is_err());
        assert!(b.load_reference(&[0.0, 0.0], &[f64::NAN, 2.0]).is_err());
        // Preview off: the present value of a stacked reference, held.
        let stacked = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
        b.load_reference(&[0.0, 0.0], &stacked).unwrap();
        assert_eq!(b.yref.as_slice(), &stacked);
        let mut b = b.with_preview(false);
        b.load_reference(&[0.0, 0.0], &stacked).unwrap();
        assert_eq!(b.yref.as_slice(), &[1.0, 2.0, 1.0, 2.0, 1.0, 2.0]);
        assert!(b
            .load_reference(&[0.0, 0.0], &[1.0, 2.0, f64::NAN, 4.0, 5.0, 6.0])
            .is_err());
        let mut v = [0.0; 3];
        assert!(!b.load_preview(&[], &mut v).unwrap());
        assert!(b.load_preview(&[1.0, 2.0, 3.0], &mut v).unwrap());
        assert_eq!(v, [1.0, 2.0, 3.0]);
        assert!(b.load_preview(&[1.0], &mut v).is_err());
        assert!(b.load_preview(&[1.0, f64::INFINITY, 3.0], &mut v).is_err());
        assert!(b.set_previous_control(&[f64::NAN]).is_err());
        assert!(check_applied(0, 3).is_err() && check_applied(4, 3).is_err());
        assert!(check_applied(3, 3).is_ok());
        assert!(check_horizons(0, 0).is_err() && check_horizons(3, 4).is_err());
    }
}
