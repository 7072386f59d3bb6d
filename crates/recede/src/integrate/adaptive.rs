//! [`Dopri45`]: adaptive Dormand-Prince 5(4) as an [`Integrator`], for plant
//! simulators: one `step` of `dt` is covered by as many internal steps as the
//! error control needs, the last internal step size is remembered between
//! calls, and the workspace is allocated once.
//!
//! The tableau and the error control are those of
//! [`solve_reference`](super::solve_reference) (the method of MATLAB's
//! `ode45`); the reference solver stays a separate function because it
//! returns a trajectory and allocates per call.

use super::reference::{A, C, E};
use super::{check_step, Integrator, ReferenceSettings};
use crate::error::{MpcError, Result};
use crate::model::Dynamics;

/// Adaptive Dormand-Prince 5(4) over each `step` (order 5, error per
/// internal step controlled to `atol + rtol·|x|` in the RMS norm).
///
/// `u` and `v` are held over the step, as in every method of this module;
/// the internal steps land exactly on `t + dt`.
///
/// ```
/// use recede::integrate::{Dopri45, Integrator};
/// use recede::Dynamics;
/// struct Decay;
/// impl Dynamics for Decay {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 0 }
///     fn rhs(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) { dx[0] = -x[0]; }
/// }
/// let mut dp = Dopri45::new(1);
/// let mut x = [1.0];
/// dp.step(&Decay, 0.0, 1.0, &mut x, &[], &[])?;
/// assert!((x[0] - (-1.0f64).exp()).abs() < 1e-8);
/// # Ok::<(), recede::MpcError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Dopri45 {
    settings: ReferenceSettings,
    k: [Vec<f64>; 7],
    tmp: Vec<f64>,
    /// Internal step size to try next (0: choose one).
    h: f64,
    /// Accepted and rejected internal steps of the last call.
    accepted: usize,
    rejected: usize,
}

impl Dopri45 {
    /// Allocates the workspace for `nx` states with the plant-simulator
    /// tolerances `rtol = 1e-8`, `atol = 1e-10` and at most 10^5 internal
    /// steps per call.
    pub fn new(nx: usize) -> Self {
        let settings = ReferenceSettings {
            rtol: 1e-8,
            atol: 1e-10,
            max_step: f64::INFINITY,
            max_steps: 100_000,
        };
        Dopri45::build(nx, settings)
    }

    /// Allocates the workspace with the given tolerances (`max_steps` is the
    /// budget of internal steps per call).
    ///
    /// # Errors
    /// [`MpcError::Setting`] for invalid settings.
    pub fn with_settings(nx: usize, settings: ReferenceSettings) -> Result<Self> {
        settings.validate()?;
        Ok(Dopri45::build(nx, settings))
    }

    fn build(nx: usize, settings: ReferenceSettings) -> Self {
        Dopri45 {
            settings,
            k: std::array::from_fn(|_| vec![0.0; nx]),
            tmp: vec![0.0; nx],
            h: 0.0,
            accepted: 0,
            rejected: 0,
        }
    }

    /// Accepted and rejected internal steps of the last call.
    pub fn last_steps(&self) -> (usize, usize) {
        (self.accepted, self.rejected)
    }

    fn scale(&self, a: f64, b: f64) -> f64 {
        self.settings.atol + self.settings.rtol * a.abs().max(b.abs())
    }
}

impl Integrator for Dopri45 {
    fn nx(&self) -> usize {
        self.tmp.len()
    }
    fn order(&self) -> usize {
        5
    }
    /// Forgets the remembered internal step size.
    fn reset(&mut self) {
        self.h = 0.0;
    }
    /// # Errors
    /// As [`Integrator::step`], and [`MpcError::Numerical`] if the internal
    /// step size underflows, the step budget is spent or the state stops
    /// being finite (naming the time).
    fn step<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        check_step(self.nx(), model, dt, x, u, v)?;
        let nx = x.len();
        let end = t + dt;
        let mut tc = t;
        model.rhs(tc, x, u, v, &mut self.k[0]);
        if self.h.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
            // Hairer's first guess: 1% of |x|/|f| in the scaled norm.
            let (mut d0, mut d1) = (0.0, 0.0);
            for (&xi, &ki) in x.iter().zip(self.k[0].iter()) {
                let sc = self.scale(xi, xi);
                d0 += (xi / sc).powi(2);
                d1 += (ki / sc).powi(2);
            }
            let (d0, d1) = (
                (d0 / nx.max(1) as f64).sqrt(),
                (d1 / nx.max(1) as f64).sqrt(),
            );
            self.h = if d0 > 1e-5 && d1 > 1e-5 {
                0.01 * d0 / d1
            } else {
                1e-6 * dt
            };
        }
        self.h = self.h.min(self.settings.max_step).min(dt);
        self.accepted = 0;
        self.rejected = 0;
        let tiny = |tc: f64| 16.0 * f64::EPSILON * tc.abs().max(1.0);
        while end - tc > tiny(tc) {
            if self.accepted + self.rejected >= self.settings.max_steps {
                return Err(MpcError::numerical(
                    "adaptive Dormand-Prince",
                    format!(
                        "budget of {} internal steps spent at t = {tc} (step from {t}, dt = {dt})",
                        self.settings.max_steps
                    ),
                ));
            }
            // Stretch by up to 1% rather than leave a sliver before the end.
            let last = tc + 1.01 * self.h >= end;
            let step = if last { end - tc } else { self.h };
            if step <= tiny(tc) {
                return Err(MpcError::numerical(
                    "adaptive Dormand-Prince",
                    format!("step size underflow at t = {tc}"),
                ));
            }
            for s in 1..7 {
                let (done, rest) = self.k.split_at_mut(s);
                for i in 0..nx {
                    let acc: f64 = done.iter().zip(&A[s]).map(|(kj, a)| a * kj[i]).sum();
                    self.tmp[i] = x[i] + step * acc;
                }
                model.rhs(tc + C[s] * step, &self.tmp, u, v, &mut rest[0]);
            }
            let mut err = 0.0;
            for (i, (&xi, &ti)) in x.iter().zip(self.tmp.iter()).enumerate() {
                let e: f64 = E
                    .iter()
                    .zip(self.k.iter())
                    .map(|(e, k)| e * k[i])
                    .sum::<f64>()
                    * step;
                err += (e / self.scale(xi, ti)).powi(2);
            }
            let err = (err / nx.max(1) as f64).sqrt();
            if !err.is_finite() {
                return Err(MpcError::numerical(
                    "adaptive Dormand-Prince",
                    format!("non-finite state near t = {tc}"),
                ));
            }
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 {
                self.accepted += 1;
                tc = if last { end } else { tc + step };
                x.copy_from_slice(&self.tmp);
                // FSAL: stage 7 was evaluated at the new state.
                let (first, rest) = self.k.split_at_mut(1);
                first[0].copy_from_slice(&rest[5]);
                // A step cut short to land on the end does not shrink the next one.
                self.h = if last && factor >= 1.0 {
                    self.h.max(step * factor)
                } else {
                    step * factor
                };
                self.h = self.h.min(self.settings.max_step);
            } else {
                self.rejected += 1;
                self.h = step * factor.min(1.0);
            }
        }
        Ok(())
    }
}
