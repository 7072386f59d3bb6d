//! Chapter 9: the guided parafoil (Figs 9-4..9-14); the studies with
//! realistic winds (Table 9.1), LIDAR errors and the basis size are in
//! [`super::parafoil_studies`].

use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use recede::integrate::{solve_reference, Integrator, IntegratorKind, ReferenceSettings};
use recede_plants::lidar::LidarSettings;
use recede_plants::parafoil::{Parafoil, ParafoilParams, PSI, X, Y};
use recede_plants::wind::WindProfile;
use recede_sim::parafoil::outputs::{touchdown_figure, track_with_arrows};
use recede_sim::parafoil::study::{
    mean_miss, summarise, LidarSpec, PointsSpec, Study, StudySpec, SummaryRow, WindsSpec,
};
use recede_sim::parafoil::{
    fly, DropSettings, DropStart, GuidanceSpec, NmpcGuidance, NmpcGuidanceSettings,
};
use recede_sim::plot::{Figure, Panel};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

pub(super) const LOOK_AHEADS: [f64; 3] = [100.0, 200.0, 300.0];
pub(super) const THESIS_NO_LIDAR: [f64; 3] = [173.3, 192.6, 211.1];
pub(super) const THESIS_LIDAR: [f64; 3] = [161.6, 125.0, 100.2];
/// The thesis's Vandenberg mean wind speed below 1000 ft (ft/s).
pub(super) const THESIS_MEAN_WIND: f64 = 7.1;

pub(super) fn parafoil() -> Parafoil {
    // The docs/models.md §3 defaults are valid (tested in recede-plants).
    Parafoil::new(ParafoilParams::default()).unwrap_or_else(|_| unreachable!())
}

/// The repository's `data/winds`: `./data/winds` when run from the
/// repository root, else the one next to this crate's sources.
pub fn winds_dir() -> PathBuf {
    let cwd = PathBuf::from("data/winds");
    if cwd.is_dir() {
        cwd
    } else {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/winds")
    }
}

/// Fig 9-4..9-6: Euler, PC4 and RK4 at Ts = 1, 0.5, 0.1 s against the
/// reference solution: 20 s at full deflection in a 10 ft/s head wind.
///
/// # Errors
/// Integrator errors.
pub fn fig_9_4_6() -> Result<Experiment> {
    let p = parafoil();
    let wind = [-10.0, 0.0]; // heading north into a wind from the north
    let x0 = Parafoil::initial_state(0.0, 0.0, 1000.0, 0.0);
    let duration = 20.0;
    let t_ref: Vec<f64> = (0..=200).map(|k| k as f64 * 0.1).collect();
    let reference = solve_reference(
        &p,
        0.0,
        &x0,
        &[1.0],
        &wind,
        &t_ref,
        ReferenceSettings::default(),
    )?;
    let ref_e: Vec<f64> = reference.iter().map(|x| x[Y]).collect();
    let ref_n: Vec<f64> = reference.iter().map(|x| x[X]).collect();
    let end = &reference[reference.len() - 1];
    let mut e = Experiment::new("fig-9-4-6", "Figs 9-4..9-6: prediction integrators for the parafoil")
        .summary(
            "The parafoil model propagated for 20 s with full deflection (u = 1) in a constant \
             10 ft/s head wind (heading north, wind toward south) by Euler, PC4 (RK4 start) and \
             RK4 at Ts = 1, 0.5 and 0.1 s, against an adaptive Dormand-Prince reference \
             (rtol 1e-10; the thesis used ode45). Values: the position error at t = 20 s (ft) \
             and the largest position error over the run, per method and Ts.",
        )
        .thesis(
            "finding",
            json!("Euler goes unstable at Ts = 1 s and needs much smaller steps; PC4 much better; RK4 best at every Ts"),
        );
    let mut rows = Vec::new();
    let mut max_by_method: Vec<Vec<f64>> = Vec::new();
    for (kind, fig_name, title) in [
        (IntegratorKind::Euler, "fig-9-4", "Fig 9-4: Euler's method"),
        (
            IntegratorKind::Pc4,
            "fig-9-5",
            "Fig 9-5: 4th-order predictor-corrector",
        ),
        (
            IntegratorKind::Rk4,
            "fig-9-6",
            "Fig 9-6: 4th-order Runge-Kutta",
        ),
    ] {
        let mut panel = Panel::new(title, "East (ft)", "North (ft)").line(
            "actual",
            ref_e.clone(),
            ref_n.clone(),
        );
        let mut finals = Vec::new();
        let mut maxes = Vec::new();
        for ts in [1.0f64, 0.5, 0.1] {
            let mut integ = kind.build(7);
            let mut x = x0;
            let steps = (duration / ts).round() as usize;
            let (mut es, mut ns) = (vec![x[Y]], vec![x[X]]);
            let mut max_err = 0.0f64;
            for k in 0..steps {
                integ.step(&p, k as f64 * ts, ts, &mut x, &[1.0], &wind)?;
                es.push(x[Y]);
                ns.push(x[X]);
                let r = &reference[((k + 1) as f64 * ts / 0.1).round() as usize];
                let err = (x[X] - r[X]).hypot(x[Y] - r[Y]);
                max_err = if err.is_finite() {
                    max_err.max(err)
                } else {
                    f64::INFINITY
                };
            }
            let fin = (x[X] - end[X]).hypot(x[Y] - end[Y]);
            rows.push(vec![
                kind.to_string(),
                format!("{ts}"),
                format!("{fin:.3e}"),
                format!("{max_err:.3e}"),
                format!("{:.1}", (x[PSI] - end[PSI]).to_degrees()),
            ]);
            finals.push(fin);
            maxes.push(max_err);
            if max_by_method.len() <= k_method(kind) {
                max_by_method.resize(k_method(kind) + 1, Vec::new());
            }
            max_by_method[k_method(kind)].push(max_err);
            panel = panel.dashed(format!("Ts = {ts} s"), es, ns);
        }
        e = e
            .value(format!("{kind}_final_error_ft"), nums(&finals))
            .value(format!("{kind}_max_error_ft"), nums(&maxes))
            .figure(Figure::new(fig_name, title).panel(panel));
    }
    e = e
        .value("ts_s", nums(&[1.0, 0.5, 0.1]))
        .table(Table {
            caption: "Error against the reference".into(),
            header: vec![
                "method".into(),
                "Ts (s)".into(),
                "position error at 20 s (ft)".into(),
                "max position error (ft)".into(),
                "heading error at 20 s (deg)".into(),
            ],
            rows,
        })
        .note(format!(
            "Explicit Euler is unstable on the yaw-rate dynamics when |1 + Ts lambda| > 1 for the fast \
             pole lambda = -2.29 rad/s, i.e. for Ts > 0.87 s, hence the divergence at Ts = 1 s. \
             Reference end point: north {:.1} ft, east {:.1} ft.",
            end[X], end[Y]
        ));
    // RK4 best, PC4 next, Euler worst at every Ts: max errors of [Euler, PC4, RK4] decreasing.
    for (i, ts) in [1.0f64, 0.5, 0.1].iter().enumerate() {
        let at: Vec<f64> = max_by_method
            .iter()
            .map(|m| m.get(i).copied().unwrap_or(f64::NAN))
            .collect();
        e = e.check(
            Check::derived(
                format!("max position error at Ts = {ts} s: Euler, PC4, RK4"),
                nums(&at),
                "decreasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: PC4 much better than Euler, RK4 best at every Ts (9.3)",
            )
            .labels(["Euler", "PC4", "RK4"]),
        );
    }
    Ok(e)
}

/// The row of an integrator in the per-method lists of [`fig_9_4_6`].
fn k_method(kind: IntegratorKind) -> usize {
    match kind {
        IntegratorKind::Euler => 0,
        IntegratorKind::Pc4 => 1,
        IntegratorKind::Rk4 => 2,
        // Not in Figs 9-4..9-6 (the loop runs the thesis's three methods).
        IntegratorKind::ImplicitEuler => 3,
        IntegratorKind::Radau2 => 4,
    }
}

/// Figs 9-7..9-9: the tail-wind drops (3000 ft south, 1000 ft, heading
/// north, north wind 10 and 20 ft/s, L = 200 ft, perfect LIDAR).
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_9_7_9() -> Result<Experiment> {
    let p = parafoil();
    let start = DropStart {
        north: -3000.0,
        east: 0.0,
        altitude: 1000.0,
        heading: 0.0,
    };
    let mut track = Panel::new(
        "Fig 9-7: drop path (arrows: heading every 5 s)",
        "East (ft)",
        "North (ft)",
    )
    .marker(0.0, 0.0, "target");
    let mut yaw = Panel::new("Fig 9-8: yaw angle", "time (s)", "psi (deg)");
    let mut radius = Panel::new("Fig 9-9: radius and its reference", "time (s)", "r (ft)");
    let mut misses = Vec::new();
    let mut rows = Vec::new();
    let slope = p.params().radius_slope();
    for w in [10.0, 20.0] {
        let mut g = NmpcGuidance::new(&p, 200.0, NmpcGuidanceSettings::default())?;
        let r = fly(
            &p,
            &WindProfile::constant(w, 0.0),
            start,
            LidarSettings::perfect(200.0),
            0,
            &mut g,
            DropSettings::default(),
        )?;
        let (x, y) = track_with_arrows(&r.track, 5.0, 60.0);
        track = track.line(format!("tail wind {w} ft/s"), x, y);
        let t: Vec<f64> = r.track.iter().map(|s| s[0]).collect();
        // Unwrapped heading in degrees, as in Fig 9-8.
        let mut psi = Vec::with_capacity(t.len());
        let mut prev = 0.0f64;
        for s in &r.track {
            let mut a = s[3];
            while a - prev > std::f64::consts::PI {
                a -= std::f64::consts::TAU;
            }
            while a - prev < -std::f64::consts::PI {
                a += std::f64::consts::TAU;
            }
            prev = a;
            psi.push(a.to_degrees());
        }
        yaw = yaw.line(format!("tail wind {w} ft/s"), t.clone(), psi);
        let rr: Vec<f64> = r.track.iter().map(|s| s[1].hypot(s[2])).collect();
        radius = radius.line(format!("tail wind {w} ft/s"), t.clone(), rr);
        if w == 10.0 {
            let reference: Vec<f64> = t
                .iter()
                .map(|&ti| slope * (start.altitude - p.params().sink_rate * ti).max(0.0))
                .collect();
            radius = radius.dashed("reference trajectory", t.clone(), reference);
        }
        misses.push(r.miss());
        rows.push(vec![
            format!("{w}"),
            format!("{:.1}", r.miss()),
            format!("{:.1}", r.touchdown.t),
            format!("{:.0}", r.compute_total / r.solves as f64 * 1e6),
            format!("{:.0}", r.compute_max * 1e6),
        ]);
    }
    Ok(Experiment::new("fig-9-7-9", "Figs 9-7..9-9: tail-wind drops")
        .summary(
            "docs/models.md §3 controller (nonlinear MPC, RK4, Ts = 0.5 s, N = 2, l = m = 40 from L = 200 ft, \
             Legendre basis of round(l/2) coefficients, Q = diag(1, 100), R = 100, terminal \
             diag(100, 10000) below L) with a perfect LIDAR; released 3000 ft south of the \
             target at 1000 ft heading north, constant north wind of 10 and 20 ft/s.",
        )
        .value("tail_wind_ftps", nums(&[10.0, 20.0]))
        .value("miss_ft", nums(&misses))
        .thesis(
            "finding",
            json!("with 20 ft/s the parafoil makes a wider turn; the radius plots of both winds are very similar"),
        )
        .figure(Figure::new("fig-9-7-9", "Tail-wind drops").panel(track).panel(yaw).panel(radius))
        .table(Table {
            caption: "Tail-wind drops".into(),
            header: vec![
                "tail wind (ft/s)".into(),
                "miss (ft)".into(),
                "touchdown t (s)".into(),
                "mean solve (us)".into(),
                "max solve (us)".into(),
            ],
            rows,
        })
        .check(
            Check::beyond("miss distance (ft)", "/miss_ft", "the thesis prints no miss for these two drops")
                .labels(["10 ft/s", "20 ft/s"]),
        ))
}

pub(super) fn base_spec(
    name: &str,
    winds: WindsSpec,
    points: PointsSpec,
    lidar: LidarSpec,
) -> StudySpec {
    StudySpec {
        name: Some(name.into()),
        description: None,
        parafoil: ParafoilParams::default(),
        points,
        winds,
        lidar,
        seeds: vec![0],
        guidance: GuidanceSpec::default(),
    }
}

pub(super) fn run_study(
    spec: StudySpec,
) -> Result<(Study, Vec<recede_sim::parafoil::study::DropRecord>, f64)> {
    let study = Study::new(spec, &PathBuf::from("."))?;
    let clock = Instant::now();
    let records = study.run(&|_| {})?;
    Ok((study, records, clock.elapsed().as_secs_f64()))
}

pub(super) fn summary_table(caption: &str, rows: &[SummaryRow]) -> Table {
    Table {
        caption: caption.into(),
        header: [
            "wind",
            "L (ft)",
            "LIDAR",
            "bias (ft/s)",
            "noise (ft/s)",
            "drops",
            "mean miss (ft)",
            "median (ft)",
            "max (ft)",
            "mean solve (us)",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows: rows
            .iter()
            .map(|r| {
                vec![
                    r.wind.clone(),
                    r.look_ahead.to_string(),
                    if r.lidar { "yes" } else { "no" }.into(),
                    r.bias_std.to_string(),
                    r.noise_std.to_string(),
                    r.drops.to_string(),
                    format!("{:.1}", r.mean_miss),
                    format!("{:.1}", r.median_miss),
                    format!("{:.1}", r.max_miss),
                    format!("{:.0}", r.mean_compute * 1e6),
                ]
            })
            .collect(),
    }
}

/// Figs 9-11..9-14: the constant-wind drop-point sweep: 32 drop points,
/// winds 0..25 ft/s, L = 100, 200, 300 ft, with and without LIDAR.
///
/// # Errors
/// Controller or simulation errors.
pub fn fig_9_11_14() -> Result<Experiment> {
    let speeds = [0.0, 5.0, 10.0, 15.0, 20.0, 25.0];
    let spec = base_spec(
        "fig-9-11-14",
        WindsSpec {
            constant_speeds: speeds.to_vec(),
            ..WindsSpec::default()
        },
        PointsSpec::default(),
        LidarSpec::default(),
    );
    let (study, records, wall) = run_study(spec)?;
    let rows = summarise(&study, &records);
    let mut e = Experiment::new("fig-9-11-14", "Figs 9-11..9-14: constant-wind drop-point sweep").summary(format!(
        "32 drop points on circles of r0, 0.75 r0, 0.5 r0, 0.25 r0 (r0 = 0.75 (h0/v0) 1000 ft = 3550 ft) \
         centred upwind at -W t_f, heading toward the centre, released at 1000 ft; constant north \
         winds of 0, 5, 10, 15, 20, 25 ft/s; L = 100, 200, 300 ft with a perfect LIDAR and without \
         (zero wind in the predictor); docs/models.md §3 controller. {} drops in {wall:.1} s wall time. \
         Values: mean miss (ft) per wind speed for each L and LIDAR setting.",
        records.len()
    ));
    let mut no = Panel::new(
        "Fig 9-13: without LIDAR",
        "constant wind speed (ft/s)",
        "mean miss (ft)",
    );
    let mut yes = Panel::new(
        "Fig 9-14: with LIDAR",
        "constant wind speed (ft/s)",
        "mean miss (ft)",
    );
    let mut means: Vec<(f64, bool, Vec<f64>)> = Vec::new();
    for la in LOOK_AHEADS {
        for lidar in [false, true] {
            let m: Vec<f64> = speeds
                .iter()
                .map(|s| mean_miss(&rows, &format!("const {s} ft/s"), la, lidar))
                .collect();
            let key = format!("{}_L{la}", if lidar { "lidar" } else { "no_lidar" });
            means.push((la, lidar, m.clone()));
            e = e.value(key, nums(&m));
            let label = format!("{la} ft {}", if lidar { "LIDAR" } else { "no LIDAR" });
            if lidar {
                yes = yes.line(label, speeds.to_vec(), m);
            } else {
                no = no.line(label, speeds.to_vec(), m);
            }
        }
    }
    let scatter = touchdown_figure(
        "fig-9-11-12",
        "Figs 9-11, 9-12: touchdown points in a 10 ft/s constant wind",
        &study,
        &records,
        "const 10 ft/s",
    );
    Ok(e
        .value("wind_speeds_ftps", nums(&speeds))
        .value("wall_time_s", num(wall))
        .thesis(
            "finding",
            json!("without LIDAR a longer look-ahead is worse (300 ft worst); with LIDAR the look-ahead matters less, 300 ft slightly better than 200 ft, and LIDAR helps most above 15 ft/s"),
        )
        .figure(scatter)
        .figure(Figure::new("fig-9-13-14", "Figs 9-13, 9-14: mean miss against constant wind speed").panel(no).panel(yes))
        .table(summary_table("Mean miss by wind, look-ahead and LIDAR", &rows))
        .note("The thesis prints Figs 9-13 and 9-14 as plots only (the OCR keeps no readable values), so the comparison is with the stated findings.")
        .check(
            Check::derived(
                "mean miss over the winds without LIDAR (ft), by L",
                nums(&over_winds(&means, false, |_| true)),
                "increasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: without LIDAR a longer look-ahead is worse, 300 ft the \
                 worst (Fig 9-13)",
            )
            .labels(LOOK_AHEADS.iter().map(|l| format!("L = {l} ft"))),
        )
        .check(
            Check::derived(
                "mean miss over the winds with LIDAR (ft), L = 200 then 300 ft",
                nums(&over_winds(&means, true, |_| true)[1..]),
                "decreasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: with LIDAR 300 ft is slightly better than 200 ft (Fig 9-14)",
            )
            .labels(["L = 200 ft", "L = 300 ft"]),
        )
        .check(
            Check::derived(
                "LIDAR advantage (ft, mean over L): winds up to 15 ft/s, then above",
                {
                    let gain = |keep: fn(usize) -> bool| {
                        let no = over_winds(&means, false, keep);
                        let yes = over_winds(&means, true, keep);
                        no.iter().zip(&yes).map(|(a, b)| a - b).sum::<f64>() / no.len().max(1) as f64
                    };
                    nums(&[gain(|i| i <= 3), gain(|i| i > 3)])
                },
                "increasing",
                Tolerance::Trend,
                "qualitative: trend only; the thesis: LIDAR helps most above 15 ft/s (9.4)",
            )
            .labels(["<= 15 ft/s", "> 15 ft/s"]),
        ))
}

/// The mean over the wind speeds `keep(i)` of the mean misses of every L
/// with (`lidar`) or without LIDAR, in the order of [`LOOK_AHEADS`].
fn over_winds(means: &[(f64, bool, Vec<f64>)], lidar: bool, keep: fn(usize) -> bool) -> Vec<f64> {
    means
        .iter()
        .filter(|(_, l, _)| *l == lidar)
        .map(|(_, _, m)| {
            let v: Vec<f64> = m
                .iter()
                .enumerate()
                .filter(|(i, _)| keep(*i))
                .map(|(_, x)| *x)
                .collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        })
        .collect()
}
