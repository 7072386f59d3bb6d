//! The Chapter 6 controller: roll limits on its own linear model, the
//! scenario file, the Q1 flight from the table, and the Q2 yaw swing and
//! its fix (issue 16).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede::LinearModel;
use recede_sim::helicopter::{ch6_mpc, Ch6Settings, Run};
use recede_sim::plant::Plant;
use recede_sim::scenario::Scenario;
use recede_sim::sim::simulate;
use recede_thesis::experiments::helicopter_ch6::{fly, Q2_TUNED_Q_PSIDOT, RUN_S};
use std::path::Path;

/// The controller's own discrete model as the plant (no mismatch).
struct Linear {
    m: LinearModel,
    x: Vec<f64>,
}

impl Plant for Linear {
    fn nx(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        2
    }
    fn state(&self) -> &[f64] {
        &self.x
    }
    fn set_state(&mut self, x: &[f64]) {
        self.x.copy_from_slice(x);
    }
    fn advance(&mut self, _t: f64, _dt: f64, u: &[f64]) -> recede::Result<()> {
        let x = nalgebra::DVector::from_column_slice(&self.x);
        let u = nalgebra::DVector::from_column_slice(u);
        let next = &self.m.a * x + &self.m.b * u;
        self.x.copy_from_slice(next.as_slice());
        Ok(())
    }
}

#[test]
fn roll_limits_hold_on_the_linear_model() {
    for lim in [35.0f64, 25.0] {
        let s = Ch6Settings {
            roll_limit_deg: Some(lim),
            ..Default::default()
        };
        let mut mpc = ch6_mpc(&s).unwrap();
        let model = mpc.model().clone();
        let mut plant = Linear {
            m: model,
            x: vec![0.0; 6],
        };
        let reference = |t: f64, r: &mut [f64]| Run::Q2.reference(t, r);
        let res = simulate(&mut plant, &mut mpc, &reference, 60.0).unwrap();
        let peak = res
            .x
            .iter()
            .map(|x| x[4].abs())
            .fold(0.0, f64::max)
            .to_degrees();
        // On its own model the predicted y(k+1) is the true one, so the hard
        // limit holds up to the QP's feasibility tolerance (~1e-9 rad); the
        // yaw steps drive roll to the limit.
        assert!(peak <= lim + 1e-6, "limit {lim}: peak roll {peak} deg");
        assert!(
            peak > lim - 1.0,
            "limit {lim}: the limit was never approached ({peak})"
        );
        assert_eq!(
            res.max_relaxation, 0.0,
            "no softening needed on the model itself"
        );
        assert!(res.u.iter().flatten().all(|u| u.abs() <= 1.25 + 1e-9));
    }
}

#[test]
fn q1_lifts_off_the_table_and_tracks_the_pitch_steps() {
    let f = fly(Run::Q1, &Ch6Settings::default(), 40.0).unwrap();
    let r = &f.result;
    // Starts on the stop, never below it.
    assert!((r.x[0][0].to_degrees() + 25.0).abs() < 1e-12);
    assert!(r.x.iter().all(|x| x[0].to_degrees() >= -25.0 - 1e-12));
    // At 19 s (hover at 0 deg) and 39 s (+10 deg) within 1 deg of the reference;
    // the thesis rig's RMS over Q1 was 2.77 deg, so 1 deg at the end of a
    // 20 s plateau is a loose bound on a model without disturbances.
    for (t, want) in [(19.0, 0.0), (39.0, 10.0)] {
        let k = (t / 0.025) as usize;
        let got = r.y[k][0].to_degrees();
        assert!((got - want).abs() < 1.0, "t = {t}: pitch {got} deg");
    }
    assert!(r.u.iter().flatten().all(|u| u.abs() <= 1.25 + 1e-9));
}

#[test]
fn the_heli_q1_scenario_builds_and_runs() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/heli-q1.toml");
    let (sc, src) = Scenario::load(&path).unwrap();
    let mut b = sc.build(&src, &path).unwrap();
    assert_eq!(b.state_names.len(), 6);
    let res = simulate(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        25.0,
    )
    .unwrap();
    // The schedule: pitch 0 until 20 s, then +10 deg.
    let k = (22.0 / 0.025) as usize;
    assert!((res.reference[k][0].to_degrees() - 10.0).abs() < 1e-9);
    assert!(res.y.last().unwrap()[0].to_degrees() > 5.0);
}

#[test]
fn a_bad_helicopter_initial_state_names_its_line() {
    let src = "[plant]\nkind = \"helicopter\"\ninitial_state = [0.0, 1.0]\n\
               [controller]\nkind = \"linear\"\ndt = 0.025\nhorizon = 10\n\
               q = [1.0, 0.0, 1.0, 0.0, 1.0, 0.0]\nr = [1.0, 1.0]\n[simulation]\nduration = 1.0\n";
    let err = Scenario::parse(src, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("bad.toml:3") && err.contains("6 states"),
        "{err}"
    );
}

/// Largest overshoot of the yaw past -180 deg after the 34 s step (deg).
fn yaw_overshoot_deg(r: &recede_sim::sim::SimResult) -> f64 {
    r.t.iter()
        .zip(&r.y)
        .filter(|(t, _)| (34.0..60.0).contains(*t))
        .map(|(_, y)| -180.0 - y[2].to_degrees())
        .fold(0.0, f64::max)
}

#[test]
fn the_q2_yaw_swing_is_the_thesis_weights_and_a_yaw_rate_weight_removes_it() {
    // Roll limit +-35 deg (Figs 6-6..6-8). With the thesis weights the yaw
    // overshoots the -180 deg step by far more than 90 deg (211 deg
    // measured); with Q(psidot) = 20 the slowest mode is critically damped
    // and the overshoot is gone (0 measured). Bounds at 90 and 5 deg: the
    // test is about the qualitative change, not the digits.
    let thesis = Ch6Settings {
        roll_limit_deg: Some(35.0),
        ..Default::default()
    };
    let mut tuned = thesis.clone();
    tuned.q[3] = Q2_TUNED_Q_PSIDOT;
    let a = fly(Run::Q2, &thesis, RUN_S).unwrap();
    let b = fly(Run::Q2, &tuned, RUN_S).unwrap();
    let (over_a, over_b) = (yaw_overshoot_deg(&a.result), yaw_overshoot_deg(&b.result));
    assert!(over_a > 90.0, "thesis weights: overshoot {over_a} deg");
    assert!(over_b < 5.0, "tuned: overshoot {over_b} deg");
    assert!(
        b.rms_deg[1] < a.rms_deg[1],
        "yaw RMS {} vs {}",
        b.rms_deg[1],
        a.rms_deg[1]
    );
}
