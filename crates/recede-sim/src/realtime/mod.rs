//! The real-time loop: a fixed-rate cycle that reads the plant's
//! measurements, has the controller compute within a deadline and writes
//! the command, recording per-cycle compute time, wake-up jitter and
//! deadline misses.
//!
//! The controller runs on a worker thread; the timing thread never waits
//! for it beyond the cycle's compute budget. **Defined behaviour on a missed
//! deadline**: the cycle applies the previous plan shifted by the number of
//! cycles since it was computed (its last control held), counts a miss and
//! moves on; a solve that finishes late is adopted as the newest plan (with
//! its age), and no new solve is started while one is still running. So
//! the loop never stalls, however long a solve takes. If the timing thread
//! itself wakes after the next tick (an OS hiccup), the skipped ticks are
//! counted as overruns and the loop re-aligns to the next tick.
//!
//! **Accounting.** `compute` holds the times of the solves that met their
//! deadline; a late solve's time is kept in `late_compute` (so a run can
//! report deadline misses while every on-time compute time is under the
//! budget: the late ones are the misses), and the cycles that started no
//! solve because a late one was still running are also counted as
//! `busy_misses`.

use crate::error::{Result, SimError};
use crate::scenario::EstimateTap;
use crate::sim::Reference;
use recede::Controller;
use serde::Serialize;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

mod timing;
mod worker;
#[allow(unused_imports)]
pub use timing::*;
#[allow(unused_imports)]
pub use worker::*;

/// Whether a read produced a new measurement.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Freshness {
    /// A measurement newer than the previous read.
    Fresh,
    /// Nothing new; the previous measurement was returned.
    Stale,
}

/// The plant side of the loop: a local simulation or a link to another process.
pub trait PlantIo {
    /// Number of measured signals.
    fn ny(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Writes the latest measurement into `y`.
    ///
    /// # Errors
    /// A link failure that makes further reads pointless.
    fn read(&mut self, y: &mut [f64]) -> Result<Freshness>;
    /// Sends the command `u` (the controller's input units).
    ///
    /// # Errors
    /// A link failure.
    fn write(&mut self, u: &[f64]) -> Result<()>;
    /// Ends the session (e.g. tells the plant to ramp down). Default: nothing.
    fn finish(&mut self) {}
    /// Link counters (lost, duplicated, reordered, malformed datagrams);
    /// zero for a local plant.
    fn link_stats(&self) -> LinkStats {
        LinkStats::default()
    }
}

/// Counters of a link end.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct LinkStats {
    /// Datagrams accepted.
    pub received: u64,
    /// Gaps in the peer's sequence numbers (datagrams never seen).
    pub lost: u64,
    /// Datagrams dropped as duplicates or older than one already accepted.
    pub stale_or_duplicate: u64,
    /// Datagrams that failed to decode.
    pub malformed: u64,
    /// Datagrams from an unexpected sender or session (including HELLOs
    /// of would-be second controllers).
    pub foreign: u64,
    /// Datagrams that failed authentication on a keyed link.
    pub unauthenticated: u64,
    /// Datagrams sent.
    pub sent: u64,
}

/// Largest loop rate (Hz).
pub const MAX_RATE_HZ: f64 = 10_000.0;
/// Largest duration of a real-time run (s).
pub const MAX_DURATION: f64 = 1e6;
/// Default limit on the cycles of a run (duration x rate): about 7 h at
/// 40 Hz, ~190 MB of per-cycle records with the trajectory.
pub const DEFAULT_MAX_CYCLES: u64 = 1_000_000;

/// Checks `value` is finite and in `(lo, hi]` (`[lo, hi]` if `lo_inclusive`).
///
/// # Errors
/// [`SimError::Setting`] naming `name`, the range and the value.
pub(crate) fn check_range(
    name: &str,
    value: f64,
    lo: f64,
    lo_inclusive: bool,
    hi: f64,
    unit: &str,
) -> Result<()> {
    let above = if lo_inclusive {
        value >= lo
    } else {
        value > lo
    };
    if value.is_finite() && above && value <= hi {
        return Ok(());
    }
    let open = if lo_inclusive { '[' } else { '(' };
    Err(SimError::Setting {
        name: name.to_string(),
        reason: format!("must be finite and in {open}{lo}, {hi}] {unit}, got {value}"),
    })
}

/// Settings of [`run_realtime`]. Ranges are checked by [`RtSettings::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct RtSettings {
    /// Loop rate (Hz), in (0, 10 000]; `None`: `1 / (N Ts)` of the
    /// controller (40 Hz for Chapter 6), checked the same way.
    pub rate_hz: Option<f64>,
    /// Duration (s), in (0, 1e6].
    pub duration: f64,
    /// Fraction of the period the controller may use before the cycle
    /// falls back to the shifted plan, in (0, 1]. Default 0.9.
    pub budget_fraction: f64,
    /// The loop stops with a fault when no fresh measurement arrived for
    /// this long (s), in [0.001, 60]. Default 0.25.
    pub link_timeout: f64,
    /// Keep the per-cycle trajectory (`y`, `u`, reference). Default true.
    pub record_trajectory: bool,
    /// Most cycles (`duration x rate`) a run may have: a bound on its
    /// memory; raise it explicitly for longer runs. Default
    /// [`DEFAULT_MAX_CYCLES`].
    pub max_cycles: u64,
}

impl RtSettings {
    /// Checks every setting is finite and in its range, and the run's
    /// cycle count is within `max_cycles`, for a controller whose own rate
    /// is `default_rate` (used when `rate_hz` is `None`). Returns the rate.
    ///
    /// # Errors
    /// [`SimError::Setting`] naming the first bad setting (`rate_hz`,
    /// `duration`, `budget_fraction`, `link_timeout`, `max_cycles`), its
    /// range and the value given.
    pub fn validate(&self, default_rate: f64) -> Result<f64> {
        check_range("duration", self.duration, 0.0, false, MAX_DURATION, "s")?;
        let rate = self.rate_hz.unwrap_or(default_rate);
        if self.rate_hz.is_none() && !(rate.is_finite() && rate > 0.0 && rate <= MAX_RATE_HZ) {
            return Err(SimError::Setting {
                name: "rate_hz".into(),
                reason: format!(
                    "the controller's own rate 1/(N Ts) = {rate} Hz is outside (0, {MAX_RATE_HZ}] Hz; give a rate"
                ),
            });
        }
        check_range("rate_hz", rate, 0.0, false, MAX_RATE_HZ, "Hz")?;
        check_range("budget_fraction", self.budget_fraction, 0.0, false, 1.0, "")?;
        let (lo, hi) = crate::link::server::LINK_TIMEOUT_RANGE;
        check_range("link_timeout", self.link_timeout, lo, true, hi, "s")?;
        // Both factors are finite and bounded (1e6 s x 1e4 Hz = 1e10): exact enough in f64.
        let cycles = (self.duration * rate).round();
        if cycles > self.max_cycles as f64 {
            return Err(SimError::Setting {
                name: "max_cycles".into(),
                reason: format!(
                    "{} s at {rate} Hz is {cycles} cycles, more than the limit of {} (raise the limit explicitly for a longer run)",
                    self.duration, self.max_cycles
                ),
            });
        }
        Ok(rate)
    }
}

impl Default for RtSettings {
    fn default() -> Self {
        RtSettings {
            rate_hz: None,
            duration: 20.0,
            budget_fraction: 0.9,
            link_timeout: 0.25,
            record_trajectory: true,
            max_cycles: DEFAULT_MAX_CYCLES,
        }
    }
}

/// What a real-time run recorded.
#[derive(Debug, Clone, Default, Serialize)]
pub struct RtReport {
    /// Loop rate (Hz).
    pub rate_hz: f64,
    /// Cycles run.
    pub cycles: usize,
    /// Cycles whose solve did not finish within the budget (shifted plan applied).
    pub deadline_misses: usize,
    /// Ticks skipped because the timing thread woke after the next tick.
    pub overruns: usize,
    /// Cycles without a fresh measurement.
    pub stale_measurements: usize,
    /// Controller errors (the cycle applied the shifted plan).
    pub controller_errors: usize,
    /// Compute time per cycle (s) of solves that met their deadline; NaN otherwise.
    pub compute: Vec<f64>,
    /// Compute times (s) of the solves that finished after their deadline,
    /// in order (adopted late as the newest plan). Not in `compute`: its
    /// statistics are those of the on-time solves only, so a run can miss
    /// deadlines with every entry of `compute` under the budget;
    /// [`RtReport::solve_stats`] covers both.
    pub late_compute: Vec<f64>,
    /// Deadline misses of cycles that started no solve because the
    /// previous cycle's solve was still running (one solve longer than the
    /// budget misses its own cycle and these).
    pub busy_misses: usize,
    /// Wake-up lateness per cycle (s).
    pub jitter: Vec<f64>,
    /// Cycle start times (s since the loop started).
    pub t: Vec<f64>,
    /// Measurements used per cycle.
    pub y: Vec<Vec<f64>>,
    /// Commands written per cycle.
    pub u: Vec<Vec<f64>>,
    /// Output reference per cycle.
    pub reference: Vec<Vec<f64>>,
    /// With an estimator ([`run_realtime_estimating`]): the names of the
    /// estimate's entries (`<state>_hat`, then `d_<signal>_hat`).
    pub estimate_names: Vec<String>,
    /// With an estimator: per cycle, the estimate the cycle's solve used
    /// (the newest measurement's `x(k|k)`); empty for a cycle whose solve
    /// missed its deadline or failed. Recorded with the trajectory.
    pub estimates: Vec<Vec<f64>>,
    /// Link counters at the end.
    pub link: LinkStats,
    /// Why the loop stopped early, if it did.
    pub fault: Option<String>,
    /// The run was ended by a stop request (Ctrl-C, SIGTERM) before its
    /// duration: the records are those of the cycles run (partial).
    pub interrupted: bool,
}

/// Summary statistics of a sample (seconds).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct Stats {
    /// Samples.
    pub n: usize,
    /// Mean.
    pub mean: f64,
    /// 50th percentile.
    pub p50: f64,
    /// 99th percentile.
    pub p99: f64,
    /// 99.9th percentile (nearest rank).
    pub p999: f64,
    /// Maximum.
    pub max: f64,
}

impl Stats {
    /// Statistics of the finite values of `v` (all NaN for none).
    pub fn of(v: &[f64]) -> Stats {
        let mut s: Vec<f64> = v.iter().copied().filter(|x| x.is_finite()).collect();
        if s.is_empty() {
            return Stats {
                n: 0,
                mean: f64::NAN,
                p50: f64::NAN,
                p99: f64::NAN,
                p999: f64::NAN,
                max: f64::NAN,
            };
        }
        s.sort_by(f64::total_cmp);
        let n = s.len();
        let rank = |p: f64| s[((p * n as f64).ceil() as usize).clamp(1, n) - 1];
        Stats {
            n,
            mean: s.iter().sum::<f64>() / n as f64,
            p50: rank(0.5),
            p99: rank(0.99),
            p999: rank(0.999),
            max: s[n - 1],
        }
    }
}

impl RtReport {
    /// Statistics of the compute times of the solves that met their deadline.
    pub fn compute_stats(&self) -> Stats {
        Stats::of(&self.compute)
    }
    /// Statistics of the compute times of every finished solve, on time or
    /// late ([`RtReport::compute`] and [`RtReport::late_compute`]).
    pub fn solve_stats(&self) -> Stats {
        let all: Vec<f64> = self
            .compute
            .iter()
            .chain(&self.late_compute)
            .copied()
            .collect();
        Stats::of(&all)
    }
    /// Statistics of the wake-up jitter.
    pub fn jitter_stats(&self) -> Stats {
        Stats::of(&self.jitter)
    }
    /// A few lines for the terminal.
    pub fn summary(&self) -> String {
        let c = self.compute_stats();
        let j = self.jitter_stats();
        let l = &self.link;
        let mut s = format!(
            "{} cycles at {} Hz: {} deadline miss(es), {} overrun tick(s), {} stale measurement(s), {} controller error(s)\n\
             compute: mean {:.1} us, p50 {:.1} us, p99 {:.1} us, p99.9 {:.1} us, max {:.1} us\n\
             jitter:  mean {:.1} us, p99 {:.1} us, max {:.1} us\n\
             link: {} received, {} lost, {} stale/duplicate, {} malformed, {} foreign, {} unauthenticated, {} sent",
            self.cycles, self.rate_hz, self.deadline_misses, self.overruns, self.stale_measurements,
            self.controller_errors, c.mean * 1e6, c.p50 * 1e6, c.p99 * 1e6, c.p999 * 1e6, c.max * 1e6,
            j.mean * 1e6, j.p99 * 1e6, j.max * 1e6, l.received, l.lost, l.stale_or_duplicate,
            l.malformed, l.foreign, l.unauthenticated, l.sent
        );
        if !self.late_compute.is_empty() {
            let all = self.solve_stats();
            s.push_str(&format!(
                "\nlate solves: {} (missed their deadline; {} cycle(s) started no solve meanwhile), \
                 all solves: p99.9 {:.1} us, max {:.1} us",
                self.late_compute.len(),
                self.busy_misses,
                all.p999 * 1e6,
                all.max * 1e6
            ));
        }
        if self.interrupted {
            s.push_str("\nINTERRUPTED: stopped by request before the end (partial run)");
        }
        if let Some(f) = &self.fault {
            s.push_str(&format!("\nFAULT: {f}"));
        }
        s
    }
}

/// A [`PlantIo`] whose measurement is a selection of another's signals
/// (a scenario's `[estimator] measured` indices against a remote
/// helicopter, which streams all its sensed signals).
pub struct SelectedIo<P> {
    inner: P,
    indices: Vec<usize>,
    buf: Vec<f64>,
}

impl<P: PlantIo> SelectedIo<P> {
    /// Selects `indices` of `inner`'s measurement.
    ///
    /// # Errors
    /// [`SimError::Mpc`] (a dimension error) if an index is beyond the
    /// plant's signals.
    pub fn new(inner: P, indices: Vec<usize>) -> Result<Self> {
        let n = inner.ny();
        if let Some(&i) = indices.iter().find(|&&i| i >= n) {
            return Err(recede::MpcError::dim("measured signal index (below)", n, i).into());
        }
        Ok(SelectedIo {
            buf: vec![0.0; n],
            inner,
            indices,
        })
    }
}

impl<P: PlantIo> PlantIo for SelectedIo<P> {
    fn ny(&self) -> usize {
        self.indices.len()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn read(&mut self, y: &mut [f64]) -> Result<Freshness> {
        let f = self.inner.read(&mut self.buf)?;
        for (yi, &i) in y.iter_mut().zip(&self.indices) {
            *yi = self.buf[i];
        }
        Ok(f)
    }
    fn write(&mut self, u: &[f64]) -> Result<()> {
        self.inner.write(u)
    }
    fn finish(&mut self) {
        self.inner.finish()
    }
    fn link_stats(&self) -> LinkStats {
        self.inner.link_stats()
    }
}

/// A [`Plant`](crate::plant::Plant) in this process, advanced in wall-clock
/// time: each read or write first integrates the plant from the previous
/// call to now under the held input. Measurements are always fresh.
pub struct LocalPlant<P> {
    plant: P,
    u: Vec<f64>,
    clock: Option<Instant>,
    t: f64,
}

impl<P: crate::plant::Plant> LocalPlant<P> {
    /// Wraps `plant`; its clock starts at the first read.
    pub fn new(plant: P) -> Self {
        let nu = plant.nu();
        LocalPlant {
            plant,
            u: vec![0.0; nu],
            clock: None,
            t: 0.0,
        }
    }

    /// The wrapped plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    fn catch_up(&mut self) -> Result<()> {
        let now = match self.clock {
            Some(c) => c.elapsed().as_secs_f64(),
            None => {
                self.clock = Some(Instant::now());
                0.0
            }
        };
        if now > self.t {
            self.plant.advance(self.t, now - self.t, &self.u)?;
            self.t = now;
        }
        Ok(())
    }
}

impl<P: crate::plant::Plant> PlantIo for LocalPlant<P> {
    fn ny(&self) -> usize {
        self.plant.ny()
    }
    fn nu(&self) -> usize {
        self.plant.nu()
    }
    fn read(&mut self, y: &mut [f64]) -> Result<Freshness> {
        self.catch_up()?;
        self.plant.measure(y);
        Ok(Freshness::Fresh)
    }
    fn write(&mut self, u: &[f64]) -> Result<()> {
        self.catch_up()?;
        self.u.copy_from_slice(u);
        Ok(())
    }
}

#[cfg(test)]
mod tests;
