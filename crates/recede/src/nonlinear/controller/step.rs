//! Execution of [`NonlinearMpc`]: one control step behind the
//! [`Controller`] trait (nominal trajectory, sensitivities, least squares or
//! QP, Gauss-Newton iterations). Construction is in the parent module.

use super::{NonlinearMpc, Path, Work};
use crate::controller::{ControlOutput, Controller, SolveStats};
use crate::error::{MpcError, Result};
use crate::linear::constraints::QpOutcome;
use crate::mpc_common::shift_hold;
use crate::nonlinear::model::{DisturbancePreview, PredictionModel};
use crate::nonlinear::predict::{finite, propagate};
use crate::nonlinear::status::IterationStatus;
use crate::nonlinear::trim::TrimProblem;
use crate::nonlinear::wrap_angle;
use crate::qp::QpStatus;
use std::time::Instant;

impl<S> Work<S> {
    /// Loads the state, the reference and the time-indexed preview.
    fn load(&mut self, x: &[f64], reference: &[f64], disturbance: &[f64]) -> Result<()> {
        self.io.load_reference(x, reference)?;
        self.use_fixed_v = self.io.load_preview(disturbance, &mut self.v_fixed)?;
        self.x.copy_from_slice(x);
        Ok(())
    }

    /// The trim of the measured state as the initial control
    /// ([`InitialControl::Trim`](crate::nonlinear::InitialControl)).
    fn trim_now<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        model: &M,
        preview: &P,
        t: f64,
    ) -> Result<()> {
        let Some(mut trim) = self.trim.take() else {
            self.trim_pending = false;
            return Ok(());
        };
        let nv = self.io.nv;
        if self.use_fixed_v {
            trim.v.copy_from_slice(&self.v_fixed[..nv]);
        } else {
            preview.disturbance(t, &self.x, &mut trim.v);
        }
        // Start from the midpoint of finite input limits, else zero.
        for (j, u) in self.u_init.iter_mut().enumerate() {
            *u = match &self.limits {
                Some(l) if l.u_min[j].is_finite() && l.u_max[j].is_finite() => {
                    0.5 * (l.u_min[j] + l.u_max[j])
                }
                _ => 0.0,
            };
        }
        let v = std::mem::take(&mut trim.v);
        let p = TrimProblem {
            t,
            dt: self.settings.dt,
            substeps: self.settings.substeps,
            x0: &self.x,
            v: &v,
            x_scale: &self.x_scale,
            u_scale: &self.u_scale,
        };
        let r = trim.solve(model, &mut self.nominal, &p, &mut self.u_init);
        trim.v = v;
        self.trim = Some(trim);
        r?;
        if !self.prev_given {
            self.io.u_prev.copy_from_slice(&self.u_init);
        }
        self.trim_pending = false;
        Ok(())
    }

    /// The nominal control history: the previous plan shifted by N, the
    /// last control held (the initial control at the start).
    fn shift_plan(&mut self) {
        if !self.has_plan {
            let nu = self.io.nu;
            for (i, u) in self.ubar.iter_mut().enumerate() {
                *u = self.u_init[i % nu];
            }
            return;
        }
        if self.plan_is_nominal {
            self.ubar.copy_from(&self.io.u_full);
            self.plan_is_nominal = false;
            return;
        }
        let nu = self.io.nu;
        shift_hold(
            self.io.u_full.as_slice(),
            self.ubar.as_mut_slice(),
            self.settings.applied * nu,
            nu,
        );
    }

    /// Propagates the nominal (7.18-7.22), forms the wrapped tracking error
    /// `E` (7.36) and, on the condensed path, the least-squares right-hand
    /// side `b`; returns the nominal cost (`||b||^2`).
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
        let ny = self.io.ny;
        for i in 0..self.e.len() {
            let d = self.io.yref[i] - self.ybar[i];
            self.e[i] = if self.angle[i % ny] { wrap_angle(d) } else { d };
        }
        self.last_cost = match &mut self.path {
            Path::Condensed(c) => c.cost(&self.e, &self.ubar, &self.io.u_prev),
            Path::Stagewise(s) => s.cost(
                self.e.as_slice(),
                self.ubar.as_slice(),
                self.io.u_prev.as_slice(),
            ),
        };
        Ok(self.last_cost)
    }

    /// The linearisation about the nominal: the sensitivity matrix
    /// (condensed) or the stage Jacobians (stagewise).
    pub(super) fn linearise<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        model: &M,
        preview: &P,
        t: f64,
        first: bool,
    ) -> Result<()>
    where
        S: Send,
    {
        let sh = shared!(self, model, preview, t);
        match &mut self.path {
            Path::Condensed(c) => c.linearise(
                &sh,
                &self.nominal,
                self.settings.sensitivity,
                self.ybar.as_slice(),
                self.parallel,
                first,
            ),
            Path::Stagewise(s) => s.linearise(
                &sh,
                &self.nominal,
                self.settings.sensitivity,
                self.ybar.as_slice(),
                self.e.as_slice(),
                self.io.u_prev.as_slice(),
                first,
            ),
        }
    }

    /// Solves the subproblem for the step `dU` (and its coefficients `z`).
    pub(super) fn solve(&mut self) -> Result<QpOutcome> {
        match &mut self.path {
            Path::Condensed(c) => c.solve(
                &self.e,
                &self.ubar,
                &self.io.u_prev,
                &self.ybar,
                &mut self.z,
                &mut self.du,
            ),
            Path::Stagewise(s) => s.solve(
                self.ubar.as_slice(),
                self.ybar.as_slice(),
                &mut self.z,
                &mut self.du,
            ),
        }
    }

    /// `U = base + du`, `Y = ybar + G z` (the linearised prediction).
    pub(super) fn finish(&mut self, from_prev: bool) {
        let base = if from_prev {
            &self.ubar_prev
        } else {
            &self.ubar
        };
        self.io.u_full.copy_from(base);
        self.io.u_full += &self.du;
        let yb = if from_prev {
            &self.ybar_prev
        } else {
            &self.ybar
        };
        match &self.path {
            Path::Condensed(c) => c.predict(yb, &self.z, &mut self.io.y_pred),
            Path::Stagewise(s) => s.predict(yb, &mut self.io.y_pred),
        }
    }

    /// Drops the step: `dU = 0`, `z = 0` (the plan is then the nominal and
    /// its prediction the exact one).
    pub(super) fn clear_step(&mut self) {
        self.du.fill(0.0);
        self.z.fill(0.0);
        if let Path::Stagewise(s) = &mut self.path {
            s.clear_step();
        }
    }
}

impl<S> Work<S> {
    /// The scaled step `max |dU_i| / s_i` and the scaled size of `U + dU`.
    pub(super) fn scaled_step(&self) -> (f64, f64) {
        let nu = self.io.nu;
        let (mut step, mut size) = (0.0f64, 0.0f64);
        for (i, (u, d)) in self.ubar.iter().zip(self.du.iter()).enumerate() {
            let s = self.u_scale[i % nu];
            step = step.max(d.abs() / s);
            size = size.max((u + d).abs() / s);
        }
        (step, size)
    }

    /// The first-order residual `max |B c|` of the step (see
    /// [`IterationStatus`]).
    pub(super) fn residual(&mut self) -> f64 {
        match &mut self.path {
            Path::Condensed(c) => c.residual(&self.z),
            Path::Stagewise(s) => s.residual(self.du.as_slice()),
        }
    }

    /// The change of the cost the subproblem predicts for the step (after
    /// [`Work::residual`]).
    pub(super) fn predicted_change(&mut self, cost: f64) -> f64 {
        match &mut self.path {
            Path::Condensed(c) => c.predicted_change(cost),
            Path::Stagewise(s) => s.predicted_change(cost, self.io.u_prev.as_slice()),
        }
    }

    /// The violation of the limits by the nominal plan and its prediction.
    pub(super) fn violation(&self) -> f64 {
        match &self.limits {
            Some(l) => l.violation(
                self.ubar.as_slice(),
                self.io.u_prev.as_slice(),
                self.ybar.as_slice(),
            ),
            None => 0.0,
        }
    }

    /// Linearisations from the shifted plan until a stop (see
    /// [`Iterations`](crate::nonlinear::Iterations)); sets the plan, the
    /// prediction and the status.
    fn iterate<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        model: &M,
        preview: &P,
        t: f64,
        stats: &mut SolveStats,
    ) -> Result<()>
    where
        S: Send,
    {
        if let Some(mut ms) = self.shots.take() {
            // (Moves the box out and back: no allocation.)
            let r = self.iterate_shots(&mut ms, model, preview, t, stats);
            self.shots = Some(ms);
            return r;
        }
        let it = self.settings.iterations;
        let gn = it.max_iterations > 1;
        let mut cost = self.nominal(model, preview, t)?;
        let mut n = 0;
        loop {
            n += 1;
            self.linearise(model, preview, t, n == 1)?;
            let out = self.solve()?;
            out.record(stats);
            let (step_norm, size) = self.scaled_step();
            let first_order_residual = self.residual();
            let stationary = first_order_residual <= it.residual_tolerance * (1.0 + cost);
            let small = step_norm <= it.step_tolerance * (1.0 + size) && stationary;
            if !out.status.is_solved() {
                self.finish(false);
                self.status = IterationStatus::Failed {
                    iterations: n,
                    qp: out.status,
                };
                break;
            }
            if small {
                self.finish(false);
                self.status = IterationStatus::Converged {
                    iterations: n,
                    step_norm,
                    first_order_residual,
                };
                break;
            }
            if !gn {
                // The real-time iteration (the thesis): the step as it is.
                self.finish(false);
                self.status = IterationStatus::IterationLimit {
                    iterations: n,
                    step_norm,
                    first_order_residual,
                };
                break;
            }
            // Line search on phi = J + mu v along dU.
            let predicted = self.predicted_change(cost);
            let v0 = self.violation();
            if v0 > 0.0 && predicted > 0.0 {
                self.mu = self.mu.max(predicted / (0.9 * v0));
            }
            let phi0 = cost + self.mu * v0;
            let slope = (predicted - self.mu * v0).min(0.0);
            // The cost change a gradient error within the residual tolerance
            // explains, per unit step: 2 tol (1 + J) |c|_1 (the residual is
            // half a gradient). Once the plan is stationary to that tolerance
            // the difference-quotient model and the exact cost may disagree
            // by this much (the truncation error of the differences: on the
            // CSTR of issue 18, with central differences at 5 mK, the exact
            // cost rises by 2e-9 along a step for which the model predicts a
            // fall of 2e-12); such steps are accepted, so that the loop
            // reaches the model's fixed point and the step test can pass.
            let explained = if stationary {
                2.0 * it.residual_tolerance * (1.0 + cost) * self.z.lp_norm(1)
            } else {
                0.0
            };
            self.ubar_prev.copy_from(&self.ubar);
            self.ybar_prev.copy_from(&self.ybar);
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..=it.max_backtracks {
                self.ubar.copy_from(&self.ubar_prev);
                self.ubar.axpy(alpha, &self.du, 1.0);
                match self.nominal(model, preview, t) {
                    Ok(c) => {
                        let phi = c + self.mu * self.violation();
                        // Armijo with the round-off allowance of IPOPT's
                        // comparisons (Compare_le: 10 eps |phi0|; next to a
                        // minimiser the predicted decrease falls below the
                        // precision of phi) and, once stationary, the
                        // change the model's error explains (above); a
                        // strict decrease unless stationary.
                        let tolerance = 10.0 * f64::EPSILON * phi0.abs() + alpha * explained;
                        if phi - (phi0 + 1e-4 * alpha * slope) <= tolerance
                            && (phi < phi0 || stationary)
                        {
                            cost = c;
                            accepted = true;
                            if let Path::Condensed(c) = &mut self.path {
                                if let Some(cv) = &mut c.curv {
                                    cv.accept(alpha, &self.z);
                                }
                            }
                            break;
                        }
                    }
                    // A runaway trial prediction: a shorter step.
                    Err(MpcError::NonFinitePrediction { .. }) => {}
                    Err(e) => return Err(e),
                }
                alpha *= 0.5;
            }
            if !accepted {
                if n > 1 {
                    // Keep the last accepted plan and its exact prediction.
                    self.clear_step();
                }
                // (After the first linearisation: the real-time step.)
                self.finish(true);
                self.last_cost = cost;
                self.status = IterationStatus::Stalled {
                    iterations: n,
                    step_norm,
                    first_order_residual,
                };
                break;
            }
            if n >= it.max_iterations {
                // The accepted plan with its exact prediction.
                self.clear_step();
                self.finish(false);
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

impl<M, P> Controller for NonlinearMpc<M, P>
where
    M: PredictionModel + Send,
    M::Stepper: Send,
    P: DisturbancePreview,
{
    fn nx(&self) -> usize {
        self.w.io.nx
    }
    fn nu(&self) -> usize {
        self.w.io.nu
    }
    fn ny(&self) -> usize {
        self.w.io.ny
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
        if w.trim_pending {
            w.trim_now(model, preview, t)?;
        }
        w.shift_plan();
        if let Some(mut ms) = w.shots.take() {
            w.shift_states(&mut ms, model, preview, t);
            w.shots = Some(ms);
        }
        let mut stats = SolveStats::default();
        if let Err(e) = w.iterate(model, preview, t, &mut stats) {
            w.status = IterationStatus::Failed {
                iterations: w.linearisations,
                qp: QpStatus::NumericalError,
            };
            return Err(e);
        }
        w.has_plan = true;
        finite("control history", w.io.u_full.as_slice())?;
        Ok(w.io.output(stats, start.elapsed().as_secs_f64()))
    }

    fn reset(&mut self) {
        let w = &mut self.w;
        w.io.u_full.fill(0.0);
        w.has_plan = false;
        w.plan_is_nominal = false;
        w.prev_given = false;
        w.status = IterationStatus::NotRun;
        w.trim_pending = w.trim.is_some();
        if let Path::Stagewise(s) = &mut w.path {
            s.reset();
        }
        if let Some(ms) = &mut w.shots {
            ms.forget();
        }
        match w.settings.initial_control {
            crate::nonlinear::InitialControl::Hold(_) => w.io.u_prev.copy_from_slice(&w.u_init),
            _ => w.io.u_prev.fill(0.0),
        }
    }
}
