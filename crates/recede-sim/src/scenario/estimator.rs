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

/// Where the measured signals of a plant come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeasurementSource {
    /// The plant's sensors ([`Plant::measure`]: the helicopter's encoders
    /// and filtered rates), in the order of the controller's outputs.
    Sensors,
    /// The plant's outputs `y = g(x, u)` ([`Plant::outputs`]), at the input
    /// applied before the measurement.
    Outputs,
}

/// A plant that hands over a selection of its outputs (or sensed signals)
/// as its measurement. The buffers are allocated once.
pub struct MeasuredPlant {
    inner: Box<dyn Plant>,
    source: MeasurementSource,
    measured: Vec<usize>,
    u: Vec<f64>,
    buf: std::sync::Mutex<Vec<f64>>,
}

impl MeasuredPlant {
    /// Wraps `inner`; `measured` indexes its sensed signals or outputs.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if an index is beyond the plant's signals.
    pub fn new(
        inner: Box<dyn Plant>,
        source: MeasurementSource,
        measured: Vec<usize>,
    ) -> recede::Result<Self> {
        let n = match source {
            MeasurementSource::Sensors => inner.ny(),
            MeasurementSource::Outputs => inner.n_outputs(),
        };
        if let Some(&i) = measured.iter().find(|&&i| i >= n) {
            return Err(MpcError::dim("measured signal index (below)", n, i));
        }
        Ok(MeasuredPlant {
            u: vec![0.0; inner.nu()],
            buf: Mutex::new(vec![0.0; n]),
            inner,
            source,
            measured,
        })
    }
}

impl Plant for MeasuredPlant {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.measured.len()
    }
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn set_state(&mut self, x: &[f64]) {
        self.inner.set_state(x)
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        recede::check::len("plant input u", u, self.u.len())?;
        self.inner.advance(t, dt, u)?;
        self.u.copy_from_slice(u);
        Ok(())
    }
    fn measure(&self, y: &mut [f64]) {
        // The lock is only ever taken here (never held across calls): a
        // poisoned lock still holds plain numbers.
        let mut buf = self.buf.lock().unwrap_or_else(|e| e.into_inner());
        match self.source {
            MeasurementSource::Sensors => self.inner.measure(&mut buf),
            MeasurementSource::Outputs => self.inner.outputs(&self.u, &mut buf),
        }
        for (yi, &i) in y.iter_mut().zip(&self.measured) {
            *yi = buf[i];
        }
    }
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }
    fn outputs(&self, u: &[f64], y: &mut [f64]) {
        self.inner.outputs(u, y)
    }
}

#[derive(Debug)]
struct TapState {
    /// Control steps published so far.
    count: u64,
    values: Vec<f64>,
}

/// The estimate the controller's last step used, `[x; d]` in the plant's
/// units (the operating point added back), shared with whoever records it
/// (the CSV columns, the real-time loop's tests). Publishing copies into a
/// preallocated buffer: no allocation in the control step.
#[derive(Debug, Clone)]
pub struct EstimateTap {
    names: Vec<String>,
    nx: usize,
    shared: Arc<Mutex<TapState>>,
}

impl EstimateTap {
    fn new(names: Vec<String>, nx: usize) -> Self {
        let n = names.len();
        EstimateTap {
            names,
            nx,
            shared: Arc::new(Mutex::new(TapState {
                count: 0,
                values: vec![0.0; n],
            })),
        }
    }

    /// Column names: `<state>_hat` for the states, then `d_<input>_hat` or
    /// `d_<output>_hat` for the disturbances.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of state estimates (the first entries; the rest are disturbances).
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Copies the latest estimate into `out` (resized to the number of
    /// names) and returns how many control steps have published one (0:
    /// `out` is the initial estimate).
    pub fn read(&self, out: &mut Vec<f64>) -> u64 {
        let g = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        out.clear();
        out.extend_from_slice(&g.values);
        g.count
    }

    fn publish(&self, values: &[f64], shift: &[f64]) {
        let mut g = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        for ((o, v), s) in g.values.iter_mut().zip(values).zip(shift) {
            *o = v + s;
        }
        g.count += 1;
    }
}

/// `Box<dyn Controller>` as a [`Controller`] (for [`OffsetFree`]).
struct DynController(Box<dyn Controller>);

impl Controller for DynController {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn ny(&self) -> usize {
        self.0.ny()
    }
    fn horizon(&self) -> usize {
        self.0.horizon()
    }
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    fn applied(&self) -> usize {
        self.0.applied()
    }
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        self.0.control(t, x, reference, disturbance)
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn last_qp(&self) -> Option<recede::linear::QpView<'_>> {
        self.0.last_qp()
    }
}

/// [`OffsetFree`] that publishes the estimate each step used to a tap.
struct Tapped<C: Controller, E: Estimator> {
    inner: OffsetFree<C, E>,
    tap: EstimateTap,
    /// Added to the published estimate (the operating point of a filter in
    /// deviations; zero for the disturbances).
    shift: Vec<f64>,
    u: Vec<f64>,
    plan: Vec<f64>,
    predicted: Vec<f64>,
}

impl<C: Controller, E: Estimator> Tapped<C, E> {
    fn new(inner: OffsetFree<C, E>, tap: EstimateTap, shift: Vec<f64>) -> Self {
        let (l, ny, nu, n) = (inner.horizon(), inner.ny(), inner.nu(), inner.applied());
        Tapped {
            u: Vec::with_capacity(n * nu),
            plan: Vec::with_capacity(l * nu),
            predicted: Vec::with_capacity(l * ny),
            inner,
            tap,
            shift,
        }
    }
}

impl<C: Controller, E: Estimator> Controller for Tapped<C, E> {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn applied(&self) -> usize {
        self.inner.applied()
    }
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        let stats = {
            let out = self.inner.control(t, x, reference, disturbance)?;
            // Copied so that the estimate can be read after the call; the
            // buffers reach their sizes on the first call (capacities set
            // in `new`) and are reused.
            self.u.clear();
            self.u.extend_from_slice(out.u);
            self.plan.clear();
            self.plan.extend_from_slice(out.plan);
            self.predicted.clear();
            self.predicted.extend_from_slice(out.predicted);
            out.stats
        };
        self.tap.publish(self.inner.used_estimate(), &self.shift);
        Ok(ControlOutput {
            u: &self.u,
            plan: &self.plan,
            predicted: &self.predicted,
            stats,
        })
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn last_qp(&self) -> Option<recede::linear::QpView<'_>> {
        self.inner.controller().last_qp()
    }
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

/// Builds the estimator, the offset-free controller around the linear MPC
/// of `[controller]`, and the measuring plant (`spec.kind` is not `None`).
///
/// # Errors
/// [`crate::SimError::Scenario`] at the offending key: a nonlinear
/// controller, bad indices, bad covariances (size, symmetry, definiteness),
/// an undetectable disturbance model, and the controller's own errors.
pub fn build(spec: &EstimatorSpec, doc: &Doc<'_>, cx: Context<'_>) -> Result<Estimating> {
    let ControllerSpec::Linear(ls) = cx.controller else {
        return Err(doc.error(
            "estimator.kind",
            "an estimator works with [controller] kind = \"linear\" (nonlinear MPC with an \
             estimator is not supported)",
        ));
    };
    let model = cx.ctrl_model;
    let (nx, nu, ny) = model.kind.dims();
    let helicopter = matches!(model.kind, ModelKind::Helicopter(..));
    // Which outputs are measured.
    let measured = match &spec.measured {
        Some(m) => m.clone(),
        None if helicopter => vec![0, 2, 4],
        None => (0..ny).collect(),
    };
    if measured.is_empty() {
        return Err(doc.error("estimator.measured", "at least one output must be measured"));
    }
    for (j, &i) in measured.iter().enumerate() {
        if i >= ny {
            return Err(doc.error(
                &format!("estimator.measured[{j}]"),
                format!("output index {i}: the controller's model has {ny} outputs (0..{ny})"),
            ));
        }
        if measured[..j].contains(&i) {
            return Err(doc.error(
                &format!("estimator.measured[{j}]"),
                format!("output {i} is listed twice"),
            ));
        }
    }
    let nm = measured.len();
    // The linear model as the controller builds it.
    let op = ls.operating_point.clone().unwrap_or_default();
    let x_op = op.x.unwrap_or_else(|| vec![0.0; nx]);
    let u_op = op.u.unwrap_or_else(|| vec![0.0; nu]);
    for (k, v, n) in [("x", &x_op, nx), ("u", &u_op, nu)] {
        let key = format!("controller.operating_point.{k}");
        if v.len() != n || v.iter().any(|x| !x.is_finite()) {
            return Err(doc.error(&key, format!("expected {n} finite entries, got {v:?}")));
        }
    }
    let analytic = ls.linearization == Linearization::Analytic;
    if analytic
        && !matches!(
            model.kind,
            ModelKind::Pendulum(_) | ModelKind::Helicopter(..)
        )
    {
        return Err(doc.error(
            "controller.linearization",
            format!(
                "the {} plant has no analytic linear model; use \"numerical\"",
                model.kind.name()
            ),
        ));
    }
    let lin = model
        .linear(&x_op, &u_op, analytic)
        .map_err(|e| doc.error("controller.operating_point", e.to_string()))?;
    let lin = match lin.dt {
        Some(dt) if (dt - ls.dt).abs() > 1e-9 * dt => {
            return Err(doc.error(
                "controller.dt",
                format!(
                "the model is discrete with dt = {dt} s; the controller's dt must equal it, got {}",
                ls.dt
            ),
            ))
        }
        Some(_) => lin,
        None => discretize(&lin, ls.dt, ls.discretization)
            .map_err(|e| doc.error("controller.dt", e.to_string()))?,
    };
    let y_op = if matches!(model.kind, ModelKind::Linear(_)) && ls.operating_point.is_none() {
        vec![0.0; ny]
    } else {
        model.output_at(&x_op, &u_op)
    };
    let ym_op: Vec<f64> = measured.iter().map(|&i| y_op[i]).collect();
    let dt = Some(ls.dt);
    let c_m = DMatrix::from_fn(nm, nx, |i, j| lin.c[(measured[i], j)]);
    let d_m = DMatrix::from_fn(nm, nu, |i, j| lin.d[(measured[i], j)]);
    let lib = |e: MpcError| doc.error("estimator", e.to_string());
    let measurement_model = LinearModel::new(
        lin.a.clone(),
        lin.b.clone(),
        DMatrix::zeros(nx, 0),
        c_m,
        d_m,
        DMatrix::zeros(nm, 0),
        dt,
    )
    .map_err(lib)?;
    // Disturbance model and detectability (on the measured outputs).
    let dm = spec.disturbance.model();
    let aug = dm
        .augment(&measurement_model)
        .map_err(|e| doc.error("estimator.disturbance", e.to_string()))?;
    let nd = aug.nd();
    // The controller's prediction model: the disturbances as its
    // disturbance inputs, Bd into the state, Cd into every controlled output.
    let cd = match spec.disturbance {
        DisturbanceKind::None => DMatrix::zeros(ny, 0),
        DisturbanceKind::Input => lin.d.clone(),
        DisturbanceKind::Output => {
            DMatrix::from_fn(ny, nd, |i, j| if measured[j] == i { 1.0 } else { 0.0 })
        }
    };
    let ctrl_lin = LinearModel::new(
        lin.a.clone(),
        lin.b.clone(),
        aug.state_map.clone(),
        lin.c.clone(),
        lin.d.clone(),
        cd,
        dt,
    )
    .map_err(lib)?;
    // Noise covariances.
    let qn = match &spec.process_noise {
        Some(s) => read_covariance(
            doc,
            "estimator.process_noise",
            "Qn (process noise covariance)",
            s,
            nx,
            false,
        )?,
        None => {
            return Err(doc.error(
                "estimator",
                format!("missing: process_noise (Qn, {nx} variances or {nx} x {nx} rows)"),
            ))
        }
    };
    let rn = match (&spec.measurement_noise, cx.noise_std) {
        (Some(s), _) => read_covariance(
            doc,
            "estimator.measurement_noise",
            "Rn (measurement noise covariance)",
            s,
            nm,
            true,
        )?,
        (None, Some(std)) => {
            if std.len() != nm {
                return Err(doc.error(
                    "disturbance.noise_std",
                    format!(
                        "with an estimator the noise is on the {nm} measured signals, got {} values",
                        std.len()
                    ),
                ));
            }
            let var: Vec<f64> = std.iter().map(|s| s * s).collect();
            read_covariance(
                doc,
                "disturbance.noise_std",
                "Rn (measurement noise covariance, from noise_std^2)",
                &CovarianceSpec::Diagonal(var),
                nm,
                true,
            )?
        }
        (None, None) => {
            return Err(doc.error(
                "estimator",
                format!(
                    "missing: measurement_noise (Rn, {nm} variances of the measured signals), \
                     or [disturbance] noise_std"
                ),
            ))
        }
    };
    let qd = match (&spec.disturbance_noise, nd) {
        (_, 0) => DMatrix::zeros(0, 0),
        (Some(s), _) => read_covariance(
            doc,
            "estimator.disturbance_noise",
            "Qd (disturbance noise covariance)",
            s,
            nd,
            false,
        )?,
        (None, _) => {
            return Err(doc.error(
                "estimator",
                format!(
                "missing: disturbance_noise (Qd, {nd} variances of the disturbances' increments)"
            ),
            ))
        }
    };
    let noise = Noise::new(qn.clone(), rn.clone());
    // Initial estimate: the plant's initial state (a file states it).
    let x0: Vec<f64> = match &spec.initial_state {
        Some(v) => {
            if v.len() != nx || v.iter().any(|x| !x.is_finite()) {
                return Err(doc.error(
                    "estimator.initial_state",
                    format!("expected {nx} finite values, got {v:?}"),
                ));
            }
            v.clone()
        }
        None if cx.plant_model.x0.len() == nx => cx.plant_model.x0.clone(),
        None => model.x0.clone(),
    };
    // The inner linear MPC on the prediction model, in deviations.
    let shifted = |v: &Option<Vec<f64>>, op: &[f64]| {
        v.as_ref()
            .map(|v| v.iter().zip(op).map(|(a, b)| a - b).collect::<Vec<f64>>())
    };
    let mut inner_spec: LinearSpec = ls.clone();
    inner_spec.operating_point = None;
    inner_spec.linearization = Linearization::Numerical;
    inner_spec.model = None;
    if let Some(c) = &mut inner_spec.constraints {
        if c.u_min.as_ref().is_some_and(|v| v.len() == nu) {
            c.u_min = shifted(&c.u_min, &u_op);
        }
        if c.u_max.as_ref().is_some_and(|v| v.len() == nu) {
            c.u_max = shifted(&c.u_max, &u_op);
        }
        if c.y_min.as_ref().is_some_and(|v| v.len() == ny) {
            c.y_min = shifted(&c.y_min, &y_op);
        }
        if c.y_max.as_ref().is_some_and(|v| v.len() == ny) {
            c.y_max = shifted(&c.y_max, &y_op);
        }
    }
    let ctrl_pm = PlantModel {
        kind: ModelKind::Linear(ctrl_lin),
        states: model.states.clone(),
        inputs: model.inputs.clone(),
        outputs: model.outputs.clone(),
        x0: vec![0.0; nx],
    };
    let mpc = DynController(controller::build(
        &ControllerSpec::Linear(inner_spec),
        doc,
        &ctrl_pm,
        None,
        cx.limits,
    )?);
    let form = match spec.form {
        FormSpec::Filter => EstimatorForm::Filter,
        FormSpec::Predictor => EstimatorForm::Predictor,
    };
    // Names of the published estimate.
    let mut names: Vec<String> = (0..nx)
        .map(|i| format!("{}_hat", name_or(&model.states, i, "x")))
        .collect();
    match spec.disturbance {
        DisturbanceKind::None => {}
        DisturbanceKind::Input => {
            names.extend((0..nd).map(|j| format!("d_{}_hat", name_or(&model.inputs, j, "u"))));
        }
        DisturbanceKind::Output => names.extend(
            measured
                .iter()
                .map(|&i| format!("d_{}_hat", name_or(&model.outputs, i, "y"))),
        ),
    }
    let tap = EstimateTap::new(names, nx);
    let zero_op = x_op.iter().chain(&u_op).chain(&y_op).all(|v| *v == 0.0);
    let (controller, what): (Box<dyn Controller>, String) = match spec.kind {
        EstimatorKind::None => unreachable_none(doc)?,
        EstimatorKind::Kalman => {
            let aug_noise = aug.noise(&noise, &qd).map_err(lib)?;
            let mut kf = KalmanFilter::new(aug.model.clone(), &aug_noise)
                .map_err(|e| doc.error("estimator", e.to_string()))?;
            let mut xa: Vec<f64> = x0.iter().zip(&x_op).map(|(a, b)| a - b).collect();
            xa.resize(nx + nd, 0.0);
            kf.set_state(&xa).map_err(lib)?;
            let of = OffsetFree::new(mpc, kf, nd, 0, form).map_err(lib)?;
            let mut shift = x_op.clone();
            shift.resize(nx + nd, 0.0);
            let tapped = Tapped::new(of, tap.clone(), shift);
            let c: Box<dyn Controller> = if zero_op {
                Box::new(tapped)
            } else {
                Box::new(controller::Offset::new(
                    tapped,
                    ym_op.clone(),
                    u_op.clone(),
                    y_op.clone(),
                ))
            };
            (
                c,
                "steady-state Kalman filter on the linear model".to_string(),
            )
        }
        EstimatorKind::Ekf => {
            let any = match &model.kind {
                ModelKind::Pendulum(p) => AnyModel::Pendulum(*p),
                ModelKind::Helicopter(h, ..) => AnyModel::Helicopter(*h),
                ModelKind::Ode(m) => AnyModel::Ode(m.clone()),
                ModelKind::Linear(m) if m.is_discrete() => {
                    return Err(doc.error(
                        "estimator.kind",
                        "the extended Kalman filter integrates a continuous model; this \
                         state_space model is discrete: use kind = \"kalman\"",
                    ))
                }
                ModelKind::Linear(m) => AnyModel::Linear(StateSpace::new(m.clone())),
            };
            if any.ny() > MAX_EKF_OUTPUTS {
                return Err(doc.error(
                    "estimator.kind",
                    format!(
                        "the extended Kalman filter measures models of at most {MAX_EKF_OUTPUTS} \
                         outputs, this one has {}",
                        any.ny()
                    ),
                ));
            }
            let sel = Selected {
                inner: any,
                measured: measured.clone(),
            };
            let dd = DisturbedDynamics::new(sel, &dm)
                .map_err(|e| doc.error("estimator.disturbance", e.to_string()))?;
            dd.check_detectable_at(0.0, &x_op, &u_op, &[], ls.dt)
                .map_err(|e| doc.error("estimator.disturbance", e.to_string()))?;
            let p0 = match &spec.initial_covariance {
                Some(s) => read_covariance(
                    doc,
                    "estimator.initial_covariance",
                    "P0 (initial error covariance)",
                    s,
                    nx + nd,
                    false,
                )?,
                None => DMatrix::identity(nx + nd, nx + nd),
            };
            let settings = EkfSettings {
                dt: ls.dt,
                integrator: spec.integrator.unwrap_or(IntegratorKind::Rk4),
                substeps: spec.substeps.unwrap_or(1),
                ..EkfSettings::default()
            };
            let ekf_noise = Noise::new(block_diag(&qn, &qd), rn);
            let mut ekf = ExtendedKalman::new(dd, settings, &ekf_noise, p0).map_err(|e| {
                let key = match &e {
                    MpcError::Setting { name, .. } if name == "substeps" => "estimator.substeps",
                    _ => "estimator",
                };
                doc.error(key, e.to_string())
            })?;
            let mut xa = x0.clone();
            xa.resize(nx + nd, 0.0);
            ekf.set_state(&xa).map_err(lib)?;
            let of: Box<dyn Controller> = if zero_op {
                let c = OffsetFree::new(mpc, ekf, nd, 0, form).map_err(lib)?;
                Box::new(Tapped::new(c, tap.clone(), vec![0.0; nx + nd]))
            } else {
                let dev = controller::Offset::new(mpc, x_op.clone(), u_op.clone(), y_op.clone());
                let c = OffsetFree::new(dev, ekf, nd, 0, form).map_err(lib)?;
                Box::new(Tapped::new(c, tap.clone(), vec![0.0; nx + nd]))
            };
            (
                of,
                format!("extended Kalman filter on the {} model", model.kind.name()),
            )
        }
    };
    // The plant hands over the measured signals.
    let source = if matches!(cx.plant_model.kind, ModelKind::Helicopter(..)) {
        MeasurementSource::Sensors
    } else {
        MeasurementSource::Outputs
    };
    let available = match source {
        MeasurementSource::Sensors => cx.plant.ny(),
        MeasurementSource::Outputs => cx.plant.n_outputs(),
    };
    if available != ny {
        return Err(doc.error(
            "estimator.measured",
            format!(
                "the controller's model has {ny} outputs; the plant has {available} {}",
                match source {
                    MeasurementSource::Sensors => "sensed signals",
                    MeasurementSource::Outputs => "outputs",
                }
            ),
        ));
    }
    let plant = MeasuredPlant::new(cx.plant, source, measured.clone())
        .map_err(|e| doc.error("estimator.measured", e.to_string()))?;
    let summary = format!(
        "{what}, {} disturbances (nd = {nd}), {} form; measures outputs {measured:?}{}",
        match spec.disturbance {
            DisturbanceKind::None => "no",
            DisturbanceKind::Input => "input",
            DisturbanceKind::Output => "output",
        },
        match form {
            EstimatorForm::Filter => "filter",
            EstimatorForm::Predictor => "predictor",
        },
        if source == MeasurementSource::Sensors {
            " of the sensors"
        } else {
            ""
        }
    );
    Ok(Estimating {
        controller,
        tap,
        plant: Box::new(plant),
        sensed: (source == MeasurementSource::Sensors).then_some(measured),
        summary,
    })
}

fn unreachable_none(doc: &Doc<'_>) -> Result<(Box<dyn Controller>, String)> {
    Err(doc.error(
        "estimator.kind",
        "internal: kind = \"none\" builds no estimator",
    ))
}
