//! Drawing a [`Figure`] with plotters' SVG backend.
//!
//! Text needs no font files: without plotters' `ttf`/`ab_glyph` features
//! the SVG backend writes labels as `<text>` elements (rendered by the
//! viewer, with `font-family="sans-serif"`) and plotters only estimates
//! their extent for layout. So the workspace feature set
//! (`svg_backend`, `line_series`, `point_series`) works on a machine
//! without system fonts.

use std::path::Path;

use plotters::coord::combinators::IntoLogRange;
use plotters::coord::ranged1d::{AsRangedCoord, Ranged, ValueFormatter};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::{Figure, LineStyle, Panel, Series};
use crate::error::{Result, SimError};
use crate::numfmt::sig;

/// Width of a figure with one or two columns, in pixels.
const WIDTH: u32 = 900;
/// Minimum width of one column when there are more than two.
const COLUMN_WIDTH: u32 = 450;
/// Height of one row of panels.
const ROW_HEIGHT: u32 = 320;
/// Height reserved for the figure title.
const TITLE_HEIGHT: u32 = 40;
const FONT: &str = "sans-serif";

/// Distinct series colours (the "tab10" palette).
const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];
const REFERENCE: RGBColor = RGBColor(90, 90, 90);
const MARKER: RGBColor = RGBColor(20, 20, 20);

/// Checks the file stem, renders the figure and writes it to `path`.
pub(super) fn write_svg(fig: &Figure, path: &Path) -> Result<()> {
    check_name(&fig.name).map_err(|reason| SimError::Plot {
        path: path.to_path_buf(),
        reason,
    })?;
    let svg = render(fig, path)?;
    std::fs::write(path, svg).map_err(|e| SimError::io(path, e))
}

/// A figure name must be a plain file stem.
fn check_name(name: &str) -> std::result::Result<(), String> {
    let ok = !name.is_empty()
        && !name.starts_with('.')
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "figure name {name:?} is not a file stem (use letters, digits, '-', '_', '.')"
        ))
    }
}

/// Renders the figure to an SVG string.
pub(super) fn render(fig: &Figure, path: &Path) -> Result<String> {
    let plot_err = |reason: String| SimError::Plot {
        path: path.to_path_buf(),
        reason,
    };
    let columns = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(columns).max(1);
    let width = WIDTH.max(COLUMN_WIDTH * columns as u32);
    let height = TITLE_HEIGHT + ROW_HEIGHT * rows as u32;
    let mut out = String::new();
    {
        let root = SVGBackend::with_string(&mut out, (width, height)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| plot_err(e.to_string()))?;
        let body = root
            .titled(&fig.title, (FONT, 22).into_font().color(&BLACK))
            .map_err(|e| plot_err(e.to_string()))?;
        let areas = body.split_evenly((rows, columns));
        for (panel, area) in fig.panels.iter().zip(areas.iter()) {
            draw_panel(area, panel).map_err(&plot_err)?;
        }
        root.present().map_err(|e| plot_err(e.to_string()))?;
    }
    Ok(out)
}

/// One axis: its visible range and whether it is logarithmic.
#[derive(Debug, Clone, Copy)]
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    /// Whether `v` can be shown on this kind of axis at all.
    fn accepts(&self, v: f64) -> bool {
        v.is_finite() && (!self.log || v > 0.0)
    }
    /// The coordinate in which the axis is linear.
    fn t(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }
    fn inv(&self, t: f64) -> f64 {
        if self.log {
            10f64.powf(t)
        } else {
            t
        }
    }
    fn contains(&self, v: f64) -> bool {
        self.accepts(v) && v >= self.lo && v <= self.hi
    }

    /// Fits the axis to `values` (ignoring those it cannot show), or uses
    /// `fixed` when it is a usable range; pads empty and constant ranges.
    fn fit(values: impl Iterator<Item = f64>, log: bool, fixed: Option<(f64, f64)>) -> Axis {
        let probe = Axis {
            lo: 0.0,
            hi: 0.0,
            log,
        };
        if let Some((a, b)) = fixed {
            let (lo, hi) = if a <= b { (a, b) } else { (b, a) };
            if probe.accepts(lo) && probe.accepts(hi) && lo < hi {
                return Axis { lo, hi, log };
            }
        }
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for v in values.filter(|v| probe.accepts(*v)) {
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let (lo, hi) = if lo > hi {
            if log {
                (1.0, 10.0)
            } else {
                (0.0, 1.0)
            }
        } else if log {
            let (tl, th) = (lo.log10(), hi.log10());
            let pad = if th - tl < 1e-9 {
                0.3
            } else {
                0.04 * (th - tl)
            };
            (10f64.powf(tl - pad), 10f64.powf(th + pad))
        } else {
            let span = hi - lo;
            let pad = if span <= 1e-12 * lo.abs().max(hi.abs()) || span == 0.0 {
                (0.1 * lo.abs())
                    .max(1e-9)
                    .max(if lo == 0.0 { 1.0 } else { 0.0 })
            } else {
                0.05 * span
            };
            (lo - pad, hi + pad)
        };
        Axis { lo, hi, log }
    }
}

/// Splits a series into visible polylines (in data coordinates): breaks at
/// points the axes cannot show and clips segments to the visible box.
fn polylines(s: &Series, xa: Axis, ya: Axis) -> Vec<Vec<(f64, f64)>> {
    let mut lines = Vec::new();
    let mut cur: Vec<(f64, f64)> = Vec::new();
    let mut prev: Option<(f64, f64)> = None;
    let flush = |cur: &mut Vec<(f64, f64)>, lines: &mut Vec<Vec<(f64, f64)>>| {
        if !cur.is_empty() {
            lines.push(std::mem::take(cur));
        }
    };
    let box_t = (xa.t(xa.lo), xa.t(xa.hi), ya.t(ya.lo), ya.t(ya.hi));
    let back = |(tx, ty): (f64, f64)| (xa.inv(tx), ya.inv(ty));
    for (&x, &y) in s.x.iter().zip(s.y.iter()) {
        if !(xa.accepts(x) && ya.accepts(y)) {
            flush(&mut cur, &mut lines);
            prev = None;
            continue;
        }
        let p = (xa.t(x), ya.t(y));
        match prev {
            None => {
                if xa.contains(x) && ya.contains(y) {
                    cur.push((x, y));
                }
            }
            Some(q) => match clip(q, p, box_t) {
                None => flush(&mut cur, &mut lines),
                Some((a, b)) => {
                    if a != q || cur.is_empty() {
                        flush(&mut cur, &mut lines);
                        cur.push(back(a));
                    }
                    cur.push(if b == p { (x, y) } else { back(b) });
                    if b != p {
                        flush(&mut cur, &mut lines);
                    }
                }
            },
        }
        prev = Some(p);
    }
    flush(&mut cur, &mut lines);
    lines
}

/// Liang-Barsky clipping of the segment `p0 -> p1` to the box
/// `(xmin, xmax, ymin, ymax)`; `None` when no part of it is visible.
fn clip(
    p0: (f64, f64),
    p1: (f64, f64),
    (xmin, xmax, ymin, ymax): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (p1.0 - p0.0, p1.1 - p0.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, p0.0 - xmin),
        (dx, xmax - p0.0),
        (-dy, p0.1 - ymin),
        (dy, ymax - p0.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return None;
    }
    let at = |t: f64| {
        if t == 0.0 {
            p0
        } else if t == 1.0 {
            p1
        } else {
            (p0.0 + t * dx, p0.1 + t * dy)
        }
    };
    Some((at(t0), at(t1)))
}

/// Chooses the axis kinds and draws the panel.
fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    panel: &Panel,
) -> std::result::Result<(), String> {
    // Only points that the axes can show (both coordinates) set the range.
    let kinds = (
        Axis {
            lo: 0.0,
            hi: 0.0,
            log: panel.log_x,
        },
        Axis {
            lo: 0.0,
            hi: 0.0,
            log: panel.log_y,
        },
    );
    let shown = || {
        panel.series.iter().flat_map(|s| {
            s.x.iter()
                .zip(s.y.iter())
                .filter(|(x, y)| kinds.0.accepts(**x) && kinds.1.accepts(**y))
        })
    };
    let xs = shown()
        .map(|(x, _)| *x)
        .chain(panel.vlines.iter().map(|l| l.0))
        .chain(panel.markers.iter().map(|m| m.x));
    let ys = shown()
        .map(|(_, y)| *y)
        .chain(panel.hlines.iter().map(|l| l.0))
        .chain(panel.markers.iter().map(|m| m.y));
    let xa = Axis::fit(xs, panel.log_x, panel.x_range);
    let ya = Axis::fit(ys, panel.log_y, panel.y_range);
    let (xr, yr) = (xa.lo..xa.hi, ya.lo..ya.hi);
    match (xa.log, ya.log) {
        (false, false) => draw_on(area, panel, xa, ya, xr, yr),
        (true, false) => draw_on(area, panel, xa, ya, xr.log_scale(), yr),
        (false, true) => draw_on(area, panel, xa, ya, xr, yr.log_scale()),
        (true, true) => draw_on(area, panel, xa, ya, xr.log_scale(), yr.log_scale()),
    }
}

/// Draws the panel on axes of the given kinds.
fn draw_on<X, Y>(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    panel: &Panel,
    xa: Axis,
    ya: Axis,
    x_spec: X,
    y_spec: Y,
) -> std::result::Result<(), String>
where
    X: AsRangedCoord<Value = f64>,
    Y: AsRangedCoord<Value = f64>,
    X::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y::CoordDescType: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 17).into_font().color(&BLACK))
        .margin(10)
        .x_label_area_size(48)
        .y_label_area_size(78)
        .build_cartesian_2d(x_spec, y_spec)
        .map_err(e)?;
    let fmt = |v: &f64| sig(*v, 4);
    chart
        .configure_mesh()
        .x_desc(panel.x_label.as_str())
        .y_desc(panel.y_label.as_str())
        .x_label_formatter(&fmt)
        .y_label_formatter(&fmt)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .max_light_lines(4)
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(e)?;

    let reference = ShapeStyle::from(&REFERENCE).stroke_width(1);
    let small = (FONT, 13).into_font().color(&REFERENCE);
    for (y, label) in &panel.hlines {
        if !ya.contains(*y) {
            continue;
        }
        chart
            .draw_series(DashedLineSeries::new(
                [(xa.lo, *y), (xa.hi, *y)],
                6,
                4,
                reference,
            ))
            .map_err(e)?;
        let style = small.clone().pos(Pos::new(HPos::Right, VPos::Bottom));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((xa.hi, *y)) + Text::new(label.clone(), (-4, -3), style),
            ))
            .map_err(e)?;
    }
    for (x, label) in &panel.vlines {
        if !xa.contains(*x) {
            continue;
        }
        chart
            .draw_series(DashedLineSeries::new(
                [(*x, ya.lo), (*x, ya.hi)],
                6,
                4,
                reference,
            ))
            .map_err(e)?;
        let style = small.clone().pos(Pos::new(HPos::Left, VPos::Top));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((*x, ya.hi)) + Text::new(label.clone(), (4, 4), style),
            ))
            .map_err(e)?;
    }

    for (i, s) in panel.series.iter().enumerate() {
        let color = PALETTE[i % PALETTE.len()];
        let style = ShapeStyle::from(&color).stroke_width(2);
        let lines = polylines(s, xa, ya);
        let anno = match s.style {
            LineStyle::Points => chart.draw_series(
                lines
                    .iter()
                    .flatten()
                    .map(|&p| Circle::new(p, 3, style.filled())),
            ),
            LineStyle::Solid => {
                chart.draw_series(lines.iter().map(|l| PathElement::new(l.clone(), style)))
            }
            LineStyle::Dashed | LineStyle::Dotted => {
                let (dash, gap) = if s.style == LineStyle::Dashed {
                    (8, 5)
                } else {
                    (2, 4)
                };
                let mut last = None;
                for l in &lines {
                    last = Some(
                        chart
                            .draw_series(DashedLineSeries::new(l.clone(), dash, gap, style))
                            .map_err(e)?,
                    );
                }
                match last {
                    Some(anno) => Ok(anno),
                    None => chart.draw_series(std::iter::empty::<PathElement<(f64, f64)>>()),
                }
            }
        }
        .map_err(e)?;
        if !s.label.is_empty() {
            let (k, st) = legend_strokes(s.style, style);
            let seg = move |(a, b): (i32, i32)| PathElement::new(vec![(a, 0), (b, 0)], st);
            anno.label(s.label.as_str()).legend(move |(x, y)| {
                EmptyElement::at((x, y)) + seg(k[0]) + seg(k[1]) + seg(k[2]) + seg(k[3])
            });
        }
    }

    for m in &panel.markers {
        if !(xa.contains(m.x) && ya.contains(m.y)) {
            continue;
        }
        let style = (FONT, 13)
            .into_font()
            .color(&MARKER)
            .pos(Pos::new(HPos::Left, VPos::Bottom));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at((m.x, m.y))
                    + Circle::new((0, 0), 4, ShapeStyle::from(&MARKER).filled())
                    + Text::new(m.label.clone(), (6, -4), style),
            ))
            .map_err(e)?;
    }

    if panel.series.iter().any(|s| !s.label.is_empty()) {
        chart
            .configure_series_labels()
            .position(legend_corner(panel, xa, ya))
            .background_style(WHITE.mix(0.85))
            .border_style(RGBColor(180, 180, 180))
            .label_font((FONT, 14))
            .draw()
            .map_err(e)?;
    }
    Ok(())
}

/// The corner (or middle of a side) of the panel that holds the fewest
/// data points, for the legend (upper right when there is a tie).
fn legend_corner(panel: &Panel, xa: Axis, ya: Axis) -> SeriesLabelPosition {
    let mut count = [0usize; 6]; // UR, UL, LR, LL, MR, ML
    let unit = |a: Axis, v: f64| (a.t(v) - a.t(a.lo)) / (a.t(a.hi) - a.t(a.lo));
    for s in &panel.series {
        for (&x, &y) in s.x.iter().zip(s.y.iter()) {
            if !(xa.contains(x) && ya.contains(y)) {
                continue;
            }
            let (u, v) = (unit(xa, x), unit(ya, y));
            let (right, left) = (usize::from(u > 0.55), usize::from(u < 0.45));
            if v > 0.6 {
                count[0] += right;
                count[1] += left;
            }
            if v < 0.4 {
                count[2] += right;
                count[3] += left;
            }
            if (0.25..0.75).contains(&v) {
                count[4] += right;
                count[5] += left;
            }
        }
    }
    let best = (0..6).min_by_key(|&i| (count[i], i)).unwrap_or(0);
    match best {
        1 => SeriesLabelPosition::UpperLeft,
        2 => SeriesLabelPosition::LowerRight,
        3 => SeriesLabelPosition::LowerLeft,
        4 => SeriesLabelPosition::MiddleRight,
        5 => SeriesLabelPosition::MiddleLeft,
        _ => SeriesLabelPosition::UpperRight,
    }
}

/// The legend's sample of a series style, 20 px wide: four short strokes
/// (repeated where fewer are needed; a thick short stroke stands for a
/// point marker) and their style.
fn legend_strokes(kind: LineStyle, style: ShapeStyle) -> ([(i32, i32); 4], ShapeStyle) {
    match kind {
        LineStyle::Solid => ([(0, 20); 4], style),
        LineStyle::Dashed => ([(0, 8), (12, 20), (12, 20), (12, 20)], style),
        LineStyle::Dotted => ([(0, 2), (6, 8), (12, 14), (18, 20)], style),
        LineStyle::Points => ([(8, 12); 4], style.stroke_width(6)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn series(x: Vec<f64>, y: Vec<f64>) -> Series {
        Series {
            label: "s".into(),
            x,
            y,
            style: LineStyle::Solid,
        }
    }

    #[test]
    fn nan_breaks_a_line_and_log_axes_skip_non_positive() {
        let lin = Axis::fit([0.0, 10.0].into_iter(), false, None);
        let s = series(
            vec![0.0, 1.0, 2.0, 3.0, 4.0],
            vec![1.0, 2.0, f64::NAN, 3.0, 4.0],
        );
        let lines = polylines(&s, lin, lin);
        assert_eq!(lines.len(), 2);
        assert_eq!(lines[0], vec![(0.0, 1.0), (1.0, 2.0)]);
        let log = Axis::fit([1.0, 100.0].into_iter(), true, None);
        let s = series(vec![-1.0, 0.0, 1.0, 10.0], vec![1.0, 1.0, 2.0, 3.0]);
        let lines = polylines(&s, log, lin);
        assert_eq!(lines, vec![vec![(1.0, 2.0), (10.0, 3.0)]]);
    }

    #[test]
    fn segments_are_clipped_to_a_fixed_range() {
        let a = Axis::fit(std::iter::empty(), false, Some((0.0, 1.0)));
        let s = series(vec![0.5, 1.5], vec![0.5, 0.5]);
        assert_eq!(polylines(&s, a, a), vec![vec![(0.5, 0.5), (1.0, 0.5)]]);
        let s = series(vec![2.0, 3.0], vec![0.5, 0.5]);
        assert!(polylines(&s, a, a).is_empty());
    }

    #[test]
    fn constant_and_empty_data_get_padded_ranges() {
        let a = Axis::fit([2.0, 2.0].into_iter(), false, None);
        assert!(a.lo < 2.0 && a.hi > 2.0);
        let a = Axis::fit([0.0].into_iter(), false, None);
        assert!(a.lo < 0.0 && a.hi > 0.0);
        let a = Axis::fit([f64::NAN].into_iter(), true, None);
        assert!(a.lo > 0.0 && a.lo < a.hi);
        let a = Axis::fit([5.0].into_iter(), true, Some((-1.0, 3.0)));
        assert!(
            a.lo < 5.0 && a.hi > 5.0,
            "unusable fixed log range falls back"
        );
    }

    #[test]
    fn names_must_be_file_stems() {
        assert!(check_name("fig-3.2_a").is_ok());
        for bad in ["", ".hidden", "a/b", "../x", "a b"] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
    }
}
