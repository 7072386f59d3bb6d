//! Tests of the integrators: convergence orders, invariants, restarts.

use super::*;
use crate::model::Dynamics;

/// `xdot = -x + sin t`, `x(0) = 1`: `x(t) = 3/2 e^-t + (sin t - cos t)/2`.
struct Forced;
impl Dynamics for Forced {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        0
    }
    fn rhs(&self, t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = -x[0] + t.sin();
    }
}
fn forced_exact(t: f64) -> f64 {
    1.5 * (-t).exp() + 0.5 * (t.sin() - t.cos())
}

/// Damped oscillator `q'' = -q - 2 zeta q' + u`, with `u` a constant input.
struct Damped;
const ZETA: f64 = 0.1;
impl SecondOrder for Damped {
    fn nq(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn accel(&self, _t: f64, q: &[f64], qdot: &[f64], u: &[f64], _v: &[f64], qddot: &mut [f64]) {
        qddot[0] = -q[0] - 2.0 * ZETA * qdot[0] + u[0];
    }
}
/// `q(0) = 1, q'(0) = 0, u = 0`.
fn damped_exact(t: f64) -> f64 {
    let wd = (1.0 - ZETA * ZETA).sqrt();
    (-ZETA * t).exp() * ((wd * t).cos() + ZETA / wd * (wd * t).sin())
}

/// Frictionless pendulum `q'' = -sin q`.
struct Pendulum;
impl SecondOrder for Pendulum {
    fn nq(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        0
    }
    fn accel(&self, _t: f64, q: &[f64], _qd: &[f64], _u: &[f64], _v: &[f64], qddot: &mut [f64]) {
        qddot[0] = -q[0].sin();
    }
}

fn first_order_error(kind: IntegratorKind, dt: f64) -> f64 {
    let t_end = 2.0;
    let steps = (t_end / dt).round() as usize;
    let mut integ = kind.build(1);
    let mut x = [1.0];
    for k in 0..steps {
        integ
            .step(&Forced, k as f64 * dt, dt, &mut x, &[], &[])
            .unwrap();
    }
    (x[0] - forced_exact(t_end)).abs()
}

fn second_order_error(kind: IntegratorKind, dt: f64) -> f64 {
    let t_end = 5.0;
    let steps = (t_end / dt).round() as usize;
    let mut integ = kind.build_second_order(1);
    let (mut q, mut qd) = ([1.0], [0.0]);
    for k in 0..steps {
        integ
            .step(&Damped, k as f64 * dt, dt, &mut q, &mut qd, &[0.0], &[])
            .unwrap();
    }
    (q[0] - damped_exact(t_end)).abs()
}

/// Error ratios e(dt)/e(dt/2) and e(dt/2)/e(dt/4).
fn ratios(err: impl Fn(f64) -> f64, dts: [f64; 3]) -> [f64; 2] {
    let e: Vec<f64> = dts.iter().map(|&dt| err(dt)).collect();
    [e[0] / e[1], e[1] / e[2]]
}

// Bands: a method of order p has error C dt^p (1 + O(dt)), so the ratio under
// halving is 2^p (1 + O(dt)), approaching 2^p as dt shrinks. Measured at
// dt = 0.02, 0.01, 0.005 (sup error over the run): Euler 2.004, 2.002; RK4
// 15.13, 15.58; PC4 18.33, 17.24 (first order, xdot = -x + sin t, 2 s);
// Euler2 2.005, 2.002; Nystrom 16.01, 16.01; PC4 second 16.48, 16.25 (damped
// oscillator, 5 s). Hence the bands 2 +- 5 % and 16 +- 15 %, and the check
// that the finer ratio is the closer one. The finest errors (> 2e-13) stay
// well above round-off.
const FIRST_DTS: [f64; 3] = [0.02, 0.01, 0.005];
const SECOND_DTS: [f64; 3] = [0.02, 0.01, 0.005];

#[test]
fn first_order_convergence_orders() {
    for (kind, want, band) in [
        (IntegratorKind::Euler, 2.0, 0.1),
        (IntegratorKind::Rk4, 16.0, 2.4),
        (IntegratorKind::Pc4, 16.0, 2.4),
    ] {
        let r = ratios(|dt| first_order_error(kind, dt), FIRST_DTS);
        let e: Vec<f64> = FIRST_DTS
            .iter()
            .map(|&dt| first_order_error(kind, dt))
            .collect();
        println!("{kind}: errors {e:?} ratios {r:?}");
        for ri in r {
            assert!((ri - want).abs() < band, "{kind}: ratios {r:?}");
        }
        assert!(
            (r[1] - want).abs() < (r[0] - want).abs(),
            "{kind}: not converging {r:?}"
        );
    }
}

#[test]
fn second_order_convergence_orders() {
    for (kind, want, band) in [
        (IntegratorKind::Euler, 2.0, 0.1),
        (IntegratorKind::Rk4, 16.0, 2.4),
        (IntegratorKind::Pc4, 16.0, 2.4),
    ] {
        let r = ratios(|dt| second_order_error(kind, dt), SECOND_DTS);
        println!("{kind} (second order): error ratios {r:?}");
        for ri in r {
            assert!((ri - want).abs() < band, "{kind}: ratios {r:?}");
        }
        assert!(
            (r[1] - want).abs() < (r[0] - want).abs(),
            "{kind}: not converging {r:?}"
        );
    }
}

#[test]
fn pendulum_energy_under_rk4_stays_bounded() {
    // E = qdot^2/2 - cos q; 1000 s at dt = 0.01 from q = pi/2 (the thesis's
    // 90 degree release). RK4's energy error grows like C dt^4 t; the bound
    // 1e-7 (relative to |E| scale 1) is about 10x the measured drift.
    let model = FirstOrderForm(Pendulum);
    let mut rk4 = Rk4::new(2);
    let mut x = [std::f64::consts::FRAC_PI_2, 0.0];
    let energy = |x: &[f64; 2]| 0.5 * x[1] * x[1] - x[0].cos();
    let e0 = energy(&x);
    let dt = 0.01;
    let mut worst: f64 = 0.0;
    for k in 0..100_000 {
        rk4.step(&model, k as f64 * dt, dt, &mut x, &[], &[])
            .unwrap();
        worst = worst.max((energy(&x) - e0).abs());
    }
    println!("RK4 pendulum energy drift over 1000 s: {worst:e}");
    assert!(worst < 1e-7, "energy drift {worst:e}");
}

#[test]
fn dormand_prince_matches_the_analytic_solution() {
    let t_out: Vec<f64> = (0..=20).map(|i| 0.5 * i as f64).collect();
    let xs = solve_reference(
        &Forced,
        0.0,
        &[1.0],
        &[],
        &[],
        &t_out,
        ReferenceSettings::default(),
    )
    .unwrap();
    for (t, x) in t_out.iter().zip(&xs) {
        assert!(
            (x[0] - forced_exact(*t)).abs() < 1e-9,
            "t = {t}: {} vs {}",
            x[0],
            forced_exact(*t)
        );
    }
    // Second-order model through FirstOrderForm, repeated output times.
    let t_out = [0.0, 1.0, 1.0, 7.5];
    let xs = solve_reference(
        &FirstOrderForm(Damped),
        0.0,
        &[1.0, 0.0],
        &[0.0],
        &[],
        &t_out,
        ReferenceSettings::default(),
    )
    .unwrap();
    for (t, x) in t_out.iter().zip(&xs) {
        assert!((x[0] - damped_exact(*t)).abs() < 1e-9, "t = {t}");
    }
}

#[test]
fn dormand_prince_rejects_bad_input() {
    let s = ReferenceSettings::default();
    assert!(solve_reference(&Forced, 0.0, &[1.0, 2.0], &[], &[], &[1.0], s).is_err());
    assert!(solve_reference(&Forced, 0.0, &[1.0], &[], &[], &[2.0, 1.0], s).is_err());
    assert!(solve_reference(&Forced, 1.0, &[1.0], &[], &[], &[0.5], s).is_err());
    assert!(solve_reference(&Forced, 0.0, &[f64::NAN], &[], &[], &[0.5], s).is_err());
    let bad = ReferenceSettings { rtol: -1.0, ..s };
    assert!(solve_reference(&Forced, 0.0, &[1.0], &[], &[], &[0.5], bad).is_err());
    let tiny = ReferenceSettings { max_steps: 3, ..s };
    assert!(matches!(
        solve_reference(&Forced, 0.0, &[1.0], &[], &[], &[100.0], tiny),
        Err(MpcError::Numerical { .. })
    ));
}

fn rk4_step(x0: f64, t: f64, dt: f64) -> f64 {
    let mut x = [x0];
    Rk4::new(1).step(&Forced, t, dt, &mut x, &[], &[]).unwrap();
    x[0]
}

#[test]
fn pc4_starts_with_rk4_and_restarts_on_reset() {
    let dt = 0.1;
    let mut pc4 = Pc4::new(1);
    let mut x = [1.0];
    // The first three steps are RK4 steps; the fourth is not.
    for k in 0..4 {
        let t = k as f64 * dt;
        let want = rk4_step(x[0], t, dt);
        pc4.step(&Forced, t, dt, &mut x, &[], &[]).unwrap();
        if k < 3 {
            assert_eq!(x[0], want, "step {k}");
        } else {
            assert_ne!(x[0], want, "step {k} should be ABM");
            assert_eq!(pc4.history_len(), 4);
        }
    }
    // reset: the next step is RK4 again.
    pc4.reset();
    assert_eq!(pc4.history_len(), 0);
    let t = 0.4;
    let want = rk4_step(x[0], t, dt);
    pc4.step(&Forced, t, dt, &mut x, &[], &[]).unwrap();
    assert_eq!(x[0], want);
}

#[test]
fn pc4_restarts_when_dt_time_or_state_jump() {
    let dt = 0.1;
    let mut pc4 = Pc4::new(1);
    let mut x = [1.0];
    for k in 0..5 {
        pc4.step(&Forced, k as f64 * dt, dt, &mut x, &[], &[])
            .unwrap();
    }
    assert_eq!(pc4.history_len(), 4);
    // Another dt.
    let t = 0.5;
    let want = rk4_step(x[0], t, 0.05);
    pc4.step(&Forced, t, 0.05, &mut x, &[], &[]).unwrap();
    assert_eq!((x[0], pc4.history_len()), (want, 1));
    // A state jump (e.g. a new trajectory from the same integrator).
    let mut y = [0.3];
    let want = rk4_step(0.3, 0.55, 0.05);
    pc4.step(&Forced, 0.55, 0.05, &mut y, &[], &[]).unwrap();
    assert_eq!((y[0], pc4.history_len()), (want, 1));
    // Continuing is recognised again.
    pc4.step(&Forced, 0.6, 0.05, &mut y, &[], &[]).unwrap();
    assert_eq!(pc4.history_len(), 2);
}

#[test]
fn pc4_second_starts_with_nystrom_and_restarts_on_reset() {
    let dt = 0.05;
    let mut pc4 = Pc4Second::new(1);
    let (mut q, mut qd) = ([1.0], [0.0]);
    let nystrom = |q0: f64, v0: f64, t: f64| {
        let (mut q, mut v) = ([q0], [v0]);
        Rk4Nystrom::new(1)
            .step(&Damped, t, dt, &mut q, &mut v, &[0.0], &[])
            .unwrap();
        (q[0], v[0])
    };
    for k in 0..4 {
        let t = k as f64 * dt;
        let want = nystrom(q[0], qd[0], t);
        pc4.step(&Damped, t, dt, &mut q, &mut qd, &[0.0], &[])
            .unwrap();
        assert_eq!((q[0], qd[0]) == want, k < 3, "step {k}");
    }
    pc4.reset();
    let want = nystrom(q[0], qd[0], 0.2);
    pc4.step(&Damped, 0.2, dt, &mut q, &mut qd, &[0.0], &[])
        .unwrap();
    assert_eq!((q[0], qd[0]), want);
}

#[test]
fn euler2_uses_the_new_velocity_for_the_position() {
    // One step from q = 1, qdot = 0: qdot1 = -dt, q1 = 1 + dt qdot1 = 1 - dt^2.
    let (mut q, mut qd) = ([1.0], [0.0]);
    Euler2::new(1)
        .step(&Damped, 0.0, 0.1, &mut q, &mut qd, &[0.0], &[])
        .unwrap();
    assert!((qd[0] + 0.1).abs() < 1e-15 && (q[0] - 0.99).abs() < 1e-15);
}

#[test]
fn steps_reject_bad_arguments() {
    let mut rk4 = Rk4::new(1);
    assert!(matches!(
        rk4.step(&Forced, 0.0, 0.1, &mut [1.0, 2.0], &[], &[]),
        Err(MpcError::Dimension { .. })
    ));
    assert!(rk4
        .step(&Forced, 0.0, 0.1, &mut [1.0], &[1.0], &[])
        .is_err());
    assert!(matches!(
        rk4.step(&Forced, 0.0, 0.0, &mut [1.0], &[], &[]),
        Err(MpcError::Setting { .. })
    ));
    assert!(Rk4::new(2)
        .step(&Forced, 0.0, 0.1, &mut [1.0], &[], &[])
        .is_err());
    let mut e2 = Euler2::new(1);
    assert!(e2
        .step(&Damped, 0.0, 0.1, &mut [1.0], &mut [0.0, 1.0], &[0.0], &[])
        .is_err());
    assert!(e2
        .step(&Damped, 0.0, f64::NAN, &mut [1.0], &mut [0.0], &[0.0], &[])
        .is_err());
}

#[test]
fn kinds_parse_serialise_and_dispatch() {
    for (s, kind) in [
        ("euler", IntegratorKind::Euler),
        ("RK4", IntegratorKind::Rk4),
        ("pc4", IntegratorKind::Pc4),
    ] {
        assert_eq!(s.parse::<IntegratorKind>().unwrap(), kind);
        let json = serde_json::to_string(&kind).unwrap();
        assert_eq!(json, format!("\"{}\"", s.to_ascii_lowercase()));
        assert_eq!(kind.build(1).order(), kind.order());
        assert_eq!(kind.build_second_order(1).order(), kind.order());
    }
    assert!("rk45".parse::<IntegratorKind>().is_err());
    // The enum gives bit-identical results to the concrete type.
    let (mut a, mut b) = ([1.0], [1.0]);
    let mut any = IntegratorKind::Pc4.build(1);
    let mut pc4 = Pc4::new(1);
    for k in 0..10 {
        let t = k as f64 * 0.1;
        any.step(&Forced, t, 0.1, &mut a, &[], &[]).unwrap();
        pc4.step(&Forced, t, 0.1, &mut b, &[], &[]).unwrap();
    }
    assert_eq!(a, b);
}
