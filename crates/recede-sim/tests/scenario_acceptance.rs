//! Acceptance of the user-written plants (issue 12) and of the work limits
//! (issue 11): the shipped examples against values recede did not compute,
//! and hostile sizes that must be typed errors before anything is allocated.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::scenario::Scenario;
use recede_sim::sim::simulate;
use recede_sim::SimError;
use std::path::{Path, PathBuf};

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../../scenarios/{name}.toml"))
}

fn run(name: &str) -> recede_sim::sim::SimResult {
    let path = shipped(name);
    let (sc, src) = Scenario::load(&path).unwrap();
    let mut b = sc.build(&src, &path).unwrap();
    simulate(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        b.duration,
    )
    .unwrap()
}

/// The infinite-horizon gain of the ZOH DC motor from scipy 1.17
/// (`solve_discrete_are`, `cont2discrete`): crates/recede-sim/tests/reference/dc_motor_dlqr.py.
const DLQR_K: [f64; 3] = [89.44277686458877, 8.562025874080838, 2.110392155253111];

#[test]
fn the_long_horizon_dc_motor_applies_the_scipy_dlqr_gain_at_every_sample() {
    let r = run("dc-motor-lqr");
    assert_eq!(r.t.len(), 61);
    let mut worst: f64 = 0.0;
    for (x, u) in r.x.iter().zip(&r.u) {
        let lqr = -(DLQR_K[0] * x[0] + DLQR_K[1] * x[1] + DLQR_K[2] * x[2]);
        worst = worst.max((u[0] - lqr).abs());
    }
    // Tolerance 1e-6 V (issue 12): the finite horizon l = 400 differs from
    // the infinite one by ~0.855^800 (closed-loop pole), and the Riccati
    // solutions agree to rounding; |u| is at most 89 V here.
    assert!(worst < 1e-6, "largest |u - (-K x)| = {worst:e} V");
    eprintln!(
        "dc-motor-lqr: max |u + K x| = {worst:e} V over {} samples",
        r.t.len()
    );
}

#[test]
fn the_constrained_dc_motor_respects_its_limits_and_settles_on_the_step() {
    let r = run("dc-motor");
    let vmax = r.u.iter().map(|u| u[0].abs()).fold(0.0, f64::max);
    // Hard input limits are exact in the QP; 1e-9 V is the solver's feasibility.
    assert!(vmax <= 10.0 + 1e-9, "max |V| = {vmax}");
    // The speed limit is softened, relaxed only if infeasible: it holds to
    // the soft constraint's tolerance plus the inter-sample overshoot of
    // the exact plant (speeds are checked at the samples).
    let wmax = r.x.iter().map(|x| x[1].abs()).fold(0.0, f64::max);
    assert!(wmax <= 0.8 + 1e-6, "max |omega| = {wmax}");
    assert!(
        wmax > 0.79,
        "the speed limit should be active, max |omega| = {wmax}"
    );
    // Settled: within 1 % of the 1 rad step over the last second.
    let n = r.t.len();
    for k in n - 21..n {
        assert!(
            (r.x[k][0] - 1.0).abs() < 0.01,
            "t = {}: theta = {}",
            r.t[k],
            r.x[k][0]
        );
    }
}

#[test]
fn the_cstr_reaches_its_unstable_steady_state_with_both_controllers() {
    for name in ["cstr-linear", "cstr-nmpc"] {
        let r = run(name);
        assert_eq!(r.failures, 0, "{name}");
        for u in &r.u {
            assert!(
                (250.0 - 1e-9..=350.0 + 1e-9).contains(&u[0]),
                "{name}: Tc = {}",
                u[0]
            );
        }
        for w in r.u.windows(2).skip(1) {
            assert!(
                (w[1][0] - w[0][0]).abs() <= 5.0 + 1e-9,
                "{name}: rate {:?}",
                w
            );
        }
        // The unstable middle steady state of Tc = 300 K (scipy brentq on the
        // steady-state equations): CA = 0.49992, T = 350.0055 K. Held to 0.01 K
        // over the last minute.
        let n = r.t.len();
        for k in n - 21..n {
            assert!(
                (r.x[k][1] - 350.0055).abs() < 0.01,
                "{name}: T = {}",
                r.x[k][1]
            );
            assert!(
                (r.x[k][0] - 0.49992).abs() < 1e-3,
                "{name}: CA = {}",
                r.x[k][0]
            );
        }
    }
}

#[test]
fn every_shipped_scenario_and_study_passes_check() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut n = 0;
    for e in std::fs::read_dir(&dir).unwrap() {
        let path = e.unwrap().path();
        if path.extension().map_or(true, |x| x != "toml") {
            continue;
        }
        let src = std::fs::read_to_string(&path).unwrap();
        if src.contains("[winds]") {
            let (spec, lim) =
                recede_sim::parafoil::study::StudySpec::load_with_limits(&path).unwrap();
            let s = recede_sim::parafoil::study::Study::with_limits(spec, &dir, lim).unwrap();
            assert!(!s.cases.is_empty());
            // A study given to `run` says what it is.
            let e = Scenario::parse(&src, &path).err().unwrap().to_string();
            assert!(e.contains("this is a drop study: use `recede drop"), "{e}");
        } else {
            let sc = Scenario::parse(&src, &path).unwrap();
            let b = sc.build(&src, &path).unwrap();
            assert!(!b.summary.is_empty());
        }
        n += 1;
    }
    assert!(n >= 13, "{n} files");
}

fn error_of(src: &str) -> SimError {
    let path = Path::new("hostile.toml");
    match Scenario::parse(src, path) {
        Err(e) => e,
        Ok(sc) => match sc.build(src, path) {
            Err(e) => e,
            Ok(_) => panic!("accepted:\n{src}"),
        },
    }
}

fn assert_key(src: &str, key: &str) {
    match error_of(src) {
        SimError::Scenario { key: k, line, .. } => {
            assert_eq!(k, key, "{src}");
            assert!(line > 0, "{key}: no line");
        }
        e => panic!("not a scenario error: {e}"),
    }
}

#[test]
fn hostile_sizes_are_typed_errors_before_anything_is_allocated() {
    let good = include_str!("../../../scenarios/dc-motor.toml");
    let set = |old: &str, new: &str| {
        assert!(good.contains(old), "{old}");
        good.replacen(old, new, 1)
    };
    assert_key(
        &set("horizon = 40", "horizon = 9223372036854775807"),
        "controller.horizon",
    );
    // Memory of the condensed matrices: l = m = 4000 is within max_horizon
    // but needs about 2.3 GiB.
    let big = set("horizon = 40", "horizon = 4000")
        .replace("control_horizon = 40", "control_horizon = 4000");
    assert_key(&big, "controller.horizon");
    assert_key(
        &set("duration = 5.0", "duration = 1e12"),
        "simulation.duration",
    );
    assert_key(
        &set("duration = 5.0", "duration = nan"),
        "simulation.duration",
    );
    assert_key(&set("dt = 0.05", "dt = 1e-300"), "simulation.duration");
    assert_key(&set("dt = 0.05", "dt = -1.0"), "controller.dt");
    assert_key(
        &set("duration = 5.0", "duration = 5.0\nsubsteps = 1000000000"),
        "simulation.substeps",
    );
    assert_key(
        &set("duration = 5.0", "duration = 500.0\nsubsteps = 1000000"),
        "simulation.substeps",
    );
    assert_key(&set("name = \"dc-motor\"", "name = \"../x\""), "name");
    assert_key(&set("name = \"dc-motor\"", "name = \"/tmp/x\""), "name");
    assert_key(
        &set("control_horizon = 40", "control_horizon = 41"),
        "controller.control_horizon",
    );
    assert_key(&set("[0.0, -0.02, -2.0]]", "[0.0, -0.02]]"), "plant.a");
    assert_key(
        &set("b = [[0.0], [0.0], [2.0]]", "b = [[0.0], [nan], [2.0]]"),
        "plant.b",
    );
    assert_key(
        &set("b = [[0.0], [0.0], [2.0]]", "b = [[0.0], [2.0]]"),
        "plant.b",
    );
    // The limit can be raised explicitly.
    let raised = format!(
        "{}\n[limits]\nmax_steps = 20000000\nmax_plant_steps = 200000000\n",
        set("duration = 5.0", "duration = 1e5")
    );
    let sc = Scenario::parse(&raised, Path::new("raised.toml")).unwrap();
    assert_eq!(sc.limits.max_steps, 20_000_000);
    // Nonlinear work: prediction substeps.
    let nl = include_str!("../../../scenarios/cstr-nmpc.toml").replace(
        "integrator = \"rk4\"",
        "integrator = \"rk4\"\nprediction_substeps = 100000000",
    );
    assert_key(&nl, "controller.prediction_substeps");
}

#[test]
fn bad_ode_models_name_the_expression_and_column() {
    let good = include_str!("../../../scenarios/cstr-linear.toml");
    let src = good.replace("k0*exp(-EoR/T)*CA\",", "k0*exp(-EoR/TT)*CA\",");
    let e = error_of(&src).to_string();
    let line = src.lines().position(|l| l.contains("TT")).unwrap() + 1;
    assert!(
        e.starts_with(&format!("hostile.toml:{line}: key `plant.rhs[0]`"))
            && e.contains("column 30")
            && e.contains("unknown name `TT`"),
        "{e}"
    );
    let src = good.replace("q/V*(CAf - CA)", "q/V*(CAf - CA))");
    let e = error_of(&src).to_string();
    assert!(e.contains("plant.rhs[0]") && e.contains("column 15"), "{e}");
    let src = good.replace("  \"q/V*(Tf - T)", "#");
    let e = error_of(&src).to_string();
    assert!(
        e.contains("plant.rhs") && e.contains("1 right-hand side(s) for 2 state(s)"),
        "{e}"
    );
}

#[test]
fn the_csv_names_columns_by_the_lists_in_the_documented_order() {
    let path = shipped("dc-motor");
    let (sc, src) = Scenario::load(&path).unwrap();
    let b = sc.build(&src, &path).unwrap();
    let h = recede_sim::output::header(&b.columns, 3, 2, 1, 2);
    assert_eq!(
        h,
        [
            "t",
            "theta",
            "omega",
            "i",
            "theta",
            "omega",
            "V",
            "ref_theta",
            "ref_omega",
            "solve_time_s",
            "qp_iterations"
        ]
    );
}

#[test]
fn the_nonlinear_hessian_key_selects_the_curvature_model() {
    let src = include_str!("../../../scenarios/cstr-nmpc.toml");
    let with = |h: &str| {
        src.replacen(
            "kind = \"nonlinear\"",
            &format!("kind = \"nonlinear\"\nmax_iterations = 3\nhessian = \"{h}\""),
            1,
        )
    };
    for h in ["bfgs", "gauss_newton"] {
        let s = with(h);
        let sc = Scenario::parse(&s, Path::new("h.toml")).unwrap();
        sc.build(&s, Path::new("h.toml")).unwrap();
    }
    assert_key(&with("newton"), "controller.hessian");
}
