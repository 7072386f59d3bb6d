//! A control step of `LinearMpc` does not allocate: unconstrained, constrained
//! (input, rate and output limits), with soft outputs on an infeasible start,
//! with pre-stabilised predictions, and with a basis of the control history
//! (alone and combined with the others). A counting global allocator around
//! `Controller::control` after construction.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use nalgebra::{dmatrix, DMatrix};
use recede::basis::{BasisKind, BasisSpec};
use recede::linear::{
    BoundSchedule, Constraints, LinearMpc, LinearMpcSettings, PerStepChannels, SoftPenalty, Weights,
};
use recede::{Controller, LinearModel};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// An unstable two-state plant (discrete, Ts = 0.1) with both states measured.
fn model() -> LinearModel {
    LinearModel::discrete(
        dmatrix![1.1, 0.1; 0.0, 1.0],
        dmatrix![0.005; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap()
}

fn settings(
    constraints: Option<Constraints>,
    prestabilize: bool,
    basis: bool,
) -> LinearMpcSettings {
    let mut s = LinearMpcSettings::new(
        20,
        Weights::diagonal(&[1.0, 0.1], &[0.1]).with_move_penalty(&[0.01]),
    );
    s.control_horizon = 10;
    s.constraints = constraints;
    s.prestabilize = prestabilize.then(|| dmatrix![2.0, 2.5]);
    s.basis = basis.then(|| BasisSpec::new(BasisKind::Legendre, 4));
    s
}

fn limits(soft: bool) -> Constraints {
    Constraints {
        u_min: vec![-3.0],
        u_max: vec![3.0],
        du_min: vec![-1.0],
        du_max: vec![1.0],
        y_min: vec![-1.0, f64::NEG_INFINITY],
        y_max: vec![1.0, f64::INFINITY],
        soft_outputs: soft.then(SoftPenalty::default),
        ..Default::default()
    }
}

/// Allocations during 60 closed-loop steps of `mpc` from `x0`.
fn allocations_in_loop(mpc: &mut LinearMpc, x0: [f64; 2]) -> usize {
    let m = model();
    let mut x = x0;
    let r = vec![0.0; 2 * 20];
    let before = counting_alloc::this_thread();
    for k in 0..60 {
        let u = mpc.control(k as f64 * 0.1, &x, &r, &[]).unwrap().u[0];
        x = [
            m.a[(0, 0)] * x[0] + m.a[(0, 1)] * x[1] + m.b[0] * u,
            m.a[(1, 0)] * x[0] + m.a[(1, 1)] * x[1] + m.b[1] * u,
        ];
    }
    counting_alloc::this_thread() - before
}

#[test]
fn control_steps_do_not_allocate() {
    // The counter sees this thread's allocations.
    let before = counting_alloc::this_thread();
    let probe = std::hint::black_box(vec![1u8; 16]);
    assert!(counting_alloc::this_thread() > before && probe.len() == 16);
    let cases: [(&str, Option<Constraints>, bool, [f64; 2]); 5] = [
        ("unconstrained", None, false, [0.8, 0.0]),
        ("unconstrained, pre-stabilised", None, true, [0.8, 0.0]),
        ("constrained", Some(limits(false)), false, [0.8, 0.0]),
        (
            "constrained, pre-stabilised",
            Some(limits(false)),
            true,
            [0.8, 0.0],
        ),
        // Starts outside |y0| <= 1: the hard QP is infeasible, the soft one runs.
        (
            "soft outputs from outside the limits",
            Some(limits(true)),
            false,
            [1.5, 0.5],
        ),
    ];
    // Every case without and with a 4-coefficient Legendre basis (the basis
    // adds the projected warm start and the expansion U = Phi_b c).
    for basis in [false, true] {
        for (name, c, pre, x0) in cases.clone() {
            let mut mpc = LinearMpc::new(model(), settings(c, pre, basis)).unwrap();
            assert_eq!(mpc.basis().is_some(), basis);
            let n = allocations_in_loop(&mut mpc, x0);
            assert_eq!(
                n, 0,
                "{name}, basis {basis}: {n} allocation(s) in 60 control steps"
            );
        }
    }
}

#[test]
fn steps_with_a_bound_schedule_do_not_allocate() {
    // A schedule refilled in place and set before every step (output 0's
    // upper limit a ramp that moves along the horizon, per-step move
    // limits), hard and soft, without and with a basis.
    for (soft, basis) in [(false, false), (true, false), (false, true)] {
        let mut c = limits(soft);
        c.per_step = PerStepChannels {
            u: vec![0],
            du: vec![0],
            y: vec![0],
        };
        let mut mpc = LinearMpc::new(model(), settings(Some(c), false, basis)).unwrap();
        let mut b = BoundSchedule::unbounded(20, 10, 1, 2);
        let m = model();
        let mut x = [0.8, 0.0];
        let r = vec![0.0; 2 * 20];
        let before = counting_alloc::this_thread();
        for t in 0..60 {
            for k in 0..20 {
                b.y_max[2 * k] = if k + t % 10 > 12 { 0.5 } else { 1.0 };
                b.y_min[2 * k] = -1.0;
            }
            for k in 0..10 {
                b.u_min[k] = -3.0;
                b.u_max[k] = 3.0 - 0.1 * k as f64;
                b.du_min[k] = -1.0;
                b.du_max[k] = 1.0 - 0.02 * (t % 5) as f64;
            }
            mpc.set_bounds(&b).unwrap();
            let u = mpc.control(t as f64 * 0.1, &x, &r, &[]).unwrap().u[0];
            x = [
                m.a[(0, 0)] * x[0] + m.a[(0, 1)] * x[1] + m.b[0] * u,
                m.a[(1, 0)] * x[0] + m.a[(1, 1)] * x[1] + m.b[1] * u,
            ];
        }
        let n = counting_alloc::this_thread() - before;
        assert_eq!(
            n, 0,
            "soft {soft}, basis {basis}: {n} allocation(s) in 60 steps"
        );
    }
}
