//! The `[estimator]` table of scenarios (issue 13): offset-free tracking of
//! the shipped DC motor with an unmeasured load, estimate columns in the
//! CSV, the helicopter on its encoder angles, and bad covariances as
//! `file:line: key` errors.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::output::{write_run_csv_with, EstimateLog};
use recede_sim::scenario::Scenario;
use recede_sim::sim::{simulate_observed, SimResult};
use recede_sim::SimError;
use std::path::{Path, PathBuf};

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"))
}

/// Runs a scenario and records the estimate of every control step.
fn run_with(sc: &Scenario, src: &str, path: &Path) -> (SimResult, Option<EstimateLog>) {
    let mut b = sc.build(src, path).unwrap();
    let tap = b.estimates.clone();
    let mut log = tap.as_ref().map(|t| EstimateLog::new(t.names().to_vec()));
    let mut v = Vec::new();
    let r = simulate_observed(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        b.duration,
        &mut |t, _| {
            if let (Some(tap), Some(log)) = (&tap, &mut log) {
                tap.read(&mut v);
                log.push(t, &v);
            }
            Ok(())
        },
    )
    .unwrap();
    (r, log)
}

/// Mean |theta - 1| over the samples from `from` s on.
fn mean_error(r: &SimResult, from: f64) -> f64 {
    let e: Vec<f64> =
        r.t.iter()
            .zip(&r.x)
            .filter(|(t, _)| **t >= from - 1e-9)
            .map(|(_, x)| (x[0] - 1.0).abs())
            .collect();
    e.iter().sum::<f64>() / e.len() as f64
}

#[test]
fn the_dc_motor_with_a_load_is_offset_free_with_the_estimator_and_not_without() {
    let path = shipped("dc-motor-offset-free");
    let (sc, src) = Scenario::load(&path).unwrap();
    let (with, log) = run_with(&sc, &src, &path);
    let mut plain = sc.clone();
    plain.estimator = None;
    // The same noise on the angle and speed; the plain controller sees the
    // current exactly.
    plain.disturbance.as_mut().unwrap().noise_std = Some(vec![1e-3, 1e-2, 0.0]);
    let (without, _) = run_with(&plain, &src, &path);
    // The load of -4 V acts from t = 3 s; the last 2 s are the steady state.
    let e_with = mean_error(&with, 6.0);
    let e_without = mean_error(&without, 6.0);
    eprintln!("dc-motor-offset-free: mean |theta - 1| over [6, 8] s: with {e_with:e} rad, without {e_without:e} rad");
    // Without the estimator the state-feedback MPC (R = 0, S = 0.1) knows
    // nothing of the load: its steady state is off by the load over the
    // loop's gain (0.052 rad measured).
    assert!(e_without > 0.05, "without: {e_without}");
    // With it: only the measurement noise (1e-3 rad on theta) filtered by
    // the loop remains; its mean absolute effect is below the noise level.
    assert!(e_with < 1e-3, "with: {e_with}");
    assert!(e_with * 10.0 <= e_without);
    // The load estimate converges to the true -4 V: its mean over the last
    // 2 s within 0.02 V (the sample-to-sample spread from the noise through
    // Qd = 1e-3 is a few 1e-2 V; the mean of 40 samples is ~6x tighter).
    let log = log.unwrap();
    assert_eq!(log.names, ["theta_hat", "omega_hat", "i_hat", "d_V_hat"]);
    let steady: Vec<(usize, &Vec<f64>)> = log
        .rows
        .iter()
        .enumerate()
        .filter(|(_, (t, _))| *t >= 6.0 - 1e-9)
        .map(|(k, (_, v))| (k, v))
        .collect();
    let n = steady.len() as f64;
    let d_mean = steady.iter().map(|(_, v)| v[3]).sum::<f64>() / n;
    // The current is not measured; its estimate against the true current
    // (0 A at rest: the load and the voltage cancel).
    let i_err = steady
        .iter()
        .map(|(k, v)| (v[2] - with.x[*k][2]).abs())
        .sum::<f64>()
        / n;
    eprintln!("load estimate (mean over [6, 8] s) {d_mean} V, mean |i_hat - i| {i_err:e} A");
    assert!((d_mean + 4.0).abs() < 0.02, "load estimate {d_mean}");
    assert!(i_err < 0.02, "current estimate error {i_err}");
    // The input limits still hold.
    assert!(with.u.iter().all(|u| u[0].abs() <= 10.0 + 1e-9));
}

#[test]
fn the_csv_has_the_estimate_columns_last_in_the_documented_order() {
    let path = shipped("dc-motor-offset-free");
    let (sc, src) = Scenario::load(&path).unwrap();
    let b = sc.build(&src, &path).unwrap();
    let (r, log) = run_with(&sc, &src, &path);
    let log = log.unwrap();
    assert_eq!(log.rows.len(), r.t.len(), "one estimate per control step");
    let dir = std::env::temp_dir().join(format!("recede-est-csv-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("run.csv");
    write_run_csv_with(&file, &r, &b.columns, Some(&log)).unwrap();
    let text = std::fs::read_to_string(&file).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        head,
        [
            "t",
            "theta",
            "omega",
            "i",
            "theta",
            "omega",
            "V",
            "ref_theta",
            "ref_omega",
            "solve_time_s",
            "qp_iterations",
            "theta_hat",
            "omega_hat",
            "i_hat",
            "d_V_hat"
        ]
    );
    // The last row's estimate columns are the log's last estimate.
    let last: Vec<f64> = text
        .lines()
        .last()
        .unwrap()
        .split(',')
        .skip(11)
        .map(|s| s.parse().unwrap())
        .collect();
    assert_eq!(last, log.rows.last().unwrap().1);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_helicopter_estimate_from_the_encoder_angles_tracks_the_true_state() {
    let path = shipped("heli-q1-kf");
    let (mut sc, src) = Scenario::load(&path).unwrap();
    sc.simulation.duration = 30.0; // the lift-off and the +10 deg step
    let b = sc.build(&src, &path).unwrap();
    assert_eq!(b.sensed.as_deref(), Some(&[0, 2, 4][..]));
    let (r, log) = run_with(&sc, &src, &path);
    let log = log.unwrap();
    assert_eq!(r.y[0].len(), 3, "the controller sees three encoder angles");
    // After the lift-off (the table stop is not in the linear model), the
    // estimate follows the true state.
    let (mut angle, mut rate) = (0.0f64, 0.0f64);
    for (k, (t, est)) in log.rows.iter().enumerate() {
        if *t < 5.0 {
            continue;
        }
        for j in [0, 2, 4] {
            angle = angle.max((est[j] - r.x[k][j]).abs());
            rate = rate.max((est[j + 1] - r.x[k][j + 1]).abs());
        }
    }
    eprintln!("heli-q1-kf (offline, t >= 5 s): max |angle error| {angle:e} rad, max |rate error| {rate:e} rad/s");
    // Tolerances: an angle to one encoder count (2 pi / 4096 = 1.53e-3
    // rad: the filter cannot resolve below the quantisation, measured
    // 8.1e-4), a rate to 0.02 rad/s (the rates are never measured; one
    // count per sample is 0.06 rad/s; measured 5.7e-3).
    assert!(angle < 1.53e-3, "angle error {angle}");
    assert!(rate < 0.02, "rate error {rate}");
    // And the loop tracks the +10 deg step from t = 20 s.
    let pitch = r.x.last().unwrap()[0];
    assert!(
        (pitch - 10f64.to_radians()).abs() < 0.5f64.to_radians(),
        "{pitch}"
    );
}

fn with_estimator(table: &str) -> String {
    let src = std::fs::read_to_string(shipped("dc-motor-offset-free")).unwrap();
    let start = src.find("\n[estimator]").unwrap() + 1;
    let end = start + src[start..].find("\n[disturbance]").unwrap() + 1;
    format!("{}{table}\n\n{}", &src[..start], &src[end..])
}

fn build_error(src: &str) -> (usize, String, String) {
    let path = Path::new("bad.toml");
    let sc = Scenario::parse(src, path).unwrap_or_else(|e| panic!("{e}\n{src}"));
    match sc.build(src, path) {
        Err(SimError::Scenario {
            line, key, reason, ..
        }) => (line, key, reason),
        Err(e) => panic!("not a scenario error: {e}"),
        Ok(_) => panic!("accepted"),
    }
}

fn line_of(src: &str, needle: &str) -> usize {
    src.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn bad_covariances_are_errors_at_their_file_line_and_key() {
    let base =
        "[estimator]\nkind = \"kalman\"\ndisturbance = \"input\"\ndisturbance_noise = [1e-3]\n";
    for (entry, key, says) in [
        // Not symmetric.
        (
            "process_noise = [[1e-6, 1e-7, 0.0], [0.0, 1e-6, 0.0], [0.0, 0.0, 1e-6]]",
            "estimator.process_noise",
            "not symmetric",
        ),
        // Not positive semi-definite.
        (
            "process_noise = [1e-6, -1e-6, 1e-6]",
            "estimator.process_noise",
            "negative eigenvalue",
        ),
        // Wrong size.
        (
            "process_noise = [1e-6, 1e-6]",
            "estimator.process_noise",
            "expected 3 variances",
        ),
        // A measurement covariance must be definite.
        (
            "process_noise = [1e-6, 1e-6, 1e-6]\nmeasurement_noise = [1e-6, 0.0]",
            "estimator.measurement_noise",
            "positive definite",
        ),
        // Rows of unequal length.
        (
            "process_noise = [[1.0, 0.0], [0.0]]",
            "estimator.process_noise",
            "row 1 has 1 entries",
        ),
    ] {
        let src = with_estimator(&format!("{base}{entry}"));
        let (line, k, reason) = build_error(&src);
        let field = key.rsplit('.').next().unwrap();
        assert_eq!(k, key, "{entry}: {reason}");
        assert_eq!(line, line_of(&src, &format!("{field} =")), "{entry}");
        assert!(reason.contains(says), "{entry}: {reason}");
    }
    // A disturbance covariance of the wrong size, and a negative one.
    for qd in ["[1e-3, 1e-3]", "[-1.0]"] {
        let src = with_estimator(&format!(
            "[estimator]\nkind = \"kalman\"\ndisturbance = \"input\"\nprocess_noise = [1e-6, 1e-6, 1e-6]\ndisturbance_noise = {qd}"
        ));
        let (line, k, reason) = build_error(&src);
        assert_eq!(k, "estimator.disturbance_noise", "{reason}");
        assert_eq!(line, line_of(&src, "disturbance_noise ="));
        assert!(reason.contains("Qd"), "{reason}");
    }
}

#[test]
fn an_undetectable_disturbance_model_is_refused_with_the_reason() {
    // An output disturbance on the integrating motor angle cannot be told
    // apart from the angle itself.
    let src = with_estimator(
        "[estimator]\nkind = \"kalman\"\ndisturbance = \"output\"\nprocess_noise = [1e-6, 1e-6, 1e-6]\ndisturbance_noise = [1e-3, 1e-3]",
    );
    let (line, key, reason) = build_error(&src);
    assert_eq!(key, "estimator.disturbance");
    assert_eq!(line, line_of(&src, "disturbance = \"output\""));
    assert!(reason.contains("detectable"), "{reason}");
    // Missing noise and bad indices are errors too.
    let src = with_estimator("[estimator]\nkind = \"kalman\"\ndisturbance = \"input\"");
    let (_, key, reason) = build_error(&src);
    assert_eq!(key, "estimator");
    assert!(reason.contains("process_noise"), "{reason}");
    let src = with_estimator(
        "[estimator]\nkind = \"kalman\"\ndisturbance = \"input\"\nprocess_noise = [1e-6, 1e-6, 1e-6]\ndisturbance_noise = [1e-3]\nmeasured = [0, 2]",
    );
    let (_, key, reason) = build_error(&src);
    assert_eq!(key, "estimator.measured[1]", "{reason}");
    // An unknown key names itself.
    let src = with_estimator("[estimator]\nkind = \"kalman\"\nprocess_nosie = [1.0]");
    let err = Scenario::parse(&src, Path::new("bad.toml"))
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("process_nosie"), "{err}");
}

#[test]
fn the_extended_kalman_filter_makes_the_pendulum_offset_free() {
    // The nonlinear pendulum with an unmeasured 0.5 lbf on the cart; the
    // EKF on the nonlinear model (input disturbance), linear MPC on the
    // upright linearisation with a move penalty and R = 0.
    let src = r#"
name = "pendulum-ekf"
[plant]
kind = "pendulum"
initial_state = [0.0, 0.0, 0.1, 0.0]
[controller]
kind = "linear"
dt = 0.1
horizon = 40
q = [1.0, 1.0, 1.0, 1.0]
r = [0.0]
s = [1.0]
[estimator]
kind = "ekf"
disturbance = "input"
measured = [0, 2]
process_noise = [1e-8, 1e-6, 1e-8, 1e-6]
measurement_noise = [1e-6, 1e-6]
disturbance_noise = [1e-4]
initial_covariance = [1e-4, 1e-4, 1e-4, 1e-4, 1.0]
[disturbance]
input = [0.5]
[simulation]
duration = 30.0
"#;
    let path = Path::new("pendulum-ekf.toml");
    let sc = Scenario::parse(src, path).unwrap();
    let (with, log) = run_with(&sc, src, path);
    let mut plain = sc.clone();
    plain.estimator = None;
    let (without, _) = run_with(&plain, src, path);
    let x_end = |r: &SimResult| r.x.last().unwrap()[0].abs();
    eprintln!(
        "pendulum-ekf: |x(30 s)| with EKF {:e} ft, without {:e} ft",
        x_end(&with),
        x_end(&without)
    );
    // No noise: the estimator's steady state is exact, up to the EKF's
    // numerical Jacobians and the plant's RK4 against the EKF's RK4 over a
    // sample (both converge to the same fixed point): 1e-6 ft.
    assert!(x_end(&with) < 1e-6, "with: {}", x_end(&with));
    assert!(x_end(&without) > 0.1, "without: {}", x_end(&without));
    let d = log.unwrap().rows.last().unwrap().1[4];
    assert!((d - 0.5).abs() < 1e-6, "disturbance estimate {d}");
}
