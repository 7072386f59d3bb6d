//! The nonlinear MPC swing-up of the pendulum (thesis 7.4): it inverts the
//! pendulum and holds it, with and without cart limits. Times and bounds are
//! tested, not trajectories (the direction of the swing is sensitive).

use recede::nonlinear::{wrap_angle, NonlinearMpcSettings};
use recede_sim::scenario::Scenario;
use recede_sim::sim::{simulate, SimResult};
use recede_thesis::experiments::nonlinear_ch7::{
    cart_limits, run_swingup, swingup_settings, swingup_settle,
};
use std::path::Path;

#[test]
fn unconstrained_swingup_inverts_within_the_thesis_time_and_holds() {
    let r = run_swingup(swingup_settings(), 15.0).unwrap();
    let settle = swingup_settle(&r);
    // Thesis: inverted within about 10 s; measured here 8.2 s. Band 5..12 s.
    assert!((5.0..=12.0).contains(&settle), "settle time {settle}");
    // Holds: the last 2 s within 2 deg of upright (a stabilised equilibrium).
    let tail =
        r.x.iter()
            .rev()
            .take(20)
            .map(|x| wrap_angle(x[2]).abs().to_degrees());
    assert!(tail.fold(0.0, f64::max) < 2.0);
}

#[test]
fn cart_limits_hold_at_every_sample_and_tighter_limits_take_longer() {
    let mut settle = Vec::new();
    for lim in [2.0, 1.0] {
        let r = run_swingup(
            NonlinearMpcSettings {
                constraints: Some(cart_limits(lim)),
                ..swingup_settings()
            },
            30.0,
        )
        .unwrap();
        // The limit is on the linearised prediction; the true cart stays
        // inside to 1e-3 ft at every sample (measured: < 3e-5 ft).
        let worst = SimResult::column(&r.x, 0)
            .iter()
            .map(|x| x.abs() - lim)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(worst <= 1e-3, "|x| exceeds {lim} ft by {worst}");
        assert_eq!(r.failures, 0);
        settle.push(swingup_settle(&r));
    }
    // Measured 9.8 s (2 ft) and 23.3 s (1 ft): both invert within 30 s, the
    // tighter limit later.
    assert!(
        settle.iter().all(|s| s.is_finite() && *s < 28.0),
        "{settle:?}"
    );
    assert!(settle[1] > settle[0], "{settle:?}");
}

#[test]
fn the_swingup_scenario_file_builds_and_runs() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/pendulum-swingup.toml");
    let (sc, src) = Scenario::load(&path).unwrap();
    let mut b = sc.build(&src, &path).unwrap();
    let r = simulate(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        b.duration,
    )
    .unwrap();
    assert!(swingup_settle(&r) < 12.0);
}

#[test]
fn nonlinear_keys_on_a_linear_controller_are_an_error_with_the_line() {
    let src = "[plant]\nkind = \"pendulum\"\ninitial_state = [0.0, 0.0, 0.1, 0.0]\n\
               [controller]\nkind = \"linear\"\ndt = 0.1\nhorizon = 10\nq = [1.0, 1.0, 1.0, 1.0]\n\
               r = [1.0]\nintegrator = \"rk4\"\n[simulation]\nduration = 1.0\n";
    let err = Scenario::parse(src, Path::new("bad.toml"))
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("controller.integrator") && err.contains(":10"),
        "{err}"
    );
    let src = src
        .replace("kind = \"linear\"", "kind = \"nonlinear\"")
        .replace("\"rk4\"", "\"rk5\"");
    let sc = Scenario::parse(&src, Path::new("bad.toml")).unwrap();
    let err = sc
        .build(&src, Path::new("bad.toml"))
        .err()
        .expect("unknown integrator")
        .to_string();
    assert!(err.contains("rk5"), "{err}");
}
