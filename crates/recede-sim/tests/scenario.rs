//! Scenario files: the shipped ones build and run; malformed ones give errors
//! that name the file, the line and the key.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::scenario::Scenario;
use recede_sim::sim::simulate;
use recede_sim::SimError;
use std::path::Path;

const GOOD: &str = include_str!("../../../scenarios/pendulum-linear.toml");

fn error_of(src: &str) -> SimError {
    let path = Path::new("bad.toml");
    match Scenario::parse(src, path) {
        Err(e) => e,
        Ok(sc) => match sc.build(src, path) {
            Err(e) => e,
            Ok(_) => panic!("accepted:\n{src}"),
        },
    }
}

/// Asserts the error is a scenario error at `line` about `key`.
fn assert_at(src: &str, line: usize, key: &str) {
    let e = error_of(src);
    let msg = e.to_string();
    match &e {
        SimError::Scenario {
            path,
            line: l,
            key: k,
            ..
        } => {
            assert_eq!(path, Path::new("bad.toml"), "{msg}");
            assert_eq!((*l, k.as_str()), (line, key), "{msg}");
        }
        other => panic!("not a scenario error: {other}"),
    }
    assert!(
        msg.starts_with(&format!("bad.toml:{line}: key `{key}`")),
        "{msg}"
    );
}

fn line_containing(src: &str, needle: &str) -> usize {
    src.lines().position(|l| l.contains(needle)).unwrap() + 1
}

#[test]
fn shipped_scenarios_build_and_run() {
    for name in [
        "pendulum-linear",
        "pendulum-constrained",
        "pendulum-linear-basis",
        "pendulum-swingup",
        "pendulum-swingup-constrained",
        "heli-q1",
    ] {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"));
        let (sc, src) = Scenario::load(&path).unwrap();
        let mut b = sc.build(&src, &path).unwrap();
        let r = simulate(
            b.plant.as_mut(),
            b.controller.as_mut(),
            b.reference.as_ref(),
            2.0,
        )
        .unwrap();
        let ts = b.controller.dt();
        assert_eq!(r.t.len(), (2.0 / ts).round() as usize + 1, "{name}");
        assert_eq!(r.failures, 0, "{name}");
    }
}

#[test]
fn a_negative_horizon_names_its_line_and_key() {
    let src = GOOD.replace("\nhorizon = 40", "\nhorizon = -3");
    assert_at(
        &src,
        line_containing(&src, "horizon = -3"),
        "controller.horizon",
    );
}

#[test]
fn a_zero_horizon_names_controller_horizon() {
    let src = GOOD.replace("\nhorizon = 40", "\nhorizon = 0");
    assert_at(
        &src,
        line_containing(&src, "horizon = 0"),
        "controller.horizon",
    );
}

#[test]
fn wrong_weight_lengths_and_signs_name_the_key() {
    let src = GOOD.replace("q = [1.0, 1.0, 1.0, 1.0]", "q = [1.0, 1.0]");
    assert_at(
        &src,
        line_containing(&src, "q = [1.0, 1.0]"),
        "controller.q",
    );
    let src = GOOD.replace("r = [1.0]", "r = [-1.0]");
    assert_at(&src, line_containing(&src, "r = [-1.0]"), "controller.r");
}

#[test]
fn a_wrong_initial_state_names_the_plant_key() {
    let src = GOOD.replace(
        "initial_state = [0.0, 0.0, 0.5235987755982988, 0.0]",
        "initial_state = [0.0, 0.0, 0.5]",
    );
    assert_at(
        &src,
        line_containing(&src, "initial_state"),
        "plant.initial_state",
    );
}

#[test]
fn an_unknown_key_and_a_bad_backend_are_errors() {
    let src = GOOD.replace("r = [1.0]", "r = [1.0]\nhorizn = 3");
    assert_at(&src, line_containing(&src, "horizn"), "controller.horizn");
    let c = include_str!("../../../scenarios/pendulum-constrained.toml");
    let src = c.replace("backend = \"builtin\"", "backend = \"gurobi\"");
    let e = error_of(&src).to_string();
    assert!(
        e.contains("bad.toml:") && e.contains("controller.constraints") && e.contains("gurobi"),
        "{e}"
    );
}

#[test]
fn crossed_limits_are_an_error() {
    let c = include_str!("../../../scenarios/pendulum-constrained.toml");
    let src = c.replace(
        "y_max = [6.0, inf, inf, inf]",
        "y_max = [-7.0, inf, inf, inf]",
    );
    let e = error_of(&src).to_string();
    assert!(e.contains("bad.toml:") && e.contains("controller"), "{e}");
}

#[test]
fn the_nonlinear_controller_takes_the_basis_key() {
    let src = include_str!("../../../scenarios/pendulum-swingup.toml").replace(
        "angle_outputs = [2]",
        "angle_outputs = [2]\nbasis = { kind = \"legendre\", counts = 8 }",
    );
    let path = Path::new("swingup-basis.toml");
    let sc = Scenario::parse(&src, path).unwrap();
    let mut b = sc.build(&src, path).unwrap();
    let r = simulate(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        1.0,
    )
    .unwrap();
    // 8 coefficients instead of 20 pulses: the plan is their expansion, so it
    // is smooth; the run itself must simply work (1 s, 11 samples).
    assert_eq!(r.t.len(), 11);
    assert!(r.u.iter().all(|u| u[0].is_finite()));
    // A count above the control horizon is an error naming the key.
    let bad = src.replace("counts = 8", "counts = 30");
    let sc = Scenario::parse(&bad, path).unwrap();
    let e = sc
        .build(&bad, path)
        .err()
        .expect("30 > m = 20 must be rejected")
        .to_string();
    assert!(e.contains("controller"), "{e}");
}
