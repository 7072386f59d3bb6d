//! Building the estimator, the offset-free controller and the measuring plant from the estimator table.

use super::*;

/// Builds the estimator, the offset-free controller around the linear MPC
/// of `[controller]`, and the measuring plant (`spec.kind` is not `None`).
///
/// # Errors
/// [`crate::SimError::Scenario`] at the offending key: a nonlinear
/// controller, bad indices, bad covariances (size, symmetry, definiteness),
/// an undetectable disturbance model, and the controller's own errors.
pub fn build(spec: &EstimatorSpec, doc: &Doc<'_>, cx: Context<'_>) -> Result<Estimating> {
    let ControllerSpec::Linear(ls) = cx.controller else {
        return Err(doc.error(
            "estimator.kind",
            "an estimator works with [controller] kind = \"linear\" (nonlinear MPC with an \
             estimator is not supported)",
        ));
    };
    let model = cx.ctrl_model;
    let (nx, nu, ny) = model.kind.dims();
    let helicopter = matches!(model.kind, ModelKind::Helicopter(..));
    // Which outputs are measured.
    let measured = match &spec.measured {
        Some(m) => m.clone(),
        None if helicopter => vec![0, 2, 4],
        None => (0..ny).collect(),
    };
    if measured.is_empty() {
        return Err(doc.error("estimator.measured", "at least one output must be measured"));
    }
    for (j, &i) in measured.iter().enumerate() {
        if i >= ny {
            return Err(doc.error(
                &format!("estimator.measured[{j}]"),
                format!("output index {i}: the controller's model has {ny} outputs (0..{ny})"),
            ));
        }
        if measured[..j].contains(&i) {
            return Err(doc.error(
                &format!("estimator.measured[{j}]"),
                format!("output {i} is listed twice"),
            ));
        }
    }
    let nm = measured.len();
    // The linear model as the controller builds it.
    let op = ls.operating_point.clone().unwrap_or_default();
    let x_op = op.x.unwrap_or_else(|| vec![0.0; nx]);
    let u_op = op.u.unwrap_or_else(|| vec![0.0; nu]);
    for (k, v, n) in [("x", &x_op, nx), ("u", &u_op, nu)] {
        let key = format!("controller.operating_point.{k}");
        if v.len() != n || v.iter().any(|x| !x.is_finite()) {
            return Err(doc.error(&key, format!("expected {n} finite entries, got {v:?}")));
        }
    }
    let analytic = ls.linearization == Linearization::Analytic;
    if analytic
        && !matches!(
            model.kind,
            ModelKind::Pendulum(_) | ModelKind::Helicopter(..)
        )
    {
        return Err(doc.error(
            "controller.linearization",
            format!(
                "the {} plant has no analytic linear model; use \"numerical\"",
                model.kind.name()
            ),
        ));
    }
    let lin = model
        .linear(&x_op, &u_op, analytic)
        .map_err(|e| doc.error("controller.operating_point", e.to_string()))?;
    let lin = match lin.dt {
        Some(dt) if (dt - ls.dt).abs() > 1e-9 * dt => {
            return Err(doc.error(
                "controller.dt",
                format!(
                "the model is discrete with dt = {dt} s; the controller's dt must equal it, got {}",
                ls.dt
            ),
            ))
        }
        Some(_) => lin,
        None => discretize(&lin, ls.dt, ls.discretization)
            .map_err(|e| doc.error("controller.dt", e.to_string()))?,
    };
    let y_op = if matches!(model.kind, ModelKind::Linear(_)) && ls.operating_point.is_none() {
        vec![0.0; ny]
    } else {
        model.output_at(&x_op, &u_op)
    };
    let ym_op: Vec<f64> = measured.iter().map(|&i| y_op[i]).collect();
    let dt = Some(ls.dt);
    let c_m = DMatrix::from_fn(nm, nx, |i, j| lin.c[(measured[i], j)]);
    let d_m = DMatrix::from_fn(nm, nu, |i, j| lin.d[(measured[i], j)]);
    let lib = |e: MpcError| doc.error("estimator", e.to_string());
    let measurement_model = LinearModel::new(
        lin.a.clone(),
        lin.b.clone(),
        DMatrix::zeros(nx, 0),
        c_m,
        d_m,
        DMatrix::zeros(nm, 0),
        dt,
    )
    .map_err(lib)?;
    // Disturbance model and detectability (on the measured outputs).
    let dm = spec.disturbance.model();
    let aug = dm
        .augment(&measurement_model)
        .map_err(|e| doc.error("estimator.disturbance", e.to_string()))?;
    let nd = aug.nd();
    // The controller's prediction model: the disturbances as its
    // disturbance inputs, Bd into the state, Cd into every controlled output.
    let cd = match spec.disturbance {
        DisturbanceKind::None => DMatrix::zeros(ny, 0),
        DisturbanceKind::Input => lin.d.clone(),
        DisturbanceKind::Output => {
            DMatrix::from_fn(ny, nd, |i, j| if measured[j] == i { 1.0 } else { 0.0 })
        }
    };
    let ctrl_lin = LinearModel::new(
        lin.a.clone(),
        lin.b.clone(),
        aug.state_map.clone(),
        lin.c.clone(),
        lin.d.clone(),
        cd,
        dt,
    )
    .map_err(lib)?;
    // Noise covariances.
    let qn = match &spec.process_noise {
        Some(s) => read_covariance(
            doc,
            "estimator.process_noise",
            "Qn (process noise covariance)",
            s,
            nx,
            false,
        )?,
        None => {
            return Err(doc.error(
                "estimator",
                format!("missing: process_noise (Qn, {nx} variances or {nx} x {nx} rows)"),
            ))
        }
    };
    let rn = match (&spec.measurement_noise, cx.noise_std) {
        (Some(s), _) => read_covariance(
            doc,
            "estimator.measurement_noise",
            "Rn (measurement noise covariance)",
            s,
            nm,
            true,
        )?,
        (None, Some(std)) => {
            if std.len() != nm {
                return Err(doc.error(
                    "disturbance.noise_std",
                    format!(
                        "with an estimator the noise is on the {nm} measured signals, got {} values",
                        std.len()
                    ),
                ));
            }
            let var: Vec<f64> = std.iter().map(|s| s * s).collect();
            read_covariance(
                doc,
                "disturbance.noise_std",
                "Rn (measurement noise covariance, from noise_std^2)",
                &CovarianceSpec::Diagonal(var),
                nm,
                true,
            )?
        }
        (None, None) => {
            return Err(doc.error(
                "estimator",
                format!(
                    "missing: measurement_noise (Rn, {nm} variances of the measured signals), \
                     or [disturbance] noise_std"
                ),
            ))
        }
    };
    let qd = match (&spec.disturbance_noise, nd) {
        (_, 0) => DMatrix::zeros(0, 0),
        (Some(s), _) => read_covariance(
            doc,
            "estimator.disturbance_noise",
            "Qd (disturbance noise covariance)",
            s,
            nd,
            false,
        )?,
        (None, _) => {
            return Err(doc.error(
                "estimator",
                format!(
                "missing: disturbance_noise (Qd, {nd} variances of the disturbances' increments)"
            ),
            ))
        }
    };
    let noise = Noise::new(qn.clone(), rn.clone());
    // Initial estimate: the plant's initial state (a file states it).
    let x0: Vec<f64> = match &spec.initial_state {
        Some(v) => {
            if v.len() != nx || v.iter().any(|x| !x.is_finite()) {
                return Err(doc.error(
                    "estimator.initial_state",
                    format!("expected {nx} finite values, got {v:?}"),
                ));
            }
            v.clone()
        }
        None if cx.plant_model.x0.len() == nx => cx.plant_model.x0.clone(),
        None => model.x0.clone(),
    };
    // The inner linear MPC on the prediction model, in deviations.
    let shifted = |v: &Option<Vec<f64>>, op: &[f64]| {
        v.as_ref()
            .map(|v| v.iter().zip(op).map(|(a, b)| a - b).collect::<Vec<f64>>())
    };
    let mut inner_spec: LinearSpec = ls.clone();
    inner_spec.operating_point = None;
    inner_spec.linearization = Linearization::Numerical;
    inner_spec.model = None;
    if let Some(c) = &mut inner_spec.constraints {
        if c.u_min.as_ref().is_some_and(|v| v.len() == nu) {
            c.u_min = shifted(&c.u_min, &u_op);
        }
        if c.u_max.as_ref().is_some_and(|v| v.len() == nu) {
            c.u_max = shifted(&c.u_max, &u_op);
        }
        if c.y_min.as_ref().is_some_and(|v| v.len() == ny) {
            c.y_min = shifted(&c.y_min, &y_op);
        }
        if c.y_max.as_ref().is_some_and(|v| v.len() == ny) {
            c.y_max = shifted(&c.y_max, &y_op);
        }
    }
    let ctrl_pm = PlantModel {
        kind: ModelKind::Linear(ctrl_lin),
        states: model.states.clone(),
        inputs: model.inputs.clone(),
        outputs: model.outputs.clone(),
        x0: vec![0.0; nx],
    };
    let mpc = DynController(controller::build(
        &ControllerSpec::Linear(inner_spec),
        doc,
        &ctrl_pm,
        None,
        cx.limits,
    )?);
    let form = match spec.form {
        FormSpec::Filter => EstimatorForm::Filter,
        FormSpec::Predictor => EstimatorForm::Predictor,
    };
    // Names of the published estimate.
    let mut names: Vec<String> = (0..nx)
        .map(|i| format!("{}_hat", name_or(&model.states, i, "x")))
        .collect();
    match spec.disturbance {
        DisturbanceKind::None => {}
        DisturbanceKind::Input => {
            names.extend((0..nd).map(|j| format!("d_{}_hat", name_or(&model.inputs, j, "u"))));
        }
        DisturbanceKind::Output => names.extend(
            measured
                .iter()
                .map(|&i| format!("d_{}_hat", name_or(&model.outputs, i, "y"))),
        ),
    }
    let tap = EstimateTap::new(names, nx);
    let zero_op = x_op.iter().chain(&u_op).chain(&y_op).all(|v| *v == 0.0);
    let (controller, what): (Box<dyn Controller>, String) = match spec.kind {
        EstimatorKind::None => unreachable_none(doc)?,
        EstimatorKind::Kalman => {
            let aug_noise = aug.noise(&noise, &qd).map_err(lib)?;
            let mut kf = KalmanFilter::new(aug.model.clone(), &aug_noise)
                .map_err(|e| doc.error("estimator", e.to_string()))?;
            let mut xa: Vec<f64> = x0.iter().zip(&x_op).map(|(a, b)| a - b).collect();
            xa.resize(nx + nd, 0.0);
            kf.set_state(&xa).map_err(lib)?;
            let of = OffsetFree::new(mpc, kf, nd, 0, form).map_err(lib)?;
            let mut shift = x_op.clone();
            shift.resize(nx + nd, 0.0);
            let tapped = Tapped::new(of, tap.clone(), shift);
            let c: Box<dyn Controller> = if zero_op {
                Box::new(tapped)
            } else {
                Box::new(controller::Offset::new(
                    tapped,
                    ym_op.clone(),
                    u_op.clone(),
                    y_op.clone(),
                ))
            };
            (
                c,
                "steady-state Kalman filter on the linear model".to_string(),
            )
        }
        EstimatorKind::Ekf => {
            let any = match &model.kind {
                ModelKind::Pendulum(p) => AnyModel::Pendulum(*p),
                ModelKind::Helicopter(h, ..) => AnyModel::Helicopter(*h),
                ModelKind::Ode(m) => AnyModel::Ode(m.clone()),
                ModelKind::Linear(m) if m.is_discrete() => {
                    return Err(doc.error(
                        "estimator.kind",
                        "the extended Kalman filter integrates a continuous model; this \
                         state_space model is discrete: use kind = \"kalman\"",
                    ))
                }
                ModelKind::Linear(m) => AnyModel::Linear(StateSpace::new(m.clone())),
            };
            if any.ny() > MAX_EKF_OUTPUTS {
                return Err(doc.error(
                    "estimator.kind",
                    format!(
                        "the extended Kalman filter measures models of at most {MAX_EKF_OUTPUTS} \
                         outputs, this one has {}",
                        any.ny()
                    ),
                ));
            }
            let sel = Selected {
                inner: any,
                measured: measured.clone(),
            };
            let dd = DisturbedDynamics::new(sel, &dm)
                .map_err(|e| doc.error("estimator.disturbance", e.to_string()))?;
            dd.check_detectable_at(0.0, &x_op, &u_op, &[], ls.dt)
                .map_err(|e| doc.error("estimator.disturbance", e.to_string()))?;
            let p0 = match &spec.initial_covariance {
                Some(s) => read_covariance(
                    doc,
                    "estimator.initial_covariance",
                    "P0 (initial error covariance)",
                    s,
                    nx + nd,
                    false,
                )?,
                None => DMatrix::identity(nx + nd, nx + nd),
            };
            let settings = EkfSettings {
                dt: ls.dt,
                integrator: spec.integrator.unwrap_or(IntegratorKind::Rk4),
                substeps: spec.substeps.unwrap_or(1),
                ..EkfSettings::default()
            };
            let ekf_noise = Noise::new(block_diag(&qn, &qd), rn);
            let mut ekf = ExtendedKalman::new(dd, settings, &ekf_noise, p0).map_err(|e| {
                let key = match &e {
                    MpcError::Setting { name, .. } if name == "substeps" => "estimator.substeps",
                    _ => "estimator",
                };
                doc.error(key, e.to_string())
            })?;
            let mut xa = x0.clone();
            xa.resize(nx + nd, 0.0);
            ekf.set_state(&xa).map_err(lib)?;
            let of: Box<dyn Controller> = if zero_op {
                let c = OffsetFree::new(mpc, ekf, nd, 0, form).map_err(lib)?;
                Box::new(Tapped::new(c, tap.clone(), vec![0.0; nx + nd]))
            } else {
                let dev = controller::Offset::new(mpc, x_op.clone(), u_op.clone(), y_op.clone());
                let c = OffsetFree::new(dev, ekf, nd, 0, form).map_err(lib)?;
                Box::new(Tapped::new(c, tap.clone(), vec![0.0; nx + nd]))
            };
            (
                of,
                format!("extended Kalman filter on the {} model", model.kind.name()),
            )
        }
    };
    // The plant hands over the measured signals.
    let source = if matches!(cx.plant_model.kind, ModelKind::Helicopter(..)) {
        MeasurementSource::Sensors
    } else {
        MeasurementSource::Outputs
    };
    let available = match source {
        MeasurementSource::Sensors => cx.plant.ny(),
        MeasurementSource::Outputs => cx.plant.n_outputs(),
    };
    if available != ny {
        return Err(doc.error(
            "estimator.measured",
            format!(
                "the controller's model has {ny} outputs; the plant has {available} {}",
                match source {
                    MeasurementSource::Sensors => "sensed signals",
                    MeasurementSource::Outputs => "outputs",
                }
            ),
        ));
    }
    let plant = MeasuredPlant::new(cx.plant, source, measured.clone())
        .map_err(|e| doc.error("estimator.measured", e.to_string()))?;
    let summary = format!(
        "{what}, {} disturbances (nd = {nd}), {} form; measures outputs {measured:?}{}",
        match spec.disturbance {
            DisturbanceKind::None => "no",
            DisturbanceKind::Input => "input",
            DisturbanceKind::Output => "output",
        },
        match form {
            EstimatorForm::Filter => "filter",
            EstimatorForm::Predictor => "predictor",
        },
        if source == MeasurementSource::Sensors {
            " of the sensors"
        } else {
            ""
        }
    );
    Ok(Estimating {
        controller,
        tap,
        plant: Box::new(plant),
        sensed: (source == MeasurementSource::Sensors).then_some(measured),
        summary,
    })
}

pub(super) fn unreachable_none(doc: &Doc<'_>) -> Result<(Box<dyn Controller>, String)> {
    Err(doc.error(
        "estimator.kind",
        "internal: kind = \"none\" builds no estimator",
    ))
}
