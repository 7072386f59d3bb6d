//! The chapter 6 figures and tables - Q1 to Q3 flights, basis functions, Tables 6.1 and 6.2.

use super::*;

/// Figs 6-3..6-5: Q1, pitch steps.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_6_3_5() -> Result<Experiment> {
    flight_experiment(
        "fig-6-3-5",
        "Figs 6-3..6-5: Q1 pitch steps (|u| <= 1.25 N)",
        Run::Q1,
        &settings(None),
        &[
            ("rms_deg", nums(&[2.77, 2.42])),
            ("compute_max_s", num(0.012)),
        ],
        "Chapter 6 controller (Ts = 0.025 s, l = m = 10, Q = diag(100, 0, 50, 0, 0.1, 0), \
         R = 0.25 I2, |u| <= 1.25 N) on the nonlinear helicopter from rest on the table \
         (theta = -25 deg); pitch steps 0, +10, -10, +15, 0 deg every 20 s, yaw 0.",
    )
}

/// Figs 6-6..6-8: Q2 yaw steps with the roll limit +-35 deg.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_6_6_8() -> Result<Experiment> {
    flight_experiment(
        "fig-6-6-8",
        "Figs 6-6..6-8: Q2 yaw steps, roll limit +-35 deg",
        Run::Q2,
        &settings(Some(35.0)),
        &[("compute_max_s", num(0.018))],
        "Q2: pitch 0, yaw steps 0, 90, 180, -180, -90, 0 deg; |u| <= 1.25 N and \
         |roll| <= 35 deg over the horizon (soft). The thesis saw small roll violations.",
    )
}

/// Figs 6-9..6-11: Q2 yaw steps with the roll limit +-25 deg.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_6_9_11() -> Result<Experiment> {
    flight_experiment(
        "fig-6-9-11",
        "Figs 6-9..6-11: Q2 yaw steps, roll limit +-25 deg",
        Run::Q2,
        &settings(Some(25.0)),
        &[("compute_max_s", num(0.019))],
        "Q2 with |roll| <= 25 deg (soft). The thesis saw slower steps, less overshoot \
         and roll oscillation after the -360 deg yaw change (34-44 s).",
    )
}

/// Figs 6-12..6-14: Q3, pitch sinusoid and yaw ramp, no basis.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_6_12_14() -> Result<Experiment> {
    flight_experiment(
        "fig-6-12-14",
        "Figs 6-12..6-14: Q3 pitch sinusoid and yaw ramp",
        Run::Q3,
        &settings(None),
        &[
            ("rms_deg", nums(&[1.46, 14.99, 2.61])),
            ("compute_max_s", num(0.013)),
        ],
        "Q3: pitch 10 deg sin(2 pi 0.05 t), yaw ramp 3.4 deg/s from t = 0, input limits only.",
    )
}

/// Figs 6-15..6-17: Q2 with the roll limit +-35 deg and basis functions.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_6_15_17() -> Result<Experiment> {
    let e = flight_experiment(
        "fig-6-15-17",
        "Figs 6-15..6-17: Q2 yaw steps, roll limit +-35 deg, Legendre basis (l = m = 15)",
        Run::Q2,
        &basis_settings(Some(35.0)),
        &[("compute_max_s", num(0.024))],
        "Q2 with |roll| <= 35 deg (soft) and the basis variant: l = m = 15, Legendre \
         degrees 0..9 per input (20 unknowns instead of 30). The thesis saw more roll \
         violations and oscillation than without the basis.",
    )?;
    stability_note(e, &basis_settings(Some(35.0)))
}

/// Figs 6-18..6-20: Q3 with basis functions.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_6_18_20() -> Result<Experiment> {
    let e = flight_experiment(
        "fig-6-18-20",
        "Figs 6-18..6-20: Q3 pitch sinusoid and yaw ramp, Legendre basis (l = m = 15)",
        Run::Q3,
        &basis_settings(None),
        &[
            ("rms_deg", nums(&[1.34, 13.69, 2.26])),
            ("compute_max_s", num(0.015)),
        ],
        "Q3 with the basis variant (l = m = 15, Legendre degrees 0..9 per input), input \
         limits only.",
    )?;
    stability_note(e, &basis_settings(None))
}

/// Table 6.1: RMS errors of Q3 without (and, when available, with) basis
/// functions, and the Q1 RMS errors.
///
/// # Errors
/// Controller or simulation errors.
pub fn table_6_1() -> Result<Experiment> {
    let q3 = fly(Run::Q3, &settings(None), RUN_S)?;
    let q3b = fly(Run::Q3, &basis_settings(None), RUN_S)?;
    let q1 = fly(Run::Q1, &settings(None), RUN_S)?;
    let tuned = Ch6Settings {
        q: basis_settings(None).q,
        ..settings(None)
    };
    let q3t = fly(Run::Q3, &tuned, RUN_S)?;
    let row = |name: &str, v: &[f64]| {
        let mut r = vec![name.to_string()];
        r.extend(v.iter().map(|x| format!("{x:.2}")));
        r
    };
    let rows = vec![
        row("No basis functions (ours)", &q3.rms_deg),
        row("No basis functions (thesis)", &[1.46, 14.99, 2.61]),
        row("No basis functions, basis-run weights (ours)", &q3t.rms_deg),
        row("Basis functions (ours, Q(psidot) = 5)", &q3b.rms_deg),
        row("Basis functions (thesis)", &[1.34, 13.69, 2.26]),
        row("Q1 pitch steps (ours)", &q1.rms_deg),
        {
            let mut r = row("Q1 pitch steps (thesis)", &[2.77, 2.42]);
            r.push("not printed".into());
            r
        },
    ];
    // Does the basis lower each RMS error? -1 where it does, +1 where not.
    let lower = |a: &[f64], b: &[f64]| -> Value {
        Value::Array(
            a.iter()
                .zip(b)
                .map(|(x, y)| Value::from(if x < y { -1 } else { 1 }))
                .collect(),
        )
    };
    Ok(Experiment::new("table-6.1", "Table 6.1: RMS error (deg)")
        .summary(
            "RMS errors of the sensed pitch, yaw and roll against the reference over \
             [10, 100] s for Q3 (pitch sinusoid, yaw ramp) and, for comparison, Q1.",
        )
        .value("no_basis", nums(&q3.rms_deg))
        .value("basis", nums(&q3b.rms_deg))
        .value("no_basis_basis_weights", nums(&q3t.rms_deg))
        .value("q1", nums(&q1.rms_deg[..2]))
        .value("q1_roll", num(q1.rms_deg[2]))
        .thesis("no_basis", nums(&[1.46, 14.99, 2.61]))
        .thesis("basis", nums(&[1.34, 13.69, 2.26]))
        .thesis("q1", nums(&[2.77, 2.42]))
        .table(Table {
            caption: "RMS error (deg)".into(),
            header: vec![
                "Controller".into(),
                "Pitch".into(),
                "Yaw".into(),
                "Roll".into(),
            ],
            rows,
        })
        .note(
            "Basis: l = m = 15, Legendre degrees 0..9 per input (orthonormalised), with \
             the yaw-rate weight Q(psidot) = 5 added because the thesis weights give an \
             unstable l = 15 loop on the reconstructed model (see fig-6-18-20); the row \
             'basis-run weights' is l = 10 without basis under those same weights. \
             Q1's yaw and roll are 0 here: the model is symmetric and noise-free, so \
             pitch steps excite neither (the rig's 2.42 deg yaw error came from \
             disturbances and asymmetries that docs/models.md §2 does not model).",
        )
        .check(
            Check::at("RMS error, no basis (deg)", "/no_basis", nums(&[1.46, 14.99, 2.61]), Tolerance::NotComparable, RIG_RMS)
                .labels(["pitch", "yaw", "roll"]),
        )
        .check(
            Check::at("RMS error, basis (deg)", "/basis", nums(&[1.34, 13.69, 2.26]), Tolerance::NotComparable, RIG_RMS)
                .labels(["pitch", "yaw", "roll"]),
        )
        .check(
            Check::derived(
                "the basis lowers the RMS error (-1 yes, +1 no)",
                lower(&q3b.rms_deg, &q3.rms_deg),
                lower(&[1.34, 13.69, 2.26], &[1.46, 14.99, 2.61]),
                Tolerance::abs(0.0),
                "qualitative: the thesis's longer prediction with the basis has the smaller RMS error on \
                 every axis (Table 6.1)",
            )
            .labels(["pitch", "yaw", "roll"]),
        )
        .check(Check::at("Q1 RMS error, pitch (deg)", "/q1/0", 2.77, Tolerance::NotComparable, RIG_RMS))
        .check(Check::at("Q1 RMS error, yaw (deg)", "/q1/1", 2.42, Tolerance::NotComparable, RIG_RMS)))
}

/// Table 6.2: prediction length, prediction time and compute time per step.
///
/// # Errors
/// Controller or simulation errors.
pub fn table_6_2() -> Result<Experiment> {
    let s = settings(None);
    let q3 = fly(Run::Q3, &s, RUN_S)?;
    let (mean, max) = q3.compute_mean_max;
    let l = s.horizon;
    let sb = basis_settings(None);
    let q3b = fly(Run::Q3, &sb, RUN_S)?;
    let (mean_b, max_b) = q3b.compute_mean_max;
    let lb = sb.horizon;
    let rows = vec![
        vec![
            "No basis functions (ours)".into(),
            l.to_string(),
            format!("{:.3}", l as f64 * s.dt),
            format!("{max:.2e}"),
            format!("{mean:.2e}"),
        ],
        vec![
            "Basis functions (ours)".into(),
            lb.to_string(),
            format!("{:.3}", lb as f64 * sb.dt),
            format!("{max_b:.2e}"),
            format!("{mean_b:.2e}"),
        ],
        vec![
            "No basis functions (thesis)".into(),
            "10".into(),
            "0.25".into(),
            "0.013".into(),
            "n/a".into(),
        ],
        vec![
            "Basis functions (thesis)".into(),
            "15".into(),
            "0.375".into(),
            "0.015".into(),
            "n/a".into(),
        ],
    ];
    Ok(Experiment::new(
        "table-6.2",
        "Table 6.2: prediction length and computation time",
    )
    .summary(
        "Controller time per step over the 4001 steps of Q3 (QP set-up, dual active-set \
             solve, expansion), measured offline inside the controller on this machine. \
             The thesis measured the whole controller on a 500 MHz PC; it had no mean \
             (ftime was unavailable under WinCon).",
    )
    .value("no_basis_horizon", Value::from(l))
    .value("no_basis_prediction_s", num(l as f64 * s.dt))
    .value("no_basis_max_s", num(max))
    .value("no_basis_mean_s", num(mean))
    .value("basis_horizon", Value::from(lb))
    .value("basis_prediction_s", num(lb as f64 * sb.dt))
    .value("basis_max_s", num(max_b))
    .value("basis_mean_s", num(mean_b))
    .thesis("no_basis_horizon", Value::from(10))
    .thesis("no_basis_prediction_s", num(0.25))
    .thesis("no_basis_max_s", num(0.013))
    .thesis("basis_horizon", Value::from(15))
    .thesis("basis_prediction_s", num(0.375))
    .thesis("basis_max_s", num(0.015))
    .table(Table {
        caption: "Prediction length and computation time".into(),
        header: vec![
            "Controller".into(),
            "l".into(),
            "Prediction (s)".into(),
            "Max time (s)".into(),
            "Mean time (s)".into(),
        ],
        rows,
    })
    .note(
        "The maximum is a single worst step on a shared, loaded 2-core machine; the \
             mean is the typical cost. Both are far below the 25 ms period.",
    )
    .check(Check::at("largest time per step, no basis (s)", "/no_basis_max_s", 0.013, Tolerance::NotComparable, RIG_TIME))
    .check(Check::at("largest time per step, basis (s)", "/basis_max_s", 0.015, Tolerance::NotComparable, RIG_TIME))
    .check(Check::derived(
        "largest time per step, basis over no basis",
        num(max_b / max),
        0.015 / 0.013,
        Tolerance::rel(0.5),
        "qualitative: with the basis the 50 % longer prediction costs a similar largest time (6.5); \
         within 50 % counts as similar",
    ))
    .check(Check::derived(
        "mean time per step, basis over no basis",
        num(mean_b / mean),
        0.015 / 0.013,
        Tolerance::rel(0.5),
        "qualitative, as above, with our mean (the thesis had no mean time): a single worst step on a \
         shared machine is noisy",
    )))
}
