//! The `[plant]` table (and `[controller.model]`, with the same keys): one
//! serde-tagged enum over the plant kinds, each kind a struct of its keys.

use super::doc::Doc;
use super::limits::Limits;
use crate::error::{Result, SimError};
use crate::helicopter::HelicopterPlant;
use crate::plant::{LinearPlant, Plant, SimulatedPlant};
use nalgebra::DMatrix;
use recede::model::{linearize, LinearizeSettings};
use recede::{Dynamics, LinearModel};
use recede_plants::helicopter::{Helicopter, HelicopterParams, SensorParams};
use recede_plants::ode::{OdeModel, OdeSpec};
use recede_plants::pendulum::{Pendulum, PendulumParams};
use recede_plants::state_space::{matrix_from_rows, model_from_matrices};
use recede_plants::PlantError;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

mod model_of;
#[allow(unused_imports)]
pub use model_of::*;

/// Largest matrix file read (bytes).
pub const MAX_FILE_BYTES: u64 = 64 << 20;

/// Which plant, with its parameters and initial state.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum PlantSpec {
    /// The inverted pendulum on a cart (Appendix A).
    Pendulum(PendulumSpec),
    /// The Quanser 3DOF helicopter (docs/models.md §2); inputs are thrust deviations
    /// from hover (N), the controller sees the sensed signals.
    Helicopter(HelicopterSpec),
    /// A linear plant from its matrices.
    StateSpace(StateSpaceSpec),
    /// A nonlinear plant from expressions.
    Ode(OdeToml),
}

/// `kind = "pendulum"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PendulumSpec {
    /// Physical parameters (Table A.1 defaults).
    #[serde(default)]
    pub params: PendulumParams,
    /// `[x, xdot, theta, thetadot]` in ft, ft/s, rad, rad/s (default zero: upright).
    #[serde(default)]
    pub initial_state: Option<Vec<f64>>,
}

/// `kind = "helicopter"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HelicopterSpec {
    /// Physical parameters (docs/models.md §2 defaults).
    #[serde(default)]
    pub params: HelicopterParams,
    /// Encoders and derivative filter.
    #[serde(default)]
    pub sensors: SensorParams,
    /// `[theta, thetadot, psi, psidot, phi, phidot]` (rad, rad/s); default:
    /// at rest on the table (theta = -25 deg).
    #[serde(default)]
    pub initial_state: Option<Vec<f64>>,
}

/// A matrix: rows inline, or the name of a CSV file of rows (relative to
/// the scenario file; no header, comma-separated numbers).
#[derive(Debug, Clone, Deserialize)]
#[serde(
    untagged,
    expecting = "an array of rows like [[1.0, 0.0]], or a CSV file name"
)]
pub enum MatrixSource {
    /// `[[a11, a12], [a21, a22]]`.
    Rows(Vec<Vec<f64>>),
    /// `"a.csv"`.
    File(PathBuf),
}

/// `kind = "state_space"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpaceSpec {
    /// A JSON file `{"a": [[..]], "b": .., "c": .., "d": .., "dt": ..}`
    /// (relative to the scenario file) giving the matrices not given here.
    #[serde(default)]
    pub file: Option<PathBuf>,
    /// State matrix (nx x nx), required here or in `file`.
    #[serde(default)]
    pub a: Option<MatrixSource>,
    /// Input matrix (nx x nu), required here or in `file`.
    #[serde(default)]
    pub b: Option<MatrixSource>,
    /// Output matrix (ny x nx); default identity.
    #[serde(default)]
    pub c: Option<MatrixSource>,
    /// Feedthrough (ny x nu); default zero.
    #[serde(default)]
    pub d: Option<MatrixSource>,
    /// Sample time (s) of a discrete model; absent: continuous.
    #[serde(default)]
    pub dt: Option<f64>,
    /// State names (nx).
    #[serde(default)]
    pub states: Option<Vec<String>>,
    /// Input names (nu).
    #[serde(default)]
    pub inputs: Option<Vec<String>>,
    /// Output names (ny).
    #[serde(default)]
    pub outputs: Option<Vec<String>>,
    /// Initial state (default zero).
    #[serde(default)]
    pub initial_state: Option<Vec<f64>>,
}

/// `kind = "ode"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OdeToml {
    /// State names.
    pub states: Vec<String>,
    /// Input names.
    #[serde(default)]
    pub inputs: Vec<String>,
    /// Parameters (constants of the expressions).
    #[serde(default)]
    pub params: BTreeMap<String, f64>,
    /// One right-hand side `dx_i/dt` per state.
    pub rhs: Vec<String>,
    /// Output expressions (default: the states).
    #[serde(default)]
    pub outputs: Option<Vec<String>>,
    /// Names of the outputs (default: the state names when `outputs` is absent).
    #[serde(default)]
    pub output_names: Option<Vec<String>>,
    /// Initial state (default zero).
    #[serde(default)]
    pub initial_state: Option<Vec<f64>>,
}

/// A plant model made from a spec: the dynamics, names and initial state.
#[derive(Debug, Clone)]
pub struct PlantModel {
    /// The dynamics.
    pub kind: ModelKind,
    /// State names (with units where known).
    pub states: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
    /// Output names (empty: unnamed).
    pub outputs: Vec<String>,
    /// The initial state.
    pub x0: Vec<f64>,
}

/// The dynamics of a [`PlantModel`].
#[derive(Debug, Clone)]
pub enum ModelKind {
    /// The pendulum.
    Pendulum(Pendulum),
    /// The helicopter with its sensors.
    Helicopter(Helicopter, HelicopterParams, SensorParams),
    /// A linear model (continuous or discrete).
    Linear(LinearModel),
    /// A compiled text model.
    Ode(OdeModel),
}

impl ModelKind {
    /// The name of the kind, as in files.
    pub fn name(&self) -> &'static str {
        match self {
            ModelKind::Pendulum(_) => "pendulum",
            ModelKind::Helicopter(..) => "helicopter",
            ModelKind::Linear(_) => "state_space",
            ModelKind::Ode(_) => "ode",
        }
    }

    /// `(nx, nu, ny)`.
    pub fn dims(&self) -> (usize, usize, usize) {
        match self {
            ModelKind::Pendulum(p) => (p.nx(), p.nu(), p.ny()),
            ModelKind::Helicopter(h, ..) => (h.nx(), h.nu(), h.ny()),
            ModelKind::Linear(m) => (m.nx(), m.nu(), m.ny()),
            ModelKind::Ode(m) => (m.nx(), m.nu(), m.ny()),
        }
    }
}

fn names(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| s.to_string()).collect()
}

/// Reads a CSV file of numbers (no header) as rows.
fn read_csv_rows(path: &Path) -> std::result::Result<Vec<Vec<f64>>, String> {
    let text = read_bounded(path)?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') {
            continue;
        }
        let row: std::result::Result<Vec<f64>, String> = line
            .split(',')
            .enumerate()
            .map(|(j, f)| {
                f.trim().parse::<f64>().map_err(|_| {
                    format!(
                        "{}:{}: field {}: `{}` is not a number",
                        path.display(),
                        i + 1,
                        j + 1,
                        f.trim()
                    )
                })
            })
            .collect();
        rows.push(row?);
    }
    Ok(rows)
}

/// Reads a text file of at most [`MAX_FILE_BYTES`].
pub fn read_bounded(path: &Path) -> std::result::Result<String, String> {
    let meta = std::fs::metadata(path).map_err(|e| format!("{}: {e}", path.display()))?;
    if meta.len() > MAX_FILE_BYTES {
        return Err(format!(
            "{}: {} bytes, larger than {MAX_FILE_BYTES} bytes",
            path.display(),
            meta.len()
        ));
    }
    std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
struct MatrixFile {
    #[serde(default)]
    a: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    b: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    c: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    d: Option<Vec<Vec<f64>>>,
    #[serde(default)]
    dt: Option<f64>,
}

fn check_x0(
    doc: &Doc<'_>,
    key: &str,
    x0: Option<&Vec<f64>>,
    nx: usize,
    default: Vec<f64>,
) -> Result<Vec<f64>> {
    let Some(x0) = x0 else {
        return Ok(default);
    };
    if x0.len() != nx {
        return Err(doc.error(key, format!("the plant has {nx} states, got {}", x0.len())));
    }
    if let Some(i) = x0.iter().position(|v| !v.is_finite()) {
        return Err(doc.error(&format!("{key}[{i}]"), format!("entry {i} is not finite")));
    }
    Ok(x0.clone())
}

fn check_names(
    doc: &Doc<'_>,
    key: &str,
    list: &Option<Vec<String>>,
    n: usize,
) -> Result<Vec<String>> {
    match list {
        None => Ok(Vec::new()),
        Some(v) if v.len() == n => Ok(v.clone()),
        Some(v) => Err(doc.error(key, format!("{} names for {n} signals", v.len()))),
    }
}

impl PlantModel {
    /// The simulated plant: integrated by RK4 in steps of at most `max_step`
    /// (the pendulum, an ODE), by the helicopter's own RK4, or exactly at the
    /// controller's sample time `ts` (a linear plant).
    ///
    /// # Errors
    /// Plant construction errors (as [`SimError`]).
    pub fn simulated(&self, max_step: f64, ts: f64) -> Result<Box<dyn Plant>> {
        Ok(match &self.kind {
            ModelKind::Pendulum(p) => Box::new(SimulatedPlant::new(*p, &self.x0, max_step)?),
            ModelKind::Helicopter(_, params, sensors) => Box::new(HelicopterPlant::new(
                *params,
                *sensors,
                &self.x0,
                max_step.min(1e-3),
            )?),
            ModelKind::Linear(m) => Box::new(LinearPlant::new(m.clone(), &self.x0, ts)?),
            ModelKind::Ode(m) => Box::new(SimulatedPlant::new(m.clone(), &self.x0, max_step)?),
        })
    }

    /// The linear model for the linear controller: analytic (pendulum,
    /// helicopter) or numerical at the operating point (`x_op`, `u_op`), or
    /// the matrices of a linear plant.
    ///
    /// # Errors
    /// Linearisation errors (lengths, non-finite values).
    pub fn linear(
        &self,
        x_op: &[f64],
        u_op: &[f64],
        analytic: bool,
    ) -> recede::Result<LinearModel> {
        let lin = |d: &dyn DynLin| d.lin(x_op, u_op);
        match &self.kind {
            ModelKind::Pendulum(p) if analytic => p.linear_upright(),
            ModelKind::Helicopter(h, ..) if analytic => {
                let (a, b) = h.hover_jacobian();
                LinearModel::continuous(a, b, DMatrix::identity(6, 6), DMatrix::zeros(6, 2))
            }
            ModelKind::Pendulum(p) => lin(p),
            ModelKind::Helicopter(h, ..) => lin(h),
            ModelKind::Ode(m) => lin(m),
            ModelKind::Linear(m) => Ok(m.clone()),
        }
    }

    /// `|f(x_op, u_op)|_inf`: how far the operating point is from an equilibrium.
    pub fn residual(&self, x_op: &[f64], u_op: &[f64]) -> f64 {
        let (nx, nu, _) = self.kind.dims();
        if x_op.len() != nx || u_op.len() != nu {
            return f64::NAN;
        }
        let mut dx = vec![0.0; nx];
        match &self.kind {
            ModelKind::Pendulum(p) => p.rhs(0.0, x_op, u_op, &[], &mut dx),
            ModelKind::Helicopter(h, ..) => h.rhs(0.0, x_op, u_op, &[], &mut dx),
            ModelKind::Ode(m) => m.rhs(0.0, x_op, u_op, &[], &mut dx),
            ModelKind::Linear(m) if !m.is_discrete() => {
                recede_plants::state_space::StateSpace::new(m.clone()).rhs(
                    0.0,
                    x_op,
                    u_op,
                    &[],
                    &mut dx,
                )
            }
            ModelKind::Linear(m) => {
                // Discrete: distance from a fixed point, x - (A x + B u).
                let s = recede_plants::state_space::StateSpace::new(m.clone());
                s.rhs(0.0, x_op, u_op, &[], &mut dx);
                for (d, x) in dx.iter_mut().zip(x_op) {
                    *d -= x;
                }
            }
        }
        dx.iter().fold(0.0, |m, v| m.max(v.abs()))
    }

    /// The output `g(x_op, u_op)` at the operating point.
    pub fn output_at(&self, x_op: &[f64], u_op: &[f64]) -> Vec<f64> {
        let (_, _, ny) = self.kind.dims();
        let mut y = vec![0.0; ny];
        match &self.kind {
            ModelKind::Pendulum(p) => p.output(0.0, x_op, u_op, &[], &mut y),
            ModelKind::Helicopter(h, ..) => h.output(0.0, x_op, u_op, &[], &mut y),
            ModelKind::Ode(m) => m.output(0.0, x_op, u_op, &[], &mut y),
            ModelKind::Linear(m) => recede_plants::state_space::StateSpace::new(m.clone()).output(
                0.0,
                x_op,
                u_op,
                &[],
                &mut y,
            ),
        }
        y
    }
}

/// Numerical linearisation of any of the nonlinear models.
trait DynLin {
    fn lin(&self, x: &[f64], u: &[f64]) -> recede::Result<LinearModel>;
}

impl<D: Dynamics> DynLin for D {
    fn lin(&self, x: &[f64], u: &[f64]) -> recede::Result<LinearModel> {
        linearize(self, 0.0, x, u, &[], LinearizeSettings::default())
    }
}

/// Maps a plant error to a scenario error at `key`.
pub fn plant_error(doc: &Doc<'_>, key: &str, e: impl std::fmt::Display) -> SimError {
    doc.error(key, e.to_string())
}
