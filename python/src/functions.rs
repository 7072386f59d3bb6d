//! Simulation, analysis, scenarios, drop studies and the reproduction as functions.

use super::*;

/// A reference from Python: a constant array or a function of t.
pub(super) enum PyReference {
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

pub(super) fn result_dict<'py>(py: Python<'py>, r: &SimResult) -> PyResult<Bound<'py, PyDict>> {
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
pub(super) fn simulate<'py>(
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
pub(super) fn time_control(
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
pub(super) fn poles<'py>(py: Python<'py>, a: Mat2<'py>) -> PyResult<Bound<'py, PyAny>> {
    complex_out(py, &to_dmatrix(&a))
}

pub(super) fn complex_out<'py>(py: Python<'py>, a: &DMatrix<f64>) -> PyResult<Bound<'py, PyAny>> {
    let p = analysis::poles(a).map_err(err)?;
    let v: Vec<numpy::Complex64> = p
        .iter()
        .map(|c| numpy::Complex64::new(c.re, c.im))
        .collect();
    Ok(PyArray1::from_vec(py, v).into_any())
}

/// Discrete LQR (MATLAB `dlqr` convention): `(K, P)` with u = -K x.
#[pyfunction]
pub(super) fn dlqr<'py>(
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
pub(super) fn lqr<'py>(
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
pub(super) fn margins<'py>(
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
pub(super) fn run_scenario<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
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
        // The CSV column names of `recede run` (Built::state_names are the
        // plots' labels, with units).
        let (nx, nu) = (b.state_names.len(), b.input_names.len());
        let ny = r.outputs.first().map_or(0, Vec::len);
        let h = recede_sim::output::header(&b.columns, nx, ny, nu, 0);
        let states = h[1..1 + nx].to_vec();
        let outputs = h[1 + nx..1 + nx + ny].to_vec();
        let inputs = h[1 + nx + ny..1 + nx + ny + nu].to_vec();
        Ok((sc.name().to_string(), states, inputs, outputs, r))
    });
    let (name, states, inputs, outputs, r) = res.map_err(err)?;
    let d = result_dict(py, &r)?;
    d.set_item("name", name)?;
    d.set_item("state_names", states)?;
    d.set_item("input_names", inputs)?;
    d.set_item("output_names", outputs)?;
    Ok(d)
}

/// What `recede check` prints: `(what, value)` pairs of a built scenario.
#[pyfunction]
pub(super) fn check_scenario(path: PathBuf) -> PyResult<Vec<(String, String)>> {
    let (sc, src) = Scenario::load(&path).map_err(err)?;
    Ok(sc.build(&src, &path).map_err(err)?.summary)
}

// ---------------------------------------------------------------- drop studies

pub(super) fn summary_list<'py>(
    py: Python<'py>,
    rows: &[SummaryRow],
) -> PyResult<Bound<'py, PyList>> {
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

pub(super) fn in_pool<T: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> T + Send,
) -> Result<T, String> {
    match threads {
        Some(t) => Ok(rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .map_err(|e| format!("building a pool of {t} threads: {e}"))?
            .install(f)),
        None => Ok(f()),
    }
}

pub(super) fn load_study(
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
pub(super) fn study_size(path: PathBuf) -> PyResult<usize> {
    Ok(load_study(&path).map_err(err)?.0.cases.len())
}

/// Runs a whole drop study (rayon, `threads` workers) and returns the summary
/// rows; with `out`, also writes drops.csv, summary.csv and the figures.
/// A failed drop raises (with the first failure's message). GIL released.
#[pyfunction]
#[pyo3(signature = (path, out = None, threads = None))]
pub(super) fn drop_study<'py>(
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
pub(super) fn drop_shard(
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
pub(super) fn merge_shards<'py>(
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
pub(super) fn experiment_ids() -> Vec<&'static str> {
    recede_thesis::experiments::ids()
}

/// Runs the thesis experiments (all, or `only`) and writes the report
/// (index.html, results.json, figures) to `out`; returns the IDs run.
/// GIL released.
#[pyfunction]
#[pyo3(signature = (out, only = Vec::new()))]
pub(super) fn reproduce(py: Python<'_>, out: PathBuf, only: Vec<String>) -> PyResult<Vec<String>> {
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
