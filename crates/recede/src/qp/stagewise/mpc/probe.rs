//! The short-horizon feasibility probe of a softened stagewise solve.
//!
//! With soft output limits the solver keeps the dense path's semantics: the
//! hard problem first, and only when it is infeasible the soft one. An
//! interior point proves infeasibility only once its multipliers have grown
//! along a Farkas direction, about as many iterations as a solve (15-16 on
//! the realtime helicopter at l = 640 .. 1500, issue 15), so a softened step
//! cost two solves: 33-36 iterations, against 5 for a usual step.
//!
//! Almost every infeasible MPC problem is infeasible early: the measured
//! state carries an output over its limit within the next samples whatever
//! the inputs do (on the helicopter every relaxed row was in stage 1). The
//! probe solves the **hard problem of the first `K` stages alone** (stages
//! `0..K` with their rows, the dynamics between them, the last stage's
//! dynamics dropped). Dropping stages drops constraints and variables
//! beyond them, so every feasible point of the whole problem restricted to
//! the first `K` stages is feasible for the probe: an infeasible probe
//! proves the whole hard problem infeasible, and the whole hard solve is
//! skipped. A feasible probe says nothing, and the solve goes on as before.
//!
//! The probe is a [`RiccatiIpm`] of its own, allocated at construction (a
//! few stages) and loaded from the whole problem's stages before each solve,
//! so it follows every change of the stage data (bounds, schedules, the
//! nonlinear controller's stage matrices). It runs only when soft output
//! limits are configured and the horizon is long enough for its cost to be
//! small ([`PROBE_FROM_HORIZON`]: at l = 128 a probe of [`PROBE_STAGES`]
//! stages is at most 1/16 of a solve, at l = 1500 about 1/200).
//!
//! A wrong "infeasible" from the probe (its certificate is the same test as
//! the whole solve's) would cost nothing in the solution either: the soft
//! problem that follows has the hard solution with zero slacks whenever the
//! hard problem is feasible and the L1 weights exceed its multipliers (the
//! exact-penalty property, `crate::qp::soft`).

use super::super::ipm::{RiccatiIpm, RiccatiSettings};
use super::super::ocp::{Ocp, OcpStage};
use crate::error::Result;
use crate::qp::QpStatus;

/// Stages of the probe (`K`).
pub const PROBE_STAGES: usize = 8;
/// Shortest horizon with a probe: below it a hard solve that ends in an
/// infeasibility certificate is cheap and the probe would be a noticeable
/// part of every step.
pub const PROBE_FROM_HORIZON: usize = 128;

/// The probe: the hard problem of the first stages (see the module docs).
#[derive(Debug, Clone)]
pub(super) struct Probe {
    ipm: RiccatiIpm,
}

/// Outcome of one probe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ProbeOutcome {
    /// The first stages alone are infeasible (certified).
    pub infeasible: bool,
    /// Interior-point iterations of the probe.
    pub iterations: usize,
}

impl Probe {
    /// A probe of the first `stages` stages of `full` (`None` when
    /// `stages` does not leave a shorter problem).
    pub(super) fn new(
        full: &RiccatiIpm,
        stages: usize,
        settings: RiccatiSettings,
    ) -> Result<Option<Self>> {
        let n = full.ocp.stages.len();
        if stages == 0 || stages >= n {
            return Ok(None);
        }
        let st = (0..stages)
            .map(|k| {
                let s = &full.ocp.stages[k];
                let nx1 = if k + 1 == stages { 0 } else { s.nx1 };
                OcpStage::zeros(s.nu, s.nx, nx1, s.ng)
            })
            .collect();
        let mut probe = Probe {
            ipm: RiccatiIpm::new(Ocp { stages: st }, settings)?,
        };
        probe.load(full);
        Ok(Some(probe))
    }

    /// Copies the data and the current primal of the first stages of
    /// `full` (the last one without its dynamics). Does not allocate.
    fn load(&mut self, full: &RiccatiIpm) {
        let n = self.ipm.ocp.stages.len();
        for k in 0..n {
            let src = &full.ocp.stages[k];
            let dst = &mut self.ipm.ocp.stages[k];
            dst.hess.copy_from_slice(&src.hess);
            dst.lin.copy_from_slice(&src.lin);
            dst.gt.copy_from_slice(&src.gt);
            dst.lg.copy_from_slice(&src.lg);
            dst.ug.copy_from_slice(&src.ug);
            dst.soft.copy_from_slice(&src.soft);
            dst.rho.copy_from_slice(&src.rho);
            dst.wq.copy_from_slice(&src.wq);
            if dst.nx1 > 0 {
                dst.ba.copy_from_slice(&src.ba);
                dst.b.copy_from_slice(&src.b);
            }
            self.ipm.refresh_rows(k);
            self.ipm.w_mut(k).copy_from_slice(full.w(k));
        }
    }

    /// Solves the hard problem of the first stages from `full`'s current
    /// data and primal. Does not allocate.
    pub(super) fn run(&mut self, full: &RiccatiIpm) -> ProbeOutcome {
        self.load(full);
        self.ipm.soft_on = false;
        let info = self.ipm.solve();
        ProbeOutcome {
            infeasible: info.status == QpStatus::Infeasible,
            iterations: info.iterations,
        }
    }
}
