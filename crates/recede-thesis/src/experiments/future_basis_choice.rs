//! `future-basis-choice` (thesis Section 10.1, beyond the thesis): which
//! control-history basis suits which plant and reference. Every family at
//! the same number of coefficients, in closed loop on the nonlinear
//! pendulum and the helicopter, for a step, a ramp and a sinusoid: the
//! closed-loop cost against pulses (the full `m` coefficients) and the
//! controller time per step.

use super::common::{pendulum_model, pendulum_mpc, pendulum_plant};
use super::future_common::{fly, future_q, heli_mpc, Feed};
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment};
use recede::basis::{BasisKind, BasisSpec};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, Weights};
use recede::Controller;
use recede_sim::helicopter::{CH6_DT, CH6_R};
use recede_sim::plant::Plant;
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::simulate;
use serde_json::{json, Map, Value};

/// Horizon `l = m` of both plants (pendulum at Ts = 0.1 s: 4 s; helicopter
/// at 40 Hz: 1 s).
pub const HORIZON: usize = 40;
/// Coefficients per input of every basis.
pub const COEFFS: usize = 8;
/// Pendulum sample time (s).
pub const PENDULUM_TS: f64 = 0.1;
/// Length of a pendulum run (s).
pub const PENDULUM_RUN_S: f64 = 20.0;
/// Length of a helicopter run (s).
pub const HELI_RUN_S: f64 = 12.0;

/// The families compared, each with [`COEFFS`] coefficients per input.
pub fn families() -> Vec<(&'static str, BasisKind)> {
    let blocks = {
        // Blocks growing along the horizon, summing to HORIZON.
        let mut b = vec![1, 1, 2, 3, 5, 7, 9];
        let used: usize = b.iter().sum();
        b.push(HORIZON - used);
        b
    };
    vec![
        ("Legendre", BasisKind::Legendre),
        ("Chebyshev", BasisKind::Chebyshev),
        ("Laguerre", BasisKind::Laguerre),
        ("Hermite", BasisKind::Hermite),
        ("Fourier", BasisKind::Fourier),
        ("blocking", BasisKind::MoveBlocking(blocks)),
    ]
}

/// The reference shapes, as a function of time on the tracked output
/// (unit size; the plants scale them).
#[derive(Debug, Clone, Copy)]
pub enum ShapeKind {
    /// A unit step at 2 s.
    Step,
    /// A ramp of slope 1/10 per s from 2 s.
    Ramp,
    /// A sinusoid of unit amplitude at 0.1 Hz.
    Sine,
}

/// The three shapes.
pub const SHAPES: [(&str, ShapeKind); 3] = [
    ("step", ShapeKind::Step),
    ("ramp", ShapeKind::Ramp),
    ("sinusoid", ShapeKind::Sine),
];

impl ShapeKind {
    fn at(self, t: f64) -> f64 {
        match self {
            ShapeKind::Step => f64::from(u8::from(t >= 2.0)),
            ShapeKind::Ramp => ((t - 2.0) / 10.0).max(0.0),
            ShapeKind::Sine => (std::f64::consts::TAU * 0.1 * t).sin(),
        }
    }
}

/// Closed-loop cost and mean time per step of one run.
#[derive(Debug, Clone, Copy)]
pub struct Outcome {
    /// `sum (y - r)' Q (y - r) + u' R u` over the run.
    pub cost: f64,
    /// Mean controller time per step (s).
    pub step_s: f64,
}

/// The pendulum (Q = I4, R = 1, unconstrained) tracking `shape` on the
/// cart position (1 ft), with `basis` or pulses.
///
/// # Errors
/// Controller or simulation errors.
pub fn pendulum_run(shape: ShapeKind, basis: Option<BasisSpec>) -> Result<Outcome> {
    let mut mpc = match basis {
        None => pendulum_mpc(PENDULUM_TS, HORIZON)?,
        Some(b) => {
            let mut s = LinearMpcSettings::new(HORIZON, Weights::diagonal(&[1.0; 4], &[1.0]));
            s.basis = Some(b);
            LinearMpc::new(pendulum_model(PENDULUM_TS)?, s)?
        }
    };
    let mut plant = pendulum_plant(&[0.0; 4], PENDULUM_TS)?;
    let reference = move |t: f64, r: &mut [f64]| {
        r.fill(0.0);
        r[0] = shape.at(t);
    };
    let res = simulate(
        &mut plant as &mut dyn Plant,
        &mut mpc as &mut dyn Controller,
        &reference,
        PENDULUM_RUN_S,
    )?;
    let mut cost = 0.0;
    for k in 0..res.t.len() {
        let e: f64 = (0..4)
            .map(|i| (res.x[k][i] - res.reference[k][i]).powi(2))
            .sum();
        cost += e + res.u[k][0].powi(2);
    }
    let st = res.solve_times();
    Ok(Outcome {
        cost,
        step_s: st.iter().sum::<f64>() / st.len().max(1) as f64,
    })
}

struct HeliShape(ShapeKind);

impl HeliShape {
    /// Pitch 10 deg and travel 40 deg times the shape.
    fn fill(&self, t: f64, r: &mut [f64]) {
        let s = self.0.at(t);
        r[0] = 10f64.to_radians() * s;
        r[2] = 40f64.to_radians() * s;
    }
}

impl Feed for HeliShape {
    fn now(&mut self, _k: usize, t: f64, r: &mut [f64]) {
        r.fill(0.0);
        self.fill(t, r);
    }
    fn horizon(&mut self, _k: usize, t: f64, _past: &[[f64; 6]], out: &mut [f64]) {
        out.fill(0.0);
        for (i, row) in out.chunks_mut(6).enumerate() {
            self.fill(t + i as f64 * CH6_DT, row);
        }
    }
}

/// The future-work helicopter controller ([`heli_mpc`]: the Chapter 6
/// model, |u| <= 1.25 N, Q(travel rate) and the soft roll limit) tracking
/// `shape` on pitch (10 deg) and travel (40 deg), with `basis` or pulses;
/// the cost is the controller's own (Q of [`future_q`], R of (6.1)).
///
/// # Errors
/// Controller or plant errors.
pub fn heli_run(shape: ShapeKind, basis: Option<BasisSpec>) -> Result<Outcome> {
    let mut mpc = heli_mpc(HORIZON, true, |_: &mut Constraints| {}, basis)?;
    let run = fly(&mut mpc, HORIZON, &mut HeliShape(shape), HELI_RUN_S)?;
    let (mut cost, q) = (0.0, future_q());
    for ((x, r), u) in run.x.iter().zip(&run.r).zip(&run.u) {
        cost += (0..6).map(|i| q[i] * (x[i] - r[i]).powi(2)).sum::<f64>()
            + CH6_R * (u[0] * u[0] + u[1] * u[1]);
    }
    Ok(Outcome {
        cost,
        step_s: run.mean_solve_s(),
    })
}

/// The experiment.
///
/// # Errors
/// Controller or simulation errors other than a basis that does not build
/// (recorded as null and named in a note).
pub fn future_basis_choice() -> Result<Experiment> {
    let fams = families();
    let (mut all_ratio, mut all_time, mut all_pulse) = (Map::new(), Map::new(), Map::new());
    let mut notes = Vec::new();
    let mut fig = Figure::new(
        "future-basis-choice",
        "Closed-loop cost of each basis (8 coefficients per input) against pulses (40)",
    );
    let mut checks = Vec::new();
    let mut best: Vec<String> = Vec::new();
    for plant in ["pendulum", "helicopter"] {
        let run = |shape: ShapeKind, b: Option<BasisSpec>| -> Result<Outcome> {
            if plant == "pendulum" {
                pendulum_run(shape, b)
            } else {
                heli_run(shape, b)
            }
        };
        let mut ratio = Map::new();
        let mut time = Map::new();
        let mut pulse_time = Map::new();
        let mut panel = Panel::new(
            format!("{plant}: cost / cost with pulses"),
            "family",
            "cost ratio",
        );
        for (sname, shape) in &SHAPES {
            let base = run(*shape, None)?;
            pulse_time.insert((*sname).into(), num(base.step_s));
            let (mut r, mut tm) = (Vec::new(), Vec::new());
            for (fname, kind) in &fams {
                match run(*shape, Some(BasisSpec::new(kind.clone(), COEFFS))) {
                    Ok(o) => {
                        r.push(o.cost / base.cost);
                        tm.push(o.step_s);
                    }
                    Err(e) => {
                        notes.push(format!("{plant}, {sname}, {fname}: {e}"));
                        r.push(f64::NAN);
                        tm.push(f64::NAN);
                    }
                }
            }
            let (bi, bv) = r.iter().enumerate().filter(|(_, v)| v.is_finite()).fold(
                (usize::MAX, f64::INFINITY),
                |a, (i, &v)| if v < a.1 { (i, v) } else { a },
            );
            if bi != usize::MAX {
                best.push(format!("{plant} {sname}: {} ({bv:.3})", fams[bi].0));
            }
            let xs: Vec<f64> = (0..fams.len()).map(|i| i as f64 + 1.0).collect();
            let shown: Vec<f64> = r
                .iter()
                .map(|v| if v.is_finite() { *v } else { 0.0 })
                .collect();
            panel = panel.points(*sname, xs, shown);
            ratio.insert((*sname).into(), nums(&r));
            time.insert((*sname).into(), nums(&tm));
            checks.push(
                Check::beyond(
                    format!("cost ratio, {plant}, {sname}"),
                    format!("/cost_ratio/{plant}/{sname}"),
                    "the thesis compares bases open loop (Tables 4.1, 4.2), not per plant and \
                     reference in closed loop (Section 10.1)",
                )
                .labels(fams.iter().map(|f| f.0)),
            );
        }
        fig = fig.panel(panel.hline(1.0, "pulses"));
        all_ratio.insert(plant.into(), Value::Object(ratio));
        all_time.insert(plant.into(), Value::Object(time));
        all_pulse.insert(plant.into(), Value::Object(pulse_time));
    }
    let mut e = Experiment::new(
        "future-basis-choice",
        "Basis choice per plant and reference: closed-loop cost ratio and time (10.1)",
    )
    .summary(format!(
        "Each basis family with {COEFFS} coefficients per input at l = m = {HORIZON}, in closed \
         loop on the nonlinear pendulum (Ts = {PENDULUM_TS} s, cart-position reference of 1 ft, \
         unconstrained) and the helicopter (40 Hz, |u| <= 1.25 N, pitch 10 deg and travel 40 \
         deg references), for a step, a ramp and a sinusoid. cost_ratio is the closed-loop \
         cost sum (y-r)'Q(y-r) + u'Ru over the run against the same run with pulses \
         ({HORIZON} coefficients per input)."
    ))
    .value(
        "families",
        json!(fams.iter().map(|f| f.0).collect::<Vec<_>>()),
    )
    .value("coefficients", json!(COEFFS))
    .value(
        "shapes",
        json!(SHAPES.iter().map(|s| s.0).collect::<Vec<_>>()),
    )
    .value("cost_ratio", Value::Object(all_ratio))
    .value("step_time_s", Value::Object(all_time))
    .value("pulse_step_time_s", Value::Object(all_pulse));
    for c in checks {
        e = e.check(c);
    }
    for n in notes {
        e = e.note(format!("Not run: {n}"));
    }
    Ok(e.figure(fig)
        .note(
            "step_time_s: mean controller time per step of each family (pulse_step_time_s: with \
             pulses); the x axis of the figure numbers the families in the order of `families`.",
        )
        .note(format!(
            "Helicopter: {} The closed-loop cost sums the controller's own stage cost \
             (that Q, R) over the run.",
            super::future_common::settings_note(&format!("l = m = {HORIZON}"))
        ))
        .note(format!(
            "Expected (Section 10.1): the choice of basis should follow the plant and the \
             reference. Found, the family with the lowest closed-loop cost per case: {}.",
            best.join("; ")
        )))
}
