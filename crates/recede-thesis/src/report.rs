//! Experiment records and the report writer.
//!
//! An [`Experiment`] holds what one reproduction produced (our numbers,
//! the thesis numbers under the same keys, figures, tables, remarks);
//! [`write_report`] writes a set of them to a directory:
//!
//! - `<figure.name>.svg` for every figure;
//! - `results.json`, exactly
//!   `{"experiments": {ID: {"title": ..., "values": {...}, "thesis": {...},
//!   "verdicts": {KEY: {"verdict", "thesis", "ours", "tolerance", "reason",
//!   "distance"[, "labels"]}}}}}`, the machine-readable record (non-finite
//!   numbers become `null`), plus `"run": {"complete", "failed", "not_run"}`
//!   when written by [`write_run`] (a run that may have ended early);
//! - `index.html`, a self-contained page (inline CSS, figures referenced as
//!   `<img src="name.svg">` beside it) with a table of contents, a summary
//!   (the count of each verdict and every verdict, linked to its section)
//!   and one section per experiment, anchored by its id, that starts with
//!   its verdicts;
//! - `report.json`, the text, tables and figure names of each experiment
//!   in page order, so that a later run can rebuild the page.
//!
//! **Merging.** When `dir` already holds a report, experiments that are not
//! passed again are kept: `write_report(dir, &[a])` after
//! `write_report(dir, &[a, b])` re-renders `a` and keeps `b` (its entry in
//! `results.json`, its section, its SVG files). So a run of a few
//! experiments (`--only`) adds to the existing report. An experiment
//! passed again replaces the old one in place; new ones are appended.
//! `results.json` is the record of which experiments exist: an experiment
//! deleted from it is dropped from the page too.
//!
//! **Verdicts.** An experiment declares a [`Check`] per compared value (our
//! value by JSON pointer into its values, the thesis value, a [`Tolerance`]
//! and its reason); [`Experiment::verdicts`] computes the [`Verdict`]:
//! reproduced, differs (with the distance), not reproducible (a value the
//! tolerance declares not comparable) or beyond the thesis. Two sides of
//! different shapes are an error, never set side by side.
//!
//! **Formatting in the page.** Numbers show 4 significant digits; values
//! are tables of numbers (a list is a row under its indices or labels,
//! lists of one length are columns of one table, an object is a table of
//! its keys). A `[re, im]` pair (see [`complex_json`]) is shown as `a+bi`
//! when the key names complex quantities: it contains `pole`, `eig`,
//! `zeros` or `complex` (case-insensitive). Under such keys write every
//! entry as a pair, real ones too, e.g. `[[-0.5, 0.0], [-2.0, 1.0]]`.
//!
//! ```
//! use recede_thesis::report::{num, write_report, Check, Experiment, Tolerance};
//!
//! let e = Experiment::new("table-3.1", "Closed-loop poles")
//!     .summary("Poles of the unconstrained loop.")
//!     .value("settling_time", num(2.41))
//!     .thesis("settling_time", num(2.4))
//!     .check(Check::at("settling time (s)", "/settling_time", 2.4,
//!                      Tolerance::abs(0.05), "the thesis prints one decimal"));
//! assert_eq!(e.verdicts().unwrap()[0].1.verdict.key(), "reproduced");
//! let dir = std::env::temp_dir().join("recede-sim-doc-report");
//! write_report(&dir, &[e]).unwrap();
//! assert!(dir.join("index.html").exists());
//! ```

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use crate::error::{Result, ThesisError};
use recede_sim::plot::Figure;

mod html;
mod store;
mod value_table;
mod verdict;

pub use store::{RunStatus, Written};
pub use verdict::{Check, Ours, Tolerance, Verdict, VerdictKind};

/// A free-form table shown in an experiment's section.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Table {
    /// The caption above the table.
    pub caption: String,
    /// The column headings.
    pub header: Vec<String>,
    /// The rows; a row may be shorter or longer than the header.
    pub rows: Vec<Vec<String>>,
}

/// The record of one experiment (e.g. one thesis table or figure).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Experiment {
    /// The identifier and HTML anchor, e.g. `"table-3.1"`.
    pub id: String,
    /// A one-line title.
    pub title: String,
    /// One paragraph of plain text (it is escaped).
    pub summary: String,
    /// Our numbers, by quantity name.
    pub values: Map<String, Value>,
    /// The thesis numbers, under the same keys where comparable.
    pub thesis: Map<String, Value>,
    /// Figures, written as `<name>.svg`.
    pub figures: Vec<Figure>,
    /// Extra free-form tables.
    pub tables: Vec<Table>,
    /// Remarks: decisions, discrepancies.
    pub notes: Vec<String>,
    /// The declared comparisons with the thesis; their verdicts are
    /// computed when the report is written (see [`Experiment::verdicts`]).
    #[serde(default)]
    pub checks: Vec<Check>,
}

impl Experiment {
    /// An experiment with an id and a title and nothing else yet.
    ///
    /// ```
    /// let e = recede_thesis::report::Experiment::new("figure-3.2", "Step response");
    /// assert!(e.values.is_empty());
    /// ```
    pub fn new(id: impl Into<String>, title: impl Into<String>) -> Self {
        Experiment {
            id: id.into(),
            title: title.into(),
            ..Experiment::default()
        }
    }

    /// Sets the summary paragraph.
    pub fn summary(mut self, text: impl Into<String>) -> Self {
        self.summary = text.into();
        self
    }

    /// Records one of our numbers.
    pub fn value(mut self, key: impl Into<String>, value: Value) -> Self {
        self.values.insert(key.into(), value);
        self
    }

    /// Records a thesis number.
    pub fn thesis(mut self, key: impl Into<String>, value: Value) -> Self {
        self.thesis.insert(key.into(), value);
        self
    }

    /// Adds a figure.
    pub fn figure(mut self, figure: Figure) -> Self {
        self.figures.push(figure);
        self
    }

    /// Adds a table.
    pub fn table(mut self, table: Table) -> Self {
        self.tables.push(table);
        self
    }

    /// Adds a remark.
    pub fn note(mut self, text: impl Into<String>) -> Self {
        self.notes.push(text.into());
        self
    }

    /// Declares a comparison with the thesis.
    pub fn check(mut self, check: Check) -> Self {
        self.checks.push(check);
        self
    }

    /// The verdict of every check, in declaration order, computed from our
    /// values, the thesis values and the tolerances.
    ///
    /// # Errors
    /// [`ThesisError::Experiment`] for a check whose pointer names no
    /// value, whose two sides have different shapes, or whose key is used
    /// twice.
    pub fn verdicts(&self) -> Result<Vec<(String, Verdict)>> {
        let err = |reason: String| ThesisError::Experiment {
            id: self.id.clone(),
            reason,
        };
        let mut out: Vec<(String, Verdict)> = Vec::with_capacity(self.checks.len());
        for c in &self.checks {
            if out.iter().any(|(k, _)| *k == c.key) {
                return Err(err(format!("check key {:?} declared twice", c.key)));
            }
            out.push((c.key.clone(), c.verdict(&self.values).map_err(err)?));
        }
        Ok(out)
    }
}

/// A JSON number, or `null` when `x` is NaN or infinite.
///
/// ```
/// use recede_thesis::report::num;
/// assert_eq!(num(1.5), serde_json::json!(1.5));
/// assert!(num(f64::NAN).is_null());
/// ```
pub fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

/// A JSON array of numbers (non-finite entries become `null`).
///
/// ```
/// assert_eq!(recede_thesis::report::nums(&[1.0, 2.0]), serde_json::json!([1.0, 2.0]));
/// ```
pub fn nums(xs: &[f64]) -> Value {
    Value::Array(xs.iter().map(|x| num(*x)).collect())
}

/// A complex number as the JSON pair `[re, im]`.
///
/// ```
/// assert_eq!(recede_thesis::report::complex_json(-0.5, 0.25), serde_json::json!([-0.5, 0.25]));
/// ```
pub fn complex_json(re: f64, im: f64) -> Value {
    Value::Array(vec![num(re), num(im)])
}

/// A list of complex numbers as `[[re, im], ...]`.
///
/// ```
/// let v = recede_thesis::report::complexes(&[(-1.0, 0.0), (-0.5, 2.0)]);
/// assert_eq!(v, serde_json::json!([[-1.0, 0.0], [-0.5, 2.0]]));
/// ```
pub fn complexes(zs: &[(f64, f64)]) -> Value {
    Value::Array(zs.iter().map(|&(re, im)| complex_json(re, im)).collect())
}

/// Writes the report for `experiments` into `dir` (created if needed),
/// keeping the experiments of an earlier report in `dir` that are not
/// passed again (see the [module docs](self)). Every file is written
/// atomically.
///
/// # Errors
/// [`ThesisError::Experiment`] for two experiments with the same id or two
/// figures with the same name; [`ThesisError::Report`] when an existing
/// `results.json` or `report.json` is malformed; a simulator error ([`ThesisError::Sim`]) when
/// a figure cannot be drawn; [`ThesisError::Io`] when a file cannot be
/// written.
pub fn write_report(dir: &Path, experiments: &[Experiment]) -> Result<()> {
    write_pages(dir, experiments, None).map(|_| ())
}

/// As [`write_report`], for a run that may have ended early: `status`
/// lists the experiments that failed or were not run. It is recorded in
/// `results.json` as `"run": {"complete": bool, "failed": {ID: error},
/// "not_run": [ID]}`; a failed experiment's page from an earlier run is
/// dropped (its numbers would no longer be what this code computes). A
/// corrupt `results.json` or `report.json` from an earlier run is not an
/// error here: it is renamed to `*.corrupt`, reported in
/// [`Written::replaced`], and a new report is started.
///
/// # Errors
/// As [`write_report`], except for malformed earlier files.
pub fn write_run(dir: &Path, experiments: &[Experiment], status: &RunStatus) -> Result<Written> {
    write_pages(dir, experiments, Some(status))
}

fn write_pages(
    dir: &Path,
    experiments: &[Experiment],
    status: Option<&RunStatus>,
) -> Result<Written> {
    std::fs::create_dir_all(dir).map_err(|e| ThesisError::io(dir, e))?;
    let mut written = Written::default();
    let mut pages = match (store::load(dir), status) {
        (Ok(pages), _) => pages,
        (Err(e @ ThesisError::Report { .. }), Some(_)) => {
            written.replaced = store::set_aside(dir, &e)?;
            Vec::new()
        }
        (Err(e), _) => return Err(e),
    };
    if let Some(status) = status {
        pages.retain(|p| !status.failed.iter().any(|(id, _)| *id == p.id));
    }
    for (i, e) in experiments.iter().enumerate() {
        if experiments[..i].iter().any(|o| o.id == e.id) {
            return Err(ThesisError::Experiment {
                id: e.id.clone(),
                reason: "passed twice to write_report".into(),
            });
        }
        let page = store::Page::new(e, e.verdicts()?);
        match pages.iter_mut().find(|p| p.id == e.id) {
            Some(old) => *old = page,
            None => pages.push(page),
        }
    }
    store::check_figure_names(&pages)?;
    for e in experiments {
        for f in &e.figures {
            f.write_svg(&dir.join(format!("{}.svg", f.name)))?;
        }
    }
    store::save(dir, &pages, status)?;
    let index = dir.join("index.html");
    recede_sim::atomic::write_atomic(&index, html::render(&pages).as_bytes())?;
    written.experiments = pages.len();
    Ok(written)
}
