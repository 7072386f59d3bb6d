//! A control step of `LinearMpc` does not allocate, with or without a basis,
//! unconstrained or constrained: a counting global allocator around
//! `control` (the controller and its QP allocate at construction only).
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a panic is a test failure
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use nalgebra::DMatrix;
use recede::basis::{BasisKind, BasisSpec};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, Weights};
use recede::{Controller, LinearModel};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

/// The pendulum of A.17 (Table A.1), ZOH at 0.1 s.
fn pendulum() -> LinearModel {
    let (big_m, m, l, g, b, h) = (1.0, 0.5, 4.0, 32.14, 1.0, 0.01);
    let den = 4.0 * big_m + m;
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.0, 1.0, 0.0, 0.0,
        0.0, -4.0 * b / den, -3.0 * m * g / den, 3.0 * h / (l * den),
        0.0, 0.0, 0.0, 1.0,
        0.0, 3.0 * b / (l * den), 3.0 * g * (big_m + m) / (l * den), -3.0 * h * (big_m + m) / (m * l * l * den),
    ]);
    let bm = DMatrix::from_column_slice(4, 1, &[0.0, 4.0 / den, 0.0, -3.0 / (l * den)]);
    LinearModel::continuous(a, bm, DMatrix::identity(4, 4), DMatrix::zeros(4, 1))
        .unwrap()
        .zoh(0.1)
        .unwrap()
}

#[test]
fn control_steps_do_not_allocate() {
    // one test in this binary, so no other thread allocates meanwhile
    let model = pendulum();
    let inf = f64::INFINITY;
    let limits = Constraints {
        u_min: vec![-80.0],
        u_max: vec![80.0],
        y_min: vec![-6.0, -inf, -inf, -inf],
        y_max: vec![6.0, inf, inf, inf],
        ..Default::default()
    };
    let mut cases = Vec::new();
    for basis in [None, Some(BasisSpec::new(BasisKind::Legendre, 10))] {
        for constraints in [None, Some(limits.clone())] {
            let mut s = LinearMpcSettings::new(
                40,
                Weights::diagonal(&[1.0; 4], &[1.0]).with_move_penalty(&[0.1]),
            );
            s.basis = basis.clone();
            s.constraints = constraints;
            cases.push((
                format!(
                    "basis {} constrained {}",
                    basis.is_some(),
                    s.constraints.is_some()
                ),
                s,
            ));
        }
    }
    for (name, s) in cases {
        let mut mpc = LinearMpc::new(model.clone(), s).unwrap();
        let mut x = [0.0, 0.0, 0.5, 0.0];
        let reference = [0.0; 4];
        let before = counting_alloc::this_thread();
        for _ in 0..30 {
            let u = mpc.control(0.0, &x, &reference, &[]).unwrap().u[0];
            // x <- A x + B u on the linear model.
            let (a, b) = (&model.a, &model.b);
            let mut next = [0.0; 4];
            for (i, n) in next.iter_mut().enumerate() {
                *n = (0..4).map(|j| a[(i, j)] * x[j]).sum::<f64>() + b[(i, 0)] * u;
            }
            x = next;
        }
        let after = counting_alloc::this_thread();
        assert_eq!(
            after - before,
            0,
            "{name}: {} allocations in 30 control steps",
            after - before
        );
    }
}
