//! The [`Plant`]: the "true" system the simulator drives. It has its own,
//! finer integrator and is never the controller's predictor.

use recede::integrate::{Integrator, Rk4};
use recede::{check, Dynamics, LinearModel, MpcError};
use recede_plants::state_space::{ExactStep, StateSpace};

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
    /// Number of plant outputs `y = g(x, u)` (the signals a reference is
    /// given for); default: the states.
    fn n_outputs(&self) -> usize {
        self.nx()
    }
    /// The true outputs `y = g(x, u)` with input `u` (recorded, not what the
    /// controller sees); default: the state.
    fn outputs(&self, _u: &[f64], y: &mut [f64]) {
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
    fn n_outputs(&self) -> usize {
        (**self).n_outputs()
    }
    fn outputs(&self, u: &[f64], y: &mut [f64]) {
        (**self).outputs(u, y)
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
    t: f64,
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
            t: 0.0,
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
        let steps = (dt / self.max_step).ceil().max(1.0);
        if steps > MAX_SUBSTEPS {
            return Err(MpcError::setting(
                "max_step",
                format!(
                    "advancing {dt} s in steps of {} s needs {steps:e} steps (at most {MAX_SUBSTEPS:e})",
                    self.max_step
                ),
            ));
        }
        let steps = steps as usize;
        let h = dt / steps as f64;
        for i in 0..steps {
            self.rk4
                .step(&self.model, t + i as f64 * h, h, &mut self.x, u, &[])?;
        }
        self.t = t + dt;
        Ok(())
    }
    fn n_outputs(&self) -> usize {
        self.model.ny()
    }
    fn outputs(&self, u: &[f64], y: &mut [f64]) {
        self.model.output(self.t, &self.x, u, &[], y);
    }
}

/// Most integration steps one [`Plant::advance`] of a [`SimulatedPlant`] takes.
pub const MAX_SUBSTEPS: f64 = 1e7;

/// A linear plant ([`StateSpace`]) advanced exactly: a step of the
/// simulator's length `h` is one ZOH step `x+ = Ad x + Bd u` ([`ExactStep`]);
/// other lengths (the real-time loop) integrate a continuous model by RK4
/// with steps of at most `h / 10`.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    exact: ExactStep,
    fallback: SimulatedPlant<StateSpace>,
    discrete: bool,
}

impl LinearPlant {
    /// A plant at `x0` whose exact step is `h` seconds (for a discrete
    /// model, its sample time).
    ///
    /// # Errors
    /// As [`ExactStep::new`] and [`SimulatedPlant::new`].
    pub fn new(model: LinearModel, x0: &[f64], h: f64) -> crate::Result<Self> {
        let exact = ExactStep::new(&model, h)?;
        let discrete = model.is_discrete();
        let fallback = SimulatedPlant::new(StateSpace::new(model), x0, h / 10.0)?;
        Ok(LinearPlant {
            exact,
            fallback,
            discrete,
        })
    }
}

impl Plant for LinearPlant {
    fn nx(&self) -> usize {
        self.fallback.nx()
    }
    fn nu(&self) -> usize {
        self.fallback.nu()
    }
    fn state(&self) -> &[f64] {
        self.fallback.state()
    }
    fn set_state(&mut self, x: &[f64]) {
        self.fallback.set_state(x);
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        check::len("plant input u", u, self.nu())?;
        let h = self.exact.h();
        if (dt - h).abs() <= 1e-9 * h {
            self.exact.advance(&mut self.fallback.x, u);
            self.fallback.t = t + dt;
            return Ok(());
        }
        if self.discrete {
            return Err(MpcError::setting(
                "dt",
                format!("a discrete plant of sample time {h} s cannot advance by {dt} s"),
            ));
        }
        self.fallback.advance(t, dt, u)
    }
    fn n_outputs(&self) -> usize {
        self.fallback.n_outputs()
    }
    fn outputs(&self, u: &[f64], y: &mut [f64]) {
        self.fallback.outputs(u, y)
    }
}

/// A seeded normal generator for measurement noise: SplitMix64 (Steele,
/// Lea & Flood 2014) and the Box-Muller transform. The same seed gives the
/// same noise on every platform.
#[derive(Debug, Clone)]
pub struct NoiseRng {
    state: u64,
}

impl NoiseRng {
    /// A generator from a seed.
    pub fn new(seed: u64) -> Self {
        NoiseRng { state: seed }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` (53 random bits).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal number.
    pub fn normal(&mut self) -> f64 {
        // 1 - U is in (0, 1]: the logarithm is finite.
        let u1 = 1.0 - self.uniform();
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
}

/// A plant with an unmeasured input disturbance and measurement noise: the
/// plant receives `u + d` from time `d_from` on (the controller does not know
/// `d`), and every measurement gets independent zero-mean normal noise of
/// standard deviation `noise_std[i]` (drawn once per sample, seeded).
pub struct Disturbed<P> {
    inner: P,
    input: Vec<f64>,
    from: f64,
    noise_std: Vec<f64>,
    noise: Vec<f64>,
    rng: NoiseRng,
    u: Vec<f64>,
}

impl<P: Plant> Disturbed<P> {
    /// Wraps `inner`. `input` is empty (no disturbance) or nu long;
    /// `noise_std` is empty (no noise) or ny long.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] for wrong lengths, [`MpcError::NonFinite`] or
    /// [`MpcError::Setting`] for non-finite or negative values.
    pub fn new(
        inner: P,
        input: Vec<f64>,
        from: f64,
        noise_std: Vec<f64>,
        seed: u64,
    ) -> recede::Result<Self> {
        if !input.is_empty() {
            check::len("input disturbance", &input, inner.nu())?;
            check::finite("input disturbance", &input)?;
        }
        if !noise_std.is_empty() {
            check::len("measurement noise std", &noise_std, inner.ny())?;
            if noise_std.iter().any(|s| !(s.is_finite() && *s >= 0.0)) {
                return Err(MpcError::setting(
                    "noise_std",
                    "standard deviations must be finite and >= 0",
                ));
            }
        }
        if !from.is_finite() {
            return Err(MpcError::setting("input_from", "must be finite"));
        }
        let mut p = Disturbed {
            noise: vec![0.0; noise_std.len()],
            u: vec![0.0; inner.nu()],
            inner,
            input,
            from,
            noise_std,
            rng: NoiseRng::new(seed),
        };
        p.draw();
        Ok(p)
    }

    fn draw(&mut self) {
        for (n, s) in self.noise.iter_mut().zip(&self.noise_std) {
            *n = s * self.rng.normal();
        }
    }
}

impl<P: Plant> Plant for Disturbed<P> {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn set_state(&mut self, x: &[f64]) {
        self.inner.set_state(x)
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        check::len("plant input u", u, self.u.len())?;
        self.u.copy_from_slice(u);
        if !self.input.is_empty() && t >= self.from {
            for (ui, d) in self.u.iter_mut().zip(&self.input) {
                *ui += d;
            }
        }
        self.inner.advance(t, dt, &self.u)?;
        self.draw();
        Ok(())
    }
    fn measure(&self, y: &mut [f64]) {
        self.inner.measure(y);
        for (yi, n) in y.iter_mut().zip(&self.noise) {
            *yi += n;
        }
    }
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }
    fn outputs(&self, u: &[f64], y: &mut [f64]) {
        self.inner.outputs(u, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_noise_has_zero_mean_and_unit_variance() {
        let mut r = NoiseRng::new(7);
        let n = 200_000;
        let (mut s, mut s2) = (0.0, 0.0);
        for _ in 0..n {
            let v = r.normal();
            s += v;
            s2 += v * v;
        }
        let mean = s / n as f64;
        let var = s2 / n as f64 - mean * mean;
        // 5 standard errors: sd(mean) = 1/sqrt(n) = 0.0022, sd(var) ~ sqrt(2/n) = 0.0032.
        assert!(mean.abs() < 0.012, "{mean}");
        assert!((var - 1.0).abs() < 0.016, "{var}");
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
