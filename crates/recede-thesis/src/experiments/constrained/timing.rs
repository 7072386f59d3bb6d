//! Table 4.3 and Figure 4-1 - QP solve times against the thesis's quadprog and SQOPT.

use super::*;

/// Sizes of U in Table 4.3 (the thesis stops at 40).
pub const TABLE_4_3_SIZES: [usize; 5] = [10, 20, 40, 80, 160];
/// Thesis Table 4.3, quadprog mean and max (s), for sizes 10, 20, 40.
pub(super) const QUADPROG: [(f64, f64); 3] = [(0.013, 0.047), (0.030, 0.234), (0.262, 2.773)];
/// Thesis Table 4.3, SQOPT mean and max (s).
pub(super) const SQOPT: [(f64, f64); 3] = [(0.004, 0.016), (0.014, 0.047), (0.051, 0.311)];

/// One row of the timing study.
#[derive(Debug, Clone)]
pub(super) struct TimingRow {
    pub(super) backend: Backend,
    pub(super) prestabilized: bool,
    pub(super) size: usize,
    /// Mean and max control-step time (s), QP failures, max violation (ft);
    /// or the reason the controller could not be built.
    pub(super) outcome: std::result::Result<(f64, f64, usize, f64), String>,
}

#[derive(Debug, Clone)]
pub(super) struct TimingStudy {
    pub(super) rows: Vec<TimingRow>,
    /// (l, cond H plain, cond H pre-stabilised).
    pub(super) cond: Vec<(usize, f64, f64)>,
    pub(super) limit: f64,
}

pub(super) fn horizon_for(size: usize) -> usize {
    size.max(40)
}

pub(super) fn timing_study() -> Result<&'static TimingStudy> {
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

pub(super) fn label(b: Backend, pre: bool) -> String {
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
