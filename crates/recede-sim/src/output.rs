//! CSV output of a run, written atomically ([`crate::atomic`]): a reader
//! sees the previous file or the complete new one, never a truncated one.

use crate::atomic::AtomicFile;
use crate::error::{Result, SimError};
use crate::sim::SimResult;
use std::path::Path;

/// Writes a run as CSV: `t`, the states, the measurements, the inputs, the
/// references and the solve time, one row per sample. The file appears
/// complete or not at all (temporary file + rename).
///
/// # Errors
/// [`SimError::Io`] if the file cannot be written (the destination is then
/// left as it was).
pub fn write_csv(
    path: &Path,
    res: &SimResult,
    state_names: &[String],
    input_names: &[String],
) -> Result<()> {
    let io = |e: std::io::Error| SimError::Io {
        path: path.to_path_buf(),
        source: e,
    };
    let mut w = csv::Writer::from_writer(AtomicFile::create(path)?);
    let nx = res.x.first().map_or(0, Vec::len);
    let ny = res.y.first().map_or(0, Vec::len);
    let nu = res.u.first().map_or(0, Vec::len);
    let nr = res.reference.first().map_or(0, Vec::len);
    let name = |names: &[String], i: usize, p: &str| {
        names
            .get(i)
            .map(|s| s.split(' ').next().unwrap_or(s).to_string())
            .unwrap_or_else(|| format!("{p}{i}"))
    };
    let mut header = vec!["t".to_string()];
    header.extend((0..nx).map(|i| name(state_names, i, "x")));
    header.extend((0..ny).map(|i| format!("y_{}", name(state_names, i, "y"))));
    header.extend((0..nu).map(|i| name(input_names, i, "u")));
    header.extend((0..nr).map(|i| format!("ref_{i}")));
    header.push("solve_time_s".into());
    header.push("qp_iterations".into());
    w.write_record(&header).map_err(|e| io(e.into()))?;
    for k in 0..res.t.len() {
        let mut row = vec![format!("{}", res.t[k])];
        row.extend(res.x[k].iter().map(|v| format!("{v}")));
        row.extend(res.y[k].iter().map(|v| format!("{v}")));
        row.extend(res.u[k].iter().map(|v| format!("{v}")));
        row.extend(res.reference[k].iter().map(|v| format!("{v}")));
        let st = res.solve_time[k];
        row.push(if st.is_nan() {
            String::new()
        } else {
            format!("{st}")
        });
        row.push(format!("{}", res.iterations[k]));
        w.write_record(&row).map_err(|e| io(e.into()))?;
    }
    w.into_inner()
        .map_err(|e| io(std::io::Error::other(e.error().to_string())))?
        .commit()
}
