//! Nonlinear MPC of a linear model agrees with linear MPC: sensitivities,
//! move penalty, applied controls, constraints, bases.

use super::*;
#[test]
fn sensitivity_of_a_linear_model_is_linear_theta_and_the_controls_agree() {
    let (l, m) = (15, 15);
    let mut lin = linear(l, m, weights());
    let mut nl = NonlinearMpc::new(Lti(lti()), nonlinear(l, m, weights())).unwrap();
    let x0 = [1.0, -0.5, 0.3];
    let yref = [0.2, 0.0, 0.0];
    let ul = lin.control(0.0, &x0, &yref, &[]).unwrap().u.to_vec();
    let un = nl.control(0.0, &x0, &yref, &[]).unwrap().u.to_vec();
    let theta = &lin.prediction().unwrap().theta_lambda;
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
