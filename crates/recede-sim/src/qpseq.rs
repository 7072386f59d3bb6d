//! Recorded QP sequences in the `mpc-qp-sequence/v1` JSON format.
//!
//! ```json
//! {"format": "mpc-qp-sequence/v1",
//!  "H": {"rows": n, "cols": n, "data": [row-major]},
//!  "A": {"rows": m, "cols": n, "data": [row-major]},
//!  "qps": [{"f": [...], "A_lower": [...], "A_upper": [...], "lb": [...], "ub": [...]}, ...]}
//! ```
//!
//! `H` and `A` are shared by all QPs (a constrained linear MPC changes only
//! the linear term and the bounds from step to step). `null` in a bound means
//! unbounded; other keys are ignored. A closed loop records one QP per
//! control step ([`QpRecorder`]); `recede bench qp` replays them
//! ([`crate::bench`]).

use crate::error::{Result, SimError};
use nalgebra::{DMatrix, DVector};
use recede::linear::QpView;
use recede::qp::QpProblem;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The format tag of version 1.
pub const FORMAT: &str = "mpc-qp-sequence/v1";

/// A dense matrix, row-major.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MatrixJson {
    /// Rows.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// `rows * cols` entries, row by row.
    pub data: Vec<f64>,
}

impl MatrixJson {
    fn from_matrix(m: &DMatrix<f64>) -> Self {
        MatrixJson {
            rows: m.nrows(),
            cols: m.ncols(),
            data: (0..m.nrows())
                .flat_map(|i| (0..m.ncols()).map(move |j| m[(i, j)]))
                .collect(),
        }
    }

    fn to_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.rows, self.cols, &self.data)
    }
}

/// One QP of a sequence: the linear term and the bounds (`None`: unbounded).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpJson {
    /// Linear term (n).
    pub f: Vec<f64>,
    /// Lower bounds of `A x` (m).
    #[serde(rename = "A_lower")]
    pub a_lower: Vec<Option<f64>>,
    /// Upper bounds of `A x` (m).
    #[serde(rename = "A_upper")]
    pub a_upper: Vec<Option<f64>>,
    /// Lower bounds of `x` (n).
    pub lb: Vec<Option<f64>>,
    /// Upper bounds of `x` (n).
    pub ub: Vec<Option<f64>>,
}

/// A sequence of QPs sharing `H` and `A`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QpSequence {
    /// Always [`FORMAT`].
    pub format: String,
    /// The Hessian (n x n).
    #[serde(rename = "H")]
    pub h: MatrixJson,
    /// The constraint rows (m x n).
    #[serde(rename = "A")]
    pub a: MatrixJson,
    /// The QPs, in closed-loop order.
    pub qps: Vec<QpJson>,
}

fn bound(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

fn unbound(v: &[Option<f64>], fill: f64) -> DVector<f64> {
    DVector::from_iterator(v.len(), v.iter().map(|b| b.unwrap_or(fill)))
}

impl QpSequence {
    /// Number of variables.
    pub fn n(&self) -> usize {
        self.h.cols
    }

    /// Number of constraint rows.
    pub fn m(&self) -> usize {
        self.a.rows
    }

    /// Number of QPs.
    pub fn len(&self) -> usize {
        self.qps.len()
    }

    /// Whether there are no QPs.
    pub fn is_empty(&self) -> bool {
        self.qps.is_empty()
    }

    /// The `i`-th QP as a problem (`i < len()`; `None` otherwise).
    pub fn problem(&self, i: usize) -> Option<QpProblem> {
        let q = self.qps.get(i)?;
        Some(QpProblem {
            h: self.h.to_matrix(),
            f: DVector::from_column_slice(&q.f),
            a: self.a.to_matrix(),
            bl: unbound(&q.a_lower, f64::NEG_INFINITY),
            bu: unbound(&q.a_upper, f64::INFINITY),
            lb: unbound(&q.lb, f64::NEG_INFINITY),
            ub: unbound(&q.ub, f64::INFINITY),
        })
    }

    /// Checks the format tag, every length, finiteness, magnitudes and that `H` is square
    /// and symmetric; `reason`s name the QP and the field.
    ///
    /// Entries of `H`, `A` and `f` beyond [`MAX_ENTRY`] in magnitude are
    /// rejected: products of two of them overflow to infinity inside any
    /// solver, and a probe found such QPs reported as solved.
    ///
    /// # Errors
    /// A message saying what is wrong.
    pub fn check(&self) -> std::result::Result<(), String> {
        if self.format != FORMAT {
            return Err(format!("format is {:?}, expected {FORMAT:?}", self.format));
        }
        let (n, m) = (self.h.cols, self.a.rows);
        if self.h.rows != n {
            return Err(format!("H is {}x{}, not square", self.h.rows, n));
        }
        // sizes multiply: checked, so that a huge n cannot wrap to a small count
        let nn = n
            .checked_mul(n)
            .ok_or_else(|| format!("H is {n}x{n}: the size overflows"))?;
        if self.h.data.len() != nn {
            return Err(format!(
                "H.data has {} entries, expected {nn} ({n}x{n})",
                self.h.data.len()
            ));
        }
        if n == 0 {
            return Err("H has no variables".into());
        }
        if self.a.cols != n && m > 0 {
            return Err(format!("A has {} columns, H has {n}", self.a.cols));
        }
        let ma = m
            .checked_mul(self.a.cols)
            .ok_or_else(|| format!("A is {m}x{}: the size overflows", self.a.cols))?;
        if self.a.data.len() != ma {
            return Err(format!(
                "A.data has {} entries, expected {ma} ({m}x{})",
                self.a.data.len(),
                self.a.cols
            ));
        }
        for (what, data) in [("H", &self.h.data), ("A", &self.a.data)] {
            if let Some(i) = data.iter().position(|v| !v.is_finite()) {
                return Err(format!("{what}.data[{i}] is not finite"));
            }
            if let Some(i) = data.iter().position(|v| v.abs() > MAX_ENTRY) {
                return Err(too_large(&format!("{what}.data[{i}]"), data[i]));
            }
        }
        for i in 0..n {
            for j in 0..i {
                let (a, b) = (self.h.data[i * n + j], self.h.data[j * n + i]);
                // Symmetric up to round-off of the product that formed it.
                if (a - b).abs() > 1e-9 * (1.0 + a.abs().max(b.abs())) {
                    return Err(format!(
                        "H is not symmetric: H[{i}][{j}] = {a}, H[{j}][{i}] = {b}"
                    ));
                }
            }
        }
        if self.qps.is_empty() {
            return Err("no QPs in \"qps\"".into());
        }
        for (k, q) in self.qps.iter().enumerate() {
            let lens = [
                ("f", q.f.len(), n),
                ("A_lower", q.a_lower.len(), m),
                ("A_upper", q.a_upper.len(), m),
                ("lb", q.lb.len(), n),
                ("ub", q.ub.len(), n),
            ];
            for (what, got, want) in lens {
                if got != want {
                    return Err(format!(
                        "qps[{k}].{what} has {got} entries, expected {want}"
                    ));
                }
            }
            if let Some(i) = q.f.iter().position(|v| !v.is_finite()) {
                return Err(format!("qps[{k}].f[{i}] is not finite"));
            }
            if let Some(i) = q.f.iter().position(|v| v.abs() > MAX_ENTRY) {
                return Err(too_large(&format!("qps[{k}].f[{i}]"), q.f[i]));
            }
            for (what, lo, hi) in [("A", &q.a_lower, &q.a_upper), ("x", &q.lb, &q.ub)] {
                for (i, (l, u)) in lo.iter().zip(hi.iter()).enumerate() {
                    if let (Some(l), Some(u)) = (l, u) {
                        if l.is_nan() || u.is_nan() || l > u {
                            return Err(format!(
                                "qps[{k}]: bounds of {what} row {i} are [{l}, {u}] (lower above upper)"
                            ));
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Reads and checks a file.
    ///
    /// # Errors
    /// [`SimError::Io`], [`SimError::QpFile`] (bad JSON or bad contents).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
        let seq: QpSequence = serde_json::from_str(&text).map_err(|e| SimError::QpFile {
            path: path.into(),
            reason: e.to_string(),
        })?;
        seq.check().map_err(|reason| SimError::QpFile {
            path: path.into(),
            reason,
        })?;
        Ok(seq)
    }

    /// Writes the sequence as JSON.
    ///
    /// # Errors
    /// [`SimError::Io`], [`SimError::Json`].
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| SimError::io(dir, e))?;
        }
        let text = serde_json::to_string(self)?;
        crate::atomic::write_atomic(path, text.as_bytes())
    }
}

/// Collects the QPs of a closed loop, one per control step.
#[derive(Debug, Clone, Default)]
pub struct QpRecorder {
    seq: Option<QpSequence>,
}

impl QpRecorder {
    /// Records the QP a controller just solved.
    ///
    /// # Errors
    /// [`SimError::Mpc`] (dimension) if `H` or `A` differ in size from the first QP.
    pub fn push(&mut self, qp: &QpView<'_>) -> Result<()> {
        let entry = QpJson {
            f: qp.f.to_vec(),
            a_lower: qp.bl.iter().copied().map(bound).collect(),
            a_upper: qp.bu.iter().copied().map(bound).collect(),
            lb: qp.lb.iter().copied().map(bound).collect(),
            ub: qp.ub.iter().copied().map(bound).collect(),
        };
        match &mut self.seq {
            None => {
                self.seq = Some(QpSequence {
                    format: FORMAT.into(),
                    h: MatrixJson::from_matrix(qp.h),
                    a: MatrixJson::from_matrix(qp.a),
                    qps: vec![entry],
                })
            }
            Some(s) => {
                if s.h.cols != qp.h.ncols() || s.a.rows != qp.a.nrows() {
                    return Err(recede::MpcError::dim(
                        "recorded QP size (n, m)",
                        s.h.cols * 1000 + s.a.rows,
                        qp.h.ncols() * 1000 + qp.a.nrows(),
                    )
                    .into());
                }
                s.qps.push(entry);
            }
        }
        Ok(())
    }

    /// Number of QPs recorded.
    pub fn len(&self) -> usize {
        self.seq.as_ref().map_or(0, |s| s.qps.len())
    }

    /// Whether nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The recorded sequence (`None` if the controller solved no QP: it is unconstrained).
    pub fn finish(self) -> Option<QpSequence> {
        self.seq
    }
}

/// Largest magnitude of an entry of `H`, `A` or `f` in a QP file: the square
/// of 1e150 is still finite in double precision (about 1e300 < 1.8e308).
pub const MAX_ENTRY: f64 = 1e150;

fn too_large(what: &str, v: f64) -> String {
    format!(
        "{what} = {v:e} is beyond {MAX_ENTRY:e} in magnitude: products of such entries overflow"
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tiny() -> QpSequence {
        QpSequence {
            format: FORMAT.into(),
            h: MatrixJson {
                rows: 2,
                cols: 2,
                data: vec![2.0, 0.5, 0.5, 1.0],
            },
            a: MatrixJson {
                rows: 1,
                cols: 2,
                data: vec![1.0, 1.0],
            },
            qps: vec![QpJson {
                f: vec![-1.0, 0.0],
                a_lower: vec![None],
                a_upper: vec![Some(0.3)],
                lb: vec![Some(-1.0), None],
                ub: vec![None, Some(2.0)],
            }],
        }
    }

    #[test]
    fn round_trips_with_null_as_unbounded() {
        let s = tiny();
        let text = serde_json::to_string(&s).unwrap();
        assert!(text.contains("\"A_lower\":[null]"), "{text}");
        let back: QpSequence = serde_json::from_str(&text).unwrap();
        assert_eq!(back, s);
        let p = back.problem(0).unwrap();
        assert_eq!(p.bl[0], f64::NEG_INFINITY);
        assert_eq!(p.ub[0], f64::INFINITY);
        assert_eq!(p.h[(0, 1)], 0.5);
        assert!(back.problem(1).is_none());
    }

    #[test]
    fn extra_keys_are_ignored() {
        let text = r#"{"format":"mpc-qp-sequence/v1","comment":"x","H":{"rows":1,"cols":1,"data":[1]},
            "A":{"rows":0,"cols":1,"data":[]},"qps":[{"f":[1],"A_lower":[],"A_upper":[],"lb":[null],"ub":[null],"t":0}]}"#;
        let s: QpSequence = serde_json::from_str(text).unwrap();
        assert_eq!(s.check(), Ok(()));
    }

    #[test]
    fn entries_whose_products_overflow_are_rejected() {
        // The hostile probe's false "Solved": A entries of 1e308.
        let mut s = tiny();
        s.h.data[0] = 1e300;
        assert!(s.check().unwrap_err().contains("H.data[0] = 1e300"));
        let mut s = tiny();
        s.qps[0].f[1] = -1e308;
        assert!(s.check().unwrap_err().contains("qps[0].f[1]"));
        let mut s = tiny();
        s.h.data[0] = MAX_ENTRY;
        assert_eq!(s.check(), Ok(()));
    }

    #[test]
    fn bad_files_say_what_is_wrong() {
        let mut s = tiny();
        s.qps[0].f.push(1.0);
        assert!(s.check().unwrap_err().contains("qps[0].f has 3 entries"));
        let mut s = tiny();
        s.h.data[1] = 0.7;
        assert!(s.check().unwrap_err().contains("not symmetric"));
        let mut s = tiny();
        s.format = "v0".into();
        assert!(s.check().unwrap_err().contains("format"));
        let mut s = tiny();
        s.qps[0].a_lower[0] = Some(1.0);
        assert!(s.check().unwrap_err().contains("lower above upper"));
        // n = 2^32: n*n wraps to 0 in release builds; must be an error, not an
        // out-of-bounds index
        let mut s = tiny();
        s.h.rows = 1 << 32;
        s.h.cols = 1 << 32;
        s.h.data.clear();
        let e = s.check().unwrap_err();
        assert!(e.contains("overflows"), "{e}");
        let mut s = tiny();
        s.h.rows = 1 << 31;
        s.h.cols = 1 << 31;
        assert!(s.check().unwrap_err().contains("H.data has 4 entries"));
        let mut s = tiny();
        s.a.rows = usize::MAX;
        s.a.cols = 2;
        assert!(s.check().unwrap_err().contains("overflows"));
        let dir = std::env::temp_dir().join("recede-qpseq-test");
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("bad.json");
        std::fs::write(&p, "{\"format\": 3}").unwrap();
        let e = QpSequence::load(&p).unwrap_err().to_string();
        assert!(e.contains("bad.json") && e.contains("QP sequence"), "{e}");
    }
}
