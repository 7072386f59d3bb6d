//! A control step of `NonlinearMpc` on the stagewise QP path does not
//! allocate: unconstrained and constrained (input, move and soft output
//! limits), forward and central differences, Gauss-Newton iterations, a
//! move penalty with move blocking, a state-dependent disturbance preview,
//! a bound schedule, multiple shooting (a real-time iteration and
//! Gauss-Newton iterations with the line search on the defect penalty),
//! counted by a global allocator.
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use recede::integrate::IntegratorKind;
use recede::linear::{BoundSchedule, Constraints, QpPath, SoftPenalty, Weights};
use recede::nonlinear::{
    Hessian, Iterations, NonlinearMpc, NonlinearMpcSettings, Parallelism, Sensitivity, Shooting,
};
use recede::{Controller, Dynamics};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// A damped pendulum with a disturbance input and a nonlinear output
/// (`y = [sin th, th']`, so the output Jacobians change every stage).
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
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        y[0] = x[0].sin();
        y[1] = x[1];
    }
}

#[test]
fn stagewise_control_steps_do_not_allocate() {
    // one test in this binary, so no other thread allocates meanwhile
    let before = counting_alloc::this_thread();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(counting_alloc::this_thread() > before && probe.len() == 16);
    let base = NonlinearMpcSettings {
        dt: 0.1,
        horizon: 60,
        control_horizon: 60,
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1]).with_move_penalty(&[0.5])),
        integrator: IntegratorKind::Rk4,
        parallel: Parallelism::Sequential,
        qp_path: QpPath::Stagewise,
        ..Default::default()
    };
    let limits = Constraints {
        u_min: vec![-0.8],
        u_max: vec![0.8],
        du_min: vec![-0.5],
        du_max: vec![0.5],
        y_min: vec![f64::NEG_INFINITY, -1.5],
        y_max: vec![f64::INFINITY, 1.5],
        soft_outputs: Some(SoftPenalty::default()),
        ..Default::default()
    };
    let variants = [
        base.clone(),
        NonlinearMpcSettings {
            constraints: Some(limits.clone()),
            ..base.clone()
        },
        NonlinearMpcSettings {
            constraints: Some(limits.clone()),
            iterations: Iterations {
                max_iterations: 4,
                step_tolerance: 0.0,
                hessian: Hessian::GaussNewton,
                ..Iterations::default()
            },
            sensitivity: Sensitivity::Central,
            ..base.clone()
        },
        NonlinearMpcSettings {
            control_horizon: 20,
            applied: 2,
            substeps: 3,
            integrator: IntegratorKind::Radau2,
            constraints: Some(limits.clone()),
            ..base.clone()
        },
        NonlinearMpcSettings {
            shooting: Shooting::Multiple,
            ..base.clone()
        },
        NonlinearMpcSettings {
            constraints: Some(limits.clone()),
            iterations: Iterations {
                max_iterations: 4,
                step_tolerance: 0.0,
                hessian: Hessian::GaussNewton,
                ..Iterations::default()
            },
            shooting: Shooting::Multiple,
            ..base.clone()
        },
        NonlinearMpcSettings {
            control_horizon: 20,
            applied: 2,
            constraints: Some(limits),
            iterations: Iterations {
                max_iterations: 3,
                hessian: Hessian::GaussNewton,
                ..Iterations::default()
            },
            shooting: Shooting::Multiple,
            ..base
        },
    ];
    let preview = |_t: f64, x: &[f64], v: &mut [f64]| v[0] = 0.05 * x[1];
    for (i, s) in variants.into_iter().enumerate() {
        let (l, m) = (s.horizon, s.control_horizon);
        let constrained = s.constraints.is_some();
        let mut c = NonlinearMpc::with_preview(Swing, preview, s).expect("valid settings");
        assert_eq!(c.qp_path(), QpPath::Stagewise);
        let mut sched = BoundSchedule::unbounded(l, m, 1, 2);
        let mut x = [3.0, 0.0];
        // The first step warms everything up that is lazily sized (none expected).
        c.control(0.0, &x, &[0.0, 0.0], &[]).expect("control");
        let before = counting_alloc::this_thread();
        for k in 1..8 {
            if constrained {
                sched.u_max.fill(0.7 + 0.01 * k as f64);
                c.set_bounds(&sched).expect("schedule");
            }
            let u = c
                .control(0.1 * k as f64, &x, &[0.0, 0.0], &[])
                .expect("control")
                .u[0];
            x = [x[0] + 0.1 * x[1], x[1] + 0.1 * (-x[0].sin() + u)];
        }
        c.clear_bounds();
        let n = counting_alloc::this_thread() - before;
        assert_eq!(n, 0, "variant {i}: {n} allocations in 7 control steps");
    }
}
