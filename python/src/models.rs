//! Models - Python dynamics, the built-in plants, state space, ODEs and linear models.

use super::*;

/// A model written in Python: `f(x, u, t) -> dx/dt` (and `g(x, u, t) -> y`).
pub(super) struct PyDynamics {
    pub(super) f: Py<PyAny>,
    pub(super) g: Option<Py<PyAny>>,
    pub(super) nx: usize,
    pub(super) nu: usize,
    pub(super) ny: usize,
    /// The first exception a callback raised (the model cannot return errors:
    /// the derivatives become NaN and the library stops on them).
    pub(super) error: Mutex<Option<PyErr>>,
}

impl PyDynamics {
    pub(super) fn call(&self, which: &Py<PyAny>, t: f64, x: &[f64], u: &[f64], out: &mut [f64]) {
        Python::with_gil(|py| {
            let r = (|| -> PyResult<()> {
                let v = which.call1(
                    py,
                    (PyArray1::from_slice(py, x), PyArray1::from_slice(py, u), t),
                )?;
                let v: Vec1<'_> = v.extract(py)?;
                let v = v.as_array();
                if v.len() != out.len() {
                    return Err(PyValueError::new_err(format!(
                        "the Python model returned {} values, expected {}",
                        v.len(),
                        out.len()
                    )));
                }
                for (o, x) in out.iter_mut().zip(v.iter()) {
                    *o = *x;
                }
                Ok(())
            })();
            if let Err(e) = r {
                out.fill(f64::NAN);
                if let Ok(mut slot) = self.error.lock() {
                    slot.get_or_insert(e);
                }
            }
        });
    }

    pub(super) fn take_error(&self) -> Option<PyErr> {
        self.error.lock().ok().and_then(|mut s| s.take())
    }
}

#[derive(Clone)]
pub(super) enum Dyn {
    Pendulum(Pendulum),
    Helicopter(Helicopter),
    Parafoil(Parafoil),
    Ode(OdeModel),
    Linear(StateSpace),
    Py(Arc<PyDynamics>),
}

/// `each!(d, m => native, p => python)`: one arm for the Rust models, one for a Python model.
macro_rules! each {
    ($s:expr, $m:ident => $e:expr, $p:ident => $pe:expr) => {
        match $s {
            Dyn::Pendulum($m) => $e,
            Dyn::Helicopter($m) => $e,
            Dyn::Parafoil($m) => $e,
            Dyn::Ode($m) => $e,
            Dyn::Linear($m) => $e,
            Dyn::Py($p) => $pe,
        }
    };
}

impl Dynamics for Dyn {
    fn nx(&self) -> usize {
        each!(self, m => m.nx(), p => p.nx)
    }
    fn nu(&self) -> usize {
        each!(self, m => m.nu(), p => p.nu)
    }
    fn nv(&self) -> usize {
        each!(self, m => m.nv(), _p => 0)
    }
    fn ny(&self) -> usize {
        each!(self, m => m.ny(), p => p.ny)
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        each!(self, m => m.rhs(t, x, u, v, dx), p => p.call(&p.f, t, x, u, dx))
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        each!(self, m => m.output(t, x, u, v, y), p => match &p.g {
            Some(g) => p.call(g, t, x, u, y),
            None => y.copy_from_slice(&x[..y.len()]),
        })
    }
}

impl Dyn {
    pub(super) fn py_error(&self) -> Option<PyErr> {
        match self {
            Dyn::Py(p) => p.take_error(),
            _ => None,
        }
    }
}

/// Turns a library error into a Python one; a Python model's exception
/// (the cause of the NaN the library stopped on) comes first.
pub(super) fn model_err(d: &Dyn, e: impl Display) -> PyErr {
    match d.py_error() {
        Some(pe) => {
            let outer = err(format!("{e} (the Python model raised an exception)"));
            Python::with_gil(|py| outer.set_cause(py, Some(pe)));
            outer
        }
        None => err(e),
    }
}

/// A nonlinear model `dx/dt = f(x, u, t)`, `y = g(x, u, t)`.
#[pyclass(name = "Model", module = "recede._native", frozen)]
pub(super) struct PyModel {
    pub(super) inner: Dyn,
    pub(super) kind: &'static str,
}

#[pymethods]
impl PyModel {
    /// The inverted pendulum on a cart (Appendix A): x = [x, xdot, theta, thetadot], u = force (lbf).
    #[staticmethod]
    #[pyo3(signature = (**params))]
    pub(super) fn pendulum(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: PendulumParams = self::params("pendulum", params)?;
        Ok(PyModel {
            inner: Dyn::Pendulum(Pendulum::new(p).map_err(err)?),
            kind: "pendulum",
        })
    }

    /// The Quanser 3DOF helicopter (docs/models.md §2): u = thrusts (N).
    #[staticmethod]
    #[pyo3(signature = (**params))]
    pub(super) fn helicopter(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: HelicopterParams = self::params("helicopter", params)?;
        Ok(PyModel {
            inner: Dyn::Helicopter(Helicopter::new(p).map_err(err)?),
            kind: "helicopter",
        })
    }

    /// The parafoil in calm air (docs/models.md §3): u = delta|delta|.
    #[staticmethod]
    #[pyo3(signature = (**params))]
    pub(super) fn parafoil(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: ParafoilParams = self::params("parafoil", params)?;
        Ok(PyModel {
            inner: Dyn::Parafoil(Parafoil::new(p).map_err(err)?),
            kind: "parafoil",
        })
    }

    /// A model from expressions (as `kind = "ode"` in scenario files).
    #[staticmethod]
    #[pyo3(signature = (states, rhs, inputs = Vec::new(), params = BTreeMap::new(), outputs = None))]
    pub(super) fn ode(
        states: Vec<String>,
        rhs: Vec<String>,
        inputs: Vec<String>,
        params: BTreeMap<String, f64>,
        outputs: Option<Vec<String>>,
    ) -> PyResult<Self> {
        let spec = OdeSpec {
            states,
            inputs,
            params,
            rhs,
            outputs,
        };
        Ok(PyModel {
            inner: Dyn::Ode(OdeModel::new(&spec).map_err(err)?),
            kind: "ode",
        })
    }

    /// A linear model as a nonlinear one (continuous: `dx/dt = A x + B u`).
    #[staticmethod]
    pub(super) fn state_space(model: &PyLinearModel) -> Self {
        PyModel {
            inner: Dyn::Linear(StateSpace::new(model.inner.clone())),
            kind: "state_space",
        }
    }

    /// A model written in Python: `f(x, u, t)` returns dx/dt (nx values) and
    /// the optional `g(x, u, t)` the ny outputs (default: y = x).
    ///
    /// Cost: every evaluation takes the GIL, wraps x and u in new numpy
    /// arrays, calls Python and converts the result back, a few microseconds
    /// against tens of nanoseconds for a model in Rust; nonlinear MPC with a
    /// Python model runs its trajectories on the calling thread (no rayon).
    #[staticmethod]
    #[pyo3(signature = (f, nx, nu, ny = None, g = None))]
    pub(super) fn python(
        f: Py<PyAny>,
        nx: usize,
        nu: usize,
        ny: Option<usize>,
        g: Option<Py<PyAny>>,
    ) -> PyResult<Self> {
        if nx == 0 {
            return Err(err("a Python model needs nx >= 1"));
        }
        let ny = ny.unwrap_or(nx);
        if g.is_none() && ny > nx {
            return Err(err(format!(
                "without g the outputs are the first ny states: ny = {ny} > nx = {nx}"
            )));
        }
        Ok(PyModel {
            inner: Dyn::Py(Arc::new(PyDynamics {
                f,
                g,
                nx,
                nu,
                ny,
                error: Mutex::new(None),
            })),
            kind: "python",
        })
    }

    /// `"pendulum"`, `"helicopter"`, `"parafoil"`, `"ode"`, `"state_space"` or `"python"`.
    #[getter]
    pub(super) fn kind(&self) -> &'static str {
        self.kind
    }
    #[getter]
    pub(super) fn nx(&self) -> usize {
        self.inner.nx()
    }
    #[getter]
    pub(super) fn nu(&self) -> usize {
        self.inner.nu()
    }
    #[getter]
    pub(super) fn ny(&self) -> usize {
        self.inner.ny()
    }

    /// dx/dt at (x, u, t).
    #[pyo3(signature = (x, u, t = 0.0))]
    pub(super) fn rhs<'py>(
        &self,
        py: Python<'py>,
        x: Vec1<'py>,
        u: Vec1<'py>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x, u) = (to_vec(&x), to_vec(&u));
        self.check(&x, &u)?;
        let mut dx = vec![0.0; self.inner.nx()];
        self.inner.rhs(t, &x, &u, &[], &mut dx);
        if let Some(e) = self.inner.py_error() {
            return Err(e);
        }
        Ok(PyArray1::from_vec(py, dx))
    }

    /// y = g(x, u, t).
    #[pyo3(signature = (x, u, t = 0.0))]
    pub(super) fn output<'py>(
        &self,
        py: Python<'py>,
        x: Vec1<'py>,
        u: Vec1<'py>,
        t: f64,
    ) -> PyResult<Bound<'py, PyArray1<f64>>> {
        let (x, u) = (to_vec(&x), to_vec(&u));
        self.check(&x, &u)?;
        let mut y = vec![0.0; self.inner.ny()];
        self.inner.output(t, &x, &u, &[], &mut y);
        if let Some(e) = self.inner.py_error() {
            return Err(e);
        }
        Ok(PyArray1::from_vec(py, y))
    }

    /// The continuous linearisation at (x, u) by numerical Jacobians.
    #[pyo3(signature = (x, u, t = 0.0))]
    pub(super) fn linearize(&self, x: Vec1<'_>, u: Vec1<'_>, t: f64) -> PyResult<PyLinearModel> {
        let (x, u) = (to_vec(&x), to_vec(&u));
        let m = linearize(&self.inner, t, &x, &u, &[], LinearizeSettings::default())
            .map_err(|e| model_err(&self.inner, e))?;
        Ok(PyLinearModel { inner: m })
    }

    /// The model's analytic linearisation: the pendulum upright (A.17), the
    /// helicopter at hover, the parafoil's yaw-rate model.
    pub(super) fn analytic_linear(&self) -> PyResult<PyLinearModel> {
        let m = match &self.inner {
            Dyn::Pendulum(p) => p.linear_upright(),
            Dyn::Helicopter(h) => {
                let (a, b) = h.hover_jacobian();
                LinearModel::continuous(a, b, DMatrix::identity(6, 6), DMatrix::zeros(6, 2))
            }
            Dyn::Parafoil(p) => p.yaw_rate_model(),
            _ => {
                return Err(err(format!(
                    "a {} model has no analytic linearisation: use linearize(x, u)",
                    self.kind
                )))
            }
        }
        .map_err(err)?;
        Ok(PyLinearModel { inner: m })
    }

    pub(super) fn __repr__(&self) -> String {
        format!(
            "Model.{}(nx={}, nu={}, ny={})",
            self.kind,
            self.inner.nx(),
            self.inner.nu(),
            self.inner.ny()
        )
    }
}

impl PyModel {
    pub(super) fn check(&self, x: &[f64], u: &[f64]) -> PyResult<()> {
        recede::check::len("state x", x, self.inner.nx()).map_err(err)?;
        recede::check::len("input u", u, self.inner.nu()).map_err(err)
    }
}

/// A linear model `x' = A x + B u`, `y = C x + D u` (continuous, or discrete with `dt`).
#[pyclass(name = "LinearModel", module = "recede._native", frozen)]
#[derive(Clone)]
pub(super) struct PyLinearModel {
    pub(super) inner: LinearModel,
}

#[pymethods]
impl PyLinearModel {
    /// `C` defaults to the identity, `D` to zero; `dt` makes the model discrete.
    #[new]
    #[pyo3(signature = (a, b, c = None, d = None, dt = None))]
    pub(super) fn new(
        a: Mat2<'_>,
        b: Mat2<'_>,
        c: Option<Mat2<'_>>,
        d: Option<Mat2<'_>>,
        dt: Option<f64>,
    ) -> PyResult<Self> {
        let a = to_dmatrix(&a);
        let b = to_dmatrix(&b);
        let c = c
            .as_ref()
            .map_or_else(|| DMatrix::identity(a.nrows(), a.ncols()), to_dmatrix);
        let d = d
            .as_ref()
            .map_or_else(|| DMatrix::zeros(c.nrows(), b.ncols()), to_dmatrix);
        let inner = match dt {
            None => LinearModel::continuous(a, b, c, d),
            Some(dt) => LinearModel::discrete(a, b, c, d, dt),
        }
        .map_err(err)?;
        Ok(PyLinearModel { inner })
    }

    /// The zero-order-hold discretisation at sample time `dt` (3.51-3.57).
    pub(super) fn zoh(&self, dt: f64) -> PyResult<Self> {
        Ok(PyLinearModel {
            inner: self.inner.zoh(dt).map_err(err)?,
        })
    }

    /// The forward-Euler discretisation at sample time `dt`.
    pub(super) fn euler(&self, dt: f64) -> PyResult<Self> {
        Ok(PyLinearModel {
            inner: self.inner.euler(dt).map_err(err)?,
        })
    }

    #[getter]
    pub(super) fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.a)
    }
    #[getter]
    pub(super) fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.b)
    }
    #[getter]
    pub(super) fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.c)
    }
    #[getter]
    pub(super) fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.d)
    }
    /// Sample time (s), `None` for a continuous model.
    #[getter]
    pub(super) fn dt(&self) -> Option<f64> {
        self.inner.dt
    }
    #[getter]
    pub(super) fn nx(&self) -> usize {
        self.inner.nx()
    }
    #[getter]
    pub(super) fn nu(&self) -> usize {
        self.inner.nu()
    }
    #[getter]
    pub(super) fn ny(&self) -> usize {
        self.inner.ny()
    }

    /// The eigenvalues of A.
    pub(super) fn poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        complex_out(py, &self.inner.a)
    }

    pub(super) fn __repr__(&self) -> String {
        format!(
            "LinearModel(nx={}, nu={}, ny={}, dt={:?})",
            self.inner.nx(),
            self.inner.nu(),
            self.inner.ny(),
            self.inner.dt
        )
    }
}
