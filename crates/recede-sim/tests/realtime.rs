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
            assert_eq!(ib, ia + 1.0, "{a} -> {b}");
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
