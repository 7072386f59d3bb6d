//! The stagewise QP path of [`NonlinearMpc`](super::NonlinearMpc): the
//! linearisation about the nominal trajectory handed to
//! [`crate::qp::stagewise`] stage by stage, with the states as variables, so
//! that nothing is condensed (no sensitivity matrix, no `O(l^2)`
//! trajectories, no `O(l^3)` factorisation): long horizons are possible.
//!
//! Per stage `k` along the nominal `(xbar_k, ubar_k)` (the states the
//! nominal trajectory recorded at the start of each sample):
//!
//! - `A_k = df/dx`, `B_k = df/du` of the discrete step `f` (the controller's
//!   integrator over one sample, `substeps` steps with `u`, `v` held) by
//!   perturbed one-step simulations, `nx + nu` per stage (twice that with
//!   central differences), from the nominal's integrator workspace at that
//!   sample;
//! - `C_k = dg/dx`, `D_k = dg/du` of the output map, numerically (exact to
//!   round-off for a linear output map);
//! - the offsets make the QP the linearisation of the nonlinear prediction
//!   in multiple-shooting form, in the absolute variables `(x_k, u_k)`:
//!   `x_{k+1} = f(xbar_k, ubar_k) + A_k (x_k - xbar_k) + B_k (u_k - ubar_k)`
//!   (so the defect `f(xbar_k, ubar_k) - xbar_{k+1}` is in the affine term;
//!   it is zero for the simulated nominal of single shooting and the
//!   iterate's defect with multiple shooting, [`Shooting::Multiple`](super::Shooting)), `y_k = ybar_k + C_k (x_k - xbar_k)
//!   + D_k (u_k - ubar_k)`, and the reference `ybar_k + E_k` with the wrapped
//!   tracking error `E_k`.
//!
//! The QP is then the condensed path's subproblem with the Gauss-Newton
//! Hessian (the same weights, limits and soft penalty; `Theta` is the
//! product of the stage Jacobians instead of the difference quotients of
//! whole trajectories, equal to first order in the perturbation), and the
//! outer loop (line search on the nonlinear cost, status) is the same.
//!
//! **Perturbations.** An input `j` is perturbed by the pulse perturbation of
//! the condensed path (`perturbation · s_u,j`, or `perturbation` in absolute
//! units), so that `B_k` is the same difference quotient as the condensed
//! path's first sensitivity row of that pulse. States have no perturbation
//! on the condensed path (and the thesis's unit pulse in control units, the
//! scenario default, would be a secant over a whole radian of a pendulum
//! state): a state `i` is perturbed as [`crate::model::linearize`] does,
//! by `rel_step · max(|xbar_i|, s_x,i)` (`rel_step` of
//! [`LinearizeSettings`](crate::model::LinearizeSettings), 6e-6; `s_x` the
//! state scale). The step actually taken (after rounding) divides the
//! difference.
//!
//! **Rules.** [`auto_path`] is the [`QpPath::Auto`] rule; [`unsupported`]
//! says what the path cannot do (a basis, PC4's multistep predictions, the
//! quasi-Newton Hessian, per-step bound channels, other QP backends, an
//! input weight `R + S` that is not positive definite).

use super::settings::{NonlinearMpcSettings, PerturbationUnits};
use crate::error::{MpcError, Result};
use crate::linear::constraints::QpOutcome;
use crate::linear::{BoundSchedule, Weights};
use crate::qp::stagewise::{StageBounds, StagewiseProblem, StagewiseSolver};
use nalgebra::{DMatrix, DVector};

mod jacobian;
mod rules;
mod shooting;
pub(crate) use jacobian::{disturbance, one_step};
pub use rules::*;

/// The stage matrices of one stage of the last linearisation
/// ([`NonlinearMpc::stage_jacobians`](super::NonlinearMpc::stage_jacobians)).
#[derive(Debug, Clone, Copy)]
pub struct StageJacobians<'a> {
    /// `A_k = df/dx` (nx x nx).
    pub a: &'a DMatrix<f64>,
    /// `B_k = df/du` (nx x nu).
    pub b: &'a DMatrix<f64>,
    /// `C_k = dg/dx` (ny x nx).
    pub c: &'a DMatrix<f64>,
    /// `D_k = dg/du` (ny x nu).
    pub d: &'a DMatrix<f64>,
    /// The affine term `c_k` of the dynamics (nx).
    pub affine: &'a [f64],
}

/// The workspace of the stagewise path (allocated at construction).
pub(crate) struct StagewiseLin<S> {
    solver: StagewiseSolver,
    weights: Weights,
    nx: usize,
    nu: usize,
    ny: usize,
    l: usize,
    m: usize,
    applied: usize,
    /// `R` multiplier of the last free control (held-control scaling).
    r_last: f64,
    /// Stage Jacobians: `A_k`, `B_k` (`k < l - 1`), `C_k`, `D_k` (`k < l`).
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    c: Vec<DMatrix<f64>>,
    d: Vec<DMatrix<f64>>,
    /// `c_k` ((l-1)·nx), `e_k` (l·ny), the reference `ybar + E` (l·ny).
    affine: Vec<f64>,
    offset: Vec<f64>,
    reference: Vec<f64>,
    /// The tracking error `E` of the linearisation (l·ny).
    err: Vec<f64>,
    /// Perturbations of the inputs (nu); the state scales (nx).
    u_step: Vec<f64>,
    x_step: Vec<f64>,
    /// One-step simulation workspace.
    stepper: S,
    xw: Vec<f64>,
    uw: Vec<f64>,
    vw: Vec<f64>,
    fx: Vec<f64>,
    fp: Vec<f64>,
    fm: Vec<f64>,
    yp: Vec<f64>,
    ym: Vec<f64>,
    /// The step's linearised output change `Theta dU` (l·ny), the plan
    /// `Ubar + dU` (m·nu), forward and adjoint states (nx), `Q dy` (ny),
    /// `B dU` (m·nu), the error `E - dy` (l·ny).
    dy: Vec<f64>,
    plan: Vec<f64>,
    dx: Vec<f64>,
    dx_next: Vec<f64>,
    lam: Vec<f64>,
    lam_next: Vec<f64>,
    qdy: Vec<f64>,
    grad: Vec<f64>,
    ew: Vec<f64>,
    /// The settings' limits (for [`StagewiseLin::clear_bounds`]) and a
    /// buffer for schedules.
    static_bounds: StageBounds,
    scheduled: StageBounds,
    /// The schedule being checked (becomes `scheduled` when accepted), and
    /// whether `scheduled` (else `static_bounds`) is in force.
    candidate: StageBounds,
    schedule_active: bool,
    empty: DMatrix<f64>,
}

impl<S> StagewiseLin<S> {
    /// The path for `model` under `settings` with the filled-in `weights`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] (`qp_path`) for what the path cannot represent;
    /// constraint and problem validation errors.
    pub(crate) fn new<M: super::PredictionModel<Stepper = S>>(
        model: &M,
        settings: &NonlinearMpcSettings,
        weights: &Weights,
        u_scale: &[f64],
        x_scale: &[f64],
    ) -> Result<Self> {
        if let Some((field, why)) = unsupported(settings, weights) {
            return Err(MpcError::setting(
                "qp_path",
                format!("stagewise: {why} (setting {field})"),
            ));
        }
        let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
        if nx == 0 {
            return Err(MpcError::setting(
                "qp_path",
                "the stagewise path needs a model with states",
            ));
        }
        let (l, m) = (settings.horizon, settings.control_horizon);
        // D = 0 at construction: output limits at stage 0 (which no control
        // moves unless the output feeds the input through) get no row.
        let mut p = StagewiseProblem::lti(
            DMatrix::identity(nx, nx),
            DMatrix::zeros(nx, nu),
            DMatrix::zeros(ny, nx),
            DMatrix::zeros(ny, nu),
            l,
            weights.clone(),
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
            p.bounds = static_bounds.clone();
            p.soft_outputs = c.soft_outputs;
        }
        let solver = StagewiseSolver::new(&p, Default::default())?;
        let u_step: Vec<f64> = (0..nu)
            .map(|j| match settings.perturbation_units {
                PerturbationUnits::Absolute => settings.perturbation,
                PerturbationUnits::InputScale => settings.perturbation * u_scale[j],
            })
            .collect();
        let x_step = x_scale.to_vec();
        let cap = |n: usize| StageBounds {
            u_min: Vec::with_capacity(m * nu),
            u_max: Vec::with_capacity(m * nu),
            du_min: Vec::with_capacity(m * nu),
            du_max: Vec::with_capacity(m * nu),
            y_min: Vec::with_capacity(n),
            y_max: Vec::with_capacity(n),
        };
        let r_last = if weights.scale_held_control && l > m {
            (l - m + 1) as f64
        } else {
            1.0
        };
        let trans = l.saturating_sub(1);
        Ok(StagewiseLin {
            solver,
            weights: weights.clone(),
            nx,
            nu,
            ny,
            l,
            m,
            applied: settings.applied,
            r_last,
            a: vec![DMatrix::zeros(nx, nx); trans],
            b: vec![DMatrix::zeros(nx, nu); trans],
            c: vec![DMatrix::zeros(ny, nx); l],
            d: vec![DMatrix::zeros(ny, nu); l],
            affine: vec![0.0; trans * nx],
            offset: vec![0.0; l * ny],
            reference: vec![0.0; l * ny],
            err: vec![0.0; l * ny],
            u_step,
            x_step,
            stepper: model.stepper(settings.integrator),
            xw: vec![0.0; nx],
            uw: vec![0.0; nu],
            vw: vec![0.0; model.nv()],
            fx: vec![0.0; nx],
            fp: vec![0.0; nx],
            fm: vec![0.0; nx],
            yp: vec![0.0; ny],
            ym: vec![0.0; ny],
            dy: vec![0.0; l * ny],
            plan: vec![0.0; m * nu],
            dx: vec![0.0; nx],
            dx_next: vec![0.0; nx],
            lam: vec![0.0; nx],
            lam_next: vec![0.0; nx],
            qdy: vec![0.0; ny],
            grad: vec![0.0; m * nu],
            ew: vec![0.0; l * ny],
            static_bounds,
            scheduled: cap(l * ny),
            candidate: cap(l * ny),
            schedule_active: false,
            empty: DMatrix::zeros(0, 0),
        })
    }

    /// The perturbation of input `j`.
    pub(crate) fn input_step(&self, j: usize) -> f64 {
        self.u_step[j]
    }

    /// A 0 x 0 matrix (what the condensed accessors return on this path).
    pub(crate) fn empty(&self) -> &DMatrix<f64> {
        &self.empty
    }

    /// The solver (tests check its KKT conditions).
    #[cfg(test)]
    pub(crate) fn solver(&self) -> &StagewiseSolver {
        &self.solver
    }

    /// The stage matrices of stage `k` (`A_k`, `B_k` of the last stage are
    /// those of stage `l - 2`: the last stage has no transition).
    pub(crate) fn jacobians(&self, k: usize) -> Option<StageJacobians<'_>> {
        if k + 1 >= self.l {
            return None;
        }
        Some(StageJacobians {
            a: &self.a[k],
            b: &self.b[k],
            c: &self.c[k],
            d: &self.d[k],
            affine: &self.affine[k * self.nx..(k + 1) * self.nx],
        })
    }

    /// The cost `J` of the tracking error `e` (l·ny) and the plan `u`
    /// (m·nu) after `u_prev`: `sum_k e_k' Q_k e_k + sum_i u_i' R_i u_i +
    /// (u_i - u_{i-1})' S (u_i - u_{i-1})`, the condensed `||b||^2`.
    pub(crate) fn cost(&self, e: &[f64], u: &[f64], u_prev: &[f64]) -> f64 {
        let (ny, nu, l, m) = (self.ny, self.nu, self.l, self.m);
        let w = &self.weights;
        let quad = |q: &DMatrix<f64>, x: &[f64]| -> f64 {
            let mut s = 0.0;
            for c in 0..x.len() {
                let mut qc = 0.0;
                for r in 0..x.len() {
                    qc += q[(r, c)] * x[r];
                }
                s += qc * x[c];
            }
            s
        };
        let mut j = 0.0;
        for k in 0..l {
            let q = match &w.q_terminal {
                Some(qt) if k + 1 == l => qt,
                _ => &w.q,
            };
            j += quad(q, &e[k * ny..(k + 1) * ny]);
        }
        for i in 0..m {
            let ui = &u[i * nu..(i + 1) * nu];
            let f = if i + 1 == m { self.r_last } else { 1.0 };
            j += f * quad(&w.r, ui);
            if let Some(s) = &w.s {
                let mut sum = 0.0;
                for c in 0..nu {
                    let before = |r: usize| {
                        if i == 0 {
                            u_prev[r]
                        } else {
                            u[(i - 1) * nu + r]
                        }
                    };
                    let mut sc = 0.0;
                    for r in 0..nu {
                        sc += s[(r, c)] * (ui[r] - before(r));
                    }
                    sum += sc * (ui[c] - before(c));
                }
                j += sum;
            }
        }
        j
    }

    /// Solves the stagewise QP of the last linearisation; `du = U - Ubar`
    /// (also `z`, pulses). A QP that is not solved leaves the step zero.
    pub(crate) fn solve(
        &mut self,
        ubar: &[f64],
        _ybar: &[f64],
        z: &mut DVector<f64>,
        du: &mut DVector<f64>,
    ) -> Result<QpOutcome> {
        let info = self.solver.solve();
        let out = QpOutcome {
            status: info.status,
            iterations: info.iterations,
            relaxed: info.relaxed,
            max_relaxation: info.max_relaxation,
        };
        if info.status.is_solved() {
            for ((d, u), ub) in du.iter_mut().zip(self.solver.inputs()).zip(ubar) {
                *d = u - ub;
            }
        } else {
            du.fill(0.0);
        }
        z.copy_from(du);
        for ((p, ub), d) in self.plan.iter_mut().zip(ubar).zip(du.iter()) {
            *p = ub + d;
        }
        self.forward(du.as_slice());
        Ok(out)
    }

    /// `dy = Theta dU` through the stage Jacobians: `dx_0 = 0`,
    /// `dy_k = C_k dx_k + D_k du_k`, `dx_{k+1} = A_k dx_k + B_k du_k`
    /// (`du_k` held after `m`).
    fn forward(&mut self, du: &[f64]) {
        let (nx, nu, ny, l, m) = (self.nx, self.nu, self.ny, self.l, self.m);
        self.dx.fill(0.0);
        for k in 0..l {
            let j = k.min(m - 1) * nu;
            let duk = &du[j..j + nu];
            let (c, d) = (&self.c[k], &self.d[k]);
            for r in 0..ny {
                let mut v = 0.0;
                for i in 0..nx {
                    v += c[(r, i)] * self.dx[i];
                }
                for i in 0..nu {
                    v += d[(r, i)] * duk[i];
                }
                self.dy[k * ny + r] = v;
            }
            if k + 1 < l {
                let (a, b) = (&self.a[k], &self.b[k]);
                for r in 0..nx {
                    let mut v = 0.0;
                    for i in 0..nx {
                        v += a[(r, i)] * self.dx[i];
                    }
                    for i in 0..nu {
                        v += b[(r, i)] * duk[i];
                    }
                    self.dx_next[r] = v;
                }
                std::mem::swap(&mut self.dx, &mut self.dx_next);
            }
        }
    }

    /// The first-order residual `max |B dU|`, `B` the Gauss-Newton Hessian
    /// `Theta' Q Theta + R + Gamma' S Gamma` of the condensed path (the
    /// adjoint of [`StagewiseLin::forward`], after [`StagewiseLin::solve`]).
    pub(crate) fn residual(&mut self, du: &[f64]) -> f64 {
        let (nx, nu, ny, l, m) = (self.nx, self.nu, self.ny, self.l, self.m);
        let w = &self.weights;
        self.grad.fill(0.0);
        self.lam.fill(0.0);
        for k in (0..l).rev() {
            let q = match &w.q_terminal {
                Some(qt) if k + 1 == l => qt,
                _ => &w.q,
            };
            let dyk = &self.dy[k * ny..(k + 1) * ny];
            for r in 0..ny {
                let mut v = 0.0;
                for i in 0..ny {
                    v += q[(r, i)] * dyk[i];
                }
                self.qdy[r] = v;
            }
            let j = k.min(m - 1) * nu;
            let (c, d) = (&self.c[k], &self.d[k]);
            // grad_u += D' Q dy + B' lam_{k+1}; lam_k = C' Q dy + A' lam_{k+1}
            // (`lam` holds lam_{k+1}, zero after the last stage).
            for i in 0..nu {
                let mut v = 0.0;
                for r in 0..ny {
                    v += d[(r, i)] * self.qdy[r];
                }
                if k + 1 < l {
                    let b = &self.b[k];
                    for r in 0..nx {
                        v += b[(r, i)] * self.lam[r];
                    }
                }
                self.grad[j + i] += v;
            }
            for i in 0..nx {
                let mut v = 0.0;
                for r in 0..ny {
                    v += c[(r, i)] * self.qdy[r];
                }
                if k + 1 < l {
                    let a = &self.a[k];
                    for r in 0..nx {
                        v += a[(r, i)] * self.lam[r];
                    }
                }
                self.lam_next[i] = v;
            }
            std::mem::swap(&mut self.lam, &mut self.lam_next);
        }
        for i in 0..m {
            let f = if i + 1 == m { self.r_last } else { 1.0 };
            for r in 0..nu {
                let mut v = 0.0;
                for c in 0..nu {
                    v += w.r[(r, c)] * du[i * nu + c];
                }
                self.grad[i * nu + r] += f * v;
            }
            if let Some(s) = &w.s {
                // (Gamma' S Gamma du)_i = S (du_i - du_{i-1}) - S (du_{i+1} - du_i).
                for r in 0..nu {
                    let mut v = 0.0;
                    for c in 0..nu {
                        let cur = du[i * nu + c] - if i > 0 { du[(i - 1) * nu + c] } else { 0.0 };
                        v += s[(r, c)] * cur;
                        if i + 1 < m {
                            v -= s[(r, c)] * (du[(i + 1) * nu + c] - du[i * nu + c]);
                        }
                    }
                    self.grad[i * nu + r] += v;
                }
            }
        }
        self.grad.iter().fold(0.0f64, |a, g| a.max(g.abs()))
    }

    /// The change of the cost the subproblem predicts for the step: the
    /// linearised cost at `Ubar + dU` minus `cost` (after
    /// [`StagewiseLin::solve`]).
    pub(crate) fn predicted_change(&mut self, cost: f64, u_prev: &[f64]) -> f64 {
        // (take / put back: moves the buffers, allocates nothing)
        let mut ew = std::mem::take(&mut self.ew);
        let plan = std::mem::take(&mut self.plan);
        for ((w, e), d) in ew.iter_mut().zip(&self.err).zip(&self.dy) {
            *w = e - d;
        }
        let j = self.cost(&ew, &plan, u_prev);
        self.ew = ew;
        self.plan = plan;
        j - cost
    }

    /// The linearised prediction `y = yb + dy`.
    pub(crate) fn predict(&self, yb: &DVector<f64>, y: &mut DVector<f64>) {
        for ((yi, b), d) in y.iter_mut().zip(yb.iter()).zip(&self.dy) {
            *yi = b + d;
        }
    }

    /// Drops the step (`dy = 0`).
    pub(crate) fn clear_step(&mut self) {
        self.dy.fill(0.0);
    }

    /// Forgets the warm start.
    pub(crate) fn reset(&mut self) {
        self.solver.cold_start();
    }

    /// Limits over the horizon for the following steps (see
    /// [`NonlinearMpc::set_bounds`](super::NonlinearMpc::set_bounds)); an
    /// empty field keeps the settings' limit. Does not allocate.
    ///
    /// # Errors
    /// Those of [`StagewiseSolver::set_bounds`].
    pub(crate) fn set_bounds(&mut self, s: &BoundSchedule) -> Result<()> {
        let st = &self.static_bounds;
        let b = &mut self.candidate;
        for (dst, given, fixed) in [
            (&mut b.u_min, &s.u_min, &st.u_min),
            (&mut b.u_max, &s.u_max, &st.u_max),
            (&mut b.du_min, &s.du_min, &st.du_min),
            (&mut b.du_max, &s.du_max, &st.du_max),
            (&mut b.y_min, &s.y_min, &st.y_min),
            (&mut b.y_max, &s.y_max, &st.y_max),
        ] {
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
    pub(crate) fn clear_bounds(&mut self) {
        // The static limits were accepted at construction.
        let _ = self.solver.set_bounds(&self.static_bounds);
        self.schedule_active = false;
    }
}
