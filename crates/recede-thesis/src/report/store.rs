//! What a report keeps on disk between runs: `results.json` (the record)
//! and `report.json` (the page text), and merging with them.
//!
//! Both files are written atomically (temporary file + rename), so an
//! interrupted write leaves the previous version. A file that is corrupt
//! anyway (cut by an older version, edited by hand) is an error for
//! [`load`]; a run of `recede reproduce` instead sets it aside with
//! [`set_aside`] and starts a new report ([`super::write_run`]).

use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

use super::{Experiment, Table, Verdict};
use crate::error::{Result, ThesisError};

/// The file with the machine-readable results.
pub(super) const RESULTS: &str = "results.json";
/// The file with the page text of each experiment, in page order.
pub(super) const PAGES: &str = "report.json";

/// A figure as the page refers to it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub(super) struct FigureRef {
    /// The file stem of the SVG.
    pub name: String,
    /// The caption.
    pub title: String,
}

/// One experiment as the page shows it (an [`Experiment`] without the
/// figure data).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub(super) struct Page {
    pub id: String,
    pub title: String,
    #[serde(default)]
    pub summary: String,
    #[serde(default)]
    pub values: Map<String, Value>,
    #[serde(default)]
    pub thesis: Map<String, Value>,
    #[serde(default)]
    pub figures: Vec<FigureRef>,
    #[serde(default)]
    pub tables: Vec<Table>,
    #[serde(default)]
    pub notes: Vec<String>,
    /// The computed verdicts, in declaration order.
    #[serde(default)]
    pub verdicts: Vec<(String, Verdict)>,
}

impl Page {
    /// The page of `e` with its computed `verdicts`.
    pub fn new(e: &Experiment, verdicts: Vec<(String, Verdict)>) -> Self {
        Page {
            verdicts,
            id: e.id.clone(),
            title: e.title.clone(),
            summary: e.summary.clone(),
            values: e.values.clone(),
            thesis: e.thesis.clone(),
            figures: e
                .figures
                .iter()
                .map(|f| FigureRef {
                    name: f.name.clone(),
                    title: f.title.clone(),
                })
                .collect(),
            tables: e.tables.clone(),
            notes: e.notes.clone(),
        }
    }
}

fn malformed(path: &Path, reason: impl Into<String>) -> ThesisError {
    ThesisError::Report {
        path: path.to_path_buf(),
        reason: reason.into(),
    }
}

fn read_json(path: &Path) -> Result<Option<Value>> {
    match std::fs::read_to_string(path) {
        Ok(text) => serde_json::from_str(&text)
            .map(Some)
            .map_err(|e| malformed(path, e.to_string())),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => Err(ThesisError::io(path, e)),
    }
}

/// The pages of the report already in `dir`: those listed in
/// `results.json`, in the order of `report.json`, then any others in id
/// order. Title and numbers come from `results.json`.
pub(super) fn load(dir: &Path) -> Result<Vec<Page>> {
    let results_path = dir.join(RESULTS);
    let Some(results) = read_json(&results_path)? else {
        return Ok(Vec::new());
    };
    let entries = results
        .get("experiments")
        .and_then(Value::as_object)
        .ok_or_else(|| malformed(&results_path, "no object \"experiments\""))?;
    let pages_path = dir.join(PAGES);
    let mut stored: Vec<Page> = match read_json(&pages_path)? {
        Some(v) => serde_json::from_value(v).map_err(|e| malformed(&pages_path, e.to_string()))?,
        None => Vec::new(),
    };
    stored.retain(|p| entries.contains_key(&p.id));
    for id in entries.keys() {
        if !stored.iter().any(|p| &p.id == id) {
            stored.push(Page {
                id: id.clone(),
                ..Page::default()
            });
        }
    }
    for page in &mut stored {
        let entry = entries[&page.id].as_object().ok_or_else(|| {
            malformed(
                &results_path,
                format!("entry {:?} is not an object", page.id),
            )
        })?;
        let map = |key: &str| -> Result<Map<String, Value>> {
            match entry.get(key) {
                None | Some(Value::Null) => Ok(Map::new()),
                Some(Value::Object(m)) => Ok(m.clone()),
                Some(_) => Err(malformed(
                    &results_path,
                    format!("{:?}.{key} is not an object", page.id),
                )),
            }
        };
        page.values = map("values")?;
        page.thesis = map("thesis")?;
        let mut verdicts = Vec::new();
        for (key, v) in map("verdicts")? {
            let v: Verdict = serde_json::from_value(v).map_err(|e| {
                malformed(&results_path, format!("{:?}.verdicts.{key}: {e}", page.id))
            })?;
            verdicts.push((key, v));
        }
        // Declaration order from report.json where it knows the keys.
        let rank = |k: &str| {
            page.verdicts
                .iter()
                .position(|(o, _)| o == k)
                .unwrap_or(usize::MAX)
        };
        verdicts.sort_by_key(|(k, _)| rank(k));
        page.verdicts = verdicts;
        if let Some(title) = entry.get("title").and_then(Value::as_str) {
            page.title = title.to_string();
        }
    }
    Ok(stored)
}

/// How a run of several experiments ended, recorded in `results.json`
/// under `"run"` by [`super::write_run`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RunStatus {
    /// Experiments that returned an error or panicked: (id, what happened).
    pub failed: Vec<(String, String)>,
    /// Experiments not run (or cut short) because a stop was requested.
    pub not_run: Vec<String>,
}

impl RunStatus {
    /// Whether every selected experiment finished.
    pub fn complete(&self) -> bool {
        self.failed.is_empty() && self.not_run.is_empty()
    }

    fn to_json(&self) -> Value {
        let failed: Map<String, Value> = self
            .failed
            .iter()
            .map(|(id, why)| (id.clone(), Value::String(why.clone())))
            .collect();
        serde_json::json!({
            "complete": self.complete(),
            "failed": failed,
            "not_run": self.not_run,
        })
    }
}

/// What [`super::write_run`] did besides writing the pages.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Written {
    /// The experiments now in the report (kept from earlier runs and new).
    pub experiments: usize,
    /// One message per corrupt report file of an earlier run that was set
    /// aside (renamed to `<file>.corrupt`) and replaced.
    pub replaced: Vec<String>,
}

/// Renames `results.json` and `report.json` of `dir` to `*.corrupt` after
/// `why` (the error of [`load`]) and says so, one message per file moved.
///
/// # Errors
/// [`ThesisError::Io`] if a file cannot be renamed.
pub(super) fn set_aside(dir: &Path, why: &ThesisError) -> Result<Vec<String>> {
    let mut moved = Vec::new();
    for name in [RESULTS, PAGES] {
        let from = dir.join(name);
        if !from.exists() {
            continue;
        }
        let to = dir.join(format!("{name}.corrupt"));
        std::fs::rename(&from, &to).map_err(|e| ThesisError::io(&from, e))?;
        moved.push(format!(
            "{} from an earlier run is unusable ({why}); moved to {} and started a new report",
            from.display(),
            to.display()
        ));
    }
    Ok(moved)
}

/// Writes `results.json` and `report.json` for `pages`, with the `"run"`
/// record of `status` when given.
pub(super) fn save(dir: &Path, pages: &[Page], status: Option<&RunStatus>) -> Result<()> {
    let mut experiments = Map::new();
    for p in pages {
        let mut entry = Map::new();
        entry.insert("title".into(), Value::String(p.title.clone()));
        entry.insert("values".into(), Value::Object(p.values.clone()));
        entry.insert("thesis".into(), Value::Object(p.thesis.clone()));
        let mut verdicts = Map::new();
        for (k, v) in &p.verdicts {
            verdicts.insert(k.clone(), serde_json::to_value(v)?);
        }
        entry.insert("verdicts".into(), Value::Object(verdicts));
        experiments.insert(p.id.clone(), Value::Object(entry));
    }
    let mut root = Map::new();
    root.insert("experiments".into(), Value::Object(experiments));
    if let Some(status) = status {
        root.insert("run".into(), status.to_json());
    }
    write_json(&dir.join(RESULTS), &Value::Object(root))?;
    write_json(&dir.join(PAGES), &serde_json::to_value(pages)?)
}

fn write_json(path: &Path, value: &Value) -> Result<()> {
    let mut text = serde_json::to_string_pretty(value)?;
    text.push('\n');
    recede_sim::atomic::write_atomic(path, text.as_bytes())?;
    Ok(())
}

/// Two experiments must not write the same SVG file.
pub(super) fn check_figure_names(pages: &[Page]) -> Result<()> {
    let mut seen: Vec<(&str, &str)> = Vec::new();
    for p in pages {
        for f in &p.figures {
            if let Some((_, other)) = seen.iter().find(|(name, _)| *name == f.name) {
                return Err(ThesisError::Experiment {
                    id: p.id.clone(),
                    reason: format!("figure name {:?} is also used by `{other}`", f.name),
                });
            }
            seen.push((&f.name, &p.id));
        }
    }
    Ok(())
}
