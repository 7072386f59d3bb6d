//! Layout of one panel.

use super::*;

pub(super) fn layout_panel(panel: &Panel, area: Rect, colors: Vec<usize>) -> PanelLayout {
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
pub(super) fn strip_entry_width(label: &str) -> f64 {
    SAMPLE + 6.0 + text_width(label, LEGEND_FONT) + 18.0
}

/// Entries of a legend strip `width` px wide, row by row.
pub(super) fn strip_layout(entries: &[(usize, String, LineStyle)], width: f64) -> Vec<Vec<usize>> {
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
pub(super) fn fit_axes(panel: &Panel) -> (Axis, Axis) {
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
pub(crate) fn render(fig: &Figure, path: &Path) -> Result<String> {
    let lay = layout(fig);
    let mut out = String::new();
    draw(&mut out, fig, &lay).map_err(|e| SimError::Plot {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    Ok(out)
}
