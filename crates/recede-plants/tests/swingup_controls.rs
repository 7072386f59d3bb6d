#![allow(clippy::unwrap_used)] // helpers outside #[test] fns unwrap too
//! Regression of the nonlinear MPC swing-up's controls (thesis 7.4): the
//! first closed-loop controls of the pendulum swing-up (l = m = 20,
//! Ts = 0.1, PC4, unit pulses) and of variants that exercise the other
//! prediction paths (basis, move blocking, QP, central differences with
//! substeps on the rayon pool). The values were recorded from the
//! implementation before the prediction was restructured for speed
//! (perturbed trajectories restarted from the nominal); the restructuring
//! must not change the controls, so the tolerance is 1e-9 (absolute, on
//! controls of a few units: it leaves room only for reordered
//! floating-point sums).
//!
//! Regenerate (only when a change of the controls is intended) with
//! `RECEDE_PRINT_CONTROLS=1 cargo test -p recede-plants --test swingup_controls -- --nocapture`.

use recede::basis::{BasisKind, BasisSpec};
use recede::integrate::{Integrator, IntegratorKind, Rk4};
use recede::linear::{Constraints, SoftPenalty, Weights};
use recede::nonlinear::{
    NonlinearMpc, NonlinearMpcSettings, Parallelism, SecondOrderForm, Sensitivity,
};
use recede::{Controller, Dynamics};
use recede_plants::pendulum::Pendulum;
use std::f64::consts::PI;

/// Closed-loop samples recorded per variant.
const STEPS: usize = 12;

fn swingup_settings() -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: 0.1,
        horizon: 20,
        control_horizon: 20,
        weights: Some(Weights::diagonal(&[1.0, 1.0, 100.0, 1.0], &[1.0])),
        integrator: IntegratorKind::Pc4,
        perturbation: 1.0,
        perturbation_units: recede::nonlinear::PerturbationUnits::Absolute,
        angle_outputs: vec![2],
        ..Default::default()
    }
}

fn variants() -> Vec<(&'static str, NonlinearMpcSettings)> {
    let inf = f64::INFINITY;
    vec![
        ("pulses", swingup_settings()),
        (
            "legendre10",
            NonlinearMpcSettings {
                basis: Some(BasisSpec::new(BasisKind::Legendre, 10)),
                ..swingup_settings()
            },
        ),
        (
            "blocking",
            NonlinearMpcSettings {
                basis: Some(BasisSpec::new(
                    BasisKind::MoveBlocking(vec![2, 3, 5, 10]),
                    4,
                )),
                ..swingup_settings()
            },
        ),
        (
            "pulses_x2ft",
            NonlinearMpcSettings {
                constraints: Some(Constraints {
                    y_min: vec![-2.0, -inf, -inf, -inf],
                    y_max: vec![2.0, inf, inf, inf],
                    soft_outputs: Some(SoftPenalty::default()),
                    ..Default::default()
                }),
                ..swingup_settings()
            },
        ),
        (
            "central_rk4_substeps3_parallel",
            NonlinearMpcSettings {
                sensitivity: Sensitivity::Central,
                integrator: IntegratorKind::Rk4,
                substeps: 3,
                perturbation: 0.1,
                parallel: Parallelism::Parallel,
                ..swingup_settings()
            },
        ),
    ]
}

/// The controls of the first `STEPS` samples from hanging, the plant
/// integrated by RK4 with 20 steps per sample (as the thesis simulator).
fn run(settings: NonlinearMpcSettings) -> Vec<f64> {
    let pendulum = Pendulum::new(Default::default()).unwrap();
    let mut mpc = NonlinearMpc::new(SecondOrderForm::interleaved(pendulum), settings)
        .expect("swing-up controller");
    let mut x = vec![0.0, 0.0, PI, 0.0];
    let mut rk4 = Rk4::new(pendulum.nx());
    let mut us = Vec::with_capacity(STEPS);
    for k in 0..STEPS {
        let u = mpc.control(0.1 * k as f64, &x, &[0.0; 4], &[]).unwrap().u[0];
        us.push(u);
        for s in 0..20 {
            let t = 0.1 * k as f64 + s as f64 * 0.005;
            rk4.step(&pendulum, t, 0.005, &mut x, &[u], &[]).unwrap();
        }
    }
    us
}

/// Recorded before the speed work (commit da1dc4e).
#[rustfmt::skip]
const RECORDED: &[(&str, [f64; STEPS])] = &[
    ("pulses", [
        2.9961019193378453,
        10.958211429010879,
        13.969883622154168,
        14.18769008557291,
        13.270142878624824,
        12.586646134309404,
        10.628011799441047,
        8.49111572620434,
        3.6883861823845767,
        -0.9041835134210627,
        -5.309701765812893,
        -9.41032852299531,
    ]),
    ("legendre10", [
        2.977680257092527,
        10.927109577326148,
        13.999731346109225,
        14.220299520976384,
        13.283534815448014,
        12.588920244658352,
        10.61744758335816,
        8.463802024494408,
        3.6307999843119063,
        -0.9729286559357306,
        -5.370676918580447,
        -9.476838801481167,
    ]),
    ("blocking", [
        2.3087807525951676,
        10.399703113707911,
        14.849187973689103,
        13.50632568570732,
        13.075467951499528,
        9.210138896798211,
        9.700757024190985,
        7.644012954166381,
        3.170811353507467,
        -2.168186319700712,
        -7.91887355079633,
        -12.497888307648058,
    ]),
    ("pulses_x2ft", [
        3.763366542089683,
        12.95928273782594,
        14.108526744719875,
        9.75428061381922,
        6.614353856978133,
        3.3386256661917724,
        1.3087756367329648,
        -1.0543089763985383,
        -3.441836254752742,
        -9.763641107151319,
        -12.824483167901073,
        -14.519678519464984,
    ]),
    ("central_rk4_substeps3_parallel", [
        2.9190049014635036,
        10.887156894880388,
        13.912559394028483,
        14.147494869363904,
        13.246504084325451,
        12.574093672900597,
        10.631928367856581,
        8.502127365748711,
        3.731346648395792,
        -0.8566214566478572,
        -5.2680008175894155,
        -9.368513015344845,
    ]),
];

#[test]
fn swingup_controls_are_unchanged() {
    let print = std::env::var_os("RECEDE_PRINT_CONTROLS").is_some();
    for (name, settings) in variants() {
        let us = run(settings);
        if print {
            println!("(\"{name}\", [");
            for u in &us {
                println!("    {u:?},");
            }
            println!("]),");
            continue;
        }
        let (_, want) = RECORDED
            .iter()
            .find(|(n, _)| *n == name)
            .unwrap_or_else(|| panic!("no recorded controls for {name}"));
        for (k, (u, w)) in us.iter().zip(want).enumerate() {
            assert!(
                (u - w).abs() <= 1e-9,
                "{name}: step {k}: u = {u:.17e}, recorded {w:.17e}"
            );
        }
    }
}

/// Not a test: 1000 control steps of the swing-up bench case (fixed
/// mid-swing state, unit pulses, sequential), for instruction counts under
/// `valgrind --tool=callgrind <test binary> --ignored --exact profile_swingup_steps`
/// (load-independent, unlike the criterion bench on a shared machine).
#[test]
#[ignore]
fn profile_swingup_steps() {
    let pendulum = Pendulum::new(Default::default()).unwrap();
    let settings = NonlinearMpcSettings {
        parallel: Parallelism::Sequential,
        ..swingup_settings()
    };
    let mut mpc = NonlinearMpc::new(SecondOrderForm::interleaved(pendulum), settings).unwrap();
    let x = [0.5, 1.0, 2.5, -1.0];
    let mut acc = 0.0;
    for _ in 0..1000 {
        acc += mpc
            .control(0.0, std::hint::black_box(&x), &[0.0; 4], &[])
            .unwrap()
            .u[0];
    }
    assert!(acc.is_finite());
}
