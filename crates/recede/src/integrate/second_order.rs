//! Second-order forms for models `qddot = f(t, q, qdot, u, v)` (7.60):
//! two-stage Euler (7.61-7.62), two-stage PC4 (7.63-7.66), RK4 Nystrom
//! (7.67-7.72).

use super::{check_dt, check_lens, continues, ImplicitSecondOrder};
use crate::error::{MpcError, Result};
use crate::model::Dynamics;

/// A second-order model `qddot = f(t, q, qdot, u, v)` with `nq` positions
/// (the pendulum of 7.60).
pub trait SecondOrder {
    /// Number of positions (and of velocities).
    fn nq(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Number of disturbance inputs (default 0).
    fn nv(&self) -> usize {
        0
    }
    /// The accelerations `f(t, q, qdot, u, v)`, written into `qddot` (length nq).
    fn accel(&self, t: f64, q: &[f64], qdot: &[f64], u: &[f64], v: &[f64], qddot: &mut [f64]);
}

impl<T: SecondOrder + ?Sized> SecondOrder for &T {
    fn nq(&self) -> usize {
        (**self).nq()
    }
    fn nu(&self) -> usize {
        (**self).nu()
    }
    fn nv(&self) -> usize {
        (**self).nv()
    }
    fn accel(&self, t: f64, q: &[f64], qdot: &[f64], u: &[f64], v: &[f64], qddot: &mut [f64]) {
        (**self).accel(t, q, qdot, u, v, qddot)
    }
}

/// A [`SecondOrder`] model seen as first-order [`Dynamics`] with state
/// `x = [q; qdot]` and `xdot = [qdot; f(t, q, qdot, u, v)]` (e.g. for
/// [`solve_reference`](super::solve_reference) or the first-order methods).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FirstOrderForm<S>(pub S);

impl<S: SecondOrder> Dynamics for FirstOrderForm<S> {
    fn nx(&self) -> usize {
        2 * self.0.nq()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn nv(&self) -> usize {
        self.0.nv()
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        let nq = self.0.nq();
        let (q, qdot) = x.split_at(nq);
        let (dq, dqdot) = dx.split_at_mut(nq);
        dq.copy_from_slice(qdot);
        self.0.accel(t, q, qdot, u, v, dqdot);
    }
}

/// One fixed step of a method for a [`SecondOrder`] model, advancing
/// positions `q` and velocities `qdot` in place.
///
/// Not object-safe (generic `step`); use [`AnySecondOrder`] at run time.
pub trait SecondOrderIntegrator {
    /// The number of positions the workspace was allocated for.
    fn nq(&self) -> usize;
    /// The order p of the method.
    fn order(&self) -> usize;
    /// Forgets any history (multistep methods restart).
    fn reset(&mut self);
    /// Advances `(q, qdot)` from `t` to `t + dt` with `u`, `v` held.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] for mismatched lengths, [`MpcError::Setting`]
    /// for a `dt` that is not positive and finite.
    #[allow(clippy::too_many_arguments)]
    fn step<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()>;
}

fn check_step<S: SecondOrder + ?Sized>(
    nq: usize,
    model: &S,
    dt: f64,
    q: &[f64],
    qdot: &[f64],
    u: &[f64],
    v: &[f64],
) -> Result<()> {
    if model.nq() != nq {
        return Err(MpcError::dim(
            "model positions (integrator workspace nq)",
            nq,
            model.nq(),
        ));
    }
    if qdot.len() != nq {
        return Err(MpcError::dim("velocities qdot", nq, qdot.len()));
    }
    check_lens(
        nq,
        q.len(),
        model.nu(),
        u.len(),
        model.nv(),
        v.len(),
        "positions q",
    )?;
    check_dt(dt)
}

/// Two-stage Euler: forward Euler for the velocity (7.61)
/// `qdot(k+1) = qdot(k) + dt f(k)`, then the position with the *new*
/// velocity (7.62, backward/semi-implicit) `q(k+1) = q(k) + dt qdot(k+1)`;
/// order 1.
#[derive(Debug, PartialEq)]
pub struct Euler2 {
    acc: Vec<f64>,
}

impl Euler2 {
    /// Allocates the workspace for `nq` positions.
    ///
    /// ```
    /// use recede::integrate::{Euler2, SecondOrderIntegrator};
    /// assert_eq!(Euler2::new(2).order(), 1);
    /// ```
    pub fn new(nq: usize) -> Self {
        Euler2 { acc: vec![0.0; nq] }
    }
}

impl SecondOrderIntegrator for Euler2 {
    fn nq(&self) -> usize {
        self.acc.len()
    }
    fn order(&self) -> usize {
        1
    }
    fn reset(&mut self) {}
    fn step<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        check_step(self.nq(), model, dt, q, qdot, u, v)?;
        model.accel(t, q, qdot, u, v, &mut self.acc);
        for i in 0..q.len() {
            qdot[i] += dt * self.acc[i];
            q[i] += dt * qdot[i];
        }
        Ok(())
    }
}

/// RK4 in Nystrom form (7.67-7.72), one stage for both `q` and `qdot`:
/// `K1 = f(t, q, qdot)`,
/// `K2 = f(t + dt/2, q + dt/2 qdot + dt^2/8 K1, qdot + dt/2 K1)`,
/// `K3 = f(t + dt/2, q + dt/2 qdot + dt^2/8 K1, qdot + dt/2 K2)`,
/// `K4 = f(t + dt, q + dt qdot + dt^2/2 K3, qdot + dt K3)`,
/// `q(k+1) = q + dt (qdot + dt/6 (K1 + K2 + K3))`,
/// `qdot(k+1) = qdot + dt/6 (K1 + 2K2 + 2K3 + K4)`; order 4.
#[derive(Debug, PartialEq)]
pub struct Rk4Nystrom {
    /// `[K1, K2, K3, K4, q~, qdot~]`, nq each, in one buffer: a nonlinear
    /// MPC lane copies its integrator at every sample it restarts from, and
    /// one copy of a buffer is cheaper than six of small vectors.
    buf: Vec<f64>,
}

/// Splits `buf` (at least `N n` entries) into its first `N` consecutive
/// slices of `n` entries.
fn split<const N: usize>(buf: &mut [f64], n: usize) -> [&mut [f64]; N] {
    let mut rest = buf;
    std::array::from_fn(|_| {
        let (head, tail) = std::mem::take(&mut rest).split_at_mut(n);
        rest = tail;
        head
    })
}

impl Rk4Nystrom {
    /// Allocates the workspace for `nq` positions.
    ///
    /// ```
    /// use recede::integrate::{Rk4Nystrom, SecondOrderIntegrator};
    /// assert_eq!(Rk4Nystrom::new(1).order(), 4);
    /// ```
    pub fn new(nq: usize) -> Self {
        Rk4Nystrom {
            buf: vec![0.0; 6 * nq],
        }
    }

    /// `K1` (where [`Pc4Second`] puts it before a start step).
    fn k1_mut(&mut self) -> &mut [f64] {
        let nq = self.nq();
        &mut self.buf[..nq]
    }

    /// The step with `K1` already in place (PC4 start).
    #[allow(clippy::too_many_arguments)]
    fn step_from_k1<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) {
        let nq = q.len();
        let [k1, k2, k3, k4, qt, vt] = split(&mut self.buf, nq);
        // (Every slice of exactly nq entries: no bounds checks in the loops.)
        let qdot = &mut qdot[..nq];
        let (h, h2) = (0.5 * dt, dt * dt / 8.0);
        for i in 0..nq {
            qt[i] = q[i] + h * qdot[i] + h2 * k1[i];
            vt[i] = qdot[i] + h * k1[i];
        }
        model.accel(t + h, qt, vt, u, v, k2);
        for i in 0..nq {
            vt[i] = qdot[i] + h * k2[i];
        }
        model.accel(t + h, qt, vt, u, v, k3);
        for i in 0..nq {
            qt[i] = q[i] + dt * qdot[i] + 0.5 * dt * dt * k3[i];
            vt[i] = qdot[i] + dt * k3[i];
        }
        model.accel(t + dt, qt, vt, u, v, k4);
        for i in 0..nq {
            q[i] += dt * (qdot[i] + dt / 6.0 * (k1[i] + k2[i] + k3[i]));
            qdot[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

impl SecondOrderIntegrator for Rk4Nystrom {
    fn nq(&self) -> usize {
        self.buf.len() / 6
    }
    fn order(&self) -> usize {
        4
    }
    fn reset(&mut self) {}
    fn step<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        check_step(self.nq(), model, dt, q, qdot, u, v)?;
        model.accel(t, q, qdot, u, v, self.k1_mut());
        self.step_from_k1(model, t, dt, q, qdot, u, v);
        Ok(())
    }
}

/// Two-stage Adams-Bashforth-Moulton PECE (7.63-7.66), with `a(k)` the
/// accelerations and `w(k)` the velocities of past steps:
/// predictors (7.63) `w* = w(k) + dt/24 (55a(k) - 59a(k-1) + 37a(k-2) - 9a(k-3))`
/// and (7.64) `q* = q(k) + dt/24 (55w(k) - 59w(k-1) + 37w(k-2) - 9w(k-3))`;
/// evaluation `a* = f(t + dt, q*, w*)`; corrector for the velocity (7.65)
/// `w(k+1) = w(k) + dt/24 (9a* + 19a(k) - 5a(k-1) + a(k-2))`; then the
/// position with the *corrected* velocity (7.66)
/// `q(k+1) = q(k) + dt/24 (9w(k+1) + 19w(k) - 5w(k-1) + w(k-2))`; order 4.
///
/// Started by [`Rk4Nystrom`] for the first three steps; the history
/// (accelerations evaluated at corrected states) is kept and restarted as
/// for [`Pc4`](super::Pc4): on [`SecondOrderIntegrator::reset`], a change of
/// `dt`, or a call that does not continue the last one (`t`, `q`, `qdot`).
#[derive(Debug, PartialEq)]
pub struct Pc4Second {
    /// Four accelerations, four velocities (slot `(newest + j) % 4` of each
    /// holds step `k - j`), `[q; qdot]` returned by the last step, and the
    /// predicted `q*`, `w*`, `a*` (nq each), in one buffer: a ring index
    /// instead of rotating the history, and one copy when a nonlinear MPC
    /// lane restarts from a saved integrator (rotating and copying small
    /// vectors were a fifth of a swing-up control step).
    buf: Vec<f64>,
    /// The slot of the newest history entry.
    newest: usize,
    count: usize,
    start: Rk4Nystrom,
    last: Option<(f64, f64)>,
}

/// Offsets in [`Pc4Second`]'s buffer, in units of nq.
const PC4_VEL: usize = 4;
const PC4_X_END: usize = 8;
const PC4_PRED: usize = 10;
const PC4_LEN: usize = 13;

impl Pc4Second {
    /// Allocates the workspace (four accelerations and velocities) for `nq`
    /// positions.
    ///
    /// ```
    /// use recede::integrate::{Pc4Second, SecondOrderIntegrator};
    /// assert_eq!(Pc4Second::new(3).nq(), 3);
    /// ```
    pub fn new(nq: usize) -> Self {
        Pc4Second {
            buf: vec![0.0; PC4_LEN * nq],
            newest: 0,
            count: 0,
            start: Rk4Nystrom::new(nq),
            last: None,
        }
    }

    /// How many of the four history entries are valid (0 after a restart).
    pub fn history_len(&self) -> usize {
        self.count
    }

    fn continues(&self, t: f64, dt: f64, q: &[f64], qdot: &[f64]) -> bool {
        let nq = q.len();
        let x_end = &self.buf[PC4_X_END * nq..PC4_PRED * nq];
        continues(self.last, t, dt, &x_end[..nq], q)
            && continues(self.last, t, dt, &x_end[nq..], qdot)
    }
}

impl SecondOrderIntegrator for Pc4Second {
    fn nq(&self) -> usize {
        self.buf.len() / PC4_LEN
    }
    fn order(&self) -> usize {
        4
    }
    fn reset(&mut self) {
        self.count = 0;
        self.last = None;
    }
    fn step<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        check_step(self.nq(), model, dt, q, qdot, u, v)?;
        if !self.continues(t, dt, q, qdot) {
            self.count = 0;
        }
        let nq = q.len();
        // The oldest slot becomes the newest (a rotation of the history).
        self.newest = (self.newest + 3) % 4;
        let slot = |j: usize| ((self.newest + j) % 4) * nq;
        let (s0, s1, s2, s3) = (slot(0), slot(1), slot(2), slot(3));
        let (acc, rest) = self.buf.split_at_mut(PC4_VEL * nq);
        let (vel, rest) = rest.split_at_mut(4 * nq);
        let (x_end, pred) = rest.split_at_mut(2 * nq);
        model.accel(t, q, qdot, u, v, &mut acc[s0..s0 + nq]);
        vel[s0..s0 + nq].copy_from_slice(qdot);
        self.count = (self.count + 1).min(4);
        if self.count < 4 {
            self.start.k1_mut().copy_from_slice(&acc[s0..s0 + nq]);
            self.start.step_from_k1(model, t, dt, q, qdot, u, v);
        } else {
            let h = dt / 24.0;
            // (Slices of exactly nq entries: the loops below need no bounds checks.)
            let (acc, vel) = (&*acc, &*vel);
            let (a0, a1, a2, a3) = (
                &acc[s0..s0 + nq],
                &acc[s1..s1 + nq],
                &acc[s2..s2 + nq],
                &acc[s3..s3 + nq],
            );
            let (w0, w1, w2, w3) = (
                &vel[s0..s0 + nq],
                &vel[s1..s1 + nq],
                &vel[s2..s2 + nq],
                &vel[s3..s3 + nq],
            );
            let [qp, vp, ap] = split(pred, nq);
            let (q, qdot) = (&mut q[..nq], &mut qdot[..nq]);
            for i in 0..nq {
                vp[i] = w0[i] + h * (55.0 * a0[i] - 59.0 * a1[i] + 37.0 * a2[i] - 9.0 * a3[i]);
                qp[i] = q[i] + h * (55.0 * w0[i] - 59.0 * w1[i] + 37.0 * w2[i] - 9.0 * w3[i]);
            }
            model.accel(t + dt, qp, vp, u, v, ap);
            for i in 0..nq {
                qdot[i] = w0[i] + h * (9.0 * ap[i] + 19.0 * a0[i] - 5.0 * a1[i] + a2[i]);
                q[i] += h * (9.0 * qdot[i] + 19.0 * w0[i] - 5.0 * w1[i] + w2[i]);
            }
        }
        self.last = Some((t + dt, dt));
        x_end[..nq].copy_from_slice(q);
        x_end[nq..].copy_from_slice(qdot);
        Ok(())
    }
}

/// A second-order method chosen at run time (from an
/// [`IntegratorKind`](super::IntegratorKind)), dispatched statically.
#[derive(Debug, PartialEq)]
// Built once per predictor and never moved in a hot loop: the size difference
// between the variants costs nothing, boxing would add an indirection per step.
#[allow(clippy::large_enum_variant)]
pub enum AnySecondOrder {
    /// [`Euler2`].
    Euler2(Euler2),
    /// [`Rk4Nystrom`].
    Rk4Nystrom(Rk4Nystrom),
    /// [`Pc4Second`].
    Pc4Second(Pc4Second),
    /// An implicit first-order method on the first-order form.
    Implicit(ImplicitSecondOrder),
}

impl SecondOrderIntegrator for AnySecondOrder {
    fn nq(&self) -> usize {
        match self {
            AnySecondOrder::Euler2(i) => i.nq(),
            AnySecondOrder::Rk4Nystrom(i) => i.nq(),
            AnySecondOrder::Pc4Second(i) => i.nq(),
            AnySecondOrder::Implicit(i) => i.nq(),
        }
    }
    fn order(&self) -> usize {
        match self {
            AnySecondOrder::Euler2(i) => i.order(),
            AnySecondOrder::Rk4Nystrom(i) => i.order(),
            AnySecondOrder::Pc4Second(i) => i.order(),
            AnySecondOrder::Implicit(i) => i.order(),
        }
    }
    fn reset(&mut self) {
        match self {
            AnySecondOrder::Euler2(i) => i.reset(),
            AnySecondOrder::Rk4Nystrom(i) => i.reset(),
            AnySecondOrder::Pc4Second(i) => i.reset(),
            AnySecondOrder::Implicit(i) => i.reset(),
        }
    }
    fn step<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        match self {
            AnySecondOrder::Euler2(i) => i.step(model, t, dt, q, qdot, u, v),
            AnySecondOrder::Rk4Nystrom(i) => i.step(model, t, dt, q, qdot, u, v),
            AnySecondOrder::Pc4Second(i) => i.step(model, t, dt, q, qdot, u, v),
            AnySecondOrder::Implicit(i) => i.step(model, t, dt, q, qdot, u, v),
        }
    }
}

clone_in_place!(Euler2 { acc });
clone_in_place!(Rk4Nystrom { buf });
clone_in_place!(Pc4Second {
    buf,
    newest,
    count,
    start,
    last
});
clone_enum_in_place!(AnySecondOrder {
    Euler2,
    Rk4Nystrom,
    Pc4Second,
    Implicit
});
