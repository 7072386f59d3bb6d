//! Benchmarks on the Chapter 3.5 pendulum (`cargo bench -p recede-thesis --bench pendulum`):
//!
//! - `condense/l`: building Psi, Theta, Phi and the least-squares gain for l = m;
//! - `step_unconstrained/40`: one unconstrained control step (l = m = 40);
//! - `qp_sequence/<backend>/<l>`: one QP of a recorded closed-loop sequence
//!   (|x| <= 6 ft from 30 deg, l = m = 10 and 40), solved in order and
//!   warm-started from the previous one; the time is per QP.
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed bench

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
use recede::qp::{make_solver, Backend, QpSolver};
use recede::Controller;
use recede_sim::qpseq::{QpRecorder, QpSequence};
use recede_sim::sim::{simulate_observed, Constant};
use recede_thesis::experiments::common::{pendulum_model, pendulum_plant, DEG};
use recede_thesis::experiments::constrained::{constrained_pendulum_mpc, position_limits};
use std::hint::black_box;
use std::time::Duration;

fn record(l: usize) -> QpSequence {
    let mut mpc = constrained_pendulum_mpc(
        l,
        l,
        Some(position_limits(6.0, true, Backend::Builtin)),
        false,
    )
    .unwrap();
    let mut plant = pendulum_plant(&[0.0, 0.0, 30.0 / DEG, 0.0], 0.1).unwrap();
    let mut rec = QpRecorder::default();
    simulate_observed(
        &mut plant,
        &mut mpc,
        &Constant(vec![0.0; 4]),
        10.0,
        &mut |_, c| rec.push(&c.last_qp().unwrap()),
    )
    .unwrap();
    rec.finish().unwrap()
}

/// Data of every QP, unpacked once so that the timed loop only passes slices.
struct Unpacked {
    f: Vec<Vec<f64>>,
    lb: Vec<Vec<f64>>,
    ub: Vec<Vec<f64>>,
    bl: Vec<Vec<f64>>,
    bu: Vec<Vec<f64>>,
}

fn unpack(seq: &QpSequence) -> Unpacked {
    let mut u = Unpacked {
        f: vec![],
        lb: vec![],
        ub: vec![],
        bl: vec![],
        bu: vec![],
    };
    for k in 0..seq.len() {
        let p = seq.problem(k).unwrap();
        u.f.push(p.f.as_slice().to_vec());
        u.lb.push(p.lb.as_slice().to_vec());
        u.ub.push(p.ub.as_slice().to_vec());
        u.bl.push(p.bl.as_slice().to_vec());
        u.bu.push(p.bu.as_slice().to_vec());
    }
    u
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("condense");
    g.sample_size(20).measurement_time(Duration::from_secs(2));
    for l in [10usize, 40, 80] {
        let model = pendulum_model(0.1).unwrap();
        g.bench_with_input(BenchmarkId::from_parameter(l), &l, |b, &l| {
            b.iter(|| {
                let s = LinearMpcSettings::new(l, Weights::diagonal(&[1.0; 4], &[1.0]));
                black_box(LinearMpc::new(model.clone(), s).unwrap())
            })
        });
    }
    g.finish();

    let mut g = c.benchmark_group("step_unconstrained");
    g.sample_size(50).measurement_time(Duration::from_secs(2));
    let mut mpc = LinearMpc::new(
        pendulum_model(0.1).unwrap(),
        LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0])),
    )
    .unwrap();
    let r = vec![0.0; 160];
    let x = [0.1, 0.0, 0.2, 0.0];
    g.bench_function("40", |b| {
        b.iter(|| black_box(mpc.control(0.0, &x, &r, &[]).unwrap().u[0]))
    });
    g.finish();

    let mut g = c.benchmark_group("qp_sequence");
    g.sample_size(30)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(500));
    for l in [10usize, 40] {
        let seq = record(l);
        let data = unpack(&seq);
        let first = seq.problem(0).unwrap();
        for backend in [Backend::Builtin, Backend::Clarabel, Backend::Osqp] {
            if !backend.is_available() {
                continue;
            }
            let mut s = make_solver(backend, &first).unwrap();
            let mut k = 0usize;
            g.bench_with_input(BenchmarkId::new(backend.name(), l), &l, |b, _| {
                b.iter(|| {
                    let i = k % data.f.len();
                    k += 1;
                    let s: &mut dyn QpSolver = s.as_mut();
                    s.update_linear(&data.f[i]).unwrap();
                    s.update_bounds(&data.lb[i], &data.ub[i], &data.bl[i], &data.bu[i])
                        .unwrap();
                    black_box(s.solve())
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
