//! The multiple-shooting outer loop of the stagewise path
//! ([`Shooting::Multiple`](crate::nonlinear::Shooting)).
//!
//! The iterates are the input plan `ubar` (m·nu) and the states
//! `xbar_1..xbar_{l-1}` (`xbar_0` is the measured state). Each iteration
//!
//! 1. evaluates the iterate: outputs `ybar_k = g(xbar_k, ubar_k)`, the wrapped
//!    tracking error, the cost `J` and the defects
//!    `d_k = f(xbar_k, ubar_k) - xbar_{k+1}` (one one-step simulation per
//!    sample, no trajectory);
//! 2. linearises every stage about `(xbar_k, ubar_k)` (the stage Jacobians of
//!    the stagewise path; the affine terms carry the defects) and solves the
//!    QP, whose solution `(x_QP, u_QP)` gives the step `p = (dx, du)`;
//! 3. stops as **converged** when the input step passes the test of
//!    [`Iterations`](crate::nonlinear::Iterations), the state step passes
//!    the same test in state-scaled units
//!    (`max |dx_k,i| / s_x,i <= step_tolerance (1 + max |xbar_k,i + dx_k,i| / s_x,i)`),
//!    the first-order residual passes its test, **and** the defects of the
//!    iterate are below the step tolerance in the same units
//!    (`max |d_k,i| / s_x,i <= step_tolerance (1 + max |xbar_k,i| / s_x,i)`):
//!    a converged plan is dynamically consistent to that tolerance;
//! 4. otherwise searches along `p` (Armijo backtracking, as on the single
//!    shooting path) on the exact-penalty merit function
//!    `phi = J + mu v + nu |d|_1`, `v` the violation of the limits, `nu`
//!    the L1 penalty of the defects: at least `1.1 · 2 max_k |pi_k|_inf`
//!    (`pi_k` the QP's dynamics multipliers, in units of its objective
//!    `J/2`, so `2 pi_k` in units of `J`; an exact penalty needs `nu` above
//!    the multipliers, Nocedal and Wright Theorem 17.3), and raised further
//!    if the step's predicted change of `phi` is not negative (18.36): `nu`
//!    when there are defects, else `mu` (the single shooting rule); `nu` is
//!    raised only within a control step and starts from zero at each one.
//!    The directional derivative used by the Armijo test is
//!    `predicted - mu v - nu |d|_1`, `predicted` the change of `J` the QP's
//!    Gauss-Newton model predicts (the step closes the
//!    linearised defects, so `|d|_1` falls at rate one).
//!
//! Across control steps the state trajectory of the returned plan is the
//! warm start, shifted by N samples as the inputs are; the new last states
//! are simulated one sample from the one before with the held input (held
//! if that simulation fails). At the first step (and after a reset,
//! [`NonlinearMpc::set_plan`](crate::nonlinear::NonlinearMpc::set_plan) or a
//! reconfiguration) the states are the measured state held over the
//! horizon: a simulation with the initial controls would diverge on an
//! unstable plant, which is what multiple shooting is for.

use super::{Path, Work};
use crate::controller::SolveStats;
use crate::error::{MpcError, Result};
use crate::nonlinear::model::{DisturbancePreview, PredictionModel};
use crate::nonlinear::predict::finite;
use crate::nonlinear::stagewise::{disturbance, one_step};
use crate::nonlinear::status::IterationStatus;
use crate::nonlinear::wrap_angle;
use crate::nonlinear::NonlinearMpcSettings;
use crate::qp::QpStatus;

/// The margin of the defect penalty over the multipliers (`nu >= 1.1 · 2 |pi|_inf`).
const PENALTY_MARGIN: f64 = 1.1;

/// The multiple-shooting iterates and workspace (allocated at construction).
pub(crate) struct Shots<S> {
    nx: usize,
    l: usize,
    /// The state iterates `xbar_0..xbar_{l-1}` (l·nx; `xbar_0` the measured
    /// state), and their copy at the start of a line search.
    xs: Vec<f64>,
    xs_prev: Vec<f64>,
    /// The QP's state step (l·nx).
    dx: Vec<f64>,
    /// The defects `d_k = f(xbar_k, ubar_k) - xbar_{k+1}` ((l-1)·nx).
    defect: Vec<f64>,
    /// `|d|_1` and `max |d_k,i| / s_x,i` of the last evaluation.
    d1: f64,
    d_scaled: f64,
    /// `max |xbar_k,i| / s_x,i` of the last evaluation.
    x_size: f64,
    /// The scaled defect at the last linearisation ([`Shots::defect`]).
    lin_defect: f64,
    /// The states of the returned plan (the next warm start), and whether
    /// there are any.
    plan_x: Vec<f64>,
    has_states: bool,
    /// The penalty parameter of the defects.
    nu: f64,
    /// One-step simulation: the workspace, a restarted one to start from,
    /// the state and the disturbance.
    stepper: S,
    fresh: S,
    fx: Vec<f64>,
    vw: Vec<f64>,
}

impl<S> Shots<S> {
    pub(crate) fn new<M: PredictionModel<Stepper = S>>(
        model: &M,
        settings: &NonlinearMpcSettings,
    ) -> Self {
        let (nx, l) = (model.nx(), settings.horizon);
        let mut fresh = model.stepper(settings.integrator);
        model.restart(&mut fresh);
        Shots {
            nx,
            l,
            xs: vec![0.0; l * nx],
            xs_prev: vec![0.0; l * nx],
            dx: vec![0.0; l * nx],
            defect: vec![0.0; l.saturating_sub(1) * nx],
            d1: 0.0,
            d_scaled: 0.0,
            x_size: 0.0,
            lin_defect: f64::NAN,
            plan_x: vec![0.0; l * nx],
            has_states: false,
            nu: 0.0,
            stepper: model.stepper(settings.integrator),
            fresh,
            fx: vec![0.0; nx],
            vw: vec![0.0; model.nv()],
        }
    }

    /// Forgets the state trajectory (the next step holds the measured state).
    pub(crate) fn forget(&mut self) {
        self.has_states = false;
    }

    /// The largest scaled defect `max |d_k,i| / s_x,i` of the iterate of
    /// the last linearisation (NaN before the first step).
    pub(crate) fn defect(&self) -> f64 {
        self.lin_defect
    }

    /// The state trajectory of the last returned plan (l·nx).
    pub(crate) fn states(&self) -> &[f64] {
        &self.plan_x
    }

    /// The defect penalty `nu` of the last control step.
    pub(crate) fn penalty(&self) -> f64 {
        self.nu
    }

    /// `plan_x = base + scale · dx` (`base` the iterates or their copy).
    fn keep_plan(&mut self, from_prev: bool, with_step: bool) {
        let base = if from_prev { &self.xs_prev } else { &self.xs };
        self.plan_x.copy_from_slice(base);
        if with_step {
            for (p, d) in self.plan_x.iter_mut().zip(&self.dx) {
                *p += d;
            }
        }
        self.has_states = true;
    }

    /// The scaled state step `max |dx_i| / s_i` and the scaled size of
    /// `xbar + dx`.
    fn scaled_step(&self, x_scale: &[f64]) -> (f64, f64) {
        let nx = self.nx;
        let (mut step, mut size) = (0.0f64, 0.0f64);
        for (i, (x, d)) in self.xs.iter().zip(&self.dx).enumerate() {
            let s = x_scale[i % nx];
            step = step.max(d.abs() / s);
            size = size.max((x + d).abs() / s);
        }
        (step, size)
    }
}

impl<S> Work<S> {
    /// The state iterates of this control step: the previous plan's states
    /// shifted by N (the new last ones simulated), or the measured state
    /// held; `xbar_0` the measured state. After [`Work::shift_plan`].
    pub(super) fn shift_states<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        ms: &mut Shots<S>,
        model: &M,
        preview: &P,
        t: f64,
    ) {
        let (nx, nu, l, m) = (ms.nx, self.io.nu, ms.l, self.settings.control_horizon);
        let n = self.settings.applied;
        if !ms.has_states {
            for k in 0..l {
                ms.xs[k * nx..(k + 1) * nx].copy_from_slice(&self.x);
            }
            return;
        }
        let sh = shared!(self, model, preview, t);
        ms.xs[..nx].copy_from_slice(&self.x);
        for k in 1..l {
            if k + n < l {
                ms.xs[k * nx..(k + 1) * nx]
                    .copy_from_slice(&ms.plan_x[(k + n) * nx..(k + n + 1) * nx]);
                continue;
            }
            // One sample from the state before with its (shifted) input.
            let tk = t + (k - 1) as f64 * sh.dt;
            let j = (k - 1).min(m - 1) * nu;
            ms.fx.copy_from_slice(&ms.xs[(k - 1) * nx..k * nx]);
            let ok = one_step(
                &sh,
                &mut ms.stepper,
                &ms.fresh,
                k - 1,
                tk,
                &mut ms.fx,
                &self.ubar.as_slice()[j..j + nu],
                &mut ms.vw,
            )
            .is_ok()
                && ms.fx.iter().all(|x| x.is_finite());
            let (before, here) = ms.xs.split_at_mut(k * nx);
            if ok {
                here[..nx].copy_from_slice(&ms.fx);
            } else {
                here[..nx].copy_from_slice(&before[(k - 1) * nx..]);
            }
        }
    }

    /// Evaluates the iterate `(xbar, ubar)`: records the states in the
    /// nominal lane (for the stage Jacobians), the outputs `ybar`, the
    /// tracking error, the cost (also `last_cost`) and the defects. `None`
    /// when an output or a defect is not finite. Does not allocate.
    fn evaluate_shots<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        ms: &mut Shots<S>,
        model: &M,
        preview: &P,
        t: f64,
    ) -> Result<Option<f64>> {
        let (nx, nu, ny, l, m) = (
            ms.nx,
            self.io.nu,
            self.io.ny,
            ms.l,
            self.settings.control_horizon,
        );
        let sh = shared!(self, model, preview, t);
        ms.xs[..nx].copy_from_slice(sh.x0);
        for k in 0..l {
            let tk = t + k as f64 * sh.dt;
            let xk = &ms.xs[k * nx..(k + 1) * nx];
            let j = k.min(m - 1) * nu;
            let uk = &sh.ubar[j..j + nu];
            self.nominal.record_state(model, k, xk);
            let v = disturbance(&sh, k, tk, xk, &mut ms.vw);
            model.output(
                tk,
                xk,
                uk,
                v,
                &mut self.ybar.as_mut_slice()[k * ny..(k + 1) * ny],
            );
            if k + 1 < l {
                ms.fx.copy_from_slice(xk);
                one_step(
                    &sh,
                    &mut ms.stepper,
                    &ms.fresh,
                    k,
                    tk,
                    &mut ms.fx,
                    uk,
                    &mut ms.vw,
                )?;
                for r in 0..nx {
                    ms.defect[k * nx + r] = ms.fx[r] - ms.xs[(k + 1) * nx + r];
                }
            }
        }
        let ok = |v: &[f64]| v.iter().fold(true, |ok, x| ok & x.is_finite());
        if !(ok(self.ybar.as_slice()) && ok(&ms.defect)) {
            return Ok(None);
        }
        let (mut d1, mut dmax, mut xmax) = (0.0, 0.0f64, 0.0f64);
        for (i, d) in ms.defect.iter().enumerate() {
            d1 += d.abs();
            dmax = dmax.max(d.abs() / self.x_scale[i % nx]);
        }
        for (i, x) in ms.xs.iter().enumerate() {
            xmax = xmax.max(x.abs() / self.x_scale[i % nx]);
        }
        (ms.d1, ms.d_scaled, ms.x_size) = (d1, dmax, xmax);
        for i in 0..self.e.len() {
            let d = self.io.yref[i] - self.ybar[i];
            self.e[i] = if self.angle[i % ny] { wrap_angle(d) } else { d };
        }
        // (Multiple shooting is built on the stagewise path only.)
        self.last_cost = match &self.path {
            Path::Stagewise(s) => s.cost(
                self.e.as_slice(),
                self.ubar.as_slice(),
                self.io.u_prev.as_slice(),
            ),
            Path::Condensed(_) => f64::NAN,
        };
        Ok(self.last_cost.is_finite().then_some(self.last_cost))
    }

    /// The multiple-shooting loop of one control step (see the module
    /// docs); sets the plan, its states, the prediction and the status.
    pub(super) fn iterate_shots<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        ms: &mut Shots<S>,
        model: &M,
        preview: &P,
        t: f64,
        stats: &mut SolveStats,
    ) -> Result<()>
    where
        S: Send,
    {
        let it = self.settings.iterations;
        let gn = it.max_iterations > 1;
        ms.nu = 0.0;
        let Some(mut cost) = self.evaluate_shots(ms, model, preview, t)? else {
            finite(
                "outputs of the multiple-shooting iterate",
                self.ybar.as_slice(),
            )?;
            finite("defects of the multiple-shooting iterate", &ms.defect)?;
            return Err(MpcError::NonFinite {
                what: "cost of the multiple-shooting iterate".into(),
                index: "[0]".into(),
            });
        };
        let mut n = 0;
        loop {
            n += 1;
            self.linearise(model, preview, t, n == 1)?;
            let out = self.solve()?;
            out.record(stats);
            let solved = out.status.is_solved();
            let (d1, d_scaled, x_size) = (ms.d1, ms.d_scaled, ms.x_size);
            ms.lin_defect = d_scaled;
            let pi_max = match &mut self.path {
                Path::Stagewise(s) => {
                    s.shooting_step(&ms.xs, self.ybar.as_slice(), &mut ms.dx, solved);
                    s.max_dynamics_multiplier()
                }
                Path::Condensed(_) => 0.0,
            };
            let (step_u, size_u) = self.scaled_step();
            let (step_x, size_x) = ms.scaled_step(&self.x_scale);
            let step_norm = step_u.max(step_x);
            let first_order_residual = match &mut self.path {
                Path::Stagewise(s) => s.shooting_residual(self.du.as_slice()),
                Path::Condensed(_) => f64::NAN,
            };
            let stationary = first_order_residual <= it.residual_tolerance * (1.0 + cost);
            let consistent = d_scaled <= it.step_tolerance * (1.0 + x_size);
            let small = step_u <= it.step_tolerance * (1.0 + size_u)
                && step_x <= it.step_tolerance * (1.0 + size_x)
                && stationary
                && consistent;
            if !solved {
                self.finish(false);
                ms.keep_plan(false, false);
                self.status = IterationStatus::Failed {
                    iterations: n,
                    qp: out.status,
                };
                break;
            }
            if small || !gn {
                // Converged, or the real-time iteration: the full step.
                self.finish(false);
                ms.keep_plan(false, true);
                self.status = if small {
                    IterationStatus::Converged {
                        iterations: n,
                        step_norm,
                        first_order_residual,
                    }
                } else {
                    IterationStatus::IterationLimit {
                        iterations: n,
                        step_norm,
                        first_order_residual,
                    }
                };
                break;
            }
            // Line search on phi = J + mu v + nu |d|_1 along (dx, du).
            let predicted = self.predicted_change(cost);
            let v0 = self.violation();
            // The defect penalty above the multipliers; then, if the step's
            // predicted cost change is still not paid for by the fall of
            // the penalty terms, the penalty of what the step removes: the
            // defects when there are any (the step closes them: a cost rise
            // is the price of consistency), else the violation of the limits
            // (the single shooting rule). (Raising `mu` for a rise that the
            // defects explain would let the interior point's round-off
            // violation of the limits, ~1e-10, dominate the merit function
            // and stall the line search.)
            ms.nu = ms.nu.max(PENALTY_MARGIN * 2.0 * pi_max);
            if predicted - self.mu * v0 - ms.nu * d1 > 0.0 {
                if d1 > 0.0 {
                    ms.nu = ms.nu.max((predicted - self.mu * v0) / (0.9 * d1));
                } else if v0 > 0.0 {
                    self.mu = self.mu.max(predicted / (0.9 * v0));
                }
            }
            let rest = predicted - self.mu * v0;
            let phi0 = cost + self.mu * v0 + ms.nu * d1;
            let slope = (rest - ms.nu * d1).min(0.0);
            // As on the single shooting path: once stationary, the change a
            // gradient error within the residual tolerance explains.
            let explained = if stationary {
                2.0 * it.residual_tolerance * (1.0 + cost) * self.z.lp_norm(1)
            } else {
                0.0
            };
            self.ubar_prev.copy_from(&self.ubar);
            self.ybar_prev.copy_from(&self.ybar);
            ms.xs_prev.copy_from_slice(&ms.xs);
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..=it.max_backtracks {
                self.ubar.copy_from(&self.ubar_prev);
                self.ubar.axpy(alpha, &self.du, 1.0);
                for ((x, b), d) in ms.xs.iter_mut().zip(&ms.xs_prev).zip(&ms.dx) {
                    *x = b + alpha * d;
                }
                match self.evaluate_shots(ms, model, preview, t) {
                    Ok(Some(c)) => {
                        let phi = c + self.mu * self.violation() + ms.nu * ms.d1;
                        let tolerance = 10.0 * f64::EPSILON * phi0.abs() + alpha * explained;
                        if phi - (phi0 + 1e-4 * alpha * slope) <= tolerance
                            && (phi < phi0 || stationary)
                        {
                            cost = c;
                            accepted = true;
                            break;
                        }
                    }
                    // A trial with a non-finite output, defect or cost: shorter.
                    Ok(None) | Err(MpcError::NonFinitePrediction { .. }) => {}
                    Err(e) => return Err(e),
                }
                alpha *= 0.5;
            }
            if !accepted {
                if n > 1 {
                    // Keep the last accepted plan and its states.
                    self.clear_step();
                    ms.dx.fill(0.0);
                }
                // (After the first linearisation: the real-time step.)
                self.finish(true);
                ms.keep_plan(true, true);
                self.last_cost = cost;
                self.status = IterationStatus::Stalled {
                    iterations: n,
                    step_norm,
                    first_order_residual,
                };
                break;
            }
            if n >= it.max_iterations {
                // The accepted plan with its states and their outputs.
                self.clear_step();
                ms.dx.fill(0.0);
                self.finish(false);
                ms.keep_plan(false, false);
                self.status = IterationStatus::IterationLimit {
                    iterations: n,
                    step_norm,
                    first_order_residual,
                };
                break;
            }
        }
        self.linearisations = n;
        if gn && !self.status.is_converged() && stats.status.is_solved() {
            stats.status = QpStatus::MaxIterations;
        }
        Ok(())
    }
}
