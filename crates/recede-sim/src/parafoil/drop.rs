//! One drop: the guided parafoil from its release point to touchdown.
//!
//! Every `N·Ts` seconds the LIDAR measures the wind below the parafoil, the
//! [`Guidance`] computes N controls from the state, the current wind and
//! that preview, and the controls are held for `Ts` each while the plant
//! ([`ParafoilInWind`] in the true profile) is integrated by RK4 with
//! `substeps` steps per `Ts`. The first sub-step that crosses `z = 0` ends
//! the flight; the landing point is interpolated inside it.

use crate::error::{Result, SimError};
use recede::integrate::{Integrator, Rk4};
use recede_plants::lidar::{Lidar, LidarSettings};
use recede_plants::parafoil::{touchdown, Parafoil, ParafoilInWind, Touchdown, NX, PSI, X, Y, Z};
use recede_plants::wind::WindProfile;
use std::time::Instant;

/// A guidance law: N controls at a time from the state and the wind.
pub trait Guidance: Send {
    /// The control sample time Ts (s).
    fn dt(&self) -> f64;
    /// Controls per call (N).
    fn applied(&self) -> usize;
    /// Writes the next [`Guidance::applied`] controls `u` (each in `[-1, 1]`)
    /// for state `x` at time `t`, with the current wind `wind_now` and the
    /// predictor's wind `preview` (empty for no LIDAR: zero wind).
    ///
    /// # Errors
    /// Controller errors (non-finite states, failed solves that are not
    /// statuses).
    fn command(
        &mut self,
        t: f64,
        x: &[f64],
        wind_now: [f64; 2],
        preview: &WindProfile,
        u: &mut [f64],
    ) -> recede::Result<()>;
}

/// Where and how a drop starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropStart {
    /// North position (ft).
    pub north: f64,
    /// East position (ft).
    pub east: f64,
    /// Altitude above ground (ft).
    pub altitude: f64,
    /// Initial heading (rad).
    pub heading: f64,
}

/// Simulation settings of a drop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DropSettings {
    /// Plant RK4 steps per Ts. Default 20.
    pub substeps: usize,
    /// Give up after this many seconds (a drop that never lands is an
    /// error). Default 1000.
    pub max_time: f64,
}

impl Default for DropSettings {
    fn default() -> Self {
        DropSettings {
            substeps: 20,
            max_time: 1000.0,
        }
    }
}

/// What one drop produced.
#[derive(Debug, Clone, PartialEq)]
pub struct DropResult {
    /// The landing point.
    pub touchdown: Touchdown,
    /// `(t, north, east, heading)` every Ts from release (the last entry is
    /// the touchdown).
    pub track: Vec<[f64; 4]>,
    /// Number of guidance calls.
    pub solves: usize,
    /// Total wall time in the guidance (s).
    pub compute_total: f64,
    /// Longest guidance call (s).
    pub compute_max: f64,
}

impl DropResult {
    /// Miss distance from the target at the origin (ft).
    pub fn miss(&self) -> f64 {
        self.touchdown.miss()
    }
}

/// Flies one drop in the wind `truth` with the sensor `lidar` (seeded by `seed`).
///
/// # Errors
/// [`SimError::Plant`] for bad LIDAR settings, [`SimError::At`] for a
/// guidance error, [`SimError::Experiment`] if the parafoil has not landed
/// after `settings.max_time` or its state is not finite.
pub fn fly(
    parafoil: &Parafoil,
    truth: &WindProfile,
    start: DropStart,
    lidar: LidarSettings,
    seed: u64,
    guidance: &mut dyn Guidance,
    settings: DropSettings,
) -> Result<DropResult> {
    let mut sensor = Lidar::new(lidar, seed)?;
    let plant = ParafoilInWind::new(*parafoil, truth);
    let ts = guidance.dt();
    let n = guidance.applied().max(1);
    let h = ts / settings.substeps.max(1) as f64;
    let mut rk4 = Rk4::new(NX);
    let mut x = Parafoil::initial_state(start.north, start.east, start.altitude, start.heading);
    let mut prev = x;
    let mut u = vec![0.0; n];
    let mut t = 0.0;
    let cap = (start.altitude / parafoil.params().sink_rate / ts).ceil() as usize + 2;
    let mut track = Vec::with_capacity(cap);
    track.push([t, x[X], x[Y], x[PSI]]);
    let (mut solves, mut total, mut max) = (0usize, 0.0f64, 0.0f64);
    while t < settings.max_time {
        let altitude = -x[Z];
        let wind_now = truth.at(altitude);
        let preview = sensor.measure(truth, altitude);
        let clock = Instant::now();
        guidance
            .command(t, &x, wind_now, preview, &mut u)
            .map_err(|source| SimError::At { t, source })?;
        let dt_solve = clock.elapsed().as_secs_f64();
        solves += 1;
        total += dt_solve;
        max = max.max(dt_solve);
        for &uk in &u {
            for _ in 0..settings.substeps.max(1) {
                prev.copy_from_slice(&x);
                rk4.step(&plant, t, h, &mut x, &[uk], &[])?;
                let t1 = t + h;
                if !x.iter().all(|v| v.is_finite()) {
                    return Err(SimError::Experiment {
                        id: "drop".into(),
                        reason: format!("non-finite parafoil state at t = {t1} s"),
                    });
                }
                if let Some(td) = touchdown(t, &prev, t1, &x) {
                    track.push([td.t, td.x, td.y, td.psi]);
                    return Ok(DropResult {
                        touchdown: td,
                        track,
                        solves,
                        compute_total: total,
                        compute_max: max,
                    });
                }
                t = t1;
            }
            track.push([t, x[X], x[Y], x[PSI]]);
        }
    }
    Err(SimError::Experiment {
        id: "drop".into(),
        reason: format!("no touchdown after {} s", settings.max_time),
    })
}
