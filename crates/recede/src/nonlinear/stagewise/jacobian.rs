//! The stage Jacobians of the stagewise path: perturbed one-step
//! simulations along the nominal trajectory, and the QP data they give.

use super::StagewiseLin;
use crate::error::{MpcError, Result};
use crate::nonlinear::model::{DisturbancePreview, PredictionModel};
use crate::nonlinear::predict::{Lane, Shared};
use crate::nonlinear::settings::Sensitivity;

/// The relative step of the state differences (that of
/// [`crate::model::linearize`]).
const STATE_STEP: f64 = 6e-6;

/// The disturbance of sample `k` at the state `x`: the time-indexed
/// preview, or the preview function evaluated there (as the trajectories
/// do at the start of every sample).
pub(crate) fn disturbance<'v, M: PredictionModel, P: DisturbancePreview>(
    sh: &'v Shared<'_, M, P>,
    k: usize,
    t: f64,
    x: &[f64],
    v: &'v mut [f64],
) -> &'v [f64] {
    let nv = v.len();
    if sh.v_fixed.is_empty() {
        sh.preview.disturbance(t, x, v);
        v
    } else {
        &sh.v_fixed[k * nv..(k + 1) * nv]
    }
}

/// One sample of the prediction from `x` (overwritten) with `u` held, from
/// the integrator workspace `snap` (the nominal's at that sample).
#[allow(clippy::too_many_arguments)]
pub(crate) fn one_step<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    stepper: &mut M::Stepper,
    snap: &M::Stepper,
    k: usize,
    t: f64,
    x: &mut [f64],
    u: &[f64],
    v: &mut [f64],
) -> Result<()> {
    stepper.clone_from(snap);
    let h = sh.dt / sh.substeps as f64;
    // The disturbance is evaluated at the start of the sample and held.
    let vi = disturbance(sh, k, t, x, v);
    for s in 0..sh.substeps {
        sh.model.advance(stepper, t + s as f64 * h, h, x, u, vi)?;
    }
    Ok(())
}

/// The error of a stage whose Jacobians or offsets are not finite.
#[cold]
fn non_finite(k: usize, what: &str) -> MpcError {
    MpcError::NonFinite {
        what: format!("stage {k} {what} (perturbed one-step simulations of the stagewise path)"),
        index: format!("[{k}]"),
    }
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().fold(true, |ok, x| ok & x.is_finite())
}

impl<S> StagewiseLin<S> {
    /// Linearises about the nominal trajectory in `nominal` (its recording
    /// of the last propagation of `sh.ubar` from `sh.x0`, outputs `ybar`,
    /// wrapped tracking error `e`) and loads the stagewise QP: stage
    /// Jacobians, affine terms, output offsets, reference, initial state and
    /// (at the `first` linearisation of a control step) the shifted warm
    /// start. Does not allocate.
    ///
    /// # Errors
    /// The integrator's errors; [`MpcError::NonFinite`] naming the stage
    /// when a perturbed simulation is not finite.
    // (Index loops: matrix entries and the vectors they multiply together.)
    #[allow(clippy::too_many_arguments, clippy::needless_range_loop)]
    pub(crate) fn linearise<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        sh: &Shared<'_, M, P>,
        nominal: &Lane<S>,
        how: Sensitivity,
        ybar: &[f64],
        e: &[f64],
        u_prev: &[f64],
        first: bool,
    ) -> Result<()> {
        let (nx, nu, ny, l, m) = (self.nx, self.nu, self.ny, self.l, self.m);
        let central = how == Sensitivity::Central;
        let model = sh.model;
        for k in 0..l {
            let t = sh.t0 + k as f64 * sh.dt;
            let j0 = k.min(m - 1) * nu;
            let ub = &sh.ubar[j0..j0 + nu];
            let xb = nominal.recorded_state(k);
            let yb = &ybar[k * ny..(k + 1) * ny];
            // C_k, D_k: the output at perturbed states and inputs.
            for i in 0..nx {
                let h = STATE_STEP * xb[i].abs().max(self.x_step[i]);
                self.xw.copy_from_slice(xb);
                self.xw[i] = xb[i] + h;
                let hp = self.xw[i] - xb[i];
                let v = disturbance(sh, k, t, &self.xw, &mut self.vw);
                model.output(t, &self.xw, ub, v, &mut self.yp);
                let (den, base) = if central {
                    self.xw[i] = xb[i] - h;
                    let hm = xb[i] - self.xw[i];
                    let v = disturbance(sh, k, t, &self.xw, &mut self.vw);
                    model.output(t, &self.xw, ub, v, &mut self.ym);
                    (hp + hm, &self.ym)
                } else {
                    self.ym.copy_from_slice(yb);
                    (hp, &self.ym)
                };
                for r in 0..ny {
                    self.c[k][(r, i)] = (self.yp[r] - base[r]) / den;
                }
            }
            for j in 0..nu {
                let h = self.u_step[j];
                self.uw.copy_from_slice(ub);
                self.uw[j] = ub[j] + h;
                let hp = self.uw[j] - ub[j];
                let v = disturbance(sh, k, t, xb, &mut self.vw);
                model.output(t, xb, &self.uw, v, &mut self.yp);
                let den = if central {
                    self.uw[j] = ub[j] - h;
                    let hm = ub[j] - self.uw[j];
                    let v = disturbance(sh, k, t, xb, &mut self.vw);
                    model.output(t, xb, &self.uw, v, &mut self.ym);
                    hp + hm
                } else {
                    self.ym.copy_from_slice(yb);
                    hp
                };
                for r in 0..ny {
                    self.d[k][(r, j)] = (self.yp[r] - self.ym[r]) / den;
                }
            }
            // e_k = ybar_k - C_k xbar_k - D_k ubar_k; the reference ybar + E.
            for r in 0..ny {
                let mut v = yb[r];
                for i in 0..nx {
                    v -= self.c[k][(r, i)] * xb[i];
                }
                for i in 0..nu {
                    v -= self.d[k][(r, i)] * ub[i];
                }
                self.offset[k * ny + r] = v;
                self.reference[k * ny + r] = yb[r] + e[k * ny + r];
            }
            if !(all_finite(self.c[k].as_slice())
                && all_finite(self.d[k].as_slice())
                && all_finite(&self.offset[k * ny..(k + 1) * ny]))
            {
                return Err(non_finite(k, "output Jacobians C_k, D_k"));
            }
            if k + 1 == l {
                break;
            }
            // A_k, B_k: one-step simulations from the nominal's workspace.
            let snap = nominal.recorded_stepper(k);
            self.fx.copy_from_slice(xb);
            one_step(
                sh,
                &mut self.stepper,
                snap,
                k,
                t,
                &mut self.fx,
                ub,
                &mut self.vw,
            )?;
            for i in 0..nx {
                let h = STATE_STEP * xb[i].abs().max(self.x_step[i]);
                self.fp.copy_from_slice(xb);
                self.fp[i] = xb[i] + h;
                let hp = self.fp[i] - xb[i];
                one_step(
                    sh,
                    &mut self.stepper,
                    snap,
                    k,
                    t,
                    &mut self.fp,
                    ub,
                    &mut self.vw,
                )?;
                let den = if central {
                    self.fm.copy_from_slice(xb);
                    self.fm[i] = xb[i] - h;
                    let hm = xb[i] - self.fm[i];
                    one_step(
                        sh,
                        &mut self.stepper,
                        snap,
                        k,
                        t,
                        &mut self.fm,
                        ub,
                        &mut self.vw,
                    )?;
                    hp + hm
                } else {
                    self.fm.copy_from_slice(&self.fx);
                    hp
                };
                for r in 0..nx {
                    self.a[k][(r, i)] = (self.fp[r] - self.fm[r]) / den;
                }
            }
            for j in 0..nu {
                let h = self.u_step[j];
                self.uw.copy_from_slice(ub);
                self.uw[j] = ub[j] + h;
                let hp = self.uw[j] - ub[j];
                self.fp.copy_from_slice(xb);
                one_step(
                    sh,
                    &mut self.stepper,
                    snap,
                    k,
                    t,
                    &mut self.fp,
                    &self.uw,
                    &mut self.vw,
                )?;
                let den = if central {
                    self.uw[j] = ub[j] - h;
                    let hm = ub[j] - self.uw[j];
                    self.fm.copy_from_slice(xb);
                    one_step(
                        sh,
                        &mut self.stepper,
                        snap,
                        k,
                        t,
                        &mut self.fm,
                        &self.uw,
                        &mut self.vw,
                    )?;
                    hp + hm
                } else {
                    self.fm.copy_from_slice(&self.fx);
                    hp
                };
                for r in 0..nx {
                    self.b[k][(r, j)] = (self.fp[r] - self.fm[r]) / den;
                }
            }
            // c_k = f(xbar_k, ubar_k) - A_k xbar_k - B_k ubar_k: the
            // linearisation of the step in the absolute variables, the
            // defect f(xbar_k, ubar_k) - xbar_{k+1} included.
            for r in 0..nx {
                let mut v = self.fx[r];
                for i in 0..nx {
                    v -= self.a[k][(r, i)] * xb[i];
                }
                for i in 0..nu {
                    v -= self.b[k][(r, i)] * ub[i];
                }
                self.affine[k * nx + r] = v;
            }
            if !(all_finite(self.a[k].as_slice())
                && all_finite(self.b[k].as_slice())
                && all_finite(&self.affine[k * nx..(k + 1) * nx]))
            {
                return Err(non_finite(k, "dynamics Jacobians A_k, B_k"));
            }
        }
        for k in 0..l {
            if k + 1 < l {
                self.solver.set_dynamics(k, &self.a[k], &self.b[k])?;
            }
            self.solver
                .set_output_map(k, &self.c[k], &self.d[k], &self.weights)?;
        }
        self.err.copy_from_slice(e);
        self.solver.set_initial(sh.x0, u_prev)?;
        self.solver.set_affine(&self.affine)?;
        self.solver.set_output_offset(&self.offset)?;
        self.solver.set_reference(&self.reference)?;
        if first {
            self.solver.shift_warm_start(self.applied);
        }
        Ok(())
    }
}
