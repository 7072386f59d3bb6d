//! The helicopter real-time loop with the estimator on the sensed encoder
//! angles (issue 13): `scenarios/heli-q1-kf.toml` against the in-process
//! simulated plant, the estimate of every on-time solve compared with the
//! true state at the instant of its measurement.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::plant::Plant;
use recede_sim::realtime::{run_realtime_estimating, Freshness, LocalPlant, PlantIo, RtSettings};
use recede_sim::scenario::Scenario;
use std::path::Path;
use std::sync::atomic::AtomicBool;

/// The in-process plant, recording its true state at every read.
struct Recording {
    inner: LocalPlant<Box<dyn Plant>>,
    truth: Vec<Vec<f64>>,
}

impl PlantIo for Recording {
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn read(&mut self, y: &mut [f64]) -> recede_sim::Result<Freshness> {
        let f = self.inner.read(y)?;
        self.truth.push(self.inner.plant().state().to_vec());
        Ok(f)
    }
    fn write(&mut self, u: &[f64]) -> recede_sim::Result<()> {
        self.inner.write(u)
    }
}

#[test]
fn the_real_time_loop_runs_on_the_encoder_angles_and_the_estimate_tracks_the_state() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/heli-q1-kf.toml");
    let (sc, src) = Scenario::load(&path).unwrap();
    let b = sc.build(&src, &path).unwrap();
    let tap = b.estimates.clone().unwrap();
    let mut io = Recording {
        inner: LocalPlant::new(b.plant),
        truth: Vec::new(),
    };
    assert_eq!(io.ny(), 3, "the loop hands over the three encoder angles");
    let settings = RtSettings {
        duration: 8.0,
        ..Default::default()
    };
    let stop = AtomicBool::new(false);
    let rep = run_realtime_estimating(
        &mut io,
        b.controller,
        b.reference.as_ref(),
        &settings,
        &stop,
        Some(&tap),
    )
    .unwrap();
    assert!(rep.fault.is_none(), "{:?}", rep.fault);
    assert_eq!(rep.estimate_names[..2], ["theta_hat", "thetadot_hat"]);
    assert_eq!(rep.estimates.len(), rep.cycles);
    // truth[0] is the read before the loop; cycle k read truth[k + 1].
    assert_eq!(io.truth.len(), rep.cycles + 1);
    let (mut angle, mut rate, mut compared) = (0.0f64, 0.0f64, 0usize);
    for (k, est) in rep.estimates.iter().enumerate() {
        // After the lift-off from the table (not in the linear model).
        if est.is_empty() || rep.t[k] < 5.0 {
            continue;
        }
        let x = &io.truth[k + 1];
        for j in [0, 2, 4] {
            angle = angle.max((est[j] - x[j]).abs());
            rate = rate.max((est[j + 1] - x[j + 1]).abs());
        }
        compared += 1;
    }
    eprintln!(
        "heli-q1-kf real time: {} cycles, {} deadline misses, {compared} estimates compared (t >= 5 s): \
         max |angle error| {angle:e} rad, max |rate error| {rate:e} rad/s",
        rep.cycles, rep.deadline_misses
    );
    // Something to compare (not a timing check: a solve that misses its
    // deadline only leaves its cycle out).
    assert!(compared > 0, "no solve met its deadline after t = 5 s");
    // Tolerances: the offline run of the same scenario holds the angles to
    // 8.1e-4 rad and the rates to 5.7e-3 rad/s (its test: one encoder count,
    // 1.53e-3 rad, and 0.02 rad/s). In real time the plant advances by the
    // measured wall-clock intervals (jitter against the filter's fixed
    // Ts = 25 ms) and a missed solve leaves the estimator a time update
    // short: twice those bounds, 2 counts (3.1e-3 rad) and 0.04 rad/s.
    // Measured (0 misses): 8.1e-4 rad, 5.6e-3 rad/s.
    assert!(angle < 3.1e-3, "angle error {angle}");
    assert!(rate < 0.04, "rate error {rate}");
}
