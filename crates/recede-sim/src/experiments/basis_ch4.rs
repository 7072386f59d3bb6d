//! Chapter 4: basis functions for the control history (Tables 4.1-4.3).
//!
//! - `table-4.1`, `table-4.2`: the cost ratio `J(Phi_b c*) / J(U*)` of
//!   (4.35-4.37) for each family at n/m = 75, 50, 25 %, m = 20 and 40.
//! - `table-4.3-basis`: solve time of the constrained pendulum with a
//!   Legendre basis of n coefficients against plain pulses, beside the cost.

use super::common::*;
use crate::error::Result;
use crate::plot::{Figure, Panel};
use crate::report::{num, nums, Experiment, Table};
use crate::sim::SimResult;
use nalgebra::DMatrix;
use recede::basis::{cost_ratio_stats, BasisKind, BasisSpec, CostRatioExperiment, RatioStats};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::Controller;
use serde_json::{json, Map};

/// The families in the order of the thesis tables, with their value keys.
const FAMILIES: [(BasisKind, &str); 5] = [
    (BasisKind::Legendre, "legendre"),
    (BasisKind::Chebyshev, "chebyshev"),
    (BasisKind::Laguerre, "laguerre"),
    (BasisKind::Hermite, "hermite"),
    (BasisKind::Fourier, "fourier"),
];

/// n/m of the three table columns.
const FRACTIONS: [f64; 3] = [0.75, 0.5, 0.25];

/// Draws of the thesis (and of our table entries).
const DRAWS: usize = 500;

/// Draws of the reference mean the 500-draw figure estimates.
const BIG_DRAWS: usize = 100_000;

/// Table 4.1 (m = 20), rows in [`FAMILIES`] order.
const THESIS_4_1: [[f64; 3]; 5] = [
    [1.084, 1.199, 1.388],
    [1.083, 1.205, 1.389],
    [1.085, 1.203, 1.386],
    [1.086, 1.204, 1.385],
    [1.104, 1.232, 1.467],
];

/// Table 4.2 (m = 40).
const THESIS_4_2: [[f64; 3]; 5] = [
    [1.092, 1.219, 1.406],
    [1.090, 1.217, 1.413],
    [1.093, 1.218, 1.408],
    [1.093, 1.219, 1.410],
    [1.134, 1.231, 1.435],
];

/// Table 4.1: the cost ratio at m = 20.
///
/// # Errors
/// Basis construction errors (none for these sizes).
pub fn table_4_1() -> Result<Experiment> {
    ratio_table(
        "table-4.1",
        "Table 4.1: cost ratio J_c*/J_U* for varying n, m = 20",
        20,
        &THESIS_4_1,
    )
}

/// Table 4.2: the cost ratio at m = 40.
///
/// # Errors
/// Basis construction errors (none for these sizes).
pub fn table_4_2() -> Result<Experiment> {
    ratio_table(
        "table-4.2",
        "Table 4.2: cost ratio J_c*/J_U* for varying n, m = 40",
        40,
        &THESIS_4_2,
    )
}

/// One family at one fraction: 500 draws (seed 0), 100,000 draws (seed 1)
/// and the raw D.3 columns (500 draws, seed 0).
struct Cell {
    small: RatioStats,
    big: RatioStats,
    raw: RatioStats,
}

fn cell(kind: &BasisKind, m: usize, fraction: f64) -> Result<Cell> {
    let exp = CostRatioExperiment {
        kind: kind.clone(),
        m,
        fraction,
        draws: DRAWS,
        seed: 0,
        orthonormalize: true,
    };
    Ok(Cell {
        small: exp.stats()?,
        big: CostRatioExperiment {
            draws: BIG_DRAWS,
            seed: 1,
            ..exp.clone()
        }
        .stats()?,
        raw: CostRatioExperiment {
            orthonormalize: false,
            ..exp
        }
        .stats()?,
    })
}

/// Fourier columns `1, sin x, cos x, sin 2x, ...` on the open grid
/// `x_i = -pi + 2 pi i / m` (no repeated end point): a diagnostic variant.
fn fourier_open_grid(m: usize, n: usize) -> DMatrix<f64> {
    let pi = std::f64::consts::PI;
    DMatrix::from_fn(m, n, |i, c| {
        let k = c + 1;
        let x = -pi + 2.0 * pi * i as f64 / m as f64;
        if k % 2 == 0 {
            (k as f64 * x / 2.0).sin()
        } else {
            ((k - 1) as f64 * x / 2.0).cos()
        }
    })
}

fn ratio_table(id: &str, title: &str, m: usize, thesis_rows: &[[f64; 3]; 5]) -> Result<Experiment> {
    let counts: Vec<usize> = FRACTIONS
        .iter()
        .map(|f| (f * m as f64).round() as usize)
        .collect();
    let mut values = Map::new();
    let mut thesis = Map::new();
    let mut rows = Vec::new();
    let mut worst_poly_z = 0.0f64;
    // Per column (n/m), the z of the four thesis polynomial entries.
    let mut poly_z: Vec<Vec<f64>> = vec![Vec::new(); FRACTIONS.len()];
    let mut fourier_z = Vec::new();
    let mut fig_panel = Panel::new(
        format!("Cost ratio, m = {m} (lines: 100,000-draw means; markers: thesis)"),
        "n / m",
        "J(Phi c*) / J(U*)",
    );
    let xs: Vec<f64> = FRACTIONS.to_vec();
    let mut raw_hermite = Vec::new();
    for ((kind, key), want) in FAMILIES.iter().zip(thesis_rows) {
        let cells: Vec<Cell> = FRACTIONS
            .iter()
            .map(|&f| cell(kind, m, f))
            .collect::<Result<_>>()?;
        let small: Vec<f64> = cells.iter().map(|c| c.small.mean).collect();
        let big: Vec<f64> = cells.iter().map(|c| c.big.mean).collect();
        let se: Vec<f64> = cells.iter().map(|c| c.big.standard_error(DRAWS)).collect();
        let raw: Vec<f64> = cells.iter().map(|c| c.raw.mean).collect();
        values.insert((*key).into(), nums(&small));
        values.insert(format!("{key}_100000_draws"), nums(&big));
        values.insert(format!("{key}_std_error_500"), nums(&se));
        values.insert(format!("{key}_raw_columns"), nums(&raw));
        thesis.insert((*key).into(), nums(want));
        if *kind == BasisKind::Hermite {
            raw_hermite = raw.clone();
        }
        for (j, c) in cells.iter().enumerate() {
            let z = (want[j] - c.big.mean) / se[j];
            if kind.is_polynomial() {
                worst_poly_z = worst_poly_z.max(z.abs());
                poly_z[j].push(z);
            } else {
                fourier_z.push(z);
            }
            rows.push(vec![
                key.to_string(),
                format!("{} ({:.0} %)", counts[j], FRACTIONS[j] * 100.0),
                format!("{:.4}", c.small.mean),
                format!("{:.4}", c.big.mean),
                format!("{:.4}", se[j]),
                format!("{:.3}", want[j]),
                format!("{z:+.1}"),
                format!("{:.4}", c.raw.mean),
            ]);
        }
        // The four polynomial lines coincide; draw Legendre for them all.
        if *kind == BasisKind::Legendre {
            fig_panel = fig_panel.line("polynomials (any family)", xs.clone(), big.clone());
        } else if *kind == BasisKind::Fourier {
            fig_panel = fig_panel.line("Fourier (D.3 closed grid)", xs.clone(), big.clone());
        }
        fig_panel = fig_panel.points(format!("thesis {key}"), xs.clone(), want.to_vec());
    }
    let open: Vec<f64> = counts
        .iter()
        .map(|&n| cost_ratio_stats(&fourier_open_grid(m, n), BIG_DRAWS, 1).map(|s| s.mean))
        .collect::<recede::Result<_>>()?;
    values.insert("fourier_open_grid_100000_draws".into(), nums(&open));
    fig_panel = fig_panel.dashed("Fourier, open grid (diagnostic)", xs.clone(), open.clone());
    values.insert("n".into(), json!(counts));
    values.insert("draws".into(), json!(DRAWS));
    values.insert("worst_polynomial_z".into(), num(worst_poly_z));
    thesis.insert("n".into(), json!(counts));
    thesis.insert("draws".into(), json!(DRAWS));

    let fourier_line = |v: &[f64]| {
        v.iter()
            .map(|r| format!("{r:.3}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let notes = vec![
        format!(
            "Polynomial families: orthonormalised (Arnoldi QR of each block), all four span the \
             polynomials of degree < n on m equispaced points, so on the same draws they give the \
             same ratio to round-off, and the thesis's small differences between them can only be \
             the noise of separate 500-draw sets (or round-off of its raw columns). The thesis \
             entries against our 100,000-draw mean, in standard errors of a 500-draw mean \
             (z, standard error = 100,000-draw standard deviation / sqrt(500)): {}. Entries with |z| < 3 \
             are what a 500-draw mean of our ratio gives; {} of the 12 have |z| > 3, \
             more than the draw noise (the thesis lower in {} of them). A ratio of mean costs instead of the mean of ratios does not close that gap (checked during \
             development); we have no explanation for it.",
            FRACTIONS
                .iter()
                .zip(&poly_z)
                .map(|(f, z)| {
                    let lo = z.iter().copied().fold(f64::INFINITY, f64::min);
                    let hi = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                    format!("n/m = {:.0} %: z from {lo:+.1} to {hi:+.1}", f * 100.0)
                })
                .collect::<Vec<_>>()
                .join("; "),
            poly_z.iter().flatten().filter(|z| z.abs() > 3.0).count(),
            poly_z.iter().flatten().filter(|&&z| z < -3.0).count()
        ),
        format!(
            "Fourier: not reproduced. With the columns and closed grid of D.3 (x from -pi to pi, both \
             ends included) the 100,000-draw means are {}; the thesis prints {}, which is {} standard \
             errors of a 500-draw mean away. On the closed grid the first and last points coincide \
             modulo 2 pi, so every Fourier column has u(0) = u(m-1): the basis forces a periodic control \
             history, which costs extra. On the open grid x_i = -pi + 2 pi i/m the means are {} \
             (diagnostic only). Of the variants we tried (closed and open grids on [-pi, pi], (0, 2 pi], \
             [0, pi], half frequencies, cosines before sines) none gives the thesis Fourier values \
             at all three n; the thesis code for the tables is not printed (D.3 only builds the \
             matrix), so the table entries use the D.3 construction.",
            fourier_line(&values_of(&values, "fourier_100000_draws")),
            fourier_line(&thesis_rows[4]),
            fourier_z.iter().map(|z| format!("{z:+.0}")).collect::<Vec<_>>().join(" / "),
            fourier_line(&open),
        ),
        format!(
            "Raw D.3 columns (not orthonormalised) in a pseudoinverse with MATLAB's default tolerance \
             give the same ratios for Legendre, Chebyshev, Laguerre and Fourier, but Hermite on \
             [-25, 25] is numerically rank-deficient: {} instead of about {:.3}. The thesis's Hermite \
             values are in line with the other polynomials, so it did not lose that rank; recede \
             orthonormalises each block (SPEC 4), which leaves the column space unchanged.",
            fourier_line(&raw_hermite),
            values_of(&values, "legendre")[0],
        ),
        format!(
            "E ~ U[0, 1]^m from ChaCha8: seed 0 for the {DRAWS}-draw table entries, seed 1 for the \
             {BIG_DRAWS}-draw means. Theta = lower-triangular ones, Lambda = I, Q = R = I (4.37)."
        ),
    ];
    Ok(Experiment {
        id: id.into(),
        title: title.into(),
        summary: format!(
            "Ratio of the optimal unconstrained cost with the control history restricted to n basis \
             vectors to the full optimum (4.35-4.37), m = {m}, n = {counts:?}. The values under the \
             family keys are {DRAWS}-draw means as in the thesis; the table also gives the \
             {BIG_DRAWS}-draw mean they estimate and its standard error at {DRAWS} draws, and z = \
             (thesis - mean) / standard error."
        ),
        values,
        thesis,
        figures: vec![Figure::new(format!("{id}-ratio"), title).panel(fig_panel)],
        tables: vec![Table {
            caption: format!("Cost ratio, m = {m}"),
            header: [
                "family",
                "n (n/m)",
                "500 draws",
                "100,000 draws",
                "std. error (500)",
                "thesis",
                "z",
                "raw D.3 columns (500)",
            ]
            .map(String::from)
            .to_vec(),
            rows,
        }],
        notes,
    })
}

fn values_of(values: &Map<String, serde_json::Value>, key: &str) -> Vec<f64> {
    values
        .get(key)
        .and_then(|v| v.as_array())
        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
        .unwrap_or_default()
}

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

/// The constrained pendulum controller of SPEC 7 (Ts = 0.1, l = m = 40,
/// Q = I4, R = 1, |x| <= 6 ft, softened if infeasible) with `n` Legendre
/// coefficients (`n = 40`: no basis).
fn constrained_pendulum(n: usize) -> Result<LinearMpc> {
    let inf = f64::INFINITY;
    let mut s = LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0]));
    s.constraints = Some(Constraints {
        y_min: vec![-X_LIMIT, -inf, -inf, -inf],
        y_max: vec![X_LIMIT, inf, inf, inf],
        soft_outputs: Some(SoftPenalty::default()),
        ..Default::default()
    });
    if n < 40 {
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

fn timed_run(n: usize, theta0: f64, duration: f64) -> Result<TimedRun> {
    let mut best: Vec<f64> = Vec::new();
    let mut result = SimResult::default();
    for rep in 0..REPEATS {
        let mut mpc = constrained_pendulum(n)?;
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
    let mut mpc = constrained_pendulum(n)?;
    let out = mpc.control(0.0, &[0.0, 0.0, theta0, 0.0], &[0.0; 4], &[])?;
    let first_cost = out.predicted.iter().chain(out.plan).map(|v| v * v).sum();
    let iters = &result.iterations;
    let iterations = iters.iter().sum::<usize>() as f64 / best.len().max(1) as f64;
    Ok(TimedRun {
        result,
        step_time: best,
        first_cost,
        iterations,
    })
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
        .map(|&n| timed_run(n, theta0, duration))
        .collect::<Result<_>>()?;
    let plain = &runs[0];
    let j0 = run_cost(&plain.result);
    let mut values = Map::new();
    let col = |f: &dyn Fn(&TimedRun) -> f64| -> Vec<f64> { runs.iter().map(f).collect() };
    let mean_t = col(&|r| mean(&r.step_time));
    let max_t = col(&|r| r.step_time.iter().copied().fold(0.0, f64::max));
    let cost_ratio = col(&|r| run_cost(&r.result) / j0);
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
    values.insert("first_step_cost_ratio".into(), nums(&first_ratio));
    values.insert("mean_qp_iterations".into(), nums(&iters));
    values.insert("peak_abs_x_ft".into(), nums(&peak_x));
    values.insert("unsolved_steps".into(), nums(&failures));
    values.insert("max_relaxation_ft".into(), nums(&relax));
    values.insert("peak_abs_theta_after_2s_rad".into(), nums(&late_theta));
    values.insert("upright".into(), json!(upright));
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
    let rows = runs
        .iter()
        .zip(&SIZES)
        .enumerate()
        .map(|(i, (r, &n))| {
            vec![
                if n == 40 {
                    "40 (pulses)".into()
                } else {
                    format!("{n} (Legendre)")
                },
                format!("{:.3}", mean_t[i] * 1e3),
                format!("{:.3}", max_t[i] * 1e3),
                format!("{:.1}", iters[i]),
                format!("{:.4}", first_ratio[i]),
                format!("{:.4}", cost_ratio[i]),
                format!("{:.2}", peak_x[i]),
                format!("{}", r.result.failures),
                if upright[i] {
                    "yes".into()
                } else {
                    "no (fell)".into()
                },
            ]
        })
        .collect();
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
            "Constrained linear MPC of the nonlinear pendulum (SPEC 7: Ts = 0.1 s, l = m = 40, Q = I4, \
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
                         this is the basis, not the solver. The closed-loop cost ratio of such a run \
                         is not a measure of quality; the first-step ratio is the cost increase the \
                         thesis means.",
                        fell.join(", ")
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
             The thesis does not state how its sizes 10 and 20 were obtained; we read Section 4.4 as a \
             basis of n coefficients at the same horizon (l = m = 40), as the issue asks."
                .into(),
            "The measured time includes the matrix-vector products that form the QP's linear term and \
             bounds (O(n l ny) per step), so it falls more slowly than the QP alone as n shrinks."
                .into(),
        ],
    })
}
