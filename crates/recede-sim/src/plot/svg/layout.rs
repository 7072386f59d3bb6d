//! Layout of a figure.

use super::*;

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
    pub(super) fn new(x0: f64, y0: f64, x1: f64, y1: f64) -> Rect {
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
    pub(super) fn grow(&self, d: f64) -> Rect {
        Rect::new(self.x0 - d, self.y0 - d, self.x1 + d, self.y1 + d)
    }
}

/// How a text is anchored at its point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Anchor {
    Start,
    Middle,
    End,
}

/// A text placed in the figure.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Text {
    pub(super) x: f64,
    pub(super) y: f64,
    pub(super) text: String,
    pub(super) size: f64,
    pub(super) anchor: Anchor,
    /// Rotated by -90 degrees about `(x, y)`.
    pub(super) vertical: bool,
    pub(super) color: &'static str,
}

impl Text {
    /// The box the text covers (baseline at `y`; ascent 0.8 em, descent 0.25 em).
    pub(super) fn rect(&self) -> Rect {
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
    pub(super) xa: Axis,
    pub(super) ya: Axis,
    pub(super) texts_full: Vec<Text>,
    pub(super) legend_entries: Vec<(usize, String, LineStyle)>,
    pub(super) colors: Vec<usize>,
}

impl PanelLayout {
    /// The pixel position of the data point `(x, y)`, if the axes show it.
    pub fn to_px(&self, x: f64, y: f64) -> Option<(f64, f64)> {
        if !(self.xa.accepts(x) && self.ya.accepts(y)) {
            return None;
        }
        Some(self.px((x, y)))
    }

    pub(super) fn px(&self, (x, y): (f64, f64)) -> (f64, f64) {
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
    pub(super) title_text: Text,
}

impl FigureLayout {
    /// What a reader would see as a defect, in words: tick labels of one
    /// axis that touch, text outside the figure, a legend inside the plot
    /// box over a data point or line, a legend strip over the plot box.
    /// Empty for a clean figure. Text boxes are the estimates of
    /// [`text_width`](super::super::ticks::text_width) (DejaVu Sans widths, wide).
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
pub(crate) fn write_svg(fig: &Figure, path: &Path) -> Result<()> {
    check_name(&fig.name).map_err(|reason| SimError::Plot {
        path: path.to_path_buf(),
        reason,
    })?;
    let svg = render(fig, path)?;
    crate::atomic::write_atomic(path, svg.as_bytes())
}

/// A figure name must be a plain file stem.
pub(super) fn check_name(name: &str) -> std::result::Result<(), String> {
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
pub(super) fn colours(fig: &Figure) -> Vec<Vec<usize>> {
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
pub(super) fn fitted(text: &str, size: f64, max: f64) -> f64 {
    let w = text_width(text, size);
    if w <= max || w == 0.0 {
        size
    } else {
        (size * max / w).max(10.0)
    }
}

/// Lays the figure out.
pub(crate) fn layout(fig: &Figure) -> FigureLayout {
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
pub(super) fn axis_ticks(a: &mut Axis, fixed: bool, length: f64, horizontal: bool) -> Vec<Tick> {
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
