//! Chapter 4: basis functions for the control history (Tables 4.1, 4.2).
//!
//! - `table-4.1`, `table-4.2`: the cost ratio `J(Phi_b c*) / J(U*)` of
//!   (4.35-4.37) for each family at n/m = 75, 50, 25 %, m = 20 and 40.
//! - `table-4.3-basis` is in [`super::basis_timing`].

use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use nalgebra::DMatrix;
use recede::basis::{cost_ratio_stats, BasisKind, CostRatioExperiment, RatioStats};
use recede_sim::plot::{Figure, Panel};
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
    let mut checks = Vec::new();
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
        let tol = 3.0 * se.iter().copied().fold(0.0, f64::max) + 5e-4;
        checks.push(
            Check::at(
                format!("{key}: J_c*/J_U*"),
                format!("/{key}_100000_draws"),
                nums(want),
                Tolerance::abs(tol),
                format!(
                    "Monte Carlo standard error: the thesis entries are {DRAWS}-draw means; 3 standard \
                     errors of such a mean (the largest over n) plus 5e-4 for the OCR's three decimals; \
                     ours is the {BIG_DRAWS}-draw mean"
                ),
            )
            .labels(counts.iter().map(|n| format!("n = {n}"))),
        );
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
             orthonormalises each block (thesis Chapter 4), which leaves the column space unchanged.",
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
        checks,
    })
}

fn values_of(values: &Map<String, serde_json::Value>, key: &str) -> Vec<f64> {
    values
        .get(key)
        .and_then(|v| v.as_array())
        .map(|a| a.iter().map(|x| x.as_f64().unwrap_or(f64::NAN)).collect())
        .unwrap_or_default()
}
