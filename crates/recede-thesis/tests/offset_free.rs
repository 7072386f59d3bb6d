//! The `offset-free` experiment (issue 13 acceptance): with the estimator
//! the steady-state pitch error is below 0.05 deg and at least ten times
//! smaller than without.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_thesis::experiments::{self, offset_free::offset_free};

#[test]
fn offset_free_is_registered() {
    assert!(experiments::ids().contains(&"offset-free"));
}

#[test]
fn offset_free_removes_the_steady_state_pitch_error() {
    let e = offset_free().unwrap();
    let v = |k: &str| e.values[k].clone();
    eprintln!("{}", serde_json::to_string_pretty(&e.values).unwrap());
    let ss = v("steady_state_pitch_error_deg");
    let (without, with) = (ss[0].as_f64().unwrap(), ss[1].as_f64().unwrap());
    assert!(with < 0.05, "with estimator: {with} deg");
    assert!(
        with * 10.0 <= without,
        "without {without} deg, with {with} deg"
    );
    let rms = v("pitch_rms_deg");
    assert_eq!(rms.as_array().unwrap().len(), 2);
    assert_eq!(e.figures.len(), 1);
}
