//! `future-anticipation` (thesis Section 10.1, beyond the thesis): how far
//! ahead the helicopter starts to move for a step it sees coming, with the
//! reference previewed over the horizon or only its present value held, at
//! horizons of 10 (the thesis), 40 and 80 steps at 40 Hz.

use super::future_common::{first_move, fly, heli_mpc, loop_margins, settings_note, Feed, Loop};
use crate::error::Result;
use crate::report::{nums, Check, Experiment};
use recede::linear::Constraints;
use recede_sim::plot::{Figure, Panel};
use serde_json::json;

/// The horizons compared (steps at 40 Hz).
pub const HORIZONS: [usize; 3] = [10, 40, 80];
/// Time of the steps (s).
pub const STEP_AT_S: f64 = 3.0;
/// The pitch step (deg) and the travel (yaw) step (deg).
pub const PITCH_STEP_DEG: f64 = 10.0;
/// The travel (yaw) step (deg).
pub const YAW_STEP_DEG: f64 = 30.0;
/// Length of the pitch and the travel runs (s).
pub const PITCH_RUN_S: f64 = 8.0;
/// Length of the travel run (s).
pub const YAW_RUN_S: f64 = 10.0;
/// A response "starts" when it leaves its initial value by this fraction of the step.
pub const MOVE_FRACTION: f64 = 0.01;

/// A step of output `axis` (0 pitch, 2 yaw) by `size` rad at [`STEP_AT_S`],
/// the stacked horizon given as is (the controller's preview setting
/// decides whether it uses more than the present value).
struct Step {
    axis: usize,
    size: f64,
    ts: f64,
}

impl Step {
    fn at(&self, t: f64) -> f64 {
        if t + 1e-9 >= STEP_AT_S {
            self.size
        } else {
            0.0
        }
    }
}

impl Feed for Step {
    fn now(&mut self, _k: usize, t: f64, r: &mut [f64]) {
        r.fill(0.0);
        r[self.axis] = self.at(t);
    }
    fn horizon(&mut self, _k: usize, t: f64, _past: &[[f64; 6]], out: &mut [f64]) {
        out.fill(0.0);
        for (i, row) in out.chunks_mut(6).enumerate() {
            row[self.axis] = self.at(t + i as f64 * self.ts);
        }
    }
}

/// One step run.
pub struct StepRun {
    /// The loop.
    pub run: Loop,
    /// How long before the step the stepped output moved by more than 1 %
    /// of the step (s); negative if after it, NaN if never.
    pub lead_s: f64,
    /// RMS error of the stepped output (deg).
    pub rms_deg: f64,
}

/// Runs a step of `axis` (0 pitch, 2 yaw) at horizon `l` with preview on
/// or off, for the run's full length.
///
/// # Errors
/// Controller or plant errors.
pub fn step_run(axis: usize, l: usize, preview: bool) -> Result<StepRun> {
    let dur = if axis == 0 { PITCH_RUN_S } else { YAW_RUN_S };
    step_run_for(axis, l, preview, dur)
}

/// As [`step_run`], for `dur` s (a shorter run has the same lead time when
/// it extends past the step).
///
/// # Errors
/// Controller or plant errors.
pub fn step_run_for(axis: usize, l: usize, preview: bool, dur: f64) -> Result<StepRun> {
    let size_deg = if axis == 0 {
        PITCH_STEP_DEG
    } else {
        YAW_STEP_DEG
    };
    let mut mpc = heli_mpc(l, preview, |_: &mut Constraints| {}, None)?;
    let ts = recede_sim::helicopter::CH6_DT;
    let mut feed = Step {
        axis,
        size: size_deg.to_radians(),
        ts,
    };
    let run = fly(&mut mpc, l, &mut feed, dur)?;
    let v: Vec<f64> = run.x.iter().map(|x| x[axis]).collect();
    let lead_s = first_move(&run.t, &v, MOVE_FRACTION * size_deg.to_radians())
        .map_or(f64::NAN, |t| STEP_AT_S - t);
    let rms_deg = run.rms_deg(axis);
    Ok(StepRun {
        run,
        lead_s,
        rms_deg,
    })
}

/// The experiment.
///
/// # Errors
/// Controller or plant errors.
pub fn future_anticipation() -> Result<Experiment> {
    let mut lead = Vec::new();
    let mut lead_yaw = Vec::new();
    let (mut rms_on, mut rms_off) = (Vec::new(), Vec::new());
    let (mut pitch_on, mut pitch_off, mut yaw_on, mut yaw_off) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let mut pitch_panel = Panel::new("Pitch step", "t (s)", "pitch (deg)");
    let mut yaw_panel = Panel::new("Travel (yaw) step", "t (s)", "yaw (deg)");
    let (mut radius, mut damping) = (Vec::new(), Vec::new());
    for &l in &HORIZONS {
        let (r, z) = loop_margins(&heli_mpc(l, true, |_: &mut Constraints| {}, None)?)?;
        radius.push(r);
        damping.push(z);
        let p_on = step_run(0, l, true)?;
        let p_off = step_run(0, l, false)?;
        let y_on = step_run(2, l, true)?;
        let y_off = step_run(2, l, false)?;
        lead.push(p_on.lead_s);
        lead_yaw.push(y_on.lead_s);
        // One number per horizon and setting: the RMS over both runs.
        let both = |a: f64, b: f64| ((a * a + b * b) / 2.0).sqrt();
        rms_on.push(both(p_on.rms_deg, y_on.rms_deg));
        rms_off.push(both(p_off.rms_deg, y_off.rms_deg));
        pitch_on.push(p_on.rms_deg);
        pitch_off.push(p_off.rms_deg);
        yaw_on.push(y_on.rms_deg);
        yaw_off.push(y_off.rms_deg);
        pitch_panel = pitch_panel
            .line(
                format!("l = {l}, preview"),
                p_on.run.t.clone(),
                p_on.run.deg(0),
            )
            .dotted(
                format!("l = {l}, held"),
                p_off.run.t.clone(),
                p_off.run.deg(0),
            );
        yaw_panel = yaw_panel
            .line(
                format!("l = {l}, preview"),
                y_on.run.t.clone(),
                y_on.run.deg(2),
            )
            .dotted(
                format!("l = {l}, held"),
                y_off.run.t.clone(),
                y_off.run.deg(2),
            );
        if l == HORIZONS[0] {
            pitch_panel = pitch_panel.dashed("reference", p_on.run.t.clone(), p_on.run.ref_deg(0));
            yaw_panel = yaw_panel.dashed("reference", y_on.run.t.clone(), y_on.run.ref_deg(2));
        }
    }
    let labels: Vec<String> = HORIZONS.iter().map(|l| format!("l = {l}")).collect();
    let fig = Figure::new(
        "future-anticipation",
        "Steps seen coming: preview on (solid) and off (dotted)",
    )
    .panel(pitch_panel.vline(STEP_AT_S, "step"))
    .panel(yaw_panel.vline(STEP_AT_S, "step"));
    let found = format!(
        "Expected (Section 10.1): with a horizon long enough the controller would see \
         reference changes coming and act before them. Found: with preview the pitch starts \
         {:.3}, {:.3}, {:.3} s ahead of its step at l = {}, {}, {} (at most l Ts: it cannot \
         react to what it does not see) and the travel {:.3}, {:.3}, {:.3} s; preview lowers \
         the RMS error at every horizon, from {:.2}, {:.2}, {:.2} to {:.2}, {:.2}, {:.2} deg. \
         At l = 10 (0.25 s) the travel hardly moves within the run, preview or not (its lead \
         is negative: it leaves 0 after the step): the travel answers the thrust through the \
         roll, a chain of four integrations whose response 0.25 s ahead is too small for the \
         travel error to weigh in the plan, so the law leaves it to its slowest mode \
         (closed-loop spectral radius {:.5} at l = 10).",
        lead[0],
        lead[1],
        lead[2],
        HORIZONS[0],
        HORIZONS[1],
        HORIZONS[2],
        lead_yaw[0],
        lead_yaw[1],
        lead_yaw[2],
        rms_off[0],
        rms_off[1],
        rms_off[2],
        rms_on[0],
        rms_on[1],
        rms_on[2],
        radius[0],
    );
    let why = "the thesis ran l = 10 only and did not compare preview settings (Section 10.1 \
               leaves longer horizons to future hardware)";
    Ok(Experiment::new(
        "future-anticipation",
        "Reference preview: anticipation of pitch and travel steps at l = 10, 40, 80 (40 Hz)",
    )
    .summary(format!(
        "The Chapter 6 controller (|u| <= 1.25 N) flies a {PITCH_STEP_DEG} deg pitch step and a \
         {YAW_STEP_DEG} deg travel (yaw) step at t = {STEP_AT_S} s from hover, once with the \
         reference previewed over the horizon and once with only its present value held."
    ))
    .value("horizons", json!(HORIZONS))
    .value("lead_time_s", nums(&lead))
    .value("lead_time_yaw_s", nums(&lead_yaw))
    .value(
        "rms_deg",
        json!({"preview": nums(&rms_on), "no_preview": nums(&rms_off)}),
    )
    .value(
        "rms_pitch_deg",
        json!({"preview": nums(&pitch_on), "no_preview": nums(&pitch_off)}),
    )
    .value(
        "rms_yaw_deg",
        json!({"preview": nums(&yaw_on), "no_preview": nums(&yaw_off)}),
    )
    .value("closed_loop_radius", nums(&radius))
    .value("closed_loop_min_damping_ratio", nums(&damping))
    .check(Check::beyond("lead time, pitch step (s)", "/lead_time_s", why).labels(labels.clone()))
    .check(
        Check::beyond("lead time, travel step (s)", "/lead_time_yaw_s", why).labels(labels.clone()),
    )
    .check(
        Check::beyond("RMS error, preview (deg)", "/rms_deg/preview", why).labels(labels.clone()),
    )
    .check(Check::beyond("RMS error, held (deg)", "/rms_deg/no_preview", why).labels(labels))
    .figure(fig)
    .note(format!(
        "lead_time_s: how long before the pitch step the true pitch first leaves 0 by more than \
         {} % of the step, preview on, per horizon (lead_time_yaw_s the same for the travel \
         step). With preview off the controller cannot move before the step (the lead time \
         is at most 0). rms_deg: per horizon, sqrt of the mean of the squared RMS errors of \
         the stepped axis over the pitch run ({PITCH_RUN_S} s) and the travel run \
         ({YAW_RUN_S} s); rms_pitch_deg and rms_yaw_deg give them separately.",
        100.0 * MOVE_FRACTION
    ))
    .note(
        "closed_loop_radius, closed_loop_min_damping_ratio: per horizon, the largest pole \
         magnitude and the smallest damping ratio of the unconstrained law on its linear \
         model (all below 1 and above 0: stable at every horizon compared).",
    )
    .note(settings_note("l = m = 10, 40, 80"))
    .note(found))
}
