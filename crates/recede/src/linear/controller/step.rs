//! Execution of [`LinearMpc`]: one control step behind the [`Controller`]
//! trait (the free response, the unconstrained gain or the QP, the shifted
//! warm start). Construction is in the parent module.

use super::{Condensed, LinearMpc, Path};
use crate::controller::{ControlOutput, Controller, SolveStats};
use crate::error::Result;
use crate::mpc_common::shift_hold;
use crate::qp::QpView;
use std::sync::Arc;
use std::time::Instant;

impl LinearMpc {
    /// Loads `x`, the reference and the disturbance into the workspace and forms
    /// the free response `Psi x + Phi V` and the tracking error `E` (3.20).
    fn load(
        &mut self,
        cd: &Condensed,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<()> {
        self.io.load_reference(x, reference)?;
        self.x.copy_from_slice(x);
        self.free.gemv(1.0, &cd.prediction.psi, &self.x, 0.0);
        if self.io.load_preview(disturbance, self.v.as_mut_slice())? {
            self.free.gemv(1.0, &cd.prediction.phi, &self.v, 1.0);
        }
        self.e.copy_from(&self.io.yref);
        self.e -= &self.free;
        Ok(())
    }

    /// The warm start of the QP: the previous plan shifted by the applied
    /// controls, the last value held (3.43). The shift acts on the m·nu
    /// history the decision variable parametrises (`U`, or the pre-stabilised
    /// `c`); with a basis that history is `Phi_b z` and the shifted one is
    /// projected back onto the basis (4.25). Does not allocate.
    fn shift_warm_start(&mut self) {
        let nu = self.model.nu();
        match &self.basis {
            Some(b) => self.inner.gemv(1.0, b.matrix(), &self.z, 0.0),
            None => self.inner.copy_from(&self.z),
        }
        shift_hold(
            self.inner.as_slice(),
            self.shifted.as_mut_slice(),
            self.settings.applied * nu,
            nu,
        );
        match &self.basis {
            Some(b) => self.warm.gemv(1.0, b.pseudo_inverse(), &self.shifted, 0.0),
            None => self.warm.copy_from(&self.shifted),
        }
    }

    /// Expands `z` into `U` and the predicted outputs `Y = free + G z`.
    fn expand(&mut self, cd: &Condensed) {
        let io = &mut self.io;
        if self.plain {
            io.u_full.copy_from(&self.z);
        } else {
            io.u_full.gemv(1.0, &cd.form.gu, &self.z, 0.0);
            io.u_full.gemv(1.0, &cd.form.ux, &self.x, 1.0);
        }
        io.y_pred.copy_from(&self.free);
        io.y_pred.gemv(1.0, &cd.form.g, &self.z, 1.0);
    }

    /// One step of the condensed path.
    fn control_condensed(
        &mut self,
        cd: &Condensed,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<SolveStats> {
        self.load(cd, x, reference, disturbance)?;
        let mut stats = SolveStats::default();
        if self.qp.is_some() {
            self.shift_warm_start();
        }
        if let Some(qp) = &mut self.qp {
            let out = qp.solve(
                &self.e,
                &self.x,
                &self.io.u_prev,
                &self.free,
                &cd.form,
                self.warm.as_slice(),
                &mut self.z,
            )?;
            out.record(&mut stats);
        } else {
            self.z.gemv(1.0, &cd.gains.ke, &self.e, 0.0);
            if !self.plain {
                self.z.gemv(1.0, &cd.gains.kx, &self.x, 1.0);
            }
            if self
                .settings
                .weights
                .as_ref()
                .is_some_and(|w| w.s.is_some())
            {
                self.z.gemv(1.0, &cd.gains.ku, &self.io.u_prev, 1.0);
            }
        }
        self.expand(cd);
        Ok(stats)
    }

    /// One step of the stagewise path: the plan and the prediction are
    /// written into the step buffers by the Riccati interior point.
    fn control_stagewise(
        &mut self,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<SolveStats> {
        self.io.load_reference(x, reference)?;
        let preview = self.io.load_preview(disturbance, self.v.as_mut_slice())?;
        let mut stats = SolveStats::default();
        if let Path::Stagewise { stage, .. } = &mut self.path {
            let io = &mut self.io;
            let info = stage.step(
                x,
                io.u_prev.as_slice(),
                io.yref.as_slice(),
                preview.then_some(self.v.as_slice()),
                io.u_full.as_mut_slice(),
                io.y_pred.as_mut_slice(),
            )?;
            stats.iterations = info.iterations;
            stats.status = info.status;
            stats.relaxed = info.relaxed;
            stats.max_relaxation = info.max_relaxation;
        }
        Ok(stats)
    }
}

impl Controller for LinearMpc {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn ny(&self) -> usize {
        self.model.ny()
    }
    fn horizon(&self) -> usize {
        self.settings.horizon
    }
    fn dt(&self) -> f64 {
        self.model.dt.unwrap_or(f64::NAN)
    }
    fn applied(&self) -> usize {
        self.settings.applied
    }

    fn control(
        &mut self,
        _t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<ControlOutput<'_>> {
        let start = Instant::now();
        let stats = match &self.path {
            Path::Condensed(cd) => {
                // A second handle on the fixed matrices (a reference count,
                // no allocation) so that the step may borrow the workspace.
                let cd = Arc::clone(cd);
                self.control_condensed(&cd, x, reference, disturbance)?
            }
            Path::Stagewise { .. } => self.control_stagewise(x, reference, disturbance)?,
        };
        Ok(self.io.output(stats, start.elapsed().as_secs_f64()))
    }

    fn reset(&mut self) {
        self.io.u_prev.fill(0.0);
        self.z.fill(0.0);
        if let Path::Stagewise { stage, .. } = &mut self.path {
            self.io.u_full.fill(0.0);
            stage.reset();
        }
    }

    fn last_qp(&self) -> Option<QpView<'_>> {
        LinearMpc::last_qp(self)
    }
}
