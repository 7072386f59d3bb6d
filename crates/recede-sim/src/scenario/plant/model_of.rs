//! The model of a plant table - pendulum, helicopter, state space (inline or from a file), ODE.

use super::*;

impl PlantSpec {
    /// The kind as written in files.
    pub fn kind(&self) -> &'static str {
        match self {
            PlantSpec::Pendulum(_) => "pendulum",
            PlantSpec::Helicopter(_) => "helicopter",
            PlantSpec::StateSpace(_) => "state_space",
            PlantSpec::Ode(_) => "ode",
        }
    }

    /// Builds the model; `key` is where the spec sits (`plant` or
    /// `controller.model`), `base` the directory of the scenario file.
    ///
    /// # Errors
    /// [`SimError::Scenario`] at the offending key.
    pub fn model(
        &self,
        doc: &Doc<'_>,
        key: &str,
        base: &Path,
        limits: &Limits,
    ) -> Result<PlantModel> {
        let at = |k: &str| format!("{key}.{k}");
        let plant_err = |k: &str, e: PlantError| doc.error(&at(k), e.to_string());
        match self {
            PlantSpec::Pendulum(s) => {
                let p = Pendulum::new(s.params).map_err(|e| plant_err("params", e))?;
                let x0 = check_x0(
                    doc,
                    &at("initial_state"),
                    s.initial_state.as_ref(),
                    4,
                    vec![0.0; 4],
                )?;
                Ok(PlantModel {
                    kind: ModelKind::Pendulum(p),
                    states: names(&["x (ft)", "xdot (ft/s)", "theta (rad)", "thetadot (rad/s)"]),
                    inputs: names(&["u (lbf)"]),
                    outputs: Vec::new(),
                    x0,
                })
            }
            PlantSpec::Helicopter(s) => {
                let h = Helicopter::new(s.params).map_err(|e| plant_err("params", e))?;
                let rest = h.rest_state().to_vec();
                let x0 = check_x0(doc, &at("initial_state"), s.initial_state.as_ref(), 6, rest)?;
                Ok(PlantModel {
                    kind: ModelKind::Helicopter(h, s.params, s.sensors),
                    states: names(&[
                        "theta (rad)",
                        "thetadot (rad/s)",
                        "psi (rad)",
                        "psidot (rad/s)",
                        "phi (rad)",
                        "phidot (rad/s)",
                    ]),
                    inputs: names(&["u1 (N)", "u2 (N)"]),
                    outputs: Vec::new(),
                    x0,
                })
            }
            PlantSpec::StateSpace(s) => self.state_space(s, doc, key, base, limits),
            PlantSpec::Ode(s) => {
                let n = limits.max_dimension as usize;
                for (k, len) in [
                    ("states", s.states.len()),
                    ("inputs", s.inputs.len()),
                    ("rhs", s.rhs.len()),
                ] {
                    if len > n {
                        return Err(doc.error(
                            &at(k),
                            format!("{len} entries, more than limits.max_dimension = {n}"),
                        ));
                    }
                }
                let spec = OdeSpec {
                    states: s.states.clone(),
                    inputs: s.inputs.clone(),
                    params: s.params.clone(),
                    rhs: s.rhs.clone(),
                    outputs: s.outputs.clone(),
                };
                let m = OdeModel::new(&spec).map_err(|e| match &e {
                    PlantError::Expression { item, .. } => doc.error(&at(item), e.to_string()),
                    PlantError::Setting { name, .. } => doc.error(&at(name), e.to_string()),
                    PlantError::Parameter { name, .. } => {
                        doc.error(&at(&format!("params.{name}")), e.to_string())
                    }
                    _ => doc.error(key, e.to_string()),
                })?;
                let nx = m.nx();
                let x0 = check_x0(
                    doc,
                    &at("initial_state"),
                    s.initial_state.as_ref(),
                    nx,
                    vec![0.0; nx],
                )?;
                let outputs = match (&s.output_names, &s.outputs) {
                    (Some(_), _) => check_names(doc, &at("output_names"), &s.output_names, m.ny())?,
                    (None, None) => s.states.clone(),
                    (None, Some(_)) => Vec::new(),
                };
                Ok(PlantModel {
                    states: s.states.clone(),
                    inputs: s.inputs.clone(),
                    outputs,
                    x0,
                    kind: ModelKind::Ode(m),
                })
            }
        }
    }

    pub(super) fn state_space(
        &self,
        s: &StateSpaceSpec,
        doc: &Doc<'_>,
        key: &str,
        base: &Path,
        limits: &Limits,
    ) -> Result<PlantModel> {
        let at = |k: &str| format!("{key}.{k}");
        let file = match &s.file {
            None => MatrixFile::default(),
            Some(f) => {
                let path = base.join(f);
                let text = read_bounded(&path).map_err(|e| doc.error(&at("file"), e))?;
                serde_json::from_str::<MatrixFile>(&text).map_err(|e| {
                    doc.error(
                        &at("file"),
                        format!("{}: line {}: {e}", path.display(), e.line()),
                    )
                })?
            }
        };
        let pick = |name: &str,
                    here: &Option<MatrixSource>,
                    there: &Option<Vec<Vec<f64>>>|
         -> Result<Option<DMatrix<f64>>> {
            let rows = match (here, there) {
                (Some(_), Some(_)) => {
                    return Err(doc.error(&at(name), format!("given here and in {key}.file")))
                }
                (Some(MatrixSource::Rows(r)), None) => r.clone(),
                (Some(MatrixSource::File(f)), None) => {
                    read_csv_rows(&base.join(f)).map_err(|e| doc.error(&at(name), e))?
                }
                (None, Some(r)) => r.clone(),
                (None, None) => return Ok(None),
            };
            matrix_from_rows(name, &rows)
                .map(Some)
                .map_err(|e| doc.error(&at(name), e.to_string()))
        };
        let a = pick("a", &s.a, &file.a)?;
        let b = pick("b", &s.b, &file.b)?;
        let c = pick("c", &s.c, &file.c)?;
        let d = pick("d", &s.d, &file.d)?;
        let (Some(a), Some(b)) = (a, b) else {
            let missing = if s.a.is_none() && file.a.is_none() {
                "a"
            } else {
                "b"
            };
            return Err(doc.error(
                &at(missing),
                format!("missing: give `{missing}` (rows) here or in `file`"),
            ));
        };
        let dt = match (s.dt, file.dt) {
            (Some(_), Some(_)) => {
                return Err(doc.error(&at("dt"), format!("given here and in {key}.file")))
            }
            (x, y) => x.or(y),
        };
        if let Some(dt) = dt {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(doc.error(
                    &at("dt"),
                    format!("a discrete model's sample time must be finite and positive, got {dt}"),
                ));
            }
        }
        let max = limits.max_dimension as usize;
        for (name, m) in [
            ("a", Some(&a)),
            ("b", Some(&b)),
            ("c", c.as_ref()),
            ("d", d.as_ref()),
        ] {
            if let Some(m) = m {
                if m.nrows() > max || m.ncols() > max {
                    return Err(doc.error(
                        &at(name),
                        format!(
                            "{} x {} is beyond limits.max_dimension = {max}",
                            m.nrows(),
                            m.ncols()
                        ),
                    ));
                }
            }
        }
        let model = model_from_matrices(a, b, c, d, dt).map_err(|e| match &e {
            PlantError::Matrix { name, .. } => doc.error(&at(name), e.to_string()),
            _ => doc.error(key, e.to_string()),
        })?;
        let (nx, nu, ny) = (model.nx(), model.nu(), model.ny());
        let states = check_names(doc, &at("states"), &s.states, nx)?;
        let inputs = check_names(doc, &at("inputs"), &s.inputs, nu)?;
        let outputs = check_names(doc, &at("outputs"), &s.outputs, ny)?;
        let x0 = check_x0(
            doc,
            &at("initial_state"),
            s.initial_state.as_ref(),
            nx,
            vec![0.0; nx],
        )?;
        Ok(PlantModel {
            kind: ModelKind::Linear(model),
            states,
            inputs,
            outputs,
            x0,
        })
    }
}
