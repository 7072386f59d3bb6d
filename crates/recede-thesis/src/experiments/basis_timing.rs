//! Table 4.3 with bases: the constrained pendulum at l = 40 with Legendre
//! bases of decreasing size (and, beside them, the same number of unknowns by
//! a shorter control horizon): computation time and closed-loop cost.

use super::common::*;
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use recede::basis::{BasisKind, BasisSpec};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::Controller;
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::SimResult;
use serde_json::{json, Map, Value};

/// Basis sizes of Table 4.3 (40 = plain pulses at l = m = 40).
const SIZES: [usize; 6] = [40, 30, 20, 15, 10, 5];

/// Timed repeats of every closed-loop run; per step the fastest is kept.
const REPEATS: usize = 20;

/// Cart limit of the constrained case (ft).
const X_LIMIT: f64 = 6.0;

/// Table 4.3 (thesis, 550 MHz Pentium 3): sizes of U 10, 20, 40.
const THESIS_SIZES: [f64; 3] = [10.0, 20.0, 40.0];
const THESIS_QUADPROG_MEAN: [f64; 3] = [0.013, 0.030, 0.262];
const THESIS_QUADPROG_MAX: [f64; 3] = [0.047, 0.234, 2.773];
const THESIS_SQOPT_MEAN: [f64; 3] = [0.004, 0.014, 0.051];
const THESIS_SQOPT_MAX: [f64; 3] = [0.016, 0.047, 0.311];

/// The constrained pendulum controller of docs/models.md §1 (Ts = 0.1, l = m = 40,
/// Q = I4, R = 1, |x| <= 6 ft, softened if infeasible) with `n` Legendre
/// coefficients (`n = 40`: no basis).
/// With `short`, no basis but a control horizon of `m = n` (the last
/// control held for the remaining `40 - n` steps): the same number of
/// unknowns by the other route.
fn constrained_pendulum(n: usize, short: bool) -> Result<LinearMpc> {
    let inf = f64::INFINITY;
    let mut s = LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0]));
    if short {
        s.control_horizon = n;
    }
    s.constraints = Some(Constraints {
        y_min: vec![-X_LIMIT, -inf, -inf, -inf],
        y_max: vec![X_LIMIT, inf, inf, inf],
        soft_outputs: Some(SoftPenalty::default()),
        ..Default::default()
    });
    if n < 40 && !short {
        s.basis = Some(BasisSpec::new(BasisKind::Legendre, n));
    }
    Ok(LinearMpc::new(pendulum_model(0.1)?, s)?)
}

/// `sum_k x_k' Q x_k + u_k' R u_k` over a run (Q = I4, R = 1).
fn run_cost(r: &SimResult) -> f64 {
    r.x.iter()
        .flatten()
        .chain(r.u.iter().flatten())
        .map(|v| v * v)
        .sum()
}

struct TimedRun {
    result: SimResult,
    /// Per controller step, the fastest of the repeats (s).
    step_time: Vec<f64>,
    /// Open-loop optimal cost `||Y||^2 + ||U||^2` of the first step.
    first_cost: f64,
    iterations: f64,
}

fn timed_run(n: usize, short: bool, theta0: f64, duration: f64) -> Result<TimedRun> {
    let mut best: Vec<f64> = Vec::new();
    let mut result = SimResult::default();
    for rep in 0..REPEATS {
        let mut mpc = constrained_pendulum(n, short)?;
        let r = run_pendulum(&mut mpc, theta0, duration)?;
        let times = r.solve_times();
        if rep == 0 {
            best = times;
        } else {
            for (b, t) in best.iter_mut().zip(&times) {
                *b = b.min(*t);
            }
        }
        result = r;
    }
    let mut mpc = constrained_pendulum(n, short)?;
    let out = mpc.control(0.0, &[0.0, 0.0, theta0, 0.0], &[0.0; 4], &[])?;
    // ||Y||^2 plus the squared controls over all 40 steps (a short plan's
    // last control is held), so that both routes are costed alike.
    let held = out.plan.last().copied().unwrap_or(0.0);
    let first_cost = out.predicted.iter().map(|v| v * v).sum::<f64>()
        + out.plan.iter().map(|v| v * v).sum::<f64>()
        + (40 - out.plan.len()) as f64 * held * held;
    let iters = &result.iterations;
    let iterations = iters.iter().sum::<usize>() as f64 / best.len().max(1) as f64;
    Ok(TimedRun {
        result,
        step_time: best,
        first_cost,
        iterations,
    })
}

/// Whether the pendulum stays upright: |theta| below 0.5 rad for good after the first 2 s.
fn ends_upright(r: &TimedRun) -> bool {
    let theta = SimResult::column(&r.result.x, 2);
    peak(&theta[20.min(theta.len())..]) < 0.5
}

/// The closed-loop cost over the pulse controller's `j0`; infinite for a
/// run that falls (its regulation cost over [0, inf) diverges).
fn closed_loop_ratio(r: &TimedRun, j0: f64) -> f64 {
    if ends_upright(r) {
        run_cost(&r.result) / j0
    } else {
        f64::INFINITY
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Table 4.3 with a basis: the constrained pendulum (theta(0) = 30 deg,
/// |x| <= 6 ft, l = m = 40, Ts = 0.1, 10 s on the nonlinear plant) with a
/// Legendre basis of n = 20, 10, 5 coefficients against plain pulses.
///
/// # Errors
/// Controller or simulation errors.
pub fn table_4_3_basis() -> Result<Experiment> {
    let theta0 = 30.0 / DEG;
    let duration = 10.0;
    let runs: Vec<TimedRun> = SIZES
        .iter()
        .map(|&n| timed_run(n, false, theta0, duration))
        .collect::<Result<_>>()?;
    let shorts: Vec<TimedRun> = SIZES[1..]
        .iter()
        .map(|&n| timed_run(n, true, theta0, duration))
        .collect::<Result<_>>()?;
    let plain = &runs[0];
    let j0 = run_cost(&plain.result);
    let mut values = Map::new();
    let col = |f: &dyn Fn(&TimedRun) -> f64| -> Vec<f64> { runs.iter().map(f).collect() };
    let mean_t = col(&|r| mean(&r.step_time));
    let max_t = col(&|r| r.step_time.iter().copied().fold(0.0, f64::max));
    // The closed-loop cost is that of regulation to the upright equilibrium:
    // a run that does not end upright never completes it, so its cost over
    // [0, inf) diverges. Its ratio is infinite (null in results.json, "fell"
    // in the table), not the 10 s partial sum, which can be below the pulse
    // controller's (0.59 at n = 10, whose pendulum swings over to 330 deg).
    let cost_ratio = col(&|r| closed_loop_ratio(r, j0));
    let cost_ratio_10s = col(&|r| run_cost(&r.result) / j0);
    let first_ratio = col(&|r| r.first_cost / plain.first_cost);
    let peak_x = col(&|r| peak(&SimResult::column(&r.result.x, 0)));
    let iters = col(&|r| r.iterations);
    let failures = col(&|r| r.result.failures as f64);
    let relax = col(&|r| r.result.max_relaxation);
    // Upright: |theta| below 0.5 rad for good after the first 2 s.
    let late_theta = col(&|r| peak(&SimResult::column(&r.result.x, 2)[20.min(r.result.x.len())..]));
    let upright: Vec<bool> = late_theta.iter().map(|&t| t < 0.5).collect();
    values.insert("n".into(), json!(SIZES));
    values.insert("mean_solve_s".into(), nums(&mean_t));
    values.insert("max_solve_s".into(), nums(&max_t));
    values.insert(
        "speedup_mean_vs_pulses".into(),
        nums(&mean_t.iter().map(|t| mean_t[0] / t).collect::<Vec<_>>()),
    );
    values.insert("closed_loop_cost_ratio".into(), nums(&cost_ratio));
    values.insert(
        "closed_loop_status".into(),
        json!(runs
            .iter()
            .map(|r| if ends_upright(r) {
                "upright"
            } else {
                "failed: fell"
            })
            .collect::<Vec<_>>()),
    );
    values.insert("partial_cost_10s_ratio".into(), nums(&cost_ratio_10s));
    values.insert("first_step_cost_ratio".into(), nums(&first_ratio));
    values.insert("mean_qp_iterations".into(), nums(&iters));
    values.insert("peak_abs_x_ft".into(), nums(&peak_x));
    values.insert("unsolved_steps".into(), nums(&failures));
    values.insert("max_relaxation_ft".into(), nums(&relax));
    values.insert("peak_abs_theta_after_2s_rad".into(), nums(&late_theta));
    values.insert("upright".into(), json!(upright));
    let short_col = |f: &dyn Fn(&TimedRun) -> f64| -> Vec<f64> { shorts.iter().map(f).collect() };
    let short_mean = short_col(&|r| mean(&r.step_time));
    let short_first = short_col(&|r| r.first_cost / plain.first_cost);
    let short_upright: Vec<bool> = shorts.iter().map(ends_upright).collect();
    values.insert("short_horizon_m".into(), json!(&SIZES[1..]));
    values.insert("short_horizon_mean_solve_s".into(), nums(&short_mean));
    values.insert(
        "short_horizon_first_step_cost_ratio".into(),
        nums(&short_first),
    );
    values.insert("short_horizon_upright".into(), json!(short_upright));
    let mut thesis = Map::new();
    thesis.insert("n".into(), nums(&THESIS_SIZES));
    thesis.insert("quadprog_mean_s".into(), nums(&THESIS_QUADPROG_MEAN));
    thesis.insert("quadprog_max_s".into(), nums(&THESIS_QUADPROG_MAX));
    thesis.insert("sqopt_mean_s".into(), nums(&THESIS_SQOPT_MEAN));
    thesis.insert("sqopt_max_s".into(), nums(&THESIS_SQOPT_MAX));

    let ns: Vec<f64> = SIZES.iter().map(|&n| n as f64).collect();
    let mut time_panel = Panel::new(
        "Solve time per step",
        "size of U (coefficients n)",
        "time (s)",
    )
    .points("recede mean", ns.clone(), mean_t.clone())
    .points("recede max", ns.clone(), max_t.clone())
    .dashed(
        "thesis quadprog mean",
        THESIS_SIZES.to_vec(),
        THESIS_QUADPROG_MEAN.to_vec(),
    )
    .dashed(
        "thesis SQOPT mean",
        THESIS_SIZES.to_vec(),
        THESIS_SQOPT_MEAN.to_vec(),
    )
    .log_x()
    .log_y();
    // An O(n^2) guide through recede's mean at n = 40, as in Fig 4-1.
    let guide: Vec<f64> = ns.iter().map(|n| mean_t[0] * (n / 40.0).powi(2)).collect();
    time_panel = time_panel.dotted("O(n^2) slope", ns.clone(), guide);
    let mut x_panel = Panel::new("Cart position", "t (s)", "x (ft)").hline(X_LIMIT, "limit");
    let mut u_panel = Panel::new("Control force", "t (s)", "u (lbf)");
    let mut th_panel = Panel::new("Pendulum angle", "t (s)", "theta (deg)");
    for (r, &n) in runs.iter().zip(&SIZES) {
        let label = if n == 40 {
            "pulses (n = 40)".to_string()
        } else {
            format!("Legendre n = {n}")
        };
        x_panel = x_panel.line(
            label.clone(),
            r.result.t.clone(),
            SimResult::column(&r.result.x, 0),
        );
        u_panel = u_panel.line(
            label.clone(),
            r.result.t.clone(),
            SimResult::column(&r.result.u, 0),
        );
        let theta: Vec<f64> = SimResult::column(&r.result.x, 2)
            .iter()
            .map(|v| v * DEG)
            .collect();
        th_panel = th_panel.line(label, r.result.t.clone(), theta);
    }
    let fig = Figure::new(
        "table-4-3-basis",
        "Table 4.3 with a basis: solve time and response",
    )
    .panel(time_panel)
    .panel(th_panel)
    .panel(x_panel)
    .panel(u_panel);
    let row = |label: String, r: &TimedRun| -> Vec<String> {
        let up = ends_upright(r);
        let ratio = closed_loop_ratio(r, j0);
        vec![
            label,
            format!("{:.3}", mean(&r.step_time) * 1e3),
            format!(
                "{:.3}",
                r.step_time.iter().copied().fold(0.0, f64::max) * 1e3
            ),
            format!("{:.1}", r.iterations),
            format!("{:.4}", r.first_cost / plain.first_cost),
            if ratio.is_finite() {
                format!("{ratio:.4}")
            } else {
                "\u{221e} (fell)".into()
            },
            format!("{:.2}", peak(&SimResult::column(&r.result.x, 0))),
            format!("{}", r.result.failures),
            if up { "yes".into() } else { "no (fell)".into() },
        ]
    };
    let mut rows: Vec<Vec<String>> = runs
        .iter()
        .zip(&SIZES)
        .map(|(r, &n)| {
            let label = if n == 40 {
                "40 (pulses)".to_string()
            } else {
                format!("{n} (Legendre, m = 40)")
            };
            row(label, r)
        })
        .collect();
    rows.extend(
        shorts
            .iter()
            .zip(&SIZES[1..])
            .map(|(r, &n)| row(format!("{n} (pulses, m = {n})"), r)),
    );
    let thesis_rows = (0..3)
        .map(|i| {
            vec![
                format!("{}", THESIS_SIZES[i]),
                format!("{:.0}", THESIS_QUADPROG_MEAN[i] * 1e3),
                format!("{:.0}", THESIS_QUADPROG_MAX[i] * 1e3),
                format!("{:.0}", THESIS_SQOPT_MEAN[i] * 1e3),
                format!("{:.0}", THESIS_SQOPT_MAX[i] * 1e3),
            ]
        })
        .collect();
    Ok(Experiment {
        id: "table-4.3-basis".into(),
        title: "Table 4.3 with a basis: QP solve time against the number of coefficients".into(),
        summary: format!(
            "Constrained linear MPC of the nonlinear pendulum (docs/models.md §1: Ts = 0.1 s, l = m = 40, Q = I4, \
             R = 1, theta(0) = 30 deg, {duration} s, |x| <= {X_LIMIT} ft, softened only if infeasible), \
             deciding a Legendre basis of n coefficients (4.34, the cart limit mapped through the basis) \
             instead of the 40 pulses. Solve time is the controller's wall time per step (forming the \
             QP data and the built-in dual active-set solve), the fastest of {REPEATS} repeated runs per \
             step. Cost ratios: the closed-loop sum of x'x + u^2 over the run, and the first step's \
             open-loop optimum, each over the pulse controller's."
        ),
        values,
        thesis,
        figures: vec![fig],
        tables: vec![
            Table {
                caption: "recede (this machine)".into(),
                header: [
                    "size of U (n)",
                    "mean (ms)",
                    "max (ms)",
                    "QP iterations / step",
                    "first-step cost ratio",
                    "closed-loop cost ratio",
                    "peak |x| (ft)",
                    "unsolved steps",
                    "upright",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            },
            Table {
                caption: "Thesis Table 4.3 (550 MHz Pentium 3, MATLAB)".into(),
                header: ["size of U", "quadprog mean (ms)", "quadprog max (ms)", "SQOPT mean (ms)", "SQOPT max (ms)"]
                    .map(String::from)
                    .to_vec(),
                rows: thesis_rows,
            },
        ],
        notes: vec![
            {
                let fell: Vec<String> = SIZES
                    .iter()
                    .zip(&upright)
                    .filter(|(_, &u)| !u)
                    .map(|(n, _)| n.to_string())
                    .collect();
                if fell.is_empty() {
                    "Every basis size kept the pendulum upright.".to_string()
                } else {
                    format!(
                        "With n = {} the pendulum falls (|theta| above 0.5 rad after 2 s) with its \
                         QPs solved (see unsolved steps): a low-degree polynomial over the 4 s horizon cannot \
                         shape the hard stop at the cart limit, and the constrained optimum in that \
                         small space gives up the angle. The built-in and the Clarabel backend give \
                         the same trajectory there (checked at n = 10 and 8 during development), so \
                         this is the basis, not the solver. Its closed-loop cost ratio is infinite \
                         (null in results.json, closed_loop_status 'failed: fell'): the closed-loop \
                         cost measures regulation to the upright equilibrium, which a fallen run never \
                         reaches, so its cost over [0, inf) diverges. The 10 s partial sum \
                         (partial_cost_10s_ratio, {}) is not a measure of quality: a pendulum that \
                         swings over and spends the run away from the cart limit can sum to less than \
                         the upright pulse run. The first-step ratio is the cost increase the thesis \
                         means.",
                        fell.join(", "),
                        SIZES
                            .iter()
                            .zip(&cost_ratio_10s)
                            .zip(&upright)
                            .filter(|(_, &u)| !u)
                            .map(|((n, c), _)| format!("{c:.2} at n = {n}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                }
            },
            {
                let soft: Vec<String> = SIZES
                    .iter()
                    .zip(&relax)
                    .filter(|(_, &r)| r > 0.0)
                    .map(|(n, r)| format!("n = {n} (up to {r:.2} ft)"))
                    .collect();
                if soft.is_empty() {
                    "No run needed the softened cart limit.".to_string()
                } else {
                    format!(
                        "The hard QP was infeasible at some steps and the cart limit was softened \
                         (exact L1 plus quadratic penalty) for {}: the basis cannot keep |x| <= \
                         {X_LIMIT} ft from the initial state, so its first-step cost is that of \
                         a relaxed plan.",
                        soft.join(", ")
                    )
                }
            },
            "Absolute times are not comparable with the thesis (a 2004 PC with MATLAB quadprog and an \
             f2c-converted SQOPT against compiled Rust today); the comparison is the trend with n. \
             The thesis does not state how its sizes 10 and 20 were obtained. Here the first rows keep \
             l = m = 40 and restrict U to a Legendre basis of n coefficients (4.34); the last rows reach \
             the same number of unknowns with a control horizon m = n (the last control held) and no \
             basis, the route of the table-4.3 experiment. Same QP size, different spaces."
                .into(),
            "The measured time includes the matrix-vector products that form the QP's linear term and \
             bounds (O(n l ny) per step), so it falls more slowly than the QP alone as n shrinks."
                .into(),
        ],
        checks: {
            // n = 40, 20, 10 are SIZES[0], SIZES[2], SIZES[4]; the thesis sizes in the same order.
            let ours = nums(&[mean_t[0], mean_t[2], mean_t[4]]);
            let thesis_desc = nums(&THESIS_QUADPROG_MEAN.iter().rev().copied().collect::<Vec<_>>());
            let labels = ["n = 40", "n = 20", "n = 10"];
            vec![
                Check::derived(
                    "mean solve time (s) at n = 40 / 20 / 10",
                    ours.clone(),
                    thesis_desc.clone(),
                    Tolerance::Trend,
                    "qualitative: trend only; the time falls with the number of unknowns (thesis Table 4.3, \
                     quadprog at sizes 40 / 20 / 10)",
                )
                .labels(labels),
                Check::derived(
                    "mean solve time (s) against quadprog",
                    ours,
                    thesis_desc,
                    Tolerance::NotComparable,
                    "not comparable: the thesis times are MATLAB quadprog on a 550 MHz Pentium III (2004)",
                )
                .labels(labels),
                Check::at(
                    "first-step cost ratio as n shrinks",
                    "/first_step_cost_ratio",
                    "increasing",
                    Tolerance::Trend,
                    "qualitative: trend only; the cost ratio grows as n/m falls (thesis Tables 4.1, 4.2)",
                )
                .labels(SIZES.iter().map(|n| format!("n = {n}"))),
                Check::derived(
                    "closed-loop cost ratio",
                    Value::Array(
                        cost_ratio
                            .iter()
                            .map(|&c| {
                                if c.is_finite() {
                                    num(c)
                                } else {
                                    Value::from("\u{221e}: failed, fell")
                                }
                            })
                            .collect(),
                    ),
                    Value::Null,
                    Tolerance::Beyond,
                    "the thesis gives no closed-loop cost with a basis; a run that falls is infinite \
                     (null in closed_loop_cost_ratio), its regulation cost over [0, inf) diverges",
                )
                .labels(SIZES.iter().map(|n| format!("n = {n}"))),
            ]
        },
    })
}
