//! The outputs of a drop study: per-drop CSV, summary CSV and table, plots.

use super::study::{summarise, Case, DropRecord, FailedDrop, Pairing, Study, StudyRun, SummaryRow};
use crate::atomic::{write_atomic, AtomicFile};
use crate::error::{Result, SimError};
use crate::plot::{Figure, LineStyle, Panel};
use std::path::Path;

/// Length of the heading arrows as a fraction of a panel's extent.
const ARROW: f64 = 0.03;
/// Tracks drawn per panel at most (the first drop points: the outer circle);
/// a drop-study shard keeps the tracks of these drop points only.
pub const TRACKS: usize = 8;

/// Writes `drops.csv`, `summary.csv`, `tracks.svg`, `touchdown.svg` and
/// `miss_vs_wind.svg` into `dir` (created if needed) and returns the summary.
/// Every file is written atomically (a reader never sees half a file).
///
/// # Errors
/// [`SimError::Io`], [`SimError::Csv`] or [`SimError::Plot`].
pub fn write_outputs(dir: &Path, study: &Study, records: &[DropRecord]) -> Result<Vec<SummaryRow>> {
    write_all(dir, study, records, &[], &[])
}

/// As [`write_outputs`] for a [`StudyRun`]: `drops.csv` also has a row for
/// every failed drop (status `failed`, with its error) and for every drop
/// not flown (status `not_run`, after an interrupt); summary and figures
/// are of the drops flown.
///
/// # Errors
/// As [`write_outputs`].
pub fn write_run_outputs(dir: &Path, study: &Study, run: &StudyRun) -> Result<Vec<SummaryRow>> {
    write_all(dir, study, &run.records, &run.failed, &run.not_run)
}

fn write_svg(fig: &Figure, path: &Path) -> Result<()> {
    write_atomic(path, fig.to_svg_string(path)?.as_bytes())
}

fn write_all(
    dir: &Path,
    study: &Study,
    records: &[DropRecord],
    failed: &[FailedDrop],
    not_run: &[Case],
) -> Result<Vec<SummaryRow>> {
    std::fs::create_dir_all(dir).map_err(|e| SimError::io(dir, e))?;
    write_drops_csv(&dir.join("drops.csv"), study, records, failed, not_run)?;
    let rows = summarise(study, records);
    write_summary_csv(&dir.join("summary.csv"), &rows)?;
    let first_wind = records.first().map(|r| r.case.wind);
    // With one wind per drop point every wind is drawn; crossed, the first.
    let per_point = study.spec.winds.pairing == Pairing::PerPoint;
    let wind_label = match first_wind {
        Some(_) if per_point => "one wind per drop point".to_string(),
        Some(w) => study.winds[w].label.clone(),
        None => String::new(),
    };
    let tracks = tracks_figure(
        "tracks",
        &format!(
            "{}: ground tracks of the outer drop points, heading every 5 s ({wind_label})",
            study.name
        ),
        study,
        records,
        |r| per_point || Some(r.case.wind) == first_wind,
    );
    write_svg(&tracks, &dir.join("tracks.svg"))?;
    let wind = first_wind.map_or(String::new(), |w| study.winds[w].group.clone());
    let touchdown = touchdown_figure(
        "touchdown",
        &format!("{}: touchdown points ({wind})", study.name),
        study,
        records,
        &wind,
    );
    write_svg(&touchdown, &dir.join("touchdown.svg"))?;
    let miss = miss_vs_wind_figure(
        "miss_vs_wind",
        &format!("{}: miss against wind speed", study.name),
        study,
        records,
    );
    write_svg(&miss, &dir.join("miss_vs_wind.svg"))?;
    Ok(rows)
}

fn csv_err(path: &Path, e: impl std::fmt::Display) -> SimError {
    SimError::Csv {
        path: path.to_path_buf(),
        reason: e.to_string(),
    }
}

/// The first twelve columns of a drop's row: its case.
fn case_fields(study: &Study, c: &Case) -> Vec<String> {
    let wind = &study.winds[c.wind];
    vec![
        c.point.to_string(),
        format!("{:.3}", c.start.north),
        format!("{:.3}", c.start.east),
        format!("{:.3}", c.start.heading.to_degrees()),
        wind.label.clone(),
        wind.group.clone(),
        format!("{:.3}", wind.mean_speed),
        c.lidar.look_ahead.to_string(),
        c.lidar.enabled.to_string(),
        c.lidar.bias_std.to_string(),
        c.lidar.noise_std.to_string(),
        c.seed.to_string(),
    ]
}

/// Commits a CSV writer's atomic file.
fn commit_csv(path: &Path, w: csv::Writer<AtomicFile>) -> Result<()> {
    w.into_inner()
        .map_err(|e| csv_err(path, e.error()))?
        .commit()
}

fn write_drops_csv(
    path: &Path,
    study: &Study,
    records: &[DropRecord],
    failed: &[FailedDrop],
    not_run: &[Case],
) -> Result<()> {
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    w.write_record([
        "point",
        "north0_ft",
        "east0_ft",
        "heading0_deg",
        "wind",
        "wind_group",
        "wind_mean_ftps",
        "look_ahead_ft",
        "lidar",
        "bias_std_ftps",
        "noise_std_ftps",
        "seed",
        "touchdown_north_ft",
        "touchdown_east_ft",
        "touchdown_t_s",
        "miss_ft",
        "solves",
        "compute_total_s",
        "compute_mean_s",
        "compute_max_s",
        "status",
        "error",
    ])
    .map_err(|e| csv_err(path, e))?;
    for r in records {
        let td = &r.result.touchdown;
        let mut row = case_fields(study, &r.case);
        row.extend([
            format!("{:.3}", td.x),
            format!("{:.3}", td.y),
            format!("{:.3}", td.t),
            format!("{:.3}", td.miss()),
            r.result.solves.to_string(),
            format!("{:.6}", r.result.compute_total),
            format!(
                "{:.3e}",
                r.result.compute_total / r.result.solves.max(1) as f64
            ),
            format!("{:.3e}", r.result.compute_max),
            "ok".into(),
            String::new(),
        ]);
        w.write_record(&row).map_err(|e| csv_err(path, e))?;
    }
    // Failed and not-flown drops: the case, empty results, the status.
    let blank = |status: &str, error: &str| {
        let mut v = vec![String::new(); 8];
        v.push(status.to_string());
        v.push(error.to_string());
        v
    };
    for f in failed {
        let mut row = case_fields(study, &f.case);
        row.extend(blank("failed", &f.error));
        w.write_record(&row).map_err(|e| csv_err(path, e))?;
    }
    for c in not_run {
        let mut row = case_fields(study, c);
        row.extend(blank("not_run", "interrupted before this drop started"));
        w.write_record(&row).map_err(|e| csv_err(path, e))?;
    }
    commit_csv(path, w)
}

fn write_summary_csv(path: &Path, rows: &[SummaryRow]) -> Result<()> {
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    w.write_record([
        "wind",
        "look_ahead_ft",
        "lidar",
        "bias_std_ftps",
        "noise_std_ftps",
        "drops",
        "mean_miss_ft",
        "median_miss_ft",
        "max_miss_ft",
        "mean_compute_s",
        "max_compute_s",
    ])
    .map_err(|e| csv_err(path, e))?;
    for s in rows {
        w.write_record([
            s.wind.clone(),
            s.look_ahead.to_string(),
            s.lidar.to_string(),
            s.bias_std.to_string(),
            s.noise_std.to_string(),
            s.drops.to_string(),
            format!("{:.2}", s.mean_miss),
            format!("{:.2}", s.median_miss),
            format!("{:.2}", s.max_miss),
            format!("{:.3e}", s.mean_compute),
            format!("{:.3e}", s.max_compute),
        ])
        .map_err(|e| csv_err(path, e))?;
    }
    commit_csv(path, w)
}

/// The summary as an aligned text table.
pub fn summary_text(rows: &[SummaryRow]) -> String {
    let mut s = format!(
        "{:<28} {:>6} {:>6} {:>6} {:>6} {:>6} {:>10} {:>10} {:>10} {:>11}\n",
        "wind",
        "L ft",
        "LIDAR",
        "bias",
        "noise",
        "drops",
        "mean miss",
        "median",
        "max",
        "mean solve"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<28} {:>6} {:>6} {:>6} {:>6} {:>6} {:>10.1} {:>10.1} {:>10.1} {:>9.0}us\n",
            r.wind,
            r.look_ahead,
            if r.lidar { "yes" } else { "no" },
            r.bias_std,
            r.noise_std,
            r.drops,
            r.mean_miss,
            r.median_miss,
            r.max_miss,
            r.mean_compute * 1e6
        ));
    }
    s
}

/// The label of a record's sensor setting.
pub fn setting_label(r: &DropRecord) -> String {
    let l = &r.case.lidar;
    let mut s = format!(
        "L = {} ft, {}",
        l.look_ahead,
        if l.enabled { "LIDAR" } else { "no LIDAR" }
    );
    if l.enabled && (l.bias_std > 0.0 || l.noise_std > 0.0) {
        s.push_str(&format!(
            " (bias {}, noise {} ft/s)",
            l.bias_std, l.noise_std
        ));
    }
    s
}

/// Distinct setting labels in first-appearance order.
fn settings(records: &[&DropRecord]) -> Vec<String> {
    let mut v: Vec<String> = Vec::new();
    for r in records {
        let s = setting_label(r);
        if !v.contains(&s) {
            v.push(s);
        }
    }
    v
}

/// Ground tracks (East across, North up) with heading arrows every 5 s, one
/// panel per sensor setting, of the records `keep` selects (at most 6 panels
/// of the first 8 drop points each, so that the tracks stay legible).
pub fn tracks_figure(
    name: &str,
    title: &str,
    _study: &Study,
    records: &[DropRecord],
    keep: impl Fn(&DropRecord) -> bool,
) -> Figure {
    let kept: Vec<&DropRecord> = records.iter().filter(|r| keep(r)).collect();
    let mut fig = Figure::new(name, title).columns(2);
    for label in settings(&kept).into_iter().take(6) {
        let mut p = Panel::new(label.clone(), "East (ft)", "North (ft)").marker(0.0, 0.0, "target");
        let sel: Vec<&&DropRecord> = kept
            .iter()
            .filter(|r| setting_label(r) == label && r.case.point < TRACKS)
            .collect();
        let extent = sel
            .iter()
            .flat_map(|r| r.result.track.iter())
            .fold(0.0f64, |m, s| m.max(s[1].abs()).max(s[2].abs()));
        for r in sel {
            let (x, y) = track_with_arrows(&r.result.track, 5.0, ARROW * 2.0 * extent.max(100.0));
            p = p.line("", x, y);
        }
        fig = fig.panel(p);
    }
    fig
}

/// A track as `(east, north)` with heading arrows of length `arrow` ft
/// every `every` seconds, appended after NaN breaks (so they share the
/// track's colour).
pub fn track_with_arrows(track: &[[f64; 4]], every: f64, arrow: f64) -> (Vec<f64>, Vec<f64>) {
    let mut x: Vec<f64> = track.iter().map(|s| s[2]).collect();
    let mut y: Vec<f64> = track.iter().map(|s| s[1]).collect();
    let mut next = 0.0;
    for s in track {
        if s[0] + 1e-9 < next {
            continue;
        }
        next += every;
        let (e, n, psi) = (s[2], s[1], s[3]);
        let tip = (e + arrow * psi.sin(), n + arrow * psi.cos());
        let wing = |a: f64| {
            (
                tip.0 - 0.35 * arrow * (psi + a).sin(),
                tip.1 - 0.35 * arrow * (psi + a).cos(),
            )
        };
        let (l, r) = (wing(0.5), wing(-0.5));
        for (px, py) in [
            (f64::NAN, f64::NAN),
            (e, n),
            tip,
            l,
            (f64::NAN, f64::NAN),
            tip,
            r,
        ] {
            x.push(px);
            y.push(py);
        }
    }
    (x, y)
}

/// Touchdown points around the target, one panel per sensor setting, for the
/// drops whose wind group is `wind_group`.
pub fn touchdown_figure(
    name: &str,
    title: &str,
    study: &Study,
    records: &[DropRecord],
    wind_group: &str,
) -> Figure {
    let kept: Vec<&DropRecord> = records
        .iter()
        .filter(|r| study.winds[r.case.wind].group == wind_group)
        .collect();
    let mut fig = Figure::new(name, title).columns(3);
    for label in settings(&kept) {
        let sel: Vec<&&DropRecord> = kept.iter().filter(|r| setting_label(r) == label).collect();
        let xs: Vec<f64> = sel.iter().map(|r| r.result.touchdown.y).collect();
        let ys: Vec<f64> = sel.iter().map(|r| r.result.touchdown.x).collect();
        let mean = sel.iter().map(|r| r.result.miss()).sum::<f64>() / sel.len().max(1) as f64;
        let lim =
            xs.iter().chain(&ys).fold(
                100.0f64,
                |m, v| if v.is_finite() { m.max(v.abs()) } else { m },
            ) * 1.1;
        fig = fig.panel(
            Panel::new(
                format!("{label}: mean miss {mean:.0} ft"),
                "East (ft)",
                "North (ft)",
            )
            .points("touchdown", xs, ys)
            .marker(0.0, 0.0, "target")
            .x_range(-lim, lim)
            .y_range(-lim, lim),
        );
    }
    fig
}

/// Mean miss against the wind's mean speed, one series per sensor setting
/// (a line for constant winds, points for profiles).
pub fn miss_vs_wind_figure(
    name: &str,
    title: &str,
    study: &Study,
    records: &[DropRecord],
) -> Figure {
    let all: Vec<&DropRecord> = records.iter().collect();
    let mut p = Panel::new(
        "Mean miss per wind",
        "mean wind speed over the descent (ft/s)",
        "mean miss (ft)",
    );
    for label in settings(&all) {
        let mut per_wind: Vec<(f64, f64, usize, bool)> = Vec::new();
        let mut index: Vec<usize> = Vec::new();
        for r in all.iter().filter(|r| setting_label(r) == label) {
            let w = &study.winds[r.case.wind];
            match index.iter().position(|&i| i == r.case.wind) {
                Some(k) => {
                    per_wind[k].1 += r.result.miss();
                    per_wind[k].2 += 1;
                }
                None => {
                    index.push(r.case.wind);
                    per_wind.push((
                        w.mean_speed,
                        r.result.miss(),
                        1,
                        w.group.starts_with("const"),
                    ));
                }
            }
        }
        per_wind.sort_by(|a, b| a.0.total_cmp(&b.0));
        let style = if per_wind.iter().all(|w| w.3) {
            LineStyle::Solid
        } else {
            LineStyle::Points
        };
        p = p.series(
            label,
            per_wind.iter().map(|w| w.0).collect(),
            per_wind.iter().map(|w| w.1 / w.2 as f64).collect(),
            style,
        );
    }
    Figure::new(name, title).panel(p)
}
