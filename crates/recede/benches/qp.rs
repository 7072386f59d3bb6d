//! QP micro-benchmarks: a warm-started sequence of slowly drifting MPC-like
//! QPs (condensed double integrator: horizon n, input bounds, position rows),
//! built-in solver against the peer backends.
//!
//! `cargo bench -p recede --bench qp` (add `--features osqp` for OSQP).
//!
//! `pendulum_l40_x6` replays the recorded sequence the repository ships
//! (`data/qp/pendulum-l40-x6.json`: 101 QPs of the constrained pendulum MPC,
//! n = 40, 39 rows) warm-started in order, plainly and with the working set
//! shifted one row per step as the controller does; one iteration is the
//! whole sequence. Per-QP median/p99/max: `recede bench qp` on the same file.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{DMatrix, DVector};
use recede::qp::{
    make_solver, Backend, ConstraintKind, ConstraintRef, DenseSettings, DenseSolver, QpProblem,
    QpSolver,
};
use std::hint::black_box;
use std::time::Duration;

/// Condensed MPC of a double integrator (dt = 0.1) over n steps:
/// minimise sum p_k^2 + 0.01 u_k^2, |u| <= 0.5, |p_k| <= 1.
struct Mpc {
    theta: DMatrix<f64>,
    psi: DMatrix<f64>,
    problem: QpProblem,
}

impl Mpc {
    fn new(n: usize) -> Self {
        let dt = 0.1;
        let theta = DMatrix::from_fn(n, n, |k, j| {
            if j <= k {
                dt * dt * ((k - j) as f64 + 0.5)
            } else {
                0.0
            }
        });
        let psi = DMatrix::from_fn(n, 2, |k, c| if c == 0 { 1.0 } else { (k + 1) as f64 * dt });
        let h = theta.transpose() * &theta * 2.0 + DMatrix::identity(n, n) * 0.02;
        let mut problem = QpProblem::unconstrained(h, DVector::zeros(n));
        problem.lb = DVector::from_element(n, -0.5);
        problem.ub = DVector::from_element(n, 0.5);
        problem.a = theta.clone();
        problem.bl = DVector::zeros(n);
        problem.bu = DVector::zeros(n);
        let mut m = Mpc {
            theta,
            psi,
            problem,
        };
        let (f, bl, bu) = m.data(0);
        m.problem.f = DVector::from_vec(f);
        m.problem.bl = DVector::from_vec(bl);
        m.problem.bu = DVector::from_vec(bu);
        m
    }

    /// f, bl, bu at step k of the drifting initial state.
    fn data(&self, k: usize) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
        let t = k as f64 * 0.02;
        let x0 = DVector::from_vec(vec![1.2 * t.sin(), 0.024 * t.cos()]);
        let free = &self.psi * x0;
        let f = (self.theta.transpose() * &free) * 2.0;
        let bl = free.map(|v| -1.0 - v);
        let bu = free.map(|v| 1.0 - v);
        (
            f.as_slice().to_vec(),
            bl.as_slice().to_vec(),
            bu.as_slice().to_vec(),
        )
    }
}

type Step = (Vec<f64>, Vec<f64>, Vec<f64>);

fn run(s: &mut dyn QpSolver, p: &QpProblem, seq: &[Step], k: &mut usize) {
    let (f, bl, bu) = &seq[*k % seq.len()];
    *k += 1;
    s.update_linear(f).expect("ok");
    s.update_bounds(p.lb.as_slice(), p.ub.as_slice(), bl, bu)
        .expect("ok");
    black_box(s.solve());
}

/// The shipped sequence: the problem of QP 0 and every QP's (f, lb, ub, bl, bu).
fn recorded() -> (QpProblem, Vec<[Vec<f64>; 5]>) {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../data/qp/pendulum-l40-x6.json"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let mat = |key: &str| {
        let m = &v[key];
        let (r, c) = (
            m["rows"].as_u64().unwrap() as usize,
            m["cols"].as_u64().unwrap() as usize,
        );
        let d: Vec<f64> = m["data"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        DMatrix::from_row_slice(r, c, &d)
    };
    let vec = |q: &serde_json::Value, key: &str, inf: f64| -> Vec<f64> {
        q[key]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap_or(inf))
            .collect()
    };
    let qps: Vec<[Vec<f64>; 5]> = v["qps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|q| {
            [
                vec(q, "f", 0.0),
                vec(q, "lb", f64::NEG_INFINITY),
                vec(q, "ub", f64::INFINITY),
                vec(q, "A_lower", f64::NEG_INFINITY),
                vec(q, "A_upper", f64::INFINITY),
            ]
        })
        .collect();
    let mut p = QpProblem::unconstrained(mat("H"), DVector::from_vec(qps[0][0].clone()));
    p.a = mat("A");
    p.lb = DVector::from_vec(qps[0][1].clone());
    p.ub = DVector::from_vec(qps[0][2].clone());
    p.bl = DVector::from_vec(qps[0][3].clone());
    p.bu = DVector::from_vec(qps[0][4].clone());
    (p, qps)
}

fn bench_recorded(c: &mut Criterion) {
    let (p, qps) = recorded();
    let mut g = c.benchmark_group("pendulum_l40_x6");
    g.sample_size(30)
        .measurement_time(Duration::from_secs(3))
        .warm_up_time(Duration::from_millis(500));
    for shifted in [false, true] {
        let mut s = DenseSolver::new(&p, DenseSettings::default()).expect("valid");
        let mut active = Vec::with_capacity(p.n() + p.m());
        let mut moved = Vec::with_capacity(p.n() + p.m());
        let name = if shifted {
            "builtin_shifted"
        } else {
            "builtin"
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                s.reset();
                for (k, [f, lb, ub, bl, bu]) in qps.iter().enumerate() {
                    s.update_linear(f).expect("ok");
                    s.update_bounds(lb, ub, bl, bu).expect("ok");
                    if shifted && k > 0 {
                        s.active_set_into(&mut active);
                        moved.clear();
                        moved.extend(active.iter().filter_map(|c| {
                            let shift = usize::from(c.kind == ConstraintKind::Row);
                            c.index
                                .checked_sub(shift)
                                .map(|index| ConstraintRef { index, ..*c })
                        }));
                        s.set_active_set(&moved);
                    }
                    black_box(s.solve());
                }
            })
        });
    }
    g.finish();
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("qp_drift");
    g.sample_size(30)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    for n in [10usize, 40] {
        let mpc = Mpc::new(n);
        let seq: Vec<Step> = (0..400).map(|k| mpc.data(k)).collect();
        let p = &mpc.problem;
        let mut backends = vec![Backend::Builtin, Backend::Clarabel];
        if Backend::Osqp.is_available() {
            backends.push(Backend::Osqp);
        }
        for b in backends {
            let Ok(mut s) = make_solver(b, p) else {
                continue;
            };
            let mut k = 0;
            g.bench_with_input(BenchmarkId::new(b.name(), n), &n, |bch, _| {
                bch.iter(|| run(s.as_mut(), p, &seq, &mut k))
            });
        }
        let mut cold = DenseSolver::new(
            p,
            DenseSettings {
                warm_start: false,
                ..Default::default()
            },
        )
        .expect("valid");
        let mut k = 0;
        g.bench_with_input(BenchmarkId::new("builtin_cold", n), &n, |bch, _| {
            bch.iter(|| run(&mut cold, p, &seq, &mut k))
        });
        // the same problem again: the active set does not change
        let mut same = DenseSolver::new(p, DenseSettings::default()).expect("valid");
        same.solve();
        g.bench_with_input(BenchmarkId::new("builtin_unchanged", n), &n, |bch, _| {
            bch.iter(|| black_box(same.solve()))
        });
    }
    g.finish();
}

criterion_group!(benches, bench, bench_recorded);
criterion_main!(benches);
