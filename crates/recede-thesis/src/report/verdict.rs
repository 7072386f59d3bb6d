//! Verdicts: how each compared value of an experiment stands against the
//! thesis.
//!
//! An experiment declares a [`Check`] per compared value: where our number
//! is (a JSON pointer into its `values`, or a number derived from them),
//! the thesis number, a [`Tolerance`] and the reason for that tolerance.
//! The [`Verdict`] is computed from the three when the report is written;
//! nothing declares "reproduced" by hand.

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// How our value is compared with the thesis value.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Tolerance {
    /// Every element within `value` of the thesis: `|ours - thesis| <= value`.
    Absolute {
        /// The largest admitted difference.
        value: f64,
    },
    /// Every element within `value` times the thesis magnitude:
    /// `|ours - thesis| <= value |thesis|`.
    Relative {
        /// The largest admitted relative difference (0.05 is 5 %).
        value: f64,
    },
    /// Qualitative: the signs of consecutive differences (rising, falling)
    /// must agree; the thesis value is a list of numbers, or the word
    /// `"increasing"` / `"decreasing"`.
    Trend,
    /// Not comparable (a reconstructed model, other hardware): the verdict
    /// is "not reproducible" and the reason says why.
    NotComparable,
    /// The thesis has no such value: the verdict is "beyond the thesis".
    Beyond,
}

impl Tolerance {
    /// [`Tolerance::Absolute`] with `value`.
    pub fn abs(value: f64) -> Self {
        Tolerance::Absolute { value }
    }

    /// [`Tolerance::Relative`] with `value` (0.05 is 5 %).
    pub fn rel(value: f64) -> Self {
        Tolerance::Relative { value }
    }

    /// A short text for the page: `± 0.005`, `± 5 %`, `trend`, ...
    pub fn text(&self) -> String {
        use recede_sim::numfmt::sig;
        match self {
            Tolerance::Absolute { value } => format!("\u{b1} {}", sig(*value, 3)),
            Tolerance::Relative { value } => format!("\u{b1} {} %", sig(100.0 * value, 3)),
            Tolerance::Trend => "trend only".into(),
            Tolerance::NotComparable => "not comparable".into(),
            Tolerance::Beyond => "\u{2014}".into(),
        }
    }
}

/// The four verdicts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VerdictKind {
    /// Ours agrees with the thesis within the tolerance.
    Reproduced,
    /// Ours is outside the tolerance (the distance says by how much).
    Differs,
    /// Not reproducible here (the reason says why).
    NotReproducible,
    /// The thesis has nothing to compare with.
    BeyondThesis,
}

impl VerdictKind {
    /// All verdicts, in the order of the summary.
    pub const ALL: [VerdictKind; 4] = [
        VerdictKind::Reproduced,
        VerdictKind::Differs,
        VerdictKind::NotReproducible,
        VerdictKind::BeyondThesis,
    ];

    /// The words for the page.
    pub fn text(self) -> &'static str {
        match self {
            VerdictKind::Reproduced => "reproduced",
            VerdictKind::Differs => "differs",
            VerdictKind::NotReproducible => "not reproducible",
            VerdictKind::BeyondThesis => "beyond the thesis",
        }
    }

    /// The name in `results.json` (and the CSS class).
    pub fn key(self) -> &'static str {
        match self {
            VerdictKind::Reproduced => "reproduced",
            VerdictKind::Differs => "differs",
            VerdictKind::NotReproducible => "not_reproducible",
            VerdictKind::BeyondThesis => "beyond_thesis",
        }
    }
}

/// Where our side of a check comes from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Ours {
    /// A JSON pointer into the experiment's `values`, e.g. `"/rms_deg/0"`.
    At(String),
    /// A value derived from the experiment's results (e.g. a ratio).
    Derived(Value),
}

/// One declared comparison of an experiment with the thesis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Check {
    /// The name of the compared quantity (unique within the experiment).
    pub key: String,
    /// Our value.
    pub ours: Ours,
    /// The thesis value: a number, a list of numbers of the same length as
    /// ours, a word for a [`Tolerance::Trend`], or `null` when the thesis
    /// has none.
    pub thesis: Value,
    /// How close is close enough.
    pub tolerance: Tolerance,
    /// Why this tolerance (e.g. "the OCR prints 3 decimals").
    pub reason: String,
    /// Labels of the elements of a list (e.g. `"L = 100 ft"`); may be empty.
    #[serde(default)]
    pub labels: Vec<String>,
}

impl Check {
    /// A check of the value at the JSON pointer `pointer` in `values`.
    ///
    /// ```
    /// use recede_thesis::report::{Check, Tolerance};
    /// let c = Check::at("gm", "/gain_margin_db", -5.6, Tolerance::Absolute { value: 0.05 },
    ///                   "the thesis prints one decimal");
    /// assert_eq!(c.key, "gm");
    /// ```
    pub fn at(
        key: impl Into<String>,
        pointer: impl Into<String>,
        thesis: impl Into<Value>,
        tolerance: Tolerance,
        reason: impl Into<String>,
    ) -> Self {
        Check {
            key: key.into(),
            ours: Ours::At(pointer.into()),
            thesis: thesis.into(),
            tolerance,
            reason: reason.into(),
            labels: Vec::new(),
        }
    }

    /// A check of a value derived from the results (not stored in `values`).
    pub fn derived(
        key: impl Into<String>,
        ours: Value,
        thesis: impl Into<Value>,
        tolerance: Tolerance,
        reason: impl Into<String>,
    ) -> Self {
        Check {
            key: key.into(),
            ours: Ours::Derived(ours),
            thesis: thesis.into(),
            tolerance,
            reason: reason.into(),
            labels: Vec::new(),
        }
    }

    /// A value the thesis does not have (verdict "beyond the thesis").
    pub fn beyond(
        key: impl Into<String>,
        pointer: impl Into<String>,
        reason: impl Into<String>,
    ) -> Self {
        Check::at(key, pointer, Value::Null, Tolerance::Beyond, reason)
    }

    /// Labels for the elements of a list value.
    pub fn labels<S: Into<String>>(mut self, labels: impl IntoIterator<Item = S>) -> Self {
        self.labels = labels.into_iter().map(Into::into).collect();
        self
    }

    /// Computes the verdict against `values`.
    ///
    /// # Errors
    /// A message when the pointer names no value, or ours and the thesis
    /// have different shapes (a list compared with a list of another
    /// length), or labels do not match the number of elements.
    pub fn verdict(&self, values: &Map<String, Value>) -> Result<Verdict, String> {
        let ours = match &self.ours {
            Ours::Derived(v) => v.clone(),
            Ours::At(p) => {
                let root = Value::Object(values.clone());
                root.pointer(p)
                    .cloned()
                    .ok_or_else(|| format!("check {:?}: no value at {p:?}", self.key))?
            }
        };
        let (kind, distance) = judge(&ours, &self.thesis, &self.tolerance)
            .map_err(|e| format!("check {:?}: {e}", self.key))?;
        if !self.labels.is_empty() {
            let n = match &ours {
                Value::Array(a) => a.len(),
                _ => 1,
            };
            if n != self.labels.len() {
                return Err(format!(
                    "check {:?}: {} labels for {n} element(s)",
                    self.key,
                    self.labels.len()
                ));
            }
        }
        Ok(Verdict {
            verdict: kind,
            thesis: self.thesis.clone(),
            ours,
            tolerance: self.tolerance.clone(),
            reason: self.reason.clone(),
            distance,
            labels: self.labels.clone(),
        })
    }
}

/// The computed verdict of one check, as `results.json` stores it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    /// The verdict.
    pub verdict: VerdictKind,
    /// The thesis value.
    pub thesis: Value,
    /// Our value.
    pub ours: Value,
    /// The tolerance.
    pub tolerance: Tolerance,
    /// The reason for the tolerance (or why it is not reproducible).
    pub reason: String,
    /// The measured distance: the largest element difference in the
    /// tolerance's terms (absolute, or relative to the thesis), or the
    /// number of disagreeing trend steps; `None` when nothing is compared.
    #[serde(default)]
    pub distance: Option<f64>,
    /// Labels of list elements.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub labels: Vec<String>,
}

/// The numbers of a value flattened in order (nested lists too), or `None`
/// for strings, objects and nulls.
fn flatten(v: &Value, out: &mut Vec<f64>) -> Option<()> {
    match v {
        Value::Number(n) => out.push(n.as_f64()?),
        Value::Bool(b) => out.push(f64::from(u8::from(*b))),
        Value::Array(items) => {
            for x in items {
                flatten(x, out)?;
            }
        }
        _ => return None,
    }
    Some(())
}

/// The shape of a value: the lengths of nested lists.
fn shape(v: &Value) -> Vec<usize> {
    match v {
        Value::Array(items) => {
            let mut s = vec![items.len()];
            if let Some(first) = items.first() {
                s.extend(shape(first));
            }
            s
        }
        _ => Vec::new(),
    }
}

/// Signs of consecutive differences (`0` for a change below `1e-12` of the
/// scale).
fn steps(xs: &[f64]) -> Vec<i8> {
    let scale = xs.iter().fold(0.0f64, |m, x| m.max(x.abs())).max(1e-300);
    xs.windows(2)
        .map(|w| {
            let d = w[1] - w[0];
            if d.abs() <= 1e-12 * scale {
                0
            } else if d > 0.0 {
                1
            } else {
                -1
            }
        })
        .collect()
}

fn judge(
    ours: &Value,
    thesis: &Value,
    tol: &Tolerance,
) -> Result<(VerdictKind, Option<f64>), String> {
    match tol {
        Tolerance::Beyond => {
            return if thesis.is_null() {
                Ok((VerdictKind::BeyondThesis, None))
            } else {
                Err("a thesis value with tolerance `beyond`".into())
            }
        }
        Tolerance::NotComparable => {
            // Still measure how far apart they are when both are numbers of one shape.
            let (mut o, mut t) = (Vec::new(), Vec::new());
            let distance = (flatten(ours, &mut o).is_some()
                && flatten(thesis, &mut t).is_some()
                && shape(ours) == shape(thesis)
                && !t.is_empty())
            .then(|| {
                o.iter()
                    .zip(&t)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max)
            });
            return Ok((VerdictKind::NotReproducible, distance));
        }
        _ => {}
    }
    if thesis.is_null() {
        return Err("no thesis value to compare with".into());
    }
    let mut o = Vec::new();
    if flatten(ours, &mut o).is_none() {
        return Err(format!("our value {ours} is not numeric"));
    }
    if o.iter().any(|x| !x.is_finite()) {
        // A NaN (null in JSON) of ours cannot agree with anything.
        return Ok((VerdictKind::Differs, None));
    }
    if let Tolerance::Trend = tol {
        let want = match thesis {
            Value::String(w) if w == "increasing" => vec![1; o.len().saturating_sub(1)],
            Value::String(w) if w == "decreasing" => vec![-1; o.len().saturating_sub(1)],
            _ => {
                let mut t = Vec::new();
                if flatten(thesis, &mut t).is_none() || t.len() != o.len() {
                    return Err(format!(
                        "trend: thesis {thesis} is not a word or a list of {} numbers",
                        o.len()
                    ));
                }
                steps(&t)
            }
        };
        if o.len() < 2 {
            return Err("trend: fewer than two values".into());
        }
        let wrong = steps(&o).iter().zip(&want).filter(|(a, b)| a != b).count();
        let kind = if wrong == 0 {
            VerdictKind::Reproduced
        } else {
            VerdictKind::Differs
        };
        return Ok((kind, Some(wrong as f64)));
    }
    if shape(ours) != shape(thesis) {
        return Err(format!(
            "ours {ours} and the thesis {thesis} have different shapes"
        ));
    }
    let mut t = Vec::new();
    if flatten(thesis, &mut t).is_none() {
        return Err(format!("thesis value {thesis} is not numeric"));
    }
    let (dist, limit) = match tol {
        Tolerance::Absolute { value } => (
            o.iter()
                .zip(&t)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max),
            *value,
        ),
        Tolerance::Relative { value } => (
            o.iter()
                .zip(&t)
                .map(|(a, b)| {
                    let d = (a - b).abs();
                    if d == 0.0 {
                        0.0
                    } else {
                        d / b.abs()
                    }
                })
                .fold(0.0, f64::max),
            *value,
        ),
        _ => unreachable!("handled above"),
    };
    let kind = if dist <= limit {
        VerdictKind::Reproduced
    } else {
        VerdictKind::Differs
    };
    Ok((kind, Some(dist)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn values() -> Map<String, Value> {
        json!({"gm": -5.58, "rms": [1.5, 14.0, 2.6], "miss": [153.0, 110.0, 124.0]})
            .as_object()
            .cloned()
            .unwrap_or_default()
    }

    #[test]
    fn absolute_and_relative_tolerances_decide() {
        let v = values();
        let abs = Tolerance::Absolute { value: 0.05 };
        let c = Check::at("gm", "/gm", -5.6, abs.clone(), "r");
        let d = c.verdict(&v).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(d.verdict, VerdictKind::Reproduced);
        assert!((d.distance.unwrap_or(1.0) - 0.02).abs() < 1e-12);
        let c = Check::at("gm", "/gm", -5.7, abs, "r");
        assert_eq!(c.verdict(&v).map(|d| d.verdict), Ok(VerdictKind::Differs));
        let rel = Tolerance::Relative { value: 0.1 };
        let c = Check::at("rms", "/rms", json!([1.46, 14.99, 2.61]), rel, "r");
        let d = c.verdict(&v).unwrap_or_else(|e| panic!("{e}"));
        // 14 against 14.99 is 6.6 %, the largest of the three.
        assert_eq!(d.verdict, VerdictKind::Reproduced);
        assert!((d.distance.unwrap_or(0.0) - 0.99 / 14.99).abs() < 1e-12);
    }

    #[test]
    fn trends_compare_the_signs_of_the_steps() {
        let v = values();
        let c = Check::at(
            "miss",
            "/miss",
            json!([161.6, 125.0, 100.2]),
            Tolerance::Trend,
            "r",
        );
        let d = c.verdict(&v).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!((d.verdict, d.distance), (VerdictKind::Differs, Some(1.0)));
        let c = Check::at("miss", "/miss/0", 1.0, Tolerance::Trend, "r");
        assert!(c.verdict(&v).is_err(), "one value has no trend");
        let c = Check::derived("up", json!([1, 2, 3]), "increasing", Tolerance::Trend, "r");
        assert_eq!(
            c.verdict(&v).map(|d| d.verdict),
            Ok(VerdictKind::Reproduced)
        );
    }

    #[test]
    fn shapes_must_agree_and_pointers_must_resolve() {
        let v = values();
        let abs = Tolerance::Absolute { value: 1.0 };
        let c = Check::at("rms", "/rms", json!([2.77, 2.42]), abs.clone(), "r");
        assert!(c
            .verdict(&v)
            .expect_err("must fail")
            .contains("different shapes"));
        let c = Check::at("x", "/nothing", 1.0, abs.clone(), "r");
        assert!(c.verdict(&v).expect_err("must fail").contains("no value"));
        let c = Check::at("rms", "/rms", json!([1, 14, 3]), abs, "r").labels(["a", "b"]);
        assert!(c.verdict(&v).expect_err("must fail").contains("labels"));
    }

    #[test]
    fn beyond_and_not_comparable() {
        let v = values();
        let c = Check::beyond("gm", "/gm", "the thesis has no such value");
        assert_eq!(
            c.verdict(&v).map(|d| d.verdict),
            Ok(VerdictKind::BeyondThesis)
        );
        let c = Check::at("gm", "/gm", 1.46, Tolerance::NotComparable, "rig noise");
        assert_eq!(
            c.verdict(&v).map(|d| d.verdict),
            Ok(VerdictKind::NotReproducible)
        );
        let c = Check::at("gm", "/gm", 1.0, Tolerance::Beyond, "r");
        assert!(c.verdict(&v).is_err());
    }
}
