//! Drawing a laid-out figure as SVG elements; axes and clipped polylines.

use super::*;

/// Escapes text for SVG content and attributes.
pub(super) fn esc(text: &str) -> String {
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

pub(super) fn text(out: &mut String, t: &Text) -> std::fmt::Result {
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

pub(super) fn dash(style: LineStyle) -> &'static str {
    match style {
        LineStyle::Dashed => " stroke-dasharray=\"8 5\"",
        LineStyle::Dotted => " stroke-dasharray=\"2 4\"",
        _ => "",
    }
}

pub(super) fn path_d(pts: &[(f64, f64)]) -> String {
    let mut d = String::with_capacity(pts.len() * 14);
    for (i, (x, y)) in pts.iter().enumerate() {
        let _ = write!(d, "{}{x:.1},{y:.1}", if i == 0 { "M" } else { " L" });
    }
    d
}

pub(super) fn draw(out: &mut String, fig: &Figure, lay: &FigureLayout) -> std::fmt::Result {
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

pub(super) fn draw_panel(out: &mut String, panel: &Panel, l: &PanelLayout) -> std::fmt::Result {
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
pub(super) fn sample(
    out: &mut String,
    x: f64,
    y: f64,
    c: usize,
    style: LineStyle,
) -> std::fmt::Result {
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
pub(super) struct Axis {
    pub(super) lo: f64,
    pub(super) hi: f64,
    pub(super) log: bool,
}

impl Axis {
    /// Whether `v` can be shown on this kind of axis at all.
    pub(super) fn accepts(&self, v: f64) -> bool {
        v.is_finite() && (!self.log || v > 0.0)
    }
    /// The coordinate in which the axis is linear.
    pub(super) fn t(&self, v: f64) -> f64 {
        if self.log {
            v.log10()
        } else {
            v
        }
    }
    pub(super) fn inv(&self, t: f64) -> f64 {
        if self.log {
            10f64.powf(t)
        } else {
            t
        }
    }
    pub(super) fn contains(&self, v: f64) -> bool {
        self.accepts(v) && v >= self.lo && v <= self.hi
    }

    /// Fits the axis to `values` (ignoring those it cannot show), or uses
    /// `fixed` when it is a usable range; pads empty and constant ranges.
    pub(super) fn fit(
        values: impl Iterator<Item = f64>,
        log: bool,
        fixed: Option<(f64, f64)>,
    ) -> Axis {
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
pub(super) fn polylines(s: &Series, xa: Axis, ya: Axis) -> Vec<Vec<(f64, f64)>> {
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
pub(super) fn clip(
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
