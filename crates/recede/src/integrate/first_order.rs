//! First-order methods: Euler (7.6), RK4 (7.7-7.11), PC4 (7.12-7.13).

use super::{axpy, check_step, continues, ImplicitEuler, Integrator, Radau2};
use crate::error::Result;
use crate::model::Dynamics;

/// Forward Euler (7.6): `x(k+1) = x(k) + dt f(x(k), u(k), v(k), t_k)`; order 1.
#[derive(Debug, PartialEq)]
pub struct Euler {
    dx: Vec<f64>,
}

impl Euler {
    /// Allocates the workspace for `nx` states.
    ///
    /// ```
    /// use recede::integrate::{Euler, Integrator};
    /// assert_eq!(Euler::new(4).nx(), 4);
    /// ```
    pub fn new(nx: usize) -> Self {
        Euler { dx: vec![0.0; nx] }
    }
}

impl Integrator for Euler {
    fn nx(&self) -> usize {
        self.dx.len()
    }
    fn order(&self) -> usize {
        1
    }
    fn reset(&mut self) {}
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
        model.rhs(t, x, u, v, &mut self.dx);
        for (xi, di) in x.iter_mut().zip(&self.dx) {
            *xi += dt * di;
        }
        Ok(())
    }
}

/// Classical fourth-order Runge-Kutta (7.7-7.11):
/// `x(k+1) = x(k) + dt/6 (K1 + 2K2 + 2K3 + K4)` with `K1 = f(x, t)`,
/// `K2 = f(x + dt/2 K1, t + dt/2)`, `K3 = f(x + dt/2 K2, t + dt/2)`,
/// `K4 = f(x + dt K3, t + dt)`; order 4.
#[derive(Debug, PartialEq)]
pub struct Rk4 {
    k: [Vec<f64>; 4],
    tmp: Vec<f64>,
}

impl Rk4 {
    /// Allocates the workspace for `nx` states.
    ///
    /// ```
    /// use recede::integrate::{Integrator, Rk4};
    /// let mut rk4 = Rk4::new(1);
    /// assert_eq!(rk4.order(), 4);
    /// ```
    pub fn new(nx: usize) -> Self {
        Rk4 {
            k: std::array::from_fn(|_| vec![0.0; nx]),
            tmp: vec![0.0; nx],
        }
    }

    /// The RK4 step when `K1 = f(t, x)` is already in `self.k[0]` (PC4 start).
    pub(crate) fn step_from_k1<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) {
        let [k1, k2, k3, k4] = &mut self.k;
        let tmp = &mut self.tmp;
        axpy(tmp, x, 0.5 * dt, k1);
        model.rhs(t + 0.5 * dt, tmp, u, v, k2);
        axpy(tmp, x, 0.5 * dt, k2);
        model.rhs(t + 0.5 * dt, tmp, u, v, k3);
        axpy(tmp, x, dt, k3);
        model.rhs(t + dt, tmp, u, v, k4);
        for i in 0..x.len() {
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

impl Integrator for Rk4 {
    fn nx(&self) -> usize {
        self.tmp.len()
    }
    fn order(&self) -> usize {
        4
    }
    fn reset(&mut self) {}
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
        model.rhs(t, x, u, v, &mut self.k[0]);
        self.step_from_k1(model, t, dt, x, u, v);
        Ok(())
    }
}

/// Fourth-order Adams-Bashforth-Moulton predictor-corrector in PECE form:
/// predictor (7.12) `x* = x(k) + dt/24 (55 f(k) - 59 f(k-1) + 37 f(k-2) - 9 f(k-3))`,
/// evaluation `f* = f(x*, t + dt)`, corrector (7.13)
/// `x(k+1) = x(k) + dt/24 (9 f* + 19 f(k) - 5 f(k-1) + f(k-2))`; order 4.
///
/// The history `f(k) = f(x(k), u(k), v(k), t_k)` is evaluated at the
/// corrected states (with the input of the step that starts there). The
/// first three steps after construction or a restart are RK4 steps (7.7).
///
/// The history is kept between calls and the method restarts by itself
/// (next step RK4) unless the call continues the last one: same `dt` (to a
/// relative 1e-12), `t` where the last step ended (to 1e-9·dt) and `x`
/// exactly the state it returned. [`Integrator::reset`] restarts explicitly.
#[derive(Debug, PartialEq)]
pub struct Pc4 {
    /// `f(k), f(k-1), f(k-2), f(k-3)`.
    hist: [Vec<f64>; 4],
    /// Valid entries of `hist`.
    count: usize,
    rk4: Rk4,
    pred: Vec<f64>,
    fpred: Vec<f64>,
    /// End time and dt of the last step.
    last: Option<(f64, f64)>,
    x_end: Vec<f64>,
}

impl Pc4 {
    /// Allocates the workspace (history of four derivatives) for `nx` states.
    ///
    /// ```
    /// use recede::integrate::{Integrator, Pc4};
    /// let pc4 = Pc4::new(2);
    /// assert_eq!((pc4.nx(), pc4.order()), (2, 4));
    /// ```
    pub fn new(nx: usize) -> Self {
        Pc4 {
            hist: std::array::from_fn(|_| vec![0.0; nx]),
            count: 0,
            rk4: Rk4::new(nx),
            pred: vec![0.0; nx],
            fpred: vec![0.0; nx],
            last: None,
            x_end: vec![0.0; nx],
        }
    }

    /// How many of the four history derivatives are valid (0 after a restart).
    pub fn history_len(&self) -> usize {
        self.count
    }
}

impl Integrator for Pc4 {
    fn nx(&self) -> usize {
        self.pred.len()
    }
    fn order(&self) -> usize {
        4
    }
    fn reset(&mut self) {
        self.count = 0;
        self.last = None;
    }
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
        if !continues(self.last, t, dt, &self.x_end, x) {
            self.count = 0;
        }
        // Shift the history (pointer swaps, no allocation) and add f(k).
        self.hist.rotate_right(1);
        model.rhs(t, x, u, v, &mut self.hist[0]);
        self.count = (self.count + 1).min(4);
        if self.count < 4 {
            self.rk4.k[0].copy_from_slice(&self.hist[0]);
            self.rk4.step_from_k1(model, t, dt, x, u, v);
        } else {
            let [f0, f1, f2, f3] = &self.hist;
            let h = dt / 24.0;
            for i in 0..x.len() {
                self.pred[i] =
                    x[i] + h * (55.0 * f0[i] - 59.0 * f1[i] + 37.0 * f2[i] - 9.0 * f3[i]);
            }
            model.rhs(t + dt, &self.pred, u, v, &mut self.fpred);
            for i in 0..x.len() {
                x[i] += h * (9.0 * self.fpred[i] + 19.0 * f0[i] - 5.0 * f1[i] + f2[i]);
            }
        }
        self.last = Some((t + dt, dt));
        self.x_end.copy_from_slice(x);
        Ok(())
    }
}

/// A first-order method chosen at run time (from an
/// [`IntegratorKind`](super::IntegratorKind)), dispatched statically.
#[derive(Debug, PartialEq)]
pub enum AnyIntegrator {
    /// [`Euler`].
    Euler(Euler),
    /// [`Rk4`].
    Rk4(Rk4),
    /// [`Pc4`].
    Pc4(Pc4),
    /// [`ImplicitEuler`].
    ImplicitEuler(ImplicitEuler),
    /// [`Radau2`].
    Radau2(Radau2),
}

impl Integrator for AnyIntegrator {
    fn nx(&self) -> usize {
        match self {
            AnyIntegrator::Euler(i) => i.nx(),
            AnyIntegrator::Rk4(i) => i.nx(),
            AnyIntegrator::Pc4(i) => i.nx(),
            AnyIntegrator::ImplicitEuler(i) => i.nx(),
            AnyIntegrator::Radau2(i) => i.nx(),
        }
    }
    fn order(&self) -> usize {
        match self {
            AnyIntegrator::Euler(i) => i.order(),
            AnyIntegrator::Rk4(i) => i.order(),
            AnyIntegrator::Pc4(i) => i.order(),
            AnyIntegrator::ImplicitEuler(i) => i.order(),
            AnyIntegrator::Radau2(i) => i.order(),
        }
    }
    fn reset(&mut self) {
        match self {
            AnyIntegrator::Euler(i) => i.reset(),
            AnyIntegrator::Rk4(i) => i.reset(),
            AnyIntegrator::Pc4(i) => i.reset(),
            AnyIntegrator::ImplicitEuler(i) => i.reset(),
            AnyIntegrator::Radau2(i) => i.reset(),
        }
    }
    fn step<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        match self {
            AnyIntegrator::Euler(i) => i.step(model, t, dt, x, u, v),
            AnyIntegrator::Rk4(i) => i.step(model, t, dt, x, u, v),
            AnyIntegrator::Pc4(i) => i.step(model, t, dt, x, u, v),
            AnyIntegrator::ImplicitEuler(i) => i.step(model, t, dt, x, u, v),
            AnyIntegrator::Radau2(i) => i.step(model, t, dt, x, u, v),
        }
    }
}

clone_in_place!(Euler { dx });
clone_in_place!(Rk4 { k, tmp });
clone_in_place!(Pc4 {
    hist,
    count,
    rk4,
    pred,
    fpred,
    last,
    x_end
});
clone_enum_in_place!(AnyIntegrator {
    Euler,
    Rk4,
    Pc4,
    ImplicitEuler,
    Radau2
});
