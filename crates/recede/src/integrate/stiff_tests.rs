//! Tests of the implicit methods and of the adaptive integrator: measured
//! convergence orders on an analytic problem, A-/L-stability on a stiff
//! linear test, agreement with the adaptive reference, typed failures.

use super::*;
use crate::model::Dynamics;

/// The logistic equation `x' = x (1 - x)`, `x(0) = 0.1`:
/// `x(t) = 1 / (1 + 9 e^-t)`.
struct Logistic;
impl Dynamics for Logistic {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        0
    }
    fn rhs(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = x[0] * (1.0 - x[0]);
    }
}

/// `y' = lambda y` with `lambda = -1e4`.
struct StiffDecay;
impl Dynamics for StiffDecay {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        0
    }
    fn rhs(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = -1e4 * x[0];
    }
}

/// Prothero-Robinson `y' = -1e4 (y - sin t) + cos t`, exact `y = sin t` from 0.
struct ProtheroRobinson;
impl Dynamics for ProtheroRobinson {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        0
    }
    fn rhs(&self, t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = -1e4 * (x[0] - t.sin()) + t.cos();
    }
}

/// Van der Pol with `mu = u[0]`: `x0' = x1`, `x1' = mu (1 - x0^2) x1 - x0`.
struct VanDerPol;
impl Dynamics for VanDerPol {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = u[0] * (1.0 - x[0] * x[0]) * x[1] - x[0];
    }
}

fn logistic_error(kind: IntegratorKind, dt: f64) -> f64 {
    let t_end = 2.0;
    let steps = (t_end / dt).round() as usize;
    let mut integ = kind.build(1);
    let mut x = [0.1];
    for k in 0..steps {
        integ
            .step(&Logistic, k as f64 * dt, dt, &mut x, &[], &[])
            .unwrap();
    }
    (x[0] - 1.0 / (1.0 + 9.0 * (-t_end).exp())).abs()
}

#[test]
fn implicit_methods_converge_at_their_order() {
    for (kind, order) in [
        (IntegratorKind::ImplicitEuler, 1.0),
        (IntegratorKind::Radau2, 3.0),
    ] {
        assert_eq!(kind.order() as f64, order);
        let e: Vec<f64> = [0.1, 0.05, 0.025]
            .iter()
            .map(|&dt| logistic_error(kind, dt))
            .collect();
        // The observed order from the last halving; within 0.1 of the theory
        // (the bound; the asymptotic regime is reached at these steps:
        // the errors, 1e-2..2e-8, are far above the Newton tolerance 1e-12).
        let p = (e[1] / e[2]).log2();
        assert!((p - order).abs() < 0.1, "{kind}: errors {e:?}, order {p}");
    }
}

#[test]
fn stiff_decay_stays_bounded_at_a_step_far_beyond_explicit_stability() {
    // h lambda = -1000: RK4 (stable only for |h lambda| < 2.79) explodes;
    // the L-stable methods decay (|R(-1000)| = 1/1001 for implicit Euler,
    // |(1 + z/3) / (1 - 2z/3 + z^2/6)| ~ 2e-3 for Radau IIA).
    for kind in [IntegratorKind::ImplicitEuler, IntegratorKind::Radau2] {
        let mut integ = kind.build(1);
        let mut x = [1.0];
        for k in 0..100 {
            integ
                .step(&StiffDecay, k as f64 * 0.1, 0.1, &mut x, &[], &[])
                .unwrap();
            assert!(x[0].abs() <= 1.0, "{kind}: |y| = {} at step {k}", x[0]);
        }
        assert!(x[0].abs() < 1e-100, "{kind}: y(10) = {}", x[0]);
    }
    let mut rk4 = IntegratorKind::Rk4.build(1);
    let mut x = [1.0];
    for k in 0..5 {
        rk4.step(&StiffDecay, k as f64 * 0.1, 0.1, &mut x, &[], &[])
            .unwrap();
    }
    assert!(x[0].abs() > 1e10, "RK4 should be unstable here: {}", x[0]);
}

#[test]
fn prothero_robinson_is_tracked_at_large_steps() {
    // The stiff component is damped at once; what remains is the smooth
    // solution sin t. Stiffly accurate methods keep the error at the level
    // of the smooth part: Radau IIA's stage order 2 gives about h^2/|lambda|
    // (measured 1.1e-7 at h = 0.1); bound 1e-5. Implicit Euler: h/|lambda|
    // times |y''| (measured 5e-6); bound 1e-4.
    for (kind, tol) in [
        (IntegratorKind::Radau2, 1e-5),
        (IntegratorKind::ImplicitEuler, 1e-4),
    ] {
        let mut integ = kind.build(1);
        let mut x = [0.0];
        let mut worst = 0.0f64;
        for k in 0..30 {
            let t = k as f64 * 0.1;
            integ
                .step(&ProtheroRobinson, t, 0.1, &mut x, &[], &[])
                .unwrap();
            worst = worst.max((x[0] - (t + 0.1).sin()).abs());
        }
        assert!(worst < tol, "{kind}: worst error {worst}");
    }
}

#[test]
fn radau_and_dopri_agree_with_the_adaptive_reference_on_van_der_pol() {
    let mu = [5.0];
    let x0 = [2.0, 0.0];
    let t_out: Vec<f64> = (1..=20).map(|k| 0.1 * k as f64).collect();
    let reference = solve_reference(
        &VanDerPol,
        0.0,
        &x0,
        &mu,
        &[],
        &t_out,
        ReferenceSettings::default(),
    )
    .unwrap();
    // Radau IIA with h = 0.01 (10 steps per output): global error C h^3,
    // measured 2.0e-6 at worst; bound 1e-5. Dopri45 at rtol 1e-8 per step:
    // measured 6.5e-10; bound 1e-8.
    let mut radau = Radau2::new(2);
    let mut dopri = Dopri45::new(2);
    let (mut xr, mut xd) = (x0, x0);
    let (mut er, mut ed) = (0.0f64, 0.0f64);
    for (k, want) in reference.iter().enumerate() {
        let t = 0.1 * k as f64;
        for s in 0..10 {
            radau
                .step(&VanDerPol, t + 0.01 * s as f64, 0.01, &mut xr, &mu, &[])
                .unwrap();
        }
        dopri.step(&VanDerPol, t, 0.1, &mut xd, &mu, &[]).unwrap();
        for i in 0..2 {
            er = er.max((xr[i] - want[i]).abs());
            ed = ed.max((xd[i] - want[i]).abs());
        }
    }
    assert!(er < 1e-5, "Radau IIA vs reference: {er}");
    assert!(ed < 1e-8, "Dopri45 vs reference: {ed}");
    let (acc, rej) = dopri.last_steps();
    assert!(
        acc >= 1 && acc + rej < 100,
        "{acc} accepted, {rej} rejected"
    );
}

#[test]
fn second_order_models_use_the_implicit_methods_through_the_first_order_form() {
    // q'' = -q - 0.2 q': the damped oscillator with q(0) = 1, q'(0) = 0.
    struct Osc;
    impl SecondOrder for Osc {
        fn nq(&self) -> usize {
            1
        }
        fn nu(&self) -> usize {
            0
        }
        fn accel(&self, _t: f64, q: &[f64], qd: &[f64], _u: &[f64], _v: &[f64], a: &mut [f64]) {
            a[0] = -q[0] - 0.2 * qd[0];
        }
    }
    let exact = |t: f64| {
        let wd = (1.0f64 - 0.01).sqrt();
        (-0.1 * t).exp() * ((wd * t).cos() + 0.1 / wd * (wd * t).sin())
    };
    let err = |dt: f64| {
        let mut integ = IntegratorKind::Radau2.build_second_order(1);
        let (mut q, mut qd) = ([1.0], [0.0]);
        let n = (2.0 / dt).round() as usize;
        for k in 0..n {
            integ
                .step(&Osc, k as f64 * dt, dt, &mut q, &mut qd, &[], &[])
                .unwrap();
        }
        (q[0] - exact(2.0)).abs()
    };
    let p = (err(0.05) / err(0.025)).log2();
    // Order 3 within 0.1, as for the first-order form.
    assert!((p - 3.0).abs() < 0.1, "order {p}");
}

#[test]
fn newton_failure_is_a_typed_error_naming_the_method_and_time() {
    // x' = x^2 from x = 1 blows up at t = 1; implicit Euler with dt = 2 asks
    // for z = 1 + 2 z^2, which has no real root.
    struct Blowup;
    impl Dynamics for Blowup {
        fn nx(&self) -> usize {
            1
        }
        fn nu(&self) -> usize {
            0
        }
        fn rhs(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) {
            dx[0] = x[0] * x[0];
        }
    }
    let mut integ = ImplicitEuler::new(1);
    let mut x = [1.0];
    match integ.step(&Blowup, 0.5, 2.0, &mut x, &[], &[]) {
        Err(MpcError::Numerical { what, reason }) => {
            assert_eq!(what, "implicit Euler");
            assert!(reason.contains("t = 0.5"), "{reason}");
        }
        other => panic!("expected a Newton failure, got {other:?}"),
    }
    assert!(matches!(
        ImplicitEuler::with_newton(
            1,
            NewtonSettings {
                max_iterations: 0,
                ..Default::default()
            }
        ),
        Err(MpcError::Setting { .. })
    ));
}

#[test]
fn the_new_kinds_parse_and_print() {
    for (s, kind) in [
        ("implicit_euler", IntegratorKind::ImplicitEuler),
        ("Implicit-Euler", IntegratorKind::ImplicitEuler),
        ("radau2", IntegratorKind::Radau2),
    ] {
        assert_eq!(s.parse::<IntegratorKind>().unwrap(), kind);
        assert_eq!(kind.to_string().parse::<IntegratorKind>().unwrap(), kind);
    }
    let err = "bdf9".parse::<IntegratorKind>().unwrap_err();
    assert!(err.to_string().contains("radau2"), "{err}");
}
