//! Tests aimed at the range-space linear algebra of the built-in dense
//! solver (Gram columns `K = A H^{-1} A'`, `R'R = N_W' H^{-1} N_W`): nearly
//! dependent constraints (where `|d2|^2` by subtraction cancels and is
//! recomputed) and an ill-conditioned `H`, checked against the KKT
//! conditions and against Clarabel (independent code).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

mod common;

use common::rng;
use nalgebra::{DMatrix, DVector};
use rand::Rng;
use recede::qp::{
    kkt_residuals, ClarabelSettings, ClarabelSolver, DenseSettings, DenseSolver, QpProblem,
    QpSolver, QpStatus,
};

fn objective(p: &QpProblem, x: &[f64]) -> f64 {
    let x = DVector::from_column_slice(x);
    0.5 * (x.transpose() * &p.h * &x)[0] + p.f.dot(&x)
}

/// Pairs of rows that differ by `delta` (relative), both binding at the
/// unconstrained minimiser's side, for `delta` from clearly independent to
/// below the dependence tolerance, warm-started along a drifting `f`.
#[test]
fn nearly_dependent_rows_keep_kkt_and_agree_with_clarabel() {
    let n = 6;
    for (t, &delta) in [1e-2, 1e-5, 1e-7, 1e-9, 1e-13].iter().enumerate() {
        let mut r = rng(40 + t as u64);
        let b = DMatrix::from_fn(n, n, |_, _| r.random_range(-1.0..1.0));
        let h = &b * b.transpose() + DMatrix::identity(n, n);
        let mut a = DMatrix::zeros(4, n);
        for j in 0..n {
            let v: f64 = r.random_range(-1.0..1.0);
            a[(0, j)] = v;
            a[(1, j)] = v * (1.0 + delta * (j as f64 - 2.5));
            a[(2, j)] = r.random_range(-1.0..1.0);
            a[(3, j)] = a[(2, j)] + delta * r.random_range(-1.0..1.0);
        }
        let mut p = QpProblem::unconstrained(h, DVector::zeros(n));
        p.a = a;
        p.bl = DVector::from_element(4, -1.0);
        p.bu = DVector::from_element(4, 0.5);
        p.lb = DVector::from_element(n, -3.0);
        p.ub = DVector::from_element(n, 3.0);
        let mut s = DenseSolver::new(&p, DenseSettings::default()).unwrap();
        for k in 0..12 {
            let f: Vec<f64> = (0..n)
                .map(|i| 6.0 * ((k * 5 + i * 3) as f64 * 0.7).sin())
                .collect();
            s.update_linear(&f).unwrap();
            p.f = DVector::from_vec(f);
            let info = s.solve();
            assert_eq!(info.status, QpStatus::Solved, "delta {delta} qp {k}");
            let kkt = kkt_residuals(&p, s.solution(), s.multipliers());
            // an exact method on O(1) data with cond(H) ~ 10: round-off only
            assert!(kkt.max() < 1e-9, "delta {delta} qp {k}: {kkt:?}");
            let mut c = ClarabelSolver::new(
                &p,
                ClarabelSettings {
                    tol: 1e-10,
                    ..Default::default()
                },
            )
            .unwrap();
            assert!(c.solve().status.is_solved());
            let (ob, oc) = (objective(&p, s.solution()), objective(&p, c.solution()));
            // Clarabel stops at its tolerance 1e-10 relative to O(10) terms
            assert!(
                (ob - oc).abs() < 1e-8 * (1.0 + oc.abs()),
                "delta {delta} qp {k}: {ob} vs {oc}"
            );
        }
    }
}

/// `H` with condition number 1e6 and 1e8 (a rotated diagonal; `L` then has
/// `|L|_F |L^{-1}|_F` below the range-space limit 1e5), many rows: every
/// solve of a warm-started sequence satisfies the KKT conditions to the
/// accuracy such an `H` allows and matches Clarabel's objective. Worst
/// residuals printed (`-- --nocapture`).
#[test]
fn ill_conditioned_h_sequence_keeps_kkt() {
    let n = 14;
    for cond in [1e6f64, 1e8] {
        let mut r = rng(7);
        let q = DMatrix::from_fn(n, n, |_, _| r.random_range(-1.0..1.0))
            .qr()
            .q();
        let d = DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                cond.powf(-(i as f64) / (n - 1) as f64) * 1e3
            } else {
                0.0
            }
        });
        let h = &q * d * q.transpose();
        let h = (&h + h.transpose()) * 0.5;
        let m = 20;
        let mut p = QpProblem::unconstrained(h, DVector::zeros(n));
        p.a = DMatrix::from_fn(m, n, |_, _| r.random_range(-1.0..1.0));
        p.bl = DVector::from_element(m, -1.0);
        p.bu = DVector::from_element(m, 1.0);
        let mut s = DenseSolver::new(&p, DenseSettings::default()).unwrap();
        assert_eq!(s.hessian_shift(), 0.0);
        let mut worst = 0.0f64;
        for k in 0..15 {
            let f: Vec<f64> = (0..n)
                .map(|i| 50.0 * ((k * 3 + i) as f64 * 0.45).cos())
                .collect();
            s.update_linear(&f).unwrap();
            p.f = DVector::from_vec(f);
            let info = s.solve();
            assert_eq!(info.status, QpStatus::Solved, "cond {cond:e} qp {k}");
            let kkt = kkt_residuals(&p, s.solution(), s.multipliers());
            worst = worst.max(kkt.max());
            // relative residuals of a backward-stable solve with this H:
            // about n eps cond(H) at worst
            let tol = n as f64 * f64::EPSILON * cond;
            assert!(kkt.max() < tol, "cond {cond:e} qp {k}: {kkt:?}");
            let mut c = ClarabelSolver::new(
                &p,
                ClarabelSettings {
                    tol: 1e-10,
                    ..Default::default()
                },
            )
            .unwrap();
            assert!(c.solve().status.is_solved());
            let (ob, oc) = (objective(&p, s.solution()), objective(&p, c.solution()));
            // Clarabel's tolerance relative to |f| |x|; the exact active-set
            // optimum is no worse than the interior point's
            let scale = p.f.amax() * DVector::from_column_slice(s.solution()).amax() + 1.0;
            assert!(
                (ob - oc).abs() < 1e-8 * scale,
                "cond {cond:e} qp {k}: {ob} vs {oc}"
            );
            assert!(
                ob <= oc + 1e-10 * scale,
                "cond {cond:e} qp {k}: {ob} vs {oc}"
            );
        }
        eprintln!("cond(H) {cond:e}: worst relative KKT residual {worst:e}");
    }
}

/// Rows of very different scale: `tests/data/qp-row-scaled-1e12.json` is a
/// mutated copy of the shipped pendulum sequence that the fuzz probe wrote
/// (`fuzz/probes/hostile.py --seed 13`, case 630: 8 of its QPs, `A[2, 16]`
/// set from 0 to 1e12). The Gram matrix of the range-space form carries the
/// squared ratio of the constraint norms (3e14 here), and before the scale
/// check (`RANGE_SPACE_MAX_SCALE`) six of the eight QPs came back "solved"
/// at points violating their limits by 1e-3 .. 19; the `J` form, used for
/// such a problem now, gives feasible points. Checked as the probe does:
/// every point called solved satisfies its bounds and rows, here to 1e-9
/// relative to `1 + |x|` (and the row's size for rows).
#[test]
fn rows_of_very_different_scale_give_feasible_solutions() {
    let text = include_str!("data/qp-row-scaled-1e12.json");
    let v: serde_json::Value = serde_json::from_str(text).unwrap();
    let num = |x: &serde_json::Value, inf: f64| x.as_f64().unwrap_or(inf);
    let (n, m) = (
        v["H"]["rows"].as_u64().unwrap() as usize,
        v["A"]["rows"].as_u64().unwrap() as usize,
    );
    let row_major = |key: &str, r: usize| {
        let d: Vec<f64> = v[key]["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| num(x, 0.0))
            .collect();
        DMatrix::from_row_slice(r, n, &d)
    };
    let (h, a) = (row_major("H", n), row_major("A", m));
    let vec_of = |q: &serde_json::Value, key: &str, inf: f64| -> Vec<f64> {
        q[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| num(x, inf))
            .collect()
    };
    let qps = v["qps"].as_array().unwrap();
    let mut p = QpProblem::unconstrained(h, DVector::zeros(n));
    p.a = a;
    p.lb = DVector::from_vec(vec_of(&qps[0], "lb", f64::NEG_INFINITY));
    p.ub = DVector::from_vec(vec_of(&qps[0], "ub", f64::INFINITY));
    p.bl = DVector::from_vec(vec_of(&qps[0], "A_lower", f64::NEG_INFINITY));
    p.bu = DVector::from_vec(vec_of(&qps[0], "A_upper", f64::INFINITY));
    let mut s = DenseSolver::new(&p, DenseSettings::default()).unwrap();
    let (mut worst, mut solved) = (0.0f64, 0);
    for q in qps {
        let (lb, ub) = (
            vec_of(q, "lb", f64::NEG_INFINITY),
            vec_of(q, "ub", f64::INFINITY),
        );
        let (bl, bu) = (
            vec_of(q, "A_lower", f64::NEG_INFINITY),
            vec_of(q, "A_upper", f64::INFINITY),
        );
        s.update_linear(&vec_of(q, "f", 0.0)).unwrap();
        s.update_bounds(&lb, &ub, &bl, &bu).unwrap();
        if !s.solve().status.is_solved() {
            continue;
        }
        solved += 1;
        let x = DVector::from_column_slice(s.solution());
        let scale = 1.0 + x.amax();
        let ax = &p.a * &x;
        for i in 0..m {
            let size = 1.0 + p.a.row(i).iter().map(|v| v.abs()).sum::<f64>();
            worst = worst.max((ax[i] - bu[i]).max(bl[i] - ax[i]).max(0.0) / (size * scale));
        }
        for j in 0..n {
            worst = worst.max((x[j] - ub[j]).max(lb[j] - x[j]).max(0.0) / scale);
        }
    }
    println!("{solved} solved, worst relative violation {worst:e}");
    assert!(solved >= 6, "only {solved} of 8 solved");
    assert!(
        worst < 1e-9,
        "a solved point violates its limits by {worst:e}"
    );
}
