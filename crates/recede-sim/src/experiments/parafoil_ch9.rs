//! Chapter 9: the guided parafoil (Figs 9-4..9-16, Table 9.1) and the LIDAR
//! error study of 10.1.

use crate::error::Result;
use crate::parafoil::outputs::{touchdown_figure, track_with_arrows};
use crate::parafoil::study::{
    mean_miss, summarise, Center, InitialHeading, LidarSpec, Pairing, PointsSpec, Study, StudySpec,
    SummaryRow, WindsSpec,
};
use crate::parafoil::{
    fly, DropSettings, DropStart, GuidanceSpec, NmpcGuidance, NmpcGuidanceSettings,
};
use crate::plot::{Figure, Panel};
use crate::report::{num, nums, Experiment, Table};
use recede::integrate::{solve_reference, Integrator, IntegratorKind, ReferenceSettings};
use recede_plants::lidar::LidarSettings;
use recede_plants::parafoil::{Parafoil, ParafoilParams, PSI, X, Y};
use recede_plants::wind::synthetic::SyntheticWind;
use recede_plants::wind::WindProfile;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

const LOOK_AHEADS: [f64; 3] = [100.0, 200.0, 300.0];
const THESIS_NO_LIDAR: [f64; 3] = [173.3, 192.6, 211.1];
const THESIS_LIDAR: [f64; 3] = [161.6, 125.0, 100.2];
/// The thesis's Vandenberg mean wind speed below 1000 ft (ft/s).
const THESIS_MEAN_WIND: f64 = 7.1;

fn parafoil() -> Parafoil {
    // The SPEC 9 defaults are valid (tested in recede-plants).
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
            panel = panel.dashed(format!("Ts = {ts} s"), es, ns);
        }
        e = e
            .value(format!("{kind}_final_error_ft"), nums(&finals))
            .value(format!("{kind}_max_error_ft"), nums(&maxes))
            .figure(Figure::new(fig_name, title).panel(panel));
    }
    Ok(e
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
        )))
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
            "SPEC 9 controller (nonlinear MPC, RK4, Ts = 0.5 s, N = 2, l = m = 40 from L = 200 ft, \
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
        }))
}

fn base_spec(name: &str, winds: WindsSpec, points: PointsSpec, lidar: LidarSpec) -> StudySpec {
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

fn run_study(spec: StudySpec) -> Result<(Study, Vec<crate::parafoil::study::DropRecord>, f64)> {
    let study = Study::new(spec, &PathBuf::from("."))?;
    let clock = Instant::now();
    let records = study.run(&|_| {})?;
    Ok((study, records, clock.elapsed().as_secs_f64()))
}

fn summary_table(caption: &str, rows: &[SummaryRow]) -> Table {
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
         (zero wind in the predictor); SPEC 9 controller. {} drops in {wall:.1} s wall time. \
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
    for la in LOOK_AHEADS {
        for lidar in [false, true] {
            let m: Vec<f64> = speeds
                .iter()
                .map(|s| mean_miss(&rows, &format!("const {s} ft/s"), la, lidar))
                .collect();
            let key = format!("{}_L{la}", if lidar { "lidar" } else { "no_lidar" });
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
        .note("The thesis prints Figs 9-13 and 9-14 as plots only (the OCR keeps no readable values), so the comparison is with the stated findings."))
}

fn realistic_spec(name: &str, winds: WindsSpec) -> StudySpec {
    base_spec(
        name,
        WindsSpec {
            pairing: Pairing::PerPoint,
            ..winds
        },
        PointsSpec {
            center: Center::Target,
            heading: InitialHeading::Target,
            ..PointsSpec::default()
        },
        LidarSpec::default(),
    )
}

/// Table 9.1 (Figs 9-15, 9-16): realistic winds, one profile per drop
/// point, circles on the target, mean miss for L = 100, 200, 300 ft without
/// and with LIDAR; measured profiles as they are, scaled to the thesis
/// mean of 7.1 ft/s, and synthetic profiles.
///
/// # Errors
/// Wind-file, controller or simulation errors.
pub fn table_9_1() -> Result<Experiment> {
    let dir = winds_dir();
    let sets = [
        (
            "measured",
            WindsSpec {
                files: vec![dir.clone()],
                ..WindsSpec::default()
            },
            "",
        ),
        (
            "scaled",
            WindsSpec {
                files: vec![dir.clone()],
                scale_to_mean: Some(THESIS_MEAN_WIND),
                ..WindsSpec::default()
            },
            "_scaled",
        ),
        (
            "synthetic",
            WindsSpec {
                synthetic: 32,
                synthetic_seed: 1,
                synthetic_settings: SyntheticWind::default(),
                ..WindsSpec::default()
            },
            "_synthetic",
        ),
    ];
    let mut e = Experiment::new("table-9.1", "Table 9.1: mean miss in realistic winds");
    let mut rows_all = Vec::new();
    let mut walls = Vec::new();
    let mut assignment = None;
    for (label, winds, suffix) in sets {
        let (study, records, wall) =
            run_study(realistic_spec(&format!("table-9.1-{label}"), winds))?;
        walls.push(wall);
        let rows = summarise(&study, &records);
        let group = study.winds[0].group.clone();
        let no: Vec<f64> = LOOK_AHEADS
            .iter()
            .map(|&l| mean_miss(&rows, &group, l, false))
            .collect();
        let yes: Vec<f64> = LOOK_AHEADS
            .iter()
            .map(|&l| mean_miss(&rows, &group, l, true))
            .collect();
        e = e
            .value(format!("no_lidar{suffix}"), nums(&no))
            .value(format!("lidar{suffix}"), nums(&yes));
        if suffix != "_synthetic" {
            e = e
                .thesis(format!("no_lidar{suffix}"), nums(&THESIS_NO_LIDAR))
                .thesis(format!("lidar{suffix}"), nums(&THESIS_LIDAR));
        }
        let means: Vec<f64> = study.winds.iter().map(|w| w.mean_speed).collect();
        let mean = means.iter().sum::<f64>() / means.len() as f64;
        let sd =
            (means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / means.len() as f64).sqrt();
        e = e.value(format!("wind_mean_ftps{suffix}"), nums(&[mean, sd]));
        e = e.figure(touchdown_figure(
            &format!("table-9-1-touchdown-{label}"),
            &format!("Figs 9-15, 9-16 ({label} winds): touchdown points"),
            &study,
            &records,
            &group,
        ));
        rows_all.extend(rows);
        if assignment.is_none() {
            let mut seen = Vec::new();
            let mut rows = Vec::new();
            for r in &records {
                if seen.contains(&r.case.point) {
                    continue;
                }
                seen.push(r.case.point);
                let w = &study.winds[r.case.wind];
                rows.push(vec![
                    r.case.point.to_string(),
                    format!("{:.0}", r.case.start.north),
                    format!("{:.0}", r.case.start.east),
                    w.label.clone(),
                    format!("{:.1}", w.mean_speed),
                ]);
            }
            assignment = Some(Table {
                caption:
                    "Which measured profile went to which drop point (the same in the scaled set)"
                        .into(),
                header: vec![
                    "drop point".into(),
                    "north (ft)".into(),
                    "east (ft)".into(),
                    "profile".into(),
                    "mean speed 0-1000 ft (ft/s)".into(),
                ],
                rows,
            });
        }
    }
    let total: f64 = walls.iter().sum();
    e = e
        .summary(format!(
            "32 drop points on the four circles centred on the target, heading toward the target, \
             released at 1000 ft; one wind profile per drop point (the 20 measured ARM radiosonde \
             profiles of data/winds, assigned in sorted order and cycled: drop point i gets profile \
             i mod 20); L = 100, 200, 300 ft with a perfect LIDAR and without; SPEC 9 controller. \
             Three wind sets: the measured profiles as they are (mean speed over 0-1000 ft 18 ft/s, \
             windier than the thesis's Vandenberg 7.1 ft/s), the same profiles each scaled to 7.1 ft/s \
             (keys *_scaled), and 32 synthetic profiles (log law, log-normal speed with the thesis's \
             7.1/8.3 ft/s statistics, veer, Dryden; keys *_synthetic). Each set is 192 drops; wall \
             times {:.1} / {:.1} / {:.1} s (total {total:.1} s) on this machine.",
            walls[0], walls[1], walls[2]
        ))
        .value("wall_time_s", nums(&walls))
        .value("look_ahead_ft", nums(&LOOK_AHEADS))
        .thesis("look_ahead_ft", nums(&LOOK_AHEADS))
        .table(summary_table("Mean miss by wind set, look-ahead and LIDAR", &rows_all));
    if let Some(t) = assignment {
        e = e.table(t);
    }
    Ok(e.note(
        "The thesis's Vandenberg AFB Jimsphere profiles are not public; the measured profiles are ARM \
         radiosondes (Darwin, Oklahoma, Alabama; see data/winds/SOURCES.md). Only 20 profiles exist for \
         32 drop points, so 12 profiles are used twice (at different drop points).",
    ))
}

/// Beyond the thesis (10.1): mean miss against LIDAR bias and noise level
/// (realistic winds scaled to 7.1 ft/s, L = 200 ft, two seeds).
///
/// # Errors
/// Wind-file, controller or simulation errors.
pub fn lidar_errors() -> Result<Experiment> {
    let levels = [0.0, 1.0, 2.0, 4.0, 8.0];
    let dir = winds_dir();
    let mk = |bias: Vec<f64>, noise: Vec<f64>, enabled: Vec<bool>| {
        let mut s = realistic_spec(
            "lidar-errors",
            WindsSpec {
                files: vec![dir.clone()],
                scale_to_mean: Some(THESIS_MEAN_WIND),
                ..WindsSpec::default()
            },
        );
        s.lidar = LidarSpec {
            look_ahead: vec![200.0],
            enabled,
            bias_std: bias,
            noise_std: noise,
            spacing: 10.0,
        };
        s.seeds = vec![0, 1];
        s
    };
    let (study_b, rec_b, wall_b) = run_study(mk(levels.to_vec(), vec![0.0], vec![false, true]))?;
    let (study_n, rec_n, wall_n) = run_study(mk(vec![0.0], levels[1..].to_vec(), vec![true]))?;
    let rb = summarise(&study_b, &rec_b);
    let rn = summarise(&study_n, &rec_n);
    let find = |rows: &[SummaryRow], b: f64, n: f64| {
        rows.iter()
            .find(|r| r.lidar && r.bias_std == b && r.noise_std == n)
            .map_or(f64::NAN, |r| r.mean_miss)
    };
    let bias_miss: Vec<f64> = levels.iter().map(|&b| find(&rb, b, 0.0)).collect();
    let mut noise_miss = vec![bias_miss[0]];
    noise_miss.extend(levels[1..].iter().map(|&n| find(&rn, 0.0, n)));
    let none = rb
        .iter()
        .find(|r| !r.lidar)
        .map_or(f64::NAN, |r| r.mean_miss);
    let panel = Panel::new(
        "Mean miss against LIDAR error level (L = 200 ft)",
        "error standard deviation (ft/s)",
        "mean miss (ft)",
    )
    .line("per-drop bias", levels.to_vec(), bias_miss.clone())
    .line("per-sample noise", levels.to_vec(), noise_miss.clone())
    .hline(none, "no LIDAR");
    let mut rows = rb.clone();
    rows.extend(rn);
    Ok(Experiment::new("lidar-errors", "LIDAR errors (thesis 10.1, beyond the thesis)")
        .summary(format!(
            "The Table 9.1 set-up with the measured profiles scaled to 7.1 ft/s, L = 200 ft, two seeds \
             per drop point (64 drops per level). The LIDAR's measurement gets either a per-drop bias \
             (drawn once per drop, N(0, s^2) per component) or a Gaussian error per sample (N(0, s^2) \
             per component, drawn afresh at each measurement), s = 0, 1, 2, 4, 8 ft/s. Wall time \
             {:.1} s.",
            wall_b + wall_n
        ))
        .value("error_std_ftps", nums(&levels))
        .value("mean_miss_bias_ft", nums(&bias_miss))
        .value("mean_miss_noise_ft", nums(&noise_miss))
        .value("mean_miss_no_lidar_ft", num(none))
        .figure(Figure::new("lidar-errors", "LIDAR errors").panel(panel))
        .table(summary_table("Mean miss by error level", &rows))
        .note("The thesis assumed a perfect sensor and names these errors as future work (10.1); there are no thesis values."))
}

/// Sensitivity to the basis size (SPEC 9: the divisor of round(l/?) is
/// unreadable in the OCR): mean and median miss in a 20 ft/s constant wind,
/// 32 drop points, L = 100, 200, 300 ft, with and without LIDAR, for pulses
/// (no basis, l unknowns) and Legendre bases of round(l/2) and round(l/4)
/// coefficients.
///
/// # Errors
/// Controller or simulation errors.
pub fn parafoil_basis() -> Result<Experiment> {
    let mut e = Experiment::new("parafoil-basis", "Parafoil: sensitivity to the basis size");
    let mut rows_all = Vec::new();
    let mut walls = Vec::new();
    let mut panels = Vec::new();
    for (divisor, label) in [(0.0, "pulses"), (2.0, "legendre_l2"), (4.0, "legendre_l4")] {
        let mut spec = base_spec(
            &format!("parafoil-basis-{label}"),
            WindsSpec {
                constant_speeds: vec![20.0],
                ..WindsSpec::default()
            },
            PointsSpec::default(),
            LidarSpec::default(),
        );
        spec.guidance = GuidanceSpec::Nmpc(NmpcGuidanceSettings {
            basis_divisor: divisor,
            ..NmpcGuidanceSettings::default()
        });
        let (study, records, wall) = run_study(spec)?;
        walls.push(wall);
        let mut rows = summarise(&study, &records);
        let pick = |lidar: bool, median: bool| -> Vec<f64> {
            LOOK_AHEADS
                .iter()
                .map(|&l| {
                    rows.iter()
                        .find(|r| r.look_ahead == l && r.lidar == lidar)
                        .map_or(
                            f64::NAN,
                            |r| if median { r.median_miss } else { r.mean_miss },
                        )
                })
                .collect()
        };
        let (no, yes) = (pick(false, false), pick(true, false));
        let (no_med, yes_med) = (pick(false, true), pick(true, true));
        panels.push(
            Panel::new(
                format!("{label}: mean miss, 20 ft/s"),
                "look-ahead L (ft)",
                "mean miss (ft)",
            )
            .line("no LIDAR", LOOK_AHEADS.to_vec(), no.clone())
            .line("LIDAR", LOOK_AHEADS.to_vec(), yes.clone()),
        );
        e = e
            .value(format!("no_lidar_{label}"), nums(&no))
            .value(format!("lidar_{label}"), nums(&yes))
            .value(format!("no_lidar_median_{label}"), nums(&no_med))
            .value(format!("lidar_median_{label}"), nums(&yes_med));
        for r in &mut rows {
            r.wind = format!("{label}, {}", r.wind);
        }
        rows_all.extend(rows);
    }
    let mut fig = Figure::new("parafoil-basis", "Mean miss against look-ahead by basis").columns(3);
    for p in panels {
        fig = fig.panel(p);
    }
    Ok(e
        .summary(format!(
            "The fig-9-11-14 set-up at 20 ft/s (32 drop points, L = 100, 200, 300 ft, perfect LIDAR \
             and none) for three parametrisations of the control history: unit pulses (the thesis's \
             basic method, l unknowns), and Legendre bases of round(l/2) (the SPEC 9 default) and \
             round(l/4) coefficients. Wall time {:.1} / {:.1} / {:.1} s.",
            walls[0], walls[1], walls[2]
        ))
        .value("look_ahead_ft", nums(&LOOK_AHEADS))
        .value("wall_time_s", nums(&walls))
        .thesis(
            "finding",
            json!("(9.4) without LIDAR a longer look-ahead is worse; with LIDAR it is not"),
        )
        .figure(fig)
        .table(summary_table("Miss by basis, look-ahead and LIDAR (20 ft/s)", &rows_all))
        .note("Means over 32 drops are sensitive to single outliers (a drop that misses its final turn lands 500-1200 ft away); the medians are given beside them."))
}
