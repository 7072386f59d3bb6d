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

mod draw;
mod layout;
mod panel;
#[allow(unused_imports)]
pub use draw::*;
#[allow(unused_imports)]
pub use layout::*;
#[allow(unused_imports)]
pub use panel::*;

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
