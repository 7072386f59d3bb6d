//! The measuring plant and the tap through which the estimate reaches the simulator's records.

use super::*;

/// Where the measured signals of a plant come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeasurementSource {
    /// The plant's sensors ([`Plant::measure`]: the helicopter's encoders
    /// and filtered rates), in the order of the controller's outputs.
    Sensors,
    /// The plant's outputs `y = g(x, u)` ([`Plant::outputs`]), at the input
    /// applied before the measurement.
    Outputs,
}

/// A plant that hands over a selection of its outputs (or sensed signals)
/// as its measurement. The buffers are allocated once.
pub struct MeasuredPlant {
    pub(super) inner: Box<dyn Plant>,
    pub(super) source: MeasurementSource,
    pub(super) measured: Vec<usize>,
    pub(super) u: Vec<f64>,
    pub(super) buf: std::sync::Mutex<Vec<f64>>,
}

impl MeasuredPlant {
    /// Wraps `inner`; `measured` indexes its sensed signals or outputs.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if an index is beyond the plant's signals.
    pub fn new(
        inner: Box<dyn Plant>,
        source: MeasurementSource,
        measured: Vec<usize>,
    ) -> recede::Result<Self> {
        let n = match source {
            MeasurementSource::Sensors => inner.ny(),
            MeasurementSource::Outputs => inner.n_outputs(),
        };
        if let Some(&i) = measured.iter().find(|&&i| i >= n) {
            return Err(MpcError::dim("measured signal index (below)", n, i));
        }
        Ok(MeasuredPlant {
            u: vec![0.0; inner.nu()],
            buf: Mutex::new(vec![0.0; n]),
            inner,
            source,
            measured,
        })
    }
}

impl Plant for MeasuredPlant {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.measured.len()
    }
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn set_state(&mut self, x: &[f64]) {
        self.inner.set_state(x)
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        recede::check::len("plant input u", u, self.u.len())?;
        self.inner.advance(t, dt, u)?;
        self.u.copy_from_slice(u);
        Ok(())
    }
    fn measure(&self, y: &mut [f64]) {
        // The lock is only ever taken here (never held across calls): a
        // poisoned lock still holds plain numbers.
        let mut buf = self.buf.lock().unwrap_or_else(|e| e.into_inner());
        match self.source {
            MeasurementSource::Sensors => self.inner.measure(&mut buf),
            MeasurementSource::Outputs => self.inner.outputs(&self.u, &mut buf),
        }
        for (yi, &i) in y.iter_mut().zip(&self.measured) {
            *yi = buf[i];
        }
    }
    fn n_outputs(&self) -> usize {
        self.inner.n_outputs()
    }
    fn outputs(&self, u: &[f64], y: &mut [f64]) {
        self.inner.outputs(u, y)
    }
}

#[derive(Debug)]
pub(super) struct TapState {
    /// Control steps published so far.
    pub(super) count: u64,
    pub(super) values: Vec<f64>,
}

/// The estimate the controller's last step used, `[x; d]` in the plant's
/// units (the operating point added back), shared with whoever records it
/// (the CSV columns, the real-time loop's tests). Publishing copies into a
/// preallocated buffer: no allocation in the control step.
#[derive(Debug, Clone)]
pub struct EstimateTap {
    pub(super) names: Vec<String>,
    pub(super) nx: usize,
    pub(super) shared: Arc<Mutex<TapState>>,
}

impl EstimateTap {
    pub(super) fn new(names: Vec<String>, nx: usize) -> Self {
        let n = names.len();
        EstimateTap {
            names,
            nx,
            shared: Arc::new(Mutex::new(TapState {
                count: 0,
                values: vec![0.0; n],
            })),
        }
    }

    /// Column names: `<state>_hat` for the states, then `d_<input>_hat` or
    /// `d_<output>_hat` for the disturbances.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of state estimates (the first entries; the rest are disturbances).
    pub fn nx(&self) -> usize {
        self.nx
    }

    /// Copies the latest estimate into `out` (resized to the number of
    /// names) and returns how many control steps have published one (0:
    /// `out` is the initial estimate).
    pub fn read(&self, out: &mut Vec<f64>) -> u64 {
        let g = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        out.clear();
        out.extend_from_slice(&g.values);
        g.count
    }

    pub(super) fn publish(&self, values: &[f64], shift: &[f64]) {
        let mut g = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        for ((o, v), s) in g.values.iter_mut().zip(values).zip(shift) {
            *o = v + s;
        }
        g.count += 1;
    }
}

/// `Box<dyn Controller>` as a [`Controller`] (for [`OffsetFree`]).
pub(super) struct DynController(pub(super) Box<dyn Controller>);

impl Controller for DynController {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn ny(&self) -> usize {
        self.0.ny()
    }
    fn horizon(&self) -> usize {
        self.0.horizon()
    }
    fn dt(&self) -> f64 {
        self.0.dt()
    }
    fn applied(&self) -> usize {
        self.0.applied()
    }
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        self.0.control(t, x, reference, disturbance)
    }
    fn reset(&mut self) {
        self.0.reset()
    }
    fn last_qp(&self) -> Option<recede::linear::QpView<'_>> {
        self.0.last_qp()
    }
}

/// [`OffsetFree`] that publishes the estimate each step used to a tap.
pub(super) struct Tapped<C: Controller, E: Estimator> {
    pub(super) inner: OffsetFree<C, E>,
    pub(super) tap: EstimateTap,
    /// Added to the published estimate (the operating point of a filter in
    /// deviations; zero for the disturbances).
    pub(super) shift: Vec<f64>,
    pub(super) u: Vec<f64>,
    pub(super) plan: Vec<f64>,
    pub(super) predicted: Vec<f64>,
}

impl<C: Controller, E: Estimator> Tapped<C, E> {
    pub(super) fn new(inner: OffsetFree<C, E>, tap: EstimateTap, shift: Vec<f64>) -> Self {
        let (l, ny, nu, n) = (inner.horizon(), inner.ny(), inner.nu(), inner.applied());
        Tapped {
            u: Vec::with_capacity(n * nu),
            plan: Vec::with_capacity(l * nu),
            predicted: Vec::with_capacity(l * ny),
            inner,
            tap,
            shift,
        }
    }
}

impl<C: Controller, E: Estimator> Controller for Tapped<C, E> {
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
        let stats = {
            let out = self.inner.control(t, x, reference, disturbance)?;
            // Copied so that the estimate can be read after the call; the
            // buffers reach their sizes on the first call (capacities set
            // in `new`) and are reused.
            self.u.clear();
            self.u.extend_from_slice(out.u);
            self.plan.clear();
            self.plan.extend_from_slice(out.plan);
            self.predicted.clear();
            self.predicted.extend_from_slice(out.predicted);
            out.stats
        };
        self.tap.publish(self.inner.used_estimate(), &self.shift);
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
        self.inner.controller().last_qp()
    }
}
