//! Scenarios: a TOML file that names a plant, a controller, a reference and a
//! duration. Plain data; [`Scenario::build`] turns it into executors.
//!
//! ```toml
//! name = "pendulum-linear"
//! [plant]
//! kind = "pendulum"
//! initial_state = [0.0, 0.0, 0.5235987755982988, 0.0]   # theta = 30 deg
//! [controller]
//! kind = "linear"
//! dt = 0.1
//! horizon = 40
//! q = [1.0, 1.0, 1.0, 1.0]
//! r = [1.0]
//! [simulation]
//! duration = 10.0
//! ```

use crate::error::{Result, SimError};
use crate::helicopter::HelicopterPlant;
use crate::plant::{Plant, SimulatedPlant};
use crate::sim::{Constant, Reference};
use recede::integrate::IntegratorKind;
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::model::{linearize, LinearizeSettings};
use recede::nonlinear::{
    Iterations, NonlinearMpc, NonlinearMpcSettings, SecondOrderForm, Sensitivity,
};
use recede::qp::Backend;
use recede::{Controller, Dynamics, LinearModel};
use recede_plants::helicopter::{Helicopter, HelicopterParams, SensorParams};
use recede_plants::pendulum::{Pendulum, PendulumParams};
use serde::Deserialize;
use std::path::Path;

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (defaults to the file stem).
    #[serde(default)]
    pub name: Option<String>,
    /// One line saying what the scenario shows.
    #[serde(default)]
    pub description: Option<String>,
    /// The plant.
    pub plant: PlantSpec,
    /// The controller.
    pub controller: ControllerSpec,
    /// Duration and plant integration.
    pub simulation: SimulationSpec,
    /// The output reference (default: zero).
    #[serde(default)]
    pub reference: ReferenceSpec,
}

/// Which plant, with its parameters and initial state.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum PlantSpec {
    /// The inverted pendulum on a cart (Appendix A).
    Pendulum {
        /// Physical parameters (Table A.1 defaults).
        #[serde(default)]
        params: PendulumParams,
        /// `[x, xdot, theta, thetadot]` in ft, ft/s, rad, rad/s.
        initial_state: Vec<f64>,
    },
    /// The Quanser 3DOF helicopter (docs/models.md §2); inputs are thrust deviations
    /// from hover (N), the controller sees the sensed signals.
    Helicopter {
        /// Physical parameters (docs/models.md §2 defaults).
        #[serde(default)]
        params: HelicopterParams,
        /// Encoders and derivative filter.
        #[serde(default)]
        sensors: SensorParams,
        /// `[theta, thetadot, psi, psidot, phi, phidot]` (rad, rad/s);
        /// default: at rest on the table (theta = -25 deg).
        #[serde(default)]
        initial_state: Option<Vec<f64>>,
    },
}

/// How the controller's linear model is obtained.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Linearization {
    /// Numerical Jacobians of the nonlinear plant at the operating point (`dlinmod`).
    #[default]
    Numerical,
    /// The plant's analytic linear model (A.17 for the pendulum).
    Analytic,
}

/// How the continuous model is discretised.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Discretization {
    /// Zero-order hold (matrix exponential).
    #[default]
    Zoh,
    /// Forward Euler.
    Euler,
}

/// The controller.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerSpec {
    /// `"linear"` (linear MPC of a linearisation) or `"nonlinear"` (nonlinear
    /// MPC of the plant model, predicting with its second-order form).
    pub kind: String,
    /// Sample time Ts (s).
    pub dt: f64,
    /// Prediction horizon l (steps).
    pub horizon: usize,
    /// Control horizon m (default: l).
    #[serde(default)]
    pub control_horizon: Option<usize>,
    /// Diagonal of Q (one per output).
    pub q: Vec<f64>,
    /// Diagonal of R (one per input).
    pub r: Vec<f64>,
    /// Diagonal of the move penalty S (optional).
    #[serde(default)]
    pub s: Option<Vec<f64>>,
    /// Controls applied per solve, N (default 1).
    #[serde(default)]
    pub applied: Option<usize>,
    /// Linear model source (default numerical).
    #[serde(default)]
    pub linearization: Linearization,
    /// Discretisation (default ZOH).
    #[serde(default)]
    pub discretization: Discretization,
    /// Operating point state for the linearisation (default: zero).
    #[serde(default)]
    pub operating_state: Option<Vec<f64>>,
    /// Constraints; absent for the unconstrained (least-squares) controller.
    #[serde(default)]
    pub constraints: Option<ConstraintSpec>,
    /// Basis of the control history, e.g. `{ kind = "legendre", counts = 10 }`
    /// (absent: plain pulses). See [`recede::basis::BasisSpec`].
    #[serde(default)]
    pub basis: Option<recede::basis::BasisSpec>,
    /// Nonlinear MPC: prediction integrator, "euler", "rk4" or "pc4" (default pc4).
    #[serde(default)]
    pub integrator: Option<String>,
    /// Nonlinear MPC: perturbation size in control units (default 1).
    #[serde(default)]
    pub perturbation: Option<f64>,
    /// Nonlinear MPC: "forward" (default) or "central" differences.
    #[serde(default)]
    pub sensitivity: Option<String>,
    /// Nonlinear MPC: indices of angle outputs whose errors are wrapped
    /// (default for the pendulum: `[2]`, theta).
    #[serde(default)]
    pub angle_outputs: Option<Vec<usize>>,
    /// Nonlinear MPC: integrator steps per sample in the prediction (default 1).
    #[serde(default)]
    pub prediction_substeps: Option<usize>,
    /// Nonlinear MPC: linearisations per control step (default 1).
    #[serde(default)]
    pub max_iterations: Option<usize>,
}

const NONLINEAR_KEYS: [&str; 6] = [
    "integrator",
    "perturbation",
    "sensitivity",
    "angle_outputs",
    "prediction_substeps",
    "max_iterations",
];

impl ControllerSpec {
    fn nonlinear_keys_given(&self) -> Option<&'static str> {
        let given = [
            self.integrator.is_some(),
            self.perturbation.is_some(),
            self.sensitivity.is_some(),
            self.angle_outputs.is_some(),
            self.prediction_substeps.is_some(),
            self.max_iterations.is_some(),
        ];
        given.iter().position(|&g| g).map(|i| NONLINEAR_KEYS[i])
    }
}

/// Limits of a constrained controller; `inf`/`-inf` and absent mean none.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Input lower limits (nu).
    #[serde(default)]
    pub u_min: Option<Vec<f64>>,
    /// Input upper limits (nu).
    #[serde(default)]
    pub u_max: Option<Vec<f64>>,
    /// Lower limits on `u(k+i) - u(k+i-1)` (nu).
    #[serde(default)]
    pub du_min: Option<Vec<f64>>,
    /// Upper limits on the moves (nu).
    #[serde(default)]
    pub du_max: Option<Vec<f64>>,
    /// Output lower limits over the horizon (ny).
    #[serde(default)]
    pub y_min: Option<Vec<f64>>,
    /// Output upper limits (ny).
    #[serde(default)]
    pub y_max: Option<Vec<f64>>,
    /// Soften the output limits (slack variables) so an infeasible QP never stops the loop.
    #[serde(default)]
    pub soft: bool,
    /// QP backend: "builtin" (default), "clarabel", "osqp".
    #[serde(default)]
    pub backend: Option<String>,
}

impl ConstraintSpec {
    /// The library constraints (validated against the model later, by the controller).
    ///
    /// # Errors
    /// [`recede::MpcError::Setting`] for an unknown backend name.
    pub fn build(&self) -> recede::Result<Constraints> {
        let v = |o: &Option<Vec<f64>>| o.clone().unwrap_or_default();
        let backend = match &self.backend {
            Some(name) => name.parse::<Backend>()?,
            None => Backend::default(),
        };
        Ok(Constraints {
            u_min: v(&self.u_min),
            u_max: v(&self.u_max),
            du_min: v(&self.du_min),
            du_max: v(&self.du_max),
            y_min: v(&self.y_min),
            y_max: v(&self.y_max),
            soft_outputs: self.soft.then(SoftPenalty::default),
            backend,
        })
    }
}

/// Duration and plant integration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationSpec {
    /// Simulated time (s).
    pub duration: f64,
    /// Plant integration steps per controller sample (default 10).
    #[serde(default)]
    pub substeps: Option<usize>,
}

/// The output reference: constant, or piecewise constant by a schedule.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    /// The reference (ny); default zero. Before the first schedule entry.
    #[serde(default)]
    pub value: Option<Vec<f64>>,
    /// Steps: from time `t` on the reference is `value` (entries sorted by `t`).
    #[serde(default)]
    pub schedule: Option<Vec<ScheduleStep>>,
}

/// One step of a scheduled reference.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScheduleStep {
    /// Start time (s).
    pub t: f64,
    /// The reference from `t` on (ny).
    pub value: Vec<f64>,
}

/// A piecewise-constant reference: `steps[i].1` from `steps[i].0` on, `initial` before.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Before the first step.
    pub initial: Vec<f64>,
    /// `(start time, value)`, sorted by time.
    pub steps: Vec<(f64, Vec<f64>)>,
}

impl Reference for Schedule {
    fn at(&self, t: f64, r: &mut [f64]) {
        let v = self
            .steps
            .iter()
            .rev()
            .find(|(t0, _)| t >= *t0)
            .map_or(&self.initial, |(_, v)| v);
        r.copy_from_slice(v);
    }
}

/// A scenario made runnable.
pub struct Built {
    /// The plant at its initial state.
    pub plant: Box<dyn Plant>,
    /// The controller.
    pub controller: Box<dyn Controller>,
    /// The reference.
    pub reference: Box<dyn Reference>,
    /// Duration (s).
    pub duration: f64,
    /// Names of the states (for CSV headers and plots).
    pub state_names: Vec<String>,
    /// Names of the inputs.
    pub input_names: Vec<String>,
}

impl Scenario {
    /// Reads and parses a scenario file.
    ///
    /// # Errors
    /// [`SimError::Io`] if the file cannot be read, [`SimError::Scenario`]
    /// with the line and key of the problem if it is malformed or invalid.
    pub fn load(path: &Path) -> Result<(Scenario, String)> {
        let src = std::fs::read_to_string(path).map_err(|source| SimError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let sc = Self::parse(&src, path)?;
        Ok((sc, src))
    }

    /// Parses scenario text; `path` is used in error messages.
    ///
    /// # Errors
    /// [`SimError::Scenario`] naming the line and key.
    pub fn parse(src: &str, path: &Path) -> Result<Scenario> {
        let mut sc: Scenario = toml::from_str(src).map_err(|e| {
            let line = e
                .span()
                .map(|s| src[..s.start.min(src.len())].matches('\n').count() + 1)
                .unwrap_or(0);
            let key = e.span().map(|s| key_at(src, s.start)).unwrap_or_default();
            SimError::Scenario {
                path: path.to_path_buf(),
                line,
                key,
                reason: e.message().to_string(),
            }
        })?;
        if sc.name.is_none() {
            sc.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        sc.validate(src, path)?;
        Ok(sc)
    }

    fn validate(&self, src: &str, path: &Path) -> Result<()> {
        let err = |key: &str, reason: String| SimError::Scenario {
            path: path.to_path_buf(),
            line: line_of(src, key),
            key: key.to_string(),
            reason,
        };
        let c = &self.controller;
        if c.kind != "linear" && c.kind != "nonlinear" {
            return Err(err(
                "controller.kind",
                format!(
                    "unknown controller kind {:?} (expected \"linear\" or \"nonlinear\")",
                    c.kind
                ),
            ));
        }
        if c.kind == "linear" {
            if let Some(key) = c.nonlinear_keys_given() {
                return Err(err(
                    &format!("controller.{key}"),
                    "only the nonlinear controller has this setting".into(),
                ));
            }
        }
        if !(c.dt.is_finite() && c.dt > 0.0) {
            return Err(err(
                "controller.dt",
                format!("must be positive, got {}", c.dt),
            ));
        }
        let d = self.simulation.duration;
        if !(d.is_finite() && d > 0.0) {
            return Err(err(
                "simulation.duration",
                format!("must be positive, got {d}"),
            ));
        }
        if self.simulation.substeps == Some(0) {
            return Err(err("simulation.substeps", "must be at least 1".into()));
        }
        let (name, nx, initial_state) = match &self.plant {
            PlantSpec::Pendulum { initial_state, .. } => ("pendulum", 4, Some(initial_state)),
            PlantSpec::Helicopter { initial_state, .. } => {
                ("helicopter", 6, initial_state.as_ref())
            }
        };
        if let Some(x0) = initial_state {
            if x0.len() != nx {
                return Err(err(
                    "plant.initial_state",
                    format!("the {name} has {nx} states, got {}", x0.len()),
                ));
            }
            if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
                return Err(err(
                    "plant.initial_state",
                    format!("entry {i} is not finite"),
                ));
            }
        }
        if let Some(steps) = &self.reference.schedule {
            for (i, s) in steps.iter().enumerate() {
                if !s.t.is_finite() || (i > 0 && s.t < steps[i - 1].t) {
                    return Err(err(
                        "reference.schedule",
                        format!(
                            "step {i}: times must be finite and non-decreasing, got {}",
                            s.t
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Builds the plant, controller and reference.
    ///
    /// # Errors
    /// [`SimError::Scenario`] for settings the core library rejects (weights,
    /// dimensions), with the line of the offending key; plant errors.
    pub fn build(&self, src: &str, path: &Path) -> Result<Built> {
        let wrap = |key: &str, e: recede::MpcError| SimError::Scenario {
            path: path.to_path_buf(),
            line: line_of(src, key),
            key: key.to_string(),
            reason: e.to_string(),
        };
        let c = &self.controller;
        let substeps = self.simulation.substeps.unwrap_or(10);
        if substeps == 0 {
            return Err(wrap(
                "simulation.substeps",
                recede::MpcError::setting("substeps", "must be at least 1"),
            ));
        }
        let max_step = c.dt / substeps as f64;
        if c.kind == "nonlinear" {
            let PlantSpec::Pendulum {
                params,
                initial_state,
            } = &self.plant
            else {
                return Err(wrap(
                    "controller.kind",
                    recede::MpcError::setting(
                        "kind",
                        "the nonlinear controller of a scenario is available for the pendulum plant",
                    ),
                ));
            };
            let pend = Pendulum::new(*params)?;
            let plant = SimulatedPlant::new(pend, initial_state, max_step).map_err(|e| {
                let key = match &e {
                    recede::MpcError::Setting { .. } => "controller.dt",
                    _ => "plant.initial_state",
                };
                wrap(key, e)
            })?;
            let controller = self.build_nonlinear(pend, &wrap)?;
            let reference = self.reference(4, &wrap)?;
            return Ok(Built {
                plant: Box::new(plant),
                controller,
                reference,
                duration: self.simulation.duration,
                state_names: ["x (ft)", "xdot (ft/s)", "theta (rad)", "thetadot (rad/s)"]
                    .map(String::from)
                    .to_vec(),
                input_names: vec!["u (lbf)".to_string()],
            });
        }
        let (plant, cont, state_names, input_names): (Box<dyn Plant>, _, &[&str], &[&str]) =
            match &self.plant {
                PlantSpec::Pendulum {
                    params,
                    initial_state,
                } => {
                    let pend = Pendulum::new(*params)?;
                    let cont = match c.linearization {
                        Linearization::Analytic => pend.linear_upright(),
                        Linearization::Numerical => numerical(&pend, c, 4),
                    };
                    let plant =
                        SimulatedPlant::new(pend, initial_state, max_step).map_err(|e| {
                            let key = match &e {
                                recede::MpcError::Setting { .. } => "controller.dt",
                                _ => "plant.initial_state",
                            };
                            wrap(key, e)
                        })?;
                    (
                        Box::new(plant),
                        cont,
                        &["x (ft)", "xdot (ft/s)", "theta (rad)", "thetadot (rad/s)"],
                        &["u (lbf)"],
                    )
                }
                PlantSpec::Helicopter {
                    params,
                    sensors,
                    initial_state,
                } => {
                    let heli = Helicopter::new(*params)?;
                    let x0 = initial_state
                        .clone()
                        .unwrap_or_else(|| heli.rest_state().to_vec());
                    let plant = HelicopterPlant::new(*params, *sensors, &x0, max_step.min(1e-3))?;
                    let cont = match c.linearization {
                        Linearization::Analytic => {
                            let (a, b) = heli.hover_jacobian();
                            LinearModel::continuous(
                                a,
                                b,
                                nalgebra::DMatrix::identity(6, 6),
                                nalgebra::DMatrix::zeros(6, 2),
                            )
                        }
                        Linearization::Numerical => numerical(&heli, c, 6),
                    };
                    (
                        Box::new(plant),
                        cont,
                        &[
                            "theta (rad)",
                            "thetadot (rad/s)",
                            "psi (rad)",
                            "psidot (rad/s)",
                            "phi (rad)",
                            "phidot (rad/s)",
                        ],
                        &["u1 (N)", "u2 (N)"],
                    )
                }
            };
        let cont = cont.map_err(|e| wrap("controller.operating_state", e))?;
        let model =
            discretize(&cont, c.dt, c.discretization).map_err(|e| wrap("controller.dt", e))?;
        let ny = model.ny();
        if c.q.len() != ny {
            return Err(wrap(
                "controller.q",
                recede::MpcError::dim("Q diagonal", ny, c.q.len()),
            ));
        }
        if c.r.len() != model.nu() {
            return Err(wrap(
                "controller.r",
                recede::MpcError::dim("R diagonal", model.nu(), c.r.len()),
            ));
        }
        let mut weights = Weights::diagonal(&c.q, &c.r);
        if let Some(s) = &c.s {
            weights = weights.with_move_penalty(s);
        }
        weights.validate(ny, model.nu()).map_err(|e| {
            let key = match &e {
                recede::MpcError::Weight { what, .. } if what.starts_with('R') => "controller.r",
                recede::MpcError::Weight { what, .. } if what.starts_with('S') => "controller.s",
                _ => "controller.q",
            };
            wrap(key, e)
        })?;
        let settings = LinearMpcSettings {
            horizon: c.horizon,
            control_horizon: c.control_horizon.unwrap_or(c.horizon),
            weights: Some(weights),
            applied: c.applied.unwrap_or(1),
            prestabilize: None,
            constraints: match &c.constraints {
                Some(spec) => Some(
                    spec.build()
                        .map_err(|e| wrap("controller.constraints", e))?,
                ),
                None => None,
            },
            basis: c.basis.clone(),
        };
        let controller = LinearMpc::new(model, settings).map_err(|e| {
            let key = match &e {
                recede::MpcError::Setting { name, .. } => format!("controller.{name}"),
                _ => "controller".into(),
            };
            wrap(&key, e)
        })?;
        let reference = self.reference(ny, &wrap)?;
        Ok(Built {
            plant,
            controller: Box::new(controller),
            reference,
            duration: self.simulation.duration,
            state_names: state_names.iter().map(|s| s.to_string()).collect(),
            input_names: input_names.iter().map(|s| s.to_string()).collect(),
        })
    }

    /// The reference of the scenario (constant or a schedule of steps) for `ny` outputs.
    fn reference(
        &self,
        ny: usize,
        wrap: &dyn Fn(&str, recede::MpcError) -> SimError,
    ) -> Result<Box<dyn Reference>> {
        let initial = self
            .reference
            .value
            .clone()
            .unwrap_or_else(|| vec![0.0; ny]);
        if initial.len() != ny {
            return Err(wrap(
                "reference.value",
                recede::MpcError::dim("reference", ny, initial.len()),
            ));
        }
        let reference: Box<dyn Reference> = match &self.reference.schedule {
            None => Box::new(Constant(initial)),
            Some(steps) => {
                let mut out = Vec::with_capacity(steps.len());
                for (i, s) in steps.iter().enumerate() {
                    if s.value.len() != ny {
                        return Err(wrap(
                            "reference.schedule",
                            recede::MpcError::dim(
                                format!("reference schedule step {i}"),
                                ny,
                                s.value.len(),
                            ),
                        ));
                    }
                    out.push((s.t, s.value.clone()));
                }
                Box::new(Schedule {
                    initial,
                    steps: out,
                })
            }
        };
        Ok(reference)
    }

    /// Nonlinear MPC of the pendulum, predicting with its second-order form.
    fn build_nonlinear(
        &self,
        pend: Pendulum,
        wrap: &dyn Fn(&str, recede::MpcError) -> SimError,
    ) -> Result<Box<dyn Controller>> {
        let c = &self.controller;
        let (ny, nu) = (4, 1);
        if c.q.len() != ny {
            return Err(wrap(
                "controller.q",
                recede::MpcError::dim("Q diagonal", ny, c.q.len()),
            ));
        }
        if c.r.len() != nu {
            return Err(wrap(
                "controller.r",
                recede::MpcError::dim("R diagonal", nu, c.r.len()),
            ));
        }
        let mut weights = Weights::diagonal(&c.q, &c.r);
        if let Some(s) = &c.s {
            weights = weights.with_move_penalty(s);
        }
        let integrator = match &c.integrator {
            Some(name) => name
                .parse::<IntegratorKind>()
                .map_err(|e| wrap("controller.integrator", e))?,
            None => IntegratorKind::Pc4,
        };
        let sensitivity = match c.sensitivity.as_deref().map(str::trim) {
            None | Some("forward") => Sensitivity::Forward,
            Some("central") => Sensitivity::Central,
            Some(other) => {
                return Err(wrap(
                    "controller.sensitivity",
                    recede::MpcError::setting(
                        "sensitivity",
                        format!("unknown {other:?}; expected \"forward\" or \"central\""),
                    ),
                ))
            }
        };
        let defaults = NonlinearMpcSettings::default();
        let settings = NonlinearMpcSettings {
            dt: c.dt,
            horizon: c.horizon,
            control_horizon: c.control_horizon.unwrap_or(c.horizon),
            weights: Some(weights),
            applied: c.applied.unwrap_or(1),
            integrator,
            substeps: c.prediction_substeps.unwrap_or(1),
            perturbation: c.perturbation.unwrap_or(defaults.perturbation),
            sensitivity,
            constraints: match &c.constraints {
                Some(spec) => Some(
                    spec.build()
                        .map_err(|e| wrap("controller.constraints", e))?,
                ),
                None => None,
            },
            angle_outputs: c.angle_outputs.clone().unwrap_or_else(|| vec![2]),
            basis: c.basis.clone(),
            iterations: Iterations {
                max_iterations: c.max_iterations.unwrap_or(1),
                ..Iterations::default()
            },
            ..defaults
        };
        let mpc = NonlinearMpc::new(SecondOrderForm::interleaved(pend), settings).map_err(|e| {
            let key = match &e {
                recede::MpcError::Setting { name, .. } => match name.as_str() {
                    "substeps" => "controller.prediction_substeps".to_string(),
                    "iterations.max_iterations" => "controller.max_iterations".to_string(),
                    n => format!("controller.{n}"),
                },
                recede::MpcError::Weight { what, .. } if what.starts_with('R') => {
                    "controller.r".into()
                }
                recede::MpcError::Weight { what, .. } if what.starts_with('S') => {
                    "controller.s".into()
                }
                recede::MpcError::Weight { .. } => "controller.q".into(),
                _ => "controller".into(),
            };
            wrap(&key, e)
        })?;
        Ok(Box::new(mpc))
    }

    /// The path-less name of the scenario.
    pub fn name(&self) -> &str {
        self.name.as_deref().unwrap_or("scenario")
    }
}

/// The dotted key of the TOML entry on the line holding byte `offset`
/// (`section.key`; the section from the last `[header]` above it).
fn key_at(src: &str, offset: usize) -> String {
    let offset = offset.min(src.len());
    let mut section = String::new();
    let mut start = 0;
    for line in src.split_inclusive('\n') {
        let end = start + line.len();
        let t = line.trim();
        if t.starts_with('[') && !t.starts_with("[[") {
            if let Some(h) = t.strip_prefix('[').and_then(|r| r.split(']').next()) {
                section = h.trim().to_string();
            }
        }
        if offset < end || end == src.len() {
            return match line.split_once('=') {
                Some((lhs, _)) if !t.starts_with('[') => {
                    let k = lhs.trim().trim_matches('"');
                    if section.is_empty() {
                        k.to_string()
                    } else {
                        format!("{section}.{k}")
                    }
                }
                _ => section,
            };
        }
        start = end;
    }
    section
}

/// The numerical linearisation at the controller's operating state (default zero), zero input.
fn numerical<D: Dynamics>(model: &D, c: &ControllerSpec, nx: usize) -> recede::Result<LinearModel> {
    let x_op = c.operating_state.clone().unwrap_or_else(|| vec![0.0; nx]);
    linearize(
        model,
        0.0,
        &x_op,
        &vec![0.0; model.nu()],
        &[],
        LinearizeSettings::default(),
    )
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

/// The 1-based line on which the dotted `key` (e.g. "controller.q") is set in
/// `src`, or 0 if it is not found (a missing key).
pub fn line_of(src: &str, key: &str) -> usize {
    let (table, leaf) = match key.rsplit_once('.') {
        Some((t, l)) => (t, l),
        None => ("", key),
    };
    let mut current = String::new();
    let mut table_line = 0;
    for (i, line) in src.lines().enumerate() {
        let s = line.trim();
        if let Some(h) = s.strip_prefix('[') {
            current = h.trim_end_matches(']').trim().to_string();
            if current == key {
                return i + 1;
            }
            if current == table {
                table_line = i + 1;
            }
            continue;
        }
        if current == table {
            if let Some((k, _)) = s.split_once('=') {
                if k.trim() == leaf {
                    return i + 1;
                }
            }
        }
    }
    table_line
}
