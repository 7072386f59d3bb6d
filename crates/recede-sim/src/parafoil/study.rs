//! Drop studies: a grid of drops run in parallel (docs/models.md §3 "Runs").
//!
//! A [`StudySpec`] (plain data, TOML) names the drop points, the winds, the
//! LIDAR settings, the seeds and the guidance. [`Study::new`] expands it into
//! cases (drop point x wind x look-ahead x LIDAR on/off x error level x
//! seed, or with `pairing = "per_point"` one wind per drop point, cycling
//! through the winds); [`Study::run`] flies them with rayon; [`write_outputs`]
//! writes `drops.csv`, `summary.csv` and three SVG figures.
//!
//! A study file says what it is with `kind = "study"` at the top (or by
//! its `[guidance]`, `[points]`, `[winds]`, `[lidar]` tables); it is parsed
//! by the same spanned loader as run scenarios ([`crate::scenario::doc`]),
//! and every count is checked against [`StudyLimits`] before a wind is
//! loaded or a case listed.
//!
//! ```toml
//! kind = "study"
//! name = "parafoil-constant"
//! [points]
//! radii = [1.0, 0.75, 0.5, 0.25]   # fractions of r0 = 0.75 (h0/v0) altitude
//! per_circle = 8
//! altitude = 1000.0
//! center = "upwind"                # circles centred at -W t_f ("target": on the target)
//! heading = "center"               # initial heading toward the circle's centre ("target")
//! [winds]
//! constant_speeds = [0.0, 10.0]    # ft/s, blowing toward `direction_deg`
//! direction_deg = 0.0
//! [lidar]
//! look_ahead = [100.0, 200.0, 300.0]
//! enabled = [false, true]
//! ```

use super::drop::{fly, DropResult, DropSettings, DropStart, Guidance};
use super::guidance::GuidanceSpec;
use super::nmpc::NmpcGuidanceSettings;
use crate::error::{Result, SimError};
use crate::scenario::doc::Doc;
use crate::scenario::{check_stem, detect, limits::product, load_typed_without, FileKind};
use rayon::prelude::*;
use recede_plants::lidar::LidarSettings;
use recede_plants::parafoil::{Parafoil, ParafoilParams};
use recede_plants::wind::synthetic::SyntheticWind;
use recede_plants::wind::WindProfile;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// Where the drop-point circles are centred.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Center {
    /// Upwind of the target by the drift over the descent, `-W t_f`
    /// (`W` the mean wind over the descent, `t_f = altitude / v0`).
    #[default]
    Upwind,
    /// On the target.
    Target,
}

/// The initial heading at a drop point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum InitialHeading {
    /// Toward the centre of the drop point's circle.
    #[default]
    Center,
    /// Toward the target.
    Target,
}

/// The drop points: `per_circle` points at equal spacing (the first due
/// north of the centre) on circles of radius `radii[i] · r0`,
/// `r0 = 0.75 (h0 / v0) · altitude` (9.6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PointsSpec {
    /// Circle radii as fractions of r0. Default `[1, 0.75, 0.5, 0.25]`.
    pub radii: Vec<f64>,
    /// Points per circle. Default 8.
    pub per_circle: usize,
    /// Release altitude (ft). Default 1000.
    pub altitude: f64,
    /// Circle centre. Default upwind.
    pub center: Center,
    /// Initial heading. Default toward the centre.
    pub heading: InitialHeading,
}

impl Default for PointsSpec {
    fn default() -> Self {
        PointsSpec {
            radii: vec![1.0, 0.75, 0.5, 0.25],
            per_circle: 8,
            altitude: 1000.0,
            center: Center::Upwind,
            heading: InitialHeading::Center,
        }
    }
}

/// How winds are combined with drop points.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Pairing {
    /// Every wind at every drop point.
    #[default]
    Cross,
    /// Drop point i gets wind `i mod (number of winds)`.
    PerPoint,
}

/// The winds of a study: constant winds, profile files, synthetic profiles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WindsSpec {
    /// Constant wind speeds (ft/s).
    pub constant_speeds: Vec<f64>,
    /// Direction the constant winds blow toward (deg from north toward east). Default 0.
    pub direction_deg: f64,
    /// Profile files or directories of `*.csv` files (relative to the study
    /// file), in sorted order.
    pub files: Vec<PathBuf>,
    /// Scale every file profile to this mean speed over `[0, altitude]` (ft/s).
    pub scale_to_mean: Option<f64>,
    /// Number of synthetic profiles.
    pub synthetic: usize,
    /// Seed of the first synthetic profile (the others follow). Default 1.
    pub synthetic_seed: u64,
    /// Synthetic generator settings.
    pub synthetic_settings: SyntheticWind,
    /// Pairing of winds and drop points. Default cross.
    pub pairing: Pairing,
}

impl Default for WindsSpec {
    fn default() -> Self {
        WindsSpec {
            constant_speeds: Vec::new(),
            direction_deg: 0.0,
            files: Vec::new(),
            scale_to_mean: None,
            synthetic: 0,
            synthetic_seed: 1,
            synthetic_settings: SyntheticWind::default(),
            pairing: Pairing::Cross,
        }
    }
}

/// The LIDAR settings swept.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarSpec {
    /// Look-ahead distances (ft). Default `[100, 200, 300]`.
    pub look_ahead: Vec<f64>,
    /// With and/or without the sensor. Default `[false, true]`.
    pub enabled: Vec<bool>,
    /// Per-drop bias levels (ft/s, standard deviation per component). Default `[0]`.
    pub bias_std: Vec<f64>,
    /// Per-sample noise levels (ft/s). Default `[0]`.
    pub noise_std: Vec<f64>,
    /// Spacing of the measured heights (ft). Default 10.
    pub spacing: f64,
}

impl Default for LidarSpec {
    fn default() -> Self {
        LidarSpec {
            look_ahead: vec![100.0, 200.0, 300.0],
            enabled: vec![false, true],
            bias_std: vec![0.0],
            noise_std: vec![0.0],
            spacing: 10.0,
        }
    }
}

/// The top-level `kind` of a study file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum StudyTag {
    /// `kind = "study"`.
    Study,
}

/// Work limits of a study (`[limits]`): checked before anything is loaded
/// or run; raise them in the file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StudyLimits {
    /// Most drops (cases). Default 100 000.
    pub max_drops: u64,
    /// Most guidance samples per drop (the 1000 s cap of a drop over the
    /// guidance sample time). Default 100 000.
    pub max_steps: u64,
    /// Largest prediction horizon of the guidance, `L / (v0 Ts)`. Default 5000.
    pub max_horizon: u64,
    /// Most heights one LIDAR measurement (`L / spacing`) or one synthetic
    /// profile (`top / spacing`) has. Default 100 000.
    pub max_samples: u64,
    /// Most synthetic winds. Default 10 000.
    pub max_winds: u64,
}

impl StudyLimits {
    /// The `[limits]` of a study text (defaults where absent).
    ///
    /// # Errors
    /// [`SimError::Scenario`] for a malformed table.
    pub fn parse(src: &str, path: &Path) -> Result<Self> {
        Self::from_doc(&Doc::parse(src, path)?)
    }

    fn from_doc(doc: &Doc<'_>) -> Result<Self> {
        match doc.deserialize_at::<StudyLimits>("limits", &[]) {
            None => Ok(StudyLimits::default()),
            Some(r) => r.map_err(|e| doc.error_from(&e, "limits")),
        }
    }
}

impl Default for StudyLimits {
    fn default() -> Self {
        StudyLimits {
            max_drops: 100_000,
            max_steps: 100_000,
            max_horizon: 5_000,
            max_samples: 100_000,
            max_winds: 10_000,
        }
    }
}

/// A study file. Besides these keys a file may have `kind = "study"` at the
/// top and a `[limits]` table ([`StudyLimits`], read by
/// [`StudySpec::load_with_limits`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StudySpec {
    /// Short name: a file stem (defaults to the file's).
    #[serde(default)]
    pub name: Option<String>,
    /// One line saying what the study shows.
    #[serde(default)]
    pub description: Option<String>,
    /// Parafoil parameters (docs/models.md §3 defaults).
    #[serde(default)]
    pub parafoil: ParafoilParams,
    /// Drop points.
    #[serde(default)]
    pub points: PointsSpec,
    /// Winds.
    pub winds: WindsSpec,
    /// LIDAR sweep.
    #[serde(default)]
    pub lidar: LidarSpec,
    /// Seeds (LIDAR errors). Default `[0]`.
    #[serde(default = "default_seeds")]
    pub seeds: Vec<u64>,
    /// The guidance law (default: the docs/models.md §3 nonlinear MPC).
    #[serde(default)]
    pub guidance: GuidanceSpec,
}

fn default_seeds() -> Vec<u64> {
    vec![0]
}

/// A wind of a study, with its label.
#[derive(Debug, Clone)]
pub struct NamedWind {
    /// Label (e.g. `const 10 ft/s` or a file stem).
    pub label: String,
    /// The group it is summarised in (`const 10 ft/s`, `files`, `files scaled`, `synthetic`).
    pub group: String,
    /// The profile.
    pub profile: WindProfile,
    /// Mean speed over `[0, altitude]` (ft/s).
    pub mean_speed: f64,
    /// Mean wind vector `[north, east]` over `[0, altitude]` (ft/s).
    pub mean_vector: [f64; 2],
}

/// One drop of a study.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Case {
    /// Drop point index (0-based, circle-major).
    pub point: usize,
    /// Wind index.
    pub wind: usize,
    /// Start.
    pub start: DropStart,
    /// Sensor.
    pub lidar: LidarSettings,
    /// Seed of the study's seed list.
    pub seed: u64,
}

/// One finished drop.
#[derive(Debug, Clone)]
pub struct DropRecord {
    /// The case.
    pub case: Case,
    /// The flight.
    pub result: DropResult,
}

/// A study ready to run.
#[derive(Debug, Clone)]
pub struct Study {
    /// Name.
    pub name: String,
    /// The spec it came from.
    pub spec: StudySpec,
    /// The parafoil.
    pub parafoil: Parafoil,
    /// The winds.
    pub winds: Vec<NamedWind>,
    /// The drops.
    pub cases: Vec<Case>,
}

impl StudySpec {
    /// Reads a study file.
    ///
    /// # Errors
    /// [`SimError::Io`], or [`SimError::Scenario`] with line and key.
    pub fn load(path: &Path) -> Result<(StudySpec, String)> {
        let src = crate::scenario::read_file(path)?;
        let spec = Self::parse(&src, path)?;
        Ok((spec, src))
    }

    /// Parses study text (`path` names it in errors) and checks the values.
    ///
    /// # Errors
    /// [`SimError::Scenario`] with line and key.
    pub fn parse(src: &str, path: &Path) -> Result<StudySpec> {
        let doc = Doc::parse(src, path)?;
        if detect(&doc)? == FileKind::Scenario {
            let key = if doc.has("plant") { "plant" } else { "" };
            return Err(doc.error(
                key,
                format!(
                    "this is a run scenario, not a drop study: use `recede run {}`",
                    path.display()
                ),
            ));
        }
        let mut spec: StudySpec =
            load_typed_without(&doc, &["kind", "limits"], &[("guidance", refine_guidance)])?;
        if spec.name.is_none() {
            spec.name = path.file_stem().map(|s| s.to_string_lossy().into_owned());
        }
        spec.validate(src, path)?;
        Ok(spec)
    }

    /// Reads a study file and its `[limits]`.
    ///
    /// # Errors
    /// As [`StudySpec::load`].
    pub fn load_with_limits(path: &Path) -> Result<(StudySpec, StudyLimits)> {
        let (spec, src) = Self::load(path)?;
        let limits = StudyLimits::parse(&src, path)?;
        Ok((spec, limits))
    }

    /// The number of drops the study expands to, given `winds` winds
    /// (`None` if it overflows).
    pub fn drop_count(&self, winds: u64) -> Option<u128> {
        let l = &self.lidar;
        let on = l.enabled.iter().filter(|e| **e).count() as u64;
        let off = l.enabled.len() as u64 - on;
        let levels = product(&[on, l.bias_std.len() as u64, l.noise_std.len() as u64])?
            .checked_add(u128::from(off))?;
        let points = product(&[
            self.points.radii.len() as u64,
            self.points.per_circle as u64,
        ])?;
        let pairs = match self.winds.pairing {
            Pairing::Cross => points.checked_mul(u128::from(winds))?,
            Pairing::PerPoint => points,
        };
        pairs
            .checked_mul(l.look_ahead.len() as u128)?
            .checked_mul(levels)?
            .checked_mul(self.seeds.len() as u128)
    }

    /// Checks the values; errors name the line of the key in `src`.
    ///
    /// # Errors
    /// [`SimError::Scenario`].
    pub fn validate(&self, src: &str, path: &Path) -> Result<()> {
        let doc = Doc::parse(src, path)?;
        let bad = |key: &str, reason: String| doc.error(key, reason);
        if let Some(name) = &self.name {
            check_stem(name).map_err(|r| bad("name", r))?;
        }
        let lim = &StudyLimits::from_doc(&doc)?;
        if let Some(kind) = doc.str_at("kind") {
            if kind != "study" {
                return Err(bad(
                    "kind",
                    format!("a study has kind = \"study\", got {kind:?}"),
                ));
            }
        }
        let p = &self.points;
        if p.radii.is_empty() || p.radii.iter().any(|r| !(r.is_finite() && *r >= 0.0)) {
            return Err(bad(
                "points.radii",
                "need at least one finite radius >= 0".into(),
            ));
        }
        if p.per_circle == 0 || p.per_circle as u64 > lim.max_drops {
            return Err(bad(
                "points.per_circle",
                format!("must be in 1..={} (limits.max_drops)", lim.max_drops),
            ));
        }
        if !(p.altitude.is_finite() && p.altitude > 0.0 && p.altitude <= 1e6) {
            return Err(bad(
                "points.altitude",
                format!("must be in (0, 1e6] ft, got {}", p.altitude),
            ));
        }
        let w = &self.winds;
        if w.constant_speeds
            .iter()
            .any(|s| !(s.is_finite() && *s >= 0.0))
        {
            return Err(bad(
                "winds.constant_speeds",
                "speeds must be finite and >= 0".into(),
            ));
        }
        if !w.direction_deg.is_finite() {
            return Err(bad("winds.direction_deg", "must be finite".into()));
        }
        if w.constant_speeds.is_empty() && w.files.is_empty() && w.synthetic == 0 {
            return Err(bad(
                "winds",
                "no winds: give constant_speeds, files or synthetic".into(),
            ));
        }
        if let Some(m) = w.scale_to_mean {
            if !(m.is_finite() && m >= 0.0) {
                return Err(bad("winds.scale_to_mean", "must be finite and >= 0".into()));
            }
        }
        if w.synthetic as u64 > lim.max_winds {
            return Err(bad(
                "winds.synthetic",
                format!(
                    "{} profiles, more than limits.max_winds = {}",
                    w.synthetic, lim.max_winds
                ),
            ));
        }
        w.synthetic_settings
            .validate()
            .map_err(|e| bad("winds.synthetic_settings", e.to_string()))?;
        let ss = &w.synthetic_settings;
        if w.synthetic > 0 && {
            let n = ss.top / ss.spacing;
            n.is_nan() || n > lim.max_samples as f64
        } {
            return Err(bad(
                "winds.synthetic_settings.spacing",
                format!(
                    "top / spacing = {} / {} samples per profile, more than limits.max_samples = {}",
                    ss.top, ss.spacing, lim.max_samples
                ),
            ));
        }
        let l = &self.lidar;
        if l.look_ahead.is_empty()
            || l.enabled.is_empty()
            || l.bias_std.is_empty()
            || l.noise_std.is_empty()
        {
            return Err(bad(
                "lidar",
                "look_ahead, enabled, bias_std and noise_std need at least one value".into(),
            ));
        }
        for (i, &la) in l.look_ahead.iter().enumerate() {
            // Signs and NaN are LidarSettings::validate's (below); here the count.
            let sane = la.is_finite() && la >= 0.0 && l.spacing.is_finite() && l.spacing > 0.0;
            if sane && la / l.spacing > lim.max_samples as f64 {
                return Err(bad(
                    &format!("lidar.look_ahead[{i}]"),
                    format!(
                        "{la} ft at a spacing of {} ft is more than limits.max_samples = {} heights",
                        l.spacing, lim.max_samples
                    ),
                ));
            }
        }
        for &la in &l.look_ahead {
            for &b in &l.bias_std {
                for &n in &l.noise_std {
                    let s = LidarSettings {
                        enabled: true,
                        look_ahead: la,
                        spacing: l.spacing,
                        bias_std: b,
                        noise_std: n,
                    };
                    s.validate().map_err(|e| bad("lidar", e.to_string()))?;
                }
            }
        }
        if self.seeds.is_empty() {
            return Err(bad("seeds", "need at least one seed".into()));
        }
        self.parafoil.validate().map_err(|e| {
            let key = match &e {
                recede_plants::PlantError::Parameter { name, .. } => format!("parafoil.{name}"),
                _ => "parafoil".into(),
            };
            bad(&key, e.to_string())
        })?;
        self.guidance.validate().map_err(|e| {
            let key = match &e {
                SimError::Mpc(recede::MpcError::Setting { name, .. }) => format!("guidance.{name}"),
                _ => "guidance".into(),
            };
            bad(&key, e.to_string())
        })?;
        let dt = match self.guidance {
            GuidanceSpec::Nmpc(s) => s.dt,
            GuidanceSpec::LineOfSight { dt, .. } => dt,
        };
        let steps = super::drop::DropSettings::default().max_time / dt;
        if !(dt.is_finite() && dt > 0.0 && steps <= lim.max_steps as f64) {
            return Err(bad(
                "guidance.dt",
                format!(
                    "Ts = {dt} s gives {steps:e} guidance samples in a drop's {} s, more than \
                     limits.max_steps = {}",
                    super::drop::DropSettings::default().max_time,
                    lim.max_steps
                ),
            ));
        }
        if let GuidanceSpec::Nmpc(_) = self.guidance {
            let v0 = self.parafoil.horizontal_speed;
            let l_max = l.look_ahead.iter().fold(0.0f64, |a, b| a.max(*b));
            let horizon = (l_max.min(p.altitude) / (v0 * dt)).round();
            if horizon.is_nan() || horizon > lim.max_horizon as f64 {
                return Err(bad(
                    "lidar.look_ahead",
                    format!(
                        "the guidance horizon L / (v0 Ts) = {horizon:e} steps exceeds \
                         limits.max_horizon = {}",
                        lim.max_horizon
                    ),
                ));
            }
        }
        // Winds from files are counted when they are loaded (Study::new);
        // here every file entry counts as one.
        let winds = (w.constant_speeds.len() + w.files.len() + w.synthetic) as u64;
        match self.drop_count(winds.max(1)) {
            Some(n) if n <= u128::from(lim.max_drops) => Ok(()),
            n => Err(bad(
                "points",
                format!(
                    "the study expands to {} drops, more than limits.max_drops = {}",
                    n.map_or("more than 2^128".into(), |n| n.to_string()),
                    lim.max_drops
                ),
            )),
        }
    }
}

/// [`crate::scenario::Refiner`] of the `[guidance]` table.
fn refine_guidance(doc: &Doc<'_>, key: &str) -> Option<toml::de::Error> {
    match doc.str_at(&format!("{key}.kind"))? {
        "nmpc" => doc
            .deserialize_at::<NmpcGuidanceSettings>(key, &["kind"])?
            .err(),
        _ => None,
    }
}

impl StudySpec {
    /// What the study would run, one `(what, value)` per line (`recede check`).
    pub fn summary(&self, study: &Study) -> Vec<(String, String)> {
        vec![
            ("name".into(), study.name.clone()),
            ("kind".into(), "parafoil drop study (`recede drop`)".into()),
            (
                "drops".into(),
                format!("{} ({} winds)", study.cases.len(), study.winds.len()),
            ),
            (
                "guidance".into(),
                match self.guidance {
                    GuidanceSpec::Nmpc(s) => format!("nonlinear MPC, Ts = {} s", s.dt),
                    GuidanceSpec::LineOfSight { dt, .. } => format!("line of sight, Ts = {dt} s"),
                },
            ),
            (
                "look-ahead (ft)".into(),
                format!("{:?}", self.lidar.look_ahead),
            ),
        ]
    }
}

/// The `*.csv` files of `path` (sorted) if it is a directory, else `path`.
fn expand_files(path: &Path) -> Result<Vec<PathBuf>> {
    if path.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(path)
            .map_err(|e| SimError::io(path, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|x| x == "csv"))
            .collect();
        v.sort();
        Ok(v)
    } else {
        Ok(vec![path.to_path_buf()])
    }
}

fn mean_vector(w: &WindProfile, top: f64) -> [f64; 2] {
    let n = (top.ceil() as usize).max(1);
    let mut s = [0.0, 0.0];
    for k in 0..=n {
        let [a, b] = w.at(top * k as f64 / n as f64);
        let f = if k == 0 || k == n { 0.5 } else { 1.0 };
        s[0] += f * a;
        s[1] += f * b;
    }
    [s[0] / n as f64, s[1] / n as f64]
}

impl NamedWind {
    /// A wind with its statistics over `[0, top]`.
    pub fn new(
        label: impl Into<String>,
        group: impl Into<String>,
        profile: WindProfile,
        top: f64,
    ) -> Self {
        NamedWind {
            label: label.into(),
            group: group.into(),
            mean_speed: profile.mean_speed(0.0, top),
            mean_vector: mean_vector(&profile, top),
            profile,
        }
    }
}

/// The drop points of `points` for a wind with mean vector `w`: `(north,
/// east, heading)` in circle-major order.
pub fn drop_points(points: &PointsSpec, params: &ParafoilParams, w: [f64; 2]) -> Vec<DropStart> {
    let r0 = 0.75 * params.horizontal_speed / params.sink_rate * points.altitude;
    let tf = params.descent_time(points.altitude);
    let c = match points.center {
        Center::Upwind => [-w[0] * tf, -w[1] * tf],
        Center::Target => [0.0, 0.0],
    };
    let mut out = Vec::new();
    for &f in &points.radii {
        for k in 0..points.per_circle {
            let a = std::f64::consts::TAU * k as f64 / points.per_circle as f64;
            let (n, e) = (c[0] + f * r0 * a.cos(), c[1] + f * r0 * a.sin());
            let heading = match points.heading {
                InitialHeading::Center if f > 0.0 => (c[1] - e).atan2(c[0] - n),
                _ => (-e).atan2(-n),
            };
            out.push(DropStart {
                north: n,
                east: e,
                altitude: points.altitude,
                heading,
            });
        }
    }
    out
}

impl Study {
    /// Builds a study: loads the wind files (relative to `base`), draws the
    /// synthetic profiles and lists the cases.
    ///
    /// # Errors
    /// [`SimError::Plant`] for a bad wind file (naming file, line, column) or
    /// bad parameters; [`SimError::Io`] for an unreadable directory.
    pub fn new(spec: StudySpec, base: &Path) -> Result<Study> {
        Self::with_limits(spec, base, StudyLimits::default())
    }

    /// As [`Study::new`], with the drop count checked against `limits`
    /// after the wind files are listed and before any case is made.
    ///
    /// # Errors
    /// As [`Study::new`]; [`SimError::Experiment`] for too many drops.
    pub fn with_limits(spec: StudySpec, base: &Path, limits: StudyLimits) -> Result<Study> {
        let parafoil = Parafoil::new(spec.parafoil)?;
        let top = spec.points.altitude;
        let w = &spec.winds;
        let mut winds = Vec::new();
        let dir = w.direction_deg.to_radians();
        for &s in &w.constant_speeds {
            let p = WindProfile::constant(s * dir.cos(), s * dir.sin());
            let label = format!("const {s} ft/s");
            winds.push(NamedWind::new(label.clone(), label, p, top));
        }
        for f in &w.files {
            for path in expand_files(&base.join(f))? {
                let mut p = WindProfile::load(&path)?;
                let mut group = "files".to_string();
                if let Some(m) = w.scale_to_mean {
                    p = p.scaled_to_mean(m, 0.0, top)?;
                    group = format!("files scaled to {m} ft/s");
                }
                let label = path.file_stem().map_or_else(
                    || path.display().to_string(),
                    |s| s.to_string_lossy().into_owned(),
                );
                winds.push(NamedWind::new(label, group, p, top));
            }
        }
        for k in 0..w.synthetic {
            let seed = w.synthetic_seed + k as u64;
            let p = w.synthetic_settings.generate(seed)?;
            winds.push(NamedWind::new(
                format!("synthetic {seed}"),
                "synthetic",
                p,
                top,
            ));
        }
        if winds.is_empty() {
            return Err(SimError::Experiment {
                id: spec.name.clone().unwrap_or_default(),
                reason: "the wind files matched no profile".into(),
            });
        }
        match spec.drop_count(winds.len() as u64) {
            Some(n) if n <= u128::from(limits.max_drops) => {}
            n => {
                return Err(SimError::Experiment {
                    id: spec.name.clone().unwrap_or_default(),
                    reason: format!(
                    "with {} winds the study expands to {} drops, more than limits.max_drops = {}",
                    winds.len(),
                    n.map_or("more than 2^128".into(), |n| n.to_string()),
                    limits.max_drops
                ),
                })
            }
        }
        let n_points = spec.points.radii.len() * spec.points.per_circle;
        let pairs: Vec<(usize, usize)> = match w.pairing {
            Pairing::Cross => (0..winds.len())
                .flat_map(|wi| (0..n_points).map(move |p| (p, wi)))
                .collect(),
            Pairing::PerPoint => (0..n_points).map(|p| (p, p % winds.len())).collect(),
        };
        let mut cases = Vec::new();
        let l = &spec.lidar;
        for &(p, wi) in &pairs {
            let start = drop_points(&spec.points, parafoil.params(), winds[wi].mean_vector)[p];
            for &la in &l.look_ahead {
                for &on in &l.enabled {
                    // Error levels only matter with a sensor.
                    let levels: Vec<(f64, f64)> = if on {
                        l.bias_std
                            .iter()
                            .flat_map(|&b| l.noise_std.iter().map(move |&n| (b, n)))
                            .collect()
                    } else {
                        vec![(0.0, 0.0)]
                    };
                    for (b, n) in levels {
                        for &seed in &spec.seeds {
                            cases.push(Case {
                                point: p,
                                wind: wi,
                                start,
                                lidar: LidarSettings {
                                    enabled: on,
                                    look_ahead: la,
                                    spacing: l.spacing,
                                    bias_std: b,
                                    noise_std: n,
                                },
                                seed,
                            });
                        }
                    }
                }
            }
        }
        Ok(Study {
            name: spec.name.clone().unwrap_or_else(|| "study".into()),
            spec,
            parafoil,
            winds,
            cases,
        })
    }

    /// The LIDAR seed of a case: independent of thread order.
    fn case_seed(c: &Case) -> u64 {
        let mut z = c.seed ^ ((c.point as u64) << 32) ^ ((c.wind as u64) << 16);
        // splitmix64 finaliser
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Flies one case.
    ///
    /// # Errors
    /// Guidance construction or flight errors.
    pub fn fly_case(&self, c: &Case) -> Result<DropRecord> {
        let mut g: Box<dyn Guidance> = self
            .spec
            .guidance
            .build(&self.parafoil, c.lidar.look_ahead)?;
        let result = fly(
            &self.parafoil,
            &self.winds[c.wind].profile,
            c.start,
            c.lidar,
            Self::case_seed(c),
            g.as_mut(),
            DropSettings::default(),
        )?;
        Ok(DropRecord { case: *c, result })
    }

    /// Flies all cases in parallel (rayon), calling `progress(done)` after
    /// each drop; records come back in case order.
    ///
    /// # Errors
    /// The first failing drop's error, with its case.
    pub fn run(&self, progress: &(dyn Fn(usize) + Sync)) -> Result<Vec<DropRecord>> {
        let done = AtomicUsize::new(0);
        self.cases
            .par_iter()
            .map(|c| {
                let r = self.fly_case(c).map_err(|e| SimError::Experiment {
                    id: self.name.clone(),
                    reason: format!(
                        "drop point {} in wind {:?}, L = {} ft, LIDAR {}: {e}",
                        c.point, self.winds[c.wind].label, c.lidar.look_ahead, c.lidar.enabled
                    ),
                });
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                r
            })
            .collect()
    }

    /// Flies all cases in parallel (rayon) like [`Study::run`], but a failed
    /// drop does not end the study: it is kept with its error, and the
    /// others fly on. Once `stop` is raised (e.g. [`crate::interrupt::flag`])
    /// no further drop starts; the cases not flown are returned as such.
    pub fn run_all(&self, progress: &(dyn Fn(usize) + Sync), stop: &AtomicBool) -> StudyRun {
        enum Outcome {
            Flown(Box<DropRecord>),
            Failed(FailedDrop),
            NotRun(Case),
        }
        let done = AtomicUsize::new(0);
        let outcomes: Vec<Outcome> = self
            .cases
            .par_iter()
            .map(|c| {
                if stop.load(Ordering::Relaxed) {
                    return Outcome::NotRun(*c);
                }
                let o = match self.fly_case(c) {
                    Ok(r) => Outcome::Flown(Box::new(r)),
                    Err(e) => Outcome::Failed(FailedDrop {
                        case: *c,
                        error: e.to_string(),
                    }),
                };
                progress(done.fetch_add(1, Ordering::Relaxed) + 1);
                o
            })
            .collect();
        let mut run = StudyRun {
            records: Vec::with_capacity(outcomes.len()),
            failed: Vec::new(),
            not_run: Vec::new(),
            interrupted: false,
        };
        for o in outcomes {
            match o {
                Outcome::Flown(r) => run.records.push(*r),
                Outcome::Failed(f) => run.failed.push(f),
                Outcome::NotRun(c) => run.not_run.push(c),
            }
        }
        run.interrupted = !run.not_run.is_empty();
        run
    }
}

/// A drop that failed, with its error.
#[derive(Debug, Clone)]
pub struct FailedDrop {
    /// The case.
    pub case: Case,
    /// The error, as text.
    pub error: String,
}

/// The outcome of [`Study::run_all`]: every case is in exactly one list,
/// each in case order.
#[derive(Debug, Clone, Default)]
pub struct StudyRun {
    /// The drops flown.
    pub records: Vec<DropRecord>,
    /// The drops that failed.
    pub failed: Vec<FailedDrop>,
    /// The drops not flown because a stop was requested.
    pub not_run: Vec<Case>,
    /// A stop request ended the study early (`not_run` is not empty).
    pub interrupted: bool,
}

impl StudyRun {
    /// Every case flown (none failed, none left out).
    pub fn is_complete(&self) -> bool {
        self.failed.is_empty() && self.not_run.is_empty()
    }
}

/// One row of the summary: a group of drops with the same wind group,
/// look-ahead, sensor and error levels.
#[derive(Debug, Clone, PartialEq)]
pub struct SummaryRow {
    /// Wind group.
    pub wind: String,
    /// Look-ahead (ft).
    pub look_ahead: f64,
    /// Sensor on.
    pub lidar: bool,
    /// Bias level (ft/s).
    pub bias_std: f64,
    /// Noise level (ft/s).
    pub noise_std: f64,
    /// Drops.
    pub drops: usize,
    /// Mean miss (ft).
    pub mean_miss: f64,
    /// Median miss (ft).
    pub median_miss: f64,
    /// Largest miss (ft).
    pub max_miss: f64,
    /// Mean guidance time per call (s).
    pub mean_compute: f64,
    /// Longest guidance call (s).
    pub max_compute: f64,
}

/// Groups the records (in first-appearance order) and summarises them.
pub fn summarise(study: &Study, records: &[DropRecord]) -> Vec<SummaryRow> {
    let mut rows: Vec<(SummaryRow, Vec<f64>, f64, usize)> = Vec::new();
    for r in records {
        let c = &r.case;
        let wind = study.winds[c.wind].group.clone();
        let key = (
            wind,
            c.lidar.look_ahead,
            c.lidar.enabled,
            c.lidar.bias_std,
            c.lidar.noise_std,
        );
        let idx = rows.iter().position(|(s, ..)| {
            (
                s.wind.as_str(),
                s.look_ahead,
                s.lidar,
                s.bias_std,
                s.noise_std,
            ) == (key.0.as_str(), key.1, key.2, key.3, key.4)
        });
        let idx = idx.unwrap_or_else(|| {
            rows.push((
                SummaryRow {
                    wind: key.0.clone(),
                    look_ahead: key.1,
                    lidar: key.2,
                    bias_std: key.3,
                    noise_std: key.4,
                    drops: 0,
                    mean_miss: 0.0,
                    median_miss: 0.0,
                    max_miss: 0.0,
                    mean_compute: 0.0,
                    max_compute: 0.0,
                },
                Vec::new(),
                0.0,
                0,
            ));
            rows.len() - 1
        });
        let (s, misses, total, solves) = &mut rows[idx];
        misses.push(r.result.miss());
        *total += r.result.compute_total;
        *solves += r.result.solves;
        s.max_compute = s.max_compute.max(r.result.compute_max);
    }
    rows.into_iter()
        .map(|(mut s, mut m, total, solves)| {
            s.drops = m.len();
            s.mean_miss = m.iter().sum::<f64>() / m.len() as f64;
            s.max_miss = m.iter().copied().fold(0.0, f64::max);
            m.sort_by(f64::total_cmp);
            let k = m.len();
            s.median_miss = if k % 2 == 1 {
                m[k / 2]
            } else {
                0.5 * (m[k / 2 - 1] + m[k / 2])
            };
            s.mean_compute = total / solves.max(1) as f64;
            s
        })
        .collect()
}

/// The mean miss of the summary rows matching `wind`, `look_ahead`, `lidar`
/// (zero error levels), NaN if none.
pub fn mean_miss(rows: &[SummaryRow], wind: &str, look_ahead: f64, lidar: bool) -> f64 {
    rows.iter()
        .find(|r| {
            r.wind == wind
                && r.look_ahead == look_ahead
                && r.lidar == lidar
                && r.bias_std == 0.0
                && r.noise_std == 0.0
        })
        .map_or(f64::NAN, |r| r.mean_miss)
}

pub use super::outputs::{write_outputs, write_run_outputs};
