//! The time-varying Kalman filter: the gain from the covariance recursion,
//! step by step (converges to the steady-state gain of [`super::KalmanGain`]
//! when `(C, A)` is detectable and the noise excites every unit-circle mode).

use super::covariance::CovarianceStep;
use super::kalman::require_discrete;
use super::noise::{covariance, Noise};
use super::{check_inputs, vector, Estimator};
use crate::check;
use crate::error::Result;
use crate::model::LinearModel;
use nalgebra::{DMatrix, DVector};

/// The time-varying Kalman filter of a discrete [`LinearModel`].
///
/// [`Estimator::update`] (filter form, `x(k|k)`):
/// `S = C P C' + Rn`, `M(k) = P C' S^-1`,
/// `x(k|k) = x(k|k-1) + M(k) (y(k) - C x(k|k-1) - D u(k))`,
/// `P(k|k) = (I - M C) P (I - M C)' + M Rn M'` (Joseph form).
/// [`Estimator::predict`]: `x(k+1|k) = A x(k|k) + B u(k)`,
/// `P(k+1|k) = A P(k|k) A' + G Qn G'`.
///
/// ```
/// use nalgebra::{dmatrix, DMatrix};
/// use recede::estimate::{Estimator, Noise, TimeVaryingKalman};
/// use recede::LinearModel;
/// let m = LinearModel::discrete(dmatrix![1.0], dmatrix![0.0], dmatrix![1.0], dmatrix![0.0], 1.0)
///     .unwrap();
/// let mut kf = TimeVaryingKalman::new(m, &Noise::diagonal(&[0.0], &[1.0]), DMatrix::identity(1, 1))
///     .unwrap();
/// // A constant observed with unit noise and no process noise: the
/// // estimate is the running mean, P(k|k) = 1/(k + 1).
/// for (k, y) in [1.0, 3.0, 2.0].iter().enumerate() {
///     kf.update(&[*y], &[0.0], &[]).unwrap();
///     assert!((kf.covariance()[(0, 0)] - 1.0 / (k as f64 + 2.0)).abs() < 1e-15);
///     kf.predict(&[0.0], &[]).unwrap();
/// }
/// assert!((kf.state()[0] - 1.5).abs() < 1e-15); // (0 + 1 + 3 + 2) / 4, prior mean 0
/// ```
#[derive(Debug, Clone)]
pub struct TimeVaryingKalman {
    model: LinearModel,
    /// `G Qn G'`.
    w: DMatrix<f64>,
    r: DMatrix<f64>,
    p: DMatrix<f64>,
    p0: DMatrix<f64>,
    x: DVector<f64>,
    e: DVector<f64>,
    tmp: DVector<f64>,
    step: CovarianceStep,
}

impl TimeVaryingKalman {
    /// Starts at `x = 0` with the a-priori covariance `p0`.
    ///
    /// # Errors
    /// [`crate::MpcError::Setting`] for a continuous model or one without
    /// outputs; the errors of [`Noise::validate`]; `p0` not an `nx x nx`
    /// covariance: [`crate::MpcError::Dimension`],
    /// [`crate::MpcError::NonFinite`] or [`crate::MpcError::Covariance`].
    pub fn new(model: LinearModel, noise: &Noise, p0: DMatrix<f64>) -> Result<Self> {
        require_discrete(&model, "time-varying Kalman filter")?;
        let (nx, ny) = (model.nx(), model.ny());
        let w = noise.state_covariance(nx, ny)?;
        covariance("P0 (initial error covariance)", &p0, nx, false)?;
        Ok(TimeVaryingKalman {
            w,
            r: noise.measurement.clone(),
            p: p0.clone(),
            p0,
            x: DVector::zeros(nx),
            e: DVector::zeros(ny),
            tmp: DVector::zeros(nx),
            step: CovarianceStep::new(nx, ny),
            model,
        })
    }

    /// The gain `M(k)` of the last update (zero before the first).
    pub fn gain(&self) -> &DMatrix<f64> {
        self.step.gain()
    }

    /// The estimation model.
    pub fn model(&self) -> &LinearModel {
        &self.model
    }
}

impl Estimator for TimeVaryingKalman {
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
        // Invariant: the constructor checked that the model is discrete.
        self.model.dt.unwrap_or(f64::NAN)
    }

    fn update(&mut self, y: &[f64], u: &[f64], v: &[f64]) -> Result<()> {
        check_inputs(self, Some(y), u, v)?;
        let m = &self.model;
        self.e.copy_from_slice(y);
        self.e.gemv(-1.0, &m.c, &self.x, 1.0);
        self.e.gemv(-1.0, &m.d, &vector(u), 1.0);
        self.e.gemv(-1.0, &m.dd, &vector(v), 1.0);
        self.step.correct(&mut self.p, &m.c, &self.r)?;
        self.x.gemv(1.0, self.step.gain(), &self.e, 1.0);
        Ok(())
    }

    fn predict(&mut self, u: &[f64], v: &[f64]) -> Result<()> {
        check_inputs(self, None, u, v)?;
        let m = &self.model;
        self.tmp.gemv(1.0, &m.a, &self.x, 0.0);
        self.tmp.gemv(1.0, &m.b, &vector(u), 1.0);
        self.tmp.gemv(1.0, &m.bd, &vector(v), 1.0);
        self.x.copy_from(&self.tmp);
        self.step.propagate(&mut self.p, &m.a, &self.w);
        Ok(())
    }

    fn state(&self) -> &[f64] {
        self.x.as_slice()
    }

    fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// Sets the state and restores the initial covariance `P0`.
    fn set_state(&mut self, x: &[f64]) -> Result<()> {
        check::len("estimator state", x, self.model.nx())?;
        check::finite("estimator state", x)?;
        self.x.copy_from_slice(x);
        self.p.copy_from(&self.p0);
        Ok(())
    }
}
