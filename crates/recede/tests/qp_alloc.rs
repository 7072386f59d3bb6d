//! A solve of the built-in QP solver does not allocate: a counting global
//! allocator around `update_linear`, `update_bounds`, `update_least_squares`
//! and `solve`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

mod common;

use recede::qp::{DenseSettings, DenseSolver, QpSolver};

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn update_and_solve_do_not_allocate() {
    // one test in this binary, so no other thread allocates meanwhile
    let mut total_iters = 0;
    for seed in 0..50u64 {
        let mut r = common::rng(seed);
        let shape = [common::Shape::Generic, common::Shape::Degenerate][seed as usize % 2];
        let p = common::feasible(&mut r, 12, 20, 100.0, shape);
        let q = common::feasible(&mut r, 12, 20, 100.0, shape);
        let mut infeasible = p.clone();
        common::make_infeasible(&mut r, &mut infeasible, seed as usize);
        let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
        let (f2, lb, ub, bl, bu) = (
            q.f.as_slice().to_vec(),
            q.lb.as_slice().to_vec(),
            q.ub.as_slice().to_vec(),
            q.bl.as_slice().to_vec(),
            q.bu.as_slice().to_vec(),
        );
        let mut cold = DenseSolver::new(
            &p,
            DenseSettings {
                warm_start: false,
                ..Default::default()
            },
        )
        .expect("valid");
        let mut inf = DenseSolver::new(&infeasible, DenseSettings::default()).expect("valid");
        // A least-squares solver (H = M'M with M = L' of the Cholesky factor)
        // updated in place to q's matrices through update_least_squares.
        let mp = p.h.clone().cholesky().expect("spd").l().transpose();
        let mq = q.h.clone().cholesky().expect("spd").l().transpose();
        let mut ls =
            DenseSolver::from_least_squares(&p, &mp, DenseSettings::default()).expect("valid");
        total_iters += ls.solve().iterations;
        let before = counting_alloc::this_thread();
        // The validators build their messages only on failure.
        recede::check::bounds("lb/ub", &lb, &ub).expect("ok");
        recede::check::bounds_of_len("bl/bu", &bl, &bu, bl.len()).expect("ok");
        recede::check::len("f", &f2, f2.len()).expect("ok");
        recede::check::finite("f", &f2).expect("ok");
        ls.update_least_squares(&mq, &q.h, &q.a).expect("ok");
        ls.update_linear(&f2).expect("ok");
        ls.update_bounds(&lb, &ub, &bl, &bu).expect("ok");
        total_iters += ls.solve().iterations;
        total_iters += s.solve().iterations;
        s.update_linear(&f2).expect("ok");
        s.update_bounds(&lb, &ub, &bl, &bu).expect("ok");
        total_iters += s.solve().iterations;
        total_iters += s.solve().iterations;
        total_iters += cold.solve().iterations;
        let st = inf.solve().status;
        let after = counting_alloc::this_thread();
        assert_eq!(
            after - before,
            0,
            "seed {seed}: allocations during update/solve"
        );
        assert_eq!(st, recede::qp::QpStatus::Infeasible);
    }
    assert!(total_iters > 0);
}
