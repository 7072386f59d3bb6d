//! Multiple shooting on the stagewise path ([`Shooting::Multiple`]):
//! agreement with single shooting where both work (a linear model, the
//! damped pendulum), the unstable inverted pendulum on a cart over a long
//! horizon where only multiple shooting works, warm starts and settings.

use super::*;
use crate::linear::QpPath;

/// The inverted pendulum on a cart of the thesis (Appendix A, Table A.1;
/// the equations of `recede_plants::pendulum`, written out here because
/// `recede-plants` depends on `recede`): state `[x, xdot, theta, thetadot]`
/// (ft, ft/s, rad, rad/s), `theta = 0` upright, input the force on the
/// cart (lbf). Upright it is unstable with a pole at about +2.8 rad/s.
struct Cart;

impl Dynamics for Cart {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        let (big_m, m, l, g, b, h) = (1.0, 0.5, 4.0, 32.14, 1.0, 0.01);
        let (s, c) = x[2].sin_cos();
        let a11 = big_m + m;
        let a12 = m * l * c;
        let a22 = 4.0 / 3.0 * m * l * l;
        let r1 = u[0] - b * x[1] + m * l * x[3] * x[3] * s;
        let r2 = m * g * l * s - h * x[3];
        let det = a11 * a22 - a12 * a12;
        dx[0] = x[1];
        dx[1] = (a22 * r1 - a12 * r2) / det;
        dx[2] = x[3];
        dx[3] = (a11 * r2 - a12 * r1) / det;
    }
}

fn cart_settings(l: usize, shooting: Shooting) -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: 0.05,
        horizon: l,
        control_horizon: l,
        weights: Some(Weights::diagonal(&[1.0, 0.1, 10.0, 0.1], &[0.01])),
        integrator: IntegratorKind::Rk4,
        constraints: Some(Constraints {
            u_min: vec![-20.0],
            u_max: vec![20.0],
            ..Default::default()
        }),
        iterations: Iterations {
            max_iterations: 30,
            hessian: Hessian::GaussNewton,
            ..Iterations::default()
        },
        angle_outputs: vec![2],
        parallel: Parallelism::Sequential,
        qp_path: QpPath::Stagewise,
        shooting,
        ..Default::default()
    }
}

/// RK4 at 1/10 of the sample, the plant of the closed loops.
fn cart_plant(x: &mut [f64; 4], u: f64, dt: f64) {
    let h = dt / 10.0;
    let f = |x: &[f64; 4]| {
        let mut d = [0.0; 4];
        Cart.rhs(0.0, x, &[u], &[], &mut d);
        d
    };
    for _ in 0..10 {
        let k1 = f(x);
        let a = |k: &[f64; 4], s: f64| std::array::from_fn::<f64, 4, _>(|i| x[i] + s * k[i]);
        let k2 = f(&a(&k1, h / 2.0));
        let k3 = f(&a(&k2, h / 2.0));
        let k4 = f(&a(&k3, h));
        for i in 0..4 {
            x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
    }
}

fn gn(max_iterations: usize, step_tolerance: f64) -> Iterations {
    Iterations {
        max_iterations,
        step_tolerance,
        hessian: Hessian::GaussNewton,
        ..Iterations::default()
    }
}

#[test]
fn on_a_linear_model_multiple_and_single_shooting_give_linear_mpc_s_plan() {
    // The continuous LTI model (unstable, eigenvalue 1.1) predicted by RK4
    // at Ts/20 (equal to its ZOH model to ~1e-10, see `nonlinear`), one
    // linearisation per step. The step is linear, so the stagewise QP is
    // linear MPC's whatever the linearisation point (the forward-difference
    // Jacobians are exact to round-off, ~1e-11): single shooting (about the
    // simulated nominal) and multiple shooting (about the held state, then
    // the shifted plan) solve the same QP. Unconstrained, the Riccati
    // solution is exact: the plans agree to 1e-8 (round-off of the
    // differences times the conditioning of the horizon; measured below the
    // message's value). With input limits the interior point stops at its
    // tolerance (1e-8 scaled), so 1e-6 there, as against linear MPC.
    let (l, m) = (30, 30);
    let zoh = lti().zoh(TS).unwrap();
    for (case, limits, tol) in [
        ("unconstrained", None, 1e-8),
        (
            "input limits",
            Some(Constraints {
                u_min: vec![-0.5, -0.5],
                u_max: vec![0.5, 0.5],
                ..Default::default()
            }),
            1e-6,
        ),
    ] {
        let s = |shooting| NonlinearMpcSettings {
            qp_path: QpPath::Stagewise,
            parallel: Parallelism::Sequential,
            constraints: limits.clone(),
            shooting,
            ..nonlinear(l, m, weights())
        };
        let mut single = NonlinearMpc::new(Lti(lti()), s(Shooting::Single)).unwrap();
        let mut multiple = NonlinearMpc::new(Lti(lti()), s(Shooting::Multiple)).unwrap();
        let mut lin = LinearMpc::new(
            zoh.clone(),
            LinearMpcSettings {
                horizon: l,
                control_horizon: m,
                weights: Some(weights()),
                constraints: limits.clone(),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(single.planned_states().is_none() && multiple.planned_states().is_some());
        let mut x = nalgebra::DVector::from_column_slice(&[0.4, -0.2, 0.1]);
        let r = [1.0, 0.0, 0.0];
        for k in 0..4 {
            let t = TS * k as f64;
            let us = single
                .control(t, x.as_slice(), &r, &[])
                .unwrap()
                .plan
                .to_vec();
            let um = multiple
                .control(t, x.as_slice(), &r, &[])
                .unwrap()
                .plan
                .to_vec();
            let ul = lin.control(t, x.as_slice(), &r, &[]).unwrap().plan.to_vec();
            let d = max_diff(&us, &um);
            assert!(
                d < tol,
                "{case} step {k}: single vs multiple differ by {d:e}"
            );
            // Against linear MPC (its condensed QP), unconstrained: the same
            // QP to the prediction error (1e-10) and round-off. (With input
            // limits both shooting loops differ from linear MPC's dense QP by
            // up to 7e-5 at its solver's stopping point, single shooting as
            // much as multiple: a matter of the two QP solvers, left to the
            // stagewise solver's own tests.)
            if limits.is_none() {
                let d = max_diff(&um, &ul);
                assert!(
                    d < 1e-6,
                    "{case} step {k}: multiple vs linear MPC differ by {d:e}"
                );
            }
            // The planned states are the ZOH model's prediction of the plan
            // (x_{k+1} = A x_k + B u_k from the measured state): the QP's
            // states satisfy the (exact) linearised dynamics. To 1e-8 of the
            // states' size ~1 (prediction error 1e-10, the QP's round-off).
            let xs = multiple.planned_states().unwrap();
            let mut xp = x.clone();
            for j in 0..l {
                let d = max_diff(&xs[3 * j..3 * j + 3], xp.as_slice());
                assert!(d < 1e-8, "{case} step {k}: state {j} off by {d:e}");
                let u = nalgebra::DVector::from_column_slice(
                    &um[2 * j.min(m - 1)..2 * j.min(m - 1) + 2],
                );
                xp = &zoh.a * &xp + &zoh.b * u;
            }
            let u0 = nalgebra::DVector::from_column_slice(&um[..2]);
            x = &zoh.a * &x + &zoh.b * u0;
        }
    }
}

#[test]
fn on_the_damped_pendulum_both_loops_converge_to_the_same_plan() {
    // The pendulum from 2.5 rad to rest at the bottom, l = 30 (6 s), RK4,
    // pulses, central differences at 1e-4 (gradient error ~1e-8 relative),
    // Gauss-Newton to a step of 1e-8. At a converged multiple-shooting
    // point the defects are below 1e-8 (scaled), so it is the stationary
    // point of the same exact cost as single shooting's: the plans agree to
    // the convergence tolerances, 1e-6 in the input's units (measured 1.4e-9
    // at most). Unconstrained and with input and move limits.
    for (case, limited) in [("unconstrained", false), ("input and move limits", true)] {
        let s = |shooting| NonlinearMpcSettings {
            horizon: 30,
            control_horizon: 30,
            perturbation: 1e-4,
            sensitivity: Sensitivity::Central,
            iterations: gn(40, 1e-8),
            qp_path: QpPath::Stagewise,
            parallel: Parallelism::Sequential,
            weights: Some(if limited {
                Weights::diagonal(&[10.0, 1.0], &[0.1]).with_move_penalty(&[0.2])
            } else {
                Weights::diagonal(&[10.0, 1.0], &[0.1])
            }),
            constraints: limited.then(|| Constraints {
                u_min: vec![-0.6],
                u_max: vec![0.6],
                du_min: vec![-0.3],
                du_max: vec![0.3],
                ..Default::default()
            }),
            shooting,
            ..swing_settings()
        };
        let mut single = NonlinearMpc::new(Swing, s(Shooting::Single)).unwrap();
        let mut multiple = NonlinearMpc::new(Swing, s(Shooting::Multiple)).unwrap();
        let mut x = [2.5, 0.0];
        for k in 0..5 {
            let t = 0.2 * k as f64;
            let ps = single
                .control(t, &x, &[0.0, 0.0], &[])
                .unwrap()
                .plan
                .to_vec();
            let pm = multiple
                .control(t, &x, &[0.0, 0.0], &[])
                .unwrap()
                .plan
                .to_vec();
            assert!(
                multiple.status().is_converged(),
                "{case} step {k}: {:?}",
                multiple.status()
            );
            let defect = multiple.shooting_defect().unwrap();
            assert!(
                defect <= 1e-8 * (1.0 + 4.0),
                "{case} step {k}: defect {defect:e}"
            );
            // Single shooting is compared where it converged (measured: at
            // all five steps of both cases; required at the first).
            assert!(
                k > 0 || single.status().is_converged(),
                "{:?}",
                single.status()
            );
            if single.status().is_converged() {
                let d = max_diff(&ps, &pm);
                assert!(d < 1e-6, "{case} step {k}: plans differ by {d:e}");
            }
            let u = pm[0];
            let h = 0.02;
            for _ in 0..10 {
                x = [x[0] + h * x[1], x[1] + h * (-x[0].sin() - 0.1 * x[1] + u)];
            }
        }
    }
}

#[test]
fn only_multiple_shooting_stabilises_the_inverted_pendulum_over_a_long_horizon() {
    // The pendulum on a cart upright at 0.1 rad, l = m = 400 at Ts = 0.05
    // (20 s of prediction: the unstable pole +2.8 rad/s grows e^57 over the
    // horizon), |u| <= 20 lbf, Gauss-Newton to the default tolerances.
    //
    // Single shooting (the documented reference point): the nominal is the
    // plan simulated over 20 s, which falls over; its linearisation is of
    // no use, so no step of the first ten converges (30 linearisations each,
    // iteration limit or stalled), and the pendulum falls (the angle grows
    // from 0.1 rad; measured 0.25 rad after 0.5 s, 5.4 rad after 2.5 s).
    let mut single = NonlinearMpc::new(Cart, cart_settings(400, Shooting::Single)).unwrap();
    let mut x = [0.0, 0.0, 0.1, 0.0];
    for k in 0..10 {
        let u = single
            .control(0.05 * k as f64, &x, &[0.0; 4], &[])
            .unwrap()
            .u[0];
        assert!(
            !single.status().is_converged(),
            "single shooting step {k}: {:?}",
            single.status()
        );
        cart_plant(&mut x, u, 0.05);
    }
    assert!(
        x[2] > 0.2,
        "single shooting: the pendulum falls, theta = {}",
        x[2]
    );
    // Multiple shooting: every step converges (step, residual and defects
    // below the tolerances), the controls stay in the limits, the warm
    // start makes the later steps cheap, and after 6 s the pendulum is
    // upright and the cart back near the origin.
    let mut multiple = NonlinearMpc::new(Cart, cart_settings(400, Shooting::Multiple)).unwrap();
    assert_eq!(multiple.qp_path(), QpPath::Stagewise);
    let mut x = [0.0, 0.0, 0.1, 0.0];
    let mut iterations = Vec::new();
    let mut u = 0.0;
    for k in 0..120 {
        u = multiple
            .control(0.05 * k as f64, &x, &[0.0; 4], &[])
            .unwrap()
            .u[0];
        let status = multiple.status();
        assert!(
            status.is_converged(),
            "multiple shooting step {k}: {status:?}"
        );
        // Converged means a dynamically consistent plan: the defects of the
        // last iterate below the step tolerance 1e-6 (scaled, states ~1).
        let defect = multiple.shooting_defect().unwrap();
        assert!(defect <= 1e-6 * 2.0, "step {k}: defect {defect:e}");
        assert!(u.abs() <= 20.0 + 1e-8, "step {k}: u = {u}");
        iterations.push(status.iterations());
        cart_plant(&mut x, u, 0.05);
    }
    let later = iterations[5..].iter().max().copied().unwrap_or(0);
    eprintln!(
        "multiple shooting: iterations per step {iterations:?}; after 6 s x = {x:?}, u = {u}"
    );
    // Measured: 4, 1, 1, 2, then one linearisation per step.
    assert!(
        later <= 3,
        "warm-started steps take at most 3 linearisations: {iterations:?}"
    );
    // Measured after 6 s: x = -8e-5 ft, xdot = 2e-4 ft/s, theta = -8e-6 rad,
    // thetadot = 9e-7 rad/s. The bounds (1e-2 rad and rad/s, 0.1 ft and
    // ft/s) leave two orders for other platforms' round-off while still
    // requiring the angle at a tenth of its start and the cart back.
    assert!(
        x[2].abs() < 1e-2 && x[3].abs() < 1e-2 && x[0].abs() < 0.1 && x[1].abs() < 0.1,
        "after 6 s: x = {x:?}"
    );
}

#[test]
fn a_real_time_iteration_from_held_states_is_not_converged_while_defects_remain() {
    // One linearisation from the measured state held over the horizon: the
    // defects f(x0, u0) - x0 of the held states (the pendulum falls ~1e-2
    // rad per sample at 0.1 rad) exceed the tolerance, so the status is the
    // iteration limit even where the plan would pass the step test.
    let s = NonlinearMpcSettings {
        iterations: Iterations {
            max_iterations: 1,
            step_tolerance: 1e-6,
            ..Iterations::default()
        },
        ..cart_settings(100, Shooting::Multiple)
    };
    let mut c = NonlinearMpc::new(Cart, s).unwrap();
    c.control(0.0, &[0.0, 0.0, 0.1, 0.0], &[0.0; 4], &[])
        .unwrap();
    assert!(
        matches!(
            c.status(),
            IterationStatus::IterationLimit { iterations: 1, .. }
        ),
        "{:?}",
        c.status()
    );
    let d = c.shooting_defect().unwrap();
    assert!(d > 1e-6, "defect of the held states {d:e}");
}

#[test]
fn multiple_shooting_needs_the_stagewise_path() {
    let field = |r: Result<NonlinearMpc<Swing>, MpcError>| match r {
        Err(MpcError::Setting { name, reason }) => (name, reason),
        Err(e) => panic!("not a setting error: {e}"),
        Ok(_) => panic!("accepted"),
    };
    let base = NonlinearMpcSettings {
        shooting: Shooting::Multiple,
        ..swing_settings()
    };
    // Forced condensed: the field named is `shooting`.
    let (name, why) = field(NonlinearMpc::new(
        Swing,
        NonlinearMpcSettings {
            qp_path: QpPath::Condensed,
            ..base.clone()
        },
    ));
    assert!(
        name == "shooting" && why.contains("condensed"),
        "{name}: {why}"
    );
    // Auto where the stagewise path does not fit (PC4): `shooting`, with the reason.
    let (name, why) = field(NonlinearMpc::new(
        Swing,
        NonlinearMpcSettings {
            integrator: IntegratorKind::Pc4,
            ..base.clone()
        },
    ));
    assert!(
        name == "shooting" && why.contains("integrator"),
        "{name}: {why}"
    );
    // Auto at a short horizon takes the stagewise path for multiple shooting.
    let c = NonlinearMpc::new(Swing, base.clone()).unwrap();
    assert_eq!(c.qp_path(), QpPath::Stagewise);
    // The default is single shooting, on either path.
    assert_eq!(NonlinearMpcSettings::default().shooting, Shooting::Single);
    let c = NonlinearMpc::new(Swing, swing_settings()).unwrap();
    assert!(c.planned_states().is_none() && c.shooting_defect().is_none());
    // Serde: lower-case names.
    let s: Shooting = serde_json::from_str("\"multiple\"").unwrap();
    assert_eq!(s, Shooting::Multiple);
}
