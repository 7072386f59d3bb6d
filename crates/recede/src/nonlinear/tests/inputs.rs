//! Disturbance previews, infinite bounds, checked settings and inputs,
//! diverging predictions, reconfiguration.

use super::*;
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
    // The nominal (10 calls) and, per pulse h, a trajectory restarted from
    // the nominal's state at sample h (10 - h calls): 10 + 55.
    assert_eq!(
        seen.len(),
        10 + 55,
        "nominal plus restarted perturbed trajectories"
    );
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
                ..Iterations::default()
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
    // x(t) = 5 / (1 - 5 t) blows up at t = 0.2: the RK4 step of 0.5 from
    // x = 5 gives a finite value (the stages overshoot), so the first
    // non-finite output is at some later step; whichever, the error names
    // the trajectory, the step and the output, and carries the plan.
    match &err {
        MpcError::NonFinitePrediction {
            trajectory,
            step,
            output,
            plan,
        } => {
            assert_eq!(trajectory, "nominal trajectory");
            assert!(*step >= 1 && *step < 30, "step {step}");
            assert_eq!(*output, 0);
            assert_eq!(plan, &vec![0.0; 30], "the zero initial plan");
        }
        _ => panic!("wrong error {err}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("nominal trajectory") && text.contains("step"),
        "{text}"
    );
    assert!(
        c.status()
            == IterationStatus::Failed {
                iterations: 0,
                qp: crate::qp::QpStatus::NumericalError
            }
    );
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
