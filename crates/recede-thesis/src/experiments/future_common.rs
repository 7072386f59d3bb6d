//! What the experiments of the thesis's future work (Section 10.1) share:
//! a closed loop of the Chapter 6 helicopter in which the reference over
//! the horizon and the limits over the horizon are formed per step by the
//! experiment (a preview, a prediction of a pilot's stick, an obstacle).

use super::common::DEG;
use crate::error::Result;
use recede::linear::{BoundSchedule, LinearMpc};
use recede::Controller;
use recede_plants::helicopter::{HelicopterParams, SensorParams};
use recede_sim::helicopter::HelicopterPlant;
use recede_sim::plant::Plant;

/// The recorded closed loop.
#[derive(Debug, Clone, Default)]
pub struct Loop {
    /// Sample times (s).
    pub t: Vec<f64>,
    /// True plant states `[pitch, pitch rate, yaw, yaw rate, roll, roll rate]` (rad).
    pub x: Vec<[f64; 6]>,
    /// Applied inputs (N).
    pub u: Vec<[f64; 2]>,
    /// The present reference (rad), what the errors are measured against.
    pub r: Vec<[f64; 6]>,
    /// Controller time per step (s).
    pub solve_time: Vec<f64>,
    /// Steps whose QP was not solved.
    pub failures: usize,
    /// Largest softened-limit relaxation (rad).
    pub max_relaxation: f64,
}

impl Loop {
    /// Column `i` of the states in degrees.
    pub fn deg(&self, i: usize) -> Vec<f64> {
        self.x.iter().map(|x| x[i] * DEG).collect()
    }

    /// Column `i` of the reference in degrees.
    pub fn ref_deg(&self, i: usize) -> Vec<f64> {
        self.r.iter().map(|r| r[i] * DEG).collect()
    }

    /// RMS error (deg) of state `i` against the reference over the run.
    pub fn rms_deg(&self, i: usize) -> f64 {
        let n = self.x.len().max(1) as f64;
        let s: f64 = self
            .x
            .iter()
            .zip(&self.r)
            .map(|(x, r)| ((x[i] - r[i]) * DEG).powi(2))
            .sum();
        (s / n).sqrt()
    }

    /// Mean controller time per step (s).
    pub fn mean_solve_s(&self) -> f64 {
        self.solve_time.iter().sum::<f64>() / self.solve_time.len().max(1) as f64
    }
}

/// What the experiment gives the loop each step.
pub trait Feed {
    /// The present reference at sample `k` (time `t`), 6 values (rad).
    fn now(&mut self, k: usize, t: f64, r: &mut [f64]);
    /// The reference the controller sees over its horizon (`l·6`, stacked),
    /// given the present values recorded so far (`past`, oldest first).
    fn horizon(&mut self, k: usize, t: f64, past: &[[f64; 6]], out: &mut [f64]);
    /// The output limits over the horizon (`y_min`, `y_max`, `l·6`; the
    /// input fields are empty: the static limits), or `false` to keep the
    /// previous ones.
    fn bounds(&mut self, _k: usize, _t: f64, _b: &mut BoundSchedule) -> bool {
        false
    }
}

/// The helicopter at trimmed hover, sensors as in Chapter 6.
///
/// # Errors
/// Plant construction errors (none for the defaults).
pub fn hover_plant() -> Result<HelicopterPlant> {
    Ok(HelicopterPlant::new(
        HelicopterParams::default(),
        SensorParams::default(),
        &[0.0; 6],
        1e-3,
    )?)
}

/// Flies `mpc` (control horizon `m`) on the nonlinear helicopter from
/// hover for `duration` s, one control step per sample, the reference and
/// limits from `feed`.
///
/// # Errors
/// Controller errors (with the step's time lost: the experiments are fixed
/// set-ups) and plant errors.
pub fn fly(mpc: &mut LinearMpc, m: usize, feed: &mut dyn Feed, duration: f64) -> Result<Loop> {
    let ts = mpc.dt();
    let l = mpc.horizon();
    let mut plant = hover_plant()?;
    let steps = (duration / ts).round() as usize;
    let mut out = Loop::default();
    let mut y = [0.0; 6];
    let mut stacked = vec![0.0; l * 6];
    let mut now = [0.0; 6];
    // Output limits only: the empty input fields keep the static |u| limits.
    let mut schedule = BoundSchedule::unbounded(l, m, mpc.nu(), 6);
    for f in [
        &mut schedule.u_min,
        &mut schedule.u_max,
        &mut schedule.du_min,
        &mut schedule.du_max,
    ] {
        f.clear();
    }
    for k in 0..=steps {
        let t = k as f64 * ts;
        plant.measure(&mut y);
        feed.now(k, t, &mut now);
        out.r.push(now);
        feed.horizon(k, t, &out.r, &mut stacked);
        if feed.bounds(k, t, &mut schedule) {
            mpc.set_bounds(&schedule)?;
        }
        let step = mpc.control(t, &y, &stacked, &[])?;
        let u = [step.u[0], step.u[1]];
        out.solve_time.push(step.stats.solve_time);
        if !step.stats.status.is_solved() {
            out.failures += 1;
        }
        out.max_relaxation = out.max_relaxation.max(step.stats.max_relaxation);
        let s = plant.state();
        out.x.push([s[0], s[1], s[2], s[3], s[4], s[5]]);
        out.u.push(u);
        out.t.push(t);
        if k < steps {
            plant.advance(t, ts, &u)?;
        }
    }
    Ok(out)
}

/// The first time (s) at which `v` leaves its initial value by more than
/// `threshold` (absolute); `None` if it never does.
pub fn first_move(t: &[f64], v: &[f64], threshold: f64) -> Option<f64> {
    let v0 = *v.first()?;
    v.iter()
        .position(|x| (x - v0).abs() > threshold)
        .map(|i| t[i])
}

/// The Chapter 6 controller (hover model at 40 Hz, Q and R of (6.1),
/// |u| <= 1.25 N) with `l = m = horizon`, reference preview on or off and
/// optional extra constraints (per-step channels, soft outputs).
///
/// # Errors
/// Controller construction errors.
pub fn heli_mpc(
    horizon: usize,
    preview: bool,
    edit: impl FnOnce(&mut recede::linear::Constraints),
    basis: Option<recede::basis::BasisSpec>,
) -> Result<LinearMpc> {
    use recede::linear::{Constraints, LinearMpcSettings, Weights};
    use recede_plants::helicopter::Helicopter;
    use recede_sim::helicopter::{CH6_DT, CH6_Q, CH6_R, CH6_U_MAX};
    let model = Helicopter::new(HelicopterParams::default())?.hover_model(CH6_DT)?;
    let mut c = Constraints::input_limits(&[CH6_U_MAX, CH6_U_MAX]);
    edit(&mut c);
    let settings = LinearMpcSettings {
        constraints: Some(c),
        basis,
        preview,
        ..LinearMpcSettings::new(horizon, Weights::diagonal(&CH6_Q, &[CH6_R, CH6_R]))
    };
    Ok(LinearMpc::new(model, settings)?)
}
