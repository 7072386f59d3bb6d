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
    // Output limits only: the empty input fields keep the static |u| limits;
    // the output fields start from the static roll limit of [`heli_mpc`]
    // (a full field replaces the static one), the feed sets the rest.
    let mut schedule = BoundSchedule::unbounded(l, m, mpc.nu(), 6);
    for f in [
        &mut schedule.u_min,
        &mut schedule.u_max,
        &mut schedule.du_min,
        &mut schedule.du_max,
    ] {
        f.clear();
    }
    let roll = ROLL_LIMIT_DEG.to_radians();
    for (lo, hi) in schedule
        .y_min
        .chunks_mut(6)
        .zip(schedule.y_max.chunks_mut(6))
    {
        lo[4] = -roll;
        hi[4] = roll;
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

/// Weight on the yaw (travel) rate of the future-work controller; the
/// thesis's Q (6.1) has none.
///
/// **Tuned, for the future-work experiments only** (Chapter 6 keeps (6.1)):
/// with Q(psidot) = 0 the unconstrained law on the reconstructed model is
/// unstable for l from about 12 to 30 and barely damped at l = 40 (damping
/// ratio 0.026, a 3.8 s travel oscillation) and l = 10 (0.10, time constant
/// 42 s, issue 16), so the comparison across l = 10, 40, 80 would compare
/// stability margins, not horizons. The Chapter 6 basis runs' value 5
/// ([`super::helicopter_ch6::BASIS_Q_PSIDOT`]) leaves a damping ratio of
/// 0.22 at l = 40 and a 14 s slowest mode at l = 10; 10 gives 0.38 and 7 s
/// (0.58 at l = 80), and every l from 10 to 80 is stable (tested).
pub const Q_PSIDOT: f64 = 10.0;

/// Symmetric soft roll limit of the future-work controller (deg): the
/// thesis's value of Figs 6-9..6-11 (6.4.2).
///
/// The travel is driven by tilting the thrust with the roll; the linear
/// hover model does not know that the lift falls as cos(roll). With the
/// thesis's small roll weight (0.1) and no limit, a travel demand of tens
/// of degrees is planned with rolls beyond 90 deg: on the nonlinear plant
/// the arm loses its lift, drops onto the table (-25 deg) and the propeller
/// frame turns over (this was the runaway of future-pilot before).
pub const ROLL_LIMIT_DEG: f64 = 35.0;

/// The output weights of the future-work controller: (6.1) with
/// Q(psidot) = [`Q_PSIDOT`].
pub fn future_q() -> [f64; 6] {
    let mut q = recede_sim::helicopter::CH6_Q;
    q[3] = Q_PSIDOT;
    q
}

/// The controller settings the future-work experiments state in their notes.
pub fn settings_note(horizons: &str) -> String {
    let q = future_q();
    format!(
        "Controller (all runs): the Chapter 6 hover model at 40 Hz, {horizons}, \
         |u| <= {} N, R = {} per motor, Q = diag{q:?} on [pitch, pitch rate, travel, \
         travel rate, roll, roll rate], soft roll limit +-{ROLL_LIMIT_DEG} deg (l1 and \
         quadratic penalty), from hover. Differences from the thesis (6.1), here only: \
         Q(travel rate) = {Q_PSIDOT} instead of 0, because with 0 the unconstrained law \
         of the reconstructed model is unstable for l of about 12..30 and barely damped \
         at l = 40 (damping ratio 0.026) and l = 10 (0.10, issue 16) (the Chapter 6 \
         basis runs' 5 leaves 0.22 at l = 40, {Q_PSIDOT} gives 0.38), and the roll limit \
         of the thesis's roll-limited runs (6.4.2), because without it the controller \
         plans rolls past 90 deg for travel demands of tens of degrees (the linear model \
         does not see the lift fall as cos(roll)) and the nonlinear helicopter drops to \
         the table and turns over.",
        recede_sim::helicopter::CH6_U_MAX,
        recede_sim::helicopter::CH6_R,
    )
}

/// The closed-loop spectral radius and the smallest damping ratio of the
/// unconstrained law of `mpc` on its own linear model.
///
/// # Errors
/// Eigenvalue errors.
pub fn loop_margins(mpc: &LinearMpc) -> Result<(f64, f64)> {
    let k = mpc.state_feedback();
    let p = recede::analysis::closed_loop_poles(mpc.model(), &k)?;
    let dt = mpc.dt();
    let radius = p.iter().map(|z| z.norm()).fold(0.0, f64::max);
    let zeta = p
        .iter()
        .filter(|z| z.norm() > 0.0)
        .map(|z| {
            let s = z.ln() / dt;
            -s.re / s.norm()
        })
        .fold(f64::INFINITY, f64::min);
    Ok((radius, zeta))
}

/// The future-work controller: the Chapter 6 hover model at 40 Hz, R of
/// (6.1), |u| <= 1.25 N, Q of [`future_q`], the soft roll limit
/// [`ROLL_LIMIT_DEG`], with `l = m = horizon`, reference preview on or off
/// and optional extra constraints (per-step channels, soft outputs).
///
/// # Errors
/// Controller construction errors.
pub fn heli_mpc(
    horizon: usize,
    preview: bool,
    edit: impl FnOnce(&mut recede::linear::Constraints),
    basis: Option<recede::basis::BasisSpec>,
) -> Result<LinearMpc> {
    use recede::linear::{Constraints, LinearMpcSettings, SoftPenalty, Weights};
    use recede_plants::helicopter::Helicopter;
    use recede_sim::helicopter::{CH6_DT, CH6_R, CH6_U_MAX};
    let model = Helicopter::new(HelicopterParams::default())?.hover_model(CH6_DT)?;
    let mut c = Constraints::input_limits(&[CH6_U_MAX, CH6_U_MAX]);
    let (r, inf) = (ROLL_LIMIT_DEG.to_radians(), f64::INFINITY);
    c.y_min = vec![-inf, -inf, -inf, -inf, -r, -inf];
    c.y_max = vec![inf, inf, inf, inf, r, inf];
    c.soft_outputs = Some(SoftPenalty::default());
    edit(&mut c);
    let settings = LinearMpcSettings {
        constraints: Some(c),
        basis,
        preview,
        ..LinearMpcSettings::new(horizon, Weights::diagonal(&future_q(), &[CH6_R, CH6_R]))
    };
    Ok(LinearMpc::new(model, settings)?)
}
