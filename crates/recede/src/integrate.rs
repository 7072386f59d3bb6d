//! Fixed-step integrators for the prediction models (Chapter 7.1.1, 7.4.1)
//! and an adaptive reference solver for "actual" solutions.
//!
//! First-order models `xdot = f(t, x, u, v)` ([`Dynamics`]) use an
//! [`Integrator`]: [`Euler`] (7.6), [`Rk4`] (7.7-7.11) or [`Pc4`]
//! (Adams-Bashforth-Moulton PECE, 7.12-7.13). Second-order models
//! `qddot = f(t, q, qdot, u, v)` ([`SecondOrder`], the form 7.60 of the
//! pendulum) use a [`SecondOrderIntegrator`]: [`Euler2`] (7.61-7.62),
//! [`Pc4Second`] (7.63-7.66) or [`Rk4Nystrom`] (7.67-7.72). In every method
//! `u` and `v` are held constant over the step.
//!
//! Design: `step` is generic over the model (static dispatch in hot loops),
//! so the traits are not object-safe; a method chosen at run time from an
//! [`IntegratorKind`] is an enum ([`AnyIntegrator`], [`AnySecondOrder`]) that
//! dispatches with a `match`. Every integrator allocates its workspace in
//! `new(nx)` and never allocates in `step`.
//!
//! For stiff models (beyond the thesis) there are two L-stable implicit
//! methods solved by Newton's method with a numerical Jacobian,
//! [`ImplicitEuler`] (order 1) and [`Radau2`] (two-stage Radau IIA, order 3);
//! second-order models use them through their first-order form
//! ([`ImplicitSecondOrder`]). [`Dopri45`] is an adaptive Dormand-Prince 5(4)
//! [`Integrator`] for plant simulators.
//!
//! [`solve_reference`] is an adaptive Dormand-Prince 5(4) solver (the thesis
//! uses MATLAB's `ode45`) that lands exactly on requested output times.

/// `Clone` for a workspace struct whose `clone_from` copies field by field
/// into the existing buffers: restoring a saved integrator state (a
/// perturbed trajectory restarted from the nominal) does not allocate.
macro_rules! clone_in_place {
    ($t:ident { $($f:ident),* $(,)? }) => {
        impl Clone for $t {
            fn clone(&self) -> Self {
                $t { $($f: self.$f.clone()),* }
            }
            fn clone_from(&mut self, o: &Self) {
                $(self.$f.clone_from(&o.$f);)*
            }
        }
    };
}
pub(crate) use clone_in_place;

/// `Clone` for an enum of workspaces: `clone_from` between equal variants
/// copies in place (no allocation), otherwise it clones.
macro_rules! clone_enum_in_place {
    ($t:ident { $($v:ident),* $(,)? }) => {
        impl Clone for $t {
            fn clone(&self) -> Self {
                match self {
                    $($t::$v(i) => $t::$v(i.clone()),)*
                }
            }
            fn clone_from(&mut self, o: &Self) {
                let same = match (&mut *self, o) {
                    $(($t::$v(a), $t::$v(b)) => {
                        a.clone_from(b);
                        true
                    })*
                    #[allow(unreachable_patterns)]
                    _ => false,
                };
                if !same {
                    *self = o.clone();
                }
            }
        }
    };
}

mod adaptive;
mod first_order;
mod implicit;
mod reference;
mod second_order;

pub use adaptive::Dopri45;
pub use first_order::{AnyIntegrator, Euler, Pc4, Rk4};
pub use implicit::{ImplicitEuler, ImplicitSecondOrder, NewtonSettings, Radau2};
pub use reference::{solve_reference, ReferenceSettings};
pub use second_order::{
    AnySecondOrder, Euler2, FirstOrderForm, Pc4Second, Rk4Nystrom, SecondOrder,
    SecondOrderIntegrator,
};

use crate::error::{MpcError, Result};
use crate::model::Dynamics;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// One fixed step of a method for `xdot = f(t, x, u, v)`.
///
/// Not object-safe (`step` is generic over the model, for static dispatch);
/// use [`AnyIntegrator`] to choose a method at run time.
pub trait Integrator {
    /// The state dimension the workspace was allocated for.
    fn nx(&self) -> usize;
    /// The order p of the method (global error `O(dt^p)`).
    fn order(&self) -> usize;
    /// Forgets any history, so that the next step starts the method afresh
    /// (needed by multistep methods after a jump of the state).
    fn reset(&mut self);
    /// Advances `x` (in place) from time `t` to `t + dt` with `u` and `v`
    /// held constant.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `x`, `u`, `v` or the model do not match the
    /// workspace, [`MpcError::Setting`] if `dt` is not positive and finite.
    fn step<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()>;
}

/// The fixed-step methods, by name: `"euler"`, `"rk4"`, `"pc4"`,
/// `"implicit_euler"`, `"radau2"` (serde and [`FromStr`], case-insensitive;
/// `FromStr` also takes `-` for `_`). The default is `Rk4`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorKind {
    /// Forward Euler (7.6); [`Euler2`] for second-order models.
    Euler,
    /// Classical Runge-Kutta (7.7-7.11); [`Rk4Nystrom`] for second-order models.
    #[default]
    Rk4,
    /// Adams-Bashforth-Moulton PECE (7.12-7.13); [`Pc4Second`] for
    /// second-order models.
    Pc4,
    /// Implicit Euler ([`ImplicitEuler`], beyond the thesis): order 1,
    /// L-stable; second-order models through [`ImplicitSecondOrder`].
    #[serde(rename = "implicit_euler")]
    ImplicitEuler,
    /// Two-stage Radau IIA ([`Radau2`], beyond the thesis): order 3,
    /// L-stable; second-order models through [`ImplicitSecondOrder`].
    Radau2,
}

impl IntegratorKind {
    /// The order of the method.
    pub fn order(self) -> usize {
        match self {
            IntegratorKind::Euler | IntegratorKind::ImplicitEuler => 1,
            IntegratorKind::Radau2 => 3,
            IntegratorKind::Rk4 | IntegratorKind::Pc4 => 4,
        }
    }

    /// Builds the first-order integrator for `nx` states.
    ///
    /// ```
    /// use recede::integrate::{Integrator, IntegratorKind};
    /// let integ = IntegratorKind::Pc4.build(3);
    /// assert_eq!((integ.nx(), integ.order()), (3, 4));
    /// ```
    pub fn build(self, nx: usize) -> AnyIntegrator {
        match self {
            IntegratorKind::Euler => AnyIntegrator::Euler(Euler::new(nx)),
            IntegratorKind::Rk4 => AnyIntegrator::Rk4(Rk4::new(nx)),
            IntegratorKind::Pc4 => AnyIntegrator::Pc4(Pc4::new(nx)),
            IntegratorKind::ImplicitEuler => AnyIntegrator::ImplicitEuler(ImplicitEuler::new(nx)),
            IntegratorKind::Radau2 => AnyIntegrator::Radau2(Radau2::new(nx)),
        }
    }

    /// Builds the second-order form for `nq` positions.
    ///
    /// ```
    /// use recede::integrate::{IntegratorKind, SecondOrderIntegrator};
    /// let integ = IntegratorKind::Euler.build_second_order(2);
    /// assert_eq!((integ.nq(), integ.order()), (2, 1));
    /// ```
    pub fn build_second_order(self, nq: usize) -> AnySecondOrder {
        match self {
            IntegratorKind::Euler => AnySecondOrder::Euler2(Euler2::new(nq)),
            IntegratorKind::Rk4 => AnySecondOrder::Rk4Nystrom(Rk4Nystrom::new(nq)),
            IntegratorKind::Pc4 => AnySecondOrder::Pc4Second(Pc4Second::new(nq)),
            IntegratorKind::ImplicitEuler | IntegratorKind::Radau2 => {
                AnySecondOrder::Implicit(ImplicitSecondOrder::new(self.build(2 * nq), nq))
            }
        }
    }
}

impl fmt::Display for IntegratorKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            IntegratorKind::Euler => "euler",
            IntegratorKind::Rk4 => "rk4",
            IntegratorKind::Pc4 => "pc4",
            IntegratorKind::ImplicitEuler => "implicit_euler",
            IntegratorKind::Radau2 => "radau2",
        })
    }
}

impl FromStr for IntegratorKind {
    type Err = MpcError;

    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().replace('-', "_").as_str() {
            "euler" => Ok(IntegratorKind::Euler),
            "rk4" => Ok(IntegratorKind::Rk4),
            "pc4" => Ok(IntegratorKind::Pc4),
            "implicit_euler" => Ok(IntegratorKind::ImplicitEuler),
            "radau2" => Ok(IntegratorKind::Radau2),
            _ => Err(MpcError::setting(
                "integrator",
                format!(
                    "unknown integrator {s:?}; expected euler, rk4, pc4, implicit_euler or radau2"
                ),
            )),
        }
    }
}

/// Shared argument checks of a first-order step.
fn check_step<D: Dynamics + ?Sized>(
    nx: usize,
    model: &D,
    dt: f64,
    x: &[f64],
    u: &[f64],
    v: &[f64],
) -> Result<()> {
    if model.nx() != nx {
        return Err(MpcError::dim(
            "model states (integrator workspace nx)",
            nx,
            model.nx(),
        ));
    }
    check_lens(
        nx,
        x.len(),
        model.nu(),
        u.len(),
        model.nv(),
        v.len(),
        "state x",
    )?;
    check_dt(dt)
}

fn check_lens(
    nx: usize,
    x: usize,
    nu: usize,
    u: usize,
    nv: usize,
    v: usize,
    what: &str,
) -> Result<()> {
    if x != nx {
        return Err(MpcError::dim(what, nx, x));
    }
    if u != nu {
        return Err(MpcError::dim("input u", nu, u));
    }
    if v != nv {
        return Err(MpcError::dim("disturbance v", nv, v));
    }
    Ok(())
}

fn check_dt(dt: f64) -> Result<()> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(bad_dt(dt))
    }
}

/// The error of [`check_dt`], apart so that the check inlines into every
/// integration step (the formatting kept it a call).
#[cold]
fn bad_dt(dt: f64) -> MpcError {
    MpcError::setting(
        "dt",
        format!("the step must be positive and finite, got {dt}"),
    )
}

/// `y = x + h·k` elementwise.
fn axpy(y: &mut [f64], x: &[f64], h: f64, k: &[f64]) {
    for ((yi, xi), ki) in y.iter_mut().zip(x).zip(k) {
        *yi = xi + h * ki;
    }
}

/// Whether a multistep method may continue its history: same `dt` (to a
/// relative 1e-12), `t` where the last step ended (to 1e-9·dt), and the state
/// it returned, bit for bit.
fn continues(last: Option<(f64, f64)>, t: f64, dt: f64, x_end: &[f64], x: &[f64]) -> bool {
    match last {
        Some((t_end, last_dt)) => {
            (dt - last_dt).abs() <= 1e-12 * last_dt
                && (t - t_end).abs() <= 1e-9 * dt
                && x_end.iter().zip(x).all(|(a, b)| a.to_bits() == b.to_bits())
        }
        None => false,
    }
}

#[cfg(test)]
mod stiff_tests;
#[cfg(test)]
mod tests;
