//! The parafoil's yaw-rate model (docs/models.md §3) and the wind-profile files (docs/models.md §4).
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns unwrap too

use recede::integrate::{solve_reference, ReferenceSettings};
use recede::Dynamics;
use recede_plants::parafoil::{Parafoil, ParafoilParams, YAW_RATE};
use recede_plants::wind::WindProfile;
use recede_plants::PlantError;
use std::path::{Path, PathBuf};

fn parafoil() -> Parafoil {
    Parafoil::new(ParafoilParams::default()).unwrap()
}

/// The step response of psidot to u = 1 from the full model's right-hand
/// side (adaptive reference solver), against the ZOH of the state-space
/// realisation (exact for a step) and against the transfer function's
/// initial Markov parameters and DC gain.
#[test]
fn yaw_rate_step_response_and_dc_gain() {
    let p = parafoil();
    assert!((p.params().dc_gain() - 0.24).abs() < 1e-15);
    let times: Vec<f64> = (1..=100).map(|k| k as f64).collect();
    let x0 = Parafoil::initial_state(0.0, 0.0, 1e6, 0.0);
    let traj = solve_reference(
        &p,
        0.0,
        &x0,
        &[1.0],
        &[0.0, 0.0],
        &times,
        ReferenceSettings::default(),
    )
    .unwrap();
    let lin = p.yaw_rate_model().unwrap();
    for (k, t) in [1.0, 2.0, 5.0, 10.0, 30.0].iter().enumerate() {
        let d = lin.zoh(*t).unwrap();
        let s = &d.b; // x(t) from rest under a unit step = B_d
        let want = s[0];
        let got = traj[*t as usize - 1][YAW_RATE];
        // rtol 1e-10 reference against a matrix exponential: agree to 1e-9.
        assert!(
            (got - want).abs() < 1e-9,
            "case {k}: t = {t}: {got} vs {want}"
        );
    }
    // Poles -2.29 and -0.256 +- 0.256i: after 100 s the transient is e^-25 ~ 1e-11.
    let r100 = traj[99][YAW_RATE];
    assert!((r100 - 0.24).abs() < 1e-8, "psidot(100) = {r100}");
    // Heading grows like 0.24 t at steady state.
    let mut dx = [0.0; 7];
    p.rhs(0.0, &traj[99], &[1.0], &[0.0, 0.0], &mut dx);
    assert!((dx[3] - 0.24).abs() < 1e-8);
    // Short-time behaviour: psidot ~ b2 t + (b1 - a2 b2) t^2 / 2 (Markov parameters).
    let t = 1e-3;
    let early = solve_reference(
        &p,
        0.0,
        &x0,
        &[1.0],
        &[0.0, 0.0],
        &[t],
        ReferenceSettings::default(),
    )
    .unwrap();
    let series = 0.001 * t + (0.015 - 2.8 * 0.001) * t * t / 2.0;
    assert!((early[0][YAW_RATE] - series).abs() < 1e-11);
    // Saturation: u = 3 acts as u = 1.
    let sat = solve_reference(
        &p,
        0.0,
        &x0,
        &[3.0],
        &[0.0, 0.0],
        &[100.0],
        ReferenceSettings::default(),
    )
    .unwrap();
    assert!((sat[0][YAW_RATE] - r100).abs() < 1e-12);
}

fn repo_winds() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/winds")
}

#[test]
fn measured_profiles_load() {
    let mut n = 0;
    for entry in std::fs::read_dir(repo_winds()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "csv") {
            let w = WindProfile::load(&path).unwrap();
            assert!(w.altitudes().len() > 100, "{}", path.display());
            let m = w.mean_speed(0.0, 1000.0);
            // SOURCES.md: per-profile means over 0-1000 ft lie in 5.1..37.5 ft/s.
            assert!((4.5..38.5).contains(&m), "{}: mean {m}", path.display());
            n += 1;
        }
    }
    assert_eq!(n, 20);
}

fn parse_err(text: &str) -> (usize, String, String) {
    match WindProfile::parse(text, Path::new("w.csv")).unwrap_err() {
        PlantError::WindFile {
            file,
            line,
            column,
            reason,
        } => {
            assert_eq!(file, PathBuf::from("w.csv"));
            (line, column, reason)
        }
        e => panic!("unexpected error {e}"),
    }
}

#[test]
fn good_file_with_comments_extra_columns_and_any_order() {
    let text = "# c1\n# c2\nw_east_ftps,note,z_agl_ft,w_north_ftps\n1.0,,0,2.0\n3.0,x,100,4.0\n";
    let w = WindProfile::parse(text, Path::new("w.csv")).unwrap();
    assert_eq!(w.altitudes(), &[0.0, 100.0]);
    assert_eq!(w.at(50.0), [3.0, 2.0]);
}

#[test]
fn bad_files_name_file_line_and_column() {
    // Missing column: reported at the header line, naming the column.
    let (line, col, _) = parse_err("# x\nz_agl_ft,w_north_ftps\n0,1\n");
    assert_eq!((line, col.as_str()), (2, "w_east_ftps"));
    // Non-numeric cell.
    let (line, col, reason) = parse_err("z_agl_ft,w_north_ftps,w_east_ftps\n0,1,2\n10,abc,2\n");
    assert_eq!((line, col.as_str()), (3, "column 2 (w_north_ftps)"));
    assert!(reason.contains("abc"));
    // Heights not increasing.
    let (line, col, _) = parse_err("z_agl_ft,w_north_ftps,w_east_ftps\n0,1,2\n10,1,2\n10,1,2\n");
    assert_eq!((line, col.as_str()), (4, "column 1 (z_agl_ft)"));
    // A short row.
    let (line, col, _) = parse_err("z_agl_ft,w_north_ftps,w_east_ftps\n0,1\n");
    assert_eq!((line, col.as_str()), (2, "column 3 (w_east_ftps)"));
    // Empty file, and header only.
    let (line, col, _) = parse_err("");
    assert_eq!((line, col.as_str()), (1, "header"));
    let (line, _, reason) = parse_err("# only\nz_agl_ft,w_north_ftps,w_east_ftps\n");
    assert_eq!(line, 3);
    assert!(reason.contains("no data"));
    // The Display form is file:line: column: reason.
    let e = WindProfile::parse(
        "z_agl_ft,w_north_ftps,w_east_ftps\n0,1,nan\n",
        Path::new("w.csv"),
    )
    .unwrap_err()
    .to_string();
    assert!(e.starts_with("w.csv:2: column 3 (w_east_ftps): "), "{e}");
    // A missing file is an I/O error naming it.
    let e = WindProfile::load(Path::new("/nonexistent/w.csv")).unwrap_err();
    assert!(e.to_string().contains("/nonexistent/w.csv"));
}
