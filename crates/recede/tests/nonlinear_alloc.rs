//! A control step of `NonlinearMpc` (sequential lanes) does not allocate:
//! unconstrained and constrained, pulses and basis, central differences and
//! Gauss-Newton iterations, counted by a global allocator.
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use recede::basis::{BasisKind, BasisSpec};
use recede::integrate::IntegratorKind;
use recede::linear::{Constraints, Weights};
use recede::nonlinear::{Iterations, NonlinearMpc, NonlinearMpcSettings, Parallelism, Sensitivity};
use recede::{Controller, Dynamics};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// A cart-pendulum-like model with a disturbance input.
struct Swing;

impl Dynamics for Swing {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn nv(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = -x[0].sin() - 0.1 * x[1] + u[0] + v[0];
    }
}

#[test]
fn control_steps_do_not_allocate() {
    // one test in this binary, so no other thread allocates meanwhile
    let base = NonlinearMpcSettings {
        dt: 0.2,
        horizon: 12,
        control_horizon: 12,
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1]).with_move_penalty(&[0.5])),
        angle_outputs: vec![0],
        parallel: Parallelism::Sequential,
        ..Default::default()
    };
    let limits = Constraints {
        u_min: vec![-0.8],
        u_max: vec![0.8],
        du_min: vec![-0.5],
        du_max: vec![0.5],
        y_min: vec![f64::NEG_INFINITY, -1.5],
        y_max: vec![f64::INFINITY, 1.5],
        ..Default::default()
    };
    let variants = [
        base.clone(),
        NonlinearMpcSettings {
            constraints: Some(limits.clone()),
            ..base.clone()
        },
        // Gauss-Newton with the quasi-Newton curvature model through the QP.
        NonlinearMpcSettings {
            constraints: Some(limits.clone()),
            iterations: Iterations {
                max_iterations: 4,
                step_tolerance: 0.0,
                ..Iterations::default()
            },
            ..base.clone()
        },
        NonlinearMpcSettings {
            basis: Some(BasisSpec::new(BasisKind::Legendre, 4)),
            constraints: Some(limits),
            sensitivity: Sensitivity::Central,
            integrator: IntegratorKind::Rk4,
            ..base.clone()
        },
        NonlinearMpcSettings {
            iterations: Iterations {
                max_iterations: 4,
                step_tolerance: 0.0,
                ..Iterations::default()
            },
            substeps: 3,
            ..base
        },
    ];
    let preview = |_t: f64, x: &[f64], v: &mut [f64]| v[0] = 0.05 * x[1];
    for (i, s) in variants.into_iter().enumerate() {
        let mut c = NonlinearMpc::with_preview(Swing, preview, s).expect("valid settings");
        let mut x = [3.0, 0.0];
        // The first step warms everything up that is lazily sized (none expected).
        c.control(0.0, &x, &[0.0, 0.0], &[]).expect("control");
        let before = counting_alloc::this_thread();
        for k in 1..8 {
            let u = c
                .control(0.2 * k as f64, &x, &[0.0, 0.0], &[])
                .expect("control")
                .u[0];
            x = [x[0] + 0.2 * x[1], x[1] + 0.2 * (-x[0].sin() + u)];
        }
        let n = counting_alloc::this_thread() - before;
        assert_eq!(n, 0, "variant {i}: {n} allocations in 7 control steps");
    }
}
