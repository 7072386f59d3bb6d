//! Property tests of the built-in dense QP solver: KKT conditions, agreement
//! with Clarabel, infeasibility detection, on seeded random problems.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod common;

use common::{feasible, make_infeasible, rng, Shape};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;
use recede::qp::{kkt_residuals, DenseSettings, DenseSolver, QpProblem, QpSolver, QpStatus};

fn config(cases: u32, seed: u64) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        rng_seed: RngSeed::Fixed(seed),
        ..ProptestConfig::default()
    }
}

/// KKT tolerance of the dense solver. The solver is exact up to round-off:
/// with condition numbers up to 1e6 and n <= 12 the round-off of the O(n^2)
/// Givens updates stays well below 1e-8 relative (observed <~1e-11).
const KKT_TOL: f64 = 1e-8;

fn solve_dense(p: &QpProblem) -> (DenseSolver, QpStatus) {
    let mut s = DenseSolver::new(p, DenseSettings::default()).expect("valid problem");
    let info = s.solve();
    (s, info.status)
}

fn check_kkt(p: &QpProblem, s: &DenseSolver) -> Result<f64, TestCaseError> {
    let r = kkt_residuals(p, s.solution(), s.multipliers());
    prop_assert!(r.max() < KKT_TOL, "KKT residuals {r:?}");
    Ok(r.max())
}

#[cfg(feature = "clarabel")]
fn check_against_clarabel(
    p: &QpProblem,
    s: &DenseSolver,
    well_conditioned: bool,
) -> Result<(), TestCaseError> {
    use recede::qp::{ClarabelSettings, ClarabelSolver};
    // Tighter than Clarabel's default 1e-8: here it is the reference.
    let settings = ClarabelSettings {
        tol: 1e-10,
        ..ClarabelSettings::default()
    };
    let mut c = ClarabelSolver::new(p, settings).expect("valid");
    let info = c.solve();
    prop_assert_eq!(info.status, QpStatus::Solved);
    let obj = |x: &[f64]| {
        let xv = nalgebra::DVector::from_column_slice(x);
        0.5 * xv.dot(&(&p.h * &xv)) + p.f.dot(&xv)
    };
    let (od, oc) = (obj(s.solution()), obj(c.solution()));
    // Clarabel stops at a relative duality gap of 1e-10 (settings) with
    // feasibility 1e-10; its objective is then within ~1e-9 relative of the
    // optimum, and an interior point may be slightly infeasible, so allow 1e-7.
    prop_assert!(
        (od - oc).abs() <= 1e-7 * od.abs().max(oc.abs()).max(1.0),
        "objective dense {od} vs clarabel {oc}"
    );
    if well_conditioned {
        // |x - x*|_H^2 <~ 2 |obj gap|: with lambda_min(H) = 1 and a gap of
        // ~1e-9 relative, x agrees to ~1e-4 in the worst case; observed ~1e-7.
        for (a, b) in s.solution().iter().zip(c.solution()) {
            prop_assert!((a - b).abs() <= 1e-4 * (1.0 + a.abs()), "x {a} vs {b}");
        }
    }
    Ok(())
}

#[cfg(not(feature = "clarabel"))]
fn check_against_clarabel(_: &QpProblem, _: &DenseSolver, _: bool) -> Result<(), TestCaseError> {
    Ok(())
}

proptest! {
    #![proptest_config(config(2000, 0x5eed_0001))]
    #[test]
    fn generic_feasible_qps_satisfy_kkt(seed in any::<u64>(), n in 1usize..=12, m in 0usize..=16, lc in 0.0f64..6.0) {
        let mut r = rng(seed);
        let p = feasible(&mut r, n, m, 10f64.powf(lc), Shape::Generic);
        let (s, status) = solve_dense(&p);
        prop_assert_eq!(status, QpStatus::Solved);
        check_kkt(&p, &s)?;
        // Clarabel with 1e-10 tolerances may stop with a numerical error beyond
        // cond(H) ~ 1e4 (seen at 1e5): compare with it only below that.
        if lc < 4.0 {
            check_against_clarabel(&p, &s, lc < 2.0)?;
        }
    }
}

proptest! {
    #![proptest_config(config(1500, 0x5eed_0002))]
    #[test]
    fn degenerate_qps_satisfy_kkt(seed in any::<u64>(), n in 1usize..=10, m in 0usize..=20, lc in 0.0f64..4.0) {
        let mut r = rng(seed);
        let p = feasible(&mut r, n, m, 10f64.powf(lc), Shape::Degenerate);
        let (s, status) = solve_dense(&p);
        prop_assert_eq!(status, QpStatus::Solved);
        check_kkt(&p, &s)?;
        check_against_clarabel(&p, &s, lc < 2.0)?;
    }
}

proptest! {
    #![proptest_config(config(1000, 0x5eed_0003))]
    #[test]
    fn vertex_degenerate_qps_satisfy_kkt(seed in any::<u64>(), n in 1usize..=8, extra in 0usize..=12) {
        // many constraints active at the same point: m up to n + 12 rows, all
        // bounds at x0 too
        let mut r = rng(seed);
        let p = feasible(&mut r, n, n + extra, 10.0, Shape::Vertex);
        let (s, status) = solve_dense(&p);
        prop_assert_eq!(status, QpStatus::Solved);
        check_kkt(&p, &s)?;
        check_against_clarabel(&p, &s, true)?;
    }
}

proptest! {
    #![proptest_config(config(1000, 0x5eed_0004))]
    #[test]
    fn infeasible_qps_are_reported(seed in any::<u64>(), n in 1usize..=10, m in 0usize..=10, how in 0usize..3) {
        let mut r = rng(seed);
        let mut p = feasible(&mut r, n, m, 100.0, Shape::Generic);
        make_infeasible(&mut r, &mut p, how);
        let (s, status) = solve_dense(&p);
        prop_assert_eq!(status, QpStatus::Infeasible);
        let info = s.infeasibility_info().expect("diagnostic");
        prop_assert!(info.violation > 0.0);
        #[cfg(feature = "clarabel")]
        {
            use recede::qp::{ClarabelSettings, ClarabelSolver};
            let mut c = ClarabelSolver::new(&p, ClarabelSettings::default()).expect("valid");
            prop_assert_eq!(c.solve().status, QpStatus::Infeasible);
        }
    }
}

proptest! {
    #![proptest_config(config(300, 0x5eed_0005))]
    /// Warm-started re-solves after random changes of f and the bounds give
    /// the same answer as a cold solve.
    #[test]
    fn warm_resolves_match_cold(seed in any::<u64>(), n in 1usize..=10, m in 0usize..=12) {
        let mut r = rng(seed);
        let p0 = feasible(&mut r, n, m, 100.0, Shape::Degenerate);
        let mut warm = DenseSolver::new(&p0, DenseSettings::default()).expect("valid");
        warm.solve();
        for step in 0..5u64 {
            let p = feasible(&mut rng(seed ^ (step + 1)), n, m, 100.0, Shape::Degenerate);
            // same H and A as p0, new f and bounds
            let p = QpProblem { h: p0.h.clone(), a: p0.a.clone(), ..p };
            // the bounds of p were made around a point feasible for p's A, not p0's: re-check feasibility with the cold solve
            let mut cold = DenseSolver::new(&p, DenseSettings { warm_start: false, ..Default::default() }).expect("valid");
            let cs = cold.solve().status;
            warm.update_linear(p.f.as_slice()).expect("ok");
            warm.update_bounds(p.lb.as_slice(), p.ub.as_slice(), p.bl.as_slice(), p.bu.as_slice()).expect("ok");
            let ws = warm.solve().status;
            prop_assert_eq!(ws, cs);
            if ws == QpStatus::Solved {
                check_kkt(&p, &warm)?;
            }
        }
    }
}
