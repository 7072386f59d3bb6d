//! One nonlinear MPC step against the horizon on the two QP paths of
//! `NonlinearMpc` (issue 15): `QpPath::Condensed` (one perturbed trajectory
//! per control, the sensitivity matrix, least squares or the dense QP) and
//! `QpPath::Stagewise` (stage Jacobians by perturbed one-step simulations,
//! the Riccati interior point).
//!
//! `cargo bench -p recede --bench nonlinear_horizon`
//!
//! The damped pendulum `th'' = -sin th - 0.1 th' + u`, y = x, Ts = 0.05,
//! RK4, pulses, l = m, Q = diag(10, 1), R = 0.1, one linearisation per step
//! (the real-time iteration), sequential; from rest at the bottom towards
//! th = 1 rad. Two cases: unconstrained, and with `|u| <= 1.2` (the QP).
//! The controller first runs 20 closed-loop steps (so the plan is warm),
//! then each bench iteration is one control step at the state reached (the
//! plan shifts, the state stays). The condensed path is run up to l = 640
//! unconstrained and l = 160 constrained (at 640 its build and dense QP of
//! 640 controls would dominate the bench's run time; not measured). `NLH_L=160` runs one horizon only.
//!
//! Measured at commit 5ae856b (criterion mean; the shared 2-core machine at
//! load 5.2 before and 3.5 after the run; an earlier run of the same code
//! at load 4.8 differed by up to 40 %, e.g. 2.12 against 3.02 ms for the
//! unconstrained condensed l = 160):
//!
//! | l | unconstrained: condensed / stagewise | input limits: condensed / stagewise |
//! |---|---|---|
//! | 40 | 84 us / 66 us | 293 us / 86 us |
//! | 160 | 3.02 ms / 0.38 ms | 14.7 ms / 0.44 ms |
//! | 640 | 99.7 ms / 1.17 ms | (not run) / 2.27 ms |
//!
//! Multiple shooting (`Shooting::Multiple`, group
//! `nonlinear-horizon/cart-multiple-shooting`): the inverted pendulum on a
//! cart (Table A.1 parameters) upright, Ts = 0.05, RK4, l = m,
//! Q = diag(1, 0.1, 10, 0.1), R = 0.01, |u| <= 20, Gauss-Newton up to 30
//! linearisations; 20 closed-loop steps from 0.1 rad, then each bench
//! iteration is one control step at the state reached (single shooting
//! does not converge on this plant at these horizons: not benched).
//! Measured at commit db93066 (criterion mean [range], load 0.2 to 1.6):
//! l = 160: 4.12 ms [3.85, 4.53]; l = 640: 22.1 ms [17.5, 26.5]. (Each
//! iteration re-solves at the same state from a plan shifted once more, so
//! a step here may take more linearisations than in the closed loop, where
//! the test of the cart at l = 400 measures one per step after the fourth.)
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed bench

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use recede::integrate::IntegratorKind;
use recede::linear::{Constraints, QpPath, Weights};
use recede::nonlinear::{
    Hessian, Iterations, NonlinearMpc, NonlinearMpcSettings, Parallelism, Shooting,
};
use recede::{Controller, Dynamics};
use std::hint::black_box;
use std::time::Duration;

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

fn settings(l: usize, path: QpPath, constrained: bool) -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: 0.05,
        horizon: l,
        control_horizon: l,
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1])),
        integrator: IntegratorKind::Rk4,
        parallel: Parallelism::Sequential,
        qp_path: path,
        constraints: constrained.then(|| Constraints {
            u_min: vec![-1.2],
            u_max: vec![1.2],
            ..Default::default()
        }),
        ..Default::default()
    }
}

/// The controller after 20 closed-loop steps and the state reached.
fn warm(l: usize, path: QpPath, constrained: bool) -> (NonlinearMpc<Swing>, [f64; 2]) {
    let mut c = NonlinearMpc::new(Swing, settings(l, path, constrained)).unwrap();
    let mut x = [0.0, 0.0];
    for k in 0..20 {
        let u = c.control(0.05 * k as f64, &x, &[1.0, 0.0], &[]).unwrap().u[0];
        for _ in 0..10 {
            let h = 0.005;
            x = [x[0] + h * x[1], x[1] + h * (-x[0].sin() - 0.1 * x[1] + u)];
        }
    }
    (c, x)
}

/// The inverted pendulum on a cart (the equations of
/// `recede_plants::pendulum`, Table A.1), upright at theta = 0.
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
        let (a11, a12, a22) = (big_m + m, m * l * c, 4.0 / 3.0 * m * l * l);
        let r1 = u[0] - b * x[1] + m * l * x[3] * x[3] * s;
        let r2 = m * g * l * s - h * x[3];
        let det = a11 * a22 - a12 * a12;
        dx[0] = x[1];
        dx[1] = (a22 * r1 - a12 * r2) / det;
        dx[2] = x[3];
        dx[3] = (a11 * r2 - a12 * r1) / det;
    }
}

/// The multiple-shooting controller of the cart after 20 closed-loop steps
/// (plant: RK4 at Ts/10) and the state reached.
fn warm_cart(l: usize) -> (NonlinearMpc<Cart>, [f64; 4]) {
    let s = NonlinearMpcSettings {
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
        shooting: Shooting::Multiple,
        ..Default::default()
    };
    let mut c = NonlinearMpc::new(Cart, s).unwrap();
    let mut x = [0.0, 0.0, 0.1, 0.0];
    let f = |x: &[f64; 4], u: f64| {
        let mut d = [0.0; 4];
        Cart.rhs(0.0, x, &[u], &[], &mut d);
        d
    };
    for k in 0..20 {
        let u = c.control(0.05 * k as f64, &x, &[0.0; 4], &[]).unwrap().u[0];
        let h = 0.005;
        for _ in 0..10 {
            let k1 = f(&x, u);
            let k2 = f(&std::array::from_fn(|i| x[i] + 0.5 * h * k1[i]), u);
            let k3 = f(&std::array::from_fn(|i| x[i] + 0.5 * h * k2[i]), u);
            let k4 = f(&std::array::from_fn(|i| x[i] + h * k3[i]), u);
            x = std::array::from_fn(|i| {
                x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            });
        }
    }
    (c, x)
}

fn bench(cr: &mut Criterion) {
    let only: Option<usize> = std::env::var("NLH_L").ok().and_then(|s| s.parse().ok());
    for (case, constrained, condensed_max) in
        [("unconstrained", false, 640), ("input-limits", true, 160)]
    {
        let mut g = cr.benchmark_group(format!("nonlinear-horizon/{case}"));
        g.sample_size(10)
            .warm_up_time(Duration::from_millis(500))
            .measurement_time(Duration::from_secs(3));
        for l in [40usize, 160, 640] {
            if only.is_some_and(|o| o != l) {
                continue;
            }
            for (name, path) in [
                ("condensed", QpPath::Condensed),
                ("stagewise", QpPath::Stagewise),
            ] {
                if path == QpPath::Condensed && l > condensed_max {
                    continue;
                }
                let (mut c, x) = warm(l, path, constrained);
                g.bench_with_input(BenchmarkId::new(name, l), &l, |b, _| {
                    b.iter(|| {
                        let out = c.control(1.0, black_box(&x), &[1.0, 0.0], &[]).unwrap();
                        black_box(out.u[0])
                    })
                });
            }
        }
        g.finish();
    }
    let mut g = cr.benchmark_group("nonlinear-horizon/cart-multiple-shooting");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_secs(3));
    for l in [160usize, 640] {
        if only.is_some_and(|o| o != l) {
            continue;
        }
        let (mut c, x) = warm_cart(l);
        g.bench_with_input(BenchmarkId::new("stagewise", l), &l, |b, _| {
            b.iter(|| {
                let out = c.control(1.0, black_box(&x), &[0.0; 4], &[]).unwrap();
                black_box(out.u[0])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
