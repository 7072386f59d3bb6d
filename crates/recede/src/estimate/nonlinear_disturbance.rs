//! Integrating disturbances on a nonlinear [`Dynamics`] model, for the
//! extended Kalman filter (the nonlinear counterpart of
//! [`super::AugmentedModel`]).

use super::detect::check_disturbance_detectable;
use super::disturbance::DisturbanceModel;
use crate::error::{MpcError, Result};
use crate::model::{linearize, Dynamics, LinearizeSettings};

/// Largest number of inputs of a model with input disturbances (`u + d` is
/// formed in a stack buffer of this size, so `rhs` does not allocate).
pub const MAX_DISTURBED_INPUTS: usize = 32;

/// A [`Dynamics`] model augmented with constant disturbances `d`
/// (`ddot = 0`; state `[x; d]`):
///
/// - [`DisturbanceModel::Input`]: `xdot = f(t, x, u + d, v)`,
///   `y = g(t, x, u + d, v)` (nd = nu);
/// - [`DisturbanceModel::Output`]: `xdot = f(t, x, u, v)`,
///   `y = g(t, x, u, v) + d` (nd = ny);
/// - [`DisturbanceModel::None`]: the model itself (nd = 0).
///
/// With the EKF's discrete process noise on `d`, the disturbance is a random
/// walk, as in the linear augmentation.
///
/// ```
/// use recede::estimate::{DisturbanceModel, DisturbedDynamics};
/// use recede::Dynamics;
/// struct Tank;
/// impl Dynamics for Tank {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 1 }
///     fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
///         dx[0] = u[0] - x[0].max(0.0).sqrt();
///     }
/// }
/// let m = DisturbedDynamics::new(Tank, &DisturbanceModel::Input).unwrap();
/// let mut dx = [0.0; 2];
/// m.rhs(0.0, &[4.0, 0.5], &[1.0], &[], &mut dx);
/// assert_eq!(dx, [1.0 + 0.5 - 2.0, 0.0]);
/// ```
#[derive(Debug, Clone)]
pub struct DisturbedDynamics<D> {
    inner: D,
    kind: Kind,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    None,
    Input,
    Output,
}

impl<D: Dynamics> DisturbedDynamics<D> {
    /// Wraps `inner`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] for [`DisturbanceModel::Custom`] (general maps
    /// are linear-only) or for input disturbances on a model with more than
    /// [`MAX_DISTURBED_INPUTS`] inputs.
    pub fn new(inner: D, model: &DisturbanceModel) -> Result<Self> {
        let kind = match model {
            DisturbanceModel::None => Kind::None,
            DisturbanceModel::Input => Kind::Input,
            DisturbanceModel::Output => Kind::Output,
            DisturbanceModel::Custom { .. } => {
                return Err(MpcError::setting(
                    "disturbance",
                    "custom disturbance maps are for linear models; use input or output",
                ))
            }
        };
        if kind == Kind::Input && inner.nu() > MAX_DISTURBED_INPUTS {
            return Err(MpcError::setting(
                "disturbance",
                format!(
                    "input disturbances support at most {MAX_DISTURBED_INPUTS} inputs, the model has {}",
                    inner.nu()
                ),
            ));
        }
        Ok(DisturbedDynamics { inner, kind })
    }

    /// The wrapped model.
    pub fn inner(&self) -> &D {
        &self.inner
    }

    /// Number of disturbance states.
    pub fn nd(&self) -> usize {
        match self.kind {
            Kind::None => 0,
            Kind::Input => self.inner.nu(),
            Kind::Output => self.inner.ny(),
        }
    }

    /// Checks detectability of the augmented model linearised about
    /// `(t, x, u, v)` of the wrapped model and discretised (ZOH) with `dt`
    /// ([`super::check_disturbance_detectable`]). Detectability of the
    /// linearisation is what the EKF needs near that operating point.
    ///
    /// # Errors
    /// The errors of [`linearize`] and [`crate::LinearModel::zoh`];
    /// [`MpcError::NotDetectable`] with the reason.
    pub fn check_detectable_at(
        &self,
        t: f64,
        x: &[f64],
        u: &[f64],
        v: &[f64],
        dt: f64,
    ) -> Result<()> {
        let lin = linearize(&self.inner, t, x, u, v, LinearizeSettings::default())?.zoh(dt)?;
        let linear = match self.kind {
            Kind::None => DisturbanceModel::None,
            Kind::Input => DisturbanceModel::Input,
            Kind::Output => DisturbanceModel::Output,
        };
        let (bd, cd) = linear.maps(&lin)?;
        check_disturbance_detectable(
            "the linearised model augmented with disturbances",
            &lin.a,
            &lin.c,
            &bd,
            &cd,
        )
    }

    /// `u + d` in a stack buffer (input disturbances only).
    fn disturbed_input(&self, x: &[f64], u: &[f64]) -> [f64; MAX_DISTURBED_INPUTS] {
        let nx = self.inner.nx();
        let mut ud = [0.0; MAX_DISTURBED_INPUTS];
        for (i, (o, ui)) in ud.iter_mut().zip(u).enumerate() {
            *o = ui + x[nx + i];
        }
        ud
    }
}

impl<D: Dynamics> Dynamics for DisturbedDynamics<D> {
    fn nx(&self) -> usize {
        self.inner.nx() + self.nd()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn nv(&self) -> usize {
        self.inner.nv()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        let nx = self.inner.nx();
        let (dxp, dd) = dx.split_at_mut(nx);
        match self.kind {
            Kind::Input => {
                let ud = self.disturbed_input(x, u);
                self.inner.rhs(t, &x[..nx], &ud[..u.len()], v, dxp);
            }
            Kind::None | Kind::Output => self.inner.rhs(t, &x[..nx], u, v, dxp),
        }
        dd.fill(0.0);
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        let nx = self.inner.nx();
        match self.kind {
            Kind::Input => {
                let ud = self.disturbed_input(x, u);
                self.inner.output(t, &x[..nx], &ud[..u.len()], v, y);
            }
            Kind::None => self.inner.output(t, &x[..nx], u, v, y),
            Kind::Output => {
                self.inner.output(t, &x[..nx], u, v, y);
                for (yi, di) in y.iter_mut().zip(&x[nx..]) {
                    *yi += di;
                }
            }
        }
    }
}
