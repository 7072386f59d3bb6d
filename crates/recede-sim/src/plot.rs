//! Figures as plain data, and an SVG writer.
//!
//! A [`Figure`] is a grid of [`Panel`]s; a panel holds [`Series`] of
//! `(x, y)` points plus reference lines and annotated [`Marker`]s. Nothing
//! here knows about controllers or plants: an experiment builds the data,
//! [`Figure::write_svg`] draws it.
//!
//! The writer is robust to imperfect data: non-finite points are skipped
//! (a line is broken there), points with `x <= 0` (`y <= 0`) are skipped on
//! a logarithmic x (y) axis, empty series still get a legend entry, and a
//! constant series gets a padded axis range.
//!
//! ```
//! use recede_sim::plot::{Figure, Panel};
//!
//! let t: Vec<f64> = (0..50).map(|k| 0.1 * k as f64).collect();
//! let y: Vec<f64> = t.iter().map(|t| (-t).exp()).collect();
//! let fig = Figure::new("decay", "Free response").panel(
//!     Panel::new("Output", "time [s]", "y")
//!         .line("y", t.clone(), y)
//!         .hline(0.0, "reference"),
//! );
//! let dir = std::env::temp_dir().join("recede-sim-doc-plot");
//! std::fs::create_dir_all(&dir).unwrap();
//! fig.write_svg(&dir.join("decay.svg")).unwrap();
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::error::Result;

mod svg;
mod ticks;

pub use svg::{FigureLayout, PanelLayout, Rect};
pub use ticks::{text_width, Tick};

/// How a series is drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum LineStyle {
    /// A solid line (the default).
    #[default]
    Solid,
    /// A dashed line.
    Dashed,
    /// A dotted line.
    Dotted,
    /// Unconnected point markers.
    Points,
}

/// One data series: `y[i]` against `x[i]`.
///
/// When `x` and `y` differ in length the extra points of the longer one
/// are ignored.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Series {
    /// The legend entry.
    pub label: String,
    /// Abscissae.
    pub x: Vec<f64>,
    /// Ordinates.
    pub y: Vec<f64>,
    /// How the series is drawn.
    pub style: LineStyle,
}

/// An annotated point, e.g. a gain or phase margin on a Bode plot.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Marker {
    /// Abscissa.
    pub x: f64,
    /// Ordinate.
    pub y: f64,
    /// The annotation written beside the point.
    pub label: String,
}

/// One set of axes with its series, reference lines and markers.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Panel {
    /// The panel's title, drawn above it.
    pub title: String,
    /// The x-axis label.
    pub x_label: String,
    /// The y-axis label.
    pub y_label: String,
    /// The data series, drawn in order with distinct colours.
    pub series: Vec<Series>,
    /// Logarithmic x axis (points with `x <= 0` are skipped).
    pub log_x: bool,
    /// Logarithmic y axis (points with `y <= 0` are skipped).
    pub log_y: bool,
    /// Horizontal reference lines `(y, label)`, drawn dashed in grey.
    pub hlines: Vec<(f64, String)>,
    /// Vertical reference lines `(x, label)`, drawn dashed in grey.
    pub vlines: Vec<(f64, String)>,
    /// Annotated points.
    pub markers: Vec<Marker>,
    /// A fixed x range `(min, max)`; `None` fits the data.
    pub x_range: Option<(f64, f64)>,
    /// A fixed y range `(min, max)`; `None` fits the data.
    pub y_range: Option<(f64, f64)>,
}

impl Panel {
    /// An empty panel with a title and axis labels, linear axes and
    /// automatic ranges.
    ///
    /// ```
    /// let p = recede_sim::plot::Panel::new("Angle", "time [s]", "theta [rad]");
    /// assert!(p.series.is_empty() && !p.log_x);
    /// ```
    pub fn new(
        title: impl Into<String>,
        x_label: impl Into<String>,
        y_label: impl Into<String>,
    ) -> Self {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            ..Panel::default()
        }
    }

    /// Adds a series drawn in `style`.
    pub fn series(
        mut self,
        label: impl Into<String>,
        x: Vec<f64>,
        y: Vec<f64>,
        style: LineStyle,
    ) -> Self {
        self.series.push(Series {
            label: label.into(),
            x,
            y,
            style,
        });
        self
    }

    /// Adds a solid line.
    pub fn line(self, label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        self.series(label, x, y, LineStyle::Solid)
    }

    /// Adds a dashed line.
    pub fn dashed(self, label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        self.series(label, x, y, LineStyle::Dashed)
    }

    /// Adds a dotted line.
    pub fn dotted(self, label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        self.series(label, x, y, LineStyle::Dotted)
    }

    /// Adds unconnected points.
    pub fn points(self, label: impl Into<String>, x: Vec<f64>, y: Vec<f64>) -> Self {
        self.series(label, x, y, LineStyle::Points)
    }

    /// Adds a horizontal reference line at `y`.
    pub fn hline(mut self, y: f64, label: impl Into<String>) -> Self {
        self.hlines.push((y, label.into()));
        self
    }

    /// Adds a vertical reference line at `x`.
    pub fn vline(mut self, x: f64, label: impl Into<String>) -> Self {
        self.vlines.push((x, label.into()));
        self
    }

    /// Adds an annotated point.
    pub fn marker(mut self, x: f64, y: f64, label: impl Into<String>) -> Self {
        self.markers.push(Marker {
            x,
            y,
            label: label.into(),
        });
        self
    }

    /// Makes the x axis logarithmic.
    pub fn log_x(mut self) -> Self {
        self.log_x = true;
        self
    }

    /// Makes the y axis logarithmic.
    pub fn log_y(mut self) -> Self {
        self.log_y = true;
        self
    }

    /// Fixes the x range to `[min, max]`.
    pub fn x_range(mut self, min: f64, max: f64) -> Self {
        self.x_range = Some((min, max));
        self
    }

    /// Fixes the y range to `[min, max]`.
    pub fn y_range(mut self, min: f64, max: f64) -> Self {
        self.y_range = Some((min, max));
        self
    }
}

/// A figure: a titled grid of panels, written to `<name>.svg`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Figure {
    /// The file stem: letters, digits, `-`, `_` and `.`, not starting with `.`.
    pub name: String,
    /// The figure's title, drawn above the panels.
    pub title: String,
    /// The panels, laid out row by row.
    pub panels: Vec<Panel>,
    /// The number of grid columns (default 1; 0 is treated as 1).
    pub columns: usize,
}

impl Figure {
    /// An empty figure with one column.
    ///
    /// ```
    /// let f = recede_sim::plot::Figure::new("fig-3.2", "Pendulum response");
    /// assert_eq!(f.columns, 1);
    /// ```
    pub fn new(name: impl Into<String>, title: impl Into<String>) -> Self {
        Figure {
            name: name.into(),
            title: title.into(),
            panels: Vec::new(),
            columns: 1,
        }
    }

    /// Appends a panel.
    pub fn panel(mut self, panel: Panel) -> Self {
        self.panels.push(panel);
        self
    }

    /// Sets the number of grid columns.
    pub fn columns(mut self, columns: usize) -> Self {
        self.columns = columns;
        self
    }

    /// Draws the figure and writes it as an SVG file at `path`.
    ///
    /// The figure is about 900 px wide (wider with more than two columns)
    /// with 320 px per panel row. The same rules lay out every figure:
    /// ticks at round values (1-2-5 steps; decades or 1-2-5 on log axes,
    /// log axes widened to the enclosing labelled ticks) written without
    /// floating-point noise and thinned until their measured labels do not
    /// touch; the legend inside the plot only where it covers no data,
    /// otherwise in a strip above it; one colour per series label across
    /// the figure; marker labels flipped left at the right edge.
    ///
    /// # Errors
    /// [`SimError::Plot`](crate::SimError::Plot) if the figure's name is not
    /// a valid file stem or drawing fails,
    /// [`SimError::Io`](crate::SimError::Io) if the file cannot be written.
    pub fn write_svg(&self, path: &Path) -> Result<()> {
        svg::write_svg(self, path)
    }

    /// The pixel layout the SVG writer draws: plot boxes, ticks, legend
    /// and text boxes of every panel (see the rules in [`Figure::write_svg`]).
    ///
    /// ```
    /// use recede_sim::plot::{Figure, Panel};
    /// let fig = Figure::new("f", "F").panel(Panel::new("p", "x", "y").line("a", vec![0.0, 1.0], vec![0.0, 1.0]));
    /// let lay = fig.layout();
    /// assert_eq!(lay.panels.len(), 1);
    /// assert!(lay.panels[0].legend.is_some());
    /// ```
    pub fn layout(&self) -> FigureLayout {
        svg::layout(self)
    }

    /// Draws the figure and returns the SVG document as a string.
    ///
    /// # Errors
    /// [`SimError::Plot`](crate::SimError::Plot) if drawing fails (`path`
    /// only names the target in the message).
    pub fn to_svg_string(&self, path: &Path) -> Result<String> {
        svg::render(self, path)
    }
}

/// One panel of a [`time_series_figure`]: `(panel title, y label,
/// [(series label, values)])`.
pub type TimePanel = (String, String, Vec<(String, Vec<f64>)>);

/// A figure of time histories sharing the time axis `t`, one panel per
/// entry of `panels`: `(panel title, y label, [(series label, values)])`.
///
/// ```
/// use recede_sim::plot::time_series_figure;
/// let t = vec![0.0, 0.1, 0.2];
/// let fig = time_series_figure(
///     "fig-x",
///     "Response",
///     &t,
///     vec![("Angle".into(), "theta [rad]".into(), vec![("theta".into(), vec![0.0, 0.1, 0.15])])],
/// );
/// assert_eq!(fig.panels.len(), 1);
/// assert_eq!(fig.panels[0].x_label, "time [s]");
/// ```
pub fn time_series_figure(
    name: impl Into<String>,
    title: impl Into<String>,
    t: &[f64],
    panels: Vec<TimePanel>,
) -> Figure {
    let mut fig = Figure::new(name, title);
    for (panel_title, y_label, series) in panels {
        let mut panel = Panel::new(panel_title, "time [s]", y_label);
        for (label, y) in series {
            panel = panel.line(label, t.to_vec(), y);
        }
        fig.panels.push(panel);
    }
    fig
}
