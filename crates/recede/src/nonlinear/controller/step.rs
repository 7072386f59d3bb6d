//! Execution of [`NonlinearMpc`]: one control step behind the
//! [`Controller`] trait (nominal trajectory, sensitivities, least squares or
//! QP, Gauss-Newton iterations). Construction is in the parent module.

use super::{NonlinearMpc, Work};
use crate::controller::{ControlOutput, Controller, SolveStats};
use crate::error::Result;
use crate::linear::constraints::QpOutcome;
use crate::linear::cost::Formulation;
use crate::mpc_common::shift_hold;
use crate::nonlinear::model::{DisturbancePreview, PredictionModel};
use crate::nonlinear::predict::{finite, propagate, sensitivities, Shared};
use crate::nonlinear::wrap_angle;
use crate::qp::QpStatus;
use std::time::Instant;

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
    /// Loads the state, the reference and the time-indexed preview.
    fn load(&mut self, x: &[f64], reference: &[f64], disturbance: &[f64]) -> Result<()> {
        self.io.load_reference(x, reference)?;
        self.use_fixed_v = self.io.load_preview(disturbance, &mut self.v_fixed)?;
        self.x.copy_from_slice(x);
        Ok(())
    }

    /// The nominal control history: the previous plan shifted by N, the
    /// last control held (zero at the start).
    fn shift_plan(&mut self) {
        if !self.has_plan {
            self.ubar.fill(0.0);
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
        let ny = self.io.ny;
        for i in 0..self.e.len() {
            let d = self.io.yref[i] - self.ybar[i];
            self.e[i] = if self.angle[i % ny] { wrap_angle(d) } else { d };
        }
        let f = &self.form;
        self.b.gemv(1.0, &f.be, &self.e, 0.0);
        self.b.gemv(1.0, &f.bx, &self.ubar, 1.0);
        if self.has_move_penalty {
            self.b.gemv(1.0, &f.bu, &self.io.u_prev, 1.0);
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
        let (ny, l) = (self.io.ny, self.settings.horizon);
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
                &self.io.u_prev,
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
        self.io.u_full.copy_from(base);
        self.io.u_full += &self.du;
        let yb = if from_prev {
            &self.ybar_prev
        } else {
            &self.ybar
        };
        self.io.y_pred.copy_from(yb);
        self.io.y_pred.gemv(1.0, &self.form.g, &self.z, 1.0);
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
        w.shift_plan();
        let mut cost = w.nominal(model, preview, t)?;
        let mut stats = SolveStats::default();
        let it = w.settings.iterations;
        let mut n = 0;
        loop {
            n += 1;
            w.linearise(model, preview, t)?;
            let out = w.solve()?;
            out.record(&mut stats);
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
        w.has_plan = true;
        finite("control history", w.io.u_full.as_slice())?;
        Ok(w.io.output(stats, start.elapsed().as_secs_f64()))
    }

    fn reset(&mut self) {
        let w = &mut self.w;
        w.io.u_prev.fill(0.0);
        w.io.u_full.fill(0.0);
        w.has_plan = false;
        w.plan_is_nominal = false;
    }
}
