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

mod run;
mod spec_check;
#[allow(unused_imports)]
pub use run::*;
#[allow(unused_imports)]
pub use spec_check::*;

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
