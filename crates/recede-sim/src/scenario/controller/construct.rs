//! Building the controller of a scenario from its table - weights, limits, operating point, initial input, discretisation.

use super::*;

/// Builds the controller for the controller's model `model`.
///
/// # Errors
/// [`crate::SimError::Scenario`] at the key the library or the checks reject.
pub fn build(
    spec: &ControllerSpec,
    doc: &Doc<'_>,
    model: &PlantModel,
    bounds: Option<&super::super::BoundsSpec>,
    limits: &super::super::limits::Limits,
) -> Result<Box<dyn Controller>> {
    let c = spec.common();
    let (nx, nu, ny) = model.kind.dims();
    if let Some(cs) = c.constraints {
        check_limits(doc, cs, nu, ny)?;
    }
    let w = weights(doc, &c, ny, nu)?;
    match spec {
        ControllerSpec::Linear(s) => {
            let op = s.operating_point.clone().unwrap_or_default();
            let x_op = op.x.unwrap_or_else(|| vec![0.0; nx]);
            let u_op = op.u.unwrap_or_else(|| vec![0.0; nu]);
            for (k, v, n) in [("x", &x_op, nx), ("u", &u_op, nu)] {
                let key = format!("controller.operating_point.{k}");
                if v.len() != n {
                    return Err(doc.error(&key, format!("expected {n} entries, got {}", v.len())));
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(doc.error(&key, "entries must be finite"));
                }
            }
            let analytic = s.linearization == Linearization::Analytic;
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
            let discrete = match lin.dt {
                Some(dt) if (dt - c.dt).abs() > 1e-9 * dt => {
                    return Err(doc.error(
                        "controller.dt",
                        format!("the model is discrete with dt = {dt} s; the controller's dt must equal it, got {}", c.dt),
                    ))
                }
                Some(_) => lin,
                None => discretize(&lin, c.dt, s.discretization)
                    .map_err(|e| doc.error("controller.dt", e.to_string()))?,
            };
            let y_op = if matches!(model.kind, ModelKind::Linear(_)) && s.operating_point.is_none()
            {
                vec![0.0; ny]
            } else {
                model.output_at(&x_op, &u_op)
            };
            let mut settings = LinearMpcSettings {
                horizon: c.horizon,
                control_horizon: c.control_horizon,
                weights: Some(w),
                applied: c.applied,
                prestabilize: None,
                constraints: c.constraints.map(|cs| cs.build(&u_op, &y_op)),
                basis: c.basis.cloned(),
                qp_path: s.qp_path,
                preview: s.preview,
                ..Default::default()
            };
            let steps = match bounds {
                None => None,
                Some(b) => {
                    let fixed = settings.constraints.clone().unwrap_or_default();
                    let full = |v: &[f64], n: usize, none: f64| {
                        if v.is_empty() {
                            vec![none; n]
                        } else {
                            v.to_vec()
                        }
                    };
                    let inf = f64::INFINITY;
                    let st = b.build(
                        doc,
                        (ny, nu),
                        [
                            full(&fixed.y_min, ny, -inf),
                            full(&fixed.y_max, ny, inf),
                            full(&fixed.u_min, nu, -inf),
                            full(&fixed.u_max, nu, inf),
                        ],
                        [&y_op, &u_op],
                        limits,
                    )?;
                    let (y, u) = st.channels();
                    let cons = settings.constraints.get_or_insert_with(Default::default);
                    cons.per_step.y = y;
                    cons.per_step.u = u;
                    Some(st)
                }
            };
            let mpc = LinearMpc::new(discrete, settings)
                .map_err(|e| doc.error(&mpc_key(&e), e.to_string()))?;
            let zero = x_op.iter().chain(&u_op).chain(&y_op).all(|v| *v == 0.0);
            match (steps, zero) {
                (None, true) => Ok(Box::new(mpc)),
                (None, false) => Ok(Box::new(Offset::new(mpc, x_op, u_op, y_op))),
                (Some(st), true) => Ok(Box::new(super::super::Scheduled::new(
                    mpc,
                    c.control_horizon,
                    st,
                ))),
                (Some(st), false) => Ok(Box::new(Offset::new(
                    super::super::Scheduled::new(mpc, c.control_horizon, st),
                    x_op,
                    u_op,
                    y_op,
                ))),
            }
        }
        ControllerSpec::Nonlinear(_) if bounds.is_some() => Err(doc.error(
            "bounds",
            "a bound schedule needs a linear controller (kind = \"linear\")",
        )),
        ControllerSpec::Nonlinear(s) => {
            let defaults = NonlinearMpcSettings::default();
            let angle_default = match model.kind {
                ModelKind::Pendulum(_) => vec![2],
                _ => Vec::new(),
            };
            let settings = NonlinearMpcSettings {
                dt: c.dt,
                horizon: c.horizon,
                control_horizon: c.control_horizon,
                weights: Some(w),
                applied: c.applied,
                integrator: s.integrator,
                substeps: s.prediction_substeps,
                perturbation: s.perturbation.unwrap_or(1.0),
                perturbation_units: recede::nonlinear::PerturbationUnits::Absolute,
                sensitivity: s.sensitivity,
                constraints: c.constraints.map(|cs| cs.build(&[], &[])),
                angle_outputs: s.angle_outputs.clone().unwrap_or(angle_default),
                preview: s.preview,
                qp_path: s.qp_path,
                shooting: s.shooting,
                basis: c.basis.cloned(),
                iterations: Iterations {
                    max_iterations: s.max_iterations,
                    hessian: s.hessian,
                    ..Iterations::default()
                },
                ..defaults
            };
            let wrap = |e: MpcError| doc.error(&mpc_key(&e), e.to_string());
            let u0 = match &s.initial_input {
                None => vec![0.0; nu],
                Some(u0) if u0.len() == nu && u0.iter().all(|v| v.is_finite()) => u0.clone(),
                Some(u0) => {
                    return Err(doc.error(
                        "controller.initial_input",
                        format!("expected {nu} finite values, got {u0:?}"),
                    ))
                }
            };
            let boxed = |c: Box<dyn InitialInput>| -> Result<Box<dyn Controller>> {
                let mut c = c;
                let m = c.control_horizon();
                c.set_initial(&u0, m)
                    .map_err(|e| doc.error("controller.initial_input", e.to_string()))?;
                Ok(c.into_controller())
            };
            fn make<M>(m: M, s: NonlinearMpcSettings) -> recede::Result<Box<dyn InitialInput>>
            where
                M: PredictionModel + Send + 'static,
                M::Stepper: Send,
            {
                Ok(Box::new(NonlinearMpc::new(m, s)?))
            }
            let c = match &model.kind {
                ModelKind::Pendulum(p) => make(SecondOrderForm::interleaved(*p), settings).map_err(wrap)?,
                ModelKind::Helicopter(h, ..) => make(*h, settings).map_err(wrap)?,
                ModelKind::Ode(m) => make(m.clone(), settings).map_err(wrap)?,
                ModelKind::Linear(m) if m.is_discrete() => {
                    return Err(doc.error(
                        "controller.kind",
                        "nonlinear MPC predicts by integrating a continuous model; this state_space model is discrete (has dt)",
                    ))
                }
                ModelKind::Linear(m) => make(StateSpace::new(m.clone()), settings).map_err(wrap)?,
            };
            boxed(c)
        }
    }
}

/// A nonlinear controller whose previous control and first plan can be set.
pub(super) trait InitialInput {
    fn control_horizon(&self) -> usize;
    fn set_initial(&mut self, u0: &[f64], m: usize) -> recede::Result<()>;
    fn into_controller(self: Box<Self>) -> Box<dyn Controller>;
}

impl<M> InitialInput for NonlinearMpc<M>
where
    M: PredictionModel + Send + 'static,
    M::Stepper: Send,
{
    fn control_horizon(&self) -> usize {
        self.settings().control_horizon
    }
    fn set_initial(&mut self, u0: &[f64], m: usize) -> recede::Result<()> {
        self.set_previous_control(u0)?;
        if u0.iter().any(|v| *v != 0.0) {
            let plan: Vec<f64> = (0..m).flat_map(|_| u0.iter().copied()).collect();
            self.set_plan(&plan)?;
        }
        Ok(())
    }
    fn into_controller(self: Box<Self>) -> Box<dyn Controller> {
        self
    }
}

/// Discretises a continuous model.
///
/// # Errors
/// As [`LinearModel::zoh`].
pub fn discretize(
    model: &LinearModel,
    dt: f64,
    how: Discretization,
) -> recede::Result<LinearModel> {
    match how {
        Discretization::Zoh => model.zoh(dt),
        Discretization::Euler => model.euler(dt),
    }
}
