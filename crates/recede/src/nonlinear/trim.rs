//! The trim of a measured state ([`InitialControl::Trim`](super::InitialControl)):
//! the controls that hold it steady over one sample of the prediction model.

use super::lsq::LeastSquares;
use super::model::PredictionModel;
use super::predict::Lane;
use crate::error::{MpcError, Result};
use nalgebra::{DMatrix, DVector};

/// Preallocated workspace of [`Trim::solve`].
pub(crate) struct Trim {
    jac: DMatrix<f64>,
    rhs: DVector<f64>,
    du: DVector<f64>,
    r0: Vec<f64>,
    r1: Vec<f64>,
    ut: Vec<f64>,
    lsq: LeastSquares,
    /// The disturbance held during the trim (nv).
    pub v: Vec<f64>,
}

/// The fixed data of one trim solve.
pub(crate) struct TrimProblem<'a> {
    pub t: f64,
    pub dt: f64,
    pub substeps: usize,
    pub x0: &'a [f64],
    pub v: &'a [f64],
    pub x_scale: &'a [f64],
    pub u_scale: &'a [f64],
}

const MAX_ITERATIONS: usize = 50;

impl Trim {
    pub(crate) fn new(nx: usize, nu: usize, nv: usize) -> Self {
        Trim {
            jac: DMatrix::zeros(nx + nu, nu),
            rhs: DVector::zeros(nx + nu),
            du: DVector::zeros(nu),
            r0: vec![0.0; nx],
            r1: vec![0.0; nx],
            ut: vec![0.0; nu],
            lsq: LeastSquares::new(nx + nu, nu),
            v: vec![0.0; nv],
        }
    }

    /// `r = (x(t + dt) - x0) / (dt · s_x)` with `u` held; its squared norm,
    /// or infinity if the prediction is not finite.
    fn residual<M: PredictionModel>(
        model: &M,
        lane: &mut Lane<M::Stepper>,
        p: &TrimProblem<'_>,
        u: &[f64],
        r: &mut [f64],
    ) -> Result<f64> {
        model.restart(&mut lane.stepper);
        lane.x.copy_from_slice(p.x0);
        let h = p.dt / p.substeps as f64;
        for s in 0..p.substeps {
            model.advance(
                &mut lane.stepper,
                p.t + s as f64 * h,
                h,
                &mut lane.x,
                u,
                p.v,
            )?;
        }
        let mut n = 0.0;
        for (i, ri) in r.iter_mut().enumerate() {
            *ri = (lane.x[i] - p.x0[i]) / (p.dt * p.x_scale[i]);
            n += *ri * *ri;
        }
        Ok(if n.is_finite() { n } else { f64::INFINITY })
    }

    /// Gauss-Newton on `||r(u)||^2` from `u` (overwritten with the trim):
    /// forward-difference Jacobian (step `1e-6 s_u`), a Levenberg term
    /// `1e-10 max|J|` so that the step exists for any `nx, nu`, step halving
    /// until the residual drops; stops at a step below `1e-12 s_u`, a
    /// residual below 1e-24, no decrease, or 50 iterations.
    ///
    /// # Errors
    /// [`MpcError::Setting`] (`initial_control`) if the residual at the
    /// start is not finite; the integrator's errors.
    pub(crate) fn solve<M: PredictionModel>(
        &mut self,
        model: &M,
        lane: &mut Lane<M::Stepper>,
        p: &TrimProblem<'_>,
        u: &mut [f64],
    ) -> Result<()> {
        let (nx, nu) = (p.x0.len(), u.len());
        let mut f0 = Self::residual(model, lane, p, u, &mut self.r0)?;
        if !f0.is_finite() {
            return Err(MpcError::setting(
                "initial_control",
                "trim: the prediction from the measured state is not finite at the start controls",
            ));
        }
        for _ in 0..MAX_ITERATIONS {
            if f0 <= 1e-24 {
                break;
            }
            for j in 0..nu {
                let h = 1e-6 * p.u_scale[j];
                self.ut.copy_from_slice(u);
                self.ut[j] += h;
                Self::residual(model, lane, p, &self.ut, &mut self.r1)?;
                for i in 0..nx {
                    self.jac[(i, j)] = (self.r1[i] - self.r0[i]) / h;
                }
            }
            let lambda = 1e-10 * self.jac.rows(0, nx).amax().max(f64::MIN_POSITIVE);
            for j in 0..nu {
                for k in 0..nu {
                    self.jac[(nx + j, k)] = if j == k { lambda } else { 0.0 };
                }
            }
            for i in 0..nx {
                self.rhs[i] = -self.r0[i];
            }
            for j in 0..nu {
                self.rhs[nx + j] = 0.0;
            }
            self.lsq.solve(&self.jac, &self.rhs, &mut self.du)?;
            let mut alpha = 1.0;
            let mut accepted = false;
            for _ in 0..30 {
                for ((ut, &uj), &dj) in self.ut.iter_mut().zip(u.iter()).zip(&self.du) {
                    *ut = uj + alpha * dj;
                }
                let f1 = Self::residual(model, lane, p, &self.ut, &mut self.r1)?;
                if f1 < f0 {
                    u.copy_from_slice(&self.ut);
                    self.r0.copy_from_slice(&self.r1);
                    f0 = f1;
                    accepted = true;
                    break;
                }
                alpha *= 0.5;
            }
            let small = (0..nu).all(|j| (alpha * self.du[j]).abs() <= 1e-12 * p.u_scale[j]);
            if !accepted || small {
                break;
            }
        }
        Ok(())
    }
}
