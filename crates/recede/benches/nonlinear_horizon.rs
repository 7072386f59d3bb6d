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
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed bench

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use recede::integrate::IntegratorKind;
use recede::linear::{Constraints, QpPath, Weights};
use recede::nonlinear::{NonlinearMpc, NonlinearMpcSettings, Parallelism};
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
}

criterion_group!(benches, bench);
criterion_main!(benches);
