//! Chapter 7: integrators (Figs 7-2..7-4) and nonlinear MPC swing-up of the
//! pendulum (Figs 7-6..7-11), with the computation time per control step.

use super::common::*;
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use recede::basis::{BasisKind, BasisSpec};
use recede::integrate::{
    solve_reference, IntegratorKind, ReferenceSettings, SecondOrderIntegrator,
};
use recede::linear::{Constraints, SoftPenalty, Weights};
use recede::nonlinear::{
    wrap_angle, Iterations, NonlinearMpc, NonlinearMpcSettings, Parallelism, SecondOrderForm,
    Sensitivity, AUTO_PARALLEL_WORK,
};
use recede_plants::pendulum::Pendulum;
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::{simulate, Constant, SimResult};
use serde_json::{json, Map};
use std::f64::consts::PI;

mod timing;
#[allow(unused_imports)]
pub use timing::*;

const SAMPLE_TIMES: [f64; 3] = [0.25, 0.1, 0.05];
const METHODS: [(IntegratorKind, &str); 3] = [
    (IntegratorKind::Euler, "euler"),
    (IntegratorKind::Pc4, "pc4"),
    (IntegratorKind::Rk4, "rk4"),
];

/// Propagates the pendulum with u = 0 from `x0` for `duration` s with the
/// second-order form of `kind` (7.61-7.72) at step `ts`; returns theta at
/// the samples `0, ts, 2 ts, ...`.
fn second_order_run(
    kind: IntegratorKind,
    ts: f64,
    x0: [f64; 4],
    duration: f64,
) -> Result<Vec<f64>> {
    let p = pendulum();
    let mut integ = kind.build_second_order(2);
    let (mut q, mut qd) = ([x0[0], x0[2]], [x0[1], x0[3]]);
    let steps = (duration / ts).round() as usize;
    let mut out = vec![q[1]];
    for k in 0..steps {
        integ.step(&p, k as f64 * ts, ts, &mut q, &mut qd, &[0.0], &[])?;
        out.push(q[1]);
    }
    Ok(out)
}

/// Figs 7-2..7-4: Euler, PC4 and RK4 (second-order forms) against the
/// Dormand-Prince reference, u = 0, theta(0) = 90 deg, 5 s.
///
/// # Errors
/// Integrator or reference-solver errors.
pub fn fig_7_2_4() -> Result<Experiment> {
    let p = pendulum();
    let x0 = [0.0, 0.0, PI / 2.0, 0.0];
    let duration = 5.0;
    let fine: Vec<f64> = (0..=500).map(|i| i as f64 * 0.01).collect();
    let actual = solve_reference(
        &p,
        0.0,
        &x0,
        &[0.0],
        &[],
        &fine,
        ReferenceSettings::default(),
    )?;
    let actual_theta: Vec<f64> = actual.iter().map(|x| x[2] * DEG).collect();
    let mut values = Map::new();
    let mut rows = Vec::new();
    let mut fig = Figure::new(
        "fig-7-2-4",
        "Figs 7-2..7-4: integrators at Ts = 0.25, 0.1, 0.05 s (u = 0, theta(0) = 90 deg)",
    )
    .columns(2);
    for (kind, name) in METHODS {
        let (mut finals, mut maxes) = (Vec::new(), Vec::new());
        let mut full = Panel::new(
            format!("{} (second-order form)", label(kind)),
            "t (s)",
            "theta (deg)",
        );
        let mut zoom = Panel::new(format!("{}: 4 to 5 s", label(kind)), "t (s)", "theta (deg)")
            .x_range(4.0, 5.0);
        for ts in SAMPLE_TIMES {
            let theta = second_order_run(kind, ts, x0, duration)?;
            let t: Vec<f64> = (0..theta.len()).map(|k| k as f64 * ts).collect();
            let reference =
                solve_reference(&p, 0.0, &x0, &[0.0], &[], &t, ReferenceSettings::default())?;
            let err: Vec<f64> = theta
                .iter()
                .zip(&reference)
                .map(|(a, r)| (a - r[2]).abs() * DEG)
                .collect();
            let last = err.last().copied().unwrap_or(f64::NAN);
            let max = err.iter().copied().fold(0.0, f64::max);
            finals.push(last);
            maxes.push(max);
            rows.push(vec![
                label(kind).into(),
                format!("{ts}"),
                format!("{last:.3e}"),
                format!("{max:.3e}"),
            ]);
            let deg: Vec<f64> = theta.iter().map(|v| v * DEG).collect();
            full = full.line(format!("Ts = {ts} s"), t.clone(), deg.clone());
            zoom = zoom.line(format!("Ts = {ts} s"), t, deg);
        }
        full = full.dashed(
            "actual (Dormand-Prince)",
            fine.clone(),
            actual_theta.clone(),
        );
        zoom = zoom.dashed(
            "actual (Dormand-Prince)",
            fine.clone(),
            actual_theta.clone(),
        );
        fig = fig.panel(full).panel(zoom);
        values.insert(format!("{name}_final_error_deg"), nums(&finals));
        values.insert(format!("{name}_max_error_deg"), nums(&maxes));
    }
    values.insert("sample_times_s".into(), nums(&SAMPLE_TIMES));
    Ok(Experiment {
        id: "fig-7-2-4".into(),
        title: "Figs 7-2..7-4: Euler, PC4 and RK4 on the pendulum".into(),
        summary: "The pendulum (Table A.1) released from theta = 90 deg with u = 0, propagated \
                  for 5 s by the second-order forms of the thesis: two-stage Euler (7.61-7.62), \
                  two-stage PC4 with an RK4 (Nystrom) start (7.63-7.66) and RK4 Nystrom \
                  (7.67-7.72), against an adaptive Dormand-Prince 5(4) reference at rtol 1e-10 \
                  (the thesis's ode45). Errors are |theta - reference| on the sample grid: at \
                  5 s and the maximum. The thesis shows these as plots only: Euler needs small \
                  Ts, the fourth-order methods are close at all three, PC4 at 0.25 s visibly off \
                  in places (which is why the controller uses Ts = 0.1)."
            .into(),
        values,
        thesis: Map::new(),
        figures: vec![fig],
        tables: vec![Table {
            caption: "Error in theta (deg) against the reference".into(),
            header: vec![
                "method".into(),
                "Ts (s)".into(),
                "at 5 s".into(),
                "max over samples".into(),
            ],
            rows,
        }],
        notes: vec![],
        checks: vec![
            Check::at(
                "PC4 max error as Ts shrinks",
                "/pc4_max_error_deg",
                "decreasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: PC4 at Ts = 0.25 s is poor in places, at 0.1 s almost \
                 indistinguishable from the actual response (7.4)",
            )
            .labels(SAMPLE_TIMES.iter().map(|t| format!("Ts = {t}"))),
            Check::at(
                "PC4 max error at Ts = 0.1 s (deg)",
                "/pc4_max_error_deg/1",
                0.0,
                Tolerance::abs(1.0),
                "the thesis: almost indistinguishable from the actual response (7.4); 1 deg is below what \
                 its plot resolves",
            ),
            Check::at(
                "Euler max error as Ts shrinks",
                "/euler_max_error_deg",
                "decreasing",
                Tolerance::Trend,
                "qualitative: trend only; Euler needs a small Ts (Fig 7-2)",
            )
            .labels(SAMPLE_TIMES.iter().map(|t| format!("Ts = {t}"))),
        ],
    })
}

fn label(kind: IntegratorKind) -> &'static str {
    match kind {
        IntegratorKind::Euler => "Euler",
        IntegratorKind::Pc4 => "PC4",
        IntegratorKind::Rk4 => "RK4",
        IntegratorKind::ImplicitEuler => "implicit Euler",
        IntegratorKind::Radau2 => "Radau IIA",
    }
}

/// The thesis swing-up controller (7.4.3, docs/models.md §1): Ts = 0.1 s, l = m = 20,
/// Q = diag(1, 1, 100, 1), R = 1, Yref = 0, theta error wrapped, PC4
/// predictor (second-order form, RK4 start), unit pulse perturbations.
pub fn swingup_settings() -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: 0.1,
        horizon: 20,
        control_horizon: 20,
        weights: Some(Weights::diagonal(&[1.0, 1.0, 100.0, 1.0], &[1.0])),
        integrator: IntegratorKind::Pc4,
        perturbation: 1.0,
        perturbation_units: recede::nonlinear::PerturbationUnits::Absolute,
        angle_outputs: vec![2],
        ..Default::default()
    }
}

/// Cart-position limits `|x| <= limit` (hard, softened only if the QP is
/// infeasible) or, with `limit = inf`, the constrained controller with
/// infinite bounds.
pub fn cart_limits(limit: f64) -> Constraints {
    let inf = f64::INFINITY;
    Constraints {
        y_min: vec![-limit, -inf, -inf, -inf],
        y_max: vec![limit, inf, inf, inf],
        soft_outputs: limit.is_finite().then(SoftPenalty::default),
        ..Default::default()
    }
}

/// The swing-up controller for the pendulum.
///
/// # Errors
/// Controller construction errors.
pub fn swingup_mpc(
    settings: NonlinearMpcSettings,
) -> Result<NonlinearMpc<SecondOrderForm<Pendulum>>> {
    Ok(NonlinearMpc::new(
        SecondOrderForm::interleaved(pendulum()),
        settings,
    )?)
}

/// Runs a swing-up from hanging (theta = pi) for `duration` s.
///
/// # Errors
/// Controller or simulation errors.
pub fn run_swingup(settings: NonlinearMpcSettings, duration: f64) -> Result<SimResult> {
    let mut mpc = swingup_mpc(settings)?;
    let mut plant = pendulum_plant(&[0.0, 0.0, PI, 0.0], 0.1)?;
    Ok(simulate(
        &mut plant,
        &mut mpc,
        &Constant(vec![0.0; 4]),
        duration,
    )?)
}

/// Wrapped theta (deg) of a run.
fn wrapped_deg(r: &SimResult) -> Vec<f64> {
    SimResult::column(&r.x, 2)
        .iter()
        .map(|v| wrap_angle(*v) * DEG)
        .collect()
}

/// The time after which the wrapped |theta| stays within 10 deg.
pub fn swingup_settle(r: &SimResult) -> f64 {
    settle_time(&r.t, &wrapped_deg(r), 10.0)
}

/// Figs 7-6..7-8: unconstrained swing-up and the constrained controller with
/// infinite bounds (the two must agree).
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_7_6_8() -> Result<Experiment> {
    let duration = 15.0;
    let unc = run_swingup(swingup_settings(), duration)?;
    let con = run_swingup(
        NonlinearMpcSettings {
            constraints: Some(cart_limits(f64::INFINITY)),
            ..swingup_settings()
        },
        duration,
    )?;
    let du = unc
        .u
        .iter()
        .zip(&con.u)
        .map(|(a, b)| (a[0] - b[0]).abs())
        .fold(0.0, f64::max);
    let settle = swingup_settle(&unc);
    let mut values = Map::new();
    values.insert("settle_time_s".into(), num(settle));
    values.insert(
        "peak_abs_x_ft".into(),
        num(peak(&SimResult::column(&unc.x, 0))),
    );
    values.insert(
        "peak_abs_u_lbf".into(),
        num(peak(&SimResult::column(&unc.u, 0))),
    );
    values.insert("max_u_difference".into(), num(du));
    values.insert(
        "settle_time_constrained_inf_s".into(),
        num(swingup_settle(&con)),
    );
    let mut thesis = Map::new();
    thesis.insert("settle_time_s".into(), num(10.0));
    let runs = vec![
        ("unconstrained".to_string(), &unc),
        ("constrained, infinite bounds".to_string(), &con),
    ];
    let mut fig = Figure::new(
        "fig-7-6-8",
        "Figs 7-6..7-8: nonlinear MPC swing-up, unconstrained and constrained with infinite bounds",
    );
    for (i, p) in pendulum_panels(&runs).into_iter().enumerate() {
        fig = fig.panel(if i == 0 {
            p.hline(360.0, "").hline(0.0, "upright")
        } else {
            p
        });
    }
    Ok(Experiment {
        id: "fig-7-6-8".into(),
        title: "Figs 7-6..7-8: nonlinear MPC swing-up of the pendulum".into(),
        summary: "Nonlinear MPC (docs/models.md §1: Ts = 0.1 s, l = m = 20, Q = diag(1, 1, 100, 1), R = 1, \
                  wrapped theta error, PC4 second-order predictor with RK4 start, unit pulses) \
                  from hanging (theta = 180 deg) on the nonlinear plant (RK4 at Ts/20), \
                  unconstrained (least squares, 7.51) and as a QP (7.55) with infinite bounds. \
                  The settle time is the time after which the wrapped |theta| stays within \
                  10 deg. The thesis reports the pendulum inverted within about 10 s and the \
                  two controllers identical."
            .into(),
        values,
        thesis,
        figures: vec![fig],
        tables: vec![],
        notes: vec![
            "theta is plotted unwrapped, as in Fig 7-6; the controller wraps only the error, \
             so the pendulum may come to rest at 0 or 360 deg."
                .into(),
            "Thesis settle time read from the text (inverted within about 10 s); the figures \
             give no further numbers."
                .into(),
        ],
        checks: vec![
            Check::at(
                "settle time (s)",
                "/settle_time_s",
                10.0,
                Tolerance::rel(0.25),
                "read from the text: inverted 'within about 10 s' (one significant digit)",
            ),
            Check::at(
                "QP with infinite bounds against least squares: max |du| (lbf)",
                "/max_u_difference",
                0.0,
                Tolerance::abs(1e-6),
                "the thesis: the constrained and unconstrained controllers give the same response; 1e-6 lbf \
                 is the QP solver's tolerance",
            ),
        ],
    })
}

/// Figs 7-9..7-11: the constrained swing-up with |x| <= 4, 3, 2, 1 ft, 30 s.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_7_9_11() -> Result<Experiment> {
    let limits = [4.0, 3.0, 2.0, 1.0];
    let mut runs = Vec::new();
    let (mut settle, mut viol, mut pu, mut relax) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for &lim in &limits {
        let r = run_swingup(
            NonlinearMpcSettings {
                constraints: Some(cart_limits(lim)),
                ..swingup_settings()
            },
            30.0,
        )?;
        settle.push(swingup_settle(&r));
        viol.push(
            SimResult::column(&r.x, 0)
                .iter()
                .map(|x| (x.abs() - lim).max(0.0))
                .fold(0.0, f64::max),
        );
        pu.push(peak(&SimResult::column(&r.u, 0)));
        relax.push(r.max_relaxation);
        runs.push((format!("|x| <= {lim} ft"), r));
    }
    let mut values = Map::new();
    values.insert("limits_ft".into(), nums(&limits));
    values.insert("settle_time_s".into(), nums(&settle));
    values.insert("max_violation_ft".into(), nums(&viol));
    values.insert("peak_abs_u_lbf".into(), nums(&pu));
    values.insert("max_soft_relaxation_ft".into(), nums(&relax));
    let mut thesis = Map::new();
    thesis.insert("limits_ft".into(), nums(&limits));
    let refs: Vec<(String, &SimResult)> = runs.iter().map(|(l, r)| (l.clone(), r)).collect();
    let mut fig = Figure::new(
        "fig-7-9-11",
        "Figs 7-9..7-11: constrained nonlinear MPC swing-up, |x| <= 4, 3, 2, 1 ft",
    );
    for (i, p) in pendulum_panels(&refs).into_iter().enumerate() {
        fig = fig.panel(if i == 1 {
            limits.iter().fold(p, |p, &l| p.hline(l, "").hline(-l, ""))
        } else {
            p
        });
    }
    Ok(Experiment {
        id: "fig-7-9-11".into(),
        title: "Figs 7-9..7-11: constrained nonlinear MPC swing-up".into(),
        summary: "The swing-up controller of Figs 7-6..7-8 with the cart position limited to \
                  |x| <= 4, 3, 2, 1 ft (output limits over the whole horizon, on the linearised \
                  prediction, softened by slacks only if the QP is infeasible), 30 s. The thesis \
                  shows that tighter limits take longer to swing up; it gives no numbers. The \
                  violation is the largest excess of the true cart position over the limit at \
                  the samples."
            .into(),
        values,
        thesis,
        figures: vec![fig],
        tables: vec![],
        notes: vec![],
        checks: vec![
            Check::at(
                "max violation of |x| <= limit (ft)",
                "/max_violation_ft",
                nums(&[0.0; 4]),
                Tolerance::abs(0.05),
                "the thesis shows the cart within its limits (Fig 7-10, plots only); 0.05 ft is below what \
                 its plot resolves",
            )
            .labels(limits.iter().map(|l| format!("|x| <= {l} ft"))),
            Check::at(
                "settle time as the limit tightens",
                "/settle_time_s",
                "increasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: a tighter limit needs more time to swing up (7.5)",
            )
            .labels(limits.iter().map(|l| format!("|x| <= {l} ft"))),
        ],
    })
}
