//! Central differences, Gauss-Newton iterations, angle wrapping, threads.

use super::*;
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
            ..Iterations::default()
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
    // The status says so, with the numbers of the stop.
    match cg.status() {
        IterationStatus::Converged {
            iterations,
            step_norm,
            first_order_residual,
        } => {
            assert_eq!(iterations, n);
            assert!(step_norm <= 1e-9 * (1.0 + max_abs(&plan)), "{step_norm}");
            assert!(
                first_order_residual <= 1e-6 * (1.0 + j_gn),
                "{first_order_residual}"
            );
        }
        s => panic!("not converged: {s:?}"),
    }
    // The one-linearisation controller does not claim convergence.
    match c1.status() {
        IterationStatus::IterationLimit {
            iterations: 1,
            step_norm,
            ..
        } => {
            assert!(step_norm > 1e-3, "{step_norm}")
        }
        s => panic!("{s:?}"),
    }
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

#[test]
fn gauss_newton_at_the_iteration_limit_says_so_and_keeps_an_accepted_plan() {
    // Two linearisations are not enough from x0 = 2.5 (the converged loop
    // above needs more): the status is the limit, the QP status is not
    // `Solved`, and the plan is the line search's accepted plan with its
    // exact prediction (no linearised extrapolation), so its cost is below
    // the shifted plan's.
    let x0 = [2.5, 0.0];
    let s = NonlinearMpcSettings {
        iterations: Iterations {
            max_iterations: 2,
            step_tolerance: 1e-12,
            ..Iterations::default()
        },
        perturbation: 1e-4,
        sensitivity: Sensitivity::Central,
        ..swing_settings()
    };
    let mut c = NonlinearMpc::new(Swing, s.clone()).unwrap();
    let out = c.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap();
    assert_eq!(out.stats.status, crate::qp::QpStatus::MaxIterations);
    let (plan, pred) = (out.plan.to_vec(), out.predicted.to_vec());
    assert!(
        matches!(
            c.status(),
            IterationStatus::IterationLimit { iterations: 2, .. }
        ),
        "{:?}",
        c.status()
    );
    // The prediction of the plan is the model's own (bit for bit: the same
    // propagation).
    // One linearisation only: the last linearisation is then the one about
    // the given plan.
    let once = NonlinearMpcSettings {
        iterations: Iterations {
            max_iterations: 1,
            ..s.iterations
        },
        ..s
    };
    let mut check = NonlinearMpc::new(Swing, once).unwrap();
    check.set_plan(&plan).unwrap();
    check.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap();
    assert_eq!(check.nominal_outputs(), &pred[..]);
    let one = swing_settings();
    assert!(true_cost(&one, &x0, &plan) < true_cost(&one, &x0, &[0.0; 15]));
}

#[test]
fn perturbations_are_relative_to_the_input_scale_by_default() {
    // Input limits [-2, 6]: scale 4, default perturbation 1e-3 of it; a
    // given scale wins; absolute units ignore the scale.
    let lim = Constraints {
        u_min: vec![-2.0],
        u_max: vec![6.0],
        ..Default::default()
    };
    let base = NonlinearMpcSettings {
        constraints: Some(lim),
        ..swing_settings()
    };
    let c = NonlinearMpc::new(Swing, base.clone()).unwrap();
    assert_eq!(c.input_scale(), &[4.0]);
    assert!(c.perturbations().iter().all(|&e| e == 1e-3 * 4.0));
    let given = NonlinearMpcSettings {
        input_scale: vec![0.5],
        ..base.clone()
    };
    let c = NonlinearMpc::new(Swing, given).unwrap();
    assert!(c.perturbations().iter().all(|&e| e == 1e-3 * 0.5));
    let abs = NonlinearMpcSettings {
        perturbation: 1.0,
        perturbation_units: PerturbationUnits::Absolute,
        ..base
    };
    let c = NonlinearMpc::new(Swing, abs).unwrap();
    assert!(c.perturbations().iter().all(|&e| e == 1.0));
    // A held initial control sets the scale without limits, and the first
    // nominal plan and u(k-1).
    let held = NonlinearMpcSettings {
        initial_control: InitialControl::Hold(vec![-3.0]),
        ..swing_settings()
    };
    let mut c = NonlinearMpc::new(Swing, held).unwrap();
    assert_eq!(c.input_scale(), &[3.0]);
    c.control(0.0, &[0.0, 0.0], &[0.0, 0.0], &[]).unwrap();
    // From rest, the nominal trajectory under u = -3 swings negative.
    let y = c.nominal_outputs();
    assert!(y[0] == 0.0 && y[2 * 5] < -0.1, "{y:?}");
    // Wrong lengths and bad scales are setting errors naming the field.
    let bad = NonlinearMpcSettings {
        input_scale: vec![1.0, 2.0],
        ..swing_settings()
    };
    let e = NonlinearMpc::new(Swing, bad).err().unwrap();
    assert!(e.to_string().contains("input_scale"), "{e}");
    let bad = NonlinearMpcSettings {
        state_scale: vec![0.0, 1.0],
        ..swing_settings()
    };
    let e = NonlinearMpc::new(Swing, bad).err().unwrap();
    assert!(e.to_string().contains("state_scale"), "{e}");
}
