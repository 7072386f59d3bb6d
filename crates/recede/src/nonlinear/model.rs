//! What the nonlinear controller predicts with: a [`PredictionModel`] (a
//! first-order [`Dynamics`] model, or a second-order model through
//! [`SecondOrderForm`]) and a [`DisturbancePreview`].

use crate::error::Result;
use crate::integrate::{
    clone_in_place, AnyIntegrator, AnySecondOrder, Integrator, IntegratorKind, SecondOrder,
    SecondOrderIntegrator,
};
use crate::model::Dynamics;

/// A model the nonlinear controller can propagate one sample at a time with
/// a chosen integration method.
///
/// Every [`Dynamics`] model (with `Sync`) is one, integrated by the
/// first-order method of the [`IntegratorKind`]; a [`SecondOrder`] model is
/// one through [`SecondOrderForm`], integrated by the second-order form of
/// the method (7.61-7.72).
pub trait PredictionModel: Sync {
    /// The integrator workspace of one trajectory. `clone_from` between two
    /// steppers of the same model must copy the state in place (without
    /// allocating): perturbed trajectories restart from a saved nominal state.
    type Stepper: Send + Sync + Clone;
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Number of disturbance inputs.
    fn nv(&self) -> usize;
    /// Number of outputs.
    fn ny(&self) -> usize;
    /// A fresh integrator workspace for `kind`.
    fn stepper(&self, kind: IntegratorKind) -> Self::Stepper;
    /// Forgets the history of a multistep method (a new trajectory starts).
    fn restart(&self, stepper: &mut Self::Stepper);
    /// Advances `x` from `t` to `t + dt` with `u`, `v` held.
    ///
    /// # Errors
    /// The integrator's dimension and step checks.
    fn advance(
        &self,
        stepper: &mut Self::Stepper,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()>;
    /// The output `y = g(t, x, u, v)`.
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]);
}

impl<D: Dynamics + Sync> PredictionModel for D {
    type Stepper = AnyIntegrator;
    fn nx(&self) -> usize {
        Dynamics::nx(self)
    }
    fn nu(&self) -> usize {
        Dynamics::nu(self)
    }
    fn nv(&self) -> usize {
        Dynamics::nv(self)
    }
    fn ny(&self) -> usize {
        Dynamics::ny(self)
    }
    fn stepper(&self, kind: IntegratorKind) -> AnyIntegrator {
        kind.build(Dynamics::nx(self))
    }
    fn restart(&self, stepper: &mut AnyIntegrator) {
        stepper.reset();
    }
    fn advance(
        &self,
        stepper: &mut AnyIntegrator,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        stepper.step(self, t, dt, x, u, v)
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        Dynamics::output(self, t, x, u, v, y);
    }
}

/// Where the positions and velocities sit in the state vector of a
/// [`SecondOrderForm`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum StateLayout {
    /// `[q0, qdot0, q1, qdot1, ...]` (the pendulum's `[x, xdot, theta, thetadot]`).
    #[default]
    Interleaved,
    /// `[q0, q1, ..., qdot0, qdot1, ...]`.
    Stacked,
}

/// A [`SecondOrder`] model `qddot = f(t, q, qdot, u, v)` as a prediction
/// model with state `x` (positions and velocities in the given layout) and
/// output `y = x`. Integrated by [`Euler2`](crate::integrate::Euler2),
/// [`Pc4Second`](crate::integrate::Pc4Second) or
/// [`Rk4Nystrom`](crate::integrate::Rk4Nystrom) for Euler, PC4, RK4.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SecondOrderForm<S> {
    /// The model.
    pub model: S,
    /// The state layout.
    pub layout: StateLayout,
}

impl<S: SecondOrder> SecondOrderForm<S> {
    /// The model with the state `[q0, qdot0, q1, qdot1, ...]`.
    pub fn interleaved(model: S) -> Self {
        SecondOrderForm {
            model,
            layout: StateLayout::Interleaved,
        }
    }
}

/// The workspace of a [`SecondOrderForm`] trajectory: the method and the
/// split position and velocity vectors.
#[derive(Debug)]
pub struct SecondOrderStepper {
    integ: AnySecondOrder,
    q: Vec<f64>,
    qdot: Vec<f64>,
}

impl<S: SecondOrder + Sync> PredictionModel for SecondOrderForm<S> {
    type Stepper = SecondOrderStepper;
    fn nx(&self) -> usize {
        2 * self.model.nq()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn nv(&self) -> usize {
        self.model.nv()
    }
    fn ny(&self) -> usize {
        2 * self.model.nq()
    }
    fn stepper(&self, kind: IntegratorKind) -> SecondOrderStepper {
        let nq = self.model.nq();
        SecondOrderStepper {
            integ: kind.build_second_order(nq),
            q: vec![0.0; nq],
            qdot: vec![0.0; nq],
        }
    }
    fn restart(&self, stepper: &mut SecondOrderStepper) {
        stepper.integ.reset();
    }
    fn advance(
        &self,
        s: &mut SecondOrderStepper,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        let nq = self.model.nq();
        crate::check::len("state x", x, 2 * nq)?;
        // Split and merge per layout (an index computation per entry cost
        // a tenth of an integration step).
        let (q, qdot) = (&mut s.q[..nq], &mut s.qdot[..nq]);
        match self.layout {
            StateLayout::Interleaved => {
                for ((qi, vi), xi) in q.iter_mut().zip(qdot.iter_mut()).zip(x.chunks_exact(2)) {
                    (*qi, *vi) = (xi[0], xi[1]);
                }
            }
            StateLayout::Stacked => {
                q.copy_from_slice(&x[..nq]);
                qdot.copy_from_slice(&x[nq..]);
            }
        }
        s.integ.step(&self.model, t, dt, q, qdot, u, v)?;
        match self.layout {
            StateLayout::Interleaved => {
                for ((qi, vi), xi) in q.iter().zip(qdot.iter()).zip(x.chunks_exact_mut(2)) {
                    (xi[0], xi[1]) = (*qi, *vi);
                }
            }
            StateLayout::Stacked => {
                x[..nq].copy_from_slice(q);
                x[nq..].copy_from_slice(qdot);
            }
        }
        Ok(())
    }
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        y.copy_from_slice(x);
    }
}

/// A measured-disturbance preview as a function of time and of the
/// predicted state, e.g. the wind at the predicted altitude. Evaluated at
/// the start of every prediction step that is computed, and held over the
/// step. It must be a pure function of `(t, x)`: a perturbed trajectory
/// shares the nominal's steps before its first perturbed sample and restarts
/// from the nominal's state there, so those steps are not evaluated again.
pub trait DisturbancePreview: Send + Sync {
    /// Writes `v(t, x)` (nv entries).
    fn disturbance(&self, t: f64, x: &[f64], v: &mut [f64]);
}

/// No disturbance preview: `v = 0` (the default).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct NoPreview;

impl DisturbancePreview for NoPreview {
    fn disturbance(&self, _t: f64, _x: &[f64], v: &mut [f64]) {
        v.fill(0.0);
    }
}

impl<F: Fn(f64, &[f64], &mut [f64]) + Send + Sync> DisturbancePreview for F {
    fn disturbance(&self, t: f64, x: &[f64], v: &mut [f64]) {
        self(t, x, v)
    }
}

clone_in_place!(SecondOrderStepper { integ, q, qdot });
