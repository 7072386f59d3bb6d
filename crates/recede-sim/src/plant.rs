//! The [`Plant`]: the "true" system the simulator drives. It has its own,
//! finer integrator and is never the controller's predictor.

use recede::integrate::{Integrator, Rk4};
use recede::{check, Dynamics, MpcError};

/// A plant that can be advanced under a zero-order-held input.
pub trait Plant: Send {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Number of measured signals handed to the controller.
    fn ny(&self) -> usize {
        self.nx()
    }
    /// The true state.
    fn state(&self) -> &[f64];
    /// Overwrites the true state (initial conditions).
    fn set_state(&mut self, x: &[f64]);
    /// Advances the plant by `dt` seconds with `u` held constant.
    ///
    /// # Errors
    /// [`MpcError`] if `u` has the wrong length or `dt` is not positive and finite.
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()>;
    /// What the controller sees (sensors); default: the true state.
    fn measure(&self, y: &mut [f64]) {
        y.copy_from_slice(&self.state()[..y.len()]);
    }
}

impl<P: Plant + ?Sized> Plant for Box<P> {
    fn nx(&self) -> usize {
        (**self).nx()
    }
    fn nu(&self) -> usize {
        (**self).nu()
    }
    fn ny(&self) -> usize {
        (**self).ny()
    }
    fn state(&self) -> &[f64] {
        (**self).state()
    }
    fn set_state(&mut self, x: &[f64]) {
        (**self).set_state(x)
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        (**self).advance(t, dt, u)
    }
    fn measure(&self, y: &mut [f64]) {
        (**self).measure(y)
    }
}

/// A plant simulated from a [`Dynamics`] model by classic RK4
/// ([`recede::integrate::Rk4`]) with a fixed internal step no longer than
/// `max_step` (finer than the controller's Ts).
#[derive(Debug, Clone)]
pub struct SimulatedPlant<D> {
    model: D,
    x: Vec<f64>,
    max_step: f64,
    rk4: Rk4,
}

impl<D: Dynamics + Send> SimulatedPlant<D> {
    /// A plant at state `x0` integrated with steps of at most `max_step` seconds.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `x0` does not have `model.nx()` entries,
    /// [`MpcError::NonFinite`] if it is not finite, [`MpcError::Setting`] if
    /// `max_step` is not positive and finite.
    pub fn new(model: D, x0: &[f64], max_step: f64) -> recede::Result<Self> {
        let nx = model.nx();
        check::len("initial state", x0, nx)?;
        check::finite("initial state", x0)?;
        if !(max_step > 0.0 && max_step.is_finite()) {
            return Err(MpcError::setting(
                "max_step",
                format!("the plant's integration step must be positive and finite, got {max_step}"),
            ));
        }
        Ok(SimulatedPlant {
            model,
            x: x0.to_vec(),
            max_step,
            rk4: Rk4::new(nx),
        })
    }

    /// The model.
    pub fn model(&self) -> &D {
        &self.model
    }
}

impl<D: Dynamics + Send> Plant for SimulatedPlant<D> {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn state(&self) -> &[f64] {
        &self.x
    }
    fn set_state(&mut self, x: &[f64]) {
        self.x.copy_from_slice(x);
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        if !(dt > 0.0 && dt.is_finite()) {
            return Err(MpcError::setting(
                "dt",
                format!("a plant advances by a positive, finite time, got {dt}"),
            ));
        }
        let steps = (dt / self.max_step).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for i in 0..steps {
            self.rk4
                .step(&self.model, t + i as f64 * h, h, &mut self.x, u, &[])?;
        }
        Ok(())
    }
}

/// A plant simulated from a [`Dynamics`] model by adaptive Dormand-Prince
/// 5(4) ([`recede::integrate::Dopri45`]): the internal steps follow the
/// error control (relative `rtol`, absolute `atol`) instead of a fixed fine
/// grid, so a stiff-ish plant such as the CSTR needs a handful of steps per
/// sample where fixed-step RK4 needs a hundred.
#[derive(Debug, Clone)]
pub struct AdaptivePlant<D> {
    model: D,
    x: Vec<f64>,
    dopri: recede::integrate::Dopri45,
}

impl<D: Dynamics + Send> AdaptivePlant<D> {
    /// A plant at state `x0` with tolerances `rtol`, `atol` and at most
    /// `max_steps` internal steps per `advance`.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] / [`MpcError::NonFinite`] for `x0`,
    /// [`MpcError::Setting`] for invalid tolerances.
    pub fn new(
        model: D,
        x0: &[f64],
        rtol: f64,
        atol: f64,
        max_steps: usize,
    ) -> recede::Result<Self> {
        let nx = model.nx();
        check::len("initial state", x0, nx)?;
        check::finite("initial state", x0)?;
        let settings = recede::integrate::ReferenceSettings {
            rtol,
            atol,
            max_step: f64::INFINITY,
            max_steps,
        };
        Ok(AdaptivePlant {
            model,
            x: x0.to_vec(),
            dopri: recede::integrate::Dopri45::with_settings(nx, settings)?,
        })
    }

    /// The model.
    pub fn model(&self) -> &D {
        &self.model
    }

    /// Accepted and rejected internal steps of the last `advance`.
    pub fn last_steps(&self) -> (usize, usize) {
        self.dopri.last_steps()
    }
}

impl<D: Dynamics + Send> Plant for AdaptivePlant<D> {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn state(&self) -> &[f64] {
        &self.x
    }
    fn set_state(&mut self, x: &[f64]) {
        self.x.copy_from_slice(x);
        self.dopri.reset();
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        self.dopri.step(&self.model, t, dt, &mut self.x, u, &[])
    }
}
