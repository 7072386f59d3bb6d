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

mod controllers;
mod functions;
mod models;
#[allow(unused_imports)]
pub use controllers::*;
#[allow(unused_imports)]
pub use functions::*;
#[allow(unused_imports)]
pub use models::*;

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

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("RecedeError", m.py().get_type::<RecedeError>())?;
    m.add_class::<PyModel>()?;
    m.add_class::<PyLinearModel>()?;
    m.add_class::<PyLinearMpc>()?;
    m.add_class::<PyNonlinearMpc>()?;
    for f in [
        wrap_pyfunction!(functions::simulate, m)?,
        wrap_pyfunction!(functions::time_control, m)?,
        wrap_pyfunction!(functions::poles, m)?,
        wrap_pyfunction!(functions::dlqr, m)?,
        wrap_pyfunction!(functions::lqr, m)?,
        wrap_pyfunction!(functions::margins, m)?,
        wrap_pyfunction!(functions::run_scenario, m)?,
        wrap_pyfunction!(functions::check_scenario, m)?,
        wrap_pyfunction!(functions::study_size, m)?,
        wrap_pyfunction!(functions::drop_study, m)?,
        wrap_pyfunction!(functions::drop_shard, m)?,
        wrap_pyfunction!(functions::merge_shards, m)?,
        wrap_pyfunction!(functions::experiment_ids, m)?,
        wrap_pyfunction!(functions::reproduce, m)?,
    ] {
        m.add_function(f)?;
    }
    Ok(())
}
