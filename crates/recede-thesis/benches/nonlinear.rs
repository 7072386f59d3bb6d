//! One control step of the Chapter 7 nonlinear MPC swing-up controller
//! (`cargo bench -p recede-thesis --bench nonlinear`), from a fixed mid-swing
//! state: 20 pulses, a Legendre basis of 10, and 20 pulses with |x| <= 2 ft
//! (a QP); sequential lanes, and 20 pulses with 10 prediction substeps on
//! the calling thread against the rayon pool.
#![allow(clippy::unwrap_used)] // bench code: a failed unwrap is a failed bench

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use recede::basis::{BasisKind, BasisSpec};
use recede::nonlinear::{NonlinearMpcSettings, Parallelism};
use recede::Controller;
use recede_thesis::experiments::nonlinear_ch7::{cart_limits, swingup_mpc, swingup_settings};
use std::hint::black_box;
use std::time::Duration;

fn step(c: &mut Criterion) {
    let x = [0.5, 1.0, 2.5, -1.0];
    let seq = NonlinearMpcSettings {
        parallel: Parallelism::Sequential,
        ..swingup_settings()
    };
    let cases = [
        ("pulses", seq.clone()),
        (
            "legendre10",
            NonlinearMpcSettings {
                basis: Some(BasisSpec::new(BasisKind::Legendre, 10)),
                ..seq.clone()
            },
        ),
        (
            "pulses_x2ft",
            NonlinearMpcSettings {
                constraints: Some(cart_limits(2.0)),
                ..seq.clone()
            },
        ),
        (
            "pulses_substeps10_sequential",
            NonlinearMpcSettings {
                substeps: 10,
                ..seq.clone()
            },
        ),
        (
            "pulses_substeps10_parallel",
            NonlinearMpcSettings {
                substeps: 10,
                parallel: Parallelism::Parallel,
                ..seq
            },
        ),
    ];
    let mut g = c.benchmark_group("nonlinear_step");
    g.measurement_time(Duration::from_secs(2));
    g.warm_up_time(Duration::from_millis(500));
    for (name, settings) in cases {
        let mut mpc = swingup_mpc(settings).unwrap();
        g.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                let out = mpc.control(0.0, black_box(&x), &[0.0; 4], &[]).unwrap();
                black_box(out.u[0])
            })
        });
    }
    g.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
