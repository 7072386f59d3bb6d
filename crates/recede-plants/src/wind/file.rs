//! Wind-profile files (docs/models.md §4).
//!
//! CSV: optional `#` comment lines at the top (blank lines are skipped too),
//! a header row, then one row per sample. The columns `z_agl_ft`
//! (altitude above ground, ft), `w_north_ftps` and `w_east_ftps` (wind
//! toward north `Wx` and east `Wy`, ft/s) must be present, in any order;
//! other columns are ignored (and may be blank). Heights increase strictly.
//! Every error names the file, the 1-based line and the column.

use super::WindProfile;
use crate::error::{PlantError, Result};
use std::path::{Path, PathBuf};

/// The required columns, in the order altitude, north, east.
pub const COLUMNS: [&str; 3] = ["z_agl_ft", "w_north_ftps", "w_east_ftps"];

impl WindProfile {
    /// Reads a profile file.
    ///
    /// # Errors
    /// [`PlantError::Io`] if the file cannot be read; [`PlantError::WindFile`]
    /// (file, line, column) if it is malformed, see [`WindProfile::parse`].
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| PlantError::Io {
            file: path.to_path_buf(),
            source,
        })?;
        Self::parse(&text, path)
    }

    /// Parses the text of a profile file; `file` names it in errors.
    ///
    /// ```
    /// use recede_plants::wind::WindProfile;
    /// let text = "# a comment\nz_agl_ft,w_north_ftps,w_east_ftps\n0,1,2\n100,3,4\n";
    /// let w = WindProfile::parse(text, "inline.csv".as_ref()).unwrap();
    /// assert_eq!(w.at(50.0), [2.0, 3.0]);
    /// let err = WindProfile::parse("z_agl_ft,w_north_ftps\n0,1\n", "bad.csv".as_ref()).unwrap_err();
    /// assert!(err.to_string().starts_with("bad.csv:1: w_east_ftps"));
    /// ```
    ///
    /// # Errors
    /// [`PlantError::WindFile`] for: no header (an empty file), a missing
    /// required column (reported at the header line), a row with too few
    /// cells, an empty or non-numeric or non-finite required cell, heights
    /// not strictly increasing, or no data rows.
    pub fn parse(text: &str, file: &Path) -> Result<Self> {
        let err = |line: usize, column: String, reason: String| PlantError::WindFile {
            file: PathBuf::from(file),
            line,
            column,
            reason,
        };
        let mut lines = text
            .lines()
            .enumerate()
            .map(|(i, l)| (i + 1, l.trim_end_matches('\r')))
            .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
        let last_line = text.lines().count();
        let (header_line, header) = lines.next().ok_or_else(|| {
            err(
                last_line + 1,
                "header".into(),
                "empty file: no header row".into(),
            )
        })?;
        let names: Vec<&str> = header.split(',').map(str::trim).collect();
        let mut idx = [0usize; 3];
        for (k, want) in COLUMNS.iter().enumerate() {
            idx[k] = names.iter().position(|n| n == want).ok_or_else(|| {
                err(
                    header_line,
                    (*want).to_string(),
                    format!("missing column (the header has: {})", names.join(", ")),
                )
            })?;
        }
        let col = |k: usize| format!("column {} ({})", idx[k] + 1, COLUMNS[k]);
        let (mut alt, mut north, mut east) = (Vec::new(), Vec::new(), Vec::new());
        for (line, row) in lines {
            let cells: Vec<&str> = row.split(',').map(str::trim).collect();
            let mut v = [0.0; 3];
            for k in 0..3 {
                let cell = cells.get(idx[k]).ok_or_else(|| {
                    err(
                        line,
                        col(k),
                        format!(
                            "the row has {} cells, the header {}",
                            cells.len(),
                            names.len()
                        ),
                    )
                })?;
                let x: f64 = cell
                    .parse()
                    .map_err(|_| err(line, col(k), format!("not a number: {cell:?}")))?;
                if !x.is_finite() {
                    return Err(err(line, col(k), format!("not finite: {cell:?}")));
                }
                v[k] = x;
            }
            if let Some(&prev) = alt.last() {
                if v[0] <= prev {
                    return Err(err(
                        line,
                        col(0),
                        format!("heights must increase strictly: {} after {prev}", v[0]),
                    ));
                }
            }
            alt.push(v[0]);
            north.push(v[1]);
            east.push(v[2]);
        }
        if alt.is_empty() {
            return Err(err(
                last_line + 1,
                col(0),
                "no data rows after the header".into(),
            ));
        }
        WindProfile::new(alt, north, east)
    }
}
