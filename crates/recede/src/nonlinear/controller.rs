//! [`NonlinearMpc`]: nonlinear MPC by numerical linearisation about a
//! nominal trajectory, behind the [`Controller`] trait.

use super::curvature::Curvature;
use super::lsq::LeastSquares;
use super::model::{DisturbancePreview, NoPreview, PredictionModel};
use super::predict::Lane;
use super::settings::{
    Hessian, InitialControl, NonlinearMpcSettings, Parallelism, PerturbationUnits, Sensitivity,
    AUTO_PARALLEL_WORK,
};
use super::status::IterationStatus;
use super::trim::Trim;
use crate::basis::Basis;
use crate::check;
use crate::error::{MpcError, Result};
use crate::linalg::sqrt_psd;
use crate::linear::constraints::QpStage;
use crate::linear::cost::Formulation;
use crate::mpc_common::{weights_or_default, StepBuffers};
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;

mod step;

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
    /// Perturbation directions: the basis matrix, or `I` for pulses (m·nu x n).
    dirs: DMatrix<f64>,
    pulses: bool,
    form: Formulation,
    /// Square roots of the stage weights `Q` and of the last stage's.
    sq: StageRoots,
    qp: Option<QpStage>,
    lsq: LeastSquares,
    lanes: Vec<Lane<S>>,
    nominal: Lane<S>,
    angle: Vec<bool>,
    parallel: bool,
    has_move_penalty: bool,
    // Per-step buffers.
    x: Vec<f64>,
    v_fixed: Vec<f64>,
    use_fixed_v: bool,
    ubar: DVector<f64>,
    ubar_prev: DVector<f64>,
    ybar: DVector<f64>,
    ybar_prev: DVector<f64>,
    e: DVector<f64>,
    b: DVector<f64>,
    z: DVector<f64>,
    du: DVector<f64>,
    zero: Vec<f64>,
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
    /// `M c` (rows) and `B c` (n), for the predicted decrease and the
    /// residual; `F c` (rows) for the curvature model `B = F'F`.
    mz: DVector<f64>,
    mtmz: DVector<f64>,
    fz: DVector<f64>,
    /// The quasi-Newton curvature model of the Gauss-Newton loop
    /// ([`Hessian::Bfgs`] with `max_iterations > 1`).
    curv: Option<Curvature>,
}

/// The square roots of the stage weights as the block-diagonal
/// `Sq = blockdiag(Sq, ..., Sq, Sq_last)` (`l·ny x l·ny`) that `M = [Sq G; ...]`
/// and `b = [Sq E; ...]` need every linearisation.
///
/// The dense products with `Sq` (a `gemv` of 100 x 80 and 20 `gemm`s of
/// views for the swing-up) were a sixth of a control step's instructions.
/// The square roots are usually diagonal: then `Sq x` is an elementwise
/// product with the diagonal; otherwise the non-zero entries of each block
/// are applied. Skipping the zero products changes no sum (beyond the sign
/// of a zero).
struct StageRoots {
    ny: usize,
    /// The diagonal of `Sq` (l·ny), when every block is diagonal.
    diag: Option<Vec<f64>>,
    /// The non-zero entries `(row, col, value)` of the stage block and of
    /// the last one, row by row.
    stage: Vec<(usize, usize, f64)>,
    last: Vec<(usize, usize, f64)>,
}

impl StageRoots {
    fn new(sq: &DMatrix<f64>, sq_last: &DMatrix<f64>, l: usize) -> Self {
        let entries = |a: &DMatrix<f64>| -> Vec<(usize, usize, f64)> {
            (0..a.nrows())
                .flat_map(|r| (0..a.ncols()).map(move |c| (r, c)))
                .filter(|&(r, c)| a[(r, c)] != 0.0)
                .map(|(r, c)| (r, c, a[(r, c)]))
                .collect()
        };
        let (stage, last) = (entries(sq), entries(sq_last));
        let diagonal = stage.iter().chain(&last).all(|&(r, c, _)| r == c);
        let diag = diagonal.then(|| {
            (0..l)
                .flat_map(|i| {
                    let s = if i + 1 == l { sq_last } else { sq };
                    (0..s.nrows()).map(move |r| s[(r, r)])
                })
                .collect()
        });
        StageRoots {
            ny: sq.nrows(),
            diag,
            stage,
            last,
        }
    }

    /// `y = Sq x` (`x`, `y` of l·ny entries).
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        if let Some(d) = &self.diag {
            for ((yi, xi), di) in y.iter_mut().zip(x).zip(d) {
                *yi = di * xi;
            }
            return;
        }
        let ny = self.ny.max(1);
        let n = x.len() / ny;
        for (i, (xi, yi)) in x.chunks_exact(ny).zip(y.chunks_exact_mut(ny)).enumerate() {
            let entries = if i + 1 == n { &self.last } else { &self.stage };
            yi.fill(0.0);
            for &(r, c, a) in entries {
                yi[r] += a * xi[c];
            }
        }
    }
}

/// Input, move and output limits expanded to full vectors (infinite: none).
struct Limits {
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    du_min: Vec<f64>,
    du_max: Vec<f64>,
    y_min: Vec<f64>,
    y_max: Vec<f64>,
}

impl Limits {
    fn new(c: &crate::linear::Constraints, nu: usize, ny: usize) -> Self {
        let pad = |v: &[f64], n: usize, fill: f64| {
            if v.len() == n {
                v.to_vec()
            } else {
                vec![fill; n]
            }
        };
        let inf = f64::INFINITY;
        Limits {
            u_min: pad(&c.u_min, nu, -inf),
            u_max: pad(&c.u_max, nu, inf),
            du_min: pad(&c.du_min, nu, -inf),
            du_max: pad(&c.du_max, nu, inf),
            y_min: pad(&c.y_min, ny, -inf),
            y_max: pad(&c.y_max, ny, inf),
        }
    }

    /// Total (L1) violation of the limits by the plan `u` (m·nu) after
    /// `u_prev` and the prediction `y` (l·ny).
    fn violation(&self, u: &[f64], u_prev: &[f64], y: &[f64]) -> f64 {
        let over = |x: f64, lo: f64, hi: f64| (lo - x).max(0.0) + (x - hi).max(0.0);
        let nu = u_prev.len();
        let ny = self.y_min.len();
        let mut v = 0.0;
        for (i, ui) in u.chunks_exact(nu).enumerate() {
            for j in 0..nu {
                v += over(ui[j], self.u_min[j], self.u_max[j]);
                let before = if i == 0 {
                    u_prev[j]
                } else {
                    u[(i - 1) * nu + j]
                };
                v += over(ui[j] - before, self.du_min[j], self.du_max[j]);
            }
        }
        for yi in y.chunks_exact(ny.max(1)) {
            for ((&y, &lo), &hi) in yi.iter().zip(&self.y_min).zip(&self.y_max) {
                v += over(y, lo, hi);
            }
        }
        v
    }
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
    /// direction h per unit of perturbation.
    pub fn sensitivity(&self) -> &DMatrix<f64> {
        &self.w.form.g
    }

    /// The perturbation directions (m·nu x n): the basis matrix, or the
    /// identity for pulses.
    pub fn directions(&self) -> &DMatrix<f64> {
        &self.w.dirs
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
        match &mut self.w.qp {
            Some(q) => q.set_bounds(schedule),
            None => Err(crate::linear::controller::unconstrained_schedule()),
        }
    }

    /// Returns to the static limits of the settings' constraints.
    pub fn clear_bounds(&mut self) {
        if let Some(q) = &mut self.w.qp {
            q.clear_bounds();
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
        self.w.qp.as_ref()
    }

    /// The least-squares form of the last linearisation.
    #[cfg(test)]
    pub(crate) fn formulation(&self) -> &Formulation {
        &self.w.form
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
        let dirs = match &settings.basis {
            Some(spec) => Basis::new(spec, m, nu)?.matrix().clone(),
            None => DMatrix::identity(m * nu, m * nu),
        };
        let pulses = crate::linalg::is_identity(&dirs);
        let nz = dirs.ncols();
        // G is a placeholder of ones until the first linearisation, so that
        // the QP keeps every bounded output row (see QpStage::update_matrices).
        let form = Formulation::new(
            DMatrix::from_element(l * ny, nz, 1.0),
            dirs.clone(),
            DMatrix::identity(m * nu, m * nu),
            &weights,
            l,
            m,
        )?;
        let qp = match &settings.constraints {
            Some(c) => Some(QpStage::new(&form, c, l, m, settings.applied)?),
            None => None,
        };
        let sq = sqrt_psd(&weights.q)?;
        let sq_last = match &weights.q_terminal {
            Some(qt) => sqrt_psd(qt)?,
            None => sq.clone(),
        };
        let central = settings.sensitivity == Sensitivity::Central;
        let lanes = (0..nz)
            .map(|_| Lane::new(model, settings.integrator, l, central))
            .collect();
        let nominal = Lane::new(model, settings.integrator, l, false);
        let work = nz * (l - 1) * settings.substeps * nx;
        let parallel = match settings.parallel {
            Parallelism::Sequential => false,
            Parallelism::Parallel => true,
            Parallelism::Auto => rayon::current_num_threads() > 1 && work >= AUTO_PARALLEL_WORK,
        };
        let rows = form.m.nrows();
        let u_init = match &settings.initial_control {
            InitialControl::Hold(u) => {
                check::len("initial_control (held controls)", u, nu)?;
                u.clone()
            }
            _ => vec![0.0; nu],
        };
        let u_scale = resolve_input_scale(&settings, nu)?;
        let x_scale = if settings.state_scale.is_empty() {
            vec![1.0; nx]
        } else {
            check::len("state_scale", &settings.state_scale, nx)?;
            settings.state_scale.clone()
        };
        let eps = (0..nz)
            .map(|h| match settings.perturbation_units {
                PerturbationUnits::Absolute => settings.perturbation,
                PerturbationUnits::InputScale => {
                    let s = (0..m * nu)
                        .filter(|&r| dirs[(r, h)] != 0.0)
                        .fold(0.0f64, |a, r| a.max(u_scale[r % nu]));
                    settings.perturbation * if s > 0.0 { s } else { 1.0 }
                }
            })
            .collect();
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
            mz: DVector::zeros(rows),
            mtmz: DVector::zeros(nz),
            fz: DVector::zeros(rows),
            // The factor F = [L'; 0] needs rows >= nz (always so: M has a
            // row per control, and nz <= m nu).
            curv: (settings.iterations.max_iterations > 1
                && settings.iterations.hessian == Hessian::Bfgs
                && rows >= nz)
                .then(|| Curvature::new(rows, nz)),
            io,
            pulses,
            sq: StageRoots::new(&sq, &sq_last, l),
            lsq: LeastSquares::new(rows, nz),
            lanes,
            nominal,
            angle,
            parallel,
            has_move_penalty: weights.s.is_some(),
            x: vec![0.0; nx],
            v_fixed: vec![0.0; l * nv],
            use_fixed_v: false,
            ubar: DVector::zeros(m * nu),
            ubar_prev: DVector::zeros(m * nu),
            ybar: DVector::zeros(l * ny),
            ybar_prev: DVector::zeros(l * ny),
            e: DVector::zeros(l * ny),
            b: DVector::zeros(rows),
            z: DVector::zeros(nz),
            du: DVector::zeros(m * nu),
            zero: vec![0.0; nz],
            has_plan: false,
            plan_is_nominal: false,
            linearisations: 0,
            last_cost: f64::NAN,
            dirs,
            form,
            qp,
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
