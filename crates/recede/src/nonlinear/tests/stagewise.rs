//! The stagewise QP path: agreement with the condensed path and with linear
//! MPC, stage Jacobians against analytic ones, KKT conditions of the
//! stagewise QP, a long horizon in closed loop, and the path rules.

use super::*;
use crate::linear::QpPath;
use nalgebra::DMatrix;

fn gn(max_iterations: usize) -> Iterations {
    Iterations {
        max_iterations,
        step_tolerance: 1e-8,
        hessian: Hessian::GaussNewton,
        ..Iterations::default()
    }
}

/// The swing settings at horizon `l` on the given path, with accurate
/// sensitivities (central differences at 1e-4 of the input scale: the
/// difference quotients of both paths are then exact to about 1e-8) and
/// Gauss-Newton iterations to a tight fixed point.
fn swing_on(path: QpPath, l: usize) -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        horizon: l,
        control_horizon: l,
        perturbation: 1e-4,
        sensitivity: Sensitivity::Central,
        iterations: gn(40),
        qp_path: path,
        parallel: Parallelism::Sequential,
        ..swing_settings()
    }
}

fn limited(s: NonlinearMpcSettings) -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1]).with_move_penalty(&[0.2])),
        constraints: Some(Constraints {
            u_min: vec![-0.6],
            u_max: vec![0.6],
            du_min: vec![-0.3],
            du_max: vec![0.3],
            ..Default::default()
        }),
        ..s
    }
}

#[test]
fn stagewise_and_condensed_paths_give_the_same_converged_plan() {
    // The pendulum from 2.5 rad to rest at the bottom, l = 30 (6 s), pulses.
    // Both paths linearise the same nonlinear prediction, the condensed one
    // by whole perturbed trajectories, the stagewise one by one-step
    // simulations: at the Gauss-Newton fixed point the plans are the
    // stationary point of the same exact cost up to the gradient error of
    // the central differences (~1e-8 relative at eps = 1e-4), and the
    // stationary point is isolated, so they agree to 1e-6 (the first
    // control, in the input's units; measured 7e-10 at most over the five
    // steps of both cases), after the same number of linearisations.
    for (name, make) in [
        (
            "unconstrained",
            (|s| s) as fn(NonlinearMpcSettings) -> NonlinearMpcSettings,
        ),
        ("input and move limits, move penalty", limited),
    ] {
        let x0 = [2.5, 0.0];
        let mut cond = NonlinearMpc::new(Swing, make(swing_on(QpPath::Condensed, 30))).unwrap();
        let mut stag = NonlinearMpc::new(Swing, make(swing_on(QpPath::Stagewise, 30))).unwrap();
        assert_eq!(cond.qp_path(), QpPath::Condensed);
        assert_eq!(stag.qp_path(), QpPath::Stagewise);
        let mut x = x0;
        for k in 0..5 {
            let t = 0.2 * k as f64;
            let pc = cond.control(t, &x, &[0.0, 0.0], &[]).unwrap().plan.to_vec();
            let ps = stag.control(t, &x, &[0.0, 0.0], &[]).unwrap().plan.to_vec();
            assert!(
                cond.status().is_converged() && stag.status().is_converged(),
                "{name} step {k}: {:?} / {:?}",
                cond.status(),
                stag.status()
            );
            assert_eq!(
                cond.status().iterations(),
                stag.status().iterations(),
                "{name} step {k}: linearisations"
            );
            let d0 = (pc[0] - ps[0]).abs();
            let dmax = max_diff(&pc, &ps);
            assert!(
                d0 < 1e-6,
                "{name} step {k}: first control {} vs {} ({d0:e})",
                pc[0],
                ps[0]
            );
            // The whole plan: the interior point stops at its tolerance, so a
            // weakly active limit (small multiplier lambda) keeps a slack of
            // about mu / lambda (measured 2.0e-4 at u_25 of step 1, where
            // the dense active-set QP is on the limit); 1e-3.
            assert!(dmax < 1e-3, "{name} step {k}: plans differ by {dmax:e}");
            // The same cost at the fixed point (relative 1e-9: the plans
            // agree to 1e-6 and the cost is stationary there).
            let (jc, js) = (cond.nominal_cost(), stag.nominal_cost());
            assert!(
                (jc - js).abs() <= 1e-9 * jc.max(1.0),
                "{name}: cost {jc} vs {js}"
            );
            // The plant: the model itself over one sample (Euler at 1/20).
            let u = pc[0];
            for _ in 0..20 {
                let h = 0.2 / 20.0;
                x = [x[0] + h * x[1], x[1] + h * (-x[0].sin() - 0.1 * x[1] + u)];
            }
        }
    }
}

#[test]
fn real_time_iterations_of_both_paths_agree_to_the_difference_error() {
    // One linearisation per step (the thesis default, forward differences at
    // 1e-3): the two paths' sensitivities differ by the truncation error of
    // their difference quotients, O(eps) = 1e-3 of the input scale times the
    // curvature of the prediction; the first controls agree to 1e-4 of the
    // first control's size (measured 2.4e-6 relative: -12.616488 against
    // -12.616518).
    let s = |path| NonlinearMpcSettings {
        horizon: 25,
        control_horizon: 25,
        qp_path: path,
        ..swing_settings()
    };
    let mut cond = NonlinearMpc::new(Swing, s(QpPath::Condensed)).unwrap();
    let mut stag = NonlinearMpc::new(Swing, s(QpPath::Stagewise)).unwrap();
    let uc = cond.control(0.0, &[2.0, 0.5], &[0.0, 0.0], &[]).unwrap().u[0];
    let us = stag.control(0.0, &[2.0, 0.5], &[0.0, 0.0], &[]).unwrap().u[0];
    assert!(
        (uc - us).abs() <= 1e-4 * uc.abs(),
        "first control {uc} (condensed) vs {us} (stagewise)"
    );
    assert_eq!(cond.status().iterations(), 1);
    assert_eq!(stag.status().iterations(), 1);
}

#[test]
fn on_a_linear_model_the_stage_jacobians_are_the_zoh_model_and_the_plan_is_linear_mpc() {
    // The continuous LTI model predicted by RK4 at Ts/20 (its predictions
    // equal the ZOH model's to ~1e-10, see `nonlinear`); the step is linear,
    // so forward differences are exact up to round-off (~1e-13 at eps 1e-3):
    // A_k, B_k equal the ZOH matrices and C_k, D_k the model's to 1e-9.
    let (l, m) = (30, 30);
    let settings = NonlinearMpcSettings {
        qp_path: QpPath::Stagewise,
        parallel: Parallelism::Sequential,
        ..nonlinear(l, m, weights())
    };
    let mut nl = NonlinearMpc::new(Lti(lti()), settings).unwrap();
    let mut lin = linear(l, m, weights());
    let zoh = lti().zoh(TS).unwrap();
    let x = [0.4, -0.2, 0.1];
    let r = [1.0, 0.0, 0.0];
    let un = nl.control(0.0, &x, &r, &[]).unwrap().plan.to_vec();
    let ul = lin.control(0.0, &x, &r, &[]).unwrap().plan.to_vec();
    for k in [0, 7, l - 2] {
        let j = nl.stage_jacobians(k).unwrap();
        assert!(
            (j.a - &zoh.a).amax() < 1e-9,
            "A_{k}: {}",
            (j.a - &zoh.a).amax()
        );
        assert!((j.b - &zoh.b).amax() < 1e-9, "B_{k}");
        assert!((j.c - &zoh.c).amax() < 1e-9, "C_{k}");
        assert!((j.d - &zoh.d).amax() < 1e-9, "D_{k}");
        // The affine term of a linear model without offset is zero (round-off
        // of A xbar + B ubar - f(xbar, ubar), |x| ~ 1: 1e-9).
        assert!(max_abs(j.affine) < 1e-9, "c_{k}: {:?}", j.affine);
    }
    assert!(nl.stage_jacobians(l - 1).is_none());
    // The QP is linear MPC's: the same plan to the prediction error (1e-10)
    // and the interior point's tolerance (its default, 1e-8 scaled): 1e-6
    // (measured 4.9e-10).
    let d = max_diff(&un, &ul);
    assert!(d < 1e-6, "plan differs from linear MPC by {d:e}");
}

#[test]
fn stage_jacobians_of_an_euler_pendulum_are_the_analytic_ones() {
    // Euler over one sample: f(x, u) = x + Ts [x1; -sin x0 - 0.1 x1 + u],
    // A = [1, Ts; -Ts cos x0, 1 - 0.1 Ts], B = [0; Ts]. Central differences
    // (input eps = 1e-4, states 6e-6 max(|x|, 1)): truncation error at most
    // eps^2 Ts / 6 ~ 3e-10, round-off 1e-16 / 6e-6 ~ 2e-11; checked to 1e-8.
    let ts = 0.2;
    let settings = NonlinearMpcSettings {
        integrator: IntegratorKind::Euler,
        perturbation: 1e-4,
        sensitivity: Sensitivity::Central,
        qp_path: QpPath::Stagewise,
        ..swing_settings()
    };
    let mut c = NonlinearMpc::new(Swing, settings.clone()).unwrap();
    let x0 = [1.3, -0.4];
    c.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap();
    // The nominal (zero controls at the first step) re-simulated here.
    let mut x = x0;
    for k in 0..settings.horizon - 1 {
        let j = c.stage_jacobians(k).unwrap();
        let a = dmatrix![1.0, ts; -ts * x[0].cos(), 1.0 - 0.1 * ts];
        let b = dmatrix![0.0; ts];
        assert!((j.a - &a).amax() < 1e-8, "A_{k}: {} vs {a}", j.a);
        assert!((j.b - &b).amax() < 1e-8, "B_{k}: {} vs {b}", j.b);
        assert!(
            (j.c - DMatrix::<f64>::identity(2, 2)).amax() < 1e-8,
            "C_{k}"
        );
        x = [x[0] + ts * x[1], x[1] + ts * (-x[0].sin() - 0.1 * x[1])];
    }
}

#[test]
fn the_stagewise_qp_solution_satisfies_its_kkt_conditions() {
    // Constrained swing (input and move limits active at the start): the
    // multipliers the stagewise solver reports are dual feasible
    // (|u| at an upper limit has a multiplier >= 0, at a lower <= 0, an
    // inactive limit ~0) and complementary to 1e-6 (the interior point's
    // tolerance, in the objective's units), and the plan is within the
    // limits to 1e-8.
    let mut c = NonlinearMpc::new(Swing, limited(swing_on(QpPath::Stagewise, 30))).unwrap();
    let plan = c
        .control(0.0, &[2.5, 0.0], &[0.0, 0.0], &[])
        .unwrap()
        .plan
        .to_vec();
    let s = c.stagewise_solver().unwrap();
    let mut mu = [0.0];
    let mut active = 0;
    for (k, &u) in plan.iter().enumerate() {
        assert!(u.abs() <= 0.6 + 1e-8, "u_{k} = {u}");
        s.input_multipliers(k, &mut mu);
        let gap_hi = 0.6 - u;
        let gap_lo = u + 0.6;
        if mu[0] > 1e-6 {
            assert!(
                gap_hi < 1e-6,
                "u_{k} = {u}: multiplier {} off the upper limit",
                mu[0]
            );
            active += 1;
        } else if mu[0] < -1e-6 {
            assert!(
                gap_lo < 1e-6,
                "u_{k} = {u}: multiplier {} off the lower limit",
                mu[0]
            );
            active += 1;
        }
        assert!(
            (mu[0] * gap_hi.min(gap_lo)).abs() < 1e-6,
            "complementarity at {k}"
        );
    }
    assert!(active > 0, "the input limit is active somewhere: {plan:?}");
}

#[test]
fn a_long_horizon_holds_the_pendulum_at_its_optimal_steady_state_in_closed_loop() {
    // The damped pendulum from rest at the bottom to 1 rad, l = m = 400 at
    // Ts = 0.05 (20 s of prediction), |u| <= 1.2, Gauss-Newton iterations;
    // Auto picks the stagewise path. Every step converges, no control leaves
    // the limits, and after 8 s the pendulum rests at the steady state the
    // weights balance (the turnpike of the long horizon): th* with
    // 10 (th - 1)^2 + 0.1 sin^2 th minimal, 20 (th* - 1) + 0.1 sin(2 th*) = 0
    // (solved by Newton below, th* = 0.99543), u* = sin th*; to 1e-5 rad,
    // rad/s and in u (measured 1.8e-8 rad, 3e-9 rad/s, 3.8e-8: the loop has
    // settled; 1e-5 leaves room for other platforms' round-off while still
    // requiring the turnpike and not just "near 1 rad").
    let settings = NonlinearMpcSettings {
        dt: 0.05,
        horizon: 400,
        control_horizon: 400,
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1])),
        integrator: IntegratorKind::Rk4,
        iterations: Iterations {
            max_iterations: 50,
            step_tolerance: 1e-8,
            hessian: Hessian::GaussNewton,
            ..Iterations::default()
        },
        constraints: Some(Constraints {
            u_min: vec![-1.2],
            u_max: vec![1.2],
            ..Default::default()
        }),
        parallel: Parallelism::Sequential,
        ..Default::default()
    };
    let mut c = NonlinearMpc::new(Swing, settings).unwrap();
    assert_eq!(c.qp_path(), QpPath::Stagewise, "Auto at l = 400");
    let mut x = [0.0, 0.0];
    let mut u = 0.0;
    for k in 0..160 {
        u = c.control(0.05 * k as f64, &x, &[1.0, 0.0], &[]).unwrap().u[0];
        assert!(c.status().is_converged(), "step {k}: {:?}", c.status());
        assert!(u.abs() <= 1.2 + 1e-8, "step {k}: u = {u}");
        // The plant: RK4 at Ts/10 (an independent integration of the model).
        let h = 0.005;
        let f = |x: [f64; 2]| [x[1], -x[0].sin() - 0.1 * x[1] + u];
        for _ in 0..10 {
            let k1 = f(x);
            let k2 = f([x[0] + 0.5 * h * k1[0], x[1] + 0.5 * h * k1[1]]);
            let k3 = f([x[0] + 0.5 * h * k2[0], x[1] + 0.5 * h * k2[1]]);
            let k4 = f([x[0] + h * k3[0], x[1] + h * k3[1]]);
            for i in 0..2 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
        }
    }
    let mut th = 1.0f64;
    for _ in 0..50 {
        let g = 20.0 * (th - 1.0) + 0.1 * (2.0 * th).sin();
        th -= g / (20.0 + 0.2 * (2.0 * th).cos());
    }
    assert!(
        (x[0] - th).abs() < 1e-5 && x[1].abs() < 1e-5 && (u - th.sin()).abs() < 1e-5,
        "after 8 s: x {x:?}, u {u} against th* {th}, u* {}",
        th.sin()
    );
}

#[test]
fn path_rules_and_bad_settings_are_typed_errors() {
    let setting_field = |r: Result<NonlinearMpc<Swing>, MpcError>| match r {
        Err(MpcError::Setting { name, reason }) => (name, reason),
        Err(e) => panic!("expected a setting error, got {e}"),
        Ok(_) => panic!("expected a setting error"),
    };
    let forced = |s: NonlinearMpcSettings| NonlinearMpcSettings {
        qp_path: QpPath::Stagewise,
        ..s
    };
    // A basis: no stagewise path.
    let (name, why) = setting_field(NonlinearMpc::new(
        Swing,
        forced(NonlinearMpcSettings {
            basis: Some(BasisSpec::new(BasisKind::Legendre, 4)),
            ..swing_settings()
        }),
    ));
    assert!(name == "qp_path" && why.contains("basis"), "{name}: {why}");
    // PC4 (multistep): no stage Jacobians.
    let (name, why) = setting_field(NonlinearMpc::new(
        Swing,
        forced(NonlinearMpcSettings {
            integrator: IntegratorKind::Pc4,
            ..swing_settings()
        }),
    ));
    assert!(
        name == "qp_path" && why.contains("integrator"),
        "{name}: {why}"
    );
    // The quasi-Newton Hessian of the Gauss-Newton loop.
    let (name, why) = setting_field(NonlinearMpc::new(
        Swing,
        forced(NonlinearMpcSettings {
            iterations: Iterations {
                max_iterations: 5,
                ..Iterations::default()
            },
            ..swing_settings()
        }),
    ));
    assert!(
        name == "qp_path" && why.contains("iterations.hessian"),
        "{name}: {why}"
    );
    // A singular input weight.
    let (name, why) = setting_field(NonlinearMpc::new(
        Swing,
        forced(NonlinearMpcSettings {
            weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.0])),
            ..swing_settings()
        }),
    ));
    assert!(name == "qp_path" && why.contains("R + S"), "{name}: {why}");
    // Auto: condensed where stagewise cannot go or does not pay, else stagewise.
    let auto = |s: NonlinearMpcSettings| NonlinearMpc::new(Swing, s).unwrap().qp_path();
    let long = NonlinearMpcSettings {
        horizon: NONLINEAR_STAGEWISE_FROM_HORIZON,
        control_horizon: NONLINEAR_STAGEWISE_FROM_HORIZON,
        ..swing_settings()
    };
    assert_eq!(auto(swing_settings()), QpPath::Condensed);
    assert_eq!(auto(long.clone()), QpPath::Stagewise);
    assert_eq!(
        auto(NonlinearMpcSettings {
            basis: Some(BasisSpec::new(BasisKind::Legendre, 4)),
            ..long.clone()
        }),
        QpPath::Condensed
    );
    assert_eq!(
        auto(NonlinearMpcSettings {
            integrator: IntegratorKind::Pc4,
            ..long.clone()
        }),
        QpPath::Condensed
    );
    // On the stagewise path: a bound schedule replaces the limits; one on a
    // channel without a limit at construction is a typed error.
    let mut c = NonlinearMpc::new(Swing, limited(swing_on(QpPath::Stagewise, 20))).unwrap();
    let mut sched = crate::linear::BoundSchedule::unbounded(20, 20, 1, 2);
    sched.u_max.fill(0.2);
    c.set_bounds(&sched).unwrap();
    let u = c
        .control(0.0, &[2.5, 0.0], &[0.0, 0.0], &[])
        .unwrap()
        .plan
        .to_vec();
    assert!(u.iter().all(|&u| u <= 0.2 + 1e-8), "{u:?}");
    sched.y_max.fill(1.0);
    assert!(matches!(
        c.set_bounds(&sched),
        Err(MpcError::Setting { .. })
    ));
    c.clear_bounds();
    // The condensed accessors are empty on this path.
    assert_eq!(c.sensitivity().shape(), (0, 0));
    assert_eq!(c.directions().shape(), (0, 0));
}

/// The exothermic CSTR of scenarios/cstr-nmpc.toml (Seborg et al.): states
/// `[CA, T]`, input the coolant temperature `Tc`, time in minutes.
struct Cstr;

impl Dynamics for Cstr {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        // q/V = 1, (-dH)/(rho Cp) = 5e4/239, UA/(V rho Cp) = 5e4/23900.
        let k = 7.2e10 * (-8750.0 / x[1]).exp() * x[0];
        dx[0] = 1.0 - x[0] - k;
        dx[1] = 350.0 - x[1] + 5.0e4 / 239.0 * k + 5.0e4 / 23_900.0 * (u[0] - x[1]);
    }
}

#[test]
fn on_the_cstr_both_paths_converge_to_the_same_plan() {
    // The scenario's controller (l = m = 10, Ts = 0.05 min, Q on T only,
    // S = 0.1, Tc in [250, 350] K, at most 5 K per sample, unit
    // perturbations in K) with Gauss-Newton iterations, at the reference
    // step to the unstable middle steady state. Both paths converge; the
    // plans agree to 1e-4 K (the difference quotients differ, forward at
    // 1 K on the condensed path against 1 K on the inputs and 6e-6 relative
    // on the states here, but at the common fixed point the gradient of the
    // exact cost vanishes for both up to the residual tolerance; measured
    // 1e-8 K on the first control, which sits on the move limit 305 K, and
    // 2.8e-5 K on the whole plan).
    let s = |path| NonlinearMpcSettings {
        dt: 0.05,
        horizon: 10,
        control_horizon: 10,
        weights: Some(Weights::diagonal(&[0.0, 1.0], &[0.0]).with_move_penalty(&[0.1])),
        integrator: IntegratorKind::Rk4,
        substeps: 10,
        perturbation: 1.0,
        perturbation_units: PerturbationUnits::Absolute,
        initial_control: InitialControl::Hold(vec![300.0]),
        iterations: gn(20),
        qp_path: path,
        constraints: Some(Constraints {
            u_min: vec![250.0],
            u_max: vec![350.0],
            du_min: vec![-5.0],
            du_max: vec![5.0],
            ..Default::default()
        }),
        ..Default::default()
    };
    let x = [0.877252946080967, 324.475443431599];
    let r = [0.4999182859586551, 350.00552869021277];
    let mut plans = Vec::new();
    for path in [QpPath::Condensed, QpPath::Stagewise] {
        let mut c = NonlinearMpc::new(Cstr, s(path)).unwrap();
        let plan = c.control(0.0, &x, &r, &[]).unwrap().plan.to_vec();
        assert!(c.status().is_converged(), "{path:?}: {:?}", c.status());
        plans.push(plan);
    }
    let d = max_diff(&plans[0], &plans[1]);
    assert!(
        d < 1e-4,
        "plans differ by {d:e} K: {:?} / {:?}",
        plans[0],
        plans[1]
    );
    assert!(
        (plans[0][0] - 305.0).abs() < 1e-6,
        "first control {}",
        plans[0][0]
    );
}

/// The damped pendulum with a nonlinear output `y = [sin th, th']` (the
/// output Jacobian `C_k = [cos th_k, 0; 0, 1]` changes along the trajectory).
struct SinOut;

impl Dynamics for SinOut {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        Swing.rhs(t, x, u, v, dx);
    }
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        y[0] = x[0].sin();
        y[1] = x[1];
    }
}

#[test]
fn a_nonlinear_output_map_gives_the_analytic_c_k_and_the_paths_agree() {
    // From 1.2 rad (sin th monotone on the way down), reference y = 0, l = 20,
    // converged Gauss-Newton on both paths (as the swing agreement test):
    // C_k = [cos th_k, 0; 0, 1] at the nominal states (central differences
    // at 6e-6 max(|th|, 1): error ~ (6e-6)^2 / 6 ~ 1e-11, round-off ~ 2e-11;
    // checked to 1e-8, th_k read back as asin(ybar_k) on the monotone
    // branch), and the first controls agree to 1e-6 as there.
    let s = |path| NonlinearMpcSettings {
        angle_outputs: vec![],
        ..swing_on(path, 20)
    };
    let x0 = [1.2, 0.0];
    let mut cond = NonlinearMpc::new(SinOut, s(QpPath::Condensed)).unwrap();
    let mut stag = NonlinearMpc::new(SinOut, s(QpPath::Stagewise)).unwrap();
    let uc = cond.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap().u[0];
    let us = stag.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap().u[0];
    assert!(cond.status().is_converged() && stag.status().is_converged());
    assert!((uc - us).abs() < 1e-6, "first control {uc} vs {us}");
    // The last linearisation's nominal is the converged plan's prediction.
    let ybar = stag.nominal_outputs().to_vec();
    for k in 0..19 {
        let th = ybar[2 * k].asin();
        let j = stag.stage_jacobians(k).unwrap();
        let c = dmatrix![th.cos(), 0.0; 0.0, 1.0];
        assert!((j.c - &c).amax() < 1e-8, "C_{k}: {} vs {c}", j.c);
    }
}
