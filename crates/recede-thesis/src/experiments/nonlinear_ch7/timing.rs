//! Chapter 7 timing table - nonlinear MPC step times.

use super::*;

/// Mean and max of a list.
pub(super) fn mean_max(v: &[f64]) -> (f64, f64) {
    let mean = v.iter().sum::<f64>() / v.len().max(1) as f64;
    (mean, v.iter().copied().fold(0.0, f64::max))
}

/// Computation time per control step of the swing-up controller: pulses
/// (n = 20) against a Legendre basis (n = 10), unconstrained and with
/// |x| <= 2 ft, sequential lanes and on the rayon pool.
///
/// # Errors
/// Controller or simulation errors.
pub fn table_7_timing() -> Result<Experiment> {
    let duration = 15.0;
    let mut rows = Vec::new();
    let mut values = Map::new();
    let cases: [(&str, Option<BasisSpec>); 2] = [
        ("pulses", None),
        ("legendre", Some(BasisSpec::new(BasisKind::Legendre, 10))),
    ];
    for (name, basis) in cases {
        for (cname, cons) in [
            ("unconstrained", None),
            ("x_limit_2ft", Some(cart_limits(2.0))),
        ] {
            for (pname, par) in [
                ("sequential", Parallelism::Sequential),
                ("parallel", Parallelism::Parallel),
            ] {
                let r = run_swingup(
                    NonlinearMpcSettings {
                        basis: basis.clone(),
                        constraints: cons.clone(),
                        parallel: par,
                        ..swingup_settings()
                    },
                    duration,
                )?;
                let (mean, max) = mean_max(&r.solve_times());
                let key = format!("{name}_{cname}_{pname}");
                values.insert(format!("{key}_mean_ms"), num(mean * 1e3));
                values.insert(format!("{key}_max_ms"), num(max * 1e3));
                rows.push(vec![
                    name.into(),
                    cname.into(),
                    pname.into(),
                    format!("{:.3}", mean * 1e3),
                    format!("{:.3}", max * 1e3),
                    format!("{:.1}", swingup_settle(&r)),
                ]);
            }
        }
    }
    // Where the pool pays: finer predictions (integrator substeps per
    // sample) make each perturbed trajectory longer.
    let mut par_rows = Vec::new();
    for substeps in [1usize, 10, 40] {
        let mut means = Vec::new();
        for par in [Parallelism::Sequential, Parallelism::Parallel] {
            let r = run_swingup(
                NonlinearMpcSettings {
                    substeps,
                    parallel: par,
                    ..swingup_settings()
                },
                duration,
            )?;
            means.push(mean_max(&r.solve_times()).0);
        }
        let work = 20 * 19 * substeps * 4;
        values.insert(
            format!("pulses_substeps_{substeps}_sequential_mean_ms"),
            num(means[0] * 1e3),
        );
        values.insert(
            format!("pulses_substeps_{substeps}_parallel_mean_ms"),
            num(means[1] * 1e3),
        );
        par_rows.push(vec![
            substeps.to_string(),
            work.to_string(),
            format!("{:.3}", means[0] * 1e3),
            format!("{:.3}", means[1] * 1e3),
            format!("{:.2}", means[0] / means[1]),
        ]);
    }
    // Options beyond the thesis: central differences, small perturbations,
    // Gauss-Newton iterations (unconstrained, sequential).
    let mut opt_rows = Vec::new();
    let options: [(&str, f64, Sensitivity, usize); 5] = [
        ("forward_eps_1", 1.0, Sensitivity::Forward, 1),
        ("central_eps_1", 1.0, Sensitivity::Central, 1),
        ("forward_eps_0.01", 0.01, Sensitivity::Forward, 1),
        ("central_eps_0.01", 0.01, Sensitivity::Central, 1),
        (
            "gauss_newton_3_central_eps_0.01",
            0.01,
            Sensitivity::Central,
            3,
        ),
    ];
    for (name, eps, how, iters) in options {
        let r = run_swingup(
            NonlinearMpcSettings {
                perturbation: eps,
                sensitivity: how,
                iterations: Iterations {
                    max_iterations: iters,
                    ..Iterations::default()
                },
                parallel: Parallelism::Sequential,
                ..swingup_settings()
            },
            duration,
        )?;
        let (mean, max) = mean_max(&r.solve_times());
        let settle = swingup_settle(&r);
        values.insert(format!("option_{name}_settle_s"), num(settle));
        values.insert(format!("option_{name}_mean_ms"), num(mean * 1e3));
        opt_rows.push(vec![
            name.replace('_', " "),
            format!("{settle:.1}"),
            format!("{:.3}", mean * 1e3),
            format!("{:.3}", max * 1e3),
        ]);
    }
    // The headline numbers of the issue: sequential, unconstrained.
    for name in ["pulses", "legendre"] {
        for stat in ["mean", "max"] {
            let v = values[&format!("{name}_unconstrained_sequential_{stat}_ms")].clone();
            values.insert(format!("{name}_{stat}_ms"), v);
        }
    }
    values.insert("threads".into(), json!(rayon::current_num_threads()));
    Ok(Experiment {
        id: "table-7-timing".into(),
        title: "Nonlinear MPC: computation time per control step (pendulum swing-up)".into(),
        summary: format!(
            "Wall time of one control step (nominal and perturbed trajectories, least squares \
             or QP) of the swing-up controller over 15 s (150 steps) on this machine \
             ({} rayon thread(s), shared with other jobs, so maxima are noisy): 20 unit pulses \
             against a Legendre basis of 10 coefficients per input, unconstrained and with \
             |x| <= 2 ft, with the perturbed trajectories on the calling thread and on the \
             rayon pool. The thesis gives no timing for the nonlinear controller (it calls it \
             very computationally intensive and limits l = m to 20).",
            rayon::current_num_threads()
        ),
        values,
        thesis: Map::new(),
        figures: vec![],
        tables: vec![
            Table {
                caption: "Time per control step (ms) and settle time".into(),
                header: [
                    "unknowns",
                    "limits",
                    "lanes",
                    "mean (ms)",
                    "max (ms)",
                    "settle (s)",
                ]
                .map(String::from)
                .to_vec(),
                rows,
            },
            Table {
                caption: format!(
                    "Sequential against rayon lanes, 20 pulses, unconstrained, by prediction \
                     substeps; work = unknowns (l - 1) substeps nx (Parallelism::Auto goes \
                     parallel from {AUTO_PARALLEL_WORK})"
                ),
                header: [
                    "substeps",
                    "work",
                    "sequential (ms)",
                    "parallel (ms)",
                    "speed-up",
                ]
                .map(String::from)
                .to_vec(),
                rows: par_rows,
            },
            Table {
                caption: "Options beyond the thesis (unconstrained, sequential): settle time and \
                          time per step"
                    .into(),
                header: ["sensitivities", "settle (s)", "mean (ms)", "max (ms)"]
                    .map(String::from)
                    .to_vec(),
                rows: opt_rows,
            },
        ],
        notes: vec![],
        checks: vec![
            Check::beyond(
                "mean time per step, 20 pulses (ms)",
                "/pulses_mean_ms",
                "the thesis gives no timing for the nonlinear controller",
            ),
            Check::beyond(
                "mean time per step, Legendre 10 (ms)",
                "/legendre_mean_ms",
                "the thesis gives no timing for the nonlinear controller",
            ),
        ],
    })
}
