//! Cross-checks of the solve: kernel variants and the two factorisation forms.

use super::*;
use crate::qp::{kkt_residuals, DenseSettings, QpProblem, QpSolver};
use nalgebra::{DMatrix, DVector};

/// A solver on the `J = L^{-T} Q` form for the same problem (the choice
/// the set-up makes for an ill-conditioned `L`).
fn j_form_copy(s: &DenseSolver) -> DenseSolver {
    let mut j = s.clone();
    j.fac.force_j_form();
    j.jfac.set_from_upper(j.fac.linv_t());
    j.reset();
    j
}

/// The range-space form and the `J` form (independent linear algebra:
/// Gram columns and a Cholesky-like `R` against orthogonal updates of
/// `J`) give the same active sets and solutions to round-off on a
/// warm-started sequence with many working-set changes, with bounds and
/// rows, and both satisfy KKT to 1e-9.
#[test]
fn range_space_and_j_form_agree() {
    let n = 11;
    let h = DMatrix::from_fn(n, n, |i, j| {
        1.0 / (1.0 + (i as f64 - j as f64).abs()) + if i == j { 0.5 } else { 0.0 }
    });
    let mut p = QpProblem::unconstrained(h, DVector::zeros(n));
    p.a = DMatrix::from_fn(8, n, |i, j| ((i * n + j) as f64 * 0.61).cos());
    p.bl = DVector::from_element(8, -0.4);
    p.bu = DVector::from_element(8, 0.3);
    p.lb = DVector::from_element(n, -0.7);
    p.ub = DVector::from_element(n, 0.5);
    let mut a = DenseSolver::new(&p, DenseSettings::default()).unwrap();
    assert!(
        a.fac.range_space(),
        "a well-conditioned H uses the range-space form"
    );
    let mut b = j_form_copy(&a);
    let mut changes = 0;
    for k in 0..40 {
        let f: Vec<f64> = (0..n)
            .map(|i| 4.0 * ((k * 5 + i) as f64 * 0.8).sin())
            .collect();
        a.update_linear(&f).unwrap();
        b.update_linear(&f).unwrap();
        p.f = DVector::from_vec(f);
        let (ia, ib) = (a.run_k::<true>(), b.run_k::<true>());
        assert_eq!(ia.status, ib.status, "qp {k}");
        assert_eq!(a.active.len(), b.active.len(), "qp {k}");
        changes += ia.iterations;
        for (x, y) in a.solution().iter().zip(b.solution()) {
            // two exact methods, O(1) data, cond(H) ~ 10: round-off
            assert!((x - y).abs() < 1e-12, "qp {k}: {x} vs {y}");
        }
        for s in [&a, &b] {
            let r = kkt_residuals(&p, s.solution(), s.multipliers());
            assert!(r.max() < 1e-9, "qp {k}: {r:?}");
        }
    }
    assert!(
        changes > 40,
        "the sequence should change the working set: {changes}"
    );
    // an L with |L|_F |L^-1|_F above the limit selects the J form
    let d = DMatrix::from_fn(n, n, |i, j| {
        if i == j {
            10f64.powf(-1.2 * i as f64)
        } else {
            0.0
        }
    });
    let q = QpProblem::unconstrained(d, DVector::zeros(n));
    let s = DenseSolver::new(&q, DenseSettings::default()).unwrap();
    assert!(!s.fac.range_space());
}

/// The baseline (`F = false`) and the FMA (`F = true`) compilations of a
/// solve give the same active set and solutions equal to round-off, on a
/// sequence of QPs with many constraint changes; both satisfy KKT to 1e-9.
#[test]
fn both_kernel_variants_agree() {
    let n = 13;
    let h = DMatrix::from_fn(n, n, |i, j| {
        1.0 / (1.0 + (i as f64 - j as f64).abs()) + if i == j { 1.0 } else { 0.0 }
    });
    let mut p = QpProblem::unconstrained(h, DVector::zeros(n));
    p.a = DMatrix::from_fn(9, n, |i, j| ((i * n + j) as f64 * 0.37).sin());
    p.bl = DVector::from_element(9, -0.3);
    p.bu = DVector::from_element(9, 0.4);
    p.lb = DVector::from_element(n, -0.5);
    p.ub = DVector::from_element(n, 0.6);
    let mut a = DenseSolver::new(&p, DenseSettings::default()).unwrap();
    let mut b = a.clone();
    for k in 0..30 {
        let f: Vec<f64> = (0..n)
            .map(|i| 3.0 * ((k * 7 + i) as f64 * 0.9).cos())
            .collect();
        a.update_linear(&f).unwrap();
        b.update_linear(&f).unwrap();
        p.f = DVector::from_vec(f);
        let (ia, ib) = (a.run_k::<false>(), b.run_k::<true>());
        assert_eq!(ia.status, ib.status, "qp {k}");
        assert_eq!(a.active, b.active, "qp {k}");
        for (x, y) in a.solution().iter().zip(b.solution()) {
            // different rounding of O(n^2) sums of O(1) terms
            assert!((x - y).abs() < 1e-12, "qp {k}: {x} vs {y}");
        }
        for s in [&a, &b] {
            let r = kkt_residuals(&p, s.solution(), s.multipliers());
            assert!(r.max() < 1e-9, "qp {k}: {r:?}");
        }
    }
}
