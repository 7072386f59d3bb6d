//! LinearMpc and NonlinearMpc classes with their keyword settings.

use super::*;

/// A weight: a scalar (times I), a diagonal, or a full matrix.
#[derive(Deserialize)]
#[serde(untagged)]
pub(super) enum Weight {
    Scalar(f64),
    Diagonal(Vec<f64>),
    Full(Vec<Vec<f64>>),
}

impl Weight {
    pub(super) fn matrix(&self, n: usize, name: &str) -> PyResult<DMatrix<f64>> {
        Ok(match self {
            Weight::Scalar(s) => DMatrix::identity(n, n) * *s,
            Weight::Diagonal(d) => {
                DMatrix::from_diagonal(&recede::nalgebra::DVector::from_vec(d.clone()))
            }
            Weight::Full(rows) => {
                recede_plants::state_space::matrix_from_rows(name, rows).map_err(err)?
            }
        })
    }
}

/// The keyword arguments of both controllers (`deny_unknown_fields`: a
/// misspelt keyword is an error naming the known ones).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct MpcKw {
    pub(super) horizon: usize,
    pub(super) control_horizon: Option<usize>,
    pub(super) q: Option<Weight>,
    pub(super) r: Option<Weight>,
    pub(super) s: Option<Weight>,
    pub(super) q_terminal: Option<Weight>,
    pub(super) applied: Option<usize>,
    pub(super) constraints: Option<ConstraintSpec>,
    pub(super) basis: Option<BasisSpec>,
    // linear only
    pub(super) prestabilize: Option<Vec<Vec<f64>>>,
    // nonlinear only
    pub(super) dt: Option<f64>,
    pub(super) integrator: Option<IntegratorKind>,
    pub(super) substeps: Option<usize>,
    pub(super) perturbation: Option<f64>,
    pub(super) sensitivity: Option<Sensitivity>,
    pub(super) angle_outputs: Option<Vec<usize>>,
    pub(super) max_iterations: Option<usize>,
    pub(super) step_tolerance: Option<f64>,
    pub(super) parallel: Option<bool>,
}

impl MpcKw {
    pub(super) fn weights(&self, ny: usize, nu: usize) -> PyResult<Option<Weights>> {
        if self.q.is_none() && self.r.is_none() {
            return Ok(None);
        }
        let q = match &self.q {
            Some(q) => q.matrix(ny, "q")?,
            None => DMatrix::identity(ny, ny),
        };
        let r = match &self.r {
            Some(r) => r.matrix(nu, "r")?,
            None => DMatrix::identity(nu, nu),
        };
        Ok(Some(Weights {
            q,
            r,
            s: self.s.as_ref().map(|s| s.matrix(nu, "s")).transpose()?,
            q_terminal: self
                .q_terminal
                .as_ref()
                .map(|s| s.matrix(ny, "q_terminal"))
                .transpose()?,
            scale_held_control: false,
        }))
    }

    pub(super) fn refuse(&self, controller: &str, keys: &[(&str, bool)]) -> PyResult<()> {
        match keys.iter().find(|(_, given)| *given) {
            Some((k, _)) => Err(err(format!(
                "{controller}: `{k}` is not a setting of {controller}"
            ))),
            None => Ok(()),
        }
    }
}

/// A controller behind a mutex: a `#[pyclass]` must be `Sync`, the
/// controllers are `Send` only (their QP solvers). `&mut self` methods reach
/// it without locking (`get_mut`); no lock is held across a panic, so it is
/// never poisoned (and a poisoned one is used as it is).
pub(super) struct Guarded<T>(Mutex<T>);

impl<T> Guarded<T> {
    pub(super) fn new(t: T) -> Self {
        Guarded(Mutex::new(t))
    }
    pub(super) fn get(&mut self) -> &mut T {
        self.0.get_mut().unwrap_or_else(PoisonError::into_inner)
    }
    pub(super) fn read(&self) -> MutexGuard<'_, T> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Copies of the last step's plan, predictions and statistics.
#[derive(Default)]
pub(super) struct LastStep {
    pub(super) plan: Vec<f64>,
    pub(super) predicted: Vec<f64>,
    pub(super) iterations: usize,
    pub(super) status: String,
    pub(super) solve_time: f64,
}

impl LastStep {
    pub(super) fn record(&mut self, out: &recede::ControlOutput<'_>) {
        self.plan.clear();
        self.plan.extend_from_slice(out.plan);
        self.predicted.clear();
        self.predicted.extend_from_slice(out.predicted);
        self.iterations = out.stats.iterations;
        self.solve_time = out.stats.solve_time;
        self.status.clear();
        use std::fmt::Write as _;
        let _ = write!(self.status, "{:?}", out.stats.status);
    }

    pub(super) fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("iterations", self.iterations)?;
        d.set_item("status", &self.status)?;
        d.set_item("solve_time", self.solve_time)?;
        Ok(d)
    }
}

/// Linear MPC of a discrete linear model (Chapters 3 and 4).
#[pyclass(name = "LinearMpc", module = "recede._native")]
pub(super) struct PyLinearMpc {
    pub(super) mpc: Guarded<LinearMpc>,
    pub(super) last: LastStep,
    pub(super) u: Vec<f64>,
}

#[pymethods]
impl PyLinearMpc {
    /// Settings as keywords: horizon, control_horizon, q, r, s, q_terminal,
    /// applied, constraints (dict), basis (dict), prestabilize (K, nu x nx).
    #[new]
    #[pyo3(signature = (model, **settings))]
    pub(super) fn new(
        model: &PyLinearModel,
        settings: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<Self> {
        let kw: MpcKw = from_value("LinearMpc", kwargs_value(settings)?)?;
        kw.refuse(
            "LinearMpc",
            &[
                ("dt", kw.dt.is_some()),
                ("integrator", kw.integrator.is_some()),
                ("substeps", kw.substeps.is_some()),
                ("perturbation", kw.perturbation.is_some()),
                ("sensitivity", kw.sensitivity.is_some()),
                ("angle_outputs", kw.angle_outputs.is_some()),
                ("max_iterations", kw.max_iterations.is_some()),
                ("step_tolerance", kw.step_tolerance.is_some()),
                ("parallel", kw.parallel.is_some()),
            ],
        )?;
        let m = &model.inner;
        let mut s = LinearMpcSettings {
            horizon: kw.horizon,
            control_horizon: kw.control_horizon.unwrap_or(kw.horizon),
            weights: kw.weights(m.ny(), m.nu())?,
            ..LinearMpcSettings::default()
        };
        if let Some(a) = kw.applied {
            s.applied = a;
        }
        s.constraints = kw.constraints.as_ref().map(|c| c.build(&[], &[]));
        s.basis = kw.basis.clone();
        s.prestabilize = kw
            .prestabilize
            .as_ref()
            .map(|k| recede_plants::state_space::matrix_from_rows("prestabilize", k))
            .transpose()
            .map_err(err)?;
        let mpc = LinearMpc::new(m.clone(), s).map_err(err)?;
        let nu = mpc.nu() * mpc.applied();
        Ok(PyLinearMpc {
            mpc: Guarded::new(mpc),
            last: LastStep::default(),
            u: vec![0.0; nu],
        })
    }

    /// One control step: the controls to apply (N·nu values) for state `x`,
    /// the reference (ny values held, or l·ny stacked) and the measured
    /// disturbance preview (l·nv, or empty).
    #[pyo3(signature = (x, reference, disturbance = None, t = 0.0))]
    pub(super) fn control<'py>(
        &mut self,
        py: Python<'py>,
        x: Vec1<'py>,
        reference: Vec1<'py>,
        disturbance: Option<Vec1<'py>>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (xa, ra) = (x.as_array(), reference.as_array());
        let d = disturbance.as_ref().map(|d| d.as_array());
        let (xs, rs) = (
            xa.as_slice().ok_or_else(|| err("x is not contiguous"))?,
            ra.as_slice()
                .ok_or_else(|| err("reference is not contiguous"))?,
        );
        let ds = match &d {
            Some(d) => d
                .as_slice()
                .ok_or_else(|| err("disturbance is not contiguous"))?,
            None => &[],
        };
        let out = self.mpc.get().control(t, xs, rs, ds).map_err(err)?;
        self.u.clear();
        self.u.extend_from_slice(out.u);
        self.last.record(&out);
        Ok(PyArray1::from_slice(py, &self.u))
    }

    /// Forgets the previous control, the warm start and the shifted plan.
    pub(super) fn reset(&mut self) {
        self.mpc.get().reset();
    }

    /// The optimal control history of the last step (m·nu, time-major).
    #[getter]
    pub(super) fn plan<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.plan)
    }
    /// The predicted outputs of the last step (l·ny, time-major).
    #[getter]
    pub(super) fn predicted<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.predicted)
    }
    /// `{"iterations", "status", "solve_time"}` of the last step.
    #[getter]
    pub(super) fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.last.stats(py)
    }

    /// The gain K of U* = K E (3.62), m·nu x l·ny.
    pub(super) fn gain<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(matrix_out(py, &self.mpc.read().gain().map_err(err)?))
    }
    /// K0, the first nu rows of the gain (3.63).
    pub(super) fn k0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(matrix_out(py, &self.mpc.read().k0().map_err(err)?))
    }
    /// The equivalent state feedback K with u = -K x for a zero reference (3.64).
    pub(super) fn state_feedback<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.mpc.read().state_feedback())
    }
    #[getter]
    pub(super) fn nx(&self) -> usize {
        self.mpc.read().nx()
    }
    #[getter]
    pub(super) fn nu(&self) -> usize {
        self.mpc.read().nu()
    }
    #[getter]
    pub(super) fn ny(&self) -> usize {
        self.mpc.read().ny()
    }
    #[getter]
    pub(super) fn horizon(&self) -> usize {
        self.mpc.read().horizon()
    }
    #[getter]
    pub(super) fn dt(&self) -> f64 {
        self.mpc.read().dt()
    }
}

/// Nonlinear MPC by numerical linearisation about a nominal trajectory (Chapter 7).
#[pyclass(name = "NonlinearMpc", module = "recede._native")]
pub(super) struct PyNonlinearMpc {
    pub(super) mpc: Guarded<NonlinearMpc<Dyn>>,
    pub(super) model: Dyn,
    pub(super) last: LastStep,
    pub(super) u: Vec<f64>,
}

#[pymethods]
impl PyNonlinearMpc {
    /// Settings as keywords: dt, horizon, control_horizon, q, r, s,
    /// q_terminal, applied, constraints, basis, integrator ("euler", "rk4",
    /// "pc4", ...), substeps, perturbation, sensitivity ("forward",
    /// "central"), angle_outputs, max_iterations, step_tolerance, parallel.
    #[new]
    #[pyo3(signature = (model, **settings))]
    pub(super) fn new(model: &PyModel, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let kw: MpcKw = from_value("NonlinearMpc", kwargs_value(settings)?)?;
        kw.refuse(
            "NonlinearMpc",
            &[("prestabilize", kw.prestabilize.is_some())],
        )?;
        let d = model.inner.clone();
        let dt = kw
            .dt
            .ok_or_else(|| err("NonlinearMpc: the sample time `dt` is required"))?;
        let mut s = NonlinearMpcSettings {
            dt,
            horizon: kw.horizon,
            control_horizon: kw.control_horizon.unwrap_or(kw.horizon),
            weights: kw.weights(d.ny(), d.nu())?,
            ..NonlinearMpcSettings::default()
        };
        if let Some(a) = kw.applied {
            s.applied = a;
        }
        if let Some(i) = kw.integrator {
            s.integrator = i;
        }
        if let Some(n) = kw.substeps {
            s.substeps = n;
        }
        if let Some(p) = kw.perturbation {
            s.perturbation = p;
        }
        if let Some(v) = kw.sensitivity {
            s.sensitivity = v;
        }
        if let Some(a) = kw.angle_outputs.clone() {
            s.angle_outputs = a;
        }
        s.iterations = Iterations {
            max_iterations: kw.max_iterations.unwrap_or(s.iterations.max_iterations),
            step_tolerance: kw.step_tolerance.unwrap_or(s.iterations.step_tolerance),
            ..s.iterations
        };
        s.basis = kw.basis.clone();
        s.constraints = kw.constraints.as_ref().map(|c| c.build(&[], &[]));
        s.parallel = match (kw.parallel, &d) {
            // A Python model evaluates under the GIL: one thread.
            (_, Dyn::Py(_)) | (Some(false), _) => Parallelism::Sequential,
            (Some(true), _) => Parallelism::Parallel,
            (None, _) => s.parallel,
        };
        let mpc = NonlinearMpc::new(d.clone(), s).map_err(|e| model_err(&d, e))?;
        let nu = mpc.nu() * mpc.applied();
        Ok(PyNonlinearMpc {
            mpc: Guarded::new(mpc),
            model: d,
            last: LastStep::default(),
            u: vec![0.0; nu],
        })
    }

    /// One control step (as LinearMpc.control); runs with the GIL released.
    #[pyo3(signature = (x, reference, disturbance = None, t = 0.0))]
    pub(super) fn control<'py>(
        &mut self,
        py: Python<'py>,
        x: Vec1<'py>,
        reference: Vec1<'py>,
        disturbance: Option<Vec1<'py>>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x, r) = (to_vec(&x), to_vec(&reference));
        let d = disturbance.as_ref().map(to_vec).unwrap_or_default();
        let (mpc, last, u) = (self.mpc.get(), &mut self.last, &mut self.u);
        let res = py.allow_threads(|| {
            mpc.control(t, &x, &r, &d).map(|out| {
                u.clear();
                u.extend_from_slice(out.u);
                last.record(&out);
            })
        });
        res.map_err(|e| model_err(&self.model, e))?;
        if let Some(e) = self.model.py_error() {
            return Err(e);
        }
        Ok(PyArray1::from_slice(py, &self.u))
    }

    /// Forgets the previous control and the nominal trajectory.
    pub(super) fn reset(&mut self) {
        self.mpc.get().reset();
    }
    #[getter]
    pub(super) fn plan<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.plan)
    }
    #[getter]
    pub(super) fn predicted<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.predicted)
    }
    #[getter]
    pub(super) fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.last.stats(py)
    }
    #[getter]
    pub(super) fn nx(&self) -> usize {
        self.mpc.read().nx()
    }
    #[getter]
    pub(super) fn nu(&self) -> usize {
        self.mpc.read().nu()
    }
    #[getter]
    pub(super) fn ny(&self) -> usize {
        self.mpc.read().ny()
    }
    #[getter]
    pub(super) fn horizon(&self) -> usize {
        self.mpc.read().horizon()
    }
    #[getter]
    pub(super) fn dt(&self) -> f64 {
        self.mpc.read().dt()
    }
}
