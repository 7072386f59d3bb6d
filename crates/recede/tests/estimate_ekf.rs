//! The EKF on a nonlinear model with an integrating input disturbance
//! (`DisturbedDynamics`): the constant disturbance is recovered exactly when
//! the plant is the model, and a non-detectable disturbance model is refused
//! at the operating point.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{dmatrix, DMatrix};
use recede::estimate::{
    DisturbanceModel, DisturbedDynamics, EkfSettings, Estimator, ExtendedKalman, Noise,
};
use recede::integrate::{Integrator, IntegratorKind};
use recede::{Dynamics, MpcError};

/// A damped pendulum, `thetaddot = -g sin(theta) - c thetadot + u`, angle
/// measured.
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
        dx[1] = -9.81 * x[0].sin() - 0.5 * x[1] + u[0];
    }
}

#[test]
fn ekf_recovers_a_constant_input_disturbance_on_a_nonlinear_model() {
    let dt = 0.05;
    let substeps = 4;
    let model = DisturbedDynamics::new(Pendulum, &DisturbanceModel::Input).unwrap();
    assert_eq!((model.nx(), model.nd()), (3, 1));
    model
        .check_detectable_at(0.0, &[0.0, 0.0], &[0.0], &[], dt)
        .unwrap();
    let settings = EkfSettings {
        integrator: IntegratorKind::Rk4,
        substeps,
        ..EkfSettings::new(dt)
    };
    let noise = Noise::diagonal(&[1e-6, 1e-4, 1e-3], &[1e-4]);
    let mut ekf = ExtendedKalman::new(model, settings, &noise, DMatrix::identity(3, 3)).unwrap();
    // The true plant: the same discrete map (RK4, 4 steps per sample) with
    // d = 2.0 (a torque offset; the pendulum settles at asin(2/9.81)).
    let d = 2.0;
    let mut rk4 = IntegratorKind::Rk4.build(2);
    let mut x = [0.3, 0.0];
    let mut t = 0.0;
    for k in 0..800 {
        let u = [0.5 * (0.05 * k as f64).sin()];
        ekf.update(&[x[0]], &u, &[]).unwrap();
        ekf.predict(&u, &[]).unwrap();
        rk4.reset();
        for i in 0..substeps {
            let h = dt / substeps as f64;
            rk4.step(&Pendulum, t + i as f64 * h, h, &mut x, &[u[0] + d], &[])
                .unwrap();
        }
        t += dt;
    }
    let est = ekf.state();
    eprintln!(
        "EKF: d = {} (true {d}), x = {:?} (true {x:?})",
        est[2],
        &est[..2]
    );
    // Plant = model and no noise: the estimation error decays to round-off
    // (the EKF's Jacobians are only approximate, which slows but does not
    // bias the convergence to the fixed point of the exact model).
    assert!((est[2] - d).abs() < 1e-8, "{}", est[2]);
    assert!((est[0] - x[0]).abs() < 1e-10 && (est[1] - x[1]).abs() < 1e-8);
}

#[test]
fn output_disturbance_on_an_integrated_output_is_refused() {
    /// A cart: position integrates velocity.
    struct Cart;
    impl Dynamics for Cart {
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
            dx[1] = -x[1] + u[0];
        }
    }
    let m = DisturbedDynamics::new(Cart, &DisturbanceModel::Output).unwrap();
    let e = m
        .check_detectable_at(0.0, &[0.0, 0.0], &[0.0], &[], 0.1)
        .unwrap_err();
    assert!(matches!(e, MpcError::NotDetectable { .. }), "{e}");
    let m = DisturbedDynamics::new(Cart, &DisturbanceModel::Input).unwrap();
    m.check_detectable_at(0.0, &[0.0, 0.0], &[0.0], &[], 0.1)
        .unwrap();
    let custom = DisturbanceModel::Custom {
        state: dmatrix![1.0; 0.0],
        output: dmatrix![0.0],
    };
    assert!(DisturbedDynamics::new(Cart, &custom).is_err());
}
