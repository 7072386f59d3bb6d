//! [`NonlinearMpc`]: nonlinear MPC by numerical linearisation about a
//! nominal trajectory, behind the [`Controller`] trait.

use super::lsq::LeastSquares;
use super::model::{DisturbancePreview, NoPreview, PredictionModel};
use super::predict::{finite, propagate, sensitivities, Lane, Shared};
use super::settings::{NonlinearMpcSettings, Parallelism, Sensitivity, AUTO_PARALLEL_WORK};
use crate::basis::Basis;
use crate::check;
use crate::controller::{ControlOutput, Controller, SolveStats};
use crate::error::{MpcError, Result};
use crate::linalg::sqrt_psd;
use crate::linear::constraints::{QpOutcome, QpStage};
use crate::linear::cost::{Formulation, Weights};
use crate::qp::QpStatus;
use nalgebra::{DMatrix, DVector};
use std::f64::consts::PI;
use std::time::Instant;

/// Wraps an angle difference to `[-pi, pi)`.
pub fn wrap_angle(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

/// Nonlinear MPC (Chapter 7, SPEC 6) of a [`PredictionModel`] with an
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
    nx: usize,
    nu: usize,
    nv: usize,
    ny: usize,
    /// Perturbation directions: the basis matrix, or `I` for pulses (m·nu x n).
    dirs: DMatrix<f64>,
    pulses: bool,
    form: Formulation,
    /// Square roots of the stage weights `Q` and of the last stage's.
    sq: DMatrix<f64>,
    sq_last: DMatrix<f64>,
    qp: Option<QpStage>,
    lsq: LeastSquares,
    lanes: Vec<Lane<S>>,
    nominal: Lane<S>,
    angle: Vec<bool>,
    parallel: bool,
    has_move_penalty: bool,
    // Per-step buffers.
    x: Vec<f64>,
    yref: DVector<f64>,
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
    u_full: DVector<f64>,
    y_pred: DVector<f64>,
    u_prev: DVector<f64>,
    has_plan: bool,
    /// `u_full` is to be used unshifted as the next nominal ([`NonlinearMpc::set_plan`]).
    plan_is_nominal: bool,
    linearisations: usize,
    last_cost: f64,
}

impl<M: PredictionModel> NonlinearMpc<M, NoPreview> {
    /// Builds the controller for `model` without a disturbance preview
    /// (the disturbance is zero unless [`Controller::control`] is handed a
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
    /// `preview` (used whenever [`Controller::control`] gets no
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
        let nu = w.nu;
        if self.w.has_plan && self.w.nu == nu {
            let old_m = self.w.settings.control_horizon;
            for i in 0..w.settings.control_horizon {
                let j = i.min(old_m - 1) * nu;
                for r in 0..nu {
                    w.u_full[i * nu + r] = self.w.u_full[j + r];
                }
            }
            w.u_prev.copy_from(&self.w.u_prev);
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

    /// The cost of the last nominal trajectory the controller evaluated (the
    /// squared norm of the least-squares right-hand side at `dU = 0`).
    pub fn nominal_cost(&self) -> f64 {
        self.w.last_cost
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
        check::len("previous control u(k-1)", u, self.w.nu)?;
        check::finite("previous control u(k-1)", u)?;
        self.w.u_prev.copy_from_slice(u);
        Ok(())
    }

    /// Sets the nominal control history of the next step (m·nu, time-major),
    /// used as it is (not shifted).
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`].
    pub fn set_plan(&mut self, u: &[f64]) -> Result<()> {
        let w = &mut self.w;
        check::len("nominal control history", u, w.u_full.len())?;
        check::finite("nominal control history", u)?;
        w.u_full.copy_from_slice(u);
        w.has_plan = true;
        // `control` shifts the plan by N: pre-shift backwards is not
        // possible, so mark the plan as "already shifted".
        w.plan_is_nominal = true;
        Ok(())
    }
}

/// The data shared by the trajectories of one linearisation, borrowed
/// field by field (so that the lanes and `G` can be borrowed mutably).
macro_rules! shared {
    ($w:ident, $model:expr, $preview:expr, $t:expr) => {
        Shared {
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
        if settings.weights.is_none() {
            settings.weights = Some(Weights {
                q: DMatrix::identity(ny, ny),
                r: DMatrix::identity(nu, nu),
                s: None,
                q_terminal: None,
                scale_held_control: false,
            });
        }
        let weights = settings.weights.clone().unwrap_or_else(|| unreachable!());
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
        Ok(Work {
            nx,
            nu,
            nv,
            ny,
            pulses,
            sq,
            sq_last,
            lsq: LeastSquares::new(rows, nz),
            lanes,
            nominal,
            angle,
            parallel,
            has_move_penalty: weights.s.is_some(),
            x: vec![0.0; nx],
            yref: DVector::zeros(l * ny),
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
            u_full: DVector::zeros(m * nu),
            y_pred: DVector::zeros(l * ny),
            u_prev: DVector::zeros(nu),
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

    /// Loads the state, the reference and the time-indexed preview.
    fn load(&mut self, x: &[f64], reference: &[f64], disturbance: &[f64]) -> Result<()> {
        let (ny, nv, l) = (self.ny, self.nv, self.settings.horizon);
        check::len("state x", x, self.nx)?;
        check::finite("state x", x)?;
        if reference.len() == ny {
            for i in 0..l {
                self.yref.rows_mut(i * ny, ny).copy_from_slice(reference);
            }
        } else if reference.len() == l * ny {
            self.yref.copy_from_slice(reference);
        } else {
            return Err(MpcError::dim(
                "reference",
                format!("{ny} (held) or {} (l·ny)", l * ny),
                reference.len(),
            ));
        }
        check::finite("reference", reference)?;
        self.use_fixed_v = false;
        if nv > 0 && !disturbance.is_empty() {
            if disturbance.len() != l * nv {
                return Err(MpcError::dim(
                    "disturbance preview",
                    format!("0 or {} (l·nv)", l * nv),
                    disturbance.len(),
                ));
            }
            check::finite("disturbance preview", disturbance)?;
            self.v_fixed.copy_from_slice(disturbance);
            self.use_fixed_v = true;
        }
        self.x.copy_from_slice(x);
        Ok(())
    }

    /// The nominal control history: the previous plan shifted by N, the
    /// last control held (zero at the start).
    fn shift_plan(&mut self) {
        let n = self.u_full.len();
        if !self.has_plan {
            self.ubar.fill(0.0);
            return;
        }
        if self.plan_is_nominal {
            self.ubar.copy_from(&self.u_full);
            self.plan_is_nominal = false;
            return;
        }
        let (nu, shift) = (self.nu, self.settings.applied * self.nu);
        for i in 0..n {
            let j = if i + shift < n {
                i + shift
            } else {
                n - nu + i % nu
            };
            self.ubar[i] = self.u_full[j];
        }
    }

    /// Propagates the nominal (7.18-7.22), forms the wrapped tracking error
    /// `E` (7.36) and the least-squares right-hand side `b`; returns the
    /// nominal cost `||b||^2`.
    fn nominal<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        model: &M,
        preview: &P,
        t: f64,
    ) -> Result<f64> {
        propagate(
            &shared!(self, model, preview, t),
            &mut self.nominal,
            None,
            self.ybar.as_mut_slice(),
        )?;
        finite(
            "predicted outputs of the nominal trajectory",
            self.ybar.as_slice(),
        )?;
        let ny = self.ny;
        for i in 0..self.e.len() {
            let d = self.yref[i] - self.ybar[i];
            self.e[i] = if self.angle[i % ny] { wrap_angle(d) } else { d };
        }
        let f = &self.form;
        self.b.gemv(1.0, &f.be, &self.e, 0.0);
        self.b.gemv(1.0, &f.bx, &self.ubar, 1.0);
        if self.has_move_penalty {
            self.b.gemv(1.0, &f.bu, &self.u_prev, 1.0);
        }
        self.last_cost = self.b.norm_squared();
        Ok(self.last_cost)
    }

    /// The perturbed trajectories (7.23-7.26, 7.29-7.31) into `G`, then
    /// `M = [Sq G; ...]` and, for the QP, `H = M'M`.
    fn linearise<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        model: &M,
        preview: &P,
        t: f64,
    ) -> Result<()>
    where
        S: Send,
    {
        sensitivities(
            &shared!(self, model, preview, t),
            &mut self.lanes,
            &self.dirs,
            self.settings.perturbation,
            self.settings.sensitivity,
            self.ybar.as_slice(),
            &mut self.form.g,
            self.parallel,
        )?;
        finite(
            "sensitivity matrix (perturbed trajectories)",
            self.form.g.as_slice(),
        )?;
        let (ny, l) = (self.ny, self.settings.horizon);
        let nz = self.form.g.ncols();
        let Formulation { g, m, h, .. } = &mut self.form;
        for i in 0..l {
            let sq = if i + 1 == l { &self.sq_last } else { &self.sq };
            m.view_mut((i * ny, 0), (ny, nz))
                .gemm(1.0, sq, &g.view((i * ny, 0), (ny, nz)), 0.0);
        }
        if let Some(qp) = &mut self.qp {
            h.gemm_tr(1.0, m, m, 0.0);
            qp.update_matrices(&self.form)?;
        }
        Ok(())
    }

    /// Solves for the coefficients `z` of the perturbation (7.51 / 7.55,
    /// B.28 / B.29, B.32 / B.38) and expands `dU = Phi_b z`.
    fn solve(&mut self) -> Result<QpOutcome> {
        let out = match &mut self.qp {
            Some(qp) => qp.solve(
                &self.e,
                &self.ubar,
                &self.u_prev,
                &self.ybar,
                &self.form,
                &self.zero,
                &mut self.z,
            )?,
            None => {
                self.lsq.solve(&self.form.m, &self.b, &mut self.z)?;
                QpOutcome {
                    status: QpStatus::Solved,
                    iterations: 0,
                    relaxed: 0,
                    max_relaxation: 0.0,
                }
            }
        };
        if self.pulses {
            self.du.copy_from(&self.z);
        } else {
            self.du.gemv(1.0, &self.dirs, &self.z, 0.0);
        }
        Ok(out)
    }

    /// `U = base + du`, `Y = ybar + G z`.
    fn finish(&mut self, from_prev: bool) {
        let base = if from_prev {
            &self.ubar_prev
        } else {
            &self.ubar
        };
        self.u_full.copy_from(base);
        self.u_full += &self.du;
        let yb = if from_prev {
            &self.ybar_prev
        } else {
            &self.ybar
        };
        self.y_pred.copy_from(yb);
        self.y_pred.gemv(1.0, &self.form.g, &self.z, 1.0);
    }
}

impl<M, P> Controller for NonlinearMpc<M, P>
where
    M: PredictionModel + Send,
    M::Stepper: Send,
    P: DisturbancePreview,
{
    fn nx(&self) -> usize {
        self.w.nx
    }
    fn nu(&self) -> usize {
        self.w.nu
    }
    fn ny(&self) -> usize {
        self.w.ny
    }
    fn horizon(&self) -> usize {
        self.w.settings.horizon
    }
    fn dt(&self) -> f64 {
        self.w.settings.dt
    }
    fn applied(&self) -> usize {
        self.w.settings.applied
    }

    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<ControlOutput<'_>> {
        let start = Instant::now();
        let (model, preview, w) = (&self.model, &self.preview, &mut self.w);
        w.load(x, reference, disturbance)?;
        w.shift_plan();
        let mut cost = w.nominal(model, preview, t)?;
        let mut stats = SolveStats::default();
        let it = w.settings.iterations;
        let mut n = 0;
        loop {
            n += 1;
            w.linearise(model, preview, t)?;
            let out = w.solve()?;
            stats.iterations += out.iterations;
            stats.status = out.status;
            stats.relaxed = out.relaxed;
            stats.max_relaxation = out.max_relaxation;
            let step = w.du.amax();
            let size = w
                .ubar
                .iter()
                .zip(w.du.iter())
                .fold(0.0f64, |m, (a, b)| m.max((a + b).abs()));
            if n >= it.max_iterations || step <= it.step_tolerance * (1.0 + size) {
                w.finish(false);
                break;
            }
            // Gauss-Newton: re-linearise about Ubar + alpha dU if the true
            // cost drops (alpha = 1, 1/2, 1/4, 1/8).
            w.ubar_prev.copy_from(&w.ubar);
            w.ybar_prev.copy_from(&w.ybar);
            let mut accepted = false;
            let mut alpha = 1.0;
            for _ in 0..4 {
                w.ubar.copy_from(&w.ubar_prev);
                w.ubar.axpy(alpha, &w.du, 1.0);
                let c = w.nominal(model, preview, t)?;
                if c < cost {
                    cost = c;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            if !accepted {
                if n == 1 {
                    // The thesis step, from the first linearisation.
                    w.finish(true);
                } else {
                    // Keep the last accepted nominal and its exact prediction.
                    w.du.fill(0.0);
                    w.z.fill(0.0);
                    w.finish(true);
                }
                break;
            }
        }
        w.linearisations = n;
        let nu = w.nu;
        let n_apply = w.settings.applied * nu;
        w.u_prev.copy_from(&w.u_full.rows(n_apply - nu, nu));
        w.has_plan = true;
        finite("control history", w.u_full.as_slice())?;
        stats.solve_time = start.elapsed().as_secs_f64();
        Ok(ControlOutput {
            u: &w.u_full.as_slice()[..n_apply],
            plan: w.u_full.as_slice(),
            predicted: w.y_pred.as_slice(),
            stats,
        })
    }

    fn reset(&mut self) {
        let w = &mut self.w;
        w.u_prev.fill(0.0);
        w.u_full.fill(0.0);
        w.has_plan = false;
        w.plan_is_nominal = false;
    }
}
