//! Validation helpers shared by constructors and the per-step updates:
//! shapes, finiteness, bounds, definiteness. Each builds its error message
//! only when the check fails, so a successful check does not allocate.

use crate::error::{MpcError, Result};
use nalgebra::{DMatrix, DVector};

/// Checks that `m` is `rows x cols`.
///
/// # Errors
/// [`MpcError::Dimension`] naming `what`.
pub fn shape(what: &str, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() != rows || m.ncols() != cols {
        return Err(MpcError::dim(
            what,
            format!("{rows}x{cols}"),
            format!("{}x{}", m.nrows(), m.ncols()),
        ));
    }
    Ok(())
}

/// Checks that `v` has `len` entries.
///
/// # Errors
/// [`MpcError::Dimension`] naming `what`.
pub fn len(what: &str, v: &[f64], len: usize) -> Result<()> {
    if v.len() != len {
        return Err(MpcError::dim(what, len, v.len()));
    }
    Ok(())
}

/// Checks that every entry of `m` is finite.
///
/// # Errors
/// [`MpcError::NonFinite`] with the (row, col) of the first bad entry.
pub fn finite_matrix(what: &str, m: &DMatrix<f64>) -> Result<()> {
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(MpcError::NonFinite {
                    what: what.into(),
                    index: format!("({i}, {j})"),
                });
            }
        }
    }
    Ok(())
}

/// Checks that every entry of `v` is finite.
///
/// # Errors
/// [`MpcError::NonFinite`] with the index of the first bad entry.
pub fn finite(what: &str, v: &[f64]) -> Result<()> {
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(MpcError::NonFinite {
            what: what.into(),
            index: format!("[{i}]"),
        });
    }
    Ok(())
}

/// Checks that no entry is NaN (infinite bounds are allowed).
///
/// # Errors
/// [`MpcError::NonFinite`] with the index of the first NaN.
pub fn not_nan(what: &str, v: &[f64]) -> Result<()> {
    if let Some(i) = v.iter().position(|x| x.is_nan()) {
        return Err(MpcError::NonFinite {
            what: what.into(),
            index: format!("[{i}] (NaN)"),
        });
    }
    Ok(())
}

/// Checks that `lower[i] <= upper[i]` for every i and that neither has NaN
/// (infinite entries are allowed and mean no bound). The message (naming
/// `what (lower)`, `what (upper)` or `what`) is built only on failure: this
/// runs on every control step.
///
/// # Errors
/// [`MpcError::NonFinite`] for a NaN, [`MpcError::Dimension`] if the
/// lengths differ, [`MpcError::Bounds`] for a crossing pair.
pub fn bounds(what: &str, lower: &[f64], upper: &[f64]) -> Result<()> {
    let side = |s: &str| format!("{what} ({s})");
    if let Some(i) = lower.iter().position(|x| x.is_nan()) {
        return Err(MpcError::NonFinite {
            what: side("lower"),
            index: format!("[{i}] (NaN)"),
        });
    }
    if let Some(i) = upper.iter().position(|x| x.is_nan()) {
        return Err(MpcError::NonFinite {
            what: side("upper"),
            index: format!("[{i}] (NaN)"),
        });
    }
    if upper.len() != lower.len() {
        return Err(MpcError::dim(side("upper"), lower.len(), upper.len()));
    }
    for (i, (&l, &u)) in lower.iter().zip(upper).enumerate() {
        if l > u {
            return Err(MpcError::Bounds {
                what: what.into(),
                index: i,
                lower: l,
                upper: u,
            });
        }
    }
    Ok(())
}

/// [`bounds`] for a pair that must have `len` entries each.
///
/// # Errors
/// [`MpcError::Dimension`] naming `what (lower)` or `what (upper)`, then
/// those of [`bounds`].
pub fn bounds_of_len(what: &str, lower: &[f64], upper: &[f64], len: usize) -> Result<()> {
    if lower.len() != len {
        return Err(MpcError::dim(format!("{what} (lower)"), len, lower.len()));
    }
    if upper.len() != len {
        return Err(MpcError::dim(format!("{what} (upper)"), len, upper.len()));
    }
    bounds(what, lower, upper)
}

/// Checks that a square matrix is symmetric positive semi-definite
/// (`strict = false`) or positive definite (`strict = true`).
///
/// Symmetry is checked to a relative tolerance of 1e-10 (round-off in a
/// user-assembled matrix); definiteness by the smallest eigenvalue of the
/// symmetric part, with a tolerance of 1e-12 times the largest.
///
/// # Errors
/// [`MpcError::Dimension`], [`MpcError::NonFinite`] or [`MpcError::Weight`].
pub fn weight(what: &str, w: &DMatrix<f64>, n: usize, strict: bool) -> Result<()> {
    shape(what, w, n, n)?;
    finite_matrix(what, w)?;
    let required = if strict {
        "positive definite"
    } else {
        "positive semi-definite"
    };
    let scale = w.amax().max(1.0);
    for i in 0..n {
        for j in 0..i {
            if (w[(i, j)] - w[(j, i)]).abs() > 1e-10 * scale {
                return Err(MpcError::Weight {
                    what: what.into(),
                    required: required.into(),
                    reason: format!("not symmetric at ({i}, {j})"),
                });
            }
        }
    }
    if n == 0 {
        return Ok(());
    }
    let eig = crate::linalg::symmetric_eigen(what, w.clone())?;
    let (mut min, mut max) = (f64::INFINITY, 0.0f64);
    for &e in eig.eigenvalues.iter() {
        min = min.min(e);
        max = max.max(e.abs());
    }
    let tol = 1e-12 * max.max(f64::MIN_POSITIVE);
    let bad = if strict { min <= tol } else { min < -tol };
    if bad {
        return Err(MpcError::Weight {
            what: what.into(),
            required: required.into(),
            reason: format!("smallest eigenvalue is {min:e}"),
        });
    }
    Ok(())
}

/// Converts a slice into a column vector (convenience for constructors).
pub fn col(v: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(v)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bound_errors_name_the_side_and_the_index() {
        let inf = f64::INFINITY;
        assert!(bounds("x", &[-inf, 0.0], &[inf, 0.0]).is_ok());
        let e = bounds("x", &[0.0, f64::NAN], &[1.0, 1.0]).unwrap_err();
        assert!(
            e.to_string().contains("x (lower)") && e.to_string().contains("[1]"),
            "{e}"
        );
        let e = bounds("x", &[0.0], &[f64::NAN]).unwrap_err();
        assert!(e.to_string().contains("x (upper)"), "{e}");
        let e = bounds("x", &[0.0, 2.0], &[1.0, 1.0]).unwrap_err();
        assert!(matches!(e, MpcError::Bounds { index: 1, .. }), "{e}");
        let e = bounds_of_len("x", &[0.0], &[1.0], 2).unwrap_err();
        assert!(
            matches!(e, MpcError::Dimension { .. }) && e.to_string().contains("x (lower)"),
            "{e}"
        );
        let e = bounds_of_len("x", &[0.0, 0.0], &[1.0], 2).unwrap_err();
        assert!(e.to_string().contains("x (upper)"), "{e}");
    }
}
