//! The [`Plant`]: the "true" system the simulator drives. It has its own,
//! finer integrator and is never the controller's predictor.

use recede::Dynamics;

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
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]);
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
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) {
        (**self).advance(t, dt, u)
    }
    fn measure(&self, y: &mut [f64]) {
        (**self).measure(y)
    }
}

/// A plant simulated from a [`Dynamics`] model by classic RK4 with a fixed
/// internal step no longer than `max_step` (finer than the controller's Ts).
#[derive(Debug, Clone)]
pub struct SimulatedPlant<D> {
    model: D,
    x: Vec<f64>,
    max_step: f64,
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
}

impl<D: Dynamics + Send> SimulatedPlant<D> {
    /// A plant at state `x0` integrated with steps of at most `max_step` seconds.
    pub fn new(model: D, x0: &[f64], max_step: f64) -> Self {
        let nx = model.nx();
        let z = vec![0.0; nx];
        SimulatedPlant {
            model,
            x: x0.to_vec(),
            max_step,
            k: [z.clone(), z.clone(), z.clone(), z.clone()],
            tmp: z,
        }
    }

    /// The model.
    pub fn model(&self) -> &D {
        &self.model
    }

    fn rk4(&mut self, t: f64, h: f64, u: &[f64]) {
        let v: [f64; 0] = [];
        let n = self.x.len();
        let [k1, k2, k3, k4] = &mut self.k;
        self.model.rhs(t, &self.x, u, &v, k1);
        for i in 0..n {
            self.tmp[i] = self.x[i] + 0.5 * h * k1[i];
        }
        self.model.rhs(t + 0.5 * h, &self.tmp, u, &v, k2);
        for i in 0..n {
            self.tmp[i] = self.x[i] + 0.5 * h * k2[i];
        }
        self.model.rhs(t + 0.5 * h, &self.tmp, u, &v, k3);
        for i in 0..n {
            self.tmp[i] = self.x[i] + h * k3[i];
        }
        self.model.rhs(t + h, &self.tmp, u, &v, k4);
        for i in 0..n {
            self.x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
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
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) {
        let steps = (dt / self.max_step).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for i in 0..steps {
            self.rk4(t + i as f64 * h, h, u);
        }
    }
}
