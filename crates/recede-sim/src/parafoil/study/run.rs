//! Expanding a study into cases and flying them.

use super::*;

/// The `*.csv` files of `path` (sorted) if it is a directory, else `path`.
pub(super) fn expand_files(path: &Path) -> Result<Vec<PathBuf>> {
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

pub(super) fn mean_vector(w: &WindProfile, top: f64) -> [f64; 2] {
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
    pub(super) fn case_seed(c: &Case) -> u64 {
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
