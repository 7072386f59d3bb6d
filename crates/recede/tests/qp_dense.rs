//! Targeted tests of the built-in dense solver: warm start, bad input,
//! degenerate cases, soft constraints, backend selection.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod common;

use common::{feasible, rng, Shape};
use nalgebra::{dmatrix, dvector, DMatrix, DVector};
use recede::qp::dense::{ConstraintKind, Side};
use recede::qp::{
    kkt_residuals, make_solver, Backend, DenseSettings, DenseSolver, QpProblem, QpSolver, QpStatus,
    SoftRow, SoftenedProblem,
};
use recede::MpcError;

/// Worst KKT residual over many random problems, printed for the record
/// (`cargo test --test qp_dense -- --nocapture`).
#[test]
fn kkt_residual_magnitudes() {
    let mut worst = 0.0f64;
    for seed in 0..2000u64 {
        let mut r = rng(seed);
        let shape = [Shape::Generic, Shape::Degenerate, Shape::Vertex][seed as usize % 3];
        let p = feasible(
            &mut r,
            1 + seed as usize % 15,
            seed as usize % 23,
            1e4,
            shape,
        );
        let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
        assert_eq!(s.solve().status, QpStatus::Solved, "seed {seed}");
        worst = worst.max(kkt_residuals(&p, s.solution(), s.multipliers()).max());
    }
    eprintln!("worst relative KKT residual over 2000 problems (cond 1e4): {worst:e}");
    // exact method: round-off only (see qp_prop.rs)
    assert!(worst < 1e-8);
}

/// An MPC-like sequence: f drifts slowly, so the active set changes little.
fn drift_sequence(warm: bool) -> (usize, Vec<Vec<f64>>) {
    let mut r = rng(42);
    let (n, m) = (20, 30);
    let p = feasible(&mut r, n, m, 100.0, Shape::Generic);
    let settings = DenseSettings {
        warm_start: warm,
        ..Default::default()
    };
    let mut s = DenseSolver::new(&p, settings).expect("valid");
    let mut total = 0;
    let mut sols = Vec::new();
    for k in 0..100 {
        let t = k as f64 * 0.05;
        let f: Vec<f64> = (0..n)
            .map(|i| p.f[i] * (1.0 + 0.3 * (t + i as f64).sin()))
            .collect();
        s.update_linear(&f).expect("ok");
        let info = s.solve();
        assert_eq!(info.status, QpStatus::Solved);
        total += info.iterations;
        sols.push(s.solution().to_vec());
    }
    (total, sols)
}

#[test]
fn warm_start_lowers_iterations_on_a_drifting_sequence() {
    let (warm, ws) = drift_sequence(true);
    let (cold, cs) = drift_sequence(false);
    eprintln!("total iterations over 100 solves: warm {warm}, cold {cold}");
    assert!(warm < cold, "warm {warm} cold {cold}");
    for (a, b) in ws.iter().zip(&cs) {
        for (x, y) in a.iter().zip(b) {
            // the same unique solution, reached along different paths: round-off
            assert!((x - y).abs() < 1e-9 * (1.0 + x.abs()));
        }
    }
}

#[test]
fn reset_gives_a_cold_start() {
    let mut r = rng(7);
    let p = feasible(&mut r, 10, 15, 10.0, Shape::Generic);
    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    let cold = s.solve().iterations;
    assert_eq!(
        s.solve().iterations,
        0,
        "unchanged problem re-solves in 0 iterations"
    );
    s.reset();
    assert_eq!(s.solve().iterations, cold);
}

#[test]
fn update_matrices_refactorises_and_keeps_working() {
    let mut r = rng(3);
    let p = feasible(&mut r, 8, 10, 10.0, Shape::Generic);
    let q = feasible(&mut r, 8, 10, 10.0, Shape::Generic);
    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    s.solve();
    s.update_matrices(&q.h, &p.a).expect("pd");
    let pq = QpProblem {
        h: q.h.clone(),
        ..p.clone()
    };
    assert_eq!(s.solve().status, QpStatus::Solved);
    assert!(kkt_residuals(&pq, s.solution(), s.multipliers()).max() < 1e-9);
    // a non-PD H is refused and the solver keeps the old one
    let bad = -DMatrix::<f64>::identity(8, 8);
    assert!(matches!(
        s.update_matrices(&bad, &p.a),
        Err(MpcError::Weight { .. })
    ));
    assert_eq!(s.solve().status, QpStatus::Solved);
    assert!(kkt_residuals(&pq, s.solution(), s.multipliers()).max() < 1e-9);
}

fn small() -> QpProblem {
    let mut p = QpProblem::unconstrained(dmatrix![2.0, 0.0; 0.0, 1.0], dvector![-2.0, -5.0]);
    p.a = dmatrix![1.0, 1.0];
    p.bl = dvector![f64::NEG_INFINITY];
    p.bu = dvector![1.0];
    p
}

#[test]
fn bad_input_gives_typed_errors() {
    let p = small();
    let mut q = p.clone();
    q.f = dvector![1.0];
    assert!(matches!(
        DenseSolver::new(&q, DenseSettings::default()),
        Err(MpcError::Dimension { .. })
    ));
    let mut q = p.clone();
    q.h[(0, 1)] = f64::NAN;
    assert!(matches!(
        DenseSolver::new(&q, DenseSettings::default()),
        Err(MpcError::NonFinite { .. })
    ));
    let mut q = p.clone();
    q.lb[0] = 2.0;
    q.ub[0] = 1.0;
    assert!(matches!(
        DenseSolver::new(&q, DenseSettings::default()),
        Err(MpcError::Bounds { .. })
    ));
    let mut q = p.clone();
    q.h = dmatrix![1.0, 0.0; 0.0, 0.0];
    assert!(matches!(
        DenseSolver::new(&q, DenseSettings::default()),
        Err(MpcError::Weight { .. })
    ));
    let mut q = p.clone();
    q.h = dmatrix![1.0, 0.5; 0.0, 1.0];
    assert!(matches!(
        DenseSolver::new(&q, DenseSettings::default()),
        Err(MpcError::Weight { .. })
    ));
    let bad = DenseSettings {
        primal_tol: -1.0,
        ..Default::default()
    };
    assert!(matches!(
        DenseSolver::new(&p, bad),
        Err(MpcError::Setting { .. })
    ));

    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    assert!(matches!(
        s.update_linear(&[1.0]),
        Err(MpcError::Dimension { .. })
    ));
    assert!(matches!(
        s.update_linear(&[1.0, f64::NAN]),
        Err(MpcError::NonFinite { .. })
    ));
    let inf = f64::INFINITY;
    assert!(matches!(
        s.update_bounds(&[0.0, 0.0], &[1.0, -1.0], &[-inf], &[inf]),
        Err(MpcError::Bounds { .. })
    ));
    assert!(matches!(
        s.update_bounds(&[0.0, f64::NAN], &[1.0, 1.0], &[-inf], &[inf]),
        Err(MpcError::NonFinite { .. })
    ));
    assert!(matches!(
        s.update_bounds(&[0.0, 0.0], &[1.0, 1.0], &[], &[]),
        Err(MpcError::Dimension { .. })
    ));
    assert!(matches!(
        s.update_matrices(&DMatrix::identity(3, 3), &p.a),
        Err(MpcError::Dimension { .. })
    ));
    // still usable after the refused updates
    assert!(s.solve().status.is_solved());
}

#[test]
fn multipliers_follow_the_sign_convention() {
    let p = small();
    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    assert!(s.solve().status.is_solved());
    // row x1 + x2 <= 1 active: y_row > 0
    assert!(s.multipliers()[2] > 0.0);
    let mut q = p.clone();
    q.lb[1] = 10.0; // x2 >= 10: lower bound active, y < 0
    q.bu[0] = f64::INFINITY;
    let mut s = DenseSolver::new(&q, DenseSettings::default()).expect("valid");
    assert!(s.solve().status.is_solved());
    assert!(s.multipliers()[1] < 0.0);
    assert!(kkt_residuals(&q, s.solution(), s.multipliers()).max() < 1e-12);
}

#[test]
fn infeasibility_names_the_culprit() {
    // x >= 1 (bound) and x <= 0 (row)
    let mut p = QpProblem::unconstrained(dmatrix![1.0], dvector![0.0]);
    p.lb[0] = 1.0;
    p.a = dmatrix![1.0];
    p.bl = dvector![f64::NEG_INFINITY];
    p.bu = dvector![0.0];
    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    assert_eq!(s.solve().status, QpStatus::Infeasible);
    let info = s.infeasibility_info().expect("diagnostic");
    // x0 = 0 violates the bound first (by 1), which is added; then the row
    // (violated by 1 at x = 1) is dependent with no blocking multiplier
    assert_eq!(info.constraint.kind, ConstraintKind::Row);
    assert_eq!(info.constraint.side, Side::Upper);
    assert!((info.violation - 1.0).abs() < 1e-12);
}

#[test]
fn iteration_limit_is_a_status() {
    let mut r = rng(11);
    let p = feasible(&mut r, 10, 20, 10.0, Shape::Vertex);
    let settings = DenseSettings {
        max_iter: 1,
        ..Default::default()
    };
    let mut s = DenseSolver::new(&p, settings).expect("valid");
    assert_eq!(s.solve().status, QpStatus::MaxIterations);
}

#[test]
fn duplicate_rows_and_more_active_than_variables() {
    // x in R^2, minimise |x - (3,3)|^2 with x1 <= 1 given four times (two as
    // scaled copies), x2 <= 1 twice, x1 + x2 <= 2 (active at the same vertex)
    let mut p = QpProblem::unconstrained(DMatrix::identity(2, 2), dvector![-3.0, -3.0]);
    p.a = dmatrix![1.0, 0.0; 2.0, 0.0; 1.0, 0.0; 0.0, 1.0; 0.0, 3.0; 1.0, 1.0; 0.5, 0.0];
    p.bl = DVector::from_element(7, f64::NEG_INFINITY);
    p.bu = dvector![1.0, 2.0, 1.0, 1.0, 3.0, 2.0, 0.5];
    p.ub = dvector![1.0, 1.0];
    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    assert!(s.solve().status.is_solved());
    assert!((s.solution()[0] - 1.0).abs() < 1e-12 && (s.solution()[1] - 1.0).abs() < 1e-12);
    assert!(kkt_residuals(&p, s.solution(), s.multipliers()).max() < 1e-12);
    assert!(s.active_set().count() <= 2);
}

#[test]
fn soft_rows_make_an_infeasible_problem_feasible() {
    let mut r = rng(5);
    let mut p = feasible(&mut r, 6, 8, 10.0, Shape::Generic);
    common::make_infeasible(&mut r, &mut p, 0);
    let m = p.m();
    let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
    assert_eq!(s.solve().status, QpStatus::Infeasible);
    let soft = [
        SoftRow {
            row: m - 2,
            l1: 100.0,
            quadratic: 1.0,
        },
        SoftRow {
            row: m - 1,
            l1: 100.0,
            quadratic: 1.0,
        },
    ];
    let sp = SoftenedProblem::new(&p, &soft).expect("valid");
    let mut s = DenseSolver::new(sp.problem(), DenseSettings::default()).expect("pd");
    assert_eq!(s.solve().status, QpStatus::Solved);
    assert!(kkt_residuals(sp.problem(), s.solution(), s.multipliers()).max() < 1e-9);
    let mut x = vec![0.0; 6];
    let mut relax = vec![0.0; 2];
    sp.extract(s.solution(), &mut x, &mut relax);
    assert!(
        relax.iter().sum::<f64>() > 0.05,
        "the contradiction (gap >= 0.1) is relaxed: {relax:?}"
    );
}

#[test]
fn exact_penalty_reproduces_the_hard_solution() {
    for seed in 0..200u64 {
        let mut r = rng(seed);
        let (n, m) = (6, 9);
        let p = feasible(&mut r, n, m, 100.0, Shape::Generic);
        let mut hard = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
        assert!(hard.solve().status.is_solved());
        let ymax = hard
            .multipliers()
            .iter()
            .fold(0.0f64, |a, v| a.max(v.abs()));
        // rho > |y*| makes the L1 penalty exact
        let soft: Vec<SoftRow> = (0..m)
            .step_by(2)
            .map(|row| SoftRow {
                row,
                l1: 2.0 * ymax + 1.0,
                quadratic: 0.1,
            })
            .collect();
        let mut sp = SoftenedProblem::new(&p, &soft).expect("valid");
        let mut s = DenseSolver::new(sp.problem(), DenseSettings::default()).expect("pd");
        // exercise the in-place update path too
        sp.update_linear(p.f.as_slice()).expect("ok");
        sp.apply(&mut s).expect("ok");
        assert!(s.solve().status.is_solved());
        let mut x = vec![0.0; n];
        let mut relax = vec![0.0; soft.len()];
        sp.extract(s.solution(), &mut x, &mut relax);
        for (a, b) in x.iter().zip(hard.solution()) {
            // both exact active-set solutions of the same QP: round-off
            assert!(
                (a - b).abs() < 1e-9 * (1.0 + b.abs()),
                "seed {seed}: {a} vs {b}"
            );
        }
        assert!(relax.iter().all(|&v| v < 1e-12));
        let mut y = vec![0.0; n + m];
        sp.hard_multipliers(s.multipliers(), &mut y);
        for (a, b) in y.iter().zip(hard.multipliers()) {
            assert!(
                (a - b).abs() < 1e-7 * (1.0 + b.abs()),
                "seed {seed}: y {a} vs {b}"
            );
        }
    }
}

#[test]
fn make_solver_builds_the_compiled_backends() {
    let p = small();
    let mut s = make_solver(Backend::Builtin, &p).expect("builtin");
    assert_eq!(s.name(), "builtin");
    assert!(s.solve().status.is_solved());
    // x = (-2/3, 5/3), y_row = 10/3 (by hand from the KKT system)
    let want = [-2.0 / 3.0, 5.0 / 3.0];
    for (x, y) in s.solution().iter().zip(want) {
        assert!((x - y).abs() < 1e-14);
    }
    for b in [Backend::Clarabel, Backend::Osqp] {
        match make_solver(b, &p) {
            Ok(mut s) => {
                assert!(b.is_available());
                assert!(s.solve().status.is_solved());
                // both backends run to ~1e-9 tolerances here (see their settings)
                for (x, y) in s.solution().iter().zip(want) {
                    assert!((x - y).abs() < 1e-6, "{b}: {x} vs {y}");
                }
            }
            Err(e) => {
                assert!(!b.is_available());
                assert!(matches!(e, MpcError::Setting { .. }));
            }
        }
    }
}

#[test]
fn least_squares_factor_gives_the_same_solution_and_checks_h() {
    use rand::Rng;
    for seed in 0..40u64 {
        let mut r = rng(seed);
        let n = 2 + (seed as usize % 9);
        // A least-squares cost: H = M'M with M tall and full rank.
        let m = DMatrix::from_fn(n + 3, n, |_, _| r.random_range(-1.0..1.0));
        let mut p = feasible(&mut r, n, 2 * n, 10.0, Shape::Generic);
        p.h = m.transpose() * &m;
        let mut a = DenseSolver::new(&p, DenseSettings::default()).unwrap();
        let mut b = DenseSolver::from_least_squares(&p, &m, DenseSettings::default()).unwrap();
        let (ia, ib) = (a.solve(), b.solve());
        assert_eq!(ia.status, ib.status, "seed {seed}");
        if ia.status.is_solved() {
            // Both solve the same strictly convex QP; the factors differ only
            // by round-off (cond(M)^2 = cond(H) <~ 1e4 here), so 1e-8.
            for (x, y) in a.solution().iter().zip(b.solution()) {
                assert!(
                    (x - y).abs() <= 1e-8 * (1.0 + x.abs()),
                    "seed {seed}: {x} vs {y}"
                );
            }
            let k = kkt_residuals(&p, b.solution(), b.multipliers());
            assert!(k.max() < 1e-9, "seed {seed}: {k:?}");
        }
    }
    // H that is not M'M, a short M and a rank-deficient M are errors.
    let p = small();
    let n = p.n();
    let wrong = DMatrix::identity(n + 1, n) * 3.0;
    assert!(matches!(
        DenseSolver::from_least_squares(&p, &wrong, DenseSettings::default()),
        Err(MpcError::Weight { .. })
    ));
    let short = DMatrix::zeros(n - 1, n);
    assert!(matches!(
        DenseSolver::from_least_squares(&p, &short, DenseSettings::default()),
        Err(MpcError::Dimension { .. })
    ));
    let mut flat = DMatrix::zeros(n + 2, n);
    flat[(0, 0)] = 1.0;
    let mut q = p.clone();
    q.h = flat.transpose() * &flat;
    assert!(DenseSolver::from_least_squares(&q, &flat, DenseSettings::default()).is_err());
}

/// `M = U diag(s) V'` with `s` log-spaced from 1 down to `1 / cond`.
fn ill_conditioned_m(
    r: &mut rand_chacha::ChaCha8Rng,
    rows: usize,
    n: usize,
    cond: f64,
) -> DMatrix<f64> {
    use rand::Rng;
    let u = DMatrix::from_fn(rows, n, |_, _| r.random_range(-1.0..1.0))
        .qr()
        .q();
    let v = DMatrix::from_fn(n, n, |_, _| r.random_range(-1.0..1.0))
        .qr()
        .q();
    let s = DVector::from_fn(n, |i, _| cond.powf(-(i as f64) / (n - 1) as f64));
    u * DMatrix::from_diagonal(&s) * v.transpose()
}

#[test]
fn update_least_squares_solves_where_cholesky_of_the_formed_h_fails() {
    use rand::Rng;
    let (n, rows) = (8, 14);
    let cond_m = 2e8;
    let (mut worst, mut cholesky_failed) = (0.0f64, 0);
    for seed in 0..20u64 {
        let mut r = rng(100 + seed);
        // Built from a well-conditioned M0, then updated to M1 with
        // cond(M1) = 2e8, cond(H1) = cond(M1)^2 = 4e16.
        let m0 = DMatrix::from_fn(rows, n, |i, j| {
            r.random_range(-1.0..1.0) + (i == j) as u8 as f64
        });
        let mut p0 = feasible(&mut r, n, 2 * n, 10.0, Shape::Generic);
        p0.h = m0.transpose() * &m0;
        let mut s = DenseSolver::from_least_squares(&p0, &m0, DenseSettings::default()).unwrap();
        assert!(s.solve().status.is_solved());
        let m1 = ill_conditioned_m(&mut r, rows, n, cond_m);
        let h1 = m1.transpose() * &m1;
        let h1 = (&h1 + h1.transpose()) * 0.5;
        let mut p1 = feasible(&mut r, n, 2 * n, 10.0, Shape::Generic);
        p1.h = h1.clone();
        // A least-squares cost |M1 x - b|^2 / 2 (f = -M1'b, as in MPC): its
        // minimiser M1^+ b is determined to cond(M1), not cond(H1).
        let b = DVector::from_fn(rows, |_, _| 10.0 * r.random_range(-1.0..1.0));
        p1.f = -(m1.transpose() * &b);
        // The formed H is singular to working precision (its computed
        // smallest eigenvalue below n eps times its largest): a Cholesky
        // factor of it has no accurate digits (DenseSolver::new rejects or,
        // since issue 14, regularises it; nalgebra's Cholesky, which checks
        // only the sign of a pivot, may still return a factor).
        let eig = h1.clone().symmetric_eigen().eigenvalues;
        if eig.min() <= n as f64 * f64::EPSILON * eig.max() {
            cholesky_failed += 1;
        }
        s.update_least_squares(&m1, &h1, &p1.a).unwrap();
        s.update_linear(p1.f.as_slice()).unwrap();
        s.update_bounds(
            p1.lb.as_slice(),
            p1.ub.as_slice(),
            p1.bl.as_slice(),
            p1.bu.as_slice(),
        )
        .unwrap();
        let info = s.solve();
        assert!(info.status.is_solved(), "seed {seed}: {info:?}");
        // Primal and dual feasibility and complementarity from the residual
        // function; stationarity in the least-squares form
        // M'(M x) + f + A'y_r + y_b (a product with the formed H carries
        // round-off eps·|H|·|x| that says more about H than about x). The
        // factor has the condition of M, so the accuracy is ~cond(M)·eps =
        // 4e-8 relative; 2e-7 leaves a factor of 5.
        let k = kkt_residuals(&p1, s.solution(), s.multipliers());
        assert!(
            k.primal.max(k.dual).max(k.complementarity) < 1e-9,
            "seed {seed}: {k:?}"
        );
        let x = DVector::from_column_slice(s.solution());
        let y = s.multipliers();
        let mtmx = m1.transpose() * (&m1 * &x);
        let aty = p1.a.transpose() * DVector::from_column_slice(&y[n..]);
        let yb = DVector::from_column_slice(&y[..n]);
        let g = &mtmx + &p1.f + &aty + &yb;
        let scale = 1f64
            .max(mtmx.amax())
            .max(p1.f.amax())
            .max(aty.amax())
            .max(yb.amax());
        let stat = g.amax() / scale;
        worst = worst.max(stat);
        assert!(stat < 2e-7, "seed {seed}: stationarity {stat:e}");
        // Clarabel (interior point, tolerance 1e-10) on the formed problem:
        // the optimal objectives agree to the same cond(M)·eps accuracy.
        let mut c = recede::qp::ClarabelSolver::new(
            &p1,
            recede::qp::ClarabelSettings {
                tol: 1e-10,
                ..Default::default()
            },
        )
        .unwrap();
        let ci = c.solve();
        assert!(ci.status.is_solved(), "seed {seed}: Clarabel {ci:?}");
        let scale = 1.0 + info.objective.abs().max(ci.objective.abs());
        assert!(
            (info.objective - ci.objective).abs() < 2e-7 * scale,
            "seed {seed}: {} vs {}",
            info.objective,
            ci.objective
        );
    }
    eprintln!(
        "update_least_squares: worst relative stationarity {worst:e}; the formed H was singular to working precision in {cholesky_failed}/20"
    );
    assert!(
        cholesky_failed >= 15,
        "the formed H should be singular to working precision on most seeds ({cholesky_failed}/20); otherwise this test proves little"
    );
    // Errors: wrong shape, H that is not M'M; the solver stays usable.
    let mut r = rng(7);
    let m0 = DMatrix::from_fn(rows, n, |i, j| {
        r.random_range(-1.0..1.0) + (i == j) as u8 as f64
    });
    let mut p0 = feasible(&mut r, n, 2 * n, 10.0, Shape::Generic);
    p0.h = m0.transpose() * &m0;
    let mut s = DenseSolver::from_least_squares(&p0, &m0, DenseSettings::default()).unwrap();
    let short = DMatrix::zeros(n - 1, n);
    assert!(matches!(
        s.update_least_squares(&short, &p0.h, &p0.a),
        Err(MpcError::Dimension { .. })
    ));
    let wrong = &p0.h * 2.0;
    assert!(matches!(
        s.update_least_squares(&m0, &wrong, &p0.a),
        Err(MpcError::Weight { .. })
    ));
    assert!(s.solve().status.is_solved());
}

/// A formed `H = M'M` with cond(H) ~ 1e18 (singular values of M from 1 to
/// 1e-9; the condensed pendulum at l = 80 has 3e15) fails the Cholesky test;
/// the solver sets up with a shift and refines. Checked by a property that
/// does not depend on the method: the KKT residual of the QP of the formed
/// `H`. (The objective of the
/// least-squares factorisation is no reference here: at cond 1e18 the formed
/// `H` has lost the small eigenvalues of M'M, so it is another QP.)
#[test]
fn ill_conditioned_formed_h_is_set_up_with_a_shift_and_refined() {
    use rand::Rng;
    let mut solved = 0;
    for seed in 0..10u64 {
        let mut r = rng(100 + seed);
        let n = 12;
        let rnd = |r: &mut rand_chacha::ChaCha8Rng, k: usize| {
            DMatrix::from_fn(k, k, |_, _| r.random_range(-1.0..1.0))
                .qr()
                .q()
        };
        let u = rnd(&mut r, n + 3);
        let v = rnd(&mut r, n);
        let sigma = DMatrix::from_fn(n + 3, n, |i, j| {
            if i == j {
                10f64.powf(-9.0 * i as f64 / (n - 1) as f64)
            } else {
                0.0
            }
        });
        let m = &u * sigma * v.transpose() * 30.0;
        let mut p = feasible(&mut r, n, 2 * n, 10.0, Shape::Generic);
        let h = m.transpose() * &m;
        p.h = (&h + h.transpose()) * 0.5;
        let mut a = DenseSolver::new(&p, DenseSettings::default()).unwrap();
        assert!(a.hessian_shift() > 0.0, "seed {seed}: H passed Cholesky");
        let ia = a.solve();
        if ia.status.is_solved() {
            solved += 1;
            let k = kkt_residuals(&p, a.solution(), a.multipliers());
            // 1e-8, not the bench's 1e-9: the subproblems have cond(H + delta I)
            // ~ 1e12 here (1e11-1e13 shifts), whose round-off (1e-16 * 1e12 *
            // |x| / |gradient|) reaches 1e-9 on some seeds
            assert!(k.max() < 1e-8, "seed {seed}: {k:?}");
        } else {
            assert_eq!(ia.status, QpStatus::MaxIterations, "seed {seed}");
        }
    }
    assert!(solved >= 5, "{solved} of 10 solved");
    // an indefinite H is still rejected
    let mut q = small();
    q.h = dmatrix![1.0, 2.0; 2.0, 1.0];
    assert!(matches!(
        DenseSolver::new(&q, DenseSettings::default()),
        Err(MpcError::Weight { .. })
    ));
}
