//! Parafoil benchmarks: one control step of the docs/models.md §3 controller (micro)
//! and the whole Table 9.1 study (case study: 32 drop points x 3
//! look-aheads x with/without LIDAR = 192 drops, measured profiles scaled to
//! 7.1 ft/s, in parallel on all cores).
//!
//! `cargo bench -p recede-sim --bench parafoil -- control_step` for the
//! micro benchmark alone; the study takes about 10 s per iteration on a
//! 2-core machine (10 samples).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use recede_plants::parafoil::Parafoil;
use recede_plants::wind::WindProfile;
use recede_sim::parafoil::study::{
    Center, InitialHeading, Pairing, PointsSpec, Study, StudySpec, WindsSpec,
};
use recede_sim::parafoil::{Guidance, NmpcGuidance, NmpcGuidanceSettings};
use std::hint::black_box;
use std::path::PathBuf;

fn control_step(c: &mut Criterion) {
    let p = Parafoil::new(Default::default()).expect("default parafoil");
    let preview =
        WindProfile::new(vec![700.0, 1000.0], vec![5.0, 12.0], vec![-3.0, 2.0]).expect("profile");
    let x = Parafoil::initial_state(-2500.0, 300.0, 1000.0, 0.3);
    let mut group = c.benchmark_group("parafoil_control_step");
    for look_ahead in [100.0, 200.0, 300.0] {
        let mut g =
            NmpcGuidance::new(&p, look_ahead, NmpcGuidanceSettings::default()).expect("controller");
        let mut u = [0.0; 2];
        group.bench_with_input(
            BenchmarkId::from_parameter(look_ahead),
            &look_ahead,
            |b, _| {
                b.iter(|| {
                    g.command(0.0, black_box(&x), [8.0, 1.0], &preview, &mut u)
                        .expect("control");
                    black_box(u[0])
                })
            },
        );
    }
    group.finish();
}

fn table_9_1_study(c: &mut Criterion) {
    let winds = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/winds");
    let spec = StudySpec {
        name: Some("table-9.1".into()),
        description: None,
        parafoil: Default::default(),
        points: PointsSpec {
            center: Center::Target,
            heading: InitialHeading::Target,
            ..PointsSpec::default()
        },
        winds: WindsSpec {
            files: vec![winds],
            scale_to_mean: Some(7.1),
            pairing: Pairing::PerPoint,
            ..WindsSpec::default()
        },
        lidar: Default::default(),
        seeds: vec![0],
        guidance: Default::default(),
    };
    let study = Study::new(spec, &PathBuf::from(".")).expect("study");
    assert_eq!(study.cases.len(), 192);
    let mut group = c.benchmark_group("parafoil_study");
    group.sample_size(10);
    group.bench_function("table_9_1_192_drops", |b| {
        b.iter(|| black_box(study.run(&|_| {}).expect("study").len()))
    });
    group.finish();
}

criterion_group!(benches, control_step, table_9_1_study);
criterion_main!(benches);
