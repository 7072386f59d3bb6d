//! Parafoil drops under the docs/models.md §3 controller: landing without wind, the
//! LIDAR finding of 9.4 on a small sweep, study files.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns unwrap too

use recede_plants::lidar::LidarSettings;
use recede_plants::parafoil::{Parafoil, ParafoilParams};
use recede_plants::wind::WindProfile;
use recede_sim::parafoil::study::{
    mean_miss, summarise, LidarSpec, PointsSpec, Study, StudySpec, WindsSpec,
};
use recede_sim::parafoil::{
    fly, DropSettings, DropStart, GuidanceSpec, NmpcGuidance, NmpcGuidanceSettings,
};
use recede_sim::SimError;
use std::path::Path;

fn parafoil() -> Parafoil {
    Parafoil::new(ParafoilParams::default()).unwrap()
}

fn drop_no_wind(north: f64) -> f64 {
    let p = parafoil();
    let mut g = NmpcGuidance::new(&p, 200.0, NmpcGuidanceSettings::default()).unwrap();
    let start = DropStart {
        north,
        east: 0.0,
        altitude: 1000.0,
        heading: 0.0,
    };
    let r = fly(
        &p,
        &WindProfile::constant(0.0, 0.0),
        start,
        LidarSettings::perfect(200.0),
        0,
        &mut g,
        DropSettings::default(),
    )
    .unwrap();
    // Touchdown is at t = 1000 / v0 exactly (constant sink rate).
    assert!((r.touchdown.t - 1000.0 / 10.04).abs() < 1e-9);
    r.miss()
}

/// No wind, target straight ahead, released at 1000 ft heading at it: from
/// 2244 ft south (on the radius reference for 1000 ft) and from 1000 ft
/// south (1244 ft of range to lose by turning) the parafoil lands within
/// 150 ft (measured 91 and 90 ft: the radius weight is small against the
/// control weight R = 100, and the controller re-plans every 1 s). The bound
/// leaves room for round-off changes in the solver, not for a different
/// behaviour (a drop that misses the final turn lands 500+ ft away).
#[test]
fn no_wind_target_ahead_lands_close() {
    let on_reference = drop_no_wind(-2244.0);
    assert!(
        on_reference < 150.0,
        "miss {on_reference} ft from 2244 ft south"
    );
    let close = drop_no_wind(-1000.0);
    assert!(close < 150.0, "miss {close} ft from 1000 ft south");
}

/// The thesis's central finding (9.4) on a small sweep: 32 drop points in
/// a 20 ft/s constant wind, L = 100 and 300 ft. With a perfect LIDAR the
/// mean miss does not grow with the look-ahead; without LIDAR (zero wind in
/// the predictor) it does, and LIDAR beats no LIDAR at both look-aheads.
///
/// Run with a Legendre basis of round(l/4) coefficients. With the
/// default round(l/2) the no-LIDAR mean at L = 100 ft is dominated by one
/// outlier drop (1230 ft; the median still grows with L): see the
/// `parafoil-basis` experiment. The drops are deterministic; the margins
/// (10 % and 20 %) are far from the measured ratios (0.92 and 1.52).
#[test]
fn lidar_finding_on_a_small_sweep() {
    let spec = StudySpec {
        name: Some("finding".into()),
        description: None,
        parafoil: ParafoilParams::default(),
        points: PointsSpec::default(),
        winds: WindsSpec {
            constant_speeds: vec![20.0],
            ..WindsSpec::default()
        },
        lidar: LidarSpec {
            look_ahead: vec![100.0, 300.0],
            ..LidarSpec::default()
        },
        seeds: vec![0],
        guidance: GuidanceSpec::Nmpc(NmpcGuidanceSettings {
            basis_divisor: 4.0,
            ..Default::default()
        }),
    };
    let study = Study::new(spec, Path::new(".")).unwrap();
    assert_eq!(study.cases.len(), 32 * 2 * 2);
    let records = study.run(&|_| {}).unwrap();
    let rows = summarise(&study, &records);
    let m = |l: f64, lidar: bool| mean_miss(&rows, "const 20 ft/s", l, lidar);
    let (n100, n300, y100, y300) = (
        m(100.0, false),
        m(300.0, false),
        m(100.0, true),
        m(300.0, true),
    );
    eprintln!("no LIDAR {n100:.1} -> {n300:.1}, LIDAR {y100:.1} -> {y300:.1}");
    assert!(y300 <= 1.1 * y100, "with LIDAR: {y100} -> {y300}");
    assert!(n300 > 1.2 * n100, "without LIDAR: {n100} -> {n300}");
    assert!(y100 < n100 && y300 < n300);
}

#[test]
fn study_files_parse_and_errors_name_line_and_key() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    for f in [
        "parafoil-constant.toml",
        "parafoil-realistic.toml",
        "parafoil-lidar-errors.toml",
    ] {
        let path = root.join(f);
        let (spec, _) = StudySpec::load(&path).unwrap();
        let study = Study::new(spec, path.parent().unwrap()).unwrap();
        assert!(!study.cases.is_empty(), "{f}");
    }
    let src = "name = \"x\"\n[winds]\nconstant_speeds = [10.0]\n[lidar]\nlook_ahead = [-5.0]\n";
    match StudySpec::parse(src, Path::new("s.toml")).unwrap_err() {
        SimError::Scenario { line, key, .. } => assert_eq!((line, key.as_str()), (4, "lidar")),
        e => panic!("{e}"),
    }
    let src = "[winds]\nconstant_speeds = [10.0]\nspeed = 3\n";
    let e = StudySpec::parse(src, Path::new("s.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("s.toml:3:") && e.contains("speed"), "{e}");
    // A bad wind file is reported with its file, line and column.
    let dir = std::env::temp_dir().join("recede-study-badwind");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("w.csv"),
        "z_agl_ft,w_north_ftps,w_east_ftps\n0,1,2\n5,x,2\n",
    )
    .unwrap();
    let spec = StudySpec::parse("[winds]\nfiles = [\"w.csv\"]\n", Path::new("s.toml")).unwrap();
    let e = Study::new(spec, &dir).unwrap_err().to_string();
    assert!(e.contains("w.csv:3: column 2 (w_north_ftps)"), "{e}");
}
