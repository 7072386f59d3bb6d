//! Seeded random QP generators shared by the QP integration tests.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recede::qp::QpProblem;

/// A seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

fn uni(r: &mut ChaCha8Rng) -> f64 {
    r.random_range(-1.0..1.0)
}

/// Random SPD matrix with condition number about `cond` (Q diag(e) Q').
pub fn spd(r: &mut ChaCha8Rng, n: usize, cond: f64) -> DMatrix<f64> {
    let m = DMatrix::from_fn(n, n, |_, _| uni(r));
    let q = m.qr().q();
    let e = DVector::from_fn(n, |i, _| {
        let t = if n > 1 {
            i as f64 / (n - 1) as f64
        } else {
            0.0
        };
        cond.powf(t)
    });
    let h = &q * DMatrix::from_diagonal(&e) * q.transpose();
    (&h + h.transpose()) * 0.5
}

/// How the rows of a random problem are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Independent random rows and bounds around a feasible point.
    Generic,
    /// Duplicates, linear combinations, zero rows, equality rows.
    Degenerate,
    /// Many constraints exactly active at one point (more than n).
    Vertex,
}

/// A feasible random QP with n variables and m rows, built around a random
/// feasible point.
pub fn feasible(r: &mut ChaCha8Rng, n: usize, m: usize, cond: f64, shape: Shape) -> QpProblem {
    let h = spd(r, n, cond);
    let x0 = DVector::from_fn(n, |_, _| 2.0 * uni(r));
    let f = DVector::from_fn(n, |_, _| 10.0 * uni(r));
    let mut a = DMatrix::zeros(m, n);
    for i in 0..m {
        let kind = r.random_range(0..10);
        if shape == Shape::Degenerate && i > 0 && kind < 3 {
            // duplicate or scaled copy of an earlier row
            let src = r.random_range(0..i);
            let s = if kind == 0 {
                1.0
            } else {
                0.5 + r.random_range(0.0..2.0)
            };
            for j in 0..n {
                a[(i, j)] = s * a[(src, j)];
            }
        } else if shape == Shape::Degenerate && i > 1 && kind < 5 {
            // a linear combination of two earlier rows
            let (p, q) = (r.random_range(0..i), r.random_range(0..i));
            let (s, t) = (uni(r), uni(r));
            for j in 0..n {
                a[(i, j)] = s * a[(p, j)] + t * a[(q, j)];
            }
        } else if shape == Shape::Degenerate && kind == 5 {
            // zero row (its bounds straddle 0)
        } else {
            for j in 0..n {
                a[(i, j)] = uni(r);
            }
        }
    }
    let ax = &a * &x0;
    let mut bl = DVector::from_element(m, f64::NEG_INFINITY);
    let mut bu = DVector::from_element(m, f64::INFINITY);
    for i in 0..m {
        let kind = r.random_range(0..6);
        let (w1, w2) = if shape == Shape::Vertex {
            (0.0, 0.0)
        } else {
            (r.random_range(0.0..1.0), r.random_range(0.0..1.0))
        };
        match kind {
            0 => bl[i] = ax[i] - w1,
            1 => bu[i] = ax[i] + w2,
            2 | 3 => {
                bl[i] = ax[i] - w1;
                bu[i] = ax[i] + w2;
            }
            4 if shape == Shape::Degenerate => {
                bl[i] = ax[i];
                bu[i] = ax[i];
            }
            _ => {
                if shape == Shape::Vertex {
                    bl[i] = ax[i];
                }
            }
        }
    }
    let mut lb = DVector::from_element(n, f64::NEG_INFINITY);
    let mut ub = DVector::from_element(n, f64::INFINITY);
    for j in 0..n {
        let kind = r.random_range(0..6);
        let w = if shape == Shape::Vertex {
            0.0
        } else {
            r.random_range(0.0..2.0)
        };
        match kind {
            0 => lb[j] = x0[j] - w,
            1 => ub[j] = x0[j] + w,
            2 | 3 => {
                lb[j] = x0[j] - w;
                ub[j] = x0[j] + r.random_range(0.0..2.0);
            }
            4 if shape == Shape::Degenerate => {
                lb[j] = x0[j];
                ub[j] = x0[j];
            }
            _ => {}
        }
    }
    QpProblem {
        h,
        f,
        a,
        bl,
        bu,
        lb,
        ub,
    }
}

/// Makes a feasible problem infeasible in one of three ways, chosen by `how`.
pub fn make_infeasible(r: &mut ChaCha8Rng, p: &mut QpProblem, how: usize) {
    let n = p.n();
    let row = DVector::from_fn(n, |_, _| uni(r));
    let c = uni(r);
    let gap = 0.1 + r.random_range(0.0..1.0);
    let add = |p: &mut QpProblem, a: &DVector<f64>, lo: f64, hi: f64| {
        let m = p.m();
        let mut an = DMatrix::zeros(m + 1, n);
        an.view_mut((0, 0), (m, n)).copy_from(&p.a);
        for j in 0..n {
            an[(m, j)] = a[j];
        }
        p.a = an;
        p.bl = p.bl.push(lo);
        p.bu = p.bu.push(hi);
    };
    match how % 3 {
        0 => {
            // a'x >= c + gap and 2 a'x <= 2 c (a scaled copy)
            add(p, &row, c + gap, f64::INFINITY);
            add(p, &(&row * 2.0), f64::NEG_INFINITY, 2.0 * c);
        }
        1 => {
            // sum x >= sum ub + gap with all ub finite
            for j in 0..n {
                if !p.ub[j].is_finite() {
                    p.ub[j] = p.lb[j].max(0.0) + 1.0;
                }
            }
            let s: f64 = p.ub.iter().sum();
            add(p, &DVector::from_element(n, 1.0), s + gap, f64::INFINITY);
        }
        _ => {
            // an equality row and an inequality row on the same normal that excludes it
            add(p, &row, c, c);
            add(p, &(&row * -0.5), f64::NEG_INFINITY, -0.5 * (c + gap));
            // -0.5 a'x <= -0.5 (c + gap)  <=>  a'x >= c + gap, contradicting a'x = c
        }
    }
}
