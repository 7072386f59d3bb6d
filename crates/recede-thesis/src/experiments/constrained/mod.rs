//! Constrained linear MPC of the pendulum: position limits (Figs 3-13..3-15)
//! and QP solve time against the size of U (Table 4.3, Fig 4-1).

use super::common::*;
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use recede::analysis::dlqr;
use recede::linear::cost::condition_number;
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, QpPath, SoftPenalty, Weights};
use recede::qp::Backend;
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::SimResult;
use serde_json::{json, Value};
use std::sync::OnceLock;

mod timing;
#[allow(unused_imports)]
pub use timing::*;

/// Cart-position limits `|x| <= limit` on output 0, optional soft fallback.
pub fn position_limits(limit: f64, soft: bool, backend: Backend) -> Constraints {
    let inf = f64::INFINITY;
    Constraints {
        y_min: vec![-limit, -inf, -inf, -inf],
        y_max: vec![limit, inf, inf, inf],
        soft_outputs: soft.then(SoftPenalty::default),
        backend,
        ..Default::default()
    }
}

/// The thesis pendulum controller (Ts = 0.1, Q = I4, R = 1) with prediction
/// horizon `l`, control horizon `m`, the given constraints and, if
/// `prestabilize`, predictions pre-stabilised by the dlqr gain.
///
/// # Errors
/// Controller construction errors.
pub fn constrained_pendulum_mpc(
    l: usize,
    m: usize,
    constraints: Option<Constraints>,
    prestabilize: bool,
) -> Result<LinearMpc> {
    let model = pendulum_model(0.1)?;
    let k = if prestabilize {
        let q = nalgebra::DMatrix::identity(4, 4);
        let r = nalgebra::DMatrix::identity(1, 1);
        Some(dlqr(&model.a, &model.b, &q, &r)?.k)
    } else {
        None
    };
    let mut settings = LinearMpcSettings::new(l, Weights::diagonal(&[1.0; 4], &[1.0]));
    settings.control_horizon = m;
    settings.prestabilize = k;
    settings.constraints = constraints;
    // The thesis's condensed QP (the experiments study it at every horizon).
    settings.qp_path = QpPath::Condensed;
    Ok(LinearMpc::new(model, settings)?)
}

fn column(r: &SimResult, i: usize) -> Vec<f64> {
    SimResult::column(&r.x, i)
}

/// Largest `|x| - limit` at the samples (0 if never violated).
fn violation(r: &SimResult, limit: f64) -> f64 {
    column(r, 0)
        .iter()
        .fold(0.0f64, |m, x| m.max(x.abs() - limit))
}

/// Figs 3-10..3-12, constrained part: infinite bounds against the unconstrained law.
///
/// # Errors
/// Simulation errors.
pub fn infinite_bounds_difference() -> Result<(f64, SimResult)> {
    let theta0 = 30.0 / DEG;
    let mut free = pendulum_mpc(0.1, 40)?;
    let a = run_pendulum(&mut free, theta0, 10.0)?;
    let mut inf = constrained_pendulum_mpc(
        40,
        40,
        Some(position_limits(f64::INFINITY, false, Backend::Builtin)),
        false,
    )?;
    let b = run_pendulum(&mut inf, theta0, 10.0)?;
    let d =
        a.u.iter()
            .zip(&b.u)
            .map(|(x, y)| (x[0] - y[0]).abs())
            .fold(0.0, f64::max);
    Ok((d, b))
}

/// Figs 3-13..3-15: the cart position limited to |x| <= 12, 10, 8, 6 ft.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_3_13_15() -> Result<Experiment> {
    let limits = [12.0, 10.0, 8.0, 6.0];
    let theta0 = 30.0 / DEG;
    let mut free = pendulum_mpc(0.1, 40)?;
    let base = run_pendulum(&mut free, theta0, 10.0)?;
    let mut runs = vec![("unconstrained".to_string(), base)];
    let (mut viol, mut peak_u, mut peak_x, mut relax, mut fails, mut settle) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    for &lim in &limits {
        let mut mpc = constrained_pendulum_mpc(
            40,
            40,
            Some(position_limits(lim, true, Backend::Builtin)),
            false,
        )?;
        let r = run_pendulum(&mut mpc, theta0, 10.0)?;
        viol.push(violation(&r, lim));
        peak_u.push(peak(&SimResult::column(&r.u, 0)));
        peak_x.push(peak(&column(&r, 0)));
        relax.push(r.max_relaxation);
        fails.push(r.failures as f64);
        let th: Vec<f64> = column(&r, 2).iter().map(|v| v * DEG).collect();
        settle.push(settle_time(&r.t, &th, 1.0));
        runs.push((format!("|x| <= {lim} ft"), r));
    }
    let refs: Vec<(String, &SimResult)> = runs.iter().map(|(n, r)| (n.clone(), r)).collect();
    let mut fig = Figure::new("fig-3-13-15", "Figs 3-13..3-15: cart position limits");
    for (i, p) in pendulum_panels(&refs).into_iter().enumerate() {
        let p = if i == 1 {
            limits
                .iter()
                .fold(p, |p, &l| p.hline(l, format!("{l}")).hline(-l, ""))
        } else {
            p
        };
        fig = fig.panel(p);
    }
    let peak_free = peak(&column(&runs[0].1, 0));
    let mut table = Table {
        caption: "Position-limited runs from 30 deg (nonlinear plant, l = m = 40, Ts = 0.1 s)"
            .into(),
        header: [
            "limit (ft)",
            "peak |x| (ft)",
            "max violation (ft)",
            "peak |u| (lbf)",
            "theta settles to 1 deg (s)",
            "max relaxation (ft)",
            "QP failures",
        ]
        .map(String::from)
        .to_vec(),
        rows: vec![],
    };
    for i in 0..limits.len() {
        table.rows.push(vec![
            format!("{}", limits[i]),
            format!("{:.3}", peak_x[i]),
            format!("{:.2e}", viol[i]),
            format!("{:.2}", peak_u[i]),
            format!("{:.1}", settle[i]),
            format!("{:.2e}", relax[i]),
            format!("{}", fails[i]),
        ]);
    }
    Ok(Experiment::new("fig-3-13-15", "Figs 3-13..3-15: linear MPC with cart-position limits")
        .summary(
            "The Chapter 3.5 controller (Ts = 0.1 s, l = m = 40, Q = I4, R = 1) with |x| <= 12, 10, 8, 6 ft \
             imposed on the predicted cart position over the whole horizon, solved as a QP every step by the \
             built-in dual active-set solver, on the nonlinear pendulum from 30 deg. The output limits are \
             soft (L1 + quadratic slack penalty) so that the loop never stops; the relaxation column shows \
             whether that was ever needed.",
        )
        .value("limits_ft", nums(&limits))
        .value("max_violation_ft", nums(&viol))
        .value("peak_abs_u_lbf", nums(&peak_u))
        .value("peak_abs_x_ft", nums(&peak_x))
        .value("settle_time_1deg_s", nums(&settle))
        .value("max_relaxation_ft", nums(&relax))
        .value("qp_failures", nums(&fails))
        .value("peak_abs_x_unconstrained_ft", num(peak_free))
        .thesis(
            "peak_abs_u_lbf",
            Value::String(
                "figures only; text: a large change in the control input at -6 <= x <= 6 ft, and the \
                 controller still satisfies the constraints"
                    .into(),
            ),
        )
        .figure(fig)
        .table(table)
        .note(
            "Violations are measured on the nonlinear plant at the samples; the controller predicts with the \
             linear model A.17, so a small violation from model mismatch is possible even when every QP \
             satisfied the limit exactly.",
        )
        .check(
            Check::at(
                "max violation of |x| <= limit (ft)",
                "/max_violation_ft",
                nums(&[0.0; 4]),
                Tolerance::abs(0.05),
                "the thesis: the controller still satisfies the constraints (Figs 3-13..3-15, plots only); \
                 0.05 ft is below what its 20 ft position axis resolves",
            )
            .labels(limits.iter().map(|l| format!("|x| <= {l} ft"))),
        )
        .check(
            Check::derived(
                "peak |u| (lbf): |x| <= 12 ft, then 6 ft",
                nums(&[peak_u[0], peak_u[3]]),
                "increasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: a large change in the control input at |x| <= 6 ft (3.5.3)",
            )
            .labels(["12 ft", "6 ft"]),
        ))
}

/// The first `n` entries of the list at `pointer` in `values` (empty when
/// there is none, which makes a check on it fail loudly).
fn head(values: &serde_json::Map<String, Value>, pointer: &str, n: usize) -> Value {
    let root = Value::Object(values.clone());
    Value::Array(
        root.pointer(pointer)
            .and_then(Value::as_array)
            .map(|a| a.iter().take(n).cloned().collect())
            .unwrap_or_default(),
    )
}

/// The Table 4.3 checks of a set of values: the growth of the built-in
/// solver's mean time with the size of U (10, 20, 40) against the thesis
/// quadprog times, as a trend and as numbers.
fn timing_checks(e: Experiment, pointer: &str) -> Experiment {
    let ours = head(&e.values, pointer, 3);
    let sizes = ["size 10", "size 20", "size 40"];
    e.check(
        Check::derived(
            "mean time per step, built-in solver, size 10 / 20 / 40",
            ours.clone(),
            nums(&QUADPROG.map(|q| q.0)),
            Tolerance::Trend,
            "qualitative: trend only; the time grows with the size of U (thesis: MATLAB quadprog)",
        )
        .labels(sizes),
    )
    .check(
        Check::derived(
            "mean time per step (s), built-in solver against quadprog",
            ours,
            nums(&QUADPROG.map(|q| q.0)),
            Tolerance::NotComparable,
            "not comparable: the thesis times are MATLAB quadprog on a 550 MHz Pentium III (2004)",
        )
        .labels(sizes),
    )
}
