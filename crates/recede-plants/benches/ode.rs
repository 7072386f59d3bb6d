//! One right-hand-side evaluation of the exothermic CSTR (scenarios/cstr-*.toml):
//! the compiled expressions of an `ode` plant against the same function in Rust.
//! `cargo bench -p recede-plants --bench ode`.

use criterion::{criterion_group, criterion_main, Criterion};
use recede::Dynamics;
use recede_plants::ode::{OdeModel, OdeSpec};
use std::hint::black_box;

const P: [(&str, f64); 10] = [
    ("q", 100.0),
    ("V", 100.0),
    ("CAf", 1.0),
    ("Tf", 350.0),
    ("rho", 1000.0),
    ("Cp", 0.239),
    ("dH", -5.0e4),
    ("EoR", 8750.0),
    ("k0", 7.2e10),
    ("UA", 5.0e4),
];

fn rust_rhs(x: &[f64], u: &[f64], dx: &mut [f64]) {
    let (q, v, caf, tf, rho, cp, dh, eor, k0, ua) = (
        100.0, 100.0, 1.0, 350.0, 1000.0, 0.239, -5.0e4, 8750.0, 7.2e10, 5.0e4,
    );
    let (ca, t) = (x[0], x[1]);
    let r = k0 * (-eor / t).exp() * ca;
    dx[0] = q / v * (caf - ca) - r;
    dx[1] = q / v * (tf - t) + (-dh) / (rho * cp) * r + ua / (v * rho * cp) * (u[0] - t);
}

fn bench(c: &mut Criterion) {
    let spec = OdeSpec {
        states: vec!["CA".into(), "T".into()],
        inputs: vec!["Tc".into()],
        params: P.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
        rhs: vec![
            "q/V*(CAf - CA) - k0*exp(-EoR/T)*CA".into(),
            "q/V*(Tf - T) + (-dH)/(rho*Cp)*k0*exp(-EoR/T)*CA + UA/(V*rho*Cp)*(Tc - T)".into(),
        ],
        outputs: None,
    };
    let model = match OdeModel::new(&spec) {
        Ok(m) => m,
        Err(e) => panic!("the CSTR compiles: {e}"),
    };
    let (x, u) = ([0.8, 330.0], [300.0]);
    let (mut a, mut b) = ([0.0; 2], [0.0; 2]);
    model.rhs(0.0, &x, &u, &[], &mut a);
    rust_rhs(&x, &u, &mut b);
    // Same operations in the same order up to the folding of the constants:
    // equal to a few ulps.
    assert!(
        (a[0] - b[0]).abs() <= 1e-12 * b[0].abs().max(1.0),
        "{a:?} {b:?}"
    );
    assert!(
        (a[1] - b[1]).abs() <= 1e-12 * b[1].abs().max(1.0),
        "{a:?} {b:?}"
    );
    let mut g = c.benchmark_group("cstr_rhs");
    g.bench_function("compiled_expressions", |bch| {
        let mut dx = [0.0; 2];
        bch.iter(|| {
            model.rhs(0.0, black_box(&x), black_box(&u), &[], &mut dx);
            black_box(dx)
        })
    });
    g.bench_function("rust", |bch| {
        let mut dx = [0.0; 2];
        bch.iter(|| {
            rust_rhs(black_box(&x), black_box(&u), &mut dx);
            black_box(dx)
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
