//! The thesis experiments, each producing an [`Experiment`] for the report.
//!
//! Every experiment has the ID the issues and the report use (`table-3.1`,
//! `fig-3-3`, ...). [`run`] runs a selection; [`ids`] lists them.

use crate::error::{Result, ThesisError};
use crate::report::Experiment;

pub mod basis_ch4;
pub mod basis_timing;
pub mod common;
pub mod constrained;
pub mod future_anticipation;
pub mod future_basis_choice;
pub mod future_common;
pub mod future_obstacle;
pub mod future_pilot;
pub mod helicopter_ch6;
pub mod linear_ch3;
pub mod nonlinear_ch7;
pub mod offset_free;
pub mod parafoil_ch9;
pub mod parafoil_studies;
pub mod realtime;

/// An experiment: its ID and the function that runs it.
pub struct Entry {
    /// The report ID.
    pub id: &'static str,
    /// One-line description.
    pub about: &'static str,
    /// Runs it.
    pub run: fn() -> Result<Experiment>,
}

/// All experiments, in report order.
pub fn registry() -> Vec<Entry> {
    vec![
        Entry {
            id: "table-3.1",
            about: "open/closed-loop poles, K0 Psi and margins of the pendulum (Ts = 0.1)",
            run: linear_ch3::table_3_1,
        },
        Entry {
            id: "fig-3-3",
            about: "sample-time sweep on the nonlinear pendulum (l Ts = 5 s)",
            run: linear_ch3::fig_3_3,
        },
        Entry {
            id: "fig-3-4",
            about: "horizon sweep on the nonlinear pendulum (Ts = 0.1)",
            run: linear_ch3::fig_3_4,
        },
        Entry {
            id: "fig-3-7",
            about: "Bode plot of the loop transfer L(z) with the margins",
            run: linear_ch3::fig_3_7,
        },
        Entry {
            id: "fig-3-8",
            about: "K0 Psi against dlqr as l grows",
            run: linear_ch3::fig_3_8,
        },
        Entry {
            id: "fig-3-9",
            about: "K0 Psi against continuous LQR as Ts shrinks (l Ts = 5 s)",
            run: linear_ch3::fig_3_9,
        },
        Entry {
            id: "fig-3-10-12",
            about: "discrete controller with ZOH vs the same gain applied continuously",
            run: linear_ch3::fig_3_10_12,
        },
        Entry {
            id: "fig-3-13-15",
            about: "constrained linear MPC with |x| <= 12, 10, 8, 6 ft",
            run: constrained::fig_3_13_15,
        },
        Entry {
            id: "table-4.1",
            about: "cost ratio of each basis family at n/m = 75/50/25 %, m = 20 (500 and 100,000 draws)",
            run: basis_ch4::table_4_1,
        },
        Entry {
            id: "table-4.2",
            about: "cost ratio of each basis family at n/m = 75/50/25 %, m = 40 (500 and 100,000 draws)",
            run: basis_ch4::table_4_2,
        },
        Entry {
            id: "table-4.3",
            about: "QP time per step against the size of U, every backend; cond(H) with/without pre-stabilisation",
            run: constrained::table_4_3,
        },
        Entry {
            id: "fig-4-1",
            about: "Table 4.3 on log axes with an O(n^2) slope",
            run: constrained::fig_4_1,
        },
        Entry {
            id: "table-4.3-basis",
            about: "solve time of the constrained pendulum with a Legendre basis vs pulses, and the cost",
            run: basis_timing::table_4_3_basis,
        },
        Entry {
            id: "fig-6-3-5",
            about: "helicopter Q1: pitch steps, |u| <= 1.25 N",
            run: helicopter_ch6::fig_6_3_5,
        },
        Entry {
            id: "fig-6-6-8",
            about: "helicopter Q2: yaw steps, roll limit +-35 deg",
            run: helicopter_ch6::fig_6_6_8,
        },
        Entry {
            id: "fig-6-9-11",
            about: "helicopter Q2: yaw steps, roll limit +-25 deg",
            run: helicopter_ch6::fig_6_9_11,
        },
        Entry {
            id: "fig-6-12-14",
            about: "helicopter Q3: pitch sinusoid and yaw ramp",
            run: helicopter_ch6::fig_6_12_14,
        },
        Entry {
            id: "fig-6-15-17",
            about: "helicopter Q2, roll limit +-35 deg, Legendre basis (l = m = 15)",
            run: helicopter_ch6::fig_6_15_17,
        },
        Entry {
            id: "fig-6-18-20",
            about: "helicopter Q3 with the Legendre basis (l = m = 15)",
            run: helicopter_ch6::fig_6_18_20,
        },
        Entry {
            id: "table-6.1",
            about: "helicopter RMS errors (Q3, Q1) beside the thesis",
            run: helicopter_ch6::table_6_1,
        },
        Entry {
            id: "table-6.2",
            about: "helicopter prediction length and compute time per step",
            run: helicopter_ch6::table_6_2,
        },
        Entry {
            id: "realtime",
            about: "real-time loop: longest 40 Hz horizon (with/without basis), 200 Hz, 1 kHz",
            run: realtime::realtime,
        },
        Entry { id: "offset-free", about: "helicopter Q1 with 10 % weak motors, without and with offset-free estimation (beyond the thesis)", run: offset_free::offset_free },
        Entry {
            id: "fig-7-2-4",
            about: "Euler, PC4, RK4 (second-order forms) against the reference, Ts = 0.25/0.1/0.05",
            run: nonlinear_ch7::fig_7_2_4,
        },
        Entry {
            id: "fig-7-6-8",
            about: "nonlinear MPC swing-up, unconstrained and constrained with infinite bounds",
            run: nonlinear_ch7::fig_7_6_8,
        },
        Entry {
            id: "fig-7-9-11",
            about: "constrained nonlinear MPC swing-up, |x| <= 4, 3, 2, 1 ft",
            run: nonlinear_ch7::fig_7_9_11,
        },
        Entry {
            id: "table-7-timing",
            about: "nonlinear MPC time per control step: pulses against a Legendre basis",
            run: nonlinear_ch7::table_7_timing,
        },
        Entry {
            id: "fig-9-4-6",
            about: "parafoil prediction integrators: Euler, PC4, RK4 at Ts 1, 0.5, 0.1 s",
            run: parafoil_ch9::fig_9_4_6,
        },
        Entry {
            id: "fig-9-7-9",
            about: "parafoil tail-wind drops (10, 20 ft/s), L = 200 ft, LIDAR",
            run: parafoil_ch9::fig_9_7_9,
        },
        Entry {
            id: "fig-9-11-14",
            about: "parafoil constant-wind drop-point sweep (32 points x 6 winds x 3 L x LIDAR)",
            run: parafoil_ch9::fig_9_11_14,
        },
        Entry {
            id: "table-9.1",
            about: "parafoil in realistic winds: mean miss for L = 100/200/300, with/without LIDAR",
            run: parafoil_studies::table_9_1,
        },
        Entry {
            id: "lidar-errors",
            about: "parafoil mean miss against LIDAR bias and noise (beyond the thesis, 10.1)",
            run: parafoil_studies::lidar_errors,
        },
        Entry {
            id: "parafoil-basis",
            about: "parafoil miss against look-ahead for pulses and Legendre bases of round(l/2), round(l/4)",
            run: parafoil_studies::parafoil_basis,
        },
        Entry {
            id: "future-anticipation",
            about: "helicopter pitch and travel steps with reference preview on/off, l = 10, 40, 80 (10.1)",
            run: future_anticipation::future_anticipation,
        },
        Entry {
            id: "future-obstacle",
            about: "helicopter travel past an obstacle as a per-step pitch limit, pulse and ramp (10.1)",
            run: future_obstacle::future_obstacle,
        },
        Entry {
            id: "future-pilot",
            about: "a pilot's stick as reference: predicted constant, extrapolated, known (10.1)",
            run: future_pilot::future_pilot,
        },
        Entry {
            id: "future-basis-choice",
            about: "each basis family at 8 coefficients, pendulum and helicopter, step/ramp/sinusoid (10.1)",
            run: future_basis_choice::future_basis_choice,
        },
    ]
}

/// The IDs of all experiments.
pub fn ids() -> Vec<&'static str> {
    registry().iter().map(|e| e.id).collect()
}

/// Runs the experiments with the given IDs (all when `only` is empty), in
/// registry order, calling `progress(id)` before each.
///
/// # Errors
/// [`ThesisError::UnknownExperiment`] for an unknown ID (listing the known ones),
/// or the first error an experiment returns.
pub fn run(only: &[String], mut progress: impl FnMut(&str)) -> Result<Vec<Experiment>> {
    let reg = registry();
    for id in only {
        if !reg.iter().any(|e| e.id == id) {
            return Err(ThesisError::UnknownExperiment {
                id: id.clone(),
                known: ids().join(", "),
            });
        }
    }
    let mut out = Vec::new();
    for e in reg {
        if only.is_empty() || only.iter().any(|id| id == e.id) {
            progress(e.id);
            out.push((e.run)()?);
        }
    }
    Ok(out)
}
