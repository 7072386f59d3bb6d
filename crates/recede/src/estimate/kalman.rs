//! The steady-state (stationary) Kalman filter: constant gains from the
//! filter Riccati equation, as MATLAB's `dlqe` and `kalman` compute them.

use super::noise::Noise;
use super::{check_inputs, vector, Estimator};
use crate::analysis::dlqr;
use crate::check;
use crate::error::{MpcError, Result};
use crate::model::LinearModel;
use nalgebra::{DMatrix, DVector};

/// The steady-state Kalman gains of `x(k+1) = A x + B u + G w`,
/// `y = C x + D u + e` (see [`Noise`]).
///
/// `P` is the stabilising solution of the filter DARE
///
/// ```text
/// P = A P A' - A P C' (C P C' + Rn)^-1 C P A' + G Qn G',
/// ```
///
/// the covariance of the a-priori error `x(k) - x(k|k-1)`. Then
/// `M = P C' (C P C' + Rn)^-1` (MATLAB `dlqe`'s `M`, the innovation gain of
/// the filter form), `L = A M` (the predictor gain; MATLAB `kalman`'s `L`
/// and python-control `dlqe`'s `L`) and `Z = (I - M C) P` (the a-posteriori
/// error covariance). The DARE is the dual of the regulator one and is
/// solved by [`dlqr`]`(A', C', G Qn G', Rn)`.
#[derive(Debug, Clone, PartialEq)]
pub struct KalmanGain {
    /// Innovation (filter-form) gain `M` (nx x ny).
    pub m: DMatrix<f64>,
    /// Predictor-form gain `L = A M` (nx x ny).
    pub l: DMatrix<f64>,
    /// A-priori error covariance `P` (nx x nx), the DARE solution.
    pub p: DMatrix<f64>,
    /// A-posteriori error covariance `Z = (I - M C) P` (nx x nx).
    pub z: DMatrix<f64>,
    /// Relative residual of the DARE at `P` (as [`crate::analysis::dare_residual`]).
    pub residual: f64,
}

impl KalmanGain {
    /// Solves the filter DARE for a discrete `model` (only `A` and `C` are
    /// used) and the noise covariances.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::estimate::{KalmanGain, Noise};
    /// use recede::LinearModel;
    /// // Scalar random walk x+ = x + w, y = x + e, q = r = 1: p^2 = p + 1.
    /// let m = LinearModel::discrete(dmatrix![1.0], dmatrix![0.0], dmatrix![1.0], dmatrix![0.0], 1.0)
    ///     .unwrap();
    /// let k = KalmanGain::new(&m, &Noise::diagonal(&[1.0], &[1.0])).unwrap();
    /// let p = (1.0 + 5f64.sqrt()) / 2.0;
    /// assert!((k.p[(0, 0)] - p).abs() < 1e-12 && (k.m[(0, 0)] - p / (p + 1.0)).abs() < 1e-12);
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] for a continuous model or one without outputs;
    /// the errors of [`Noise::validate`]; [`MpcError::NotDetectable`] if
    /// `(C, A)` is not detectable ([`super::check_detectable`]);
    /// [`MpcError::Numerical`] if the DARE has no stabilising solution (a
    /// mode on the unit circle that the process noise does not excite) or
    /// does not converge.
    pub fn new(model: &LinearModel, noise: &Noise) -> Result<Self> {
        require_discrete(model, "steady-state Kalman filter")?;
        let (nx, ny) = (model.nx(), model.ny());
        let w = noise.state_covariance(nx, ny)?;
        let rn = &noise.measurement;
        super::check_detectable("the estimation model (C, A)", &model.a, &model.c)?;
        let lqr = dlqr(&model.a.transpose(), &model.c.transpose(), &w, rn).map_err(|e| {
            MpcError::numerical(
                "steady-state Kalman gain (filter DARE)",
                format!("{e} (is every mode on the unit circle excited by the process noise?)"),
            )
        })?;
        let p = lqr.p;
        let s = &model.c * &p * model.c.transpose() + rn;
        let s = (&s + s.transpose()) * 0.5;
        let chol = s.cholesky().ok_or_else(|| {
            MpcError::numerical(
                "steady-state Kalman gain",
                "C P C' + Rn is not positive definite",
            )
        })?;
        // M' = S^-1 C P (S and P symmetric).
        let m = chol.solve(&(&model.c * &p)).transpose();
        let l = &model.a * &m;
        let z = (DMatrix::identity(nx, nx) - &m * &model.c) * &p;
        let z = (&z + z.transpose()) * 0.5;
        Ok(KalmanGain {
            m,
            l,
            p,
            z,
            residual: lqr.residual,
        })
    }
}

pub(crate) fn require_discrete(model: &LinearModel, what: &str) -> Result<f64> {
    let dt = model.dt.ok_or_else(|| {
        MpcError::setting(
            "dt",
            format!("{what}: the model must be discrete (apply zoh first)"),
        )
    })?;
    if model.ny() == 0 {
        return Err(MpcError::setting(
            "ny",
            format!("{what}: the model has no outputs to estimate from"),
        ));
    }
    Ok(dt)
}

/// The steady-state Kalman filter with the constant gains of [`KalmanGain`].
///
/// Filter (current-estimator) form, the controller uses `x(k|k)`:
/// `x(k|k) = x(k|k-1) + M (y(k) - C x(k|k-1) - D u(k))`
/// ([`Estimator::update`]), then `x(k+1|k) = A x(k|k) + B u(k)`
/// ([`Estimator::predict`]). The predictor form
/// `x(k+1|k) = A x(k|k-1) + B u(k) + L (y(k) - C x(k|k-1))`, `L = A M`, is the
/// same recursion read before the update (see the module docs).
///
/// ```
/// use nalgebra::dmatrix;
/// use recede::estimate::{Estimator, KalmanFilter, Noise};
/// use recede::LinearModel;
/// let m = LinearModel::discrete(dmatrix![1.0, 0.1; 0.0, 1.0], dmatrix![0.005; 0.1],
///     dmatrix![1.0, 0.0], dmatrix![0.0], 0.1).unwrap();
/// let mut kf = KalmanFilter::new(m, &Noise::diagonal(&[1e-4, 1e-2], &[1e-2])).unwrap();
/// for _ in 0..200 {
///     kf.update(&[1.0], &[0.0], &[]).unwrap();
///     kf.predict(&[0.0], &[]).unwrap();
/// }
/// assert!((kf.state()[0] - 1.0).abs() < 1e-6 && kf.state()[1].abs() < 1e-6);
/// ```
#[derive(Debug, Clone)]
pub struct KalmanFilter {
    model: LinearModel,
    gain: KalmanGain,
    x: DVector<f64>,
    /// Innovation `y - C x - D u - Dv v` of the last update.
    e: DVector<f64>,
    tmp: DVector<f64>,
    corrected: bool,
}

impl KalmanFilter {
    /// Computes the gains ([`KalmanGain::new`]) and starts at `x = 0`.
    ///
    /// # Errors
    /// As [`KalmanGain::new`].
    pub fn new(model: LinearModel, noise: &Noise) -> Result<Self> {
        let gain = KalmanGain::new(&model, noise)?;
        let (nx, ny) = (model.nx(), model.ny());
        Ok(KalmanFilter {
            model,
            gain,
            x: DVector::zeros(nx),
            e: DVector::zeros(ny),
            tmp: DVector::zeros(nx),
            corrected: false,
        })
    }

    /// The gains and covariances.
    pub fn gain(&self) -> &KalmanGain {
        &self.gain
    }

    /// The estimation model.
    pub fn model(&self) -> &LinearModel {
        &self.model
    }

    /// The innovation `y(k) - C x(k|k-1) - D u(k) - Dv v(k)` of the last
    /// update.
    pub fn innovation(&self) -> &[f64] {
        self.e.as_slice()
    }
}

impl Estimator for KalmanFilter {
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
        self.x.gemv(1.0, &self.gain.m, &self.e, 1.0);
        self.corrected = true;
        Ok(())
    }

    fn predict(&mut self, u: &[f64], v: &[f64]) -> Result<()> {
        check_inputs(self, None, u, v)?;
        let m = &self.model;
        self.tmp.gemv(1.0, &m.a, &self.x, 0.0);
        self.tmp.gemv(1.0, &m.b, &vector(u), 1.0);
        self.tmp.gemv(1.0, &m.bd, &vector(v), 1.0);
        self.x.copy_from(&self.tmp);
        self.corrected = false;
        Ok(())
    }

    fn state(&self) -> &[f64] {
        self.x.as_slice()
    }

    fn covariance(&self) -> &DMatrix<f64> {
        if self.corrected {
            &self.gain.z
        } else {
            &self.gain.p
        }
    }

    fn set_state(&mut self, x: &[f64]) -> Result<()> {
        check::len("estimator state", x, self.model.nx())?;
        check::finite("estimator state", x)?;
        self.x.copy_from_slice(x);
        self.corrected = false;
        Ok(())
    }
}
