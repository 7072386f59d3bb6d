//! The set-ups of the future-work experiments (thesis Section 10.1).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_thesis::experiments::future_anticipation::{step_run_for, HORIZONS, STEP_AT_S};
use recede_thesis::experiments::future_obstacle::Shape;

#[test]
fn with_preview_the_response_leads_the_step_and_the_lead_grows_with_the_horizon() {
    // The runs end 0.5 s after the step: the lead time is decided before it.
    let dur = STEP_AT_S + 0.5;
    let mut leads = Vec::new();
    for &l in &HORIZONS {
        let r = step_run_for(0, l, true, dur).unwrap();
        leads.push(r.lead_s);
    }
    assert!(leads[0] > 0.0, "lead at l = 10: {leads:?}");
    assert!(
        leads.windows(2).all(|w| w[1] > w[0]),
        "lead times do not grow with the horizon: {leads:?}"
    );
    // The controller cannot react to what it does not see: the lead is at
    // most the horizon l Ts (plus one sample of the 1 % threshold).
    for (&l, &lead) in HORIZONS.iter().zip(&leads) {
        assert!(lead <= l as f64 * 0.025 + 1e-9, "l = {l}: lead {lead}");
    }
    // Preview off: nothing moves before the step.
    let off = step_run_for(0, 40, false, dur).unwrap();
    assert!(off.lead_s <= 0.0, "preview off led by {} s", off.lead_s);
}

#[test]
fn the_ramp_limit_rises_to_the_obstacle_and_the_pulse_jumps() {
    let h = 8f64.to_radians();
    assert_eq!(Shape::Pulse.limit(4.9), f64::NEG_INFINITY);
    assert!((Shape::Ramp.limit(4.0) - h / 2.0).abs() < 1e-12);
    assert_eq!(Shape::Pulse.limit(5.0), h);
    assert_eq!(Shape::Ramp.limit(7.1), f64::NEG_INFINITY);
}

#[test]
fn the_future_work_controller_is_stable_and_damped_at_every_horizon_compared() {
    use recede::linear::Constraints;
    use recede_thesis::experiments::future_common::{heli_mpc, loop_margins};
    // Stable for every horizon from the thesis's 10 to 80 (the thesis
    // weights are not for l of about 12..30), damped at those compared.
    for l in 10..=80 {
        let (radius, zeta) =
            loop_margins(&heli_mpc(l, true, |_: &mut Constraints| {}, None).unwrap()).unwrap();
        assert!(radius < 1.0, "l = {l}: spectral radius {radius}");
        if HORIZONS.contains(&l) {
            assert!(zeta > 0.2, "l = {l}: damping ratio {zeta}");
        }
    }
}

#[test]
fn the_pilot_is_followed_within_the_roll_limit_and_far_from_the_table() {
    use recede_thesis::experiments::future_common::ROLL_LIMIT_DEG;
    use recede_thesis::experiments::future_pilot::{
        combined, pilot_run, stick_rms_deg, Prediction, AMPLITUDE_DEG,
    };
    let mut rms = Vec::new();
    for how in [
        Prediction::Constant,
        Prediction::Extrapolated,
        Prediction::Known,
    ] {
        let run = pilot_run(how).unwrap();
        let [sp, sy] = stick_rms_deg(&run);
        let hover = combined(sp, sy);
        let track = combined(run.rms_deg(0), run.rms_deg(2));
        // Following the stick: the error is well below that of staying at
        // hover (the stick's own RMS, 13 deg), so at most 3/4 of it. Before
        // the fix the travel ran away (523 deg).
        assert!(
            track < 0.75 * hover,
            "{}: tracking RMS {track} deg, hover {hover} deg",
            how.name()
        );
        // The soft roll limit holds (up to its relaxation, a fraction of a
        // degree); the arm never comes near the table (-25 deg) and the
        // travel never goes far beyond the stick's peak.
        let roll = run.deg(4).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(roll < ROLL_LIMIT_DEG + 1.0, "{}: roll {roll}", how.name());
        let low = run.deg(0).iter().copied().fold(f64::INFINITY, f64::min);
        assert!(
            low > -AMPLITUDE_DEG.0 - 5.0,
            "{}: pitch down to {low}",
            how.name()
        );
        let far = run.deg(2).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(far < 1.5 * AMPLITUDE_DEG.1, "{}: travel {far}", how.name());
        assert_eq!(run.failures, 0);
        rms.push(track);
    }
    // Knowing the stick's future is the best of the three.
    assert!(rms[2] < rms[0] && rms[2] < rms[1], "{rms:?}");
}

#[test]
fn preview_lowers_the_step_errors_at_every_horizon() {
    use recede_thesis::experiments::future_anticipation::step_run;
    for &l in &HORIZONS {
        for axis in [0, 2] {
            let on = step_run(axis, l, true).unwrap().rms_deg;
            let off = step_run(axis, l, false).unwrap().rms_deg;
            assert!(on <= off, "l = {l}, axis {axis}: preview {on}, held {off}");
            // Bounded by the step itself held as the error for the whole run
            // after it (10 deg and 30 deg): the output goes the right way.
            let size = if axis == 0 { 10.0 } else { 30.0 };
            assert!(on < size, "l = {l}, axis {axis}: RMS {on} deg");
        }
    }
}
