//! `future-obstacle` (thesis Section 10.1, beyond the thesis): the
//! helicopter travels past a virtual obstacle, a lower limit on its pitch
//! (elevation) that changes with time and is given to the controller over
//! its horizon as a per-step limit (`BoundSchedule`), shaped as a pulse
//! and as a ramp that ends at the obstacle.

use super::common::DEG;
use super::future_common::{fly, heli_mpc, settings_note, Feed, Loop};
use crate::error::Result;
use crate::report::{nums, Check, Experiment};
use recede::linear::{BoundSchedule, Constraints, PerStepChannels, SoftPenalty};
use recede_sim::helicopter::CH6_DT;
use recede_sim::plot::{Figure, Panel};
use serde_json::{json, Value};

/// The horizons compared (steps at 40 Hz).
pub const HORIZONS: [usize; 3] = [10, 40, 80];
/// The travel manoeuvre: yaw ramps from 0 to [`TRAVEL_DEG`] over
/// [[`TRAVEL_FROM_S`], [`TRAVEL_TO_S`]].
pub const TRAVEL_DEG: f64 = 90.0;
/// Start of the travel ramp (s).
pub const TRAVEL_FROM_S: f64 = 2.0;
/// End of the travel ramp (s).
pub const TRAVEL_TO_S: f64 = 10.0;
/// The obstacle: pitch must be at least [`OBSTACLE_DEG`] while the travel
/// passes it, over [[`OBSTACLE_FROM_S`], [`OBSTACLE_TO_S`]] (yaw 34..56 deg).
pub const OBSTACLE_DEG: f64 = 8.0;
/// Start of the obstacle (s).
pub const OBSTACLE_FROM_S: f64 = 5.0;
/// End of the obstacle (s).
pub const OBSTACLE_TO_S: f64 = 7.0;
/// Length of the ramp before the obstacle (s): the limit rises from 0 to
/// [`OBSTACLE_DEG`] over it and ends at the obstacle's start.
pub const RAMP_S: f64 = 2.0;
/// Length of a run (s).
pub const RUN_S: f64 = 16.0;

/// The two shapes of the limit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Shape {
    /// The obstacle alone: the limit jumps to its height at its start.
    Pulse,
    /// A ramp up to the obstacle's height that ends where it begins.
    Ramp,
}

impl Shape {
    fn name(self) -> &'static str {
        match self {
            Shape::Pulse => "pulse",
            Shape::Ramp => "ramp",
        }
    }

    /// The lower pitch limit (rad) at time `t`, `-inf` where there is none.
    pub fn limit(self, t: f64) -> f64 {
        let h = OBSTACLE_DEG.to_radians();
        if (OBSTACLE_FROM_S..=OBSTACLE_TO_S).contains(&t) {
            h
        } else if self == Shape::Ramp && (OBSTACLE_FROM_S - RAMP_S..OBSTACLE_FROM_S).contains(&t) {
            h * (t - (OBSTACLE_FROM_S - RAMP_S)) / RAMP_S
        } else {
            f64::NEG_INFINITY
        }
    }
}

/// The travel reference (rad) at `t`; pitch reference 0.
fn travel(t: f64) -> f64 {
    let w = ((t - TRAVEL_FROM_S) / (TRAVEL_TO_S - TRAVEL_FROM_S)).clamp(0.0, 1.0);
    TRAVEL_DEG.to_radians() * w
}

struct Pass {
    shape: Shape,
}

impl Feed for Pass {
    fn now(&mut self, _k: usize, t: f64, r: &mut [f64]) {
        r.fill(0.0);
        r[2] = travel(t);
    }
    fn horizon(&mut self, _k: usize, t: f64, _past: &[[f64; 6]], out: &mut [f64]) {
        out.fill(0.0);
        for (i, row) in out.chunks_mut(6).enumerate() {
            row[2] = travel(t + i as f64 * CH6_DT);
        }
    }
    fn bounds(&mut self, _k: usize, t: f64, b: &mut BoundSchedule) -> bool {
        for (i, lo) in b.y_min.chunks_mut(6).enumerate() {
            lo[0] = self.shape.limit(t + i as f64 * CH6_DT);
        }
        true
    }
}

/// One pass and its metrics.
pub struct PassRun {
    /// The loop.
    pub run: Loop,
    /// Smallest `pitch - limit` (deg) where the limit is finite (negative: inside).
    pub min_clearance_deg: f64,
    /// Largest `limit - pitch` (deg, 0 if never inside).
    pub max_violation_deg: f64,
    /// Largest |u| (N).
    pub peak_input: f64,
    /// When the travel is within 1 deg of its end for good (s).
    pub manoeuvre_s: f64,
}

/// Flies the manoeuvre at horizon `l` past the obstacle of `shape` (the
/// pitch limit softened, so an unreachable limit is relaxed, not a failure).
///
/// # Errors
/// Controller or plant errors.
pub fn pass(shape: Shape, l: usize) -> Result<PassRun> {
    let edit = |c: &mut Constraints| {
        c.per_step = PerStepChannels::outputs(&[0]);
        c.soft_outputs = Some(SoftPenalty::default());
    };
    let mut mpc = heli_mpc(l, true, edit, None)?;
    let run = fly(&mut mpc, l, &mut Pass { shape }, RUN_S)?;
    let mut min_clear = f64::INFINITY;
    for (x, &t) in run.x.iter().zip(&run.t) {
        let lim = shape.limit(t);
        if lim.is_finite() {
            min_clear = min_clear.min((x[0] - lim) * DEG);
        }
    }
    let peak_input = run
        .u
        .iter()
        .flat_map(|u| u.iter())
        .fold(0.0f64, |m, v| m.max(v.abs()));
    let yaw = run.deg(2);
    let manoeuvre_s = super::common::settle_time(
        &run.t,
        &yaw.iter().map(|y| y - TRAVEL_DEG).collect::<Vec<_>>(),
        1.0,
    );
    Ok(PassRun {
        min_clearance_deg: min_clear,
        max_violation_deg: (-min_clear).max(0.0),
        peak_input,
        manoeuvre_s,
        run,
    })
}

/// `{shape: [f(run) per horizon]}`.
fn by_shape(f: &dyn Fn(&PassRun) -> f64, runs: &[(Shape, Vec<PassRun>)]) -> Value {
    let mut o = serde_json::Map::new();
    for (s, rs) in runs {
        o.insert(s.name().into(), nums(&rs.iter().map(f).collect::<Vec<_>>()));
    }
    Value::Object(o)
}

/// The experiment.
///
/// # Errors
/// Controller or plant errors.
pub fn future_obstacle() -> Result<Experiment> {
    let mut runs = Vec::new();
    for shape in [Shape::Pulse, Shape::Ramp] {
        let mut rs = Vec::new();
        for &l in &HORIZONS {
            rs.push(pass(shape, l)?);
        }
        runs.push((shape, rs));
    }
    let values: Vec<(&str, Value)> = vec![
        (
            "min_clearance_deg",
            by_shape(&|r| r.min_clearance_deg, &runs),
        ),
        (
            "max_violation_deg",
            by_shape(&|r| r.max_violation_deg, &runs),
        ),
        ("peak_input", by_shape(&|r| r.peak_input, &runs)),
        ("manoeuvre_time_s", by_shape(&|r| r.manoeuvre_s, &runs)),
        ("mean_solve_s", by_shape(&|r| r.run.mean_solve_s(), &runs)),
    ];
    let mut fig = Figure::new(
        "future-obstacle",
        "Travel past an obstacle given as a per-step lower pitch limit",
    );
    for (shape, rs) in &runs {
        let t = &rs[0].run.t;
        let lim: Vec<f64> = t
            .iter()
            .map(|&t| {
                let v = shape.limit(t);
                if v.is_finite() {
                    v * DEG
                } else {
                    0.0
                }
            })
            .collect();
        let mut p = Panel::new(
            format!("Pitch, {} limit", shape.name()),
            "t (s)",
            "pitch (deg)",
        )
        .dashed("limit (0 where none)", t.clone(), lim);
        for (r, l) in rs.iter().zip(HORIZONS) {
            p = p.line(format!("l = {l}"), r.run.t.clone(), r.run.deg(0));
        }
        fig = fig.panel(p);
    }
    let (_, ramp) = &runs[1];
    let mut yaw = Panel::new("Travel (ramp limit)", "t (s)", "yaw (deg)").dashed(
        "reference",
        ramp[0].run.t.clone(),
        ramp[0].run.ref_deg(2),
    );
    let mut u = Panel::new("Front thrust (ramp limit)", "t (s)", "u1 (N)");
    for (r, l) in ramp.iter().zip(HORIZONS) {
        yaw = yaw.line(format!("l = {l}"), r.run.t.clone(), r.run.deg(2));
        u = u.line(
            format!("l = {l}"),
            r.run.t.clone(),
            r.run.u.iter().map(|u| u[0]).collect(),
        );
    }
    fig = fig.panel(yaw).panel(u).columns(2);
    let labels: Vec<String> = HORIZONS.iter().map(|l| format!("l = {l}")).collect();
    let why = "the thesis only proposes obstacles as time-varying constraints (Section 10.1)";
    let mut e = Experiment::new(
        "future-obstacle",
        "Obstacle avoidance: a time-varying pitch limit, pulse and ramp, l = 10, 40, 80 (10.1)",
    )
    .summary(format!(
        "The helicopter travels {TRAVEL_DEG} deg (yaw ramp over [{TRAVEL_FROM_S}, {TRAVEL_TO_S}] s) \
         past an obstacle that needs pitch >= {OBSTACLE_DEG} deg over [{OBSTACLE_FROM_S}, \
         {OBSTACLE_TO_S}] s. The limit is passed to the controller each step over its horizon \
         (per-step output limits, softened); as a pulse, and as a ramp from 0 over the \
         {RAMP_S} s before the obstacle that ends at it."
    ))
    .value("horizons", json!(HORIZONS));
    for (k, v) in values {
        e = e.value(k, v);
    }
    for (key, what) in [
        ("min_clearance_deg", "smallest clearance (deg)"),
        ("max_violation_deg", "largest violation (deg)"),
        ("peak_input", "peak |u| (N)"),
        ("manoeuvre_time_s", "manoeuvre time (s)"),
    ] {
        for shape in ["pulse", "ramp"] {
            e = e.check(
                Check::beyond(format!("{what}, {shape}"), format!("/{key}/{shape}"), why)
                    .labels(labels.clone()),
            );
        }
    }
    Ok(e.figure(fig)
        .note(
            "min_clearance_deg: the smallest pitch minus limit (true state) where the limit is \
             finite; max_violation_deg its negative part; peak_input the largest |u| of either \
             motor; manoeuvre_time_s when the travel stays within 1 deg of its end. \
             The limit is soft (l1 and quadratic penalty): where the motors cannot reach it in \
             time the QP relaxes it instead of failing.",
        )
        .note(format!(
            "{} The pitch limit is added as a per-step soft lower limit on the pitch \
             output; the roll limit stays in force at every step.",
            settings_note("l = m = 10, 40, 80")
        ))
        .note(format!(
            "Expected (Section 10.1): obstacles could be expressed as constraints that vary \
             along the horizon, and a controller that sees them early enough climbs before \
             them. Found: with the short thesis horizon (0.25 s) a pulse is seen too late to \
             climb {OBSTACLE_DEG} deg in time with |u| <= 1.25 N: it is violated by {:.2} deg \
             and the late climb overshoots; the ramp starts the climb earlier and is kept \
             (violation {:.2} deg). With 1 s or 2 s of horizon both shapes are kept to within \
             {:.2} deg (the softened limit and the encoder quantisation). A null manoeuvre \
             time means the travel was not within 1 deg of its end for good by the end of the \
             run ({RUN_S} s): at l = 10 the travel follows its ramp late and slowly (the same \
             slow travel mode as in future-anticipation at l = 10), at 1 s and 2 s it ends \
             within {:.1} s of the end of the ramp ({TRAVEL_TO_S} s).",
            runs[0].1[0].max_violation_deg,
            runs[1].1[0].max_violation_deg,
            runs.iter()
                .flat_map(|(_, rs)| rs[1..].iter().map(|r| r.max_violation_deg))
                .fold(0.0f64, f64::max),
            runs.iter()
                .flat_map(|(_, rs)| rs[1..].iter().map(|r| r.manoeuvre_s - TRAVEL_TO_S))
                .fold(0.0f64, f64::max),
        )))
}
