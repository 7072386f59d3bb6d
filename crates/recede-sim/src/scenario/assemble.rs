//! Building a scenario's plant, controller, estimator and reference (Scenario

use super::*;

impl Scenario {
    /// Builds the plant, controller and reference.
    ///
    /// # Errors
    /// [`SimError::Scenario`] for settings the checks or the core library
    /// reject (sizes beyond the limits, weights, dimensions), with the line
    /// of the offending key; plant errors.
    pub fn build(&self, src: &str, path: &Path) -> Result<Built> {
        let doc = Doc::parse(src, path)?;
        let samples = self.validate(&doc)?;
        let base = path.parent().unwrap_or(Path::new("."));
        let lim = &self.limits;
        let c = self.controller.common();
        let plant_model = self.plant.model(&doc, "plant", base, lim)?;
        let ctrl_model = match c.model {
            Some(m) => m.model(&doc, "controller.model", base, lim)?,
            None => plant_model.clone(),
        };
        let (cnx, cnu, cny) = ctrl_model.kind.dims();
        let bytes = controller::check_sizes(&self.controller, &doc, (cnx, cnu, cny), lim)?;
        let substeps = self.simulation.substeps.unwrap_or(10);
        let max_step = c.dt / substeps as f64;
        let plant = plant_model
            .simulated(max_step, c.dt)
            .map_err(|e| doc.error("plant", e.to_string()))?;
        if plant.ny() != cnx || plant.nu() != cnu {
            let key = if c.model.is_some() {
                "controller.model"
            } else {
                "plant"
            };
            return Err(doc.error(
                key,
                format!(
                    "the controller's model has {cnx} states and {cnu} inputs; the plant measures \
                     {} signals and takes {} inputs",
                    plant.ny(),
                    plant.nu()
                ),
            ));
        }
        if self.bounds.is_some()
            && self
                .estimator
                .as_ref()
                .is_some_and(|e| e.kind != EstimatorKind::None)
        {
            return Err(doc.error(
                "bounds",
                "a [bounds] schedule is not supported together with an [estimator] yet: \
                 give fixed limits in [controller.constraints] or drop the estimator"
                    .to_string(),
            ));
        }
        let (controller, plant, estimates, sensed, est_summary) = match &self.estimator {
            Some(e) if e.kind != EstimatorKind::None => {
                let built = estimator::build(
                    e,
                    &doc,
                    estimator::Context {
                        controller: &self.controller,
                        plant_model: &plant_model,
                        ctrl_model: &ctrl_model,
                        plant,
                        limits: lim,
                        noise_std: self
                            .disturbance
                            .as_ref()
                            .and_then(|d| d.noise_std.as_deref()),
                    },
                )?;
                (
                    built.controller,
                    built.plant,
                    Some(built.tap),
                    built.sensed,
                    built.summary,
                )
            }
            _ => (
                controller::build(
                    &self.controller,
                    &doc,
                    &ctrl_model,
                    self.bounds.as_ref(),
                    lim,
                )?,
                plant,
                None,
                None,
                "none: the controller sees the plant's state".to_string(),
            ),
        };
        let reference = self.reference.build(&doc, cny, base, lim)?;
        let plant: Box<dyn Plant> = match &self.disturbance {
            None => plant,
            Some(d) => {
                let input = d.input.clone().unwrap_or_default();
                let noise = d.noise_std.clone().unwrap_or_default();
                Box::new(
                    Disturbed::new(plant, input, d.input_from, noise, d.seed).map_err(|e| {
                        let key = match &e {
                            recede::MpcError::Dimension { what, .. } if what.contains("noise") => {
                                "disturbance.noise_std"
                            }
                            recede::MpcError::Setting { name, .. } if name == "noise_std" => {
                                "disturbance.noise_std"
                            }
                            recede::MpcError::Setting { .. } => "disturbance.input_from",
                            _ => "disturbance.input",
                        };
                        doc.error(key, e.to_string())
                    })?,
                )
            }
        };
        let outputs = if ctrl_model.outputs.len() == cny {
            ctrl_model.outputs.clone()
        } else {
            plant_model.outputs.clone()
        };
        let columns = Columns {
            states: plant_model.states.clone(),
            outputs,
            inputs: plant_model.inputs.clone(),
        };
        let (nx, nu, ny) = plant_model.kind.dims();
        let mut summary = vec![
            ("name".to_string(), self.name().to_string()),
            (
                "plant".into(),
                format!(
                    "{} (nx = {nx}, nu = {nu}, ny = {ny})",
                    plant_model.kind.name()
                ),
            ),
            (
                "controller".into(),
                format!(
                    "{} MPC, Ts = {} s, l = {}, m = {}, N = {}, {}",
                    self.controller.kind(),
                    c.dt,
                    c.horizon,
                    c.control_horizon,
                    c.applied,
                    if c.constraints.is_some() {
                        "constrained (QP every step)"
                    } else {
                        "unconstrained"
                    }
                ),
            ),
            (
                "controller model".into(),
                match c.model {
                    Some(m) => format!("{} (model mismatch: [controller.model])", m.kind()),
                    None => "the plant's".into(),
                },
            ),
            (
                "run".into(),
                format!(
                    "{} s: {samples} samples, {substeps} plant steps each",
                    self.simulation.duration
                ),
            ),
            ("reference".into(), self.reference.describe()),
            (
                "condensed matrices".into(),
                format!("about {:.2} MiB", bytes as f64 / (1u64 << 20) as f64),
            ),
        ];
        if let ControllerSpec::Linear(s) = &self.controller {
            if let Some(op) = &s.operating_point {
                let x = op.x.clone().unwrap_or_else(|| vec![0.0; cnx]);
                let u = op.u.clone().unwrap_or_else(|| vec![0.0; cnu]);
                summary.push((
                    "operating point".into(),
                    format!(
                        "x = {x:?}, u = {u:?}, |f(x, u)| = {:.3e} (0 at an equilibrium)",
                        ctrl_model.residual(&x, &u)
                    ),
                ));
            }
        }
        summary.push(("estimator".into(), est_summary));
        if let Some(d) = &self.disturbance {
            summary.push((
                "disturbance".into(),
                format!(
                    "input {:?} from t = {} s, noise std {:?} (seed {})",
                    d.input, d.input_from, d.noise_std, d.seed
                ),
            ));
        }
        Ok(Built {
            plant,
            controller,
            reference,
            duration: self.simulation.duration,
            state_names: columns_or(&plant_model.states, "x", nx),
            input_names: columns_or(&plant_model.inputs, "u", nu),
            columns,
            summary,
            estimates,
            sensed,
        })
    }
}
