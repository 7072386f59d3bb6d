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

/// Sizes of U in Table 4.3 (the thesis stops at 40).
pub const TABLE_4_3_SIZES: [usize; 5] = [10, 20, 40, 80, 160];
/// Thesis Table 4.3, quadprog mean and max (s), for sizes 10, 20, 40.
const QUADPROG: [(f64, f64); 3] = [(0.013, 0.047), (0.030, 0.234), (0.262, 2.773)];
/// Thesis Table 4.3, SQOPT mean and max (s).
const SQOPT: [(f64, f64); 3] = [(0.004, 0.016), (0.014, 0.047), (0.051, 0.311)];

/// One row of the timing study.
#[derive(Debug, Clone)]
struct TimingRow {
    backend: Backend,
    prestabilized: bool,
    size: usize,
    /// Mean and max control-step time (s), QP failures, max violation (ft);
    /// or the reason the controller could not be built.
    outcome: std::result::Result<(f64, f64, usize, f64), String>,
}

#[derive(Debug, Clone)]
struct TimingStudy {
    rows: Vec<TimingRow>,
    /// (l, cond H plain, cond H pre-stabilised).
    cond: Vec<(usize, f64, f64)>,
    limit: f64,
}

fn horizon_for(size: usize) -> usize {
    size.max(40)
}

fn timing_study() -> Result<&'static TimingStudy> {
    static CACHE: OnceLock<TimingStudy> = OnceLock::new();
    if let Some(s) = CACHE.get() {
        return Ok(s);
    }
    let limit = 6.0;
    let theta0 = 30.0 / DEG;
    let backends: Vec<Backend> = [Backend::Builtin, Backend::Clarabel, Backend::Osqp]
        .into_iter()
        .filter(|b| b.is_available())
        .collect();
    let mut rows = vec![];
    for &pre in &[false, true] {
        for &b in &backends {
            for &size in &TABLE_4_3_SIZES {
                let l = horizon_for(size);
                let outcome = match constrained_pendulum_mpc(
                    l,
                    size,
                    Some(position_limits(limit, true, b)),
                    pre,
                ) {
                    Err(e) => Err(e.to_string()),
                    Ok(mut mpc) => match run_pendulum(&mut mpc, theta0, 10.0) {
                        Err(e) => Err(e.to_string()),
                        Ok(r) => {
                            let st = r.solve_times();
                            let mean = st.iter().sum::<f64>() / st.len().max(1) as f64;
                            let max = st.iter().copied().fold(0.0, f64::max);
                            Ok((mean, max, r.failures, violation(&r, limit)))
                        }
                    },
                };
                rows.push(TimingRow {
                    backend: b,
                    prestabilized: pre,
                    size,
                    outcome,
                });
            }
        }
    }
    let mut cond = vec![];
    for l in [40, 80, 160] {
        let plain = constrained_pendulum_mpc(l, l, None, false)?;
        let pre = constrained_pendulum_mpc(l, l, None, true)?;
        // H = M'M exactly, so cond(H) = cond(M)^2; the SVD of M resolves the
        // small singular values that forming H in floating point destroys
        // (cond(H) beyond 1e16 would come out as infinity).
        let c = |m: &LinearMpc| {
            m.formulation()
                .map_or(f64::NAN, |f| condition_number(&f.m).powi(2))
        };
        cond.push((l, c(&plain), c(&pre)));
    }
    Ok(CACHE.get_or_init(|| TimingStudy { rows, cond, limit }))
}

fn label(b: Backend, pre: bool) -> String {
    format!("{}{}", b.name(), if pre { ", pre-stabilised" } else { "" })
}

/// Table 4.3: control-step time against the size of U for every backend.
///
/// # Errors
/// Controller construction errors of the conditioning study.
pub fn table_4_3() -> Result<Experiment> {
    let s = timing_study()?;
    let mut table = Table {
        caption: format!(
            "Time per control step (forming the QP and solving it), |x| <= {} ft, nonlinear pendulum from 30 deg, 10 s",
            s.limit
        ),
        header: ["backend", "size of U (m)", "l", "mean (us)", "max (us)", "QP failures", "max violation (ft)"]
            .map(String::from)
            .to_vec(),
        rows: vec![],
    };
    let mut values = serde_json::Map::new();
    for r in &s.rows {
        let key = format!(
            "{}{}",
            r.backend.name(),
            if r.prestabilized {
                "_prestabilized"
            } else {
                ""
            }
        );
        let entry = values
            .entry(key)
            .or_insert_with(|| json!({"size": [], "mean_s": [], "max_s": [], "failures": []}));
        let push = |e: &mut Value, k: &str, v: Value| {
            if let Some(a) = e.get_mut(k).and_then(Value::as_array_mut) {
                a.push(v);
            }
        };
        push(entry, "size", json!(r.size));
        match &r.outcome {
            Ok((mean, max, fails, viol)) => {
                push(entry, "mean_s", num(*mean));
                push(entry, "max_s", num(*max));
                push(entry, "failures", json!(fails));
                table.rows.push(vec![
                    label(r.backend, r.prestabilized),
                    r.size.to_string(),
                    horizon_for(r.size).to_string(),
                    format!("{:.1}", mean * 1e6),
                    format!("{:.1}", max * 1e6),
                    fails.to_string(),
                    format!("{viol:.2e}"),
                ]);
            }
            Err(e) => {
                push(entry, "mean_s", Value::Null);
                push(entry, "max_s", Value::Null);
                push(entry, "failures", Value::Null);
                table.rows.push(vec![
                    label(r.backend, r.prestabilized),
                    r.size.to_string(),
                    horizon_for(r.size).to_string(),
                    format!("failed: {e}"),
                ]);
            }
        }
    }
    let mut cond_table = Table {
        caption:
            "Condition number of H, with and without pre-stabilised predictions (u = -K_dlqr x + c)"
                .into(),
        header: ["l = m", "cond(H)", "cond(H), pre-stabilised"]
            .map(String::from)
            .to_vec(),
        rows: vec![],
    };
    for (l, a, b) in &s.cond {
        let f = |c: &f64| {
            if c.is_finite() {
                format!("{c:.3e}")
            } else {
                "beyond double precision (M numerically rank-deficient)".to_string()
            }
        };
        cond_table.rows.push(vec![l.to_string(), f(a), f(b)]);
    }
    values.insert(
        "cond_h_l".into(),
        json!(s.cond.iter().map(|c| c.0).collect::<Vec<_>>()),
    );
    values.insert(
        "cond_h".into(),
        nums(&s.cond.iter().map(|c| c.1).collect::<Vec<_>>()),
    );
    values.insert(
        "cond_h_prestabilized".into(),
        nums(&s.cond.iter().map(|c| c.2).collect::<Vec<_>>()),
    );
    // Side by side with the thesis, sizes 10, 20, 40, plain predictions.
    let mut side = Table {
        caption: "Beside the thesis (plain predictions; thesis: 550 MHz Pentium III, MATLAB)"
            .into(),
        header: vec![
            "size of U".into(),
            "quadprog mean / max (s)".into(),
            "SQOPT mean / max (s)".into(),
        ],
        rows: vec![],
    };
    let plain_backends: Vec<Backend> = {
        let mut v: Vec<Backend> = Vec::new();
        for r in s.rows.iter().filter(|r| !r.prestabilized) {
            if !v.contains(&r.backend) {
                v.push(r.backend);
            }
        }
        v
    };
    for b in &plain_backends {
        side.header.push(format!("{} mean / max (s)", b.name()));
    }
    for (i, size) in [10usize, 20, 40].iter().enumerate() {
        let mut row = vec![
            size.to_string(),
            format!("{} / {}", QUADPROG[i].0, QUADPROG[i].1),
            format!("{} / {}", SQOPT[i].0, SQOPT[i].1),
        ];
        for b in &plain_backends {
            let cell = s
                .rows
                .iter()
                .find(|r| r.backend == *b && !r.prestabilized && r.size == *size)
                .map_or("-".to_string(), |r| match &r.outcome {
                    Ok((mean, max, _, _)) => format!("{mean:.2e} / {max:.2e}"),
                    Err(_) => "failed".into(),
                });
            row.push(cell);
        }
        side.rows.push(row);
    }
    let mut e = Experiment::new("table-4.3", "Table 4.3: QP computation time against the size of U")
        .table(side)
        .summary(
            "The constrained controller of Chapter 3.5 (|x| <= 6 ft) with the size of U (the control \
             horizon m) 10, 20, 40 and beyond the thesis 80 and 160. The prediction horizon is l = 40 for \
             m <= 40 (the last control held, as in the thesis problem) and l = m above. Times are per \
             control step on this machine (one core), for every compiled-in QP backend, with plain and \
             with pre-stabilised predictions; the thesis times are MATLAB quadprog and SQOPT on a 550 MHz \
             Pentium III.",
        )
        .table(table)
        .table(cond_table)
        .thesis("quadprog_mean_s", nums(&QUADPROG.map(|q| q.0)))
        .thesis("quadprog_max_s", nums(&QUADPROG.map(|q| q.1)))
        .thesis("sqopt_mean_s", nums(&SQOPT.map(|q| q.0)))
        .thesis("sqopt_max_s", nums(&SQOPT.map(|q| q.1)))
        .thesis("size", json!([10, 20, 40]))
        .note(
            "cond(H) is computed as cond(M)^2 from the least-squares matrix M (H = M'M), because H formed in \
             floating point is numerically singular beyond l = 60. The built-in solver never factorises \
             the formed H: it takes the factor from the QR factorisation of M (condition sqrt(cond H)), \
             so it solves the plain problem at l = 80; at l = 160 M itself is rank-deficient in double \
             precision and only the pre-stabilised problem is solvable. Clarabel fails on QPs of the plain \
             formulation at l <= 40 and on all of them at 160; with pre-stabilised predictions every \
             backend solves every QP.",
        )
        .note(
            "Pre-stabilisation turns the input limits into general rows (U = Ux x + c), so the built-in \
             solver's simple-bound path is not used there; it is used for the plain predictions.",
        );
    e.values.extend(values);
    let e = timing_checks(e, "/builtin/mean_s").check(
        Check::beyond(
            "cond(H), pre-stabilised",
            "/cond_h_prestabilized",
            "the thesis does not give the conditioning of H",
        )
        .labels(s.cond.iter().map(|c| format!("l = {}", c.0))),
    );
    Ok(e)
}

/// Fig 4-1: Table 4.3 on log axes with an O(n^2) slope line.
///
/// # Errors
/// As [`table_4_3`].
pub fn fig_4_1() -> Result<Experiment> {
    let s = timing_study()?;
    let sizes: Vec<f64> = TABLE_4_3_SIZES.iter().map(|&n| n as f64).collect();
    // Two panels (mean, max) so that each carries one line per solver.
    let mut mean = Panel::new("Mean time per control step", "size of U", "time (s)")
        .log_x()
        .log_y();
    let mut max = Panel::new("Largest time per control step", "size of U", "time (s)")
        .log_x()
        .log_y();
    let mut keys = vec![];
    for r in &s.rows {
        let k = (r.backend, r.prestabilized);
        if !keys.contains(&k) {
            keys.push(k);
        }
    }
    let mut values = serde_json::Map::new();
    for (b, pre) in keys {
        let pts: Vec<(f64, f64, f64)> = s
            .rows
            .iter()
            .filter(|r| r.backend == b && r.prestabilized == pre)
            .filter_map(|r| r.outcome.as_ref().ok().map(|o| (r.size as f64, o.0, o.1)))
            .collect();
        let x: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let name = label(b, pre);
        let (ym, yx): (Vec<f64>, Vec<f64>) = pts.iter().map(|p| (p.1, p.2)).unzip();
        if pre {
            mean = mean.dashed(name.clone(), x.clone(), ym.clone());
            max = max.dashed(name, x, yx);
        } else {
            mean = mean.line(name.clone(), x.clone(), ym.clone());
            max = max.line(name, x, yx);
        }
        values.insert(
            format!(
                "{}{}_mean_s",
                b.name(),
                if pre { "_prestabilized" } else { "" }
            ),
            nums(&ym),
        );
    }
    let tx = vec![10.0, 20.0, 40.0];
    mean = mean
        .dotted(
            "quadprog (thesis)",
            tx.clone(),
            QUADPROG.map(|q| q.0).to_vec(),
        )
        .dotted("SQOPT (thesis)", tx.clone(), SQOPT.map(|q| q.0).to_vec());
    max = max
        .dotted(
            "quadprog (thesis)",
            tx.clone(),
            QUADPROG.map(|q| q.1).to_vec(),
        )
        .dotted("SQOPT (thesis)", tx, SQOPT.map(|q| q.1).to_vec());
    // O(n^2) slope through the built-in mean at n = 10.
    if let Some(Ok(o)) = s.rows.first().map(|r| &r.outcome) {
        let y: Vec<f64> = sizes.iter().map(|n| o.0 * (n / 10.0).powi(2)).collect();
        mean = mean.points("O(n^2) slope", sizes.clone(), y);
    }
    let mut e = Experiment::new("fig-4-1", "Fig 4-1: computation time against the size of U (log axes)")
        .summary(
            "The Table 4.3 times on log axes beside the thesis quadprog and SQOPT times (550 MHz \
             Pentium III) and an O(n^2) slope line. Solid: plain predictions; dashed: pre-stabilised.",
        )
        .figure(
            Figure::new("fig-4-1", "Fig 4-1: time per control step against the size of U")
                .panel(mean)
                .panel(max),
        )
        .value("size", json!(TABLE_4_3_SIZES));
    e.values.extend(values);
    Ok(timing_checks(e, "/builtin_mean_s"))
}
