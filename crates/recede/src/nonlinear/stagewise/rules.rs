//! The rules of the stagewise path of nonlinear MPC: what it cannot
//! represent, and where [`QpPath::Auto`] picks it.

use super::super::settings::{Hessian, NonlinearMpcSettings};
use crate::integrate::IntegratorKind;
use crate::linear::{QpPath, Weights};
use crate::qp::Backend;

/// [`QpPath::Auto`] picks the stagewise path of a nonlinear MPC from this
/// prediction horizon on (when the path can represent the problem, see
/// [`NonlinearMpcSettings::qp_path`](super::super::NonlinearMpcSettings::qp_path)).
///
/// Measured with `cargo bench -p recede --bench nonlinear_horizon` (one
/// real-time-iteration step of the damped pendulum, RK4, pulses, l = m, on
/// the shared 2-core machine at load 3.5 to 5; see the bench's header):
/// unconstrained, condensed / stagewise 84 / 66 us at l = 40, 3.0 / 0.38 ms
/// at l = 160, 100 / 1.2 ms at l = 640; with an input limit 293 / 86 us at
/// l = 40, 14.7 / 0.44 ms at l = 160. The stagewise step is already no
/// slower at l = 40; the threshold sits above that, above the horizons of
/// the existing nonlinear scenarios and tests (which keep the condensed
/// path, and its BFGS and basis options, they were tuned on).
pub const NONLINEAR_STAGEWISE_FROM_HORIZON: usize = 100;

/// Why the stagewise path cannot solve this problem: the setting to change
/// and the reason, or `None`.
pub(crate) fn unsupported(
    settings: &NonlinearMpcSettings,
    weights: &Weights,
) -> Option<(&'static str, &'static str)> {
    if settings.basis.is_some() {
        return Some((
            "basis",
            "the stagewise path decides the controls themselves: a basis of the control history \
             needs qp_path = condensed",
        ));
    }
    if settings.integrator == IntegratorKind::Pc4 {
        return Some((
            "integrator",
            "PC4 is a multistep method: its step depends on earlier samples, so a sample has no \
             Jacobians of (x_k, u_k) alone; use rk4, euler, radau2 or implicit_euler, or \
             qp_path = condensed",
        ));
    }
    if settings.iterations.max_iterations > 1 && settings.iterations.hessian == Hessian::Bfgs {
        return Some((
            "iterations.hessian",
            "the stagewise path has the Gauss-Newton Hessian only (no quasi-Newton correction): \
             set hessian = gauss_newton, or qp_path = condensed",
        ));
    }
    if let Some(c) = &settings.constraints {
        if !(c.per_step.u.is_empty() && c.per_step.du.is_empty() && c.per_step.y.is_empty()) {
            return Some((
                "constraints.per_step",
                "per-step bound channels are honoured on the condensed path only",
            ));
        }
        if c.backend != Backend::Builtin {
            return Some((
                "constraints.backend",
                "the backend selects a solver of the condensed QP",
            ));
        }
    }
    let mut r = weights.r.clone();
    if let Some(s) = &weights.s {
        if s.shape() == r.shape() {
            r += s;
        }
    }
    if r.cholesky().is_none() {
        return Some((
            "weights",
            "the Riccati recursion needs the input weight R + S positive definite",
        ));
    }
    None
}

/// The [`QpPath::Auto`] rule of a nonlinear MPC: condensed when the
/// stagewise path cannot represent the problem ([`unsupported`]), else
/// stagewise from [`NONLINEAR_STAGEWISE_FROM_HORIZON`] on, else condensed.
pub(crate) fn auto_path(settings: &NonlinearMpcSettings, weights: &Weights) -> QpPath {
    if unsupported(settings, weights).is_some() {
        QpPath::Condensed
    } else if settings.horizon >= NONLINEAR_STAGEWISE_FROM_HORIZON {
        QpPath::Stagewise
    } else {
        QpPath::Condensed
    }
}
