//! The `[estimator]` table: state estimation and offset-free tracking in a
//! scenario (keys in `docs/scenarios.md`).
//!
//! With `kind = "kalman"` or `"ekf"` the controller no longer sees the
//! plant's state: the plant hands over its measured signals (the outputs
//! listed in `measured`, plus the `[disturbance]` noise), and the
//! controller is [`recede::estimate::OffsetFree`] around the linear MPC of
//! `[controller]`:
//!
//! - `kalman`: a steady-state Kalman filter on the controller's discrete
//!   linear model (in deviations from the operating point) augmented with
//!   the integrating disturbances of `disturbance`;
//! - `ekf`: an extended Kalman filter on the controller's nonlinear model
//!   (absolute coordinates) with the same disturbances, the linear MPC
//!   working in deviations as without an estimator.
//!
//! The linear MPC predicts with the disturbance estimate (the model's
//! disturbance inputs extended by `Bd`, `Cd`), so output limits and the
//! cost see the disturbed predictions. [`EstimateTap`] publishes the
//! estimate each control step used (for the CSV columns and the real-time
//! loop) without allocating.

use super::controller::{self, discretize, ControllerSpec, LinearSpec, Linearization};
use super::doc::Doc;
use super::plant::{ModelKind, PlantModel};
use crate::error::Result;
use crate::plant::Plant;
use nalgebra::DMatrix;
use recede::estimate::{
    covariance, DisturbanceModel, DisturbedDynamics, EkfSettings, Estimator, EstimatorForm,
    ExtendedKalman, KalmanFilter, Noise, OffsetFree,
};
use recede::integrate::IntegratorKind;
use recede::{ControlOutput, Controller, Dynamics, LinearModel, MpcError};
use recede_plants::helicopter::Helicopter;
use recede_plants::ode::OdeModel;
use recede_plants::pendulum::Pendulum;
use recede_plants::state_space::StateSpace;
use serde::Deserialize;
use std::sync::{Arc, Mutex};

mod construct;
mod plant_tap;
#[allow(unused_imports)]
pub use construct::*;
#[allow(unused_imports)]
pub use plant_tap::*;

/// `kind` of the `[estimator]` table.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EstimatorKind {
    /// Steady-state Kalman filter on the linear model.
    Kalman,
    /// Extended Kalman filter on the nonlinear model.
    Ekf,
    /// No estimator: the controller sees the plant's state (default).
    #[default]
    None,
}

/// `disturbance` of the `[estimator]` table (`recede::estimate::DisturbanceModel`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DisturbanceKind {
    /// No disturbance states (a plain estimator: not offset-free).
    None,
    /// One integrating disturbance per input (`u + d` enters the plant).
    Input,
    /// One integrating disturbance per measured output (`y + d`; the MPC
    /// Toolbox default).
    #[default]
    Output,
}

impl DisturbanceKind {
    fn model(self) -> DisturbanceModel {
        match self {
            DisturbanceKind::None => DisturbanceModel::None,
            DisturbanceKind::Input => DisturbanceModel::Input,
            DisturbanceKind::Output => DisturbanceModel::Output,
        }
    }
}

/// `form`: which estimate the controller uses at time k.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FormSpec {
    /// `x(k|k)` (default).
    #[default]
    Filter,
    /// `x(k|k-1)`.
    Predictor,
}

/// A covariance: a list of variances (the diagonal) or the rows of the matrix.
#[derive(Debug, Clone, Deserialize)]
#[serde(
    untagged,
    expecting = "a list of variances [..] (the diagonal) or the rows of a matrix [[..], ..]"
)]
pub enum CovarianceSpec {
    /// `[s1, s2, ...]`: a diagonal matrix.
    Diagonal(Vec<f64>),
    /// `[[..], [..]]`: the full matrix, row by row.
    Rows(Vec<Vec<f64>>),
}

impl CovarianceSpec {
    /// The matrix (rows of unequal length are an error).
    ///
    /// # Errors
    /// A reason if the rows have unequal lengths.
    pub fn matrix(&self) -> std::result::Result<DMatrix<f64>, String> {
        match self {
            CovarianceSpec::Diagonal(d) => Ok(DMatrix::from_diagonal(
                &nalgebra::DVector::from_column_slice(d),
            )),
            CovarianceSpec::Rows(rows) => {
                let n = rows.len();
                let m = rows.first().map_or(0, Vec::len);
                if let Some(i) = rows.iter().position(|r| r.len() != m) {
                    return Err(format!(
                        "row {i} has {} entries, row 0 has {m}",
                        rows[i].len()
                    ));
                }
                Ok(DMatrix::from_fn(n, m, |i, j| rows[i][j]))
            }
        }
    }
}

/// The `[estimator]` table.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EstimatorSpec {
    /// `"kalman"`, `"ekf"` or `"none"`.
    pub kind: EstimatorKind,
    /// Integrating disturbances (default `"output"`).
    #[serde(default)]
    pub disturbance: DisturbanceKind,
    /// `Qn`: covariance of the process noise per sample (nx), required.
    #[serde(default)]
    pub process_noise: Option<CovarianceSpec>,
    /// `Rn`: covariance of the measurement noise (one per measured signal);
    /// default: the squares of `[disturbance] noise_std`.
    #[serde(default)]
    pub measurement_noise: Option<CovarianceSpec>,
    /// `Qd`: covariance of the disturbances' random-walk increments (nd),
    /// required with disturbances.
    #[serde(default)]
    pub disturbance_noise: Option<CovarianceSpec>,
    /// `P0` of the extended Kalman filter (nx + nd; default identity).
    #[serde(default)]
    pub initial_covariance: Option<CovarianceSpec>,
    /// Indices of the controller's outputs that are measured (default: all;
    /// the helicopter: `[0, 2, 4]`, the encoder angles).
    #[serde(default)]
    pub measured: Option<Vec<usize>>,
    /// Initial state estimate (nx, default the plant's initial state); the
    /// disturbance estimate starts at zero.
    #[serde(default)]
    pub initial_state: Option<Vec<f64>>,
    /// `"filter"` (default) or `"predictor"`.
    #[serde(default)]
    pub form: FormSpec,
    /// EKF integrator (default `"rk4"`).
    #[serde(default)]
    pub integrator: Option<IntegratorKind>,
    /// EKF integrator steps per sample (default 1).
    #[serde(default)]
    pub substeps: Option<usize>,
}

/// Most outputs of a model the extended Kalman filter measures a selection of.
pub const MAX_EKF_OUTPUTS: usize = 64;

/// The nonlinear models of a scenario as one [`Dynamics`] type.
#[derive(Debug, Clone)]
enum AnyModel {
    Pendulum(Pendulum),
    Helicopter(Helicopter),
    Ode(OdeModel),
    Linear(StateSpace),
}

macro_rules! any {
    ($s:expr, $m:ident => $e:expr) => {
        match $s {
            AnyModel::Pendulum($m) => $e,
            AnyModel::Helicopter($m) => $e,
            AnyModel::Ode($m) => $e,
            AnyModel::Linear($m) => $e,
        }
    };
}

impl Dynamics for AnyModel {
    fn nx(&self) -> usize {
        any!(self, m => m.nx())
    }
    fn nu(&self) -> usize {
        any!(self, m => m.nu())
    }
    fn nv(&self) -> usize {
        any!(self, m => m.nv())
    }
    fn ny(&self) -> usize {
        any!(self, m => m.ny())
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        any!(self, m => m.rhs(t, x, u, v, dx))
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        any!(self, m => m.output(t, x, u, v, y))
    }
}

/// A model whose outputs are a selection of another's (a stack buffer of
/// [`MAX_EKF_OUTPUTS`]: `output` does not allocate).
#[derive(Debug, Clone)]
struct Selected {
    inner: AnyModel,
    measured: Vec<usize>,
}

impl Dynamics for Selected {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn nv(&self) -> usize {
        self.inner.nv()
    }
    fn ny(&self) -> usize {
        self.measured.len()
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        self.inner.rhs(t, x, u, v, dx)
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        let mut all = [0.0; MAX_EKF_OUTPUTS];
        let n = self.inner.ny().min(MAX_EKF_OUTPUTS);
        self.inner.output(t, x, u, v, &mut all[..n]);
        for (yi, &i) in y.iter_mut().zip(&self.measured) {
            *yi = all[i];
        }
    }
}

/// What [`build`] makes.
pub struct Estimating {
    /// The controller: takes the measured signals.
    pub controller: Box<dyn Controller>,
    /// The estimate each control step used.
    pub tap: EstimateTap,
    /// The plant wrapped to hand over the measured signals.
    pub plant: Box<dyn Plant>,
    /// Indices of the measured signals among the plant's sensed signals
    /// when they come from its sensors (the helicopter), else `None`.
    pub sensed: Option<Vec<usize>>,
    /// One line for `recede check`.
    pub summary: String,
}

fn first_word(s: &str) -> &str {
    s.split(' ').next().unwrap_or(s)
}

fn name_or(names: &[String], i: usize, p: &str) -> String {
    names
        .get(i)
        .map(|s| first_word(s).to_string())
        .filter(|s| !s.is_empty())
        .unwrap_or_else(|| format!("{p}{i}"))
}

/// Reads a covariance at `key` and checks it is `n x n`, symmetric and
/// positive semi-definite (`strict`: definite), as the library's
/// [`covariance`] does; every failure is an error at `key`.
fn read_covariance(
    doc: &Doc<'_>,
    key: &str,
    what: &str,
    spec: &CovarianceSpec,
    n: usize,
    strict: bool,
) -> Result<DMatrix<f64>> {
    let m = spec.matrix().map_err(|r| doc.error(key, r))?;
    if m.nrows() != n || m.ncols() != n {
        return Err(doc.error(
            key,
            format!(
                "{what}: expected {n} variances or {n} x {n} rows, got {}",
                if matches!(spec, CovarianceSpec::Diagonal(_)) {
                    format!("{} variances", m.nrows())
                } else {
                    format!("{} x {}", m.nrows(), m.ncols())
                }
            ),
        ));
    }
    covariance(what, &m, n, strict).map_err(|e| doc.error(key, e.to_string()))?;
    Ok(m)
}

fn block_diag(a: &DMatrix<f64>, b: &DMatrix<f64>) -> DMatrix<f64> {
    let (n, m) = (a.nrows(), b.nrows());
    let mut s = DMatrix::zeros(n + m, n + m);
    s.view_mut((0, 0), (n, n)).copy_from(a);
    s.view_mut((n, n), (m, m)).copy_from(b);
    s
}

/// The inputs of [`build`] that come from the rest of the scenario.
pub struct Context<'a> {
    /// The `[controller]` table.
    pub controller: &'a ControllerSpec,
    /// The plant's model.
    pub plant_model: &'a PlantModel,
    /// The controller's model (the plant's without `[controller.model]`).
    pub ctrl_model: &'a PlantModel,
    /// The simulated plant (before noise and input disturbances).
    pub plant: Box<dyn Plant>,
    /// Size limits of the scenario.
    pub limits: &'a super::limits::Limits,
    /// `[disturbance] noise_std`, if given.
    pub noise_std: Option<&'a [f64]>,
}
