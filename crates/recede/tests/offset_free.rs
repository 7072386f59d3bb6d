//! Offset-free tracking (acceptance test of issue 13): the linear pendulum
//! (A.17, Table A.1, ZOH at 0.1 s) with a constant unmeasured input
//! disturbance settles on the reference with `OffsetFree` (Kalman filter on
//! the plant augmented with an input disturbance, the estimate entering the
//! prediction through B) and with an offset without it. Also: an output
//! offset on a stable plant with the default output-disturbance model, and
//! the output model refused on the pendulum (its cart position integrates).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{dmatrix, DMatrix, DVector};
use recede::estimate::{DisturbanceModel, EstimatorForm, KalmanFilter, Noise, OffsetFree};
use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
use recede::{Controller, LinearModel, MpcError};

/// The linearised pendulum (A.17) with the Table A.1 parameters, ZOH at `dt`,
/// all four states measured (as in the thesis).
fn pendulum(dt: f64) -> LinearModel {
    let (mc, m, l, g, b, h) = (1.0, 0.5, 4.0, 32.14, 1.0, 0.01);
    let den = 4.0 * mc + m;
    let ac = dmatrix![
        0.0, 1.0, 0.0, 0.0;
        0.0, -4.0 * b / den, -3.0 * m * g / den, 3.0 * h / (l * den);
        0.0, 0.0, 0.0, 1.0;
        0.0, 3.0 * b / (l * den), 3.0 * g * (mc + m) / (l * den), -3.0 * h * (mc + m) / (m * l * l * den)
    ];
    let bc = dmatrix![0.0; 4.0 / den; 0.0; -3.0 / (l * den)];
    LinearModel::continuous(ac, bc, DMatrix::identity(4, 4), DMatrix::zeros(4, 1))
        .unwrap()
        .zoh(dt)
        .unwrap()
}

/// Tracking weights without an input weight (R = 0) and with a move
/// penalty: the cost whose steady state is exact tracking (see `OffsetFree`).
fn settings() -> LinearMpcSettings {
    LinearMpcSettings::new(
        40,
        Weights::diagonal(&[1.0, 0.1, 1.0, 0.1], &[0.0]).with_move_penalty(&[0.5]),
    )
}

/// The closed loop on the true plant `x+ = A x + B (u + d)`, `y = x + offset`
/// for `steps` samples; returns the largest tracking error of `y` over the
/// last 20 samples.
fn run(
    plant: &LinearModel,
    controller: &mut dyn Controller,
    d: &[f64],
    y_offset: &[f64],
    reference: &[f64],
    steps: usize,
) -> f64 {
    let mut x = DVector::zeros(plant.nx());
    let mut worst = 0.0f64;
    for k in 0..steps {
        let y = &plant.c * &x + DVector::from_column_slice(y_offset);
        let out = controller
            .control(k as f64 * 0.1, y.as_slice(), reference, &[])
            .unwrap();
        let u = DVector::from_column_slice(&out.u[..plant.nu()]) + DVector::from_column_slice(d);
        if k + 20 >= steps {
            let e = y
                .iter()
                .zip(reference)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            worst = worst.max(e);
        }
        x = &plant.a * &x + &plant.b * u;
    }
    worst
}

#[test]
fn pendulum_with_input_disturbance_is_offset_free_only_with_the_estimator() {
    let plant = pendulum(0.1);
    let d = 0.5; // lbf on the cart, unmeasured
    let reference = [1.0, 0.0, 0.0, 0.0]; // cart to 1 ft, pole upright
    let steps = 900;

    let mut plain = LinearMpc::new(plant.clone(), settings()).unwrap();
    let e_plain = run(&plant, &mut plain, &[d], &[0.0; 4], &reference, steps);

    let aug = DisturbanceModel::Input.augment(&plant).unwrap();
    let noise = aug
        .noise(&Noise::diagonal(&[1e-4; 4], &[1e-4; 4]), &dmatrix![1e-2])
        .unwrap();
    let mut errors = vec![];
    for form in [EstimatorForm::Filter, EstimatorForm::Predictor] {
        let mpc = LinearMpc::new(aug.controller_model().unwrap(), settings()).unwrap();
        let kf = KalmanFilter::new(aug.model.clone(), &noise).unwrap();
        let mut of = OffsetFree::new(mpc, kf, aug.nd(), 0, form).unwrap();
        let e = run(&plant, &mut of, &[d], &[0.0; 4], &reference, steps);
        let d_hat = of.disturbance_estimate()[0];
        eprintln!("{form:?}: steady-state error {e:.2e}, d estimate {d_hat} (true {d})");
        errors.push((form, e, d_hat));
    }
    eprintln!("plain loop: steady-state error {e_plain:.3e}");
    // The plain controller does not know d: it settles where its model says
    // the outputs are on the reference, which they are not.
    assert!(e_plain > 1e-2, "plain loop error {e_plain:e}");
    // Offset-free: a constant d on an exact linear model is estimated exactly
    // (geometric convergence to round-off in 90 s), and the controller's
    // steady state with a known d tracks exactly (R = 0).
    for (form, e, d_hat) in errors {
        assert!(e < 1e-6, "{form:?}: {e:e}");
        assert!((d_hat - d).abs() < 1e-6, "{form:?}: {d_hat}");
    }
}

#[test]
fn output_disturbance_model_is_refused_on_the_pendulum() {
    // The cart position integrates its velocity: an output disturbance on it
    // is indistinguishable from the position itself.
    let e = DisturbanceModel::Output
        .augment(&pendulum(0.1))
        .unwrap_err();
    eprintln!("{e}");
    assert!(matches!(e, MpcError::NotDetectable { .. }), "{e}");
}

#[test]
fn stable_plant_with_sensor_offset_is_offset_free_with_output_disturbances() {
    // Two outputs, two inputs, stable; the sensors read 0.2 and -0.1 high/low.
    let plant = LinearModel::discrete(
        dmatrix![0.9, 0.1; -0.1, 0.8],
        dmatrix![0.1, 0.0; 0.05, 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 2),
        0.1,
    )
    .unwrap();
    let offset = [0.2, -0.1];
    let reference = [0.5, -0.3];
    let mpc_settings = || {
        LinearMpcSettings::new(
            20,
            Weights::diagonal(&[1.0, 1.0], &[0.0, 0.0]).with_move_penalty(&[0.1, 0.1]),
        )
    };
    let mut plain = LinearMpc::new(plant.clone(), mpc_settings()).unwrap();
    let e_plain = run(&plant, &mut plain, &[0.0; 2], &offset, &reference, 400);
    let aug = DisturbanceModel::default().augment(&plant).unwrap();
    let noise = aug
        .noise(
            &Noise::diagonal(&[1e-4; 2], &[1e-4; 2]),
            &(DMatrix::identity(2, 2) * 1e-2),
        )
        .unwrap();
    let mpc = LinearMpc::new(aug.controller_model().unwrap(), mpc_settings()).unwrap();
    let kf = KalmanFilter::new(aug.model.clone(), &noise).unwrap();
    let mut of = OffsetFree::new(mpc, kf, aug.nd(), 0, EstimatorForm::Filter).unwrap();
    let e = run(&plant, &mut of, &[0.0; 2], &offset, &reference, 400);
    eprintln!(
        "sensor offset: plain {e_plain:.3e}, offset-free {e:.2e}, d = {:?}",
        of.disturbance_estimate()
    );
    // "Error" is of the measured y here: both loops are judged by what the
    // sensors say (the offset-free loop puts the measurement on the reference).
    assert!(e_plain > 1e-2 && e < 1e-6, "{e_plain:e} {e:e}");
}

#[test]
fn mismatched_estimator_is_a_dimension_error() {
    let plant = pendulum(0.1);
    let aug = DisturbanceModel::Input.augment(&plant).unwrap();
    let noise = aug
        .noise(&Noise::diagonal(&[1e-4; 4], &[1e-4; 4]), &dmatrix![1e-2])
        .unwrap();
    let kf = KalmanFilter::new(aug.model.clone(), &noise).unwrap();
    let mpc = LinearMpc::new(aug.controller_model().unwrap(), settings()).unwrap();
    let e = OffsetFree::new(mpc, kf, 2, 0, EstimatorForm::Filter).unwrap_err();
    assert!(matches!(e, MpcError::Dimension { .. }), "{e}");
}
