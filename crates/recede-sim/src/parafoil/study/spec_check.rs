//! Checks of a study specification against its document and limits.

use super::*;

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
        let steps = super::super::drop::DropSettings::default().max_time / dt;
        if !(dt.is_finite() && dt > 0.0 && steps <= lim.max_steps as f64) {
            return Err(bad(
                "guidance.dt",
                format!(
                    "Ts = {dt} s gives {steps:e} guidance samples in a drop's {} s, more than \
                     limits.max_steps = {}",
                    super::super::drop::DropSettings::default().max_time,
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
pub(super) fn refine_guidance(doc: &Doc<'_>, key: &str) -> Option<toml::de::Error> {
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
