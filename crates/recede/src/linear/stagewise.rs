//! The stagewise QP path of linear MPC: the controller's problem handed to
//! [`crate::qp::stagewise`] with the states as variables, so nothing is
//! condensed (no `O(l^3)` build, no `A^l` in the matrices: an unstable plant
//! needs no pre-stabilisation).
//!
//! [`QpPath`] names the path and [`QpPath::resolve`] is the rule
//! [`LinearMpc`](super::LinearMpc) applies; the path itself (same weights,
//! limits, soft penalty, move blocking and disturbance preview as the
//! condensed controller) is private to the controller.

use super::constraints::BoundSchedule;
use super::controller::LinearMpcSettings;
use super::cost::Weights;
use crate::error::{MpcError, Result};
use crate::model::LinearModel;
use crate::qp::stagewise::{StageBounds, StagewiseInfo, StagewiseProblem, StagewiseSolver};
use crate::qp::Backend;
use nalgebra::DMatrix;

/// Which QP a linear MPC solves (scenario key `controller.qp_path`:
/// `"auto"`, `"condensed"`, `"stagewise"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum QpPath {
    /// The path [`QpPath::resolve`] picks from the problem.
    #[default]
    Auto,
    /// The condensed problem in the decision variable of
    /// [`Formulation`](super::Formulation): prediction matrices built once,
    /// the unconstrained gain by SVD, dense QP solvers (any basis,
    /// pre-stabilisation, any [`Backend`]).
    Condensed,
    /// The stagewise problem (states as variables) solved by the Riccati
    /// interior point of [`crate::qp::stagewise`]; without limits one
    /// Riccati solve per step. Plain parametrisation only (no basis, no
    /// pre-stabilisation), discrete model, built-in backend.
    Stagewise,
}

/// [`QpPath::Auto`] picks the stagewise path from this many condensed
/// decision variables `m·nu` on.
///
/// Measured on the helicopter Q3 problem (`nu = 2`, 40 Hz, `cargo bench -p
/// recede --bench horizon`, see ARCHITECTURE.md "The stagewise QP"): at
/// `m·nu = 160` (l = 80) the condensed step is faster (median 0.07 against
/// about 0.4 ms) and builds in 50 ms; at `m·nu = 320` (l = 160) the condensed
/// build takes about 0.4 s and its worst steps exceed the stagewise ones,
/// and both grow as `O(l^3)` beyond.
pub const STAGEWISE_FROM_SIZE: usize = 320;

/// [`QpPath::Auto`] picks the stagewise path for every horizon from this
/// one on, whatever the sizes (the condensed `Theta` alone has
/// `l^2 ny nu` entries).
pub const STAGEWISE_FROM_HORIZON: usize = 640;

/// [`QpPath::Auto`] picks the stagewise path for a constrained controller
/// of an unstable model once `rho(A)^l` exceeds this: the plain condensed
/// `M` carries `A^l`, its condition number grows with `rho^l`, and the
/// condensed QP fails where it is numerically rank-deficient. Measured on
/// the thesis pendulum (`rho = 1.316` at Ts = 0.1): `cond(M) = 5.5e7` at
/// l = 80 (`rho^80 = 3.5e9`, solved from the QR of `M`), rank-deficient at
/// l = 160 (`rho^160 = 1.2e19`, ARCHITECTURE.md "Conditioning"). The limit
/// `1e12` (l = 101 for the pendulum) keeps the condensed path where it was
/// measured to work.
pub const UNSTABLE_GROWTH_LIMIT: f64 = 1e12;

impl QpPath {
    /// The path this setting stands for with `model` and `settings`: an
    /// explicit choice as is; [`QpPath::Auto`] is
    ///
    /// 1. condensed when the stagewise path cannot represent the problem (a
    ///    basis, a pre-stabilising gain, a continuous model, a QP backend
    ///    other than the built-in one) or its input weight `R + S` is not
    ///    positive definite (the condensed path then takes the minimum-norm
    ///    solution; the Riccati recursion needs a definite input block);
    /// 2. else stagewise when `m·nu >= ` [`STAGEWISE_FROM_SIZE`] or
    ///    `l >= ` [`STAGEWISE_FROM_HORIZON`] (the condensed build and step
    ///    grow as `O(l^3)` and `O(l^2)`, the stagewise step as `O(l)`);
    /// 3. else stagewise when the controller is constrained, the model is
    ///    unstable and `rho(A)^l > ` [`UNSTABLE_GROWTH_LIMIT`];
    /// 4. else condensed (faster per step at short horizons).
    ///
    /// `settings.weights` of `None` stands for the default `Q = I`, `R = I`.
    pub fn resolve(self, model: &LinearModel, settings: &LinearMpcSettings) -> QpPath {
        match self {
            QpPath::Auto => auto_path(model, settings),
            other => other,
        }
    }
}

fn auto_path(model: &LinearModel, settings: &LinearMpcSettings) -> QpPath {
    if unsupported(model, settings).is_some() {
        return QpPath::Condensed;
    }
    if let Some(w) = &settings.weights {
        if !input_weight_definite(w) {
            return QpPath::Condensed;
        }
    }
    let (l, m) = (settings.horizon, settings.control_horizon);
    if m.saturating_mul(model.nu()) >= STAGEWISE_FROM_SIZE || l >= STAGEWISE_FROM_HORIZON {
        return QpPath::Stagewise;
    }
    if settings.constraints.is_some() {
        if let Ok(rho) = crate::analysis::spectral_radius(&model.a) {
            if rho > 1.0 && l as f64 * rho.ln() > UNSTABLE_GROWTH_LIMIT.ln() {
                return QpPath::Stagewise;
            }
        }
    }
    QpPath::Condensed
}

/// Why the stagewise path cannot solve this problem, if it cannot.
fn unsupported(model: &LinearModel, settings: &LinearMpcSettings) -> Option<&'static str> {
    if settings.basis.is_some() {
        return Some(
            "the stagewise path decides the controls themselves: it has no basis of the control \
             history (use qp_path = condensed)",
        );
    }
    if settings.prestabilize.is_some() {
        return Some(
            "the stagewise path needs no pre-stabilisation and has none (drop prestabilize or \
             use qp_path = condensed)",
        );
    }
    if model.dt.is_none() {
        return Some("the stagewise path needs a discrete model: discretise it first");
    }
    if settings
        .constraints
        .as_ref()
        .is_some_and(|c| c.backend != Backend::Builtin)
    {
        return Some(
            "constraints.backend selects a solver of the condensed QP (use qp_path = condensed)",
        );
    }
    None
}

/// `R + S` (S when present) positive definite, by Cholesky.
fn input_weight_definite(w: &Weights) -> bool {
    let mut r = w.r.clone();
    if let Some(s) = &w.s {
        if s.shape() == r.shape() {
            r += s;
        }
    }
    r.cholesky().is_some()
}

/// The stagewise path of a [`LinearMpc`](super::LinearMpc): the problem, its
/// solver and the step workspace (allocated at construction).
#[derive(Debug, Clone)]
pub(crate) struct StagewiseStage {
    solver: StagewiseSolver,
    nx: usize,
    nu: usize,
    ny: usize,
    nv: usize,
    l: usize,
    /// Control horizon (free controls).
    m: usize,
    applied: usize,
    model: LinearModel,
    /// `Bd v_k`, `k < l-1` (stage-major).
    affine: Vec<f64>,
    /// `Dd v_k`, `k < l`.
    offset: Vec<f64>,
    /// Whether `affine` and `offset` hold a preview (else zero).
    previewed: bool,
    /// The previous plan shifted by the applied controls (the plan kept
    /// when a solve fails).
    fallback: Vec<f64>,
    /// Simulation workspace of the fallback plan.
    xs: Vec<f64>,
    xn: Vec<f64>,
    /// The settings' limits (what [`LinearMpc::clear_bounds`](super::LinearMpc::clear_bounds)
    /// returns to) and the buffer a [`BoundSchedule`] is expanded into.
    static_bounds: StageBounds,
    scheduled: StageBounds,
    /// The schedule being checked (becomes `scheduled` when accepted).
    candidate: StageBounds,
    /// Whether `scheduled` (else `static_bounds`) is in force.
    schedule_active: bool,
}

/// `v` (empty: no limit, else `n` entries) with a finite placeholder on the
/// channels of `reserve` that `v` leaves unlimited, so that the solver
/// builds rows for them (`lower`: a lower limit). The placeholder is
/// replaced by the true (infinite) limit before any solve.
fn reserved(v: &[f64], n: usize, reserve: &[usize], lower: bool) -> Vec<f64> {
    let unlimited = if lower {
        f64::NEG_INFINITY
    } else {
        f64::INFINITY
    };
    let mut out = if v.is_empty() {
        vec![unlimited; n]
    } else {
        v.to_vec()
    };
    let mut any = !v.is_empty();
    for &j in reserve {
        if j < n && !out[j].is_finite() {
            out[j] = if lower { -1e30 } else { 1e30 };
            any = true;
        }
    }
    if any {
        out
    } else {
        Vec::new()
    }
}

impl StagewiseStage {
    /// Builds the stagewise problem of `model` under `settings` with the
    /// weights `weights` (the settings' with defaults filled in).
    ///
    /// # Errors
    /// [`MpcError::Setting`] (name `qp_path`) for what the path cannot
    /// represent (see [`QpPath::resolve`]); the errors of
    /// [`StagewiseProblem::validate`] and [`RiccatiSettings::validate`](crate::qp::stagewise::RiccatiSettings::validate).
    pub(crate) fn new(
        model: &LinearModel,
        settings: &LinearMpcSettings,
        weights: Weights,
    ) -> Result<Self> {
        if let Some(why) = unsupported(model, settings) {
            return Err(MpcError::setting("qp_path", why));
        }
        let (nx, nu, ny, nv) = (model.nx(), model.nu(), model.ny(), model.nv());
        let (l, m) = (settings.horizon, settings.control_horizon);
        let mut p = StagewiseProblem::lti(
            model.a.clone(),
            model.b.clone(),
            model.c.clone(),
            model.d.clone(),
            l,
            weights,
        );
        p.control_horizon = m;
        let mut static_bounds = StageBounds::default();
        if let Some(c) = &settings.constraints {
            c.validate(nu, ny)?;
            static_bounds = StageBounds {
                u_min: c.u_min.clone(),
                u_max: c.u_max.clone(),
                du_min: c.du_min.clone(),
                du_max: c.du_max.clone(),
                y_min: c.y_min.clone(),
                y_max: c.y_max.clone(),
            };
            // The channels a schedule may bound get rows now (the solver
            // has rows only for limits given at construction), inactive
            // until a schedule gives them a finite limit.
            let ps = &c.per_step;
            // As on the condensed path (where input limits are simple
            // bounds), a controller meant for schedules may schedule every
            // input, listed in `per_step.u` or not.
            let all_inputs: Vec<usize> = if ps.u.is_empty() && ps.du.is_empty() && ps.y.is_empty() {
                Vec::new()
            } else {
                (0..nu).collect()
            };
            p.bounds = StageBounds {
                u_min: reserved(&c.u_min, nu, &all_inputs, true),
                u_max: reserved(&c.u_max, nu, &all_inputs, false),
                du_min: reserved(&c.du_min, nu, &ps.du, true),
                du_max: reserved(&c.du_max, nu, &ps.du, false),
                y_min: reserved(&c.y_min, ny, &ps.y, true),
                y_max: reserved(&c.y_max, ny, &ps.y, false),
            };
            p.soft_outputs = c.soft_outputs;
        }
        let mut solver = StagewiseSolver::new(&p, settings.stagewise)?;
        if settings.constraints.is_some() {
            solver.set_bounds(&static_bounds)?;
        }
        let cap = |n: usize| Vec::with_capacity(n);
        // (a clone would not keep the capacity)
        let buffer = || StageBounds {
            u_min: cap(m * nu),
            u_max: cap(m * nu),
            du_min: cap(m * nu),
            du_max: cap(m * nu),
            y_min: cap(l * ny),
            y_max: cap(l * ny),
        };
        Ok(StagewiseStage {
            solver,
            static_bounds,
            candidate: buffer(),
            scheduled: buffer(),
            schedule_active: false,
            nx,
            nu,
            ny,
            nv,
            l,
            m,
            applied: settings.applied,
            model: model.clone(),
            affine: vec![0.0; l.saturating_sub(1) * nx],
            offset: vec![0.0; l * ny],
            previewed: false,
            fallback: vec![0.0; m * nu],
            xs: vec![0.0; nx],
            xn: vec![0.0; nx],
        })
    }

    /// Replaces the limits, per stage (see [`StageBounds`]).
    ///
    /// # Errors
    /// Those of [`StagewiseSolver::set_bounds`].
    pub(crate) fn set_bounds(&mut self, b: &StageBounds) -> Result<()> {
        self.solver.set_bounds(b)
    }

    /// The limits of a [`BoundSchedule`] for the following steps: an empty
    /// field keeps the settings' limit of that field, a full one (`m·nu`
    /// inputs, `l·ny` outputs, time-major as the stages) replaces it. Does
    /// not allocate (the buffer has the full capacity).
    ///
    /// # Errors
    /// [`MpcError::Dimension`] for a field of another length; those of
    /// [`StagewiseSolver::set_bounds`] (a finite limit on a channel without
    /// rows is a `Setting` error naming `bounds`). On error the previous
    /// limits stay.
    pub(crate) fn set_schedule(&mut self, s: &BoundSchedule) -> Result<()> {
        let (l, m, nu, ny) = (self.l, self.m, self.nu, self.ny);
        let st = &self.static_bounds;
        let b = &mut self.candidate;
        for (what, dst, given, fixed, n) in [
            ("u_min", &mut b.u_min, &s.u_min, &st.u_min, m * nu),
            ("u_max", &mut b.u_max, &s.u_max, &st.u_max, m * nu),
            ("du_min", &mut b.du_min, &s.du_min, &st.du_min, m * nu),
            ("du_max", &mut b.du_max, &s.du_max, &st.du_max, m * nu),
            ("y_min", &mut b.y_min, &s.y_min, &st.y_min, l * ny),
            ("y_max", &mut b.y_max, &s.y_max, &st.y_max, l * ny),
        ] {
            if !given.is_empty() && given.len() != n {
                return Err(MpcError::dim(
                    format!("bound schedule {what}"),
                    format!("0 or {n}"),
                    given.len(),
                ));
            }
            dst.clear();
            dst.extend_from_slice(if given.is_empty() { fixed } else { given });
        }
        match self.solver.set_bounds(&self.candidate) {
            Ok(()) => {
                std::mem::swap(&mut self.candidate, &mut self.scheduled);
                self.schedule_active = true;
                Ok(())
            }
            Err(e) => {
                // The solver may hold part of the rejected limits: put back
                // the ones in force (accepted before, so this succeeds).
                let keep = if self.schedule_active {
                    &self.scheduled
                } else {
                    &self.static_bounds
                };
                let _ = self.solver.set_bounds(keep);
                Err(e)
            }
        }
    }

    /// Back to the settings' limits.
    pub(crate) fn clear_schedule(&mut self) {
        // The static limits were accepted at construction.
        let _ = self.solver.set_bounds(&self.static_bounds);
        self.schedule_active = false;
    }

    /// One control step: state `x`, previous control `u_prev`, the
    /// reference over the horizon `yref` (`l·ny`, checked by the caller) and
    /// the disturbance preview (`l·nv`, checked by the caller, or `None`).
    /// `plan` holds the previous plan on entry and this step's on return
    /// (`m·nu`); `predicted` receives the outputs (`l·ny`). After a failed
    /// solve the plan is the previous one shifted by the applied controls
    /// (last control held) and `predicted` its simulation, as the condensed
    /// path does. Does not allocate.
    ///
    /// # Errors
    /// Dimension and finiteness errors of `x` and `u_prev`.
    pub(crate) fn step(
        &mut self,
        x: &[f64],
        u_prev: &[f64],
        yref: &[f64],
        preview: Option<&[f64]>,
        plan: &mut [f64],
        predicted: &mut [f64],
    ) -> Result<StagewiseInfo> {
        let (nx, nu, ny, nv, l) = (self.nx, self.nu, self.ny, self.nv, self.l);
        match preview {
            Some(v) => {
                for k in 0..l {
                    let vk = &v[k * nv..(k + 1) * nv];
                    for r in 0..ny {
                        self.offset[k * ny + r] =
                            (0..nv).map(|j| self.model.dd[(r, j)] * vk[j]).sum();
                    }
                    if k + 1 < l {
                        for r in 0..nx {
                            self.affine[k * nx + r] =
                                (0..nv).map(|j| self.model.bd[(r, j)] * vk[j]).sum();
                        }
                    }
                }
                self.solver.set_affine(&self.affine)?;
                self.solver.set_output_offset(&self.offset)?;
                self.previewed = true;
            }
            None if self.previewed => {
                self.affine.fill(0.0);
                self.offset.fill(0.0);
                self.solver.set_affine(&[])?;
                self.solver.set_output_offset(&[])?;
                self.previewed = false;
            }
            None => {}
        }
        self.solver.set_initial(x, u_prev)?;
        self.solver.set_reference(yref)?;
        crate::mpc_common::shift_hold(plan, &mut self.fallback, self.applied * nu, nu);
        self.solver.shift_warm_start(self.applied);
        let info = self.solver.solve();
        if info.status.is_solved() {
            plan.copy_from_slice(self.solver.inputs());
            predicted.copy_from_slice(self.solver.outputs());
        } else {
            plan.copy_from_slice(&self.fallback);
            self.simulate(x, plan, predicted);
        }
        Ok(info)
    }

    /// The outputs of `plan` (held after `m`) from `x` on the model with the
    /// current preview.
    fn simulate(&mut self, x: &[f64], plan: &[f64], predicted: &mut [f64]) {
        let (nx, nu, ny, l) = (self.nx, self.nu, self.ny, self.l);
        let m = plan.len() / nu;
        let md = &self.model;
        self.xs.copy_from_slice(x);
        for k in 0..l {
            let u = &plan[k.min(m - 1) * nu..(k.min(m - 1) + 1) * nu];
            for r in 0..ny {
                let cx: f64 = self
                    .xs
                    .iter()
                    .enumerate()
                    .map(|(c, xc)| md.c[(r, c)] * xc)
                    .sum();
                let du: f64 = u.iter().enumerate().map(|(c, uc)| md.d[(r, c)] * uc).sum();
                predicted[k * ny + r] = self.offset[k * ny + r] + cx + du;
            }
            if k + 1 < l {
                let xs = &self.xs;
                let affine = &self.affine[k * nx..(k + 1) * nx];
                for (r, (xn, c0)) in self.xn.iter_mut().zip(affine).enumerate() {
                    let ax: f64 = xs.iter().enumerate().map(|(c, xc)| md.a[(r, c)] * xc).sum();
                    let bu: f64 = u.iter().enumerate().map(|(c, uc)| md.b[(r, c)] * uc).sum();
                    *xn = c0 + ax + bu;
                }
                std::mem::swap(&mut self.xs, &mut self.xn);
            }
        }
    }

    /// Forgets the warm start: the next solve starts cold.
    pub(crate) fn reset(&mut self) {
        self.solver.cold_start();
    }

    /// The solver (states, multipliers).
    pub(crate) fn solver(&self) -> &StagewiseSolver {
        &self.solver
    }

    /// The unconstrained plan for the state `x`, the reference `yref`
    /// (`l·ny`) and `u(k-1) = 0` without preview, on a copy of this problem
    /// without limits: the columns of the condensed gains. Allocates.
    pub(crate) fn unconstrained(
        model: &LinearModel,
        settings: &LinearMpcSettings,
        weights: &Weights,
    ) -> Result<UnconstrainedStagewise> {
        let mut s = settings.clone();
        s.constraints = None;
        s.applied = 1;
        Ok(UnconstrainedStagewise {
            stage: StagewiseStage::new(model, &s, weights.clone())?,
        })
    }
}

/// The unconstrained stagewise problem of a controller, for its gains.
pub(crate) struct UnconstrainedStagewise {
    stage: StagewiseStage,
}

impl UnconstrainedStagewise {
    /// The plan (`m·nu`) for state `x` and reference `yref` (`l·ny`),
    /// `u(k-1) = 0`, no preview.
    ///
    /// # Errors
    /// [`MpcError::Numerical`] when the Riccati solve fails.
    pub(crate) fn plan(&mut self, x: &[f64], yref: &[f64], out: &mut [f64]) -> Result<()> {
        let st = &mut self.stage;
        let (l, ny, nu) = (st.l, st.ny, st.nu);
        let zero_u = vec![0.0; nu];
        let mut predicted = vec![0.0; l * ny];
        st.reset();
        let info = st.step(x, &zero_u, yref, None, out, &mut predicted)?;
        if !info.status.is_solved() {
            return Err(MpcError::Numerical {
                what: "the unconstrained stagewise solve of the controller's gains".into(),
                reason: format!("ended {:?}", info.status),
            });
        }
        Ok(())
    }
}

/// `u(k) = -K x(k)` of the unconstrained controller (`Yref = 0`, no
/// disturbance, `u(k-1) = 0`) by `nx` Riccati solves.
pub(crate) fn state_feedback(
    model: &LinearModel,
    settings: &LinearMpcSettings,
    weights: &Weights,
) -> Result<DMatrix<f64>> {
    let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
    let mut u = StagewiseStage::unconstrained(model, settings, weights)?;
    let yref = vec![0.0; settings.horizon * ny];
    let mut plan = vec![0.0; settings.control_horizon * nu];
    let mut k = DMatrix::zeros(nu, nx);
    let mut x = vec![0.0; nx];
    for j in 0..nx {
        x.fill(0.0);
        x[j] = 1.0;
        u.plan(&x, &yref, &mut plan)?;
        for (i, p) in plan.iter().take(nu).enumerate() {
            k[(i, j)] = -p;
        }
    }
    Ok(k)
}

/// The map from `E = Yref` to the plan `U` at `x = 0`, `u(k-1) = 0` (the
/// condensed gain of (3.62)) by `l·ny` Riccati solves.
pub(crate) fn gain(
    model: &LinearModel,
    settings: &LinearMpcSettings,
    weights: &Weights,
) -> Result<DMatrix<f64>> {
    let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
    let (l, m) = (settings.horizon, settings.control_horizon);
    let mut u = StagewiseStage::unconstrained(model, settings, weights)?;
    let mut yref = vec![0.0; l * ny];
    let mut plan = vec![0.0; m * nu];
    let x = vec![0.0; nx];
    let mut g = DMatrix::zeros(m * nu, l * ny);
    for j in 0..l * ny {
        yref.fill(0.0);
        yref[j] = 1.0;
        u.plan(&x, &yref, &mut plan)?;
        g.column_mut(j).copy_from_slice(&plan);
    }
    Ok(g)
}
