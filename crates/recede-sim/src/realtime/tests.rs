use super::*;

#[test]
fn percentiles_by_nearest_rank() {
    let v: Vec<f64> = (1..=1000).map(f64::from).collect();
    let s = Stats::of(&v);
    assert_eq!((s.p50, s.p99, s.p999, s.max), (500.0, 990.0, 999.0, 1000.0));
    let s = Stats::of(&[f64::NAN, 2.0]);
    assert_eq!((s.n, s.max), (1, 2.0));
}

/// A controller that sleeps `slow` on every `every`-th call (one input,
/// plan of 5).
struct Sleepy {
    calls: usize,
    every: usize,
    slow: Duration,
    plan: Vec<f64>,
}

impl Controller for Sleepy {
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
    ) -> recede::Result<recede::ControlOutput<'_>> {
        self.calls += 1;
        if self.calls % self.every == 0 {
            std::thread::sleep(self.slow);
        }
        Ok(recede::ControlOutput {
            u: &self.plan[..1],
            plan: &self.plan,
            predicted: &self.plan,
            stats: recede::SolveStats::default(),
        })
    }
    fn reset(&mut self) {}
}

/// `xdot = 0`.
struct Still([f64; 1]);

impl crate::plant::Plant for Still {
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
fn late_solves_are_counted_apart_with_their_compute_time() {
    // Every 25th solve sleeps 35 ms (3.5 periods of 10 ms): it misses its
    // own deadline and the next cycles start no solve while it runs.
    let ctl = Sleepy {
        calls: 0,
        every: 25,
        slow: Duration::from_millis(35),
        plan: vec![0.0; 5],
    };
    let mut plant = LocalPlant::new(Still([0.0]));
    let settings = RtSettings {
        duration: 1.0,
        ..Default::default()
    };
    let rep = run_realtime(
        &mut plant,
        Box::new(ctl),
        &crate::sim::Constant(vec![0.0]),
        &settings,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    // The sleeping solves that ended within the run (3 of about 90 calls;
    // at least 2 on a loaded machine that skips ticks) are late, each at
    // least its 35 ms of sleep (whatever the load), and only the
    // statistics over all solves see them.
    assert!(rep.late_compute.len() >= 2, "{}", rep.summary());
    assert!(
        rep.late_compute.iter().all(|&c| c >= 0.035),
        "{:?}",
        rep.late_compute
    );
    assert!(rep.solve_stats().max >= 0.035);
    assert_eq!(
        rep.solve_stats().n,
        rep.compute_stats().n + rep.late_compute.len()
    );
    // Each late solve overlaps at least 2 more cycles, which post nothing.
    assert!(
        rep.busy_misses >= 2 * rep.late_compute.len(),
        "{}",
        rep.summary()
    );
    assert!(rep.deadline_misses >= rep.late_compute.len() + rep.busy_misses);
}
