//! Chapter 9 studies: realistic winds (Table 9.1, Figs 9-15, 9-16), the
//! LIDAR error study of the thesis's future work (10.1) and the sensitivity
//! to the basis size.

use super::parafoil_ch9::{
    base_spec, run_study, summary_table, winds_dir, LOOK_AHEADS, THESIS_LIDAR, THESIS_MEAN_WIND,
    THESIS_NO_LIDAR,
};
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment, Table, Tolerance};
use recede_plants::wind::synthetic::SyntheticWind;
use recede_sim::parafoil::outputs::touchdown_figure;
use recede_sim::parafoil::study::{
    mean_miss, summarise, Center, InitialHeading, LidarSpec, Pairing, PointsSpec, StudySpec,
    SummaryRow, WindsSpec,
};
use recede_sim::parafoil::{GuidanceSpec, NmpcGuidanceSettings};
use recede_sim::plot::{Figure, Panel};
use serde_json::{json, Value};

mod sensitivity;
#[allow(unused_imports)]
pub use sensitivity::*;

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
    let mut scaled = None;
    for (label, winds, suffix) in sets {
        let (study, records, wall) =
            run_study(realistic_spec(&format!("table-9.1-{label}"), winds))?;
        walls.push(wall);
        if label == "scaled" {
            scaled = Some((study.clone(), records.clone()));
        }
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
             i mod 20); L = 100, 200, 300 ft with a perfect LIDAR and without; docs/models.md §3 controller. \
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
    let la_labels = || LOOK_AHEADS.iter().map(|l| format!("L = {l} ft"));
    for (suffix, set) in [
        ("_scaled", "measured profiles scaled to 7.1 ft/s"),
        ("_synthetic", "synthetic profiles"),
    ] {
        for (key, want, what) in [
            (
                "lidar",
                THESIS_LIDAR,
                "with LIDAR the miss falls as L grows",
            ),
            (
                "no_lidar",
                THESIS_NO_LIDAR,
                "without LIDAR the miss grows with L",
            ),
        ] {
            e = e.check(
                Check::at(
                    format!("{key}{suffix}: mean miss against L"),
                    format!("/{key}{suffix}"),
                    nums(&want),
                    Tolerance::Trend,
                    format!("qualitative: trend only ({set}); the thesis: {what} (Table 9.1)"),
                )
                .labels(la_labels()),
            );
        }
    }
    let adv = |suffix: &str| -> Value {
        let get = |k: String| {
            e.values
                .get(&k)
                .and_then(Value::as_array)
                .map(|a| {
                    a.iter()
                        .map(|x| x.as_f64().unwrap_or(f64::NAN))
                        .collect::<Vec<_>>()
                })
                .unwrap_or_default()
        };
        let (yes, no) = (
            get(format!("lidar{suffix}")),
            get(format!("no_lidar{suffix}")),
        );
        Value::Array(
            yes.iter()
                .zip(&no)
                .map(|(a, b)| Value::from(if a < b { -1 } else { 1 }))
                .collect(),
        )
    };
    let thesis_adv: Vec<i32> = THESIS_LIDAR
        .iter()
        .zip(&THESIS_NO_LIDAR)
        .map(|(a, b)| if a < b { -1 } else { 1 })
        .collect();
    let adv_scaled = adv("_scaled");
    e = e
        .check(
            Check::derived(
                "LIDAR lowers the mean miss (-1 yes, +1 no), scaled profiles",
                adv_scaled,
                Value::from(thesis_adv),
                Tolerance::abs(0.0),
                "qualitative: the thesis's LIDAR miss is below the no-LIDAR miss at every L (Table 9.1)",
            )
            .labels(la_labels()),
        )
        .check(
            Check::at(
                "mean miss with LIDAR (ft), scaled profiles",
                "/lidar_scaled",
                nums(&THESIS_LIDAR),
                Tolerance::NotComparable,
                "not comparable: the thesis's Vandenberg Jimsphere profiles are not public; ours are ARM \
                 radiosondes scaled to the same 7.1 ft/s mean",
            )
            .labels(la_labels()),
        )
        .check(
            Check::at(
                "mean miss without LIDAR (ft), scaled profiles",
                "/no_lidar_scaled",
                nums(&THESIS_NO_LIDAR),
                Tolerance::NotComparable,
                "not comparable: as above",
            )
            .labels(la_labels()),
        )
        .check(
            Check::at(
                "mean miss with LIDAR (ft), measured profiles as they are",
                "/lidar",
                nums(&THESIS_LIDAR),
                Tolerance::NotComparable,
                "not comparable: the ARM profiles average 18 ft/s against the thesis's 7.1 ft/s",
            )
            .labels(la_labels()),
        );
    if let Some((study, records)) = scaled {
        e = look_ahead_sensitivity(e, &study, &records)?;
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
        .note("The thesis assumed a perfect sensor and names these errors as future work (10.1); there are no thesis values.")
        .check(
            Check::beyond("mean miss with a per-drop LIDAR bias (ft)", "/mean_miss_bias_ft", "future work of the thesis (10.1)")
                .labels(levels.iter().map(|s| format!("s = {s} ft/s"))),
        )
        .check(
            Check::beyond("mean miss with per-sample LIDAR noise (ft)", "/mean_miss_noise_ft", "future work of the thesis (10.1)")
                .labels(levels.iter().map(|s| format!("s = {s} ft/s"))),
        ))
}

/// Sensitivity to the basis size (docs/models.md §3: the divisor of round(l/?) is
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
             basic method, l unknowns), and Legendre bases of round(l/2) (the default of docs/models.md §3) and \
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
        .note("Means over 32 drops are sensitive to single outliers (a drop that misses its final turn lands 500-1200 ft away); the medians are given beside them.")
        .check(Check::at(
            "no LIDAR, pulses: mean miss against L",
            "/no_lidar_pulses",
            "increasing",
            Tolerance::Trend,
            "qualitative: trend only; the thesis: without LIDAR a longer look-ahead is worse (9.4)",
        ).labels(LOOK_AHEADS.iter().map(|l| format!("L = {l} ft"))))
        .check(Check::at(
            "no LIDAR, Legendre round(l/2) (default): mean miss against L",
            "/no_lidar_legendre_l2",
            "increasing",
            Tolerance::Trend,
            "qualitative: trend only; as above",
        ).labels(LOOK_AHEADS.iter().map(|l| format!("L = {l} ft"))))
        .check(Check::at(
            "no LIDAR, Legendre round(l/4): mean miss against L",
            "/no_lidar_legendre_l4",
            "increasing",
            Tolerance::Trend,
            "qualitative: trend only; as above",
        ).labels(LOOK_AHEADS.iter().map(|l| format!("L = {l} ft"))))
        .check(Check::at(
            "LIDAR, Legendre round(l/2) (default): mean miss against L",
            "/lidar_legendre_l2",
            "decreasing",
            Tolerance::Trend,
            "qualitative: trend only; the thesis: with LIDAR a longer look-ahead is not worse, 300 ft \
             slightly better (9.4, Table 9.1)",
        ).labels(LOOK_AHEADS.iter().map(|l| format!("L = {l} ft")))))
}
