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

/// How a [`Variant`] changes what the NMPC guidance sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum WindAssumption {
    /// As the study flies it: the LIDAR preview, zero wind without LIDAR.
    AsIs,
    /// Without LIDAR the predictor holds the current wind over the horizon
    /// (instead of zero wind).
    HeldWithoutLidar,
    /// The heading reference (9.1) uses the mean of the LIDAR preview
    /// instead of the current wind.
    HeadingFromPreview,
}

/// A guidance wrapper that rewrites the wind handed to the NMPC guidance.
struct Assumed {
    inner: Box<dyn recede_sim::parafoil::Guidance>,
    how: WindAssumption,
    held: recede_plants::wind::WindProfile,
}

impl recede_sim::parafoil::Guidance for Assumed {
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn applied(&self) -> usize {
        self.inner.applied()
    }
    fn command(
        &mut self,
        t: f64,
        x: &[f64],
        wind_now: [f64; 2],
        preview: &recede_plants::wind::WindProfile,
        u: &mut [f64],
    ) -> recede::Result<()> {
        match self.how {
            WindAssumption::HeldWithoutLidar if preview.altitudes().is_empty() => {
                // One sample: WindProfile::at holds it at every altitude.
                self.held.clear();
                self.held.push(0.0, wind_now[0], wind_now[1]);
                self.inner.command(t, x, wind_now, &self.held, u)
            }
            WindAssumption::HeadingFromPreview if !preview.altitudes().is_empty() => {
                let n = preview.north().len() as f64;
                let mean = [
                    preview.north().iter().sum::<f64>() / n,
                    preview.east().iter().sum::<f64>() / n,
                ];
                self.inner.command(t, x, mean, preview, u)
            }
            _ => self.inner.command(t, x, wind_now, preview, u),
        }
    }
}

/// Flies the cases of `study` with `lidar` on or off under `guidance` and
/// `how`; returns the misses (ft) per look-ahead of [`LOOK_AHEADS`], each in
/// drop-point order.
fn fly_variant(
    study: &recede_sim::parafoil::study::Study,
    guidance: GuidanceSpec,
    how: WindAssumption,
    lidar: bool,
) -> Result<Vec<Vec<f64>>> {
    use rayon::prelude::*;
    let cases: Vec<_> = study
        .cases
        .iter()
        .filter(|c| c.lidar.enabled == lidar)
        .collect();
    let flown: Vec<(f64, usize, f64)> = cases
        .par_iter()
        .map(|c| -> Result<(f64, usize, f64)> {
            let inner = guidance.build(&study.parafoil, c.lidar.look_ahead)?;
            let mut g = Assumed {
                inner,
                how,
                held: recede_plants::wind::WindProfile::with_capacity(1),
            };
            let r = recede_sim::parafoil::fly(
                &study.parafoil,
                &study.winds[c.wind].profile,
                c.start,
                c.lidar,
                c.seed,
                &mut g,
                recede_sim::parafoil::DropSettings::default(),
            )?;
            Ok((c.lidar.look_ahead, c.point, r.miss()))
        })
        .collect::<Result<_>>()?;
    Ok(per_look_ahead(&flown))
}

/// Groups `(look_ahead, point, miss)` by look-ahead, each in point order.
fn per_look_ahead(flown: &[(f64, usize, f64)]) -> Vec<Vec<f64>> {
    LOOK_AHEADS
        .iter()
        .map(|&l| {
            let mut v: Vec<(usize, f64)> = flown
                .iter()
                .filter(|f| f.0 == l)
                .map(|f| (f.1, f.2))
                .collect();
            v.sort_by_key(|p| p.0);
            v.into_iter().map(|p| p.1).collect()
        })
        .collect()
}

fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Mean and standard error of the paired difference `b - a` (same drops).
fn paired(a: &[f64], b: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let m = mean_of(&d);
    let n = d.len() as f64;
    let var = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, (var / n).sqrt())
}

/// The variants of the look-ahead sensitivity: name, guidance, wind
/// assumption, and whether they fly with LIDAR, without, or both.
fn sensitivity_variants() -> Vec<(&'static str, GuidanceSpec, WindAssumption, Vec<bool>)> {
    let nmpc = |f: &dyn Fn(&mut NmpcGuidanceSettings)| {
        let mut s = NmpcGuidanceSettings::default();
        f(&mut s);
        GuidanceSpec::Nmpc(s)
    };
    vec![
        (
            "no LIDAR: predictor holds the current wind (default: zero wind)",
            nmpc(&|_| {}),
            WindAssumption::HeldWithoutLidar,
            vec![false],
        ),
        (
            "LIDAR: heading reference from the mean previewed wind (default: current wind)",
            nmpc(&|_| {}),
            WindAssumption::HeadingFromPreview,
            vec![true],
        ),
        (
            "no terminal weight near the ground (q_terminal = q; default (9.5))",
            nmpc(&|s| s.q_terminal = s.q),
            WindAssumption::AsIs,
            vec![false, true],
        ),
        (
            "Legendre round(l/4) (default round(l/2))",
            nmpc(&|s| s.basis_divisor = 4.0),
            WindAssumption::AsIs,
            vec![false, true],
        ),
    ]
}

/// The Table 9.1 look-ahead sensitivity on the scaled profiles: the paired
/// standard errors of the default's trends, and the mean miss under each
/// variant of [`sensitivity_variants`].
fn look_ahead_sensitivity(
    mut e: Experiment,
    study: &recede_sim::parafoil::study::Study,
    records: &[recede_sim::parafoil::study::DropRecord],
) -> Result<Experiment> {
    let by = |lidar: bool| -> Vec<Vec<f64>> {
        let flown: Vec<(f64, usize, f64)> = records
            .iter()
            .filter(|r| r.case.lidar.enabled == lidar)
            .map(|r| (r.case.lidar.look_ahead, r.case.point, r.result.miss()))
            .collect();
        per_look_ahead(&flown)
    };
    let fmt_means = |m: &[Vec<f64>]| -> Vec<String> {
        m.iter().map(|v| format!("{:.1}", mean_of(v))).collect()
    };
    let trend = |m: &[Vec<f64>]| -> String {
        let steps: Vec<String> = [(0, 1), (1, 2)]
            .iter()
            .map(|&(a, b)| {
                let (d, se) = paired(&m[a], &m[b]);
                format!("{d:+.0} \u{b1} {se:.0}")
            })
            .collect();
        steps.join(", ")
    };
    // Whether the paired steps have the thesis's signs (no LIDAR: growing,
    // LIDAR: falling) and how many of them exceed two standard errors.
    let judge = |m: &[Vec<f64>], lidar: bool| -> (bool, usize) {
        let steps = [paired(&m[0], &m[1]), paired(&m[1], &m[2])];
        let signs = steps
            .iter()
            .all(|s| if lidar { s.0 < 0.0 } else { s.0 > 0.0 });
        let resolved = steps.iter().filter(|s| s.0.abs() > 2.0 * s.1).count();
        (signs, resolved)
    };
    let mut findings: Vec<String> = Vec::new();
    let mut ses: Vec<f64> = Vec::new();
    let mut rows = Vec::new();
    for (lidar, key) in [(false, "no_lidar"), (true, "lidar")] {
        let m = by(lidar);
        let (signs, resolved) = judge(&m, lidar);
        findings.push(format!(
            "default, {}: thesis trend {}, {resolved} of 2 steps beyond 2 standard errors",
            if lidar { "LIDAR" } else { "no LIDAR" },
            if signs { "followed" } else { "not followed" }
        ));
        ses.extend([paired(&m[0], &m[1]).1, paired(&m[1], &m[2]).1]);
        let steps: Vec<(f64, f64)> = [(0, 1), (1, 2)]
            .iter()
            .map(|&(a, b)| paired(&m[a], &m[b]))
            .collect();
        e = e
            .value(
                format!("{key}_scaled_step_ft"),
                nums(&steps.iter().map(|s| s.0).collect::<Vec<_>>()),
            )
            .value(
                format!("{key}_scaled_step_se_ft"),
                nums(&steps.iter().map(|s| s.1).collect::<Vec<_>>()),
            );
        let mut row = vec![
            "default (docs/models.md \u{a7}3)".to_string(),
            if lidar { "yes" } else { "no" }.to_string(),
        ];
        row.extend(fmt_means(&m));
        row.push(trend(&m));
        rows.push(row);
    }
    let mut sens = serde_json::Map::new();
    for (name, guidance, how, lidars) in sensitivity_variants() {
        for lidar in lidars {
            let m = fly_variant(study, guidance.clone(), how, lidar)?;
            let (signs, resolved) = judge(&m, lidar);
            findings.push(format!(
                "{name}, {}: thesis trend {}, {resolved} of 2 steps beyond 2 standard errors",
                if lidar { "LIDAR" } else { "no LIDAR" },
                if signs { "followed" } else { "not followed" }
            ));
            let means: Vec<f64> = m.iter().map(|v| mean_of(v)).collect();
            sens.insert(
                format!("{name} | {}", if lidar { "LIDAR" } else { "no LIDAR" }),
                nums(&means),
            );
            let mut row = vec![
                name.to_string(),
                if lidar { "yes" } else { "no" }.to_string(),
            ];
            row.extend(fmt_means(&m));
            row.push(trend(&m));
            rows.push(row);
        }
    }
    e = e.value("look_ahead_sensitivity_scaled", Value::Object(sens));
    let mut thesis_row = |lidar: bool, v: [f64; 3]| {
        let mut row = vec![
            "thesis Table 9.1".to_string(),
            if lidar { "yes" } else { "no" }.to_string(),
        ];
        row.extend(v.iter().map(|x| format!("{x:.1}")));
        row.push(format!("{:+.0}, {:+.0}", v[1] - v[0], v[2] - v[1]));
        rows.push(row);
    };
    thesis_row(false, THESIS_NO_LIDAR);
    thesis_row(true, THESIS_LIDAR);
    let (se_lo, se_hi) = ses
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    e = e.note(format!(
        "Look-ahead sensitivity (issue 16; table below, measured profiles scaled to 7.1 ft/s). The \
         steps of the mean miss from L = 100 to 200 to 300 ft are paired differences over the same \
         32 drop points; their standard errors are {se_lo:.0}-{se_hi:.0} ft, and the thesis's \
         steps (19-37 ft, 32 drops too) are {:.1}-{:.1} of those standard errors: that is how \
         well 32 drops resolve a trend with L. Variants, one change each from the default: {}. \
         The default is \
         kept: it is the controller docs/models.md \u{a7}3 reads from the thesis (zero wind \
         without LIDAR, the current wind in the heading reference, the terminal weight (9.5), \
         round(l/2) coefficients), and a variant is adopted only if the thesis text supports it.",
        19.0 / se_hi,
        37.0 / se_lo,
        findings.join("; ")
    ));
    Ok(e.table(Table {
        caption: "Look-ahead sensitivity, measured profiles scaled to 7.1 ft/s (32 drops per cell): \
                  mean miss (ft) and the paired steps 100 -> 200 -> 300 ft (mean \u{b1} standard error \
                  over the same 32 drop points)"
            .into(),
        header: [
            "variant",
            "LIDAR",
            "L = 100 ft",
            "L = 200 ft",
            "L = 300 ft",
            "steps (ft)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    }))
}
