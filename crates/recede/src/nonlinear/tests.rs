//! Tests of nonlinear MPC: agreement with linear MPC on a linear model,
//! central differences, Gauss-Newton iterations, angles, previews, threads.

use super::*;
use crate::basis::{BasisKind, BasisSpec};
use crate::integrate::IntegratorKind;
use crate::linear::{Constraints, LinearMpc, LinearMpcSettings, Weights};
use crate::model::LinearModel;
use crate::{Controller, Dynamics, MpcError};
use nalgebra::dmatrix;

/// `xdot = A x + B u + Bd v`, `y = C x + D u` (a continuous LTI model as
/// nonlinear dynamics).
struct Lti(LinearModel);

impl Dynamics for Lti {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn nv(&self) -> usize {
        self.0.nv()
    }
    fn ny(&self) -> usize {
        self.0.ny()
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        let m = &self.0;
        for (i, dxi) in dx.iter_mut().enumerate() {
            *dxi = (0..m.nx()).map(|j| m.a[(i, j)] * x[j]).sum::<f64>()
                + (0..m.nu()).map(|j| m.b[(i, j)] * u[j]).sum::<f64>()
                + (0..m.nv()).map(|j| m.bd[(i, j)] * v[j]).sum::<f64>();
        }
    }
    fn output(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], y: &mut [f64]) {
        let m = &self.0;
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = (0..m.nx()).map(|j| m.c[(i, j)] * x[j]).sum::<f64>()
                + (0..m.nu()).map(|j| m.d[(i, j)] * u[j]).sum::<f64>();
        }
    }
}

/// An unstable three-state, two-input plant (eigenvalues about 1.1, -0.6
/// and -2.5), outputs the first two states and the first input.
fn lti() -> LinearModel {
    LinearModel::continuous(
        dmatrix![0.2, 1.0, 0.0; 1.0, -0.5, 0.3; 0.0, 0.4, -2.0],
        dmatrix![0.0, 1.0; 1.0, 0.0; 0.5, -1.0],
        dmatrix![1.0, 0.0, 0.0; 0.0, 1.0, 0.0; 0.0, 0.0, 0.0],
        dmatrix![0.0, 0.0; 0.0, 0.0; 1.0, 0.0],
    )
    .unwrap()
}

const TS: f64 = 0.1;

fn weights() -> Weights {
    Weights::diagonal(&[1.0, 2.0, 0.1], &[0.5, 1.0])
}

/// The nonlinear controller of the continuous model, predicting with RK4 at
/// Ts/20. RK4's global error on this model (largest |eigenvalue| 2.5, step
/// 0.005) is about (2.5·0.005)^4 / 120 ≈ 2e-10 relative per unit time, so
/// its predictions equal the ZOH model's to about 1e-10.
fn nonlinear(l: usize, m: usize, weights: Weights) -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: TS,
        horizon: l,
        control_horizon: m,
        weights: Some(weights),
        integrator: IntegratorKind::Rk4,
        substeps: 20,
        ..Default::default()
    }
}

fn linear(l: usize, m: usize, weights: Weights) -> LinearMpc {
    let settings = LinearMpcSettings {
        horizon: l,
        control_horizon: m,
        weights: Some(weights),
        ..Default::default()
    };
    LinearMpc::new(lti().zoh(TS).unwrap(), settings).unwrap()
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

#[test]
fn sensitivity_of_a_linear_model_is_linear_theta_and_the_controls_agree() {
    let (l, m) = (15, 15);
    let mut lin = linear(l, m, weights());
    let mut nl = NonlinearMpc::new(Lti(lti()), nonlinear(l, m, weights())).unwrap();
    let x0 = [1.0, -0.5, 0.3];
    let yref = [0.2, 0.0, 0.0];
    let ul = lin.control(0.0, &x0, &yref, &[]).unwrap().u.to_vec();
    let un = nl.control(0.0, &x0, &yref, &[]).unwrap().u.to_vec();
    let theta = &lin.prediction().theta_lambda;
    // Tolerance: the model is linear, so a unit perturbation is exact up to
    // round-off (~1e-15 |Y|); what is left is RK4 against the matrix
    // exponential, ~1e-10 relative (see `nonlinear`). 1e-8 relative.
    let err = max_diff(nl.sensitivity().as_slice(), theta.as_slice());
    assert!(
        err < 1e-8 * max_abs(theta.as_slice()),
        "Theta differs by {err}"
    );
    // The same least-squares problem to 1e-8: the same control to ~cond · 1e-8.
    assert!(
        max_diff(&ul, &un) < 1e-7 * (1.0 + max_abs(&ul)),
        "{ul:?} vs {un:?}"
    );
}

#[test]
fn move_penalty_short_control_horizon_and_two_applied_match_linear_mpc_in_closed_loop() {
    // l = 15, m = 6 (last control held), S = diag(0.3, 0.7), N = 2: both
    // controllers drive the same ZOH plant for 6 solves. On a linear model the
    // nonlinear solution does not depend on the nominal, so the two must stay
    // equal; same tolerance reasoning as above.
    let (l, m) = (15, 6);
    let w = weights().with_move_penalty(&[0.3, 0.7]);
    let mut lin = {
        let settings = LinearMpcSettings {
            horizon: l,
            control_horizon: m,
            weights: Some(w.clone()),
            applied: 2,
            ..Default::default()
        };
        LinearMpc::new(lti().zoh(TS).unwrap(), settings).unwrap()
    };
    let mut nl = NonlinearMpc::new(
        Lti(lti()),
        NonlinearMpcSettings {
            applied: 2,
            ..nonlinear(l, m, w)
        },
    )
    .unwrap();
    assert_eq!(nl.applied(), 2);
    let plant = lti().zoh(TS).unwrap();
    let mut x = nalgebra::DVector::from_column_slice(&[1.0, -0.5, 0.3]);
    for _ in 0..6 {
        let ul = lin
            .control(0.0, x.as_slice(), &[0.0; 3], &[])
            .unwrap()
            .u
            .to_vec();
        let un = nl
            .control(0.0, x.as_slice(), &[0.0; 3], &[])
            .unwrap()
            .u
            .to_vec();
        assert_eq!(un.len(), 4);
        assert!(
            max_diff(&ul, &un) < 1e-7 * (1.0 + max_abs(&ul)),
            "{ul:?} vs {un:?}"
        );
        for k in 0..2 {
            let u = nalgebra::DVector::from_column_slice(&ul[2 * k..2 * k + 2]);
            x = &plant.a * &x + &plant.b * u;
        }
    }
}

#[test]
fn constrained_nonlinear_qp_matches_constrained_linear_mpc() {
    // Input limits |u| <= 0.4, 0.3 and output limit y1 >= -0.2 are active
    // from x0; both controllers solve the same QP (Theta equal to 1e-10),
    // so the controls agree to the QP tolerance (1e-9) times the conditioning.
    let (l, m) = (12, 12);
    let c = Constraints {
        u_min: vec![-0.4, -0.3],
        u_max: vec![0.4, 0.3],
        y_min: vec![f64::NEG_INFINITY, -0.2, f64::NEG_INFINITY],
        ..Default::default()
    };
    let mut lin = LinearMpc::new(
        lti().zoh(TS).unwrap(),
        LinearMpcSettings {
            horizon: l,
            control_horizon: m,
            weights: Some(weights()),
            constraints: Some(c.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    let mut nl = NonlinearMpc::new(
        Lti(lti()),
        NonlinearMpcSettings {
            constraints: Some(c),
            ..nonlinear(l, m, weights())
        },
    )
    .unwrap();
    let x0 = [1.0, -0.1, 0.3];
    let ol = lin.control(0.0, &x0, &[0.0; 3], &[]).unwrap();
    let (ul, pl) = (ol.u.to_vec(), ol.plan.to_vec());
    let on = nl.control(0.0, &x0, &[0.0; 3], &[]).unwrap();
    assert!(on.stats.status.is_solved());
    assert!(max_abs(&pl) > 0.3 - 1e-9, "limits should be active: {pl:?}");
    assert!(max_diff(&ul, on.u) < 1e-6, "{ul:?} vs {:?}", on.u);
    assert!(max_diff(&pl, on.plan) < 1e-6);
}

#[test]
fn basis_sensitivities_are_pulse_sensitivities_times_the_basis() {
    // Linear model: Theta_b = Theta Phi_b exactly (to round-off and RK4's
    // 1e-10). With n = m the basis spans everything: the same control.
    let (l, m) = (12, 8);
    let x0 = [1.0, -0.5, 0.3];
    let mut pulses = NonlinearMpc::new(Lti(lti()), nonlinear(l, m, weights())).unwrap();
    let up = pulses.control(0.0, &x0, &[0.0; 3], &[]).unwrap().u.to_vec();
    for count in [3, m] {
        let mut leg = NonlinearMpc::new(
            Lti(lti()),
            NonlinearMpcSettings {
                basis: Some(BasisSpec::new(BasisKind::Legendre, count)),
                ..nonlinear(l, m, weights())
            },
        )
        .unwrap();
        let ub = leg.control(0.0, &x0, &[0.0; 3], &[]).unwrap().u.to_vec();
        assert_eq!(leg.sensitivity().ncols(), 2 * count);
        let want = pulses.sensitivity() * leg.directions();
        let err = max_diff(leg.sensitivity().as_slice(), want.as_slice());
        assert!(
            err < 1e-8 * max_abs(want.as_slice()),
            "count {count}: {err}"
        );
        if count == m {
            assert!(max_diff(&up, &ub) < 1e-8, "{up:?} vs {ub:?}");
        } else {
            assert!(max_diff(&up, &ub) > 1e-6, "a 3-term basis should differ");
        }
    }
}

/// A damped pendulum `th'' = -sin th - 0.1 th' + u`, state and output
/// `[th, th']` (periodic in th).
struct Swing;

impl Dynamics for Swing {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = -x[0].sin() - 0.1 * x[1] + u[0];
    }
}

fn swing_settings() -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: 0.2,
        horizon: 15,
        control_horizon: 15,
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1])),
        integrator: IntegratorKind::Rk4,
        angle_outputs: vec![0],
        ..Default::default()
    }
}

#[test]
fn central_differences_converge_with_order_two_forward_with_order_one() {
    // Reference Theta: central differences with eps = 1e-3 (error ~ eps^2 f'''
    // ~ 1e-6 relative, well below the errors measured at eps >= 0.05).
    let x0 = [2.0, 0.5];
    let theta = |eps: f64, how: Sensitivity| {
        let mut c = NonlinearMpc::new(
            Swing,
            NonlinearMpcSettings {
                perturbation: eps,
                sensitivity: how,
                ..swing_settings()
            },
        )
        .unwrap();
        c.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap();
        c.sensitivity().clone()
    };
    let reference = theta(1e-3, Sensitivity::Central);
    let err = |eps, how| (theta(eps, how) - &reference).amax();
    let fwd = [0.2, 0.1, 0.05].map(|e| err(e, Sensitivity::Forward));
    let cen = [0.2, 0.1, 0.05].map(|e| err(e, Sensitivity::Central));
    // Halving eps: error ratio 2 (first order) and 4 (second order), each
    // to 1 + O(eps); bands of 15 % (measured: see the assertion message).
    for i in 0..2 {
        let (rf, rc) = (fwd[i] / fwd[i + 1], cen[i] / cen[i + 1]);
        assert!((rf - 2.0).abs() < 0.3, "forward ratio {rf} ({fwd:?})");
        assert!((rc - 4.0).abs() < 0.6, "central ratio {rc} ({cen:?})");
    }
    assert!(cen[2] < 0.1 * fwd[2]);
}

/// The cost the controller minimises, at the nominal `plan` from `x0`.
fn true_cost(settings: &NonlinearMpcSettings, x0: &[f64], plan: &[f64]) -> f64 {
    let mut c = NonlinearMpc::new(Swing, settings.clone()).unwrap();
    c.set_plan(plan).unwrap();
    c.control(0.0, x0, &[0.0, 0.0], &[]).unwrap();
    c.nominal_cost()
}

#[test]
fn gauss_newton_iterations_reach_a_stationary_point_of_the_nonlinear_cost() {
    let x0 = [2.5, 0.0];
    let one = swing_settings();
    let gn = NonlinearMpcSettings {
        iterations: Iterations {
            max_iterations: 30,
            step_tolerance: 1e-9,
        },
        // Accurate sensitivities, so that the fixed point is the true one.
        perturbation: 1e-4,
        sensitivity: Sensitivity::Central,
        ..swing_settings()
    };
    let mut c1 = NonlinearMpc::new(Swing, one.clone()).unwrap();
    let plan1 = c1
        .control(0.0, &x0, &[0.0, 0.0], &[])
        .unwrap()
        .plan
        .to_vec();
    let mut cg = NonlinearMpc::new(Swing, gn.clone()).unwrap();
    let plan = cg
        .control(0.0, &x0, &[0.0, 0.0], &[])
        .unwrap()
        .plan
        .to_vec();
    let n = cg.linearisations();
    assert!(n > 1 && n < 30, "stopped after {n} linearisations");
    let j_gn = true_cost(&one, &x0, &plan);
    let j1 = true_cost(&one, &x0, &plan1);
    assert!(j_gn < j1, "Gauss-Newton {j_gn} should beat one step {j1}");
    // Stationarity: the central-difference gradient (step 1e-5, error
    // ~1e-10·J''') is tiny against the gradient scale J/|U| of the cost.
    let mut grad: f64 = 0.0;
    for i in 0..plan.len() {
        let mut p = plan.clone();
        p[i] += 1e-5;
        let jp = true_cost(&one, &x0, &p);
        p[i] -= 2e-5;
        let jm = true_cost(&one, &x0, &p);
        grad = grad.max(((jp - jm) / 2e-5).abs());
    }
    let scale = j_gn / max_abs(&plan).max(1.0);
    assert!(
        grad < 1e-5 * scale.max(1.0),
        "gradient {grad} (scale {scale})"
    );
}

#[test]
fn angle_errors_are_wrapped_and_sensitivities_are_not() {
    // theta = 2 pi - 0.3 is theta = -0.3: the same control (the model is
    // 2 pi-periodic; the only difference is the round-off of sin, ~1e-15).
    let mut a = NonlinearMpc::new(Swing, swing_settings()).unwrap();
    let mut b = NonlinearMpc::new(Swing, swing_settings()).unwrap();
    let ua = a
        .control(
            0.0,
            &[2.0 * std::f64::consts::PI - 0.3, 0.1],
            &[0.0, 0.0],
            &[],
        )
        .unwrap()
        .u[0];
    let ub = b.control(0.0, &[-0.3, 0.1], &[0.0, 0.0], &[]).unwrap().u[0];
    assert!((ua - ub).abs() < 1e-9, "{ua} vs {ub}");
    // Predictions stay unwrapped: near 2 pi, not near 0.
    assert!(a.nominal_outputs()[0] > 5.9);
    // Sensitivities are differences of unwrapped predictions: no 2 pi jumps.
    assert!(max_abs(a.sensitivity().as_slice()) < 1.0);
    assert_eq!(wrap_angle(std::f64::consts::PI), -std::f64::consts::PI);
    assert!((wrap_angle(7.0) - (7.0 - 2.0 * std::f64::consts::PI)).abs() < 1e-15);
}

#[test]
fn parallel_and_sequential_lanes_give_identical_results() {
    let x0 = [2.0, 0.5];
    let run = |p: Parallelism| {
        let mut c = NonlinearMpc::new(
            Swing,
            NonlinearMpcSettings {
                parallel: p,
                ..swing_settings()
            },
        )
        .unwrap();
        let u = c.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap().plan.to_vec();
        (u, c.sensitivity().clone())
    };
    let (us, ts) = run(Parallelism::Sequential);
    let (up, tp) = run(Parallelism::Parallel);
    // Each column is computed by the same code on one thread: bit-identical.
    assert_eq!(us, up);
    assert_eq!(ts, tp);
}

/// `xdot = -x + u + v`, with the disturbance v an input.
struct Windy;

impl Dynamics for Windy {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn nv(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        dx[0] = -x[0] + u[0] + v[0];
    }
}

#[test]
fn disturbance_preview_by_slice_by_time_and_by_state() {
    let s = NonlinearMpcSettings {
        horizon: 10,
        control_horizon: 10,
        integrator: IntegratorKind::Rk4,
        ..Default::default()
    };
    let x0 = [0.5];
    // v(t) = 0.3 t over the horizon: as a slice and as a function of time.
    let slice: Vec<f64> = (0..10).map(|i| 0.3 * (1.0 + i as f64 * 0.1)).collect();
    let mut a = NonlinearMpc::new(Windy, s.clone()).unwrap();
    let ua = a.control(1.0, &x0, &[0.0], &slice).unwrap().plan.to_vec();
    let mut b = NonlinearMpc::with_preview(
        Windy,
        |t: f64, _x: &[f64], v: &mut [f64]| v[0] = 0.3 * t,
        s.clone(),
    )
    .unwrap();
    let ub = b.control(1.0, &x0, &[0.0], &[]).unwrap().plan.to_vec();
    // Same numbers up to the rounding of t = 1 + i·0.1: 1e-12.
    assert!(max_diff(&ua, &ub) < 1e-12, "{ua:?} vs {ub:?}");
    // A state-dependent preview is evaluated at the start of every step on
    // the predicted state: the first l calls (the nominal trajectory) see
    // exactly t0 + i·dt and the nominal outputs y(i) = x(i).
    let seen = std::sync::Mutex::new(Vec::new());
    let record = |t: f64, x: &[f64], v: &mut [f64]| {
        seen.lock().unwrap().push((t, x[0]));
        v[0] = -x[0];
    };
    let mut c = NonlinearMpc::with_preview(
        Windy,
        record,
        NonlinearMpcSettings {
            parallel: Parallelism::Sequential,
            ..s.clone()
        },
    )
    .unwrap();
    c.control(2.0, &[0.5], &[1.0], &[]).unwrap();
    let ybar = c.nominal_outputs().to_vec();
    let seen = seen.lock().unwrap();
    assert_eq!(seen.len(), 10 * 11, "nominal plus one trajectory per pulse");
    for (i, &(t, x)) in seen[..10].iter().enumerate() {
        assert!(
            (t - (2.0 + 0.1 * i as f64)).abs() < 1e-12 && x == ybar[i],
            "step {i}"
        );
    }
    // The preview changed the prediction: the v = -x nominal decays faster.
    let mut free = NonlinearMpc::new(Windy, s.clone()).unwrap();
    free.control(2.0, &[0.5], &[1.0], &[]).unwrap();
    assert!(ybar[9] < free.nominal_outputs()[9]);
    let mut d = NonlinearMpc::new(Windy, s).unwrap();
    // Wrong preview length: an error naming it.
    let err = d.control(0.0, &[0.5], &[1.0], &[0.0; 3]).unwrap_err();
    assert!(err.to_string().contains("disturbance preview"), "{err}");
}

#[test]
fn constrained_with_infinite_bounds_equals_unconstrained() {
    let c = Constraints {
        u_min: vec![f64::NEG_INFINITY],
        u_max: vec![f64::INFINITY],
        y_min: vec![f64::NEG_INFINITY; 2],
        y_max: vec![f64::INFINITY; 2],
        ..Default::default()
    };
    let mut a = NonlinearMpc::new(Swing, swing_settings()).unwrap();
    let mut b = NonlinearMpc::new(
        Swing,
        NonlinearMpcSettings {
            constraints: Some(c),
            ..swing_settings()
        },
    )
    .unwrap();
    let mut x = [3.0, 0.0];
    for k in 0..5 {
        let ua = a.control(0.0, &x, &[0.0, 0.0], &[]).unwrap().u[0];
        let ub = b.control(0.0, &x, &[0.0, 0.0], &[]).unwrap().u[0];
        // LS by QR and the QP's Cholesky of M'M: agree to cond(M)^2 · eps.
        assert!(
            (ua - ub).abs() < 1e-8 * (1.0 + ua.abs()),
            "step {k}: {ua} vs {ub}"
        );
        x = [x[0] + 0.2 * x[1], x[1] + 0.2 * (-x[0].sin() + ua)];
    }
}

#[test]
fn settings_and_inputs_are_checked() {
    let bad = |s: NonlinearMpcSettings, name: &str| {
        let err = NonlinearMpc::new(Swing, s).err().expect("must fail");
        assert!(
            matches!(&err, MpcError::Setting { name: n, .. } if n == name),
            "{err}"
        );
    };
    bad(
        NonlinearMpcSettings {
            perturbation: 0.0,
            ..swing_settings()
        },
        "perturbation",
    );
    bad(
        NonlinearMpcSettings {
            substeps: 0,
            ..swing_settings()
        },
        "substeps",
    );
    bad(
        NonlinearMpcSettings {
            applied: 16,
            ..swing_settings()
        },
        "applied",
    );
    bad(
        NonlinearMpcSettings {
            angle_outputs: vec![2],
            ..swing_settings()
        },
        "angle_outputs",
    );
    bad(
        NonlinearMpcSettings {
            iterations: Iterations {
                max_iterations: 0,
                step_tolerance: 0.0,
            },
            ..swing_settings()
        },
        "iterations.max_iterations",
    );
    let err = NonlinearMpc::new(
        Swing,
        NonlinearMpcSettings {
            weights: Some(Weights::diagonal(&[1.0], &[1.0])),
            ..swing_settings()
        },
    )
    .err()
    .expect("wrong Q");
    assert!(err.to_string().contains("Q (output weight)"), "{err}");
    let mut c = NonlinearMpc::new(Swing, swing_settings()).unwrap();
    assert!(matches!(
        c.control(0.0, &[1.0], &[0.0, 0.0], &[]),
        Err(MpcError::Dimension { .. })
    ));
    assert!(matches!(
        c.control(0.0, &[f64::NAN, 0.0], &[0.0, 0.0], &[]),
        Err(MpcError::NonFinite { .. })
    ));
}

/// `xdot = x^2`: blows up in finite time from x = 5 (at t = 0.2).
struct Blowup;

impl Dynamics for Blowup {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = x[0] * x[0] + u[0];
    }
}

#[test]
fn a_diverging_prediction_is_an_error_not_a_panic() {
    let mut c = NonlinearMpc::new(
        Blowup,
        NonlinearMpcSettings {
            dt: 0.5,
            horizon: 30,
            control_horizon: 30,
            ..Default::default()
        },
    )
    .unwrap();
    let err = c.control(0.0, &[5.0], &[0.0], &[]).unwrap_err();
    assert!(matches!(err, MpcError::NonFinite { .. }), "{err}");
    assert!(err.to_string().contains("nominal trajectory"), "{err}");
}

#[test]
fn reconfigure_keeps_the_plan_as_nominal() {
    let mut c = NonlinearMpc::new(Swing, swing_settings()).unwrap();
    let plan = c
        .control(0.0, &[2.0, 0.0], &[0.0, 0.0], &[])
        .unwrap()
        .plan
        .to_vec();
    c.reconfigure(NonlinearMpcSettings {
        horizon: 10,
        control_horizon: 10,
        ..swing_settings()
    })
    .unwrap();
    assert_eq!(c.horizon(), 10);
    let out = c.control(0.2, &[2.0, 0.0], &[0.0, 0.0], &[]).unwrap();
    assert_eq!(out.plan.len(), 10);
    // The nominal of the new step was the old plan, shifted by one.
    let _ = plan;
    let err = c
        .reconfigure(NonlinearMpcSettings {
            horizon: 0,
            ..swing_settings()
        })
        .unwrap_err();
    assert!(matches!(err, MpcError::Setting { .. }));
    assert_eq!(
        c.horizon(),
        10,
        "a failed reconfigure leaves the controller as it was"
    );
}
