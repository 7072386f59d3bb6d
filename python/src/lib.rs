//! `recede._native`: the Python bindings of recede (PyO3).
//!
//! Matrices and vectors cross as numpy arrays (anything `numpy.asarray`
//! takes is accepted); settings cross as keyword arguments, checked by the
//! same serde types as scenario files (an unknown or misspelt keyword is an
//! error naming the known ones). Every error of the library becomes a
//! [`RecedeError`] (a `ValueError`) with the library's message. Long work
//! (nonlinear steps, closed loops, scenarios, drop studies, the thesis
//! reproduction) runs with the GIL released.
//!
//! The Python package `recede` (`python/recede/__init__.py`) re-exports
//! this module; its stubs are `python/recede/_native.pyi`.

use numpy::ndarray::Array2;
use numpy::{AllowTypeChange, IntoPyArray, PyArray1, PyArray2, PyArrayLike1, PyArrayLike2};
use pyo3::create_exception;
use pyo3::exceptions::{PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use recede::analysis::{self, FreqGrid, SisoDiscrete};
use recede::basis::BasisSpec;
use recede::integrate::IntegratorKind;
use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
use recede::model::{linearize, LinearizeSettings};
use recede::nalgebra::DMatrix;
use recede::nonlinear::{Iterations, NonlinearMpc, NonlinearMpcSettings, Parallelism, Sensitivity};
use recede::{Controller, Dynamics, LinearModel};
use recede_plants::helicopter::{Helicopter, HelicopterParams};
use recede_plants::ode::{OdeModel, OdeSpec};
use recede_plants::parafoil::{Parafoil, ParafoilParams};
use recede_plants::pendulum::{Pendulum, PendulumParams};
use recede_plants::state_space::StateSpace;
use recede_sim::parafoil::outputs::write_run_outputs;
use recede_sim::parafoil::shard::{merge, run_shard, Shard, ShardOutput};
use recede_sim::parafoil::study::{summarise, Study, StudySpec, SummaryRow};
use recede_sim::plant::{LinearPlant, Plant, SimulatedPlant};
use recede_sim::scenario::controller::ConstraintSpec;
use recede_sim::scenario::Scenario;
use recede_sim::sim::{simulate as sim_run, Reference, SimResult};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Display;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard, PoisonError};

create_exception!(
    _native,
    RecedeError,
    PyValueError,
    "An error of the recede library (bad settings, shapes, failed solves); the message is the library's."
);

fn err(e: impl Display) -> PyErr {
    RecedeError::new_err(e.to_string())
}

// ---------------------------------------------------------------- arrays

type Vec1<'py> = PyArrayLike1<'py, f64, AllowTypeChange>;
type Mat2<'py> = PyArrayLike2<'py, f64, AllowTypeChange>;
/// `(K, P)` of an LQR.
type MatrixPair<'py> = (Bound<'py, PyArray2<f64>>, Bound<'py, PyArray2<f64>>);

fn to_dmatrix(a: &Mat2<'_>) -> DMatrix<f64> {
    let v = a.as_array();
    DMatrix::from_fn(v.nrows(), v.ncols(), |i, j| v[[i, j]])
}

fn to_vec(a: &Vec1<'_>) -> Vec<f64> {
    a.as_array().iter().copied().collect()
}

fn matrix_out<'py>(py: Python<'py>, m: &DMatrix<f64>) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((m.nrows(), m.ncols()), |(i, j)| m[(i, j)]).into_pyarray(py)
}

fn rows_out<'py>(py: Python<'py>, rows: &[Vec<f64>], width: usize) -> Bound<'py, PyArray2<f64>> {
    Array2::from_shape_fn((rows.len(), width), |(i, j)| {
        rows[i].get(j).copied().unwrap_or(f64::NAN)
    })
    .into_pyarray(py)
}

/// A Python value as TOML data (TOML, unlike JSON, has `inf` and `nan`):
/// dicts, lists, tuples, numpy arrays and scalars, numbers, booleans and
/// strings; `None` leaves a key out (the setting's default).
fn to_toml(obj: &Bound<'_, PyAny>, at: &str) -> PyResult<Option<toml::Value>> {
    use pyo3::types::{PyBool, PyFloat, PyInt, PyString, PyTuple};
    if obj.is_none() {
        return Ok(None);
    }
    if obj.is_instance_of::<PyBool>() {
        return Ok(Some(toml::Value::Boolean(obj.extract()?)));
    }
    if obj.is_instance_of::<PyInt>() {
        return Ok(Some(toml::Value::Integer(
            obj.extract()
                .map_err(|_| err(format!("{at}: integer out of range")))?,
        )));
    }
    if obj.is_instance_of::<PyFloat>() {
        return Ok(Some(toml::Value::Float(obj.extract()?)));
    }
    if obj.is_instance_of::<PyString>() {
        return Ok(Some(toml::Value::String(obj.extract()?)));
    }
    if let Ok(d) = obj.downcast::<PyDict>() {
        let mut t = toml::map::Map::new();
        for (k, v) in d.iter() {
            let k: String = k
                .extract()
                .map_err(|_| PyTypeError::new_err(format!("{at}: keys must be strings")))?;
            if let Some(v) = to_toml(&v, &format!("{at}.{k}"))? {
                t.insert(k, v);
            }
        }
        return Ok(Some(toml::Value::Table(t)));
    }
    if obj.is_instance_of::<PyList>() || obj.is_instance_of::<PyTuple>() {
        let mut v = Vec::new();
        for (i, e) in obj.try_iter()?.enumerate() {
            match to_toml(&e?, &format!("{at}[{i}]"))? {
                Some(x) => v.push(x),
                None => return Err(err(format!("{at}[{i}]: None in a list"))),
            }
        }
        return Ok(Some(toml::Value::Array(v)));
    }
    if obj.hasattr("tolist")? {
        return to_toml(&obj.call_method0("tolist")?, at);
    }
    Err(PyTypeError::new_err(format!(
        "{at}: a {} is not a number, string, list, dict or array",
        obj.get_type().name()?
    )))
}

/// Keyword arguments as a TOML table.
fn kwargs_value(kwargs: Option<&Bound<'_, PyDict>>) -> PyResult<toml::Value> {
    match kwargs {
        None => Ok(toml::Value::Table(toml::map::Map::new())),
        Some(k) => Ok(to_toml(k.as_any(), "settings")?
            .unwrap_or_else(|| toml::Value::Table(toml::map::Map::new()))),
    }
}

fn from_value<T: DeserializeOwned>(what: &str, v: toml::Value) -> PyResult<T> {
    v.try_into().map_err(|e| err(format!("{what}: {e}")))
}

/// Parameters: the defaults overlaid with the keywords; an unknown keyword
/// is an error naming the known ones.
fn params<T: Serialize + DeserializeOwned + Default>(
    what: &str,
    kwargs: Option<&Bound<'_, PyDict>>,
) -> PyResult<T> {
    let mut base = toml::Value::try_from(T::default()).map_err(err)?;
    let given = kwargs_value(kwargs)?;
    if let (toml::Value::Table(m), toml::Value::Table(g)) = (&mut base, given) {
        for (k, v) in g {
            if !m.contains_key(&k) {
                let known: Vec<&str> = m.keys().map(String::as_str).collect();
                return Err(err(format!(
                    "{what}: unknown parameter `{k}`, expected one of {}",
                    known.join(", ")
                )));
            }
            m.insert(k, v);
        }
    }
    from_value(what, base)
}

// ---------------------------------------------------------------- models

/// A model written in Python: `f(x, u, t) -> dx/dt` (and `g(x, u, t) -> y`).
struct PyDynamics {
    f: Py<PyAny>,
    g: Option<Py<PyAny>>,
    nx: usize,
    nu: usize,
    ny: usize,
    /// The first exception a callback raised (the model cannot return errors:
    /// the derivatives become NaN and the library stops on them).
    error: Mutex<Option<PyErr>>,
}

impl PyDynamics {
    fn call(&self, which: &Py<PyAny>, t: f64, x: &[f64], u: &[f64], out: &mut [f64]) {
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

    fn take_error(&self) -> Option<PyErr> {
        self.error.lock().ok().and_then(|mut s| s.take())
    }
}

#[derive(Clone)]
enum Dyn {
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
    fn py_error(&self) -> Option<PyErr> {
        match self {
            Dyn::Py(p) => p.take_error(),
            _ => None,
        }
    }
}

/// Turns a library error into a Python one; a Python model's exception
/// (the cause of the NaN the library stopped on) comes first.
fn model_err(d: &Dyn, e: impl Display) -> PyErr {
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
struct PyModel {
    inner: Dyn,
    kind: &'static str,
}

#[pymethods]
impl PyModel {
    /// The inverted pendulum on a cart (Appendix A): x = [x, xdot, theta, thetadot], u = force (lbf).
    #[staticmethod]
    #[pyo3(signature = (**params))]
    fn pendulum(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: PendulumParams = self::params("pendulum", params)?;
        Ok(PyModel {
            inner: Dyn::Pendulum(Pendulum::new(p).map_err(err)?),
            kind: "pendulum",
        })
    }

    /// The Quanser 3DOF helicopter (docs/models.md §2): u = thrusts (N).
    #[staticmethod]
    #[pyo3(signature = (**params))]
    fn helicopter(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: HelicopterParams = self::params("helicopter", params)?;
        Ok(PyModel {
            inner: Dyn::Helicopter(Helicopter::new(p).map_err(err)?),
            kind: "helicopter",
        })
    }

    /// The parafoil in calm air (docs/models.md §3): u = delta|delta|.
    #[staticmethod]
    #[pyo3(signature = (**params))]
    fn parafoil(params: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
        let p: ParafoilParams = self::params("parafoil", params)?;
        Ok(PyModel {
            inner: Dyn::Parafoil(Parafoil::new(p).map_err(err)?),
            kind: "parafoil",
        })
    }

    /// A model from expressions (as `kind = "ode"` in scenario files).
    #[staticmethod]
    #[pyo3(signature = (states, rhs, inputs = Vec::new(), params = BTreeMap::new(), outputs = None))]
    fn ode(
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
    fn state_space(model: &PyLinearModel) -> Self {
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
    fn python(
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
    fn kind(&self) -> &'static str {
        self.kind
    }
    #[getter]
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    #[getter]
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    #[getter]
    fn ny(&self) -> usize {
        self.inner.ny()
    }

    /// dx/dt at (x, u, t).
    #[pyo3(signature = (x, u, t = 0.0))]
    fn rhs<'py>(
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
    fn output<'py>(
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
    fn linearize(&self, x: Vec1<'_>, u: Vec1<'_>, t: f64) -> PyResult<PyLinearModel> {
        let (x, u) = (to_vec(&x), to_vec(&u));
        let m = linearize(&self.inner, t, &x, &u, &[], LinearizeSettings::default())
            .map_err(|e| model_err(&self.inner, e))?;
        Ok(PyLinearModel { inner: m })
    }

    /// The model's analytic linearisation: the pendulum upright (A.17), the
    /// helicopter at hover, the parafoil's yaw-rate model.
    fn analytic_linear(&self) -> PyResult<PyLinearModel> {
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

    fn __repr__(&self) -> String {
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
    fn check(&self, x: &[f64], u: &[f64]) -> PyResult<()> {
        recede::check::len("state x", x, self.inner.nx()).map_err(err)?;
        recede::check::len("input u", u, self.inner.nu()).map_err(err)
    }
}

/// A linear model `x' = A x + B u`, `y = C x + D u` (continuous, or discrete with `dt`).
#[pyclass(name = "LinearModel", module = "recede._native", frozen)]
#[derive(Clone)]
struct PyLinearModel {
    inner: LinearModel,
}

#[pymethods]
impl PyLinearModel {
    /// `C` defaults to the identity, `D` to zero; `dt` makes the model discrete.
    #[new]
    #[pyo3(signature = (a, b, c = None, d = None, dt = None))]
    fn new(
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
    fn zoh(&self, dt: f64) -> PyResult<Self> {
        Ok(PyLinearModel {
            inner: self.inner.zoh(dt).map_err(err)?,
        })
    }

    /// The forward-Euler discretisation at sample time `dt`.
    fn euler(&self, dt: f64) -> PyResult<Self> {
        Ok(PyLinearModel {
            inner: self.inner.euler(dt).map_err(err)?,
        })
    }

    #[getter]
    fn a<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.a)
    }
    #[getter]
    fn b<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.b)
    }
    #[getter]
    fn c<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.c)
    }
    #[getter]
    fn d<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.inner.d)
    }
    /// Sample time (s), `None` for a continuous model.
    #[getter]
    fn dt(&self) -> Option<f64> {
        self.inner.dt
    }
    #[getter]
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    #[getter]
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    #[getter]
    fn ny(&self) -> usize {
        self.inner.ny()
    }

    /// The eigenvalues of A.
    fn poles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        complex_out(py, &self.inner.a)
    }

    fn __repr__(&self) -> String {
        format!(
            "LinearModel(nx={}, nu={}, ny={}, dt={:?})",
            self.inner.nx(),
            self.inner.nu(),
            self.inner.ny(),
            self.inner.dt
        )
    }
}

// ---------------------------------------------------------------- controllers

/// A weight: a scalar (times I), a diagonal, or a full matrix.
#[derive(Deserialize)]
#[serde(untagged)]
enum Weight {
    Scalar(f64),
    Diagonal(Vec<f64>),
    Full(Vec<Vec<f64>>),
}

impl Weight {
    fn matrix(&self, n: usize, name: &str) -> PyResult<DMatrix<f64>> {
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
struct MpcKw {
    horizon: usize,
    control_horizon: Option<usize>,
    q: Option<Weight>,
    r: Option<Weight>,
    s: Option<Weight>,
    q_terminal: Option<Weight>,
    applied: Option<usize>,
    constraints: Option<ConstraintSpec>,
    basis: Option<BasisSpec>,
    // linear only
    prestabilize: Option<Vec<Vec<f64>>>,
    // nonlinear only
    dt: Option<f64>,
    integrator: Option<IntegratorKind>,
    substeps: Option<usize>,
    perturbation: Option<f64>,
    sensitivity: Option<Sensitivity>,
    angle_outputs: Option<Vec<usize>>,
    max_iterations: Option<usize>,
    step_tolerance: Option<f64>,
    parallel: Option<bool>,
}

impl MpcKw {
    fn weights(&self, ny: usize, nu: usize) -> PyResult<Option<Weights>> {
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

    fn refuse(&self, controller: &str, keys: &[(&str, bool)]) -> PyResult<()> {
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
struct Guarded<T>(Mutex<T>);

impl<T> Guarded<T> {
    fn new(t: T) -> Self {
        Guarded(Mutex::new(t))
    }
    fn get(&mut self) -> &mut T {
        self.0.get_mut().unwrap_or_else(PoisonError::into_inner)
    }
    fn read(&self) -> MutexGuard<'_, T> {
        self.0.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Copies of the last step's plan, predictions and statistics.
#[derive(Default)]
struct LastStep {
    plan: Vec<f64>,
    predicted: Vec<f64>,
    iterations: usize,
    status: String,
    solve_time: f64,
}

impl LastStep {
    fn record(&mut self, out: &recede::ControlOutput<'_>) {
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

    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item("iterations", self.iterations)?;
        d.set_item("status", &self.status)?;
        d.set_item("solve_time", self.solve_time)?;
        Ok(d)
    }
}

/// Linear MPC of a discrete linear model (Chapters 3 and 4).
#[pyclass(name = "LinearMpc", module = "recede._native")]
struct PyLinearMpc {
    mpc: Guarded<LinearMpc>,
    last: LastStep,
    u: Vec<f64>,
}

#[pymethods]
impl PyLinearMpc {
    /// Settings as keywords: horizon, control_horizon, q, r, s, q_terminal,
    /// applied, constraints (dict), basis (dict), prestabilize (K, nu x nx).
    #[new]
    #[pyo3(signature = (model, **settings))]
    fn new(model: &PyLinearModel, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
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
    fn control<'py>(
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
    fn reset(&mut self) {
        self.mpc.get().reset();
    }

    /// The optimal control history of the last step (m·nu, time-major).
    #[getter]
    fn plan<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.plan)
    }
    /// The predicted outputs of the last step (l·ny, time-major).
    #[getter]
    fn predicted<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.predicted)
    }
    /// `{"iterations", "status", "solve_time"}` of the last step.
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.last.stats(py)
    }

    /// The gain K of U* = K E (3.62), m·nu x l·ny.
    fn gain<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(matrix_out(py, &self.mpc.read().gain().map_err(err)?))
    }
    /// K0, the first nu rows of the gain (3.63).
    fn k0<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        Ok(matrix_out(py, &self.mpc.read().k0().map_err(err)?))
    }
    /// The equivalent state feedback K with u = -K x for a zero reference (3.64).
    fn state_feedback<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray2<f64>> {
        matrix_out(py, &self.mpc.read().state_feedback())
    }
    #[getter]
    fn nx(&self) -> usize {
        self.mpc.read().nx()
    }
    #[getter]
    fn nu(&self) -> usize {
        self.mpc.read().nu()
    }
    #[getter]
    fn ny(&self) -> usize {
        self.mpc.read().ny()
    }
    #[getter]
    fn horizon(&self) -> usize {
        self.mpc.read().horizon()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.mpc.read().dt()
    }
}

/// Nonlinear MPC by numerical linearisation about a nominal trajectory (Chapter 7).
#[pyclass(name = "NonlinearMpc", module = "recede._native")]
struct PyNonlinearMpc {
    mpc: Guarded<NonlinearMpc<Dyn>>,
    model: Dyn,
    last: LastStep,
    u: Vec<f64>,
}

#[pymethods]
impl PyNonlinearMpc {
    /// Settings as keywords: dt, horizon, control_horizon, q, r, s,
    /// q_terminal, applied, constraints, basis, integrator ("euler", "rk4",
    /// "pc4", ...), substeps, perturbation, sensitivity ("forward",
    /// "central"), angle_outputs, max_iterations, step_tolerance, parallel.
    #[new]
    #[pyo3(signature = (model, **settings))]
    fn new(model: &PyModel, settings: Option<&Bound<'_, PyDict>>) -> PyResult<Self> {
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
    fn control<'py>(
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
    fn reset(&mut self) {
        self.mpc.get().reset();
    }
    #[getter]
    fn plan<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.plan)
    }
    #[getter]
    fn predicted<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f64>> {
        PyArray1::from_slice(py, &self.last.predicted)
    }
    #[getter]
    fn stats<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        self.last.stats(py)
    }
    #[getter]
    fn nx(&self) -> usize {
        self.mpc.read().nx()
    }
    #[getter]
    fn nu(&self) -> usize {
        self.mpc.read().nu()
    }
    #[getter]
    fn ny(&self) -> usize {
        self.mpc.read().ny()
    }
    #[getter]
    fn horizon(&self) -> usize {
        self.mpc.read().horizon()
    }
    #[getter]
    fn dt(&self) -> f64 {
        self.mpc.read().dt()
    }
}

// ---------------------------------------------------------------- simulation

/// A reference from Python: a constant array or a function of t.
enum PyReference {
    Constant(Vec<f64>),
    Function(Py<PyAny>, Mutex<Option<PyErr>>),
}

impl Reference for PyReference {
    fn at(&self, t: f64, r: &mut [f64]) {
        match self {
            PyReference::Constant(v) => r.copy_from_slice(v),
            PyReference::Function(f, e) => Python::with_gil(|py| {
                let got = f.call1(py, (t,)).and_then(|v| v.extract::<Vec<f64>>(py));
                match got {
                    Ok(v) if v.len() == r.len() => r.copy_from_slice(&v),
                    Ok(v) => {
                        r.fill(f64::NAN);
                        if let Ok(mut s) = e.lock() {
                            s.get_or_insert(PyValueError::new_err(format!(
                                "the reference function returned {} values, expected {}",
                                v.len(),
                                r.len()
                            )));
                        }
                    }
                    Err(pe) => {
                        r.fill(f64::NAN);
                        if let Ok(mut s) = e.lock() {
                            s.get_or_insert(pe);
                        }
                    }
                }
            }),
        }
    }
}

fn result_dict<'py>(py: Python<'py>, r: &SimResult) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    let width = |v: &[Vec<f64>]| v.first().map_or(0, Vec::len);
    d.set_item("t", PyArray1::from_slice(py, &r.t))?;
    d.set_item("x", rows_out(py, &r.x, width(&r.x)))?;
    d.set_item("y", rows_out(py, &r.y, width(&r.y)))?;
    d.set_item("outputs", rows_out(py, &r.outputs, width(&r.outputs)))?;
    d.set_item("u", rows_out(py, &r.u, width(&r.u)))?;
    d.set_item("reference", rows_out(py, &r.reference, width(&r.reference)))?;
    d.set_item("solve_time", PyArray1::from_slice(py, &r.solve_time))?;
    d.set_item(
        "iterations",
        PyArray1::from_vec(py, r.iterations.iter().map(|&i| i as u64).collect()),
    )?;
    d.set_item("failures", r.failures)?;
    d.set_item("interrupted", r.interrupted)?;
    Ok(d)
}

/// The closed loop of `controller` and `plant` (a LinearModel, simulated
/// exactly between samples, or a Model, by RK4 with steps of at most
/// `max_step`, default Ts/20) for `duration` seconds from `x0`; the
/// reference is a constant (ny values) or a function `t -> ny values`.
/// Runs with the GIL released.
#[pyfunction]
#[pyo3(signature = (plant, controller, x0, reference, duration, max_step = None))]
fn simulate<'py>(
    py: Python<'py>,
    plant: &Bound<'py, PyAny>,
    controller: &Bound<'py, PyAny>,
    x0: Vec1<'py>,
    reference: &Bound<'py, PyAny>,
    duration: f64,
    max_step: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let x0 = to_vec(&x0);
    let reference = if reference.is_callable() {
        PyReference::Function(reference.clone().unbind(), Mutex::new(None))
    } else {
        PyReference::Constant(to_vec(&reference.extract::<Vec1<'_>>()?))
    };
    let mut lin = controller.extract::<PyRefMut<'_, PyLinearMpc>>().ok();
    let mut nl = controller.extract::<PyRefMut<'_, PyNonlinearMpc>>().ok();
    let c: &mut dyn Controller = match (&mut lin, &mut nl) {
        (Some(l), _) => l.mpc.get(),
        (_, Some(n)) => n.mpc.get(),
        _ => {
            return Err(PyTypeError::new_err(
                "controller must be a LinearMpc or a NonlinearMpc",
            ))
        }
    };
    let ts = c.dt();
    let mut model: Option<Dyn> = None;
    let mut p: Box<dyn Plant> = if let Ok(m) = plant.extract::<PyRef<'_, PyLinearModel>>() {
        Box::new(LinearPlant::new(m.inner.clone(), &x0, ts).map_err(err)?)
    } else if let Ok(m) = plant.extract::<PyRef<'_, PyModel>>() {
        model = Some(m.inner.clone());
        Box::new(
            SimulatedPlant::new(m.inner.clone(), &x0, max_step.unwrap_or(ts / 20.0))
                .map_err(err)?,
        )
    } else {
        return Err(PyTypeError::new_err(
            "plant must be a LinearModel or a Model",
        ));
    };
    let run = py.allow_threads(|| sim_run(p.as_mut(), c, &reference, duration));
    if let PyReference::Function(_, e) = &reference {
        if let Some(pe) = e.lock().ok().and_then(|mut s| s.take()) {
            return Err(pe);
        }
    }
    let run = match (run, &model) {
        (Ok(r), _) => r,
        (Err(e), Some(m)) => return Err(model_err(m, e)),
        (Err(e), None) => return Err(err(e)),
    };
    result_dict(py, &run)
}

/// Runs `n` control steps of a LinearMpc at (x, reference) inside Rust and
/// returns the mean wall time of one (s): the Rust side of the
/// Python-over-Rust overhead of `LinearMpc.control`.
#[pyfunction]
fn time_control(
    mut controller: PyRefMut<'_, PyLinearMpc>,
    x: Vec1<'_>,
    reference: Vec1<'_>,
    n: usize,
) -> PyResult<f64> {
    let (x, r) = (to_vec(&x), to_vec(&reference));
    if n == 0 {
        return Err(err("time_control: n must be at least 1"));
    }
    let mpc = controller.mpc.get();
    let clock = std::time::Instant::now();
    for _ in 0..n {
        mpc.control(0.0, &x, &r, &[]).map_err(err)?;
    }
    Ok(clock.elapsed().as_secs_f64() / n as f64)
}

// ---------------------------------------------------------------- analysis

/// The eigenvalues of a square matrix (complex array).
#[pyfunction]
fn poles<'py>(py: Python<'py>, a: Mat2<'py>) -> PyResult<Bound<'py, PyAny>> {
    complex_out(py, &to_dmatrix(&a))
}

fn complex_out<'py>(py: Python<'py>, a: &DMatrix<f64>) -> PyResult<Bound<'py, PyAny>> {
    let p = analysis::poles(a).map_err(err)?;
    let v: Vec<numpy::Complex64> = p
        .iter()
        .map(|c| numpy::Complex64::new(c.re, c.im))
        .collect();
    Ok(PyArray1::from_vec(py, v).into_any())
}

/// Discrete LQR (MATLAB `dlqr` convention): `(K, P)` with u = -K x.
#[pyfunction]
fn dlqr<'py>(
    py: Python<'py>,
    a: Mat2<'py>,
    b: Mat2<'py>,
    q: Mat2<'py>,
    r: Mat2<'py>,
) -> PyResult<MatrixPair<'py>> {
    let l = analysis::dlqr(
        &to_dmatrix(&a),
        &to_dmatrix(&b),
        &to_dmatrix(&q),
        &to_dmatrix(&r),
    )
    .map_err(err)?;
    Ok((matrix_out(py, &l.k), matrix_out(py, &l.p)))
}

/// Continuous LQR (MATLAB `lqr` convention): `(K, P)` with u = -K x.
#[pyfunction]
fn lqr<'py>(
    py: Python<'py>,
    a: Mat2<'py>,
    b: Mat2<'py>,
    q: Mat2<'py>,
    r: Mat2<'py>,
) -> PyResult<MatrixPair<'py>> {
    let l = analysis::lqr(
        &to_dmatrix(&a),
        &to_dmatrix(&b),
        &to_dmatrix(&q),
        &to_dmatrix(&r),
    )
    .map_err(err)?;
    Ok((matrix_out(py, &l.k), matrix_out(py, &l.p)))
}

/// Gain and phase margins of the state feedback u = -K x on a single-input
/// discrete model, the loop broken at the plant input (3.70).
#[pyfunction]
fn margins<'py>(
    py: Python<'py>,
    model: &PyLinearModel,
    k: Mat2<'py>,
) -> PyResult<Bound<'py, PyDict>> {
    let l = SisoDiscrete::loop_transfer(&model.inner, &to_dmatrix(&k)).map_err(err)?;
    let m = analysis::margins(&l, &FreqGrid::default()).map_err(err)?;
    let d = PyDict::new(py);
    d.set_item("gain_margin_db", m.gain_margin_db)?;
    d.set_item("gain_margin_omega", m.gain_margin_omega)?;
    d.set_item("phase_margin_deg", m.phase_margin_deg)?;
    d.set_item("phase_margin_omega", m.phase_margin_omega)?;
    d.set_item("closed_loop_stable", m.closed_loop_stable)?;
    Ok(d)
}

// ---------------------------------------------------------------- scenarios

/// Runs a scenario file as `recede run` does (same plant, controller and
/// reference) and returns the recorded signals; GIL released.
#[pyfunction]
fn run_scenario<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let res = py.allow_threads(|| -> Result<_, String> {
        let (sc, src) = Scenario::load(&path).map_err(|e| e.to_string())?;
        let mut b = sc.build(&src, &path).map_err(|e| e.to_string())?;
        let r = sim_run(
            b.plant.as_mut(),
            b.controller.as_mut(),
            b.reference.as_ref(),
            b.duration,
        )
        .map_err(|e| e.to_string())?;
        Ok((sc.name().to_string(), b.state_names, b.input_names, r))
    });
    let (name, states, inputs, r) = res.map_err(err)?;
    let d = result_dict(py, &r)?;
    d.set_item("name", name)?;
    d.set_item("state_names", states)?;
    d.set_item("input_names", inputs)?;
    Ok(d)
}

/// What `recede check` prints: `(what, value)` pairs of a built scenario.
#[pyfunction]
fn check_scenario(path: PathBuf) -> PyResult<Vec<(String, String)>> {
    let (sc, src) = Scenario::load(&path).map_err(err)?;
    Ok(sc.build(&src, &path).map_err(err)?.summary)
}

// ---------------------------------------------------------------- drop studies

fn summary_list<'py>(py: Python<'py>, rows: &[SummaryRow]) -> PyResult<Bound<'py, PyList>> {
    let l = PyList::empty(py);
    for r in rows {
        let d = PyDict::new(py);
        d.set_item("wind", &r.wind)?;
        d.set_item("look_ahead", r.look_ahead)?;
        d.set_item("lidar", r.lidar)?;
        d.set_item("bias_std", r.bias_std)?;
        d.set_item("noise_std", r.noise_std)?;
        d.set_item("drops", r.drops)?;
        d.set_item("mean_miss", r.mean_miss)?;
        d.set_item("median_miss", r.median_miss)?;
        d.set_item("max_miss", r.max_miss)?;
        d.set_item("mean_compute", r.mean_compute)?;
        d.set_item("max_compute", r.max_compute)?;
        l.append(d)?;
    }
    Ok(l)
}

fn in_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T, String> {
    match threads {
        Some(t) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| format!("building a pool of {t} threads: {e}"))?
            .install(f)),
        None => Ok(f()),
    }
}

fn load_study(
    path: &Path,
) -> Result<(Study, recede_sim::parafoil::study::StudyLimits, PathBuf), String> {
    let (spec, limits) = StudySpec::load_with_limits(path).map_err(|e| e.to_string())?;
    let base = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let study = Study::with_limits(spec, &base, limits).map_err(|e| e.to_string())?;
    Ok((study, limits, base))
}

/// Number of drops (cases) of a study file.
#[pyfunction]
fn study_size(path: PathBuf) -> PyResult<usize> {
    Ok(load_study(&path).map_err(err)?.0.cases.len())
}

/// Runs a whole drop study (rayon, `threads` workers) and returns the summary
/// rows; with `out`, also writes drops.csv, summary.csv and the figures.
/// A failed drop raises (with the first failure's message). GIL released.
#[pyfunction]
#[pyo3(signature = (path, out = None, threads = None))]
fn drop_study<'py>(
    py: Python<'py>,
    path: PathBuf,
    out: Option<PathBuf>,
    threads: Option<usize>,
) -> PyResult<Bound<'py, PyList>> {
    let rows = py.allow_threads(|| -> Result<Vec<SummaryRow>, String> {
        let (study, _, _) = load_study(&path)?;
        let never = AtomicBool::new(false);
        let run = in_pool(threads, || study.run_all(&|_| {}, &never))?;
        if let Some(f) = run.failed.first() {
            return Err(format!(
                "{} of {} drop(s) failed; the first (drop point {}): {}",
                run.failed.len(),
                study.cases.len(),
                f.case.point,
                f.error
            ));
        }
        match &out {
            Some(dir) => write_run_outputs(dir, &study, &run).map_err(|e| e.to_string()),
            None => Ok(summarise(&study, &run.records)),
        }
    });
    summary_list(py, &rows.map_err(err)?)
}

/// Flies shard `index` of `count` (1-based) of a study and returns the
/// shard's JSON text (format recede-drop-shard/v1, as `recede drop --shard`
/// writes). GIL released.
#[pyfunction]
#[pyo3(signature = (path, index, count, threads = None))]
fn drop_shard(
    py: Python<'_>,
    path: PathBuf,
    index: usize,
    count: usize,
    threads: Option<usize>,
) -> PyResult<String> {
    let shard = Shard::new(index, count).map_err(err)?;
    py.allow_threads(|| -> Result<String, String> {
        let (study, limits, base) = load_study(&path)?;
        let never = AtomicBool::new(false);
        let out = in_pool(threads, || {
            run_shard(&study, limits, &base, shard, &|_| {}, &never)
        })?
        .map_err(|e| e.to_string())?;
        out.to_json().map_err(|e| e.to_string())
    })
    .map_err(err)
}

/// Merges the JSON texts of all shards of one study (as `recede drop merge`)
/// and returns the summary rows; with `out`, writes the study's outputs.
/// `base` overrides the directory the wind files are relative to.
#[pyfunction]
#[pyo3(signature = (shards, out = None, base = None))]
fn merge_shards<'py>(
    py: Python<'py>,
    shards: Vec<String>,
    out: Option<PathBuf>,
    base: Option<PathBuf>,
) -> PyResult<Bound<'py, PyList>> {
    let rows = py.allow_threads(|| -> Result<Vec<SummaryRow>, String> {
        let parsed = shards
            .iter()
            .enumerate()
            .map(|(i, s)| ShardOutput::from_json(s, &format!("shard text {}", i + 1)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| e.to_string())?;
        let (study, run) = merge(&parsed, base.as_deref()).map_err(|e| e.to_string())?;
        match &out {
            Some(dir) => write_run_outputs(dir, &study, &run).map_err(|e| e.to_string()),
            None => Ok(summarise(&study, &run.records)),
        }
    });
    summary_list(py, &rows.map_err(err)?)
}

// ---------------------------------------------------------------- thesis

/// The experiment IDs of the thesis reproduction.
#[pyfunction]
fn experiment_ids() -> Vec<&'static str> {
    recede_thesis::experiments::ids()
}

/// Runs the thesis experiments (all, or `only`) and writes the report
/// (index.html, results.json, figures) to `out`; returns the IDs run.
/// GIL released.
#[pyfunction]
#[pyo3(signature = (out, only = Vec::new()))]
fn reproduce(py: Python<'_>, out: PathBuf, only: Vec<String>) -> PyResult<Vec<String>> {
    py.allow_threads(|| -> Result<Vec<String>, String> {
        let all = recede_thesis::experiments::ids();
        let selected: Vec<String> = if only.is_empty() {
            all.iter().map(|s| s.to_string()).collect()
        } else {
            only.clone()
        };
        let exps = recede_thesis::experiments::run(&selected, |_| {}).map_err(|e| e.to_string())?;
        recede_thesis::report::write_report(&out, &exps).map_err(|e| e.to_string())?;
        Ok(exps.iter().map(|e| e.id.to_string()).collect())
    })
    .map_err(err)
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("RecedeError", m.py().get_type::<RecedeError>())?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyLinearModel>()?;
    m.add_class::<PyLinearMpc>()?;
    m.add_class::<PyNonlinearMpc>()?;
    for f in [
        wrap_pyfunction!(simulate, m)?,
        wrap_pyfunction!(time_control, m)?,
        wrap_pyfunction!(poles, m)?,
        wrap_pyfunction!(dlqr, m)?,
        wrap_pyfunction!(lqr, m)?,
        wrap_pyfunction!(margins, m)?,
        wrap_pyfunction!(run_scenario, m)?,
        wrap_pyfunction!(check_scenario, m)?,
        wrap_pyfunction!(study_size, m)?,
        wrap_pyfunction!(drop_study, m)?,
        wrap_pyfunction!(drop_shard, m)?,
        wrap_pyfunction!(merge_shards, m)?,
        wrap_pyfunction!(experiment_ids, m)?,
        wrap_pyfunction!(reproduce, m)?,
    ] {
        m.add_function(f)?;
    }
    Ok(())
}
