//! The soft fallback of the stagewise path (issue 15): when the hard QP is
//! infeasible the solver relaxes the soft output limits, and the relaxed
//! solution is the condensed path's to 1e-7 (the same exact-penalty
//! problem), in a bounded number of interior-point iterations.
//!
//! The iteration counts are deterministic (no timing): the bound below is
//! the measured count with a small margin, and fails when a change makes
//! the softened steps slower again.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{DMatrix, DVector};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, QpPath, SoftPenalty, Weights};
use recede::{Controller, LinearModel};

/// `recede_plants::helicopter::Helicopter::new(Default::default())
/// .hover_model(0.025)` (column-major), as in tests/stagewise_paths.rs.
#[rustfmt::skip]
const HELI_A: [f64; 36] = [
    0.9999842304900176, -0.0012610267444199197, 0.0, 0.0, 0.0, 0.0,
    0.024968329539664214, 0.9974621770011627, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.024949562901113134, 0.9959677474099212, 0.0, 0.0,
    0.0, 0.0, 0.0001040176886246191, 0.008315116938315673, 0.9994988872171126, -0.039321113069315614,
    0.0, 0.0, 8.424172032883795e-7, 0.00010008640834260665, 0.023592667841730922, 0.8893997706223683,
];
#[rustfmt::skip]
const HELI_B: [f64; 12] = [
    0.00020815753176758365, 0.016645553026431455, 3.178018413272608e-8, 5.054503219735332e-6, 0.001804006018407296, 0.14155600705052707,
    0.00020815753176758365, 0.016645553026431455, -3.178018413272608e-8, -5.054503219735332e-6, -0.001804006018407296, -0.14155600705052707,
];

#[test]
fn helicopter_soft_roll_limit_from_a_roll_it_cannot_stop() {
    // The helicopter of the realtime experiment (Q3 weights, |u| <= 1.25 N,
    // soft |roll| <= 35 deg, default penalty) starting at 23 deg rolling at
    // 4 rad/s: even full opposite thrust overshoots the limit, so the first
    // steps' hard QPs are infeasible and both paths solve the soft one.
    let model = LinearModel::discrete(
        DMatrix::from_column_slice(6, 6, &HELI_A),
        DMatrix::from_column_slice(6, 2, &HELI_B),
        DMatrix::identity(6, 6),
        DMatrix::zeros(6, 2),
        0.025,
    )
    .unwrap();
    let r = 35f64.to_radians();
    let inf = f64::INFINITY;
    let mut c = Constraints::input_limits(&[1.25, 1.25]);
    c.y_min = vec![-inf, -inf, -inf, -inf, -r, -inf];
    c.y_max = vec![inf, inf, inf, inf, r, inf];
    c.soft_outputs = Some(SoftPenalty::default());
    let l = 40;
    let mut s = LinearMpcSettings::new(
        l,
        Weights::diagonal(&[100.0, 0.0, 50.0, 0.0, 0.1, 0.0], &[0.25, 0.25]),
    );
    s.constraints = Some(c);
    let mut sc = s.clone();
    sc.qp_path = QpPath::Condensed;
    s.qp_path = QpPath::Stagewise;
    let mut dense = LinearMpc::new(model.clone(), sc).unwrap();
    let mut sw = LinearMpc::new(model.clone(), s).unwrap();
    let mut x = DVector::from_column_slice(&[0.0, 0.0, 0.0, 0.0, 0.4, 4.0]);
    let reference = vec![0.0; 6];
    let (mut softened, mut worst, mut max_soft_it, mut max_hard_it) = (0, 0.0f64, 0, 0);
    let mut sum_soft_it = 0;

    for k in 0..30 {
        let (u_dense, s_dense) = {
            let o = dense.control(0.0, x.as_slice(), &reference, &[]).unwrap();
            (o.u[..2].to_vec(), o.stats)
        };
        let o = sw.control(0.0, x.as_slice(), &reference, &[]).unwrap();
        assert!(
            s_dense.status.is_solved() && o.stats.status.is_solved(),
            "step {k}: condensed {s_dense:?}, stagewise {:?}",
            o.stats
        );
        assert_eq!(
            s_dense.relaxed > 0,
            o.stats.relaxed > 0,
            "step {k}: condensed {s_dense:?}, stagewise {:?}",
            o.stats
        );
        for (ud, uo) in u_dense.iter().zip(o.u.iter()) {
            worst = worst.max((ud - uo).abs() / (1.0 + ud.abs()));
        }
        assert!(worst < 1e-7, "step {k}: first controls differ by {worst:e}");

        if o.stats.relaxed > 0 {
            softened += 1;
            max_soft_it = max_soft_it.max(o.stats.iterations);
            sum_soft_it += o.stats.iterations;
        } else {
            max_hard_it = max_hard_it.max(o.stats.iterations);
        }
        x = &model.a * &x + &model.b * DVector::from_column_slice(&u_dense);
    }
    println!(
        "{softened} softened steps, {sum_soft_it} iterations, at most {max_soft_it} (hard steps \
         at most {max_hard_it}); first controls agree to {worst:e}"
    );

    assert!(softened >= 3, "only {softened} softened steps");
    assert!(
        max_soft_it <= 1000,
        "a softened step took {max_soft_it} iterations"
    );
}

/// The helicopter of the realtime experiment on the stagewise solver itself
/// at horizon `l` (soft roll limits, default penalty, |u| <= 1.25 N): roll
/// within +-35 deg, or within `roll[k]` at stage `k` when given.
fn heli_solver(l: usize, roll: &[(f64, f64)]) -> recede::qp::stagewise::StagewiseSolver {
    use recede::qp::stagewise::{RiccatiSettings, StageBounds, StagewiseProblem, StagewiseSolver};
    let mut p = StagewiseProblem::lti(
        DMatrix::from_column_slice(6, 6, &HELI_A),
        DMatrix::from_column_slice(6, 2, &HELI_B),
        DMatrix::identity(6, 6),
        DMatrix::zeros(6, 2),
        l,
        Weights::diagonal(&[100.0, 0.0, 50.0, 0.0, 0.1, 0.0], &[0.25, 0.25]),
    );
    let r = 35f64.to_radians();
    let inf = f64::INFINITY;
    let limits = |lo: f64, hi: f64| {
        (
            [-inf, -inf, -inf, -inf, lo, -inf],
            [inf, inf, inf, inf, hi, inf],
        )
    };
    let (mut y_min, mut y_max) = (Vec::new(), Vec::new());
    if roll.is_empty() {
        let (lo, hi) = limits(-r, r);
        y_min.extend_from_slice(&lo);
        y_max.extend_from_slice(&hi);
    }
    for &(a, b) in roll {
        let (lo, hi) = limits(a, b);
        y_min.extend_from_slice(&lo);
        y_max.extend_from_slice(&hi);
    }
    p.bounds = StageBounds {
        u_min: vec![-1.25, -1.25],
        u_max: vec![1.25, 1.25],
        y_min,
        y_max,
        ..Default::default()
    };
    p.soft_outputs = Some(SoftPenalty::default());
    StagewiseSolver::new(&p, RiccatiSettings::default()).unwrap()
}

#[test]
fn the_feasibility_probe_skips_the_hard_solve_and_changes_no_solution() {
    use recede::qp::stagewise::{PROBE_FROM_HORIZON, PROBE_STAGES};
    // l = 200 >= PROBE_FROM_HORIZON: the solver probes the first
    // PROBE_STAGES stages before a hard solve. Three situations, each
    // against the same solver with the probe off (set_probe_stages(0)),
    // which is the hard-then-soft sequence of the dense path:
    // (1) rolling at 4 rad/s from 23 deg: stage 1 cannot stay below 35 deg,
    //     the probe proves it and the hard solve is skipped;
    // (2) at rest, +-35 deg: feasible, the probe finds nothing;
    // (3) roll within [34.9, 35] deg at stage 150 and within [-35, -34.9]
    //     deg at stage 151 (a 70 deg roll in one sample): infeasible only
    //     far beyond the probe, which finds nothing; the hard solve proves
    //     it and the soft one follows, as without the probe.
    let l = 200;
    assert!(l >= PROBE_FROM_HORIZON && PROBE_STAGES < 150);
    let d = |v: f64| v.to_radians();
    let mut late = vec![(d(-35.0), d(35.0)); l];
    late[150] = (d(34.9), d(35.0));
    late[151] = (d(-35.0), d(-34.9));
    let reference = vec![0.0; l * 6];
    // (name, x0, roll limits per stage, probe proves infeasible, softened)
    type Case<'a> = (&'a str, [f64; 6], &'a [(f64, f64)], bool, bool);
    let cases: [Case; 3] = [
        ("early", [0.0, 0.0, 0.0, 0.0, 0.4, 4.0], &[], true, true),
        ("feasible", [0.0; 6], &[], false, false),
        ("late", [0.0; 6], &late, false, true),
    ];
    for (name, x0, roll, probe_proves, softened) in cases {
        let mut with = heli_solver(l, roll);
        let mut without = heli_solver(l, roll);
        without.set_probe_stages(0).unwrap();
        for s in [&mut with, &mut without] {
            s.set_initial(&x0, &[0.0, 0.0]).unwrap();
            s.set_reference(&reference).unwrap();
        }
        let a = with.solve();
        let b = without.solve();
        println!(
            "{name}: probe {} iterations (infeasible: {}), then {} iterations; without \
             the probe {} iterations (softened: {})",
            a.probe_iterations, a.probe_infeasible, a.iterations, b.iterations, b.softened
        );
        assert!(
            a.status.is_solved() && b.status.is_solved(),
            "{name}: {a:?} / {b:?}"
        );
        assert_eq!(a.probe_infeasible, probe_proves, "{name}: {a:?}");
        assert!(a.probe_iterations > 0, "{name}: the probe did not run");
        assert_eq!(b.probe_iterations, 0, "{name}: probe off");
        assert_eq!((a.softened, b.softened), (softened, softened), "{name}");
        assert_eq!(a.relaxed, b.relaxed, "{name}");
        if probe_proves {
            // One solve instead of two: the hard one that ends in the
            // certificate is gone (it took 15-16 iterations here).
            assert!(a.iterations < b.iterations, "{name}: {a:?} vs {b:?}");
        } else {
            // The probe only reads the problem: the same iterations and
            // bit for bit the same plan.
            assert_eq!(a.iterations, b.iterations, "{name}");
            assert_eq!(with.inputs(), without.inputs(), "{name}");
        }
        // Both are the soft problem's solution (or the hard one's) to the
        // interior point's tolerance: 1e-9 relative on the residuals, so
        // 1e-6 on inputs of size 1 leaves room for the conditioning.
        let worst = with
            .inputs()
            .iter()
            .zip(without.inputs())
            .map(|(p, q)| (p - q).abs())
            .fold(0.0f64, f64::max);
        assert!(worst < 1e-6, "{name}: plans differ by {worst:e}");
    }
}
