//! Beyond the thesis (issue 6, item 5): the Chapter 6 controller in the
//! real-time loop with long horizons and at higher rates.
//!
//! Everything here is wall-clock timing on the machine that runs it; the
//! numbers vary with load and are reported with their sample counts.
//!
//! The longest 40 Hz horizon is searched on both QP paths of `LinearMpc`
//! (issue 15): condensed (the thesis's) and stagewise (Riccati interior
//! point, `O(l)` per step), each search capped by its own time budget, not
//! by memory.

use super::common::DEG;
use super::helicopter_ch6::{metrics, BASIS_Q_PSIDOT};
use crate::error::Result;
use crate::report::{num, Check, Experiment, Table, Tolerance};
use recede::basis::{BasisKind, BasisSpec};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, QpPath, SoftPenalty, Weights};
use recede_plants::helicopter::Helicopter;
use recede_sim::helicopter::{Ch6Settings, HelicopterPlant, Run, CH6_Q, CH6_R, CH6_U_MAX};
use recede_sim::plot::{Figure, Panel};
use recede_sim::realtime::{run_realtime, LocalPlant, RtReport, RtSettings, Stats};
use recede_sim::sim::simulate;
use serde_json::{json, Value};

/// The 40 Hz period (s).
const PERIOD_40HZ: f64 = 0.025;

/// The compute budget of the horizon search (s): the real-time loop's
/// deadline, [`RtSettings::budget_fraction`] (default 0.9) of the period, so
/// that a horizon the search passes meets the loop's deadline offline (a
/// search against the whole period passed horizons whose worst solves the
/// loop then counted as misses).
fn deadline_40hz() -> f64 {
    RtSettings::default().budget_fraction * PERIOD_40HZ
}
/// Wall-clock budget of one horizon search (s): a probe whose predicted
/// cost (the last probe's, scaled by `(l / l_last)^3` on the condensed
/// path, whose build is `O(l^3)`, and by `l / l_last` on the stagewise
/// one) would exceed what is left is not run, and the search reports that
/// it stopped at its time cap. The stagewise budget covers probes of a few
/// thousand stages (one probe at l = 1280 took about 3 s of the 241 steps).
const BUDGET_CONDENSED_S: f64 = 8.0;
const BUDGET_STAGEWISE_S: f64 = 30.0;
/// Bisection steps after the first failing probe (condensed, stagewise):
/// the stagewise bracket is wider (its probes jump, see [`next_probe`]).
const BISECT_CONDENSED: usize = 2;
const BISECT_STAGEWISE: usize = 4;
/// Simulated seconds per offline probe of the horizon search.
const PROBE_S: f64 = 6.0;
/// Seconds of each real-time run.
const RT_S: f64 = 3.0;

/// The long-horizon controller: Chapter 6 weights plus Q(psidot) (the l = 15
/// tuning, which keeps every l >= 12 stable), the input limits and a soft
/// roll limit of +-35 deg (long horizons otherwise plan rolls the linear
/// model cannot fly), optionally a Legendre basis of 10 per input.
fn long_settings(l: usize, dt: f64, basis: bool) -> Ch6Settings {
    let mut q = CH6_Q;
    q[3] = BASIS_Q_PSIDOT;
    Ch6Settings {
        dt,
        horizon: l,
        roll_limit_deg: Some(35.0),
        basis: basis.then(|| BasisSpec::new(BasisKind::Legendre, 10.min(l))),
        q,
        ..Default::default()
    }
}

/// The interior-point tolerance of the second stagewise search: HPIPM's
/// "speed" mode (the acados figures issue 15 compares with) stops at
/// stationarity residuals of 1e-6; the default, 1e-9, is what the tests of
/// both paths' agreement use.
const SPEED_TOL: f64 = 1e-6;

/// The speed search's interior-point start (`init_range` and `soft_init`
/// of `RiccatiSettings`): slacks at most 0.1 of the row's width from their
/// bound, soft slacks 0.1 beyond the violation.
const SPEED_INIT_RANGE: f64 = 0.1;

/// Partial condensing of the stagewise searches
/// (`RiccatiSettings::cond_block`): blocks of 4 stages, as the acados
/// figures of issue 15 (HPIPM with partial condensing, block 4). Measured
/// on this problem at l = 1500 (tol 1e-9, five alternated runs of the
/// 241-step probe): per-step mean 8.1-9.5 ms against 9.6-12.1 ms without,
/// maximum 17.6-22.2 ms against 22.4-34.3 ms, the same iterations.
const STAGEWISE_COND_BLOCK: usize = 4;

/// `recede_sim::helicopter::ch6_mpc` on the QP path `path` (the same
/// model, weights and limits); `tol` the stagewise interior point's
/// tolerance (`None`: the default); the stagewise path partially condensed
/// ([`STAGEWISE_COND_BLOCK`]).
fn long_mpc(s: &Ch6Settings, path: QpPath, tol: Option<f64>) -> Result<LinearMpc> {
    let model = Helicopter::new(s.params)?.hover_model(s.dt)?;
    let mut c = Constraints::input_limits(&[CH6_U_MAX, CH6_U_MAX]);
    if let Some(deg) = s.roll_limit_deg {
        let r = deg.to_radians();
        let inf = f64::INFINITY;
        c.y_min = vec![-inf, -inf, -inf, -inf, -r, -inf];
        c.y_max = vec![inf, inf, inf, inf, r, inf];
        c.soft_outputs = Some(SoftPenalty::default());
    }
    let mut settings = LinearMpcSettings {
        constraints: Some(c),
        basis: s.basis.clone(),
        qp_path: path,
        ..LinearMpcSettings::new(s.horizon, Weights::diagonal(&s.q, &[CH6_R, CH6_R]))
    };
    settings.stagewise.cond_block = STAGEWISE_COND_BLOCK;
    if let Some(t) = tol {
        settings.stagewise.tol = t;
        if t == SPEED_TOL {
            // Speed mode: also the cold start scaled to the narrow roll row
            // (`RiccatiSettings::init_range`, opt-in: it helps this problem
            // and not every problem).
            settings.stagewise.init_range = Some(SPEED_INIT_RANGE);
            settings.stagewise.soft_init = Some(SPEED_INIT_RANGE);
        }
    }
    Ok(LinearMpc::new(model, settings)?)
}

/// p99.9 of the per-step compute time of Q3 simulated offline for `PROBE_S`.
fn offline_p999(s: &Ch6Settings, path: QpPath, tol: Option<f64>) -> Result<(Stats, f64)> {
    let mut mpc = long_mpc(s, path, tol)?;
    let mut plant = HelicopterPlant::at_rest();
    let reference = |t: f64, r: &mut [f64]| Run::Q3.reference(t, r);
    let res = simulate(&mut plant, &mut mpc, &reference, PROBE_S)?;
    let st = Stats::of(&res.solve_times());
    let f = metrics(res);
    Ok((st, f.max_roll_deg))
}

/// The real-time loop at `rate` Hz for `RT_S` seconds of Q3 with a local plant.
fn rt_run(s: &Ch6Settings, path: QpPath, tol: Option<f64>) -> Result<RtReport> {
    let mpc = long_mpc(s, path, tol)?;
    let mut plant = LocalPlant::new(HelicopterPlant::at_rest());
    let reference = |t: f64, r: &mut [f64]| Run::Q3.reference(t, r);
    let settings = RtSettings {
        duration: RT_S,
        record_trajectory: true,
        ..Default::default()
    };
    Ok(run_realtime(
        &mut plant,
        Box::new(mpc),
        &reference,
        &settings,
    )?)
}

/// Real-time runs below the searched horizon when a run misses a deadline
/// (at most this many), each at [`RT_BACKOFF_FACTOR`] of the last.
const RT_BACKOFF: usize = 3;
const RT_BACKOFF_FACTOR: f64 = 0.8;

/// The real loop at the longest horizon that met every deadline.
struct RtLongest {
    /// Horizon of the reported run (the searched one, or backed off).
    horizon: usize,
    /// The run at `horizon`.
    report: RtReport,
    /// Every run as (horizon, deadline misses), from the searched horizon down.
    tried: Vec<(usize, usize)>,
}

/// The real-time loop at the searched horizon `longest` and, while a run
/// misses deadlines, at [`RT_BACKOFF_FACTOR`] of the last horizon (at most
/// [`RT_BACKOFF`] times, not below 10). In the loop a late solve is adopted
/// a cycle late, the closed loop leaves the offline trajectory (rolls past
/// the soft limit; more steps with the roll rows active, whose solves take
/// 10-16 interior-point iterations instead of 5) and lateness feeds
/// itself, so a horizon at the offline search's edge can fail in the loop
/// (seen: 52 misses in 120 cycles at l = 1406, whose offline p99.9 was 16
/// ms). The report is the last run: the first without a miss, or the
/// shortest tried.
fn rt_longest(longest: usize, basis: bool, path: QpPath, tol: Option<f64>) -> Result<RtLongest> {
    let mut l = longest.max(10);
    let mut tried = Vec::new();
    loop {
        let report = rt_run(&long_settings(l, PERIOD_40HZ, basis), path, tol)?;
        tried.push((l, report.deadline_misses));
        let next = (l as f64 * RT_BACKOFF_FACTOR).round() as usize;
        if report.deadline_misses == 0 || tried.len() > RT_BACKOFF || next < 10 {
            return Ok(RtLongest {
                horizon: l,
                report,
                tried,
            });
        }
        l = next;
    }
}

struct Search {
    tried: Vec<(usize, Stats, f64)>,
    longest: usize,
    /// Offline p99.9 of the probe at `longest` (s; NaN when none passed).
    longest_p999: f64,
    /// The search stopped at its time budget, not at a failing horizon.
    capped: bool,
    /// Wall time of the search (s).
    seconds: f64,
}

/// The probe after a pass at `l` with offline p99.9 `p999`: doubling on the
/// condensed path (its cost grows as `l^3`, no useful extrapolation); on the
/// stagewise path, whose per-step cost is linear in `l`, 0.9 of the horizon
/// that the linear extrapolation `l * deadline / p999` puts at the deadline,
/// kept between `2 l` and `8 l` (small probes' p99.9 is mostly the
/// machine's scheduling noise, so one probe may not jump further).
fn next_probe(path: QpPath, l: usize, p999: f64) -> usize {
    if path == QpPath::Condensed || p999.is_nan() || p999 <= 0.0 {
        return 2 * l;
    }
    let predicted = 0.9 * l as f64 * deadline_40hz() / p999;
    (predicted.round() as usize).clamp(2 * l, 8 * l)
}

/// From l = 10 up ([`next_probe`]) until the offline p99.9 reaches the
/// deadline ([`deadline_40hz`]), then bisection steps between the last pass and the first fail;
/// every probe is skipped when its predicted cost exceeds the time left of
/// `budget`.
fn search(basis: bool, path: QpPath, budget: f64, tol: Option<f64>) -> Result<Search> {
    let start = std::time::Instant::now();
    let growth = if path == QpPath::Condensed { 3 } else { 1 };
    let mut tried = Vec::new();
    // (l, seconds) of the last probe.
    let mut last: Option<(usize, f64)> = None;
    let mut probe = |l: usize, tried: &mut Vec<(usize, Stats, f64)>| -> Result<Option<bool>> {
        let left = budget - start.elapsed().as_secs_f64();
        let predicted = last.map_or(0.0, |(l0, t0)| t0 * (l as f64 / l0 as f64).powi(growth));
        if predicted > left {
            return Ok(None);
        }
        let t0 = std::time::Instant::now();
        let (st, roll) = offline_p999(&long_settings(l, PERIOD_40HZ, basis), path, tol)?;
        let took = t0.elapsed().as_secs_f64();
        last = Some((l, took));
        tried.push((l, st, roll));
        if st.p999 < deadline_40hz() {
            return Ok(Some(true));
        }
        // With fewer than 1000 steps the p99.9 is the maximum, so one
        // preemption of the process by another on this shared machine fails
        // a probe. A failed probe is run once more (when the budget allows)
        // and the horizon passes if the repeat does: a real failure repeats.
        if took > budget - start.elapsed().as_secs_f64() {
            return Ok(Some(false));
        }
        let (st, roll) = offline_p999(&long_settings(l, PERIOD_40HZ, basis), path, tol)?;
        tried.push((l, st, roll));
        Ok(Some(st.p999 < deadline_40hz()))
    };
    let (mut good, mut bad) = (0usize, None);
    let mut capped = false;
    let mut l = 10;
    loop {
        match probe(l, &mut tried)? {
            Some(true) => {
                good = l;
                let p999 = tried.last().map_or(f64::NAN, |t| t.1.p999);
                l = next_probe(path, l, p999);
            }
            Some(false) => {
                bad = Some(l);
                break;
            }
            None => {
                capped = true;
                break;
            }
        }
    }
    // Bisect between the last pass and the first fail (or the probe the
    // budget skipped) while the budget allows.
    let mut hi = bad.unwrap_or(l);
    let mut lo = good;
    let steps = if path == QpPath::Condensed {
        BISECT_CONDENSED
    } else {
        BISECT_STAGEWISE
    };
    for _ in 0..steps {
        let mid = (lo + hi) / 2;
        if mid <= lo || mid >= hi {
            break;
        }
        match probe(mid, &mut tried)? {
            Some(true) => lo = mid,
            Some(false) => hi = mid,
            None => {
                capped = true;
                break;
            }
        }
    }
    // The passing run of the longest horizon (the last run at it).
    let longest_p999 = tried
        .iter()
        .rev()
        .find(|t| t.0 == lo)
        .map_or(f64::NAN, |t| t.1.p999);
    Ok(Search {
        tried,
        longest: lo,
        longest_p999,
        capped,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// [`rt_values`] of the reported run, with its horizon, whether it met
/// every deadline and the back-off runs.
fn rt_longest_values(r: &RtLongest) -> Value {
    let mut v = rt_values(&r.report);
    if let Value::Object(m) = &mut v {
        m.insert("horizon".into(), Value::from(r.horizon));
        m.insert(
            "met_every_deadline".into(),
            Value::from(r.report.deadline_misses == 0),
        );
        let tried: Vec<Value> = r
            .tried
            .iter()
            .map(|(l, misses)| json!({"horizon": l, "deadline_misses": misses}))
            .collect();
        m.insert("runs".into(), Value::from(tried));
    }
    v
}

fn rt_values(r: &RtReport) -> Value {
    let c = r.compute_stats();
    let j = r.jitter_stats();
    let roll = r.y.iter().map(|y| y[4].abs() * DEG).fold(0.0f64, f64::max);
    json!({
        "rate_hz": r.rate_hz, "cycles": r.cycles, "deadline_misses": r.deadline_misses,
        "overruns": r.overruns, "samples": c.n, "compute_mean_s": c.mean, "compute_p999_s": c.p999,
        "compute_max_s": c.max, "jitter_p99_s": j.p99, "jitter_max_s": j.max,
        "max_abs_roll_deg": roll,
        "late_solves": r.late_compute.len(), "busy_misses": r.busy_misses,
        "solve_p999_s": r.solve_stats().p999, "solve_max_s": r.solve_stats().max,
        "pitch_at_end_deg": r.y.last().map_or(f64::NAN, |y| y[0] * DEG),
    })
}

/// The `realtime` experiment.
///
/// # Errors
/// Controller construction or simulation errors.
pub fn realtime() -> Result<Experiment> {
    let plain = search(false, QpPath::Condensed, BUDGET_CONDENSED_S, None)?;
    let stagewise = search(false, QpPath::Stagewise, BUDGET_STAGEWISE_S, None)?;
    let speed = search(
        false,
        QpPath::Stagewise,
        BUDGET_STAGEWISE_S,
        Some(SPEED_TOL),
    )?;
    let basis = search(true, QpPath::Condensed, BUDGET_CONDENSED_S, None)?;
    let rt_plain = rt_longest(plain.longest, false, QpPath::Condensed, None)?;
    let rt_stagewise = rt_longest(stagewise.longest, false, QpPath::Stagewise, None)?;
    let rt_speed = rt_longest(speed.longest, false, QpPath::Stagewise, Some(SPEED_TOL))?;
    let rt_basis = rt_longest(basis.longest, true, QpPath::Condensed, None)?;
    let mut rates = Vec::new();
    for hz in [40.0, 200.0, 1000.0] {
        let s = Ch6Settings {
            dt: 1.0 / hz,
            ..Default::default()
        };
        rates.push((hz, rt_run(&s, QpPath::Condensed, None)?));
    }
    let mut e = Experiment::new("realtime", "Real-time loop: long horizons and higher rates")
        .summary(format!(
            "The Chapter 6 controller in the fixed-rate loop against the nonlinear helicopter \
             simulated in the same process in wall-clock time (Q3 from rest). Longest horizon: \
             l = m from 10 up while the p99.9 of the per-step compute time over {PROBE_S} s \
             of Q3 simulated offline ({} steps) stays under the loop's deadline (90% of the \
             25 ms period: 22.5 ms), then bisected \
             between the last pass and the first fail (a failing probe is run once more and \
             passes if the repeat does: with fewer than 1000 steps one preemption by another \
             process fails a probe), on each QP path of LinearMpc: condensed \
             (the thesis's; pulses and the basis; doubled, bisected {BISECT_CONDENSED} times) \
             and stagewise (pulses; Riccati interior point, partially condensed in blocks of \
             {STAGEWISE_COND_BLOCK} stages as HPIPM in the acados figures; its cost is \
             linear in l, so each next probe is 0.9 of the horizon the last pass extrapolates \
             to the deadline, 2 to 8 times the last; bisected {BISECT_STAGEWISE} times), at \
             the interior point's default tolerance (1e-9) and at {SPEED_TOL:e} (the \
             stationarity tolerance of HPIPM's speed mode, which the acados figures of \
             issue 15 used), the latter with the interior point's start scaled to the \
             row widths (init_range = soft_init = {SPEED_INIT_RANGE}). \
             Each search has a time budget ({BUDGET_CONDENSED_S} s condensed, \
             {BUDGET_STAGEWISE_S} s stagewise): a probe whose predicted cost exceeds what is \
             left is skipped and the search reports its time cap. Each winner is then run \
             {RT_S} s in the real loop, and while a run misses a deadline the loop is run \
             again at {RT_BACKOFF_FACTOR} of the horizon (at most {RT_BACKOFF} times): in \
             the loop a late solve is adopted a cycle late, the closed loop leaves the \
             offline trajectory and lateness feeds itself, so a horizon at the search's edge \
             can fail there (rt_at_longest_horizon*: horizon, met_every_deadline, runs). Long-horizon runs use Q(psidot) = {BASIS_Q_PSIDOT} and \
             a soft roll limit of 35 deg; the basis is Legendre, 10 per input. Rates: l = m = \
             10 at 40, 200 and 1000 Hz (prediction 0.25, 0.05, 0.01 s), {RT_S} s each. With \
             fewer than 1000 samples the p99.9 is the maximum (conservative). In the real \
             loop a solve that ends after its deadline (90% of the period) is adopted late \
             and its time is kept apart from the on-time compute times (late_solves, \
             solve_p999_s over both); the cycles it overlaps start no solve (busy_misses).",
            (PROBE_S / PERIOD_40HZ).round() as usize + 1
        ))
        .value(
            "longest_horizon_40hz",
            Value::from(plain.longest.max(stagewise.longest)),
        )
        .value("longest_horizon_40hz_condensed", Value::from(plain.longest))
        .value(
            "longest_horizon_40hz_stagewise",
            Value::from(stagewise.longest),
        )
        .value(
            "longest_horizon_40hz_stagewise_capped",
            Value::from(stagewise.capped),
        )
        .value(
            "longest_horizon_40hz_stagewise_p999_s",
            num(stagewise.longest_p999),
        )
        .value(
            "longest_horizon_40hz_stagewise_speed",
            Value::from(speed.longest),
        )
        .value(
            "longest_horizon_40hz_stagewise_speed_capped",
            Value::from(speed.capped),
        )
        .value(
            "longest_horizon_40hz_stagewise_speed_p999_s",
            num(speed.longest_p999),
        )
        .value("stagewise_speed_tol", num(SPEED_TOL))
        .value("stagewise_speed_init_range", num(SPEED_INIT_RANGE))
        .value(
            "search_seconds",
            json!({"condensed": plain.seconds, "stagewise": stagewise.seconds,
                "stagewise_speed": speed.seconds, "basis": basis.seconds}),
        )
        .value("longest_horizon_40hz_basis", Value::from(basis.longest))
        .value("longest_horizon_40hz_capped", Value::from(plain.capped))
        .value(
            "longest_horizon_40hz_basis_capped",
            Value::from(basis.capped),
        )
        .value("rt_at_longest_horizon", rt_longest_values(&rt_plain))
        .value(
            "rt_at_longest_horizon_stagewise",
            rt_longest_values(&rt_stagewise),
        )
        .value(
            "rt_at_longest_horizon_stagewise_speed",
            rt_longest_values(&rt_speed),
        )
        .value("rt_at_longest_horizon_basis", rt_longest_values(&rt_basis))
        .thesis("longest_horizon_40hz", Value::from(10))
        .thesis("longest_horizon_40hz_basis", Value::from(15));
    for (hz, r) in &rates {
        let key = format!("rate_{}hz", *hz as usize);
        e = e.value(key, rt_values(r));
    }
    let mut rows = Vec::new();
    for (what, s) in [
        ("pulses, condensed", &plain),
        ("pulses, stagewise", &stagewise),
        ("pulses, stagewise, tol 1e-6", &speed),
        ("Legendre basis, condensed", &basis),
    ] {
        for (l, st, roll) in &s.tried {
            rows.push(vec![
                what.to_string(),
                l.to_string(),
                st.n.to_string(),
                format!("{:.3}", st.mean * 1e3),
                format!("{:.3}", st.p999 * 1e3),
                format!("{roll:.1}"),
            ]);
        }
    }
    e = e.table(Table {
        caption: "Horizon search at 40 Hz (offline probes of Q3)".into(),
        header: [
            "controller",
            "l = m",
            "steps",
            "mean (ms)",
            "p99.9 (ms)",
            "max |roll| (deg)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    });
    let mut rrows = Vec::new();
    let mut label_runs: Vec<(String, &RtReport)> = vec![
        (
            format!("l = {} pulses, 40 Hz", rt_plain.horizon),
            &rt_plain.report,
        ),
        (
            format!("l = {} pulses, stagewise, 40 Hz", rt_stagewise.horizon),
            &rt_stagewise.report,
        ),
        (
            format!(
                "l = {} pulses, stagewise, tol 1e-6, 40 Hz",
                rt_speed.horizon
            ),
            &rt_speed.report,
        ),
        (
            format!("l = {} basis, 40 Hz", rt_basis.horizon),
            &rt_basis.report,
        ),
    ];
    for (hz, r) in &rates {
        label_runs.push((format!("l = 10, {hz} Hz"), r));
    }
    for (label, r) in &label_runs {
        let c = r.compute_stats();
        let j = r.jitter_stats();
        rrows.push(vec![
            label.clone(),
            r.cycles.to_string(),
            r.deadline_misses.to_string(),
            r.overruns.to_string(),
            format!("{:.3}", c.mean * 1e3),
            format!("{:.3}", c.p999 * 1e3),
            format!("{:.3}", j.p99 * 1e3),
            format!("{:.3}", j.max * 1e3),
        ]);
    }
    e = e.table(Table {
        caption: "Real-time runs (compute and wake-up jitter in ms)".into(),
        header: [
            "run",
            "cycles",
            "misses",
            "overruns",
            "mean",
            "p99.9",
            "jitter p99",
            "jitter max",
        ]
        .map(String::from)
        .to_vec(),
        rows: rrows,
    });
    let mut fig = Figure::new(
        "realtime-compute",
        "Per-cycle compute time in the real-time loop",
    );
    for (label, r) in &label_runs {
        let ms: Vec<f64> = r.compute.iter().map(|c| c * 1e3).collect();
        let k: Vec<f64> = (0..ms.len()).map(|i| i as f64).collect();
        fig = fig.panel(
            Panel::new(label.clone(), "cycle", "compute (ms)")
                .points("compute", k, ms)
                .hline(1e3 / r.rate_hz, "period"),
        );
    }
    e = e.figure(fig.columns(2)).note(
        "Measured on a shared 2-core machine (other processes may run meanwhile): treat \
         the timings as upper bounds of what the code needs, not as properties of the code.",
    );
    let e = e
        .value("period_40hz_s", num(PERIOD_40HZ))
        .value("search_deadline_s", num(deadline_40hz()))
        .check(Check::at(
            "longest 40 Hz horizon, pulses (condensed)",
            "/longest_horizon_40hz_condensed",
            10,
            Tolerance::NotComparable,
            "not comparable: the thesis's limit was its 500 MHz PC under MATLAB/WinCon; ours is this \
             machine with compiled Rust",
        ))
        .check(Check::at(
            "longest 40 Hz horizon, basis",
            "/longest_horizon_40hz_basis",
            15,
            Tolerance::NotComparable,
            "not comparable: as above (ours may stop at the search cap, see the values)",
        ))
        .check(
            Check::derived(
                "longest 40 Hz horizon: pulses, then basis",
                Value::from(vec![plain.longest, basis.longest]),
                Value::from(vec![10, 15]),
                Tolerance::Trend,
                "qualitative: trend only; the basis allows a longer prediction in the same period (6.5)",
            )
            .labels(["pulses", "basis"]),
        )
        .check(Check::beyond(
            "longest 40 Hz horizon, pulses, stagewise QP",
            "/longest_horizon_40hz_stagewise",
            "the thesis had only the condensed QP (issue 15: target at least 1500 steps)",
        ))
        .check(Check::beyond(
            "longest 40 Hz horizon, pulses, stagewise QP, tolerance 1e-6",
            "/longest_horizon_40hz_stagewise_speed",
            "the thesis had only the condensed QP (issue 15: acados with HPIPM's speed mode \
             extrapolates to about 1400 steps)",
        ))
        .check(Check::beyond(
            "longest 40 Hz horizon in the real loop, stagewise QP",
            "/rt_at_longest_horizon_stagewise/horizon",
            "the thesis had only the condensed QP (the searched horizon, backed off by 0.8 \
             while a real-time run misses a deadline; see met_every_deadline and runs)",
        ))
        .check(Check::beyond(
            "longest 40 Hz horizon in the real loop, stagewise QP, tolerance 1e-6",
            "/rt_at_longest_horizon_stagewise_speed/horizon",
            "the thesis had only the condensed QP (as above)",
        ))
        .check(Check::beyond(
            "real-time p99.9 solve time at the longest stagewise horizon",
            "/rt_at_longest_horizon_stagewise/solve_p999_s",
            "the thesis had only the condensed QP (on-time and late solves together, at the \
             real loop's horizon above)",
        ))
        .check(Check::beyond(
            "deadline misses at 1 kHz",
            "/rate_1000hz/deadline_misses",
            "the thesis ran at 40 Hz only",
        ));
    Ok(e)
}
