//! The nonlinear controller's `qp_path` key: a stagewise scenario builds and
//! runs a step; a forced stagewise path the problem does not fit is an
//! error at `controller.qp_path`.

use crate::error::SimError;
use crate::scenario::Scenario;
use std::path::Path;

const CSTR: &str = include_str!("../../../../../scenarios/cstr-nmpc.toml");

fn with(extra: &str) -> String {
    CSTR.replacen(
        "kind = \"nonlinear\"",
        &format!("kind = \"nonlinear\"\n{extra}"),
        1,
    )
}

fn build(src: &str) -> crate::error::Result<crate::scenario::Built> {
    let path = Path::new("qp-path.toml");
    Scenario::parse(src, path)?.build(src, path)
}

#[test]
fn the_nonlinear_qp_path_key_selects_the_stagewise_path() {
    for path in ["auto", "condensed", "stagewise"] {
        let src = with(&format!("qp_path = \"{path}\""));
        let mut b = build(&src).unwrap_or_else(|e| panic!("{path}: {e}"));
        let x = [0.877252946080967, 324.475443431599];
        let u = b
            .controller
            .control(0.0, &x, &[0.4999182859586551, 350.00552869021277], &[])
            .unwrap()
            .u[0];
        // The first control heads for the hotter reference at the rate
        // limit (300 K before the run, at most 5 K per sample): both paths.
        assert!((u - 305.0).abs() < 1e-6, "{path}: u = {u}");
    }
    for (extra, key) in [
        (
            "qp_path = \"stagewise\"\nbasis = { kind = \"legendre\", counts = 3 }",
            "basis",
        ),
        (
            "qp_path = \"stagewise\"\nmax_iterations = 3",
            "iterations.hessian",
        ),
    ] {
        let src = with(extra);
        match build(&src) {
            Err(SimError::Scenario { key: k, reason, .. }) => {
                assert_eq!(k, "controller.qp_path", "{extra}: {reason}");
                assert!(reason.contains(key), "{extra}: {reason}");
            }
            Err(e) => panic!("{extra}: not a scenario error: {e}"),
            Ok(_) => panic!("{extra}: accepted"),
        }
    }
    let src = with("qp_path = \"riccati\"");
    assert!(build(&src).is_err(), "an unknown path is rejected");
}

#[test]
fn the_nonlinear_shooting_key_selects_multiple_shooting() {
    // Multiple shooting on the stagewise path: the first control is the
    // single shooting one (both are at the rate limit, see above).
    for extra in [
        "qp_path = \"stagewise\"\nshooting = \"multiple\"",
        "shooting = \"multiple\"",
        "shooting = \"single\"",
    ] {
        let src = with(extra);
        let mut b = build(&src).unwrap_or_else(|e| panic!("{extra}: {e}"));
        let x = [0.877252946080967, 324.475443431599];
        let u = b
            .controller
            .control(0.0, &x, &[0.4999182859586551, 350.00552869021277], &[])
            .unwrap()
            .u[0];
        assert!((u - 305.0).abs() < 1e-6, "{extra}: u = {u}");
    }
    // The condensed path is single shooting.
    let src = with("qp_path = \"condensed\"\nshooting = \"multiple\"");
    match build(&src) {
        Err(SimError::Scenario { key, reason, .. }) => {
            assert_eq!(key, "controller.shooting", "{reason}");
            assert!(reason.contains("condensed"), "{reason}");
        }
        Err(e) => panic!("not a scenario error: {e}"),
        Ok(_) => panic!("multiple shooting on the condensed path accepted"),
    }
    assert!(build(&with("shooting = \"double\"")).is_err());
}
