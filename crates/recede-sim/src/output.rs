//! CSV output of a run, written atomically ([`crate::atomic`]): a reader
//! sees the previous file or the complete new one, never a truncated one.

use crate::atomic::AtomicFile;
use crate::error::{Result, SimError};
use crate::sim::SimResult;
use std::path::Path;

/// The column names of the signals of a run: the states, outputs and
/// inputs (the first word of each name, e.g. `x` of `x (ft)`; `x0..`, `y0..`,
/// `u0..` where no name is given). References are `ref_<output>`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Columns {
    /// State names.
    pub states: Vec<String>,
    /// Output names.
    pub outputs: Vec<String>,
    /// Input names.
    pub inputs: Vec<String>,
}

/// The CSV header of a run with `nx` states, `ny` outputs, `nu` inputs and
/// `nr` references: `t`, states, outputs, inputs, references,
/// `solve_time_s`, `qp_iterations`.
pub fn header(cols: &Columns, nx: usize, ny: usize, nu: usize, nr: usize) -> Vec<String> {
    let name = |names: &[String], i: usize, p: &str| {
        names
            .get(i)
            .and_then(|s| s.split(' ').next())
            .filter(|s| !s.is_empty())
            .map(str::to_string)
            .unwrap_or_else(|| format!("{p}{i}"))
    };
    let mut h = vec!["t".to_string()];
    h.extend((0..nx).map(|i| name(&cols.states, i, "x")));
    h.extend((0..ny).map(|i| name(&cols.outputs, i, "y")));
    h.extend((0..nu).map(|i| name(&cols.inputs, i, "u")));
    h.extend((0..nr).map(|i| format!("ref_{}", name(&cols.outputs, i, "y"))));
    h.push("solve_time_s".into());
    h.push("qp_iterations".into());
    h
}

/// The estimates of a run with an estimator: per control step, the
/// estimate `[x; d]` it used, recorded at the step's sample time.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimateLog {
    /// Column names (`<state>_hat`, then `d_<signal>_hat`).
    pub names: Vec<String>,
    /// `(t, estimate)` per control step, in time order.
    pub rows: Vec<(f64, Vec<f64>)>,
}

impl EstimateLog {
    /// An empty log with these column names.
    pub fn new(names: Vec<String>) -> Self {
        EstimateLog {
            names,
            rows: Vec::new(),
        }
    }

    /// Records the estimate used at sample time `t`.
    pub fn push(&mut self, t: f64, values: &[f64]) {
        self.rows.push((t, values.to_vec()));
    }
}

/// Writes a run as CSV, one row per sample, with the columns of [`header`].
/// The file appears complete or not at all (temporary file + rename).
///
/// # Errors
/// [`SimError::Io`] if the file cannot be written (the destination is then
/// left as it was).
pub fn write_run_csv(path: &Path, res: &SimResult, cols: &Columns) -> Result<()> {
    write_run_csv_with(path, res, cols, None)
}

/// As [`write_run_csv`], with the estimates of `estimates` as the last
/// columns (after `qp_iterations`), in the log's order: the state
/// estimates, then the disturbance estimates. A sample where the
/// controller did not run (it applies more than one control per solve)
/// has empty estimate cells.
///
/// # Errors
/// As [`write_run_csv`].
pub fn write_run_csv_with(
    path: &Path,
    res: &SimResult,
    cols: &Columns,
    estimates: Option<&EstimateLog>,
) -> Result<()> {
    let io = |e: std::io::Error| SimError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    let nx = res.x.first().map_or(0, Vec::len);
    let ny = res.outputs.first().map_or(0, Vec::len);
    let nu = res.u.first().map_or(0, Vec::len);
    let nr = res.reference.first().map_or(0, Vec::len);
    let mut head = header(cols, nx, ny, nu, nr);
    let n_est = estimates.map_or(0, |e| e.names.len());
    if let Some(e) = estimates {
        head.extend(e.names.iter().cloned());
    }
    w.write_record(head).map_err(|e| io(e.into()))?;
    let mut next = 0usize;
    for k in 0..res.t.len() {
        let mut row = vec![format!("{}", res.t[k])];
        row.extend(res.x[k].iter().map(|v| format!("{v}")));
        if let Some(o) = res.outputs.get(k) {
            row.extend(o.iter().map(|v| format!("{v}")));
        }
        row.extend(res.u[k].iter().map(|v| format!("{v}")));
        row.extend(res.reference[k].iter().map(|v| format!("{v}")));
        let st = res.solve_time[k];
        row.push(if st.is_nan() {
            String::new()
        } else {
            format!("{st}")
        });
        row.push(format!("{}", res.iterations[k]));
        if let Some(e) = estimates {
            // The log's times are the same f64 sample times as res.t.
            while e.rows.get(next).is_some_and(|(t, _)| *t < res.t[k]) {
                next += 1;
            }
            match e.rows.get(next) {
                Some((t, v)) if *t == res.t[k] => {
                    row.extend(v.iter().take(n_est).map(|x| format!("{x}")));
                    row.extend((v.len()..n_est).map(|_| String::new()));
                    next += 1;
                }
                _ => row.extend((0..n_est).map(|_| String::new())),
            }
        }
        w.write_record(&row).map_err(|e| io(e.into()))?;
    }
    w.into_inner()
        .map_err(|e| io(std::io::Error::other(e.error().to_string())))?
        .commit()
}

/// Writes a run as CSV with states named by `state_names`, outputs unnamed
/// (`y0..`) and inputs by `input_names` (see [`write_run_csv`]).
///
/// # Errors
/// [`SimError::Io`] if the file cannot be written.
pub fn write_csv(
    path: &Path,
    res: &SimResult,
    state_names: &[String],
    input_names: &[String],
) -> Result<()> {
    let cols = Columns {
        states: state_names.to_vec(),
        outputs: Vec::new(),
        inputs: input_names.to_vec(),
    };
    write_run_csv(path, res, &cols)
}
