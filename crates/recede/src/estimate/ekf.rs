//! The extended Kalman filter on a continuous-time [`Dynamics`] model, the
//! same models nonlinear MPC predicts with, discretised by the crate's
//! integrators.

use super::covariance::CovarianceStep;
use super::noise::{covariance, Noise};
use super::{check_inputs, Estimator};
use crate::check;
use crate::error::{MpcError, Result};
use crate::integrate::{AnyIntegrator, Integrator, IntegratorKind};
use crate::model::{Dynamics, LinearizeSettings};
use nalgebra::{DMatrix, DVector};

/// Largest number of integrator steps per sample.
pub const MAX_SUBSTEPS: usize = 10_000;

/// Settings of [`ExtendedKalman`] (plain data).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfSettings {
    /// Sample time (s) between measurements. Default 0.1.
    pub dt: f64,
    /// Integrator of the transition over one sample. Default RK4.
    pub integrator: IntegratorKind,
    /// Integrator steps per sample, `1..=MAX_SUBSTEPS`. Default 1.
    pub substeps: usize,
    /// Central-difference steps of the Jacobians, as in
    /// [`crate::model::linearize`] (default `6e-6` relative).
    pub linearize: LinearizeSettings,
}

impl Default for EkfSettings {
    fn default() -> Self {
        EkfSettings {
            dt: 0.1,
            integrator: IntegratorKind::Rk4,
            substeps: 1,
            linearize: LinearizeSettings::default(),
        }
    }
}

impl EkfSettings {
    /// The defaults with sample time `dt`.
    pub fn new(dt: f64) -> Self {
        EkfSettings {
            dt,
            ..Default::default()
        }
    }

    /// Checks the ranges.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.dt.is_finite() && self.dt > 0.0) {
            return Err(MpcError::setting(
                "dt",
                format!("sample time must be positive and finite, got {}", self.dt),
            ));
        }
        if self.substeps == 0 || self.substeps > MAX_SUBSTEPS {
            return Err(MpcError::setting(
                "substeps",
                format!(
                    "integrator steps per sample must be in 1..={MAX_SUBSTEPS}, got {}",
                    self.substeps
                ),
            ));
        }
        let h = self.linearize.rel_step;
        if !(h.is_finite() && h > 0.0 && h < 1.0) {
            return Err(MpcError::setting(
                "linearize.rel_step",
                format!("must be in (0, 1), got {h}"),
            ));
        }
        Ok(())
    }
}

/// The extended Kalman filter of `xdot = f(t, x, u, v)`, `y = g(t, x, u, v)`
/// with discrete-time noise (see [`Noise`]):
/// `x(k+1) = Phi(x(k), u(k), v(k)) + G w(k)`, `y(k) = g(x(k), u(k), v(k)) + e(k)`,
/// where `Phi` is `substeps` steps of the chosen integrator over `dt` with
/// `u`, `v` held (zero-order hold).
///
/// [`Estimator::predict`]: `x(k+1|k) = Phi(x(k|k))`, `P = F P F' + G Qn G'`
/// with `F = dPhi/dx` at `x(k|k)`. [`Estimator::update`]: the
/// time-varying Kalman correction with `H = dg/dx` at `x(k|k-1)` and the
/// innovation `y - g(x(k|k-1))` (Joseph form).
///
/// The Jacobians are central differences with the step rule of
/// [`crate::model::linearize`], but of the discrete transition `Phi` (the
/// integrator's own map, so the covariance is propagated consistently with
/// the state) and in preallocated buffers (a step does not allocate).
/// The integrator restarts at every sample (`Phi` is a function of the
/// state alone), so a multistep method (PC4) uses its history only within
/// a sample, across `substeps`.
///
/// ```
/// use nalgebra::DMatrix;
/// use recede::estimate::{EkfSettings, Estimator, ExtendedKalman, Noise};
/// use recede::Dynamics;
/// /// xdot = -x^3 + u, y = x.
/// struct Cubic;
/// impl Dynamics for Cubic {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 1 }
///     fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
///         dx[0] = -x[0].powi(3) + u[0];
///     }
/// }
/// let mut ekf = ExtendedKalman::new(Cubic, EkfSettings::new(0.1),
///     &Noise::diagonal(&[1e-4], &[1e-2]), DMatrix::identity(1, 1)).unwrap();
/// for _ in 0..300 {
///     ekf.update(&[1.0], &[1.0], &[]).unwrap(); // x = 1 is the equilibrium for u = 1
///     ekf.predict(&[1.0], &[]).unwrap();
/// }
/// assert!((ekf.state()[0] - 1.0).abs() < 1e-6);
/// ```
#[derive(Clone)]
pub struct ExtendedKalman<D: Dynamics> {
    model: D,
    settings: EkfSettings,
    integ: AnyIntegrator,
    t: f64,
    x: DVector<f64>,
    p: DMatrix<f64>,
    p0: DMatrix<f64>,
    w: DMatrix<f64>,
    r: DMatrix<f64>,
    /// `F = dPhi/dx` (nx x nx) and `H = dg/dx` (ny x nx) of the last steps.
    f: DMatrix<f64>,
    h: DMatrix<f64>,
    // Workspace (allocated once).
    xp: Vec<f64>,
    xm: Vec<f64>,
    yp: Vec<f64>,
    ym: Vec<f64>,
    e: DVector<f64>,
    step: CovarianceStep,
}

impl<D: Dynamics> ExtendedKalman<D> {
    /// Builds the filter at `t = 0`, `x = 0` with the a-priori covariance
    /// `p0`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] from [`EkfSettings::validate`] or for a model
    /// without outputs; the errors of [`Noise::validate`]; `p0` not an
    /// `nx x nx` covariance: [`MpcError::Dimension`],
    /// [`MpcError::NonFinite`] or [`MpcError::Covariance`].
    pub fn new(model: D, settings: EkfSettings, noise: &Noise, p0: DMatrix<f64>) -> Result<Self> {
        settings.validate()?;
        let (nx, ny) = (model.nx(), model.ny());
        if ny == 0 {
            return Err(MpcError::setting(
                "ny",
                "extended Kalman filter: the model has no outputs to estimate from",
            ));
        }
        let w = noise.state_covariance(nx, ny)?;
        covariance("P0 (initial error covariance)", &p0, nx, false)?;
        Ok(ExtendedKalman {
            integ: settings.integrator.build(nx),
            settings,
            t: 0.0,
            x: DVector::zeros(nx),
            p: p0.clone(),
            p0,
            w,
            r: noise.measurement.clone(),
            f: DMatrix::zeros(nx, nx),
            h: DMatrix::zeros(ny, nx),
            xp: vec![0.0; nx],
            xm: vec![0.0; nx],
            yp: vec![0.0; ny],
            ym: vec![0.0; ny],
            e: DVector::zeros(ny),
            step: CovarianceStep::new(nx, ny),
            model,
        })
    }

    /// The model.
    pub fn model(&self) -> &D {
        &self.model
    }

    /// The settings.
    pub fn settings(&self) -> &EkfSettings {
        &self.settings
    }

    /// The time of the estimate (advanced by `dt` per predict).
    pub fn time(&self) -> f64 {
        self.t
    }

    /// Sets the time of the estimate (for time-varying models).
    ///
    /// # Errors
    /// [`MpcError::NonFinite`] for a non-finite `t`.
    pub fn set_time(&mut self, t: f64) -> Result<()> {
        check::finite("estimator time", &[t])?;
        self.t = t;
        Ok(())
    }

    /// The transition Jacobian `F` of the last predict.
    pub fn transition_jacobian(&self) -> &DMatrix<f64> {
        &self.f
    }

    /// The output Jacobian `H` of the last update.
    pub fn output_jacobian(&self) -> &DMatrix<f64> {
        &self.h
    }

    /// The gain `M(k)` of the last update.
    pub fn gain(&self) -> &DMatrix<f64> {
        self.step.gain()
    }

    /// `x <- Phi(x)`: `substeps` integrator steps from the filter's time.
    fn transition(
        integ: &mut AnyIntegrator,
        model: &D,
        s: &EkfSettings,
        t: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        integ.reset();
        let h = s.dt / s.substeps as f64;
        for i in 0..s.substeps {
            integ.step(model, t + i as f64 * h, h, x, u, v)?;
        }
        Ok(())
    }
}

impl<D: Dynamics> std::fmt::Debug for ExtendedKalman<D> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The model need not be Debug.
        f.debug_struct("ExtendedKalman")
            .field("settings", &self.settings)
            .field("t", &self.t)
            .field("x", &self.x.as_slice())
            .field("p", &self.p)
            .finish_non_exhaustive()
    }
}

fn diff_step(rel: f64, z: f64) -> f64 {
    rel * z.abs().max(1.0)
}

fn non_finite(what: &str) -> MpcError {
    MpcError::numerical(
        "extended Kalman filter",
        format!("{what} is not finite (the model diverged from the estimate)"),
    )
}

impl<D: Dynamics + Send> Estimator for ExtendedKalman<D> {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn ny(&self) -> usize {
        self.model.ny()
    }
    fn nv(&self) -> usize {
        self.model.nv()
    }
    fn dt(&self) -> f64 {
        self.settings.dt
    }

    fn update(&mut self, y: &[f64], u: &[f64], v: &[f64]) -> Result<()> {
        check_inputs(self, Some(y), u, v)?;
        let nx = self.model.nx();
        let rel = self.settings.linearize.rel_step;
        // H = dg/dx by central differences at x(k|k-1).
        self.xp.copy_from_slice(self.x.as_slice());
        for i in 0..nx {
            let xi = self.xp[i];
            let h = diff_step(rel, xi);
            self.xp[i] = xi + h;
            let hp = self.xp[i] - xi;
            self.model.output(self.t, &self.xp, u, v, &mut self.yp);
            self.xp[i] = xi - h;
            let hm = xi - self.xp[i];
            self.model.output(self.t, &self.xp, u, v, &mut self.ym);
            self.xp[i] = xi;
            for r in 0..self.yp.len() {
                self.h[(r, i)] = (self.yp[r] - self.ym[r]) / (hp + hm);
            }
        }
        self.model
            .output(self.t, self.x.as_slice(), u, v, &mut self.yp);
        for (r, (&yi, &gi)) in y.iter().zip(&self.yp).enumerate() {
            self.e[r] = yi - gi;
        }
        if !self.e.iter().all(|z| z.is_finite()) || !self.h.iter().all(|z| z.is_finite()) {
            return Err(non_finite("the predicted output or its Jacobian"));
        }
        self.step.correct(&mut self.p, &self.h, &self.r)?;
        self.x.gemv(1.0, self.step.gain(), &self.e, 1.0);
        Ok(())
    }

    fn predict(&mut self, u: &[f64], v: &[f64]) -> Result<()> {
        check_inputs(self, None, u, v)?;
        let nx = self.model.nx();
        let rel = self.settings.linearize.rel_step;
        let s = self.settings;
        // F = dPhi/dx by central differences at x(k|k).
        for i in 0..nx {
            let xi = self.x[i];
            let h = diff_step(rel, xi);
            self.xp.copy_from_slice(self.x.as_slice());
            self.xp[i] = xi + h;
            let hp = self.xp[i] - xi;
            Self::transition(&mut self.integ, &self.model, &s, self.t, &mut self.xp, u, v)?;
            self.xm.copy_from_slice(self.x.as_slice());
            self.xm[i] = xi - h;
            let hm = xi - self.xm[i];
            Self::transition(&mut self.integ, &self.model, &s, self.t, &mut self.xm, u, v)?;
            for r in 0..nx {
                self.f[(r, i)] = (self.xp[r] - self.xm[r]) / (hp + hm);
            }
        }
        self.xp.copy_from_slice(self.x.as_slice());
        Self::transition(&mut self.integ, &self.model, &s, self.t, &mut self.xp, u, v)?;
        if !self.xp.iter().all(|z| z.is_finite()) || !self.f.iter().all(|z| z.is_finite()) {
            return Err(non_finite("the predicted state or its Jacobian"));
        }
        self.x.copy_from_slice(&self.xp);
        self.step.propagate(&mut self.p, &self.f, &self.w);
        self.t += s.dt;
        Ok(())
    }

    fn state(&self) -> &[f64] {
        self.x.as_slice()
    }

    fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Sets the state and restores the initial covariance `P0` (the time is
    /// kept; see [`ExtendedKalman::set_time`]).
    fn set_state(&mut self, x: &[f64]) -> Result<()> {
        check::len("estimator state", x, self.model.nx())?;
        check::finite("estimator state", x)?;
        self.x.copy_from_slice(x);
        self.p.copy_from(&self.p0);
        Ok(())
    }
}
