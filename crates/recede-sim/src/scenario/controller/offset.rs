//! A controller about an operating point - deviations in, absolute values out.

use super::*;

/// A controller working in deviations from an operating point: it sees
/// `x - x_op` and `r - y_op` and returns `u_op + du` (plan and prediction
/// shifted back likewise). Buffers are allocated once.
pub struct Offset<C> {
    pub(super) inner: C,
    pub(super) x_op: Vec<f64>,
    pub(super) u_op: Vec<f64>,
    pub(super) y_op: Vec<f64>,
    pub(super) dx: Vec<f64>,
    pub(super) dr: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) plan: Vec<f64>,
    pub(super) predicted: Vec<f64>,
}

impl<C: Controller> Offset<C> {
    /// Wraps `inner`.
    pub fn new(inner: C, x_op: Vec<f64>, u_op: Vec<f64>, y_op: Vec<f64>) -> Self {
        let (l, ny) = (inner.horizon(), inner.ny());
        Offset {
            dx: vec![0.0; x_op.len()],
            dr: Vec::with_capacity(l * ny),
            u: Vec::new(),
            plan: Vec::new(),
            predicted: Vec::new(),
            inner,
            x_op,
            u_op,
            y_op,
        }
    }
}

pub(super) fn shifted(out: &mut Vec<f64>, v: &[f64], op: &[f64], sign: f64) {
    out.clear();
    if op.is_empty() {
        out.extend_from_slice(v);
        return;
    }
    out.extend(
        v.iter()
            .enumerate()
            .map(|(i, x)| x + sign * op[i % op.len()]),
    );
}

impl<C: Controller> Controller for Offset<C> {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn applied(&self) -> usize {
        self.inner.applied()
    }
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        recede::check::len("state x", x, self.x_op.len())?;
        for ((d, xi), o) in self.dx.iter_mut().zip(x).zip(&self.x_op) {
            *d = xi - o;
        }
        // The buffers reach their final sizes on the first call (capacity
        // l·ny, m·nu, N·nu) and are reused after that.
        shifted(&mut self.dr, reference, &self.y_op, -1.0);
        let out = self.inner.control(t, &self.dx, &self.dr, disturbance)?;
        let stats = out.stats;
        shifted(&mut self.u, out.u, &self.u_op, 1.0);
        shifted(&mut self.plan, out.plan, &self.u_op, 1.0);
        shifted(&mut self.predicted, out.predicted, &self.y_op, 1.0);
        Ok(ControlOutput {
            u: &self.u,
            plan: &self.plan,
            predicted: &self.predicted,
            stats,
        })
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn last_qp(&self) -> Option<recede::linear::QpView<'_>> {
        self.inner.last_qp()
    }
}
