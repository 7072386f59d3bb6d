//! A control step of a scenario's estimating controller (`[estimator]`:
//! Kalman filter or EKF in the loop, the estimate published to its tap) and
//! the measurement of the wrapped plant do not allocate: a counting global
//! allocator around `Plant::measure`, `Controller::control` and
//! `Plant::advance` after the first step.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use recede_sim::scenario::Scenario;
use std::path::Path;

#[path = "../../recede/tests/support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

const EKF_PENDULUM: &str = r#"
[plant]
kind = "pendulum"
initial_state = [0.0, 0.0, 0.1, 0.0]
[controller]
kind = "linear"
dt = 0.1
horizon = 20
q = [1.0, 1.0, 1.0, 1.0]
r = [0.0]
s = [1.0]
[controller.constraints]
u_min = [-5.0]
u_max = [5.0]
[estimator]
kind = "ekf"
disturbance = "input"
measured = [0, 2]
process_noise = [1e-8, 1e-6, 1e-8, 1e-6]
measurement_noise = [1e-6, 1e-6]
disturbance_noise = [1e-4]
[disturbance]
input = [0.5]
noise_std = [1e-3, 1e-3]
[simulation]
duration = 5.0
"#;

#[test]
fn estimating_control_steps_do_not_allocate() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let files: Vec<(std::path::PathBuf, String)> = ["dc-motor-offset-free", "heli-q1-kf"]
        .iter()
        .map(|n| {
            let p = root.join(format!("{n}.toml"));
            let s = std::fs::read_to_string(&p).unwrap();
            (p, s)
        })
        .chain([(
            Path::new("ekf.toml").to_path_buf(),
            EKF_PENDULUM.to_string(),
        )])
        .collect();
    for (path, src) in &files {
        let sc = Scenario::parse(src, path).unwrap();
        let mut b = sc.build(src, path).unwrap();
        let (ny, l, nr) = (b.plant.ny(), b.controller.horizon(), b.controller.ny());
        let dt = b.controller.dt();
        let mut y = vec![0.0; ny];
        let mut r = vec![0.0; l * nr];
        let mut u = vec![0.0; b.controller.nu()];
        let mut step = |k: usize, b: &mut recede_sim::scenario::Built| {
            let t = k as f64 * dt;
            b.plant.measure(&mut y);
            for i in 0..l {
                b.reference
                    .at(t + i as f64 * dt, &mut r[i * nr..(i + 1) * nr]);
            }
            let out = b.controller.control(t, &y, &r, &[]).unwrap();
            let nu = u.len();
            u.copy_from_slice(&out.u[..nu]);
            b.plant.advance(t, dt, &u).unwrap();
        };
        // The first step sizes the buffers of the wrappers.
        step(0, &mut b);
        let before = counting_alloc::this_thread();
        for k in 1..20 {
            step(k, &mut b);
        }
        let after = counting_alloc::this_thread();
        assert_eq!(
            after - before,
            0,
            "{}: {} allocation(s) in 19 steps",
            path.display(),
            after - before
        );
    }
}
