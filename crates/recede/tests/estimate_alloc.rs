//! `Estimator::update` and `Estimator::predict` do not allocate: the
//! steady-state and time-varying Kalman filters (plain and with a
//! disturbance model) and the EKF with every integrator (and on a model with
//! an input disturbance), through
//! `&mut dyn Estimator`, under a counting global allocator.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use nalgebra::{dmatrix, DMatrix};
use recede::estimate::{
    DisturbanceModel, DisturbedDynamics, EkfSettings, Estimator, ExtendedKalman, KalmanFilter,
    Noise, TimeVaryingKalman,
};
use recede::integrate::IntegratorKind;
use recede::{Dynamics, LinearModel};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// A damped pendulum with a measured angle: `y = sin(theta)`.
struct Pendulum;

impl Dynamics for Pendulum {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn ny(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = -9.81 * x[0].sin() - 0.3 * x[1] + u[0];
    }
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        y[0] = x[0].sin();
    }
}

fn model() -> LinearModel {
    LinearModel::discrete(
        dmatrix![1.0, 0.1; -0.98, 0.97],
        dmatrix![0.0; 0.1],
        dmatrix![1.0, 0.0],
        DMatrix::zeros(1, 1),
        0.1,
    )
    .unwrap()
}

/// Allocations of 50 update/predict pairs.
fn allocations(est: &mut dyn Estimator) -> usize {
    let (ny, nu) = (est.ny(), est.nu());
    let mut y = vec![0.0; ny];
    let mut u = vec![0.0; nu];
    let before = counting_alloc::this_thread();
    for k in 0..50 {
        y[0] = 0.3 * (0.1 * k as f64).cos();
        u[0] = 0.1 * (0.2 * k as f64).sin();
        est.update(&y, &u, &[]).unwrap();
        est.predict(&u, &[]).unwrap();
    }
    counting_alloc::this_thread() - before
}

#[test]
fn update_and_predict_do_not_allocate() {
    let before = counting_alloc::this_thread();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(counting_alloc::this_thread() > before && probe.len() == 16);

    let noise = Noise::diagonal(&[1e-3, 1e-3], &[1e-2]);
    let p0 = DMatrix::identity(2, 2);
    let aug = DisturbanceModel::Input.augment(&model()).unwrap();
    let aug_noise = aug.noise(&noise, &dmatrix![1e-3]).unwrap();
    let mut estimators: Vec<(String, Box<dyn Estimator>)> = vec![
        (
            "steady-state KF".into(),
            Box::new(KalmanFilter::new(model(), &noise).unwrap()),
        ),
        (
            "steady-state KF, input disturbance".into(),
            Box::new(KalmanFilter::new(aug.model.clone(), &aug_noise).unwrap()),
        ),
        (
            "time-varying KF".into(),
            Box::new(TimeVaryingKalman::new(model(), &noise, p0.clone()).unwrap()),
        ),
        (
            "time-varying KF, input disturbance".into(),
            Box::new(
                TimeVaryingKalman::new(aug.model.clone(), &aug_noise, DMatrix::identity(3, 3))
                    .unwrap(),
            ),
        ),
    ];
    for kind in [
        IntegratorKind::Euler,
        IntegratorKind::Rk4,
        IntegratorKind::Pc4,
    ] {
        let settings = EkfSettings {
            integrator: kind,
            substeps: 5,
            ..EkfSettings::new(0.1)
        };
        estimators.push((
            format!("EKF {kind} x5"),
            Box::new(ExtendedKalman::new(Pendulum, settings, &noise, p0.clone()).unwrap()),
        ));
    }
    let disturbed = DisturbedDynamics::new(Pendulum, &DisturbanceModel::Input).unwrap();
    estimators.push((
        "EKF rk4, input disturbance".into(),
        Box::new(
            ExtendedKalman::new(
                disturbed,
                EkfSettings::new(0.1),
                &aug_noise,
                DMatrix::identity(3, 3),
            )
            .unwrap(),
        ),
    ));
    for (name, est) in &mut estimators {
        let n = allocations(est.as_mut());
        assert_eq!(n, 0, "{name}: {n} allocation(s) in 50 update/predict pairs");
        assert!(est.state().iter().all(|x| x.is_finite()), "{name}");
    }
}

#[test]
fn offset_free_control_steps_do_not_allocate() {
    use recede::estimate::{EstimatorForm, OffsetFree};
    use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
    use recede::Controller;
    let aug = DisturbanceModel::Input.augment(&model()).unwrap();
    let noise = aug
        .noise(&Noise::diagonal(&[1e-3, 1e-3], &[1e-2]), &dmatrix![1e-3])
        .unwrap();
    for form in [EstimatorForm::Filter, EstimatorForm::Predictor] {
        let settings = LinearMpcSettings::new(
            15,
            Weights::diagonal(&[1.0], &[0.0]).with_move_penalty(&[0.1]),
        );
        let mpc = LinearMpc::new(aug.controller_model().unwrap(), settings).unwrap();
        let kf = KalmanFilter::new(aug.model.clone(), &noise).unwrap();
        let mut of = OffsetFree::new(mpc, kf, 1, 0, form).unwrap();
        let before = counting_alloc::this_thread();
        for k in 0..50 {
            let y = [0.2 * (0.1 * k as f64).sin()];
            let u = of.control(0.1 * k as f64, &y, &[1.0], &[]).unwrap().u[0];
            assert!(u.is_finite());
        }
        let n = counting_alloc::this_thread() - before;
        assert_eq!(
            n, 0,
            "{form:?}: {n} allocation(s) in 50 offset-free control steps"
        );
    }
}
