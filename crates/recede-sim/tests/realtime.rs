//! The real-time loop's deadline behaviour with a deliberately slow controller.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede::{ControlOutput, Controller, SolveStats};
use recede_sim::plant::Plant;
use recede_sim::realtime::{run_realtime, LocalPlant, RtSettings};
use recede_sim::sim::Constant;
use std::time::Duration;

/// Plans `[100 c, 100 c + 1, ...]` on its c-th call; sleeps `slow` on every `every`-th call.
struct Slow {
    calls: usize,
    plan: Vec<f64>,
    every: usize,
    slow: Duration,
}

impl Controller for Slow {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn ny(&self) -> usize {
        1
    }
    fn horizon(&self) -> usize {
        5
    }
    fn dt(&self) -> f64 {
        0.01
    }
    fn control(
        &mut self,
        _t: f64,
        _x: &[f64],
        _r: &[f64],
        _d: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        self.calls += 1;
        if self.calls % self.every == 0 {
            std::thread::sleep(self.slow);
        }
        for (i, p) in self.plan.iter_mut().enumerate() {
            *p = 100.0 * self.calls as f64 + i as f64;
        }
        Ok(ControlOutput {
            u: &self.plan[..1],
            plan: &self.plan,
            predicted: &self.plan,
            stats: SolveStats::default(),
        })
    }
    fn reset(&mut self) {}
}

/// `xdot = 0`: a plant that only records.
struct Still([f64; 1]);

impl Plant for Still {
    fn nx(&self) -> usize {
        1
    }
    fn nu(&self) -> usize {
        1
    }
    fn state(&self) -> &[f64] {
        &self.0
    }
    fn set_state(&mut self, x: &[f64]) {
        self.0[0] = x[0];
    }
    fn advance(&mut self, _t: f64, _dt: f64, _u: &[f64]) -> recede::Result<()> {
        Ok(())
    }
}

#[test]
fn a_missed_deadline_applies_the_shifted_plan_and_never_stalls() {
    let ctl = Slow {
        calls: 0,
        plan: vec![0.0; 5],
        every: 20,
        // 3.5 periods: the cycle and the next ones fall back to the old plan.
        slow: Duration::from_millis(35),
    };
    let mut plant = LocalPlant::new(Still([0.0]));
    let settings = RtSettings {
        duration: 1.0,
        ..Default::default()
    };
    let rep = run_realtime(&mut plant, Box::new(ctl), &Constant(vec![0.0]), &settings).unwrap();
    assert_eq!(rep.rate_hz, 100.0);
    assert_eq!(rep.cycles + rep.overruns, 100, "{}", rep.summary());
    // Every 20th call is slow: 5 slow solves, each missing 3-4 cycles.
    assert!(rep.deadline_misses >= 5 * 3, "{}", rep.summary());
    // During a miss the command is the previous plan shifted: its fractional
    // part (the plan index) counts up 1, 2, 3 from the plan's cycle.
    let mut seen_shift = 0;
    for w in rep.u.windows(2) {
        let (a, b) = (w[0][0], w[1][0]);
        let (ia, ib) = (a % 100.0, b % 100.0);
        if ib > 0.0 {
            // A miss longer than the plan (under a loaded machine the slow
            // solve can span more than 4 periods) holds the plan's last
            // control (index 4 of 5): shifted plans never run past their end.
            let held_at_end = ib == ia && ib == 4.0;
            assert!(ib == ia + 1.0 || held_at_end, "{a} -> {b}");
            assert_eq!((a - ia), (b - ib), "same plan");
            seen_shift += 1;
        }
    }
    assert!(seen_shift >= 5 * 3, "{seen_shift}");
    assert_eq!(
        rep.compute.iter().filter(|c| c.is_nan()).count(),
        rep.deadline_misses
    );
}

fn quick() -> Slow {
    Slow {
        calls: 0,
        plan: vec![0.0; 5],
        every: usize::MAX,
        slow: Duration::ZERO,
    }
}

#[test]
fn timing_settings_must_be_finite_positive_and_in_range() {
    let bad: Vec<(RtSettings, &str)> = vec![
        (
            RtSettings {
                duration: f64::NAN,
                ..Default::default()
            },
            "`duration`",
        ),
        (
            RtSettings {
                duration: 2e6,
                ..Default::default()
            },
            "`duration`",
        ),
        (
            RtSettings {
                rate_hz: Some(1e9),
                ..Default::default()
            },
            "`rate_hz`",
        ),
        (
            RtSettings {
                rate_hz: Some(-40.0),
                ..Default::default()
            },
            "`rate_hz`",
        ),
        (
            RtSettings {
                link_timeout: f64::NAN,
                ..Default::default()
            },
            "`link_timeout`",
        ),
        (
            RtSettings {
                link_timeout: f64::INFINITY,
                ..Default::default()
            },
            "`link_timeout`",
        ),
        (
            RtSettings {
                budget_fraction: 0.0,
                ..Default::default()
            },
            "`budget_fraction`",
        ),
        (
            // 1e6 s at 100 Hz = 1e8 cycles > the default limit of 1e6.
            RtSettings {
                duration: 1e6,
                ..Default::default()
            },
            "`max_cycles`",
        ),
    ];
    for (s, want) in bad {
        let mut plant = LocalPlant::new(Still([0.0]));
        let e = run_realtime(&mut plant, Box::new(quick()), &Constant(vec![0.0]), &s)
            .unwrap_err()
            .to_string();
        assert!(e.contains(want), "{s:?}: {e} should name {want}");
    }
    // The `rt --duration nan` case names the duration, not the rate.
    let e = RtSettings {
        duration: f64::NAN,
        ..Default::default()
    }
    .validate(40.0)
    .unwrap_err()
    .to_string();
    assert!(e.contains("duration") && !e.contains("rate"), "{e}");
    // Raising the limit explicitly admits the long run (validation only).
    let long = RtSettings {
        duration: 1e6,
        max_cycles: 100_000_000,
        ..Default::default()
    };
    assert_eq!(long.validate(100.0).unwrap(), 100.0);
}

#[test]
fn plant_server_settings_are_checked() {
    use recede_sim::link::server::ServeSettings;
    let cases = [
        (
            ServeSettings {
                link_timeout: f64::NAN,
                ..Default::default()
            },
            "`link_timeout`",
        ),
        (
            ServeSettings {
                link_timeout: 0.0,
                ..Default::default()
            },
            "`link_timeout`",
        ),
        (
            ServeSettings {
                physics_hz: 1e9,
                ..Default::default()
            },
            "`physics_hz`",
        ),
        (
            ServeSettings {
                idle_exit: Some(f64::NAN),
                ..Default::default()
            },
            "`idle_exit`",
        ),
        (
            ServeSettings {
                ramp_rate: -1.0,
                ..Default::default()
            },
            "`ramp_rate`",
        ),
    ];
    for (s, want) in cases {
        let e = s.validate().unwrap_err().to_string();
        assert!(e.contains(want), "{e} should name {want}");
        // serve() refuses before binding anything.
        let e = recede_sim::link::server::serve(
            "127.0.0.1:0",
            &s,
            &std::sync::atomic::AtomicBool::new(true),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(want), "{e}");
    }
    assert!(ServeSettings::default().validate().is_ok());
}

#[test]
fn a_stop_request_ends_the_loop_early_and_marks_the_report() {
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = Arc::clone(&stop);
    let t = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(300));
        s2.store(true, Ordering::Relaxed);
    });
    let mut plant = LocalPlant::new(Still([0.0]));
    let settings = RtSettings {
        duration: 30.0,
        ..Default::default()
    };
    let rep = recede_sim::realtime::run_realtime_until(
        &mut plant,
        Box::new(quick()),
        &Constant(vec![0.0]),
        &settings,
        &stop,
    )
    .unwrap();
    t.join().unwrap();
    assert!(rep.interrupted, "{}", rep.summary());
    assert!(rep.cycles > 0 && rep.cycles < 3000, "{}", rep.summary());
    assert_eq!(rep.u.len(), rep.cycles);
    assert!(rep.summary().contains("INTERRUPTED"));
}
