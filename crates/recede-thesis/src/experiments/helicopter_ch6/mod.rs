//! Chapter 6: linear MPC of the 3DOF helicopter (Figs 6-3..6-20, Tables
//! 6.1, 6.2) on the nonlinear plant with the rig's sensors, offline.

use super::common::DEG;
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use recede::basis::{BasisKind, BasisSpec};
use recede_sim::helicopter::{ch6_mpc, Ch6Settings, HelicopterPlant, Run};
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::{simulate, SimResult};
use serde_json::Value;

mod figures;
#[allow(unused_imports)]
pub use figures::*;

/// Duration of every run (s).
pub const RUN_S: f64 = 100.0;
/// Start of the RMS window (s): the thesis leaves out the first 10 s.
pub const RMS_FROM_S: f64 = 10.0;

/// One flight and its metrics.
pub struct Flight {
    /// The recorded run.
    pub result: SimResult,
    /// RMS errors `[pitch, yaw, roll]` (deg) of the sensed angles over [10, 100] s.
    pub rms_deg: [f64; 3],
    /// Largest |roll| (deg, true state) after the start.
    pub max_roll_deg: f64,
    /// Mean and max controller time per step (s).
    pub compute_mean_max: (f64, f64),
}

/// Flies `run` for `duration` s from rest on the table with the Chapter 6 controller.
///
/// # Errors
/// Controller construction or simulation errors.
pub fn fly(run: Run, settings: &Ch6Settings, duration: f64) -> Result<Flight> {
    let mut mpc = ch6_mpc(settings)?;
    let mut plant = HelicopterPlant::at_rest();
    let reference = move |t: f64, r: &mut [f64]| run.reference(t, r);
    let result = simulate(&mut plant, &mut mpc, &reference, duration)?;
    Ok(metrics(result))
}

/// RMS errors, roll peak and compute times of a recorded helicopter run.
pub fn metrics(result: SimResult) -> Flight {
    let mut sq = [0.0; 3];
    let mut n = 0usize;
    let mut max_roll = 0.0f64;
    for (k, &t) in result.t.iter().enumerate() {
        max_roll = max_roll.max(result.x[k][4].abs() * DEG);
        if t + 1e-9 < RMS_FROM_S {
            continue;
        }
        let (y, r) = (&result.y[k], &result.reference[k]);
        for (j, i) in [0usize, 2, 4].into_iter().enumerate() {
            let e = (y[i] - r[i]) * DEG;
            sq[j] += e * e;
        }
        n += 1;
    }
    let rms = sq.map(|s| (s / n.max(1) as f64).sqrt());
    let st = result.solve_times();
    let mean = st.iter().sum::<f64>() / st.len().max(1) as f64;
    let max = st.iter().copied().fold(0.0, f64::max);
    Flight {
        result,
        rms_deg: rms,
        max_roll_deg: max_roll,
        compute_mean_max: (mean, max),
    }
}

fn deg_col(r: &SimResult, rows: &[Vec<f64>], i: usize) -> Vec<f64> {
    let _ = r;
    rows.iter().map(|v| v[i] * DEG).collect()
}

/// The three angle panels and the thrust panel of a run (sensed angles, as the rig plots).
fn flight_figure(name: &str, title: &str, f: &Flight, roll_limit: Option<f64>) -> Figure {
    let r = &f.result;
    let mut fig = Figure::new(name, title);
    for (i, what) in [(0usize, "Pitch"), (2, "Yaw"), (4, "Roll")] {
        let mut p = Panel::new(format!("{what} (deg)"), "t (s)", format!("{what} (deg)"))
            .line("3DOF helicopter", r.t.clone(), deg_col(r, &r.y, i))
            .dashed("reference", r.t.clone(), deg_col(r, &r.reference, i));
        if i == 4 {
            if let Some(lim) = roll_limit {
                p = p
                    .hline(lim, format!("+{lim} deg"))
                    .hline(-lim, format!("-{lim} deg"));
            }
        }
        fig = fig.panel(p);
    }
    let u = Panel::new("Thrust deviations", "t (s)", "u (N)")
        .line("u1", r.t.clone(), SimResult::column(&r.u, 0))
        .line("u2", r.t.clone(), SimResult::column(&r.u, 1));
    fig.panel(u).columns(2)
}

fn flight_experiment(
    id: &str,
    title: &str,
    run: Run,
    settings: &Ch6Settings,
    thesis: &[(&str, Value)],
    summary: &str,
) -> Result<Experiment> {
    let f = fly(run, settings, RUN_S)?;
    let mut e = Experiment::new(id, title)
        .summary(summary)
        .value("rms_deg", nums(&f.rms_deg))
        .value("max_abs_roll_deg", num(f.max_roll_deg))
        .value("compute_mean_s", num(f.compute_mean_max.0))
        .value("compute_max_s", num(f.compute_mean_max.1))
        .value("qp_failures", Value::from(f.result.failures))
        .value("max_relaxation_rad", num(f.result.max_relaxation));
    if let Some(lim) = settings.roll_limit_deg {
        let over = f
            .result
            .x
            .iter()
            .filter(|x| x[4].abs() * DEG > lim + 1e-9)
            .count();
        e = e
            .value("roll_violation_deg", num((f.max_roll_deg - lim).max(0.0)))
            .value("roll_violation_samples", Value::from(over));
    }
    for (k, v) in thesis {
        e = e.thesis(*k, v.clone());
    }
    let radius = spectral_radius(settings)?;
    e = e.value("closed_loop_radius", num(radius));
    if run == Run::Q2 {
        e = q2_evidence(e, &f, settings, radius)?;
    }
    e = flight_checks(e, thesis, settings.roll_limit_deg);
    let fig = flight_figure(id, title, &f, settings.roll_limit_deg);
    Ok(e.figure(fig).note(
        "RMS errors of the sensed (encoder) angles against the reference over [10, 100] s, \
         deg, in the order [pitch, yaw, roll]. The references are docs/models.md §2's fixed versions \
         of the thesis's hand-given steps; the controller previews them over its horizon. \
         Compute times are this machine's, measured inside the controller (not the 500 MHz PC).",
    ))
}

/// Scale of the yaw steps of the small-step sensitivity run of Q2 (1/20:
/// 4.5 .. 18 deg changes, inside the linear range of the rig).
pub const Q2_SMALL_SCALE: f64 = 0.05;

/// Largest overshoot (deg, in units of the unscaled reference) of the yaw
/// past the -180 deg level after the -360 deg change at 34 s, and the
/// largest |yaw error| over [90, 100] s (the ringing at the end).
fn q2_yaw_swing(r: &SimResult, scale: f64) -> (f64, f64) {
    let (mut over, mut late) = (0.0f64, 0.0f64);
    for (k, &t) in r.t.iter().enumerate() {
        let (y, rf) = (r.y[k][2] * DEG / scale, r.reference[k][2] * DEG / scale);
        if (34.0..60.0).contains(&t) {
            over = over.max(-180.0 - y);
        }
        if t >= 90.0 {
            late = late.max((y - rf).abs());
        }
    }
    (over, late)
}

/// The slowest closed-loop mode of the unconstrained Chapter 6 law on the
/// linear model: time constant (s), damping ratio and period (s) of
/// `s = ln(z) / Ts` for the largest |z|.
fn slowest_mode(settings: &Ch6Settings) -> Result<(f64, f64, f64)> {
    let mpc = ch6_mpc(settings)?;
    let k = mpc.state_feedback();
    let poles = recede::analysis::closed_loop_poles(mpc.model(), &k)?;
    let dt = settings.dt;
    let slow = poles
        .iter()
        .copied()
        .fold(None::<nalgebra::Complex<f64>>, |m, z| match m {
            Some(b) if b.norm() >= z.norm() => Some(b),
            _ => Some(z),
        });
    Ok(match slow {
        Some(z) if z.norm() > 0.0 => {
            let sc = z.ln() / dt;
            let wn = sc.norm();
            let period = if sc.im.abs() > 1e-9 {
                std::f64::consts::TAU / sc.im.abs()
            } else {
                f64::INFINITY
            };
            (-1.0 / sc.re, -sc.re / wn, period)
        }
        _ => (f64::NAN, f64::NAN, f64::NAN),
    })
}

/// Yaw-rate weight Q(psidot) of the tuned Q2 variant (the thesis's is 0):
/// the smallest of 0, 5, 20, 50, 100 that makes the slowest closed-loop mode
/// of the l = 10 law critically damped (measured: zeta 0.10, 0.29, 1.0).
pub const Q2_TUNED_Q_PSIDOT: f64 = 20.0;

/// The evidence on the Q2 yaw swing: the slowest closed-loop mode of the
/// unconstrained law on the linear model, and the same run with every yaw
/// step scaled by [`Q2_SMALL_SCALE`] (linear range: no saturated input, roll
/// far below its limit). A swing of the same relative size in both is the
/// linear law's; one that shrinks with the step is the large-step saturation.
fn q2_evidence(
    e: Experiment,
    f: &Flight,
    settings: &Ch6Settings,
    radius: f64,
) -> Result<Experiment> {
    let (tau, zeta, period) = slowest_mode(settings)?;
    let mut small_mpc = ch6_mpc(settings)?;
    let mut plant = HelicopterPlant::at_rest();
    let reference = move |t: f64, r: &mut [f64]| {
        Run::Q2.reference(t, r);
        r[2] *= Q2_SMALL_SCALE;
    };
    let small = metrics(simulate(&mut plant, &mut small_mpc, &reference, RUN_S)?);
    let mut tuned_settings = settings.clone();
    tuned_settings.q[3] = Q2_TUNED_Q_PSIDOT;
    let tuned = fly(Run::Q2, &tuned_settings, RUN_S)?;
    let (tau_t, zeta_t, _) = slowest_mode(&tuned_settings)?;
    let (over_t, late_t) = q2_yaw_swing(&tuned.result, 1.0);
    let (over, late) = q2_yaw_swing(&f.result, 1.0);
    let (over_s, late_s) = q2_yaw_swing(&small.result, Q2_SMALL_SCALE);
    let small_yaw_rms = small.rms_deg[1] / Q2_SMALL_SCALE;
    let below = match settings.roll_limit_deg {
        Some(lim) if small.max_roll_deg < lim => ", below the roll limit",
        _ => "",
    };
    // Same relative swing in the linear range (at least half): the linear law.
    let verdict = if over_s >= 0.5 * over {
        "So the swing is the linear law's: the lightly damped yaw mode of the reconstructed \
         model under the thesis weights, present at any step size."
    } else {
        "So the swing is mostly a large-step effect: with saturated thrusts (and the roll \
         limit) the yaw rate builds up beyond what the short prediction brakes in time; in \
         the linear range the same law swings much less, the slow mode remaining."
    };
    Ok(e.value("slowest_mode_time_constant_s", num(tau))
        .value("slowest_mode_damping_ratio", num(zeta))
        .value("yaw_overshoot_past_minus_180_deg", num(over))
        .value("yaw_error_max_90_100s_deg", num(late))
        .value("small_steps_scale", num(Q2_SMALL_SCALE))
        .value("small_steps_yaw_rms_scaled_deg", num(small_yaw_rms))
        .value("small_steps_yaw_overshoot_scaled_deg", num(over_s))
        .value("small_steps_yaw_error_max_90_100s_scaled_deg", num(late_s))
        .value("small_steps_max_abs_roll_deg", num(small.max_roll_deg))
        .value("tuned_q_psidot", num(Q2_TUNED_Q_PSIDOT))
        .value("tuned_slowest_mode_damping_ratio", num(zeta_t))
        .value("tuned_slowest_mode_time_constant_s", num(tau_t))
        .value("tuned_yaw_overshoot_past_minus_180_deg", num(over_t))
        .value("tuned_yaw_error_max_90_100s_deg", num(late_t))
        .value("tuned_rms_deg", nums(&tuned.rms_deg))
        .note(format!(
            "The yaw swing (issue 16): not a wrap-around or reference defect. The travel encoder \
             is not wrapped (a continuous angle, as on the rig) and the reference steps from +180 \
             to -180 deg at 34 s, the -360 deg yaw change the thesis describes; our yaw \
             overshoots -180 deg by {over:.0} deg and is still {late:.0} deg off at 90-100 s. \
             The slowest closed-loop mode of the unconstrained law on the reconstructed linear \
             model has time constant {tau:.1} s, damping ratio {zeta:.3}, period {period:.1} s \
             (spectral radius {radius:.5}; Q(psidot) = {}, and the {:.3} s prediction \
             does not see the yaw rate the roll builds up). The same controller on the same run \
             with every yaw step scaled by {Q2_SMALL_SCALE} (the linear range: largest |roll| \
             {:.1} deg against {:.1} deg{below}) overshoots by \
             {over_s:.0} deg and ends {late_s:.0} deg off, in full-run units, yaw RMS \
             {small_yaw_rms:.1} deg against {:.1} deg. {verdict} The thesis weights are the \
             experiment, so they are kept; Figs 6-15..6-17 add Q(psidot) = {BASIS_Q_PSIDOT}. \
             The fix, shown beside it (tuned_* values): a yaw-rate weight Q(psidot) = \
             {Q2_TUNED_Q_PSIDOT} at the same horizon makes the slowest mode critically damped \
             (damping ratio {zeta_t:.2}, time constant {tau_t:.1} s); the yaw then overshoots \
             -180 deg by {over_t:.0} deg and ends {late_t:.1} deg off at 90-100 s, RMS \
             [pitch, yaw, roll] = [{:.2}, {:.1}, {:.1}] deg. What remains of the yaw RMS is the \
             slew: a 360 deg travel step at the roll limit takes tens of seconds on this rig \
             model. The thesis printed no RMS for Q2.",
            settings.q[3],
            settings.horizon as f64 * settings.dt,
            small.max_roll_deg,
            f.max_roll_deg,
            f.rms_deg[1],
            tuned.rms_deg[0],
            tuned.rms_deg[1],
            tuned.rms_deg[2]
        )))
}

/// Why the thesis's helicopter RMS errors are not comparable with ours.
const RIG_RMS: &str = "not comparable: the thesis measured the real rig (sensor noise, disturbances, \
                       asymmetries); ours is the idealised reconstructed model (docs/models.md \u{a7}2)";
/// Why the thesis's computation times are not comparable with ours.
const RIG_TIME: &str = "not comparable: the thesis timed MATLAB/WinCon on a 500 MHz PC; ours is \
                        compiled Rust on this machine";

/// The checks of one flight: RMS errors and the largest compute time
/// against the thesis (not comparable: real rig, other hardware), and,
/// with a roll limit, the slight violation the thesis reports (6.4.2).
fn flight_checks(
    mut e: Experiment,
    thesis: &[(&str, Value)],
    roll_limit: Option<f64>,
) -> Experiment {
    let axes = ["pitch", "yaw", "roll"];
    let rms = thesis
        .iter()
        .find(|(k, _)| *k == "rms_deg")
        .map(|(_, v)| v.clone());
    match rms.as_ref().and_then(Value::as_array) {
        Some(t) if t.len() == 3 => {
            e = e.check(
                Check::at(
                    "RMS error (deg)",
                    "/rms_deg",
                    Value::Array(t.clone()),
                    Tolerance::NotComparable,
                    RIG_RMS,
                )
                .labels(axes),
            );
        }
        Some(t) => {
            // The thesis prints fewer axes (Q1: pitch and yaw); compare each one it prints.
            for (i, v) in t.iter().enumerate() {
                e = e.check(Check::at(
                    format!("RMS error, {} (deg)", axes[i.min(2)]),
                    format!("/rms_deg/{i}"),
                    v.clone(),
                    Tolerance::NotComparable,
                    RIG_RMS,
                ));
            }
        }
        None => {
            e = e.check(
                Check::beyond(
                    "RMS error (deg)",
                    "/rms_deg",
                    "the thesis prints no RMS error for this run",
                )
                .labels(axes),
            );
        }
    }
    if let Some((_, t)) = thesis.iter().find(|(k, _)| *k == "compute_max_s") {
        e = e.check(Check::at(
            "largest compute time per step (s)",
            "/compute_max_s",
            t.clone(),
            Tolerance::NotComparable,
            RIG_TIME,
        ));
    }
    if roll_limit.is_some() {
        let violated = e
            .values
            .get("roll_violation_deg")
            .and_then(Value::as_f64)
            .is_some_and(|v| v > 0.0);
        e = e.check(Check::derived(
            "roll limit slightly violated",
            Value::Bool(violated),
            true,
            Tolerance::abs(0.0),
            "qualitative: the thesis reports that the roll constraint is slightly violated (6.4.2); \
             the size of our violation is in the values below",
        ));
    }
    e
}

fn settings(roll: Option<f64>) -> Ch6Settings {
    Ch6Settings {
        roll_limit_deg: roll,
        ..Default::default()
    }
}

/// Weight on the yaw rate added for the l = 15 runs (see [`basis_settings`]).
pub const BASIS_Q_PSIDOT: f64 = 5.0;

/// The basis variant (6.5): l = m = 15, Legendre degrees 0..9 per input
/// (10 of the 15 pulses per input), orthonormalised (same span as raw D.3).
///
/// **Tuned**: with the thesis weights (6.1) the unconstrained l = 15 law is
/// unstable on the reconstructed model (a yaw mode outside the unit circle,
/// for l from about 12 to 40, with or without the basis); a yaw-rate
/// weight `Q(psidot) = 5` is the smallest of 0.5, 1, 2, 5, 10 that makes
/// l = 12..50 stable. The experiments report the spectral radii.
pub fn basis_settings(roll: Option<f64>) -> Ch6Settings {
    let mut q = recede_sim::helicopter::CH6_Q;
    q[3] = BASIS_Q_PSIDOT;
    Ch6Settings {
        horizon: 15,
        roll_limit_deg: roll,
        basis: Some(BasisSpec::new(BasisKind::Legendre, 10)),
        q,
        ..Default::default()
    }
}

/// Largest closed-loop pole magnitude of the unconstrained law of `s` on
/// its own linear model (> 1: unstable).
///
/// # Errors
/// Controller construction or eigenvalue errors.
pub fn spectral_radius(s: &Ch6Settings) -> Result<f64> {
    let mpc = ch6_mpc(s)?;
    let k = mpc.state_feedback();
    let p = recede::analysis::closed_loop_poles(mpc.model(), &k)?;
    Ok(p.iter().map(|c| c.norm()).fold(0.0, f64::max))
}

/// Values and a note on the stability of the thesis weights against the tuned ones.
fn stability_note(e: Experiment, tuned: &Ch6Settings) -> Result<Experiment> {
    let thesis_w = Ch6Settings {
        q: recede_sim::helicopter::CH6_Q,
        ..tuned.clone()
    };
    let (r0, r1) = (spectral_radius(&thesis_w)?, spectral_radius(tuned)?);
    Ok(e.value("closed_loop_radius_thesis_weights", num(r0))
        .value("closed_loop_radius_tuned", num(r1))
        .note(format!(
            "Tuned: with the thesis weights (6.1) the unconstrained l = m = {} law with this \
             basis has closed-loop spectral radius {r0:.5} on the reconstructed model \
             (unstable, a yaw mode); the runs add Q(psidot) = {BASIS_Q_PSIDOT}, radius {r1:.5}.",
            tuned.horizon
        )))
}
