//! Scenarios: a TOML file that names a plant, a controller, a reference and a
//! duration. Plain data; [`Scenario::build`] turns it into executors. The
//! complete reference of the keys is `docs/scenarios.md`.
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
//!
//! The file is parsed once into a spanned document ([`doc::Doc`], shared with
//! drop studies), so every error names `file:line: key`. Plant and controller
//! kinds are serde-tagged enums ([`PlantSpec`], [`ControllerSpec`]) of
//! structs with `deny_unknown_fields`: a key the kind does not have is an
//! error naming it. Every size and count is checked against [`Limits`]
//! before anything is allocated.

pub mod controller;
pub mod doc;
pub mod estimator;
pub mod limits;
pub mod plant;
pub mod reference;

pub use controller::{
    discretize, ConstraintSpec, ControllerSpec, Discretization, LinearSpec, Linearization,
    NonlinearSpec, Offset, OperatingPoint,
};
pub use estimator::{EstimateTap, EstimatorKind, EstimatorSpec};
pub use limits::Limits;
pub use plant::{
    HelicopterSpec, MatrixSource, ModelKind, OdeToml, PendulumSpec, PlantModel, PlantSpec,
    StateSpaceSpec,
};
pub use reference::{
    BoundSteps, BoundsSpec, PiecewiseLinear, ReferenceSpec, Schedule, Scheduled, TimedBounds,
    TimedValue,
};

use crate::error::{Result, SimError};
use crate::output::Columns;
use crate::plant::{Disturbed, Plant};
use crate::sim::Reference;
use doc::Doc;
use recede::Controller;
use serde::{de::DeserializeOwned, Deserialize};
use std::path::Path;

mod assemble;
#[allow(unused_imports)]
pub use assemble::*;

/// What a TOML file of this project is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FileKind {
    /// A closed-loop run (`recede run`).
    Scenario,
    /// A parafoil drop study (`recede drop`).
    Study,
}

/// The optional top-level `kind` of a scenario file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ScenarioTag {
    /// `kind = "scenario"`.
    Scenario,
}

/// What `doc` is: `kind = "study"` / `"scenario"` at the top, else a study
/// if it has the tables only studies have (`guidance`, `points`, `winds`,
/// `lidar`) and no `plant`.
///
/// # Errors
/// [`SimError::Scenario`] for an unknown top-level `kind`.
pub fn detect(doc: &Doc<'_>) -> Result<FileKind> {
    match doc.str_at("kind") {
        Some("study") => Ok(FileKind::Study),
        Some("scenario") => Ok(FileKind::Scenario),
        Some(other) => Err(doc.error(
            "kind",
            format!("unknown file kind {other:?} (expected \"scenario\" or \"study\")"),
        )),
        None => {
            let study_only = ["guidance", "points", "winds", "lidar"]
                .iter()
                .any(|k| doc.has(k));
            Ok(if study_only && !doc.has("plant") {
                FileKind::Study
            } else {
                FileKind::Scenario
            })
        }
    }
}

/// Deserialises `doc` into `T`; when serde reports an error against a whole
/// tagged table (it buffers those), the variant's own struct is
/// deserialised from that table to find the exact key. `refine` lists the
/// tagged tables and how to check each.
///
/// # Errors
/// [`SimError::Scenario`] with the line and key.
pub fn load_typed<T: DeserializeOwned>(doc: &Doc<'_>, refine: &[(&str, Refiner)]) -> Result<T> {
    let e = match doc.deserialize::<T>() {
        Ok(v) => return Ok(v),
        Err(e) => e,
    };
    for (key, f) in refine {
        if let Some(err) = f(doc, key) {
            return Err(doc.error_from(&err, key));
        }
    }
    Err(e)
}

/// As [`load_typed`], with the top-level keys `without` left out (read
/// separately by the caller).
///
/// # Errors
/// As [`load_typed`].
pub fn load_typed_without<T: DeserializeOwned>(
    doc: &Doc<'_>,
    without: &[&str],
    refine: &[(&str, Refiner)],
) -> Result<T> {
    let e = match doc.deserialize_root::<T>(without) {
        Ok(v) => return Ok(v),
        Err(e) => e,
    };
    for (key, f) in refine {
        if let Some(err) = f(doc, key) {
            return Err(doc.error_from(&err, key));
        }
    }
    Err(doc.error_from(&e, ""))
}

/// Deserialises the variant struct of the tagged table at a key; `Some`
/// with its error if it fails.
pub type Refiner = fn(&Doc<'_>, &str) -> Option<toml::de::Error>;

fn variant<T: DeserializeOwned>(doc: &Doc<'_>, key: &str) -> Option<toml::de::Error> {
    doc.deserialize_at::<T>(key, &["kind"])?.err()
}

/// [`Refiner`] of a `[plant]`-like table.
pub fn refine_plant(doc: &Doc<'_>, key: &str) -> Option<toml::de::Error> {
    match doc.str_at(&format!("{key}.kind"))? {
        "pendulum" => variant::<PendulumSpec>(doc, key),
        "helicopter" => variant::<HelicopterSpec>(doc, key),
        "state_space" => variant::<StateSpaceSpec>(doc, key),
        "ode" => variant::<OdeToml>(doc, key),
        _ => None,
    }
}

/// [`Refiner`] of the `[controller]` table.
pub fn refine_controller(doc: &Doc<'_>, key: &str) -> Option<toml::de::Error> {
    match doc.str_at(&format!("{key}.kind"))? {
        "linear" => variant::<LinearSpec>(doc, key),
        "nonlinear" => variant::<NonlinearSpec>(doc, key),
        _ => None,
    }
}

/// A whole scenario file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// `"scenario"` (optional; a study says `"study"`).
    #[serde(default)]
    pub kind: Option<ScenarioTag>,
    /// Short name: a file stem (defaults to the file's).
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
    /// Limits that change with time (`[bounds]`, linear controllers).
    #[serde(default)]
    pub bounds: Option<BoundsSpec>,
    /// Unmeasured input disturbance and measurement noise.
    #[serde(default)]
    pub disturbance: Option<DisturbanceSpec>,
    /// State estimation (default: none, the controller sees the state).
    #[serde(default)]
    pub estimator: Option<EstimatorSpec>,
    /// Work limits (raise them here).
    #[serde(default)]
    pub limits: Limits,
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

/// An unmeasured input disturbance and measurement noise (`[disturbance]`).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DisturbanceSpec {
    /// Added to the plant input (nu), unknown to the controller.
    #[serde(default)]
    pub input: Option<Vec<f64>>,
    /// The input disturbance acts from this time on (s, default 0).
    #[serde(default)]
    pub input_from: f64,
    /// Standard deviation of white noise on each measured signal.
    #[serde(default)]
    pub noise_std: Option<Vec<f64>>,
    /// Seed of the noise (default 0).
    #[serde(default)]
    pub seed: u64,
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
    /// CSV column names.
    pub columns: Columns,
    /// What will run, one `(what, value)` per line (`recede check`).
    pub summary: Vec<(String, String)>,
    /// With an `[estimator]`: the estimate each control step used (CSV
    /// columns `<state>_hat`, `d_<signal>_hat`).
    pub estimates: Option<EstimateTap>,
    /// With an `[estimator]` on the plant's sensors (the helicopter): the
    /// indices of the sensed signals the controller takes, to select them
    /// from a remote plant's measurement (`recede rt --plant`).
    pub sensed: Option<Vec<usize>>,
}

/// Checks that `name` is a plain file stem.
///
/// # Errors
/// A reason if it is empty, too long, a path, or has other characters than
/// letters, digits, `-`, `_` and `.` (not first).
pub fn check_stem(name: &str) -> std::result::Result<(), String> {
    let ok_char = |c: char| c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.';
    if name.is_empty() || name.len() > 100 {
        return Err("must be 1 to 100 characters".into());
    }
    if name.starts_with('.') || !name.chars().all(ok_char) {
        return Err(format!(
            "{name:?} is not a file stem: use letters, digits, `-`, `_` and `.` (not first); \
             outputs are written as <name>.csv inside --out"
        ));
    }
    Ok(())
}

impl Scenario {
    /// Reads and parses a scenario file.
    ///
    /// # Errors
    /// [`SimError::Io`] if the file cannot be read, [`SimError::Scenario`]
    /// with the line and key of the problem if it is malformed or invalid.
    pub fn load(path: &Path) -> Result<(Scenario, String)> {
        let src = read_file(path)?;
        let sc = Self::parse(&src, path)?;
        Ok((sc, src))
    }

    /// Parses scenario text; `path` is used in error messages.
    ///
    /// # Errors
    /// [`SimError::Scenario`] naming the line and key; a drop study is an
    /// error that says to use `recede drop`.
    pub fn parse(src: &str, path: &Path) -> Result<Scenario> {
        let doc = Doc::parse(src, path)?;
        if detect(&doc)? == FileKind::Study {
            let key = ["kind", "guidance", "points", "winds", "lidar"]
                .into_iter()
                .find(|k| doc.has(k))
                .unwrap_or("");
            return Err(doc.error(
                key,
                format!("this is a drop study: use `recede drop {}`", path.display()),
            ));
        }
        let mut sc: Scenario = load_typed(
            &doc,
            &[
                ("plant", refine_plant),
                ("controller.model", refine_plant),
                ("controller", refine_controller),
            ],
        )?;
        if sc.name.is_none() {
            sc.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        sc.validate(&doc)?;
        // The plant models are small and bounded (limits.max_dimension):
        // build them here so a bad plant is a parse error.
        let base = path.parent().unwrap_or(Path::new("."));
        sc.plant.model(&doc, "plant", base, &sc.limits)?;
        if let Some(m) = sc.controller.common().model {
            m.model(&doc, "controller.model", base, &sc.limits)?;
        }
        Ok(sc)
    }

    fn validate(&self, doc: &Doc<'_>) -> Result<u64> {
        if let Some(name) = &self.name {
            check_stem(name).map_err(|r| doc.error("name", r))?;
        }
        let lim = &self.limits;
        let c = self.controller.common();
        if !(c.dt.is_finite() && c.dt > 0.0) {
            return Err(doc.error(
                "controller.dt",
                format!("must be finite and positive, got {}", c.dt),
            ));
        }
        let samples = limits::sample_count(self.simulation.duration, c.dt, lim.max_steps)
            .map_err(|r| doc.error("simulation.duration", r))?;
        let substeps = self.simulation.substeps.unwrap_or(10);
        if substeps == 0 || substeps > 1_000_000 {
            return Err(doc.error(
                "simulation.substeps",
                format!("must be in 1..=1000000, got {substeps}"),
            ));
        }
        let fine = limits::product(&[samples, substeps as u64]);
        if fine.map_or(true, |f| f > u128::from(lim.max_plant_steps)) {
            return Err(doc.error(
                "simulation.substeps",
                format!(
                    "{samples} samples x {substeps} substeps is more than limits.max_plant_steps = {}",
                    lim.max_plant_steps
                ),
            ));
        }
        if c.horizon as u64 > lim.max_horizon || c.horizon == 0 {
            return Err(doc.error(
                "controller.horizon",
                format!(
                    "must be in 1..={} (limits.max_horizon), got {}",
                    lim.max_horizon, c.horizon
                ),
            ));
        }
        Ok(samples)
    }
}

impl Scenario {
    /// The path-less name of the scenario.
    pub fn name(&self) -> &str {
        self.name.as_deref().unwrap_or("scenario")
    }
}

fn columns_or(names: &[String], prefix: &str, n: usize) -> Vec<String> {
    if names.len() == n {
        names.to_vec()
    } else {
        (0..n).map(|i| format!("{prefix}{i}")).collect()
    }
}

/// Reads a scenario or study file (at most [`plant::MAX_FILE_BYTES`]).
///
/// # Errors
/// [`SimError::Io`], or [`SimError::Scenario`] for a file that is too large.
pub fn read_file(path: &Path) -> Result<String> {
    let meta = std::fs::metadata(path).map_err(|e| SimError::io(path, e))?;
    if meta.len() > plant::MAX_FILE_BYTES {
        return Err(SimError::Scenario {
            path: path.to_path_buf(),
            line: 0,
            key: String::new(),
            reason: format!(
                "{} bytes, larger than {} bytes",
                meta.len(),
                plant::MAX_FILE_BYTES
            ),
        });
    }
    std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))
}

/// Kept for the study parser's older callers: the 1-based line on which the
/// dotted `key` is set in `src`, from the spanned document (0 if absent or
/// if `src` is not valid TOML).
pub fn line_of(src: &str, key: &str) -> usize {
    Doc::parse(src, Path::new("")).map_or(0, |d| d.line_of(key))
}
