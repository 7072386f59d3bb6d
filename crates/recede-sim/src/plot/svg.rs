//! Laying out and drawing a [`Figure`] as SVG.
//!
//! The writer lays every panel out first ([`layout`]): the axis ranges and
//! ticks (see [`super::ticks`]), the plot box, the legend's place and the
//! box of every piece of text, all in pixels. Drawing only writes that
//! layout out. The rules, the same for every figure:
//!
//! - **ticks** round away floating-point noise and never collide (their
//!   labels are measured, [`super::ticks::text_width`]);
//! - **legend** inside the plot box only where it covers no data (no line
//!   segment, point, marker or label), tried in the order upper right,
//!   upper left, lower right, lower left, middle right, middle left, top
//!   and bottom centre; otherwise in a strip above the plot box, outside
//!   the data;
//! - **colours** follow the series label across the whole figure, so one
//!   series keeps its colour in every panel;
//! - **log axes** widen to the enclosing labelled ticks, so the labels
//!   cover the data;
//! - **text** stays inside the figure: marker labels flip to the left of
//!   their point at the right edge, titles shrink to fit.
//!
//! Text is written as `<text>` elements (font-family `sans-serif`); no
//! font files are needed.

use std::fmt::Write as _;
use std::path::Path;

use super::ticks::{linear_ticks, log_ticks, text_width, Tick};
use super::{Figure, LineStyle, Panel, Series};
use crate::error::{Result, SimError};

/// Width of a figure with one or two columns, in pixels.
const WIDTH: f64 = 900.0;
/// Minimum width of one column when there are more than two.
const COLUMN_WIDTH: f64 = 450.0;
/// Height of one row of panels.
const ROW_HEIGHT: f64 = 320.0;
/// Height reserved for the figure title.
const TITLE_HEIGHT: f64 = 40.0;
/// Font sizes (px).
const TITLE_FONT: f64 = 22.0;
const CAPTION_FONT: f64 = 17.0;
const TICK_FONT: f64 = 14.0;
const DESC_FONT: f64 = 15.0;
const SMALL_FONT: f64 = 13.0;
const LEGEND_FONT: f64 = 14.0;
/// Height of one legend entry.
const LEGEND_ROW: f64 = 19.0;
/// Length of a legend's line sample.
const SAMPLE: f64 = 24.0;

/// Distinct series colours (the "tab10" palette).
const PALETTE: [&str; 10] = [
    "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f",
    "#bcbd22", "#17becf",
];
const REFERENCE: &str = "#5a5a5a";
const MARKER: &str = "#141414";

/// An axis-aligned box in pixels, `x0 <= x1`, `y0 <= y1` (y grows down).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Left.
    pub x0: f64,
    /// Top.
    pub y0: f64,
    /// Right.
    pub x1: f64,
    /// Bottom.
    pub y1: f64,
}

impl Rect {
    fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Rect {
        Rect {
            x0: x0.min(x1),
            y0: y0.min(y1),
            x1: x0.max(x1),
            y1: y0.max(y1),
        }
    }

    /// Whether the two boxes share interior points.
    pub fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    /// Whether `(x, y)` is inside (or on the edge).
    pub fn contains(&self, (x, y): (f64, f64)) -> bool {
        x >= self.x0 && x <= self.x1 && y >= self.y0 && y <= self.y1
    }

    /// Whether the segment `a -> b` passes through the box.
    pub fn meets_segment(&self, a: (f64, f64), b: (f64, f64)) -> bool {
        clip(a, b, (self.x0, self.x1, self.y0, self.y1)).is_some()
    }

    /// `self` grown by `d` on every side.
    fn grow(&self, d: f64) -> Rect {
        Rect::new(self.x0 - d, self.y0 - d, self.x1 + d, self.y1 + d)
    }
}

/// How a text is anchored at its point.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Anchor {
    Start,
    Middle,
    End,
}

/// A text placed in the figure.
#[derive(Debug, Clone, PartialEq)]
struct Text {
    x: f64,
    y: f64,
    text: String,
    size: f64,
    anchor: Anchor,
    /// Rotated by -90 degrees about `(x, y)`.
    vertical: bool,
    color: &'static str,
}

impl Text {
    /// The box the text covers (baseline at `y`; ascent 0.8 em, descent 0.25 em).
    fn rect(&self) -> Rect {
        let w = text_width(&self.text, self.size);
        let (a, d) = (0.8 * self.size, 0.25 * self.size);
        let (s, e) = match self.anchor {
            Anchor::Start => (0.0, w),
            Anchor::Middle => (-0.5 * w, 0.5 * w),
            Anchor::End => (-w, 0.0),
        };
        if self.vertical {
            // Rotated -90 deg: the text runs upward from (x, y).
            Rect::new(self.x - a, self.y - e, self.x + d, self.y - s)
        } else {
            Rect::new(self.x + s, self.y - a, self.x + e, self.y + d)
        }
    }
}

/// The pixel layout of one panel: what the drawing writes and the tests
/// check.
#[derive(Debug, Clone, PartialEq)]
pub struct PanelLayout {
    /// The plot box (the data area).
    pub plot: Rect,
    /// The x ticks with the boxes of their labels.
    pub x_ticks: Vec<(Tick, Rect)>,
    /// The y ticks with the boxes of their labels.
    pub y_ticks: Vec<(Tick, Rect)>,
    /// The legend box, if the panel has labelled series.
    pub legend: Option<Rect>,
    /// Whether the legend sits inside the plot box (else in a strip above).
    pub legend_inside: bool,
    /// The visible data of every series as pixel polylines (points series
    /// as one-point polylines).
    pub data: Vec<Vec<(f64, f64)>>,
    /// The boxes of every other text (title, axis labels, reference-line
    /// and marker labels, legend entries).
    pub texts: Vec<Rect>,
    xa: Axis,
    ya: Axis,
    texts_full: Vec<Text>,
    legend_entries: Vec<(usize, String, LineStyle)>,
    colors: Vec<usize>,
}

impl PanelLayout {
    /// The pixel position of the data point `(x, y)`, if the axes show it.
    pub fn to_px(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        if !(self.xa.accepts(x) && self.ya.accepts(y)) {
            return None;
        }
        Some(self.px((x, y)))
    }

    fn px(&self, (x, y): (f64, f64)) -> (f64, f64) {
        let p = self.plot;
        let u = (self.xa.t(x) - self.xa.t(self.xa.lo))
            / (self.xa.t(self.xa.hi) - self.xa.t(self.xa.lo));
        let v = (self.ya.t(y) - self.ya.t(self.ya.lo))
            / (self.ya.t(self.ya.hi) - self.ya.t(self.ya.lo));
        (p.x0 + u * (p.x1 - p.x0), p.y1 - v * (p.y1 - p.y0))
    }
}

/// The layout of a whole figure.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureLayout {
    /// Width in pixels.
    pub width: f64,
    /// Height in pixels.
    pub height: f64,
    /// The box of the figure title.
    pub title: Rect,
    /// The panels, in order.
    pub panels: Vec<PanelLayout>,
    title_text: Text,
}

impl FigureLayout {
    /// What a reader would see as a defect, in words: tick labels of one
    /// axis that touch, text outside the figure, a legend inside the plot
    /// box over a data point or line, a legend strip over the plot box.
    /// Empty for a clean figure. Text boxes are the estimates of
    /// [`text_width`](super::text_width) (DejaVu Sans widths, wide).
    pub fn defects(&self) -> Vec<String> {
        let mut out = Vec::new();
        let fig = Rect::new(0.0, 0.0, self.width, self.height);
        let inside = |r: &Rect| {
            r.x0 >= fig.x0 - 0.5
                && r.x1 <= fig.x1 + 0.5
                && r.y0 >= fig.y0 - 0.5
                && r.y1 <= fig.y1 + 0.5
        };
        if !inside(&self.title) {
            out.push("the figure title runs outside the figure".to_string());
        }
        for (i, p) in self.panels.iter().enumerate() {
            for (axis, ticks) in [("x", &p.x_ticks), ("y", &p.y_ticks)] {
                for w in ticks.windows(2) {
                    if w[0].1.overlaps(&w[1].1) {
                        out.push(format!(
                            "panel {i}: {axis} tick labels {:?} and {:?} collide",
                            w[0].0.label, w[1].0.label
                        ));
                    }
                }
                for (t, r) in ticks.iter() {
                    if !inside(r) {
                        out.push(format!(
                            "panel {i}: {axis} tick label {:?} is cut at the edge",
                            t.label
                        ));
                    }
                }
            }
            for r in &p.texts {
                if !inside(r) {
                    out.push(format!(
                        "panel {i}: a text at ({:.0}, {:.0}) is cut at the edge",
                        r.x0, r.y0
                    ));
                }
            }
            if let Some(l) = p.legend {
                if p.legend_inside {
                    let hit = p.data.iter().any(|line| match line.as_slice() {
                        [q] => l.contains(*q),
                        pts => pts.windows(2).any(|s| l.meets_segment(s[0], s[1])),
                    });
                    if hit {
                        out.push(format!("panel {i}: the legend covers data"));
                    }
                } else if l.overlaps(&p.plot) {
                    out.push(format!("panel {i}: the legend strip overlaps the plot"));
                }
            }
        }
        out
    }
}

/// Checks the file stem, renders the figure and writes it to `path`.
pub(super) fn write_svg(fig: &Figure, path: &Path) -> Result<()> {
    check_name(&fig.name).map_err(|reason| SimError::Plot {
        path: path.to_path_buf(),
        reason,
    })?;
    let svg = render(fig, path)?;
    crate::atomic::write_atomic(path, svg.as_bytes())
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

/// The colour index of every series of every panel: one per distinct label
/// across the figure, in order of first appearance (unlabelled series get
/// their own).
fn colours(fig: &Figure) -> Vec<Vec<usize>> {
    let mut seen: Vec<String> = Vec::new();
    fig.panels
        .iter()
        .enumerate()
        .map(|(pi, p)| {
            p.series
                .iter()
                .enumerate()
                .map(|(si, s)| {
                    let key = if s.label.is_empty() {
                        format!("\u{0}{pi}:{si}")
                    } else {
                        s.label.clone()
                    };
                    match seen.iter().position(|k| *k == key) {
                        Some(i) => i,
                        None => {
                            seen.push(key);
                            seen.len() - 1
                        }
                    }
                })
                .collect()
        })
        .collect()
}

/// A text no wider than `max`: the font shrinks down to 10 px to fit.
fn fitted(text: &str, size: f64, max: f64) -> f64 {
    let w = text_width(text, size);
    if w <= max || w == 0.0 {
        size
    } else {
        (size * max / w).max(10.0)
    }
}

/// Lays the figure out.
pub(super) fn layout(fig: &Figure) -> FigureLayout {
    let columns = fig.columns.max(1);
    let rows = fig.panels.len().div_ceil(columns).max(1);
    let width = WIDTH.max(COLUMN_WIDTH * columns as f64);
    let height = TITLE_HEIGHT + ROW_HEIGHT * rows as f64;
    let cell_w = width / columns as f64;
    let colors = colours(fig);
    let title_text = Text {
        x: 0.5 * width,
        y: 28.0,
        text: fig.title.clone(),
        size: fitted(&fig.title, TITLE_FONT, width - 20.0),
        anchor: Anchor::Middle,
        vertical: false,
        color: "#000",
    };
    let panels = fig
        .panels
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (r, c) = (i / columns, i % columns);
            let area = Rect::new(
                c as f64 * cell_w,
                TITLE_HEIGHT + r as f64 * ROW_HEIGHT,
                (c + 1) as f64 * cell_w,
                TITLE_HEIGHT + (r + 1) as f64 * ROW_HEIGHT,
            );
            layout_panel(p, area, colors[i].clone())
        })
        .collect();
    FigureLayout {
        width,
        height,
        title: title_text.rect(),
        panels,
        title_text,
    }
}

/// The ticks of one axis over its length, widening a log axis (when its
/// range is not fixed) to the enclosing labelled ticks.
fn axis_ticks(a: &mut Axis, fixed: bool, length: f64, horizontal: bool) -> Vec<Tick> {
    if a.log {
        let (lo, hi, t) = log_ticks(a.lo, a.hi, length, horizontal, TICK_FONT);
        if fixed {
            t.into_iter()
                .filter(|t| t.value >= a.lo * (1.0 - 1e-9) && t.value <= a.hi * (1.0 + 1e-9))
                .collect()
        } else {
            a.lo = lo;
            a.hi = hi;
            t
        }
    } else {
        linear_ticks(a.lo, a.hi, length, horizontal, TICK_FONT)
    }
}

fn layout_panel(panel: &Panel, area: Rect, colors: Vec<usize>) -> PanelLayout {
    let (xa0, ya0) = fit_axes(panel);
    let caption = Text {
        x: 0.5 * (area.x0 + area.x1),
        y: area.y0 + 10.0 + CAPTION_FONT,
        text: panel.title.clone(),
        size: fitted(&panel.title, CAPTION_FONT, area.x1 - area.x0 - 10.0),
        anchor: Anchor::Middle,
        vertical: false,
        color: "#000",
    };
    let entries: Vec<(usize, String, LineStyle)> = panel
        .series
        .iter()
        .zip(&colors)
        .filter(|(s, _)| !s.label.is_empty())
        .map(|(s, &c)| (c, s.label.clone(), s.style))
        .collect();
    let legend_w = entries
        .iter()
        .map(|(_, l, _)| text_width(l, LEGEND_FONT))
        .fold(0.0, f64::max)
        + SAMPLE
        + 22.0;
    let legend_h = entries.len() as f64 * LEGEND_ROW + 8.0;

    // First without a legend strip; then, if no inside spot is free, with one.
    let mut strip = 0.0;
    let mut strip_rows: Vec<Vec<usize>> = Vec::new();
    loop {
        let top = area.y0 + 10.0 + CAPTION_FONT + 10.0 + strip;
        let bottom = area.y1 - 50.0;
        let mut ya = ya0;
        let y_ticks = axis_ticks(&mut ya, panel.y_range.is_some(), bottom - top, false);
        let ytw = y_ticks
            .iter()
            .map(|t| text_width(&t.label, TICK_FONT))
            .fold(0.0, f64::max);
        let left = area.x0 + 8.0 + DESC_FONT + 8.0 + ytw + 6.0;
        let mut right = area.x1 - 14.0;
        let mut xa = xa0;
        let mut x_ticks = axis_ticks(&mut xa, panel.x_range.is_some(), right - left, true);
        // The last x label is centred on its tick: keep its right half inside the area.
        if let Some(t) = x_ticks.last() {
            let half = 0.5 * text_width(&t.label, TICK_FONT);
            let u = (xa.t(t.value) - xa.t(xa.lo)) / (xa.t(xa.hi) - xa.t(xa.lo));
            let over = left + u * (right - left) + half - (area.x1 - 4.0);
            if over > 0.0 {
                right -= over / u.max(0.5);
                let mut xb = xa0;
                x_ticks = axis_ticks(&mut xb, panel.x_range.is_some(), right - left, true);
                xa = xb;
            }
        }
        let plot = Rect::new(left, top, right, bottom);
        let mut l = PanelLayout {
            plot,
            x_ticks: Vec::new(),
            y_ticks: Vec::new(),
            legend: None,
            legend_inside: false,
            data: Vec::new(),
            texts: Vec::new(),
            xa,
            ya,
            texts_full: Vec::new(),
            legend_entries: entries.clone(),
            colors: colors.clone(),
        };
        l.data = panel
            .series
            .iter()
            .flat_map(|s| {
                let lines = polylines(s, xa, ya);
                let lines: Vec<Vec<(f64, f64)>> = if s.style == LineStyle::Points {
                    lines.into_iter().flatten().map(|p| vec![p]).collect()
                } else {
                    lines
                };
                lines
                    .into_iter()
                    .map(|line| line.into_iter().map(|p| l.px(p)).collect::<Vec<_>>())
                    .collect::<Vec<_>>()
            })
            .collect();
        for t in &x_ticks {
            let (px, _) = l.px((
                t.value,
                ya.lo.max(if ya.log { f64::MIN_POSITIVE } else { ya.lo }),
            ));
            let text = Text {
                x: px,
                y: bottom + 6.0 + 0.8 * TICK_FONT,
                text: t.label.clone(),
                size: TICK_FONT,
                anchor: Anchor::Middle,
                vertical: false,
                color: "#222",
            };
            l.x_ticks.push((t.clone(), text.rect()));
            l.texts_full.push(text);
        }
        for t in &y_ticks {
            let (_, py) = l.px((xa.lo, t.value));
            let text = Text {
                x: left - 6.0,
                y: py + 0.3 * TICK_FONT,
                text: t.label.clone(),
                size: TICK_FONT,
                anchor: Anchor::End,
                vertical: false,
                color: "#222",
            };
            l.y_ticks.push((t.clone(), text.rect()));
            l.texts_full.push(text);
        }
        let mut others = vec![caption.clone()];
        others.push(Text {
            x: 0.5 * (left + right),
            y: bottom + 6.0 + TICK_FONT + 6.0 + 0.8 * DESC_FONT,
            text: panel.x_label.clone(),
            size: fitted(&panel.x_label, DESC_FONT, right - left),
            anchor: Anchor::Middle,
            vertical: false,
            color: "#000",
        });
        others.push(Text {
            x: area.x0 + 8.0 + 0.8 * DESC_FONT,
            y: 0.5 * (top + bottom),
            text: panel.y_label.clone(),
            size: fitted(&panel.y_label, DESC_FONT, bottom - top),
            anchor: Anchor::Middle,
            vertical: true,
            color: "#000",
        });
        let mut obstacles: Vec<Rect> = Vec::new();
        for (y, label) in &panel.hlines {
            if ya.contains(*y) && !label.is_empty() {
                let (_, py) = l.px((xa.lo, *y));
                // Above the line, or below it when the line runs along the top of the box.
                let above = py - 3.0 - 0.8 * SMALL_FONT >= top;
                let t = Text {
                    x: right - 4.0,
                    y: if above {
                        py - 3.0
                    } else {
                        py + 3.0 + 0.8 * SMALL_FONT
                    },
                    text: label.clone(),
                    size: SMALL_FONT,
                    anchor: Anchor::End,
                    vertical: false,
                    color: REFERENCE,
                };
                obstacles.push(t.rect());
                others.push(t);
            }
        }
        for (x, label) in &panel.vlines {
            if xa.contains(*x) && !label.is_empty() {
                let (px, _) = l.px((*x, ya.lo));
                let w = text_width(label, SMALL_FONT);
                let left_side = px + 4.0 + w > right;
                let t = Text {
                    x: if left_side { px - 4.0 } else { px + 4.0 },
                    y: top + 4.0 + 0.8 * SMALL_FONT,
                    text: label.clone(),
                    size: SMALL_FONT,
                    anchor: if left_side {
                        Anchor::End
                    } else {
                        Anchor::Start
                    },
                    vertical: false,
                    color: REFERENCE,
                };
                obstacles.push(t.rect());
                others.push(t);
            }
        }
        for m in &panel.markers {
            if !(xa.contains(m.x) && ya.contains(m.y)) {
                continue;
            }
            let (px, py) = l.px((m.x, m.y));
            obstacles.push(Rect::new(px - 4.0, py - 4.0, px + 4.0, py + 4.0));
            if m.label.is_empty() {
                continue;
            }
            let w = text_width(&m.label, SMALL_FONT);
            let flip = px + 6.0 + w > right;
            let y = (py - 4.0).clamp(top + 0.8 * SMALL_FONT + 2.0, bottom - 2.0);
            let t = Text {
                x: if flip { px - 6.0 } else { px + 6.0 },
                y,
                text: m.label.clone(),
                size: SMALL_FONT,
                anchor: if flip { Anchor::End } else { Anchor::Start },
                vertical: false,
                color: MARKER,
            };
            obstacles.push(t.rect());
            others.push(t);
        }
        // The legend.
        if !entries.is_empty() && strip == 0.0 {
            let inset = 6.0;
            let (w, h) = (legend_w, legend_h);
            let (cx, cy) = (0.5 * (left + right - w), 0.5 * (top + bottom - h));
            let candidates = [
                (right - inset - w, top + inset),
                (left + inset, top + inset),
                (right - inset - w, bottom - inset - h),
                (left + inset, bottom - inset - h),
                (right - inset - w, cy),
                (left + inset, cy),
                (cx, top + inset),
                (cx, bottom - inset - h),
            ];
            let free = |r: &Rect| {
                r.x0 >= left
                    && r.x1 <= right
                    && r.y0 >= top
                    && r.y1 <= bottom
                    && !obstacles.iter().any(|o| o.overlaps(r))
                    && !l.data.iter().any(|line| match line.as_slice() {
                        [p] => r.grow(3.0).contains(*p),
                        pts => pts
                            .windows(2)
                            .any(|s| r.grow(1.5).meets_segment(s[0], s[1])),
                    })
            };
            match candidates
                .iter()
                .map(|&(x, y)| Rect::new(x, y, x + w, y + h))
                .find(|r| free(r))
            {
                Some(r) => {
                    l.legend = Some(r);
                    l.legend_inside = true;
                }
                None => {
                    // A strip above the plot box: entries in rows that fit its width.
                    strip_rows = strip_layout(&entries, right - left);
                    strip = strip_rows.len() as f64 * LEGEND_ROW + 8.0;
                    continue;
                }
            }
        } else if !entries.is_empty() {
            let y0 = top - strip - 2.0;
            l.legend = Some(Rect::new(left, y0, right, y0 + strip - 4.0));
        }
        // Legend entry texts.
        if let Some(r) = l.legend {
            if l.legend_inside {
                for (k, (_, label, _)) in entries.iter().enumerate() {
                    others.push(Text {
                        x: r.x0 + 8.0 + SAMPLE + 6.0,
                        y: r.y0 + 4.0 + k as f64 * LEGEND_ROW + 0.75 * LEGEND_ROW,
                        text: label.clone(),
                        size: LEGEND_FONT,
                        anchor: Anchor::Start,
                        vertical: false,
                        color: "#222",
                    });
                }
            } else {
                for (row, idx) in strip_rows.iter().enumerate() {
                    let mut x = r.x0 + 4.0;
                    for &k in idx {
                        let label = &entries[k].1;
                        others.push(Text {
                            x: x + SAMPLE + 6.0,
                            y: r.y0 + 4.0 + row as f64 * LEGEND_ROW + 0.75 * LEGEND_ROW,
                            text: label.clone(),
                            size: LEGEND_FONT,
                            anchor: Anchor::Start,
                            vertical: false,
                            color: "#222",
                        });
                        x += strip_entry_width(label);
                    }
                }
            }
        }
        l.texts = others.iter().map(Text::rect).collect();
        l.texts_full.extend(others);
        return l;
    }
}

/// The width one entry takes in a legend strip.
fn strip_entry_width(label: &str) -> f64 {
    SAMPLE + 6.0 + text_width(label, LEGEND_FONT) + 18.0
}

/// Entries of a legend strip `width` px wide, row by row.
fn strip_layout(entries: &[(usize, String, LineStyle)], width: f64) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = vec![Vec::new()];
    let mut used = 0.0;
    for (k, (_, label, _)) in entries.iter().enumerate() {
        let w = strip_entry_width(label);
        if used + w > width && !rows.last().is_some_and(Vec::is_empty) {
            rows.push(Vec::new());
            used = 0.0;
        }
        if let Some(r) = rows.last_mut() {
            r.push(k);
        }
        used += w;
    }
    rows
}

/// The axes of a panel fitted to what it shows.
fn fit_axes(panel: &Panel) -> (Axis, Axis) {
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
    // Only points that the axes can show (both coordinates) set the range.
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
    (
        Axis::fit(xs, panel.log_x, panel.x_range),
        Axis::fit(ys, panel.log_y, panel.y_range),
    )
}

/// Renders the figure to an SVG string.
pub(super) fn render(fig: &Figure, path: &Path) -> Result<String> {
    let lay = layout(fig);
    let mut out = String::new();
    draw(&mut out, fig, &lay).map_err(|e| SimError::Plot {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(out)
}

/// Escapes text for SVG content and attributes.
fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            c => out.push(c),
        }
    }
    out
}

fn text(out: &mut String, t: &Text) -> std::fmt::Result {
    let anchor = match t.anchor {
        Anchor::Start => "start",
        Anchor::Middle => "middle",
        Anchor::End => "end",
    };
    let rot = if t.vertical {
        format!(" transform=\"rotate(-90 {:.1} {:.1})\"", t.x, t.y)
    } else {
        String::new()
    };
    writeln!(
        out,
        "<text x=\"{:.1}\" y=\"{:.1}\" font-size=\"{:.1}\" text-anchor=\"{anchor}\" fill=\"{}\"{rot}>{}</text>",
        t.x,
        t.y,
        t.size,
        t.color,
        esc(&t.text)
    )
}

fn dash(style: LineStyle) -> &'static str {
    match style {
        LineStyle::Dashed => " stroke-dasharray=\"8 5\"",
        LineStyle::Dotted => " stroke-dasharray=\"2 4\"",
        _ => "",
    }
}

fn path_d(pts: &[(f64, f64)]) -> String {
    let mut d = String::with_capacity(pts.len() * 14);
    for (i, (x, y)) in pts.iter().enumerate() {
        let _ = write!(d, "{}{x:.1},{y:.1}", if i == 0 { "M" } else { " L" });
    }
    d
}

fn draw(out: &mut String, fig: &Figure, lay: &FigureLayout) -> std::fmt::Result {
    writeln!(
        out,
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{w}\" height=\"{h}\" viewBox=\"0 0 {w} {h}\" \
         font-family=\"sans-serif\">",
        w = lay.width,
        h = lay.height
    )?;
    writeln!(
        out,
        "<rect width=\"{}\" height=\"{}\" fill=\"#fff\"/>",
        lay.width, lay.height
    )?;
    text(out, &lay.title_text)?;
    for (panel, l) in fig.panels.iter().zip(&lay.panels) {
        draw_panel(out, panel, l)?;
    }
    out.push_str("</svg>\n");
    Ok(())
}

fn draw_panel(out: &mut String, panel: &Panel, l: &PanelLayout) -> std::fmt::Result {
    let p = l.plot;
    out.push_str("<g>\n");
    // Grid and frame.
    for (t, _) in &l.x_ticks {
        let (x, _) = l.px((t.value, l.ya.lo));
        writeln!(
            out,
            "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#e2e2e2\"/>",
            p.y0, p.y1
        )?;
        writeln!(
            out,
            "<line x1=\"{x:.1}\" y1=\"{:.1}\" x2=\"{x:.1}\" y2=\"{:.1}\" stroke=\"#444\"/>",
            p.y1,
            p.y1 + 4.0
        )?;
    }
    for (t, _) in &l.y_ticks {
        let (_, y) = l.px((l.xa.lo, t.value));
        writeln!(
            out,
            "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#e2e2e2\"/>",
            p.x0, p.x1
        )?;
        writeln!(
            out,
            "<line x1=\"{:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"#444\"/>",
            p.x0 - 4.0,
            p.x0
        )?;
    }
    writeln!(
        out,
        "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"none\" stroke=\"#444\"/>",
        p.x0,
        p.y0,
        p.x1 - p.x0,
        p.y1 - p.y0
    )?;
    // Reference lines.
    for (y, _) in &panel.hlines {
        if l.ya.contains(*y) {
            let (_, py) = l.px((l.xa.lo, *y));
            writeln!(out, "<line x1=\"{:.1}\" y1=\"{py:.1}\" x2=\"{:.1}\" y2=\"{py:.1}\" stroke=\"{REFERENCE}\" stroke-dasharray=\"6 4\"/>", p.x0, p.x1)?;
        }
    }
    for (x, _) in &panel.vlines {
        if l.xa.contains(*x) {
            let (px, _) = l.px((*x, l.ya.lo));
            writeln!(out, "<line x1=\"{px:.1}\" y1=\"{:.1}\" x2=\"{px:.1}\" y2=\"{:.1}\" stroke=\"{REFERENCE}\" stroke-dasharray=\"6 4\"/>", p.y0, p.y1)?;
        }
    }
    // Series.
    for (s, &c) in panel.series.iter().zip(&l.colors) {
        let color = PALETTE[c % PALETTE.len()];
        for line in polylines(s, l.xa, l.ya) {
            let pts: Vec<(f64, f64)> = line.iter().map(|&q| l.px(q)).collect();
            if s.style == LineStyle::Points {
                for (x, y) in pts {
                    writeln!(
                        out,
                        "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"3\" fill=\"{color}\"/>"
                    )?;
                }
            } else if pts.len() >= 2 {
                writeln!(
                    out,
                    "<path d=\"{}\" fill=\"none\" stroke=\"{color}\" stroke-width=\"2\" stroke-linejoin=\"round\"{}/>",
                    path_d(&pts),
                    dash(s.style)
                )?;
            }
        }
    }
    // Markers.
    for m in &panel.markers {
        if l.xa.contains(m.x) && l.ya.contains(m.y) {
            let (x, y) = l.px((m.x, m.y));
            writeln!(
                out,
                "<circle cx=\"{x:.1}\" cy=\"{y:.1}\" r=\"4\" fill=\"{MARKER}\"/>"
            )?;
        }
    }
    // Legend box and samples.
    if let Some(r) = l.legend {
        if l.legend_inside {
            writeln!(
                out,
                "<rect x=\"{:.1}\" y=\"{:.1}\" width=\"{:.1}\" height=\"{:.1}\" fill=\"#fff\" fill-opacity=\"0.9\" stroke=\"#b4b4b4\"/>",
                r.x0,
                r.y0,
                r.x1 - r.x0,
                r.y1 - r.y0
            )?;
            for (k, (c, _, style)) in l.legend_entries.iter().enumerate() {
                let y = r.y0 + 4.0 + k as f64 * LEGEND_ROW + 0.5 * LEGEND_ROW;
                sample(out, r.x0 + 8.0, y, *c, *style)?;
            }
        } else {
            let rows = strip_layout(&l.legend_entries, p.x1 - p.x0);
            for (row, idx) in rows.iter().enumerate() {
                let mut x = r.x0 + 4.0;
                let y = r.y0 + 4.0 + row as f64 * LEGEND_ROW + 0.5 * LEGEND_ROW;
                for &k in idx {
                    let (c, label, style) = &l.legend_entries[k];
                    sample(out, x, y, *c, *style)?;
                    x += strip_entry_width(label);
                }
            }
        }
    }
    for t in &l.texts_full {
        text(out, t)?;
    }
    out.push_str("</g>\n");
    Ok(())
}

/// The legend's sample of a series style at `(x, y)` (its left middle).
fn sample(out: &mut String, x: f64, y: f64, c: usize, style: LineStyle) -> std::fmt::Result {
    let color = PALETTE[c % PALETTE.len()];
    if style == LineStyle::Points {
        writeln!(
            out,
            "<circle cx=\"{:.1}\" cy=\"{y:.1}\" r=\"3.5\" fill=\"{color}\"/>",
            x + 0.5 * SAMPLE
        )
    } else {
        writeln!(
            out,
            "<line x1=\"{x:.1}\" y1=\"{y:.1}\" x2=\"{:.1}\" y2=\"{y:.1}\" stroke=\"{color}\" stroke-width=\"2\"{}/>",
            x + SAMPLE,
            dash(style)
        )
    }
}

/// One axis: its visible range and whether it is logarithmic.
#[derive(Debug, Clone, Copy, PartialEq)]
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
            // Data that are all round-off (|v| < 1e-12, e.g. -1.11e-16 for a zero) get
            // the axis of a zero, not ticks at 1e-16.
            let (lo, hi) = if lo.abs().max(hi.abs()) < 1e-12 {
                (0.0, 0.0)
            } else {
                (lo, hi)
            };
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

    #[test]
    fn one_colour_per_label_across_panels() {
        let p1 = Panel::new("a", "x", "y")
            .line("10 ft/s", vec![0.0, 1.0], vec![0.0, 1.0])
            .dashed("reference", vec![0.0, 1.0], vec![1.0, 0.0])
            .line("20 ft/s", vec![0.0, 1.0], vec![0.5, 0.5]);
        let p0 = Panel::new("b", "x", "y")
            .line("10 ft/s", vec![0.0, 1.0], vec![0.0, 1.0])
            .line("20 ft/s", vec![0.0, 1.0], vec![0.5, 0.5]);
        let fig = Figure::new("f", "F").panel(p0).panel(p1);
        let c = colours(&fig);
        assert_eq!(c[0], vec![0, 1]);
        assert_eq!(c[1], vec![0, 2, 1], "20 ft/s keeps its colour");
    }
}
