//! Scenario keys `controller.preview` and `[bounds]` (limits that change with
//! time, passed over the horizon each step), on the nonlinear pendulum.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::scenario::Scenario;
use recede_sim::sim::{simulate, SimResult};
use recede_sim::SimError;
use std::path::Path;

const BASE: &str = r#"
name = "bounds"
[plant]
kind = "pendulum"
[controller]
kind = "linear"
dt = 0.1
horizon = 30
q = [1.0, 1.0, 1.0, 1.0]
r = [1.0]
[simulation]
duration = 10.0
"#;

fn run(src: &str) -> SimResult {
    let path = Path::new("bounds.toml");
    let sc = Scenario::parse(src, path).unwrap();
    let mut b = sc.build(src, path).unwrap();
    simulate(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        10.0,
    )
    .unwrap()
}

fn error(src: &str) -> SimError {
    let path = Path::new("bounds.toml");
    match Scenario::parse(src, path) {
        Err(e) => e,
        Ok(sc) => match sc.build(src, path) {
            Err(e) => e,
            Ok(_) => panic!("accepted:\n{src}"),
        },
    }
}

fn peak_after(r: &SimResult, from: f64) -> f64 {
    r.t.iter()
        .zip(&r.x)
        .filter(|(t, _)| **t >= from)
        .map(|(_, x)| x[0])
        .fold(f64::NEG_INFINITY, f64::max)
}

#[test]
fn a_bound_schedule_keeps_the_cart_below_a_limit_that_starts_later() {
    let reference = "[reference]\nvalue = [2.0, 0.0, 0.0, 0.0]\n";
    let free = run(&format!("{BASE}{reference}"));
    let bounds = "[bounds]\nschedule = [{ t = 4.0, y_max = [1.0, inf, inf, inf] }]\n";
    let bounded = run(&format!("{BASE}{reference}{bounds}"));
    assert_eq!(bounded.failures, 0);
    // Without the limit the cart settles at its reference, 2 ft.
    assert!(peak_after(&free, 4.0) > 1.5, "{}", peak_after(&free, 4.0));
    // With it the cart is at most 1 ft from t = 4 s on. 0.01 ft: the
    // controller predicts with the linearised model, the plant is the
    // nonlinear pendulum (angles of a few degrees here).
    let p = peak_after(&bounded, 4.0);
    assert!(p <= 1.0 + 0.01, "x peak after 4 s: {p}");
    // It saw the limit coming: before t = 4 s it already stays below 1.01
    // ft at the last sample before the limit, while the free run is past it.
    let at = |r: &SimResult, t: f64| r.x[(t / 0.1).round() as usize][0];
    assert!(at(&free, 3.9) > 1.2 && at(&bounded, 3.9) <= 1.0 + 0.01);
}

#[test]
fn preview_off_does_not_move_before_a_reference_step() {
    let reference = "[reference]\nschedule = [{ t = 2.0, value = [1.0, 0.0, 0.0, 0.0] }]\n";
    let on = run(&format!("{BASE}{reference}"));
    let off = run(&format!(
        "{}{reference}",
        BASE.replace("r = [1.0]", "r = [1.0]\npreview = false")
    ));
    let before = |r: &SimResult| {
        r.t.iter()
            .zip(&r.x)
            .filter(|(t, _)| **t < 2.0 - 1e-9)
            .map(|(_, x)| x[0].abs())
            .fold(0.0, f64::max)
    };
    // At rest on a zero reference: nothing moves before the step without preview.
    assert!(before(&off) < 1e-9, "{}", before(&off));
    // With preview the cart moves ahead of it (by more than 1 mm).
    assert!(before(&on) > 1e-3, "{}", before(&on));
}

#[test]
fn bad_bound_schedules_name_their_key() {
    let key_of = |src: &str| match error(src) {
        SimError::Scenario { key, .. } => key,
        e => panic!("not a scenario error: {e}"),
    };
    let short = format!("{BASE}[bounds]\nschedule = [{{ t = 1.0, y_max = [1.0] }}]\n");
    assert_eq!(key_of(&short), "bounds.schedule[0].y_max");
    let crossed =
        format!("{BASE}[bounds]\nschedule = [{{ t = 1.0, u_min = [2.0], u_max = [1.0] }}]\n");
    assert_eq!(key_of(&crossed), "bounds.schedule[0]");
    let order = format!("{BASE}[bounds]\nschedule = [{{ t = 2.0 }}, {{ t = 1.0 }}]\n");
    assert_eq!(key_of(&order), "bounds.schedule[1].t");
    let nonlinear = format!(
        "{}[bounds]\nschedule = [{{ t = 1.0 }}]\n",
        BASE.replace("kind = \"linear\"", "kind = \"nonlinear\"")
    );
    assert_eq!(key_of(&nonlinear), "bounds");
}

#[test]
fn a_bound_schedule_with_an_estimator_is_a_typed_error() {
    // Not supported yet (the offset-free controller works in shifted
    // variables): the file says so at the [bounds] key instead of running
    // without the schedule.
    let src = format!(
        "{}\n[bounds]\nschedule = [{{ t = 1.0, u_max = [5.0] }}]\n",
        include_str!("../../../scenarios/dc-motor-offset-free.toml")
    );
    match error(&src) {
        SimError::Scenario { key, reason, .. } => {
            assert_eq!(key, "bounds");
            assert!(reason.contains("[estimator]"), "{reason}");
        }
        e => panic!("not a scenario error: {e}"),
    }
}
