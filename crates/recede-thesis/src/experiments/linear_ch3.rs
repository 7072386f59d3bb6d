//! Chapter 3: linear MPC of the inverted pendulum (Table 3.1, Figs 3-3..3-12).

use super::common::*;
use crate::error::Result;
use crate::report::{complex_json, num, nums, Check, Experiment, Table, Tolerance};
use recede::analysis::{self, FreqGrid, SisoDiscrete};
use recede_sim::plant::Plant;
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::SimResult;
use serde_json::{json, Map, Value};

const THESIS_OPEN: [f64; 4] = [0.742, 0.937, 1.000, 1.316];
const THESIS_CLOSED: [(f64, f64); 4] =
    [(0.735, 0.0), (0.763, 0.0), (0.932, -0.030), (0.932, 0.030)];

fn poles_json(p: &[analysis::Complex<f64>]) -> Value {
    Value::Array(p.iter().map(|c| complex_json(c.re, c.im)).collect())
}

/// Largest distance between sorted pole lists.
fn pole_mismatch(p: &[analysis::Complex<f64>], want: &[(f64, f64)]) -> f64 {
    p.iter()
        .zip(want)
        .map(|(c, w)| ((c.re - w.0).powi(2) + (c.im - w.1).powi(2)).sqrt())
        .fold(0.0, f64::max)
}

/// Table 3.1: poles, `K0 Psi` and the margins at Ts = 0.1, Q = I, R = 1.
///
/// The thesis does not print l for the table. It is found here by sweeping
/// l = m over 5..=80 and taking the l whose closed-loop poles are nearest to
/// the printed ones (the printed poles have three decimals).
///
/// # Errors
/// Controller or analysis errors.
pub fn table_3_1() -> Result<Experiment> {
    let ts = 0.1;
    let model = pendulum_model(ts)?;
    let open = analysis::poles(&model.a)?;
    let mut sweep = Vec::new();
    for l in 5..=80 {
        let k = pendulum_mpc(ts, l)?.state_feedback();
        let cl = analysis::closed_loop_poles(&model, &k)?;
        sweep.push((l, pole_mismatch(&cl, &THESIS_CLOSED)));
    }
    let best = sweep
        .iter()
        .copied()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(40, |b| b.0);
    let mpc = pendulum_mpc(ts, best)?;
    let k = mpc.state_feedback();
    let closed = analysis::closed_loop_poles(&model, &k)?;
    let sys = SisoDiscrete::loop_transfer(&model, &k)?;
    let m = analysis::margins(&sys, &FreqGrid::default())?;

    let mut values = Map::new();
    values.insert("horizon_l".into(), json!(best));
    values.insert("open_loop_poles".into(), poles_json(&open));
    values.insert("closed_loop_poles".into(), poles_json(&closed));
    values.insert("k0_psi".into(), nums(k.as_slice()));
    values.insert("gain_margin_db".into(), num(m.gain_margin_db));
    values.insert("phase_margin_deg".into(), num(m.phase_margin_deg));
    values.insert(
        "closed_loop_pole_mismatch".into(),
        num(pole_mismatch(&closed, &THESIS_CLOSED)),
    );
    let mut thesis = Map::new();
    thesis.insert("horizon_l".into(), json!(40));
    thesis.insert(
        "open_loop_poles".into(),
        Value::Array(THESIS_OPEN.iter().map(|&p| complex_json(p, 0.0)).collect()),
    );
    thesis.insert(
        "closed_loop_poles".into(),
        Value::Array(
            THESIS_CLOSED
                .iter()
                .map(|&(r, i)| complex_json(r, i))
                .collect(),
        ),
    );
    thesis.insert("gain_margin_db".into(), num(-5.6));
    thesis.insert("phase_margin_deg".into(), num(43.4));

    let fig = Figure::new(
        "table-3-1-horizon",
        "Finding l: closed-loop pole mismatch against Table 3.1",
    )
    .panel(
        Panel::new(
            "Largest distance to the printed closed-loop poles",
            "l = m",
            "mismatch",
        )
        .line(
            "|p(l) - p_thesis|max",
            sweep.iter().map(|s| s.0 as f64).collect(),
            sweep.iter().map(|s| s.1).collect(),
        )
        .log_y()
        .vline(best as f64, format!("l = {best}")),
    );
    let rows = sweep
        .iter()
        .filter(|s| s.0 % 10 == 0 || s.0 == best)
        .map(|s| vec![s.0.to_string(), format!("{:.2e}", s.1)])
        .collect();
    Ok(Experiment {
        id: "table-3.1".into(),
        title: "Table 3.1: open and closed loop poles, Ts = 0.1 s".into(),
        summary: format!(
            "Linearised pendulum (A.17), ZOH at Ts = 0.1 s, Q = I4, R = 1, l = m = {best}. \
             The thesis does not state l for Table 3.1; sweeping l = m from 5 to 80 the \
             closed-loop poles match the printed three-decimal values only near l = {best} \
             (the l of the chapter's scenarios), so that is the horizon used."
        ),
        values,
        thesis: thesis.clone(),
        figures: vec![fig],
        tables: vec![Table {
            caption: "Closed-loop pole mismatch against the thesis, by horizon".into(),
            header: vec!["l = m".into(), "max |p - p_thesis|".into()],
            rows,
        }],
        notes: vec![format!(
            "Gain margin: {} gain-reduction crossing(s) found; the reported value is the one closest to 0 dB.",
            m.gain_margins.len()
        )],
        checks: vec![
            Check::at(
                "horizon l",
                "/horizon_l",
                40,
                Tolerance::abs(0.0),
                "the l of the chapter's scenarios (3.5.2); ours is the l of the sweep whose poles are nearest the printed ones",
            ),
            Check::at(
                "open-loop poles",
                "/open_loop_poles",
                thesis.get("open_loop_poles").cloned().unwrap_or_default(),
                Tolerance::abs(5e-4),
                "OCR rounding: the thesis prints three decimals",
            ),
            Check::at(
                "closed-loop poles",
                "/closed_loop_poles",
                thesis.get("closed_loop_poles").cloned().unwrap_or_default(),
                Tolerance::abs(5e-4),
                "OCR rounding: the thesis prints three decimals",
            ),
            Check::at(
                "gain margin (dB)",
                "/gain_margin_db",
                -5.6,
                Tolerance::abs(0.05),
                "OCR rounding: the thesis prints one decimal (3.5.3)",
            ),
            Check::at(
                "phase margin (deg)",
                "/phase_margin_deg",
                43.4,
                Tolerance::abs(0.05),
                "OCR rounding: the thesis prints one decimal (3.5.3)",
            ),
            Check::beyond("K0 Psi", "/k0_psi", "the thesis does not print the gain"),
        ],
    })
}

/// Fig 3-3: the sample-time sweep Ts = 0.5, 0.25, 0.1, 0.05 with l Ts = 5 s.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_3_3() -> Result<Experiment> {
    sweep_experiment(
        "fig-3-3",
        "Fig 3-3: sample time sweep (l Ts = 5 s)",
        &[(0.5, 10), (0.25, 20), (0.1, 50), (0.05, 100)],
        |ts, l| format!("Ts = {ts}, l = {l}"),
    )
}

/// Fig 3-4: the horizon sweep l = 20, 30, 40, 50 at Ts = 0.1.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_3_4() -> Result<Experiment> {
    sweep_experiment(
        "fig-3-4",
        "Fig 3-4: prediction horizon sweep (Ts = 0.1 s)",
        &[(0.1, 20), (0.1, 30), (0.1, 40), (0.1, 50)],
        |_, l| format!("l = {l}"),
    )
}

fn sweep_experiment(
    id: &str,
    title: &str,
    cases: &[(f64, usize)],
    label: impl Fn(f64, usize) -> String,
) -> Result<Experiment> {
    let theta0 = 30.0 / DEG;
    let mut runs = Vec::new();
    for &(ts, l) in cases {
        let mut mpc = pendulum_mpc(ts, l)?;
        runs.push((label(ts, l), run_pendulum(&mut mpc, theta0, 10.0)?));
    }
    let (mut px, mut pu, mut st) = (Vec::new(), Vec::new(), Vec::new());
    for (_, r) in &runs {
        px.push(peak(&SimResult::column(&r.x, 0)));
        pu.push(peak(&SimResult::column(&r.u, 0)));
        let th: Vec<f64> = SimResult::column(&r.x, 2).iter().map(|v| v * DEG).collect();
        st.push(settle_time(&r.t, &th, 1.0));
    }
    let mut values = Map::new();
    values.insert(
        "cases".into(),
        json!(cases
            .iter()
            .map(|c| vec![c.0, c.1 as f64])
            .collect::<Vec<_>>()),
    );
    values.insert("peak_abs_x_ft".into(), nums(&px));
    values.insert("peak_abs_u_lbf".into(), nums(&pu));
    values.insert("theta_settle_1deg_s".into(), nums(&st));
    let refs: Vec<(String, &SimResult)> = runs.iter().map(|(l, r)| (l.clone(), r)).collect();
    let mut fig = Figure::new(id, title);
    for p in pendulum_panels(&refs) {
        fig = fig.panel(p);
    }
    Ok(Experiment {
        id: id.into(),
        title: title.into(),
        summary: "Unconstrained linear MPC (Q = I4, R = 1) on the nonlinear pendulum from \
                  theta = 30 deg, 10 s. The thesis shows these runs as plots only; the \
                  table gives peaks and the time after which |theta| stays within 1 deg."
            .into(),
        values,
        thesis: Map::new(),
        figures: vec![fig],
        tables: vec![],
        notes: vec![],
        checks: vec![Check::at(
            "peak |x| as the sweep goes on",
            "/peak_abs_x_ft",
            "decreasing",
            Tolerance::Trend,
            "qualitative: trend only; the thesis shows plots and states that performance improves as Ts \
             decreases (Fig 3-3) and as l increases (Fig 3-4), 3.5.2",
        )
        .labels(cases.iter().map(|&(ts, l)| label(ts, l)))],
    })
}

/// Fig 3-7: Bode plot of `L(z) = K0 Psi (zI - A)^-1 B` with the margins.
///
/// # Errors
/// Controller or analysis errors.
pub fn fig_3_7() -> Result<Experiment> {
    let model = pendulum_model(0.1)?;
    let k = pendulum_mpc(0.1, 40)?.state_feedback();
    let sys = SisoDiscrete::loop_transfer(&model, &k)?;
    let grid = FreqGrid::default();
    let b = analysis::bode(&sys, &grid)?;
    let m = analysis::margins(&sys, &grid)?;
    let mut mag = Panel::new("Magnitude", "omega (rad/s)", "|L| (dB)")
        .line("L(z)", b.omega.clone(), b.mag_db.clone())
        .log_x()
        .hline(0.0, "0 dB");
    for g in &m.gain_margins {
        mag = mag.marker(g.omega, -g.db, format!("GM {:.1} dB", g.db));
    }
    let mut ph = Panel::new("Phase", "omega (rad/s)", "angle L (deg)")
        .line("L(z)", b.omega.clone(), b.phase_deg.clone())
        .log_x()
        .hline(180.0, "+-180 deg")
        .hline(-180.0, "");
    for p in &m.phase_margins {
        // Mark the margin on the (unwrapped) curve at the nearest grid frequency.
        let i = nearest(&b.omega, p.omega);
        ph = ph.marker(b.omega[i], b.phase_deg[i], format!("PM {:.1} deg", p.deg));
    }
    let fig = Figure::new(
        "fig-3-7",
        "Fig 3-7: loop transfer L(z), Ts = 0.1 s, l = m = 40",
    )
    .panel(mag)
    .panel(ph);
    let mut values = Map::new();
    values.insert("gain_margin_db".into(), num(m.gain_margin_db));
    values.insert("phase_margin_deg".into(), num(m.phase_margin_deg));
    values.insert(
        "gain_margins_db".into(),
        nums(&m.gain_margins.iter().map(|g| g.db).collect::<Vec<_>>()),
    );
    values.insert(
        "gain_crossover_rad_s".into(),
        nums(&m.phase_margins.iter().map(|p| p.omega).collect::<Vec<_>>()),
    );
    let mut thesis = Map::new();
    thesis.insert("gain_margin_db".into(), num(-5.6));
    thesis.insert("phase_margin_deg".into(), num(43.4));
    Ok(Experiment {
        id: "fig-3-7".into(),
        title: "Fig 3-7: Bode plot of the loop transfer function".into(),
        summary: "Frequency response of L(z) = K0 Psi (zI - A)^-1 B up to the Nyquist \
                  frequency pi/Ts. The open-loop plant is unstable, so the gain margin is a \
                  gain-reduction margin (negative dB)."
            .into(),
        values,
        thesis,
        figures: vec![fig],
        tables: vec![],
        notes: vec![],
        checks: vec![
            Check::at(
                "gain margin (dB)",
                "/gain_margin_db",
                -5.6,
                Tolerance::abs(0.05),
                "OCR rounding: the thesis prints one decimal (3.5.3)",
            ),
            Check::at(
                "phase margin (deg)",
                "/phase_margin_deg",
                43.4,
                Tolerance::abs(0.05),
                "OCR rounding: the thesis prints one decimal (3.5.3)",
            ),
        ],
    })
}

fn nearest(grid: &[f64], w: f64) -> usize {
    grid.iter()
        .enumerate()
        .min_by(|a, b| (a.1 - w).abs().total_cmp(&(b.1 - w).abs()))
        .map_or(0, |(i, _)| i)
}

/// Fig 3-8: `K0 Psi` against the dlqr gain as l = m grows, Ts = 0.1.
///
/// # Errors
/// Controller or Riccati errors.
pub fn fig_3_8() -> Result<Experiment> {
    let ts = 0.1;
    let model = pendulum_model(ts)?;
    let q = nalgebra::DMatrix::identity(4, 4);
    let r = nalgebra::DMatrix::identity(1, 1);
    let lqr = analysis::dlqr(&model.a, &model.b, &q, &r)?;
    let ls: Vec<usize> = (5..=100).step_by(5).collect();
    let mut gains = Vec::new();
    for &l in &ls {
        gains.push(pendulum_mpc(ts, l)?.state_feedback());
    }
    let rel: Vec<f64> = gains
        .iter()
        .map(|k| (k - &lqr.k).norm() / lqr.k.norm())
        .collect();
    let lx: Vec<f64> = ls.iter().map(|&l| l as f64).collect();
    let names = ["x", "xdot", "theta", "thetadot"];
    let mut fig = Figure::new("fig-3-8", "Fig 3-8: K0 Psi against dlqr (Ts = 0.1 s)").columns(2);
    for (i, n) in names.iter().enumerate() {
        fig = fig.panel(
            Panel::new(format!("Gain on {n}"), "l = m", "gain")
                .line(
                    "MPC K0 Psi",
                    lx.clone(),
                    gains.iter().map(|k| k[(0, i)]).collect(),
                )
                .hline(lqr.k[(0, i)], "dlqr"),
        );
    }
    fig = fig.panel(
        Panel::new(
            "Relative difference",
            "l = m",
            "|K0 Psi - K_dlqr| / |K_dlqr|",
        )
        .line("relative difference", lx, rel.clone())
        .log_y(),
    );
    let mut values = Map::new();
    values.insert("dlqr_gain".into(), nums(lqr.k.as_slice()));
    values.insert("horizons".into(), json!(ls));
    values.insert("relative_difference".into(), nums(&rel));
    Ok(Experiment {
        id: "fig-3-8".into(),
        title: "Fig 3-8: MPC gain approaches the discrete LQR gain".into(),
        summary: "With Yref = 0 the unconstrained MPC law is u = -K0 Psi x. As l = m grows it \
                  minimises the same cost as the infinite-horizon discrete LQR, so the gain \
                  converges to dlqr(A, B, Q, R)."
            .into(),
        values,
        thesis: Map::new(),
        figures: vec![fig],
        tables: vec![],
        notes: vec![],
        checks: vec![
            Check::at(
                "|K0 Psi - K_dlqr| / |K_dlqr| as l grows",
                "/relative_difference",
                "decreasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis plots the gain approaching dlqr as l increases (Fig 3-8)",
            ),
            Check::beyond("dlqr gain", "/dlqr_gain", "the thesis shows the gains as plots only"),
        ],
    })
}

/// Fig 3-9: `K0 Psi` against continuous LQR as Ts shrinks with l Ts = 5 s.
///
/// # Errors
/// Controller or Riccati errors.
pub fn fig_3_9() -> Result<Experiment> {
    let cont = pendulum().linear_upright()?;
    let q = nalgebra::DMatrix::identity(4, 4);
    let r = nalgebra::DMatrix::identity(1, 1);
    let lqr = analysis::lqr(&cont.a, &cont.b, &q, &r)?;
    let tss: [f64; 8] = [0.5, 0.25, 0.2, 0.1, 0.05, 0.025, 0.02, 0.01];
    let mut gains = Vec::new();
    for &ts in &tss {
        let l = (5.0 / ts).round() as usize;
        gains.push(pendulum_mpc(ts, l)?.state_feedback());
    }
    let rel: Vec<f64> = gains
        .iter()
        .map(|k| (k - &lqr.k).norm() / lqr.k.norm())
        .collect();
    let names = ["x", "xdot", "theta", "thetadot"];
    let mut fig = Figure::new(
        "fig-3-9",
        "Fig 3-9: K0 Psi against continuous LQR (l Ts = 5 s)",
    )
    .columns(2);
    for (i, n) in names.iter().enumerate() {
        fig = fig.panel(
            Panel::new(format!("Gain on {n}"), "Ts (s)", "gain")
                .line(
                    "MPC K0 Psi",
                    tss.to_vec(),
                    gains.iter().map(|k| k[(0, i)]).collect(),
                )
                .hline(lqr.k[(0, i)], "lqr")
                .log_x(),
        );
    }
    fig = fig.panel(
        Panel::new(
            "Relative difference",
            "Ts (s)",
            "|K0 Psi - K_lqr| / |K_lqr|",
        )
        .line("relative difference", tss.to_vec(), rel.clone())
        .log_x()
        .log_y(),
    );
    let mut values = Map::new();
    values.insert("lqr_gain".into(), nums(lqr.k.as_slice()));
    values.insert("sample_times".into(), nums(&tss));
    values.insert("relative_difference".into(), nums(&rel));
    Ok(Experiment {
        id: "fig-3-9".into(),
        title: "Fig 3-9: MPC gain approaches the continuous LQR gain".into(),
        summary: "With l Ts = 5 s fixed and Ts shrinking, the discrete cost sum approaches \
                  (1/Ts) times the continuous cost integral with the same Q and R, so K0 Psi \
                  approaches lqr(Ac, Bc, Q, R)."
            .into(),
        values,
        thesis: Map::new(),
        figures: vec![fig],
        tables: vec![],
        notes: vec![],
        checks: vec![
            Check::at(
                "|K0 Psi - K_lqr| / |K_lqr| as Ts shrinks",
                "/relative_difference",
                "decreasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis plots the gain approaching lqr as Ts decreases (Fig 3-9)",
            )
            .labels(tss.iter().map(|t| format!("Ts = {t}"))),
            Check::beyond("lqr gain", "/lqr_gain", "the thesis shows the gains as plots only"),
        ],
    })
}

/// Figs 3-10..3-12 (unconstrained part): the discrete controller with ZOH and
/// the same gain applied continuously (no hold) on the nonlinear plant.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_3_10_12() -> Result<Experiment> {
    let ts = 0.1;
    let theta0 = 30.0 / DEG;
    let mut mpc = pendulum_mpc(ts, 40)?;
    let k = mpc.state_feedback();
    let zoh = run_pendulum(&mut mpc, theta0, 10.0)?;
    // Continuous application: u(t) = -K x(t) re-evaluated every 1 ms.
    let h = 1e-3;
    let mut plant = pendulum_plant(&[0.0, 0.0, theta0, 0.0], h)?;
    let mut cont = SimResult::default();
    let steps = (10.0 / h).round() as usize;
    let every = (ts / h).round() as usize;
    for i in 0..=steps {
        let x = plant.state().to_vec();
        let u = -(0..4).map(|j| k[(0, j)] * x[j]).sum::<f64>();
        if i % every == 0 {
            cont.t.push(i as f64 * h);
            cont.x.push(x.clone());
            cont.u.push(vec![u]);
        }
        plant.advance(i as f64 * h, h, &[u])?;
    }
    let (du_inf, inf) = super::constrained::infinite_bounds_difference()?;
    let runs = vec![
        ("discrete, ZOH".to_string(), &zoh),
        ("same gain, continuous".to_string(), &cont),
        ("QP, infinite bounds".to_string(), &inf),
    ];
    let mut fig = Figure::new(
        "fig-3-10-12",
        "Figs 3-10..3-12: ZOH against continuous application",
    );
    for p in pendulum_panels(&runs) {
        fig = fig.panel(p);
    }
    let dtheta = zoh
        .x
        .iter()
        .zip(&cont.x)
        .map(|(a, b)| (a[2] - b[2]).abs() * DEG)
        .fold(0.0, f64::max);
    let mut values = Map::new();
    values.insert(
        "peak_abs_u_zoh_lbf".into(),
        num(peak(&SimResult::column(&zoh.u, 0))),
    );
    values.insert(
        "peak_abs_u_continuous_lbf".into(),
        num(peak(&SimResult::column(&cont.u, 0))),
    );
    values.insert(
        "peak_abs_x_zoh_ft".into(),
        num(peak(&SimResult::column(&zoh.x, 0))),
    );
    values.insert(
        "peak_abs_x_continuous_ft".into(),
        num(peak(&SimResult::column(&cont.x, 0))),
    );
    values.insert("max_theta_difference_deg".into(), num(dtheta));
    values.insert("max_u_difference_infinite_bounds_lbf".into(), num(du_inf));
    Ok(Experiment {
        id: "fig-3-10-12".into(),
        title: "Figs 3-10..3-12: linear MPC on the nonlinear pendulum".into(),
        summary: "The discrete MPC law u = -K0 Psi x with a zero-order hold at Ts = 0.1 s, \
                  against the same gain re-evaluated continuously (every 1 ms), from 30 deg; and the \
                  constrained controller (a QP every step) with infinite bounds, which must give the \
                  unconstrained control to solver tolerance."
            .into(),
        values,
        thesis: Map::from_iter([(
            "max_u_difference_infinite_bounds_lbf".to_string(),
            Value::String(
                "none visible: the constrained and unconstrained discrete responses lie on top of each other; \
                 performance is reduced slightly without the zero-order hold (text, 3.5)"
                    .into(),
            ),
        )]),
        figures: vec![fig],
        tables: vec![],
        notes: vec![],
        checks: vec![
            Check::at(
                "QP with infinite bounds against the gain: max |du| (lbf)",
                "/max_u_difference_infinite_bounds_lbf",
                0.0,
                Tolerance::abs(1e-6),
                "the thesis: the two discrete responses lie on top of each other; 1e-6 lbf is the QP solver's tolerance",
            ),
            Check::derived(
                "peak |x| (ft): ZOH, then continuous",
                nums(&[
                    peak(&SimResult::column(&zoh.x, 0)),
                    peak(&SimResult::column(&cont.x, 0)),
                ]),
                "increasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: performance is reduced slightly without the zero-order hold (3.5.3)",
            )
            .labels(["ZOH", "continuous"]),
        ],
    })
}
