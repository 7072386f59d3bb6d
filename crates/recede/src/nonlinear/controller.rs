//! [`NonlinearMpc`]: nonlinear MPC by numerical linearisation about a
//! nominal trajectory, behind the [`Controller`] trait.

use super::curvature::Curvature;
use super::lsq::LeastSquares;
use super::model::{DisturbancePreview, NoPreview, PredictionModel};
use super::predict::Lane;
use super::settings::{
    Hessian, InitialControl, NonlinearMpcSettings, Parallelism, PerturbationUnits, Shooting,
    AUTO_PARALLEL_WORK,
};
use super::stagewise::{auto_path, unsupported, StageJacobians, StagewiseLin};
use super::status::IterationStatus;
use super::trim::Trim;
use crate::basis::Basis;
use crate::check;
use crate::error::{MpcError, Result};
use crate::linalg::sqrt_psd;
use crate::linear::constraints::QpStage;
use crate::linear::cost::Formulation;
use crate::linear::QpPath;
use crate::mpc_common::{weights_or_default, StepBuffers};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;

/// The data shared by the trajectories of one linearisation, borrowed
/// field by field (so that the lanes and `G` can be borrowed mutably).
macro_rules! shared {
    ($w:ident, $model:expr, $preview:expr, $t:expr) => {
        $crate::nonlinear::predict::Shared {
            model: $model,
            preview: $preview,
            t0: $t,
            dt: $w.settings.dt,
            substeps: $w.settings.substeps,
            horizon: $w.settings.horizon,
            control_horizon: $w.settings.control_horizon,
            x0: &$w.x,
            ubar: $w.ubar.as_slice(),
            v_fixed: if $w.use_fixed_v { &$w.v_fixed } else { &[] },
        }
    };
}

mod condensed;
mod limits;
mod shooting;
mod step;
pub(crate) use condensed::*;
pub(crate) use limits::*;

/// Wraps an angle difference to `[-pi, pi)`.
pub fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Nonlinear MPC (Chapter 7, Appendix B.1.2 and B.2) of a [`PredictionModel`] with an
/// optional state-dependent [`DisturbancePreview`].
///
/// ```
/// use recede::{Controller, Dynamics};
/// use recede::linear::Weights;
/// use recede::nonlinear::{NonlinearMpc, NonlinearMpcSettings};
/// // xdot = -x^3 + u, y = x.
/// struct Cubic;
/// impl Dynamics for Cubic {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 1 }
///     fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
///         dx[0] = -x[0].powi(3) + u[0];
///     }
/// }
/// let settings = NonlinearMpcSettings {
///     horizon: 10, control_horizon: 10,
///     weights: Some(Weights::diagonal(&[1.0], &[0.1])),
///     ..Default::default()
/// };
/// let mut mpc = NonlinearMpc::new(Cubic, settings)?;
/// let out = mpc.control(0.0, &[1.0], &[0.0], &[])?;
/// assert!(out.u[0] < 0.0); // pushes x back towards zero
/// # Ok::<(), recede::MpcError>(())
/// ```
pub struct NonlinearMpc<M: PredictionModel, P: DisturbancePreview = NoPreview> {
    model: M,
    preview: P,
    w: Work<M::Stepper>,
}

/// Everything built from the settings (rebuilt by [`NonlinearMpc::reconfigure`]).
struct Work<S> {
    settings: NonlinearMpcSettings,
    /// Dimensions, reference, plan, prediction and `u(k-1)`.
    io: StepBuffers,
    /// The QP path and its workspace: condensed (sensitivity matrix) or
    /// stagewise (stage Jacobians, Riccati solver).
    path: Path<S>,
    nominal: Lane<S>,
    angle: Vec<bool>,
    parallel: bool,
    // Per-step buffers.
    x: Vec<f64>,
    v_fixed: Vec<f64>,
    use_fixed_v: bool,
    ubar: DVector<f64>,
    ubar_prev: DVector<f64>,
    ybar: DVector<f64>,
    ybar_prev: DVector<f64>,
    e: DVector<f64>,
    /// The step's coefficients `c` (the inputs' changes for pulses).
    z: DVector<f64>,
    du: DVector<f64>,
    has_plan: bool,
    /// `u_full` is to be used unshifted as the next nominal ([`NonlinearMpc::set_plan`]).
    plan_is_nominal: bool,
    linearisations: usize,
    last_cost: f64,
    /// The perturbation of each direction (in its coefficient's units).
    eps: Vec<f64>,
    /// Input and state scales (resolved).
    u_scale: Vec<f64>,
    x_scale: Vec<f64>,
    /// The held initial control (nu), resolved by the trim at the first step
    /// when `trim_pending`.
    u_init: Vec<f64>,
    trim: Option<Trim>,
    trim_pending: bool,
    /// `u(k-1)` was set by the user (the trim does not override it).
    prev_given: bool,
    status: IterationStatus,
    /// Limits for the merit function (padded with infinities), if any.
    limits: Option<Limits>,
    /// Penalty parameter of the merit function (kept across steps).
    mu: f64,
    /// The multiple-shooting iterates ([`Shooting::Multiple`]), if chosen.
    shots: Option<Box<shooting::Shots<S>>>,
}

/// The QP path of a [`NonlinearMpc`] (see [`QpPath`]).
enum Path<S> {
    Condensed(Box<Condensed<S>>),
    Stagewise(Box<StagewiseLin<S>>),
}

impl<M: PredictionModel> NonlinearMpc<M, NoPreview> {
    /// Builds the controller for `model` without a disturbance preview
    /// (the disturbance is zero unless [`Controller::control`](crate::Controller::control) is handed a
    /// time-indexed preview).
    ///
    /// # Errors
    /// [`MpcError::Setting`] for invalid settings (naming the field),
    /// dimension and weight errors of the weights, constraints or basis.
    pub fn new(model: M, settings: NonlinearMpcSettings) -> Result<Self> {
        Self::with_preview(model, NoPreview, settings)
    }
}

impl<M: PredictionModel, P: DisturbancePreview> NonlinearMpc<M, P> {
    /// Builds the controller for `model` with a state-dependent disturbance
    /// `preview` (used whenever [`Controller::control`](crate::Controller::control) gets no
    /// time-indexed preview).
    ///
    /// # Errors
    /// As [`NonlinearMpc::new`].
    pub fn with_preview(model: M, preview: P, settings: NonlinearMpcSettings) -> Result<Self> {
        let w = Work::new(&model, settings)?;
        Ok(NonlinearMpc { model, preview, w })
    }

    /// The prediction model.
    pub fn model(&self) -> &M {
        &self.model
    }

    /// The prediction model, mutably (e.g. to change a parameter between steps).
    pub fn model_mut(&mut self) -> &mut M {
        &mut self.model
    }

    /// The disturbance preview.
    pub fn preview(&self) -> &P {
        &self.preview
    }

    /// The disturbance preview, mutably (e.g. a new LIDAR wind profile each step).
    pub fn preview_mut(&mut self) -> &mut P {
        &mut self.preview
    }

    /// The settings (weights filled in).
    pub fn settings(&self) -> &NonlinearMpcSettings {
        &self.w.settings
    }

    /// Replaces the settings (horizons, weights, basis, limits, ...) and
    /// rebuilds the workspace; this allocates, so do it only when something
    /// changes (e.g. a horizon that shrinks near the ground). The previous
    /// plan is kept as the next nominal: cut to or extended (last control
    /// held) to the new control horizon; so is `u(k-1)`.
    ///
    /// # Errors
    /// As [`NonlinearMpc::new`]; on error the controller is unchanged.
    pub fn reconfigure(&mut self, settings: NonlinearMpcSettings) -> Result<()> {
        let mut w = Work::new(&self.model, settings)?;
        let nu = w.io.nu;
        if self.w.has_plan && self.w.io.nu == nu {
            let old_m = self.w.settings.control_horizon;
            for i in 0..w.settings.control_horizon {
                let j = i.min(old_m - 1) * nu;
                for r in 0..nu {
                    w.io.u_full[i * nu + r] = self.w.io.u_full[j + r];
                }
            }
            w.io.u_prev.copy_from(&self.w.io.u_prev);
            // The plan is re-used as it is: the next step shifts it by N.
            w.has_plan = true;
        }
        self.w = w;
        Ok(())
    }

    /// The sensitivity matrix `Theta` of the last linearisation (7.26,
    /// 7.31): `l·ny x n`, column h the output response to the perturbation
    /// direction h per unit of perturbation. Empty (0 x 0) on the
    /// stagewise path ([`NonlinearMpc::qp_path`]), which builds no `Theta`.
    pub fn sensitivity(&self) -> &DMatrix<f64> {
        match &self.w.path {
            Path::Condensed(c) => &c.form.g,
            Path::Stagewise(s) => s.empty(),
        }
    }

    /// The perturbation directions (m·nu x n): the basis matrix, or the
    /// identity for pulses. Empty (0 x 0) on the stagewise path.
    pub fn directions(&self) -> &DMatrix<f64> {
        match &self.w.path {
            Path::Condensed(c) => &c.dirs,
            Path::Stagewise(s) => s.empty(),
        }
    }

    /// The QP path in use: [`QpPath::Condensed`] or [`QpPath::Stagewise`]
    /// ([`NonlinearMpcSettings::qp_path`] resolved).
    pub fn qp_path(&self) -> QpPath {
        match &self.w.path {
            Path::Condensed(_) => QpPath::Condensed,
            Path::Stagewise(_) => QpPath::Stagewise,
        }
    }

    /// The stage matrices `(A_k, B_k)` of transition `k` (`k < l - 1`) and
    /// `(C_k, D_k)` of stage `k` of the last linearisation on the stagewise
    /// path (`None` on the condensed path or for `k` out of range).
    pub fn stage_jacobians(&self, k: usize) -> Option<StageJacobians<'_>> {
        match &self.w.path {
            Path::Condensed(_) => None,
            Path::Stagewise(s) => s.jacobians(k),
        }
    }

    /// The nominal outputs `Ybar` of the last linearisation (l·ny, unwrapped).
    pub fn nominal_outputs(&self) -> &[f64] {
        self.w.ybar.as_slice()
    }

    /// How many linearisations the last control step made (1 unless
    /// [`Iterations`](super::Iterations) allows more).
    pub fn linearisations(&self) -> usize {
        self.w.linearisations
    }

    /// The cost of the nominal trajectory of the returned plan's last
    /// linearisation, or of the last accepted plan of a line search (the
    /// squared norm of the least-squares right-hand side at `dU = 0`).
    pub fn nominal_cost(&self) -> f64 {
        self.w.last_cost
    }

    /// Sets limits that change over the horizon for the following control
    /// steps, as [`LinearMpc::set_bounds`](crate::linear::LinearMpc::set_bounds)
    /// (output limits act on the linearised prediction `Ybar + Theta c`).
    /// [`NonlinearMpc::reconfigure`] drops the schedule. Does not allocate.
    ///
    /// # Errors
    /// As [`LinearMpc::set_bounds`](crate::linear::LinearMpc::set_bounds).
    pub fn set_bounds(&mut self, schedule: &crate::linear::BoundSchedule) -> Result<()> {
        match &mut self.w.path {
            Path::Condensed(c) => match &mut c.qp {
                Some(q) => q.set_bounds(schedule),
                None => Err(crate::linear::controller::unconstrained_schedule()),
            },
            Path::Stagewise(s) => s.set_bounds(schedule),
        }
    }

    /// Returns to the static limits of the settings' constraints.
    pub fn clear_bounds(&mut self) {
        match &mut self.w.path {
            Path::Condensed(c) => {
                if let Some(q) = &mut c.qp {
                    q.clear_bounds();
                }
            }
            Path::Stagewise(s) => s.clear_bounds(),
        }
    }

    /// What the linearisation loop of the last control step achieved
    /// (converged, iteration limit, stalled, failed), with the step norm and
    /// the first-order residual.
    pub fn status(&self) -> IterationStatus {
        self.w.status
    }

    /// The perturbation of each direction (the columns of
    /// [`NonlinearMpc::directions`]), resolved from the settings' perturbation,
    /// its units and the input scales.
    pub fn perturbations(&self) -> &[f64] {
        &self.w.eps
    }

    /// The input scales in use (given or derived, see
    /// [`NonlinearMpcSettings::input_scale`]).
    pub fn input_scale(&self) -> &[f64] {
        &self.w.u_scale
    }

    /// The QP stage of the constrained controller (tests check its KKT conditions).
    #[cfg(test)]
    pub(crate) fn qp_stage(&self) -> Option<&QpStage> {
        match &self.w.path {
            Path::Condensed(c) => c.qp.as_ref(),
            Path::Stagewise(_) => None,
        }
    }

    /// The least-squares form of the last linearisation (condensed path).
    #[cfg(test)]
    pub(crate) fn formulation(&self) -> &Formulation {
        match &self.w.path {
            Path::Condensed(c) => &c.form,
            Path::Stagewise(_) => panic!("no formulation on the stagewise path (test accessor)"),
        }
    }

    /// The stagewise solver of the last linearisation (stagewise path).
    #[cfg(test)]
    pub(crate) fn stagewise_solver(&self) -> Option<&crate::qp::stagewise::StagewiseSolver> {
        match &self.w.path {
            Path::Condensed(_) => None,
            Path::Stagewise(s) => Some(s.solver()),
        }
    }

    /// Multiple shooting ([`Shooting::Multiple`]): the largest defect
    /// `max |f(xbar_k, ubar_k) - xbar_{k+1}|_i / s_x,i` (state-scaled) of the
    /// iterate of the last linearisation of the last control step, the
    /// defect the convergence test checks; `None` for single shooting
    /// (whose nominal is simulated: no defects) or before the first step.
    pub fn shooting_defect(&self) -> Option<f64> {
        self.w
            .shots
            .as_ref()
            .map(|ms| ms.defect())
            .filter(|d| !d.is_nan())
    }

    /// Multiple shooting: the state trajectory `x_0..x_{l-1}` (l·nx) of the
    /// plan the last control step returned (the QP's states after a full
    /// step, else the accepted iterate), the warm start of the next step;
    /// `None` for single shooting.
    pub fn planned_states(&self) -> Option<&[f64]> {
        self.w.shots.as_ref().map(|ms| ms.states())
    }

    /// Multiple shooting: the penalty `nu` on the defects (L1) of the merit
    /// function of the last control step (0 when no line search ran);
    /// `None` for single shooting.
    pub fn defect_penalty(&self) -> Option<f64> {
        self.w.shots.as_ref().map(|ms| ms.penalty())
    }

    /// Sets the previous control `u(k-1)` used by the move penalty.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `u` does not have `nu` entries.
    pub fn set_previous_control(&mut self, u: &[f64]) -> Result<()> {
        self.w.io.set_previous_control(u)?;
        self.w.prev_given = true;
        Ok(())
    }

    /// Sets the nominal control history of the next step (m·nu, time-major),
    /// used as it is (not shifted).
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`].
    pub fn set_plan(&mut self, u: &[f64]) -> Result<()> {
        let w = &mut self.w;
        check::len("nominal control history", u, w.io.u_full.len())?;
        check::finite("nominal control history", u)?;
        w.io.u_full.copy_from_slice(u);
        w.has_plan = true;
        // `control` shifts the plan by N: pre-shift backwards is not
        // possible, so mark the plan as "already shifted".
        w.plan_is_nominal = true;
        if let Some(ms) = &mut w.shots {
            ms.forget();
        }
        Ok(())
    }
}

impl<S> Work<S> {
    fn new<M: PredictionModel<Stepper = S>>(
        model: &M,
        mut settings: NonlinearMpcSettings,
    ) -> Result<Self> {
        settings.validate()?;
        let (nx, nu, nv, ny) = (model.nx(), model.nu(), model.nv(), model.ny());
        if nu == 0 {
            return Err(MpcError::setting(
                "model",
                "nonlinear MPC needs at least one input",
            ));
        }
        let (l, m) = (settings.horizon, settings.control_horizon);
        let weights = weights_or_default(&mut settings.weights, ny, nu);
        weights.validate(ny, nu)?;
        if let Some(&a) = settings.angle_outputs.iter().find(|&&a| a >= ny) {
            return Err(MpcError::setting(
                "angle_outputs",
                format!("output index {a} out of range (the model has {ny} outputs)"),
            ));
        }
        let mut angle = vec![false; ny];
        for &a in &settings.angle_outputs {
            angle[a] = true;
        }
        let u_scale = resolve_input_scale(&settings, nu)?;
        let x_scale = if settings.state_scale.is_empty() {
            vec![1.0; nx]
        } else {
            check::len("state_scale", &settings.state_scale, nx)?;
            settings.state_scale.clone()
        };
        let multiple = settings.shooting == Shooting::Multiple;
        let stagewise =
            match settings.qp_path {
                // Multiple shooting is an outer loop of the stagewise path: Auto
                // takes that path wherever it fits.
                QpPath::Auto if multiple => {
                    if let Some((field, why)) = unsupported(&settings, &weights) {
                        return Err(MpcError::setting(
                            "shooting",
                            format!(
                            "multiple shooting needs the stagewise path, which cannot be used: \
                             {why} (setting {field})"
                        ),
                        ));
                    }
                    true
                }
                QpPath::Auto => auto_path(&settings, &weights) == QpPath::Stagewise,
                QpPath::Condensed if multiple => return Err(MpcError::setting(
                    "shooting",
                    "multiple shooting is an outer loop of the stagewise path; the condensed path \
                     is single shooting: set qp_path = stagewise (or auto), or shooting = single",
                )),
                QpPath::Condensed => false,
                QpPath::Stagewise => {
                    if let Some((field, why)) = unsupported(&settings, &weights) {
                        return Err(MpcError::setting(
                            "qp_path",
                            format!("stagewise: {why} (setting {field})"),
                        ));
                    }
                    true
                }
            };
        let (path, eps, nz) = if stagewise {
            let s = StagewiseLin::new(model, &settings, &weights, &u_scale, &x_scale)?;
            let eps = (0..m * nu).map(|r| s.input_step(r % nu)).collect();
            (Path::Stagewise(Box::new(s)), eps, m * nu)
        } else {
            let c = Condensed::new(model, &settings, &weights, &u_scale)?;
            let (eps, nz) = (c.eps.clone(), c.dirs.ncols());
            (Path::Condensed(Box::new(c)), eps, nz)
        };
        let nominal = Lane::new(model, settings.integrator, l, false);
        let work = nz * (l - 1) * settings.substeps * nx;
        let parallel = match settings.parallel {
            Parallelism::Sequential => false,
            Parallelism::Parallel => true,
            Parallelism::Auto => rayon::current_num_threads() > 1 && work >= AUTO_PARALLEL_WORK,
        };
        let u_init = match &settings.initial_control {
            InitialControl::Hold(u) => {
                check::len("initial_control (held controls)", u, nu)?;
                u.clone()
            }
            _ => vec![0.0; nu],
        };
        let trim = matches!(settings.initial_control, InitialControl::Trim);
        let mut io = StepBuffers::new((nx, nu, ny, nv), l, m, settings.applied)
            .with_preview(settings.preview);
        if let InitialControl::Hold(_) = settings.initial_control {
            io.u_prev.copy_from_slice(&u_init);
        }
        Ok(Work {
            eps,
            u_scale,
            x_scale,
            u_init,
            trim: trim.then(|| Trim::new(nx, nu, nv)),
            trim_pending: trim,
            prev_given: false,
            status: IterationStatus::NotRun,
            limits: settings
                .constraints
                .as_ref()
                .map(|c| Limits::new(c, nu, ny)),
            mu: 0.0,
            shots: multiple.then(|| Box::new(shooting::Shots::new(model, &settings))),
            io,
            path,
            nominal,
            angle,
            parallel,
            x: vec![0.0; nx],
            v_fixed: vec![0.0; l * nv],
            use_fixed_v: false,
            ubar: DVector::zeros(m * nu),
            ubar_prev: DVector::zeros(m * nu),
            ybar: DVector::zeros(l * ny),
            ybar_prev: DVector::zeros(l * ny),
            e: DVector::zeros(l * ny),
            z: DVector::zeros(nz),
            du: DVector::zeros(m * nu),
            has_plan: false,
            plan_is_nominal: false,
            linearisations: 0,
            last_cost: f64::NAN,
            settings,
        })
    }
}

/// The input scales: given, or half the range of finite input limits, else
/// `max(|u0|, 1)` for a held initial control, else 1.
fn resolve_input_scale(settings: &NonlinearMpcSettings, nu: usize) -> Result<Vec<f64>> {
    if !settings.input_scale.is_empty() {
        check::len("input_scale", &settings.input_scale, nu)?;
        return Ok(settings.input_scale.clone());
    }
    let limit = |v: &[f64], j: usize| v.get(j).copied().filter(|x| x.is_finite());
    Ok((0..nu)
        .map(|j| {
            let c = settings.constraints.as_ref();
            let range = c.and_then(|c| Some(limit(&c.u_max, j)? - limit(&c.u_min, j)?));
            match (range, &settings.initial_control) {
                (Some(r), _) if r > 0.0 => 0.5 * r,
                (_, InitialControl::Hold(u)) if j < u.len() => u[j].abs().max(1.0),
                _ => 1.0,
            }
        })
        .collect())
}
