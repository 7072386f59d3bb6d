//! Nonlinear MPC of the pendulum against linear MPC of its linearisation.

use recede::integrate::IntegratorKind;
use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
use recede::nonlinear::{NonlinearMpc, NonlinearMpcSettings, SecondOrderForm, Sensitivity};
use recede::Controller;
use recede_plants::pendulum::Pendulum;

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn at_upright_the_sensitivities_are_linear_theta_to_perturbation_accuracy() {
    // About the upright equilibrium with zero nominal control the
    // forward-difference Theta equals the A.17 ZOH Theta up to the
    // nonlinearity of the perturbed trajectory (plus RK4 at Ts/20, ~1e-9).
    // The pendulum is odd about upright (f(-x, -u) = -f(x, u)), so the
    // eps^2 term of the response vanishes and the difference is O(eps^2):
    // halving eps quarters it.
    let p = Pendulum::new(Default::default()).unwrap();
    let (ts, l) = (0.1, 20);
    let w = Weights::diagonal(&[1.0, 1.0, 100.0, 1.0], &[1.0]);
    let lin = LinearMpc::new(
        p.linear_upright().unwrap().zoh(ts).unwrap(),
        LinearMpcSettings::new(l, w.clone()),
    )
    .unwrap();
    let theta = &lin.prediction().unwrap().theta_lambda;
    let scale = theta.amax();
    let mut errs = Vec::new();
    for eps in [0.02, 0.01, 0.005] {
        let mut nl = NonlinearMpc::new(
            p,
            NonlinearMpcSettings {
                dt: ts,
                horizon: l,
                control_horizon: l,
                weights: Some(w.clone()),
                integrator: IntegratorKind::Rk4,
                substeps: 20,
                perturbation: eps,
                ..Default::default()
            },
        )
        .unwrap();
        nl.control(0.0, &[0.0; 4], &[0.0; 4], &[]).unwrap();
        errs.push(max_diff(nl.sensitivity().as_slice(), theta.as_slice()) / scale);
    }
    assert!(errs[0] < 1e-3, "relative error {errs:?}");
    for i in 0..2 {
        let r = errs[i] / errs[i + 1];
        // Second order in eps: ratio 4 (to O(eps^2)); band 10 %.
        assert!((r - 4.0).abs() < 0.4, "ratio {r} ({errs:?})");
    }
}

#[test]
fn near_upright_nonlinear_and_linear_mpc_give_nearly_the_same_control() {
    // From theta = 1e-4 rad the nominal (u = 0) falls to about 245 times
    // that over the 2 s horizon (unstable pole 2.75/s), 0.025 rad, where the
    // pendulum is still linear to theta^2/6 ~ 1e-4 relative: central
    // differences (eps = 1e-3) on the second-order form of the nonlinear
    // model against the A.17 controller agree to about that; 1e-3 relative.
    let p = Pendulum::new(Default::default()).unwrap();
    let (ts, l) = (0.1, 20);
    let w = Weights::diagonal(&[1.0, 1.0, 100.0, 1.0], &[1.0]);
    let mut lin = LinearMpc::new(
        p.linear_upright().unwrap().zoh(ts).unwrap(),
        LinearMpcSettings::new(l, w.clone()),
    )
    .unwrap();
    let mut nl = NonlinearMpc::new(
        SecondOrderForm::interleaved(p),
        NonlinearMpcSettings {
            dt: ts,
            horizon: l,
            control_horizon: l,
            weights: Some(w),
            integrator: IntegratorKind::Rk4,
            substeps: 20,
            perturbation: 1e-3,
            sensitivity: Sensitivity::Central,
            angle_outputs: vec![2],
            ..Default::default()
        },
    )
    .unwrap();
    let x0 = [0.0, 0.0, 1e-4, 0.0];
    let ul = lin.control(0.0, &x0, &[0.0; 4], &[]).unwrap().u[0];
    let un = nl.control(0.0, &x0, &[0.0; 4], &[]).unwrap().u[0];
    assert!((ul - un).abs() < 1e-3 * ul.abs(), "{ul} vs {un}");
}
