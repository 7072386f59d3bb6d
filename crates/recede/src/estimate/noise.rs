//! Noise covariances of the estimation model and their validation.
//!
//! The model of every estimator in [`crate::estimate`] is
//!
//! ```text
//! x(k+1) = A x(k) + B u(k) + Bv v(k) + G w(k),     cov(w) = Qn
//! y(k)   = C x(k) + D u(k) + Dv v(k) + e(k),       cov(e) = Rn
//! ```
//!
//! with white, zero-mean, uncorrelated `w` and `e` (no cross-covariance).

use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;

/// Relative tolerance of the symmetry check: `|S(i,j) - S(j,i)|` may be at
/// most this times the largest entry (round-off of a user-assembled matrix).
pub const SYMMETRY_TOL: f64 = 1e-10;
/// Relative tolerance of the definiteness check: the smallest eigenvalue of
/// a semi-definite covariance may be as low as minus this times the largest
/// (round-off); a definite one must exceed plus this times the largest.
pub const DEFINITENESS_TOL: f64 = 1e-12;

/// The noise covariances `Qn`, `Rn` and the process-noise input `G`
/// (plain data; validated against a model by the estimators).
#[derive(Debug, Clone, PartialEq)]
pub struct Noise {
    /// Process-noise covariance `Qn` (nw x nw), symmetric positive
    /// semi-definite. Per sample: it is the covariance of the discrete-time
    /// `w(k)`, also for the extended Kalman filter.
    pub process: DMatrix<f64>,
    /// Measurement-noise covariance `Rn` (ny x ny), symmetric positive
    /// definite.
    pub measurement: DMatrix<f64>,
    /// Process-noise input `G` (nx x nw); `None` (default) is the identity,
    /// so that `w` enters every state and `nw = nx`.
    pub input: Option<DMatrix<f64>>,
}

impl Noise {
    /// `Qn` and `Rn` with `G = I`.
    ///
    /// ```
    /// use nalgebra::DMatrix;
    /// let n = recede::estimate::Noise::new(DMatrix::identity(2, 2), DMatrix::identity(1, 1) * 0.1);
    /// assert!(n.validate(2, 1).is_ok());
    /// ```
    pub fn new(process: DMatrix<f64>, measurement: DMatrix<f64>) -> Self {
        Noise {
            process,
            measurement,
            input: None,
        }
    }

    /// Diagonal `Qn = diag(q)` and `Rn = diag(r)`, `G = I`.
    pub fn diagonal(q: &[f64], r: &[f64]) -> Self {
        let diag = |v: &[f64]| DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(v));
        Noise::new(diag(q), diag(r))
    }

    /// Sets the process-noise input `G` (nx x nw).
    pub fn with_input(mut self, g: DMatrix<f64>) -> Self {
        self.input = Some(g);
        self
    }

    /// Checks the shapes against `nx` states and `ny` outputs and that `Qn`
    /// is a covariance (symmetric positive semi-definite) and `Rn` a
    /// non-singular one (symmetric positive definite).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`] or
    /// [`MpcError::Covariance`], naming the matrix.
    pub fn validate(&self, nx: usize, ny: usize) -> Result<()> {
        let nw = match &self.input {
            Some(g) => {
                check::shape("G (process noise input)", g, nx, g.ncols())?;
                check::finite_matrix("G (process noise input)", g)?;
                g.ncols()
            }
            None => nx,
        };
        covariance("Qn (process noise covariance)", &self.process, nw, false)?;
        covariance(
            "Rn (measurement noise covariance)",
            &self.measurement,
            ny,
            true,
        )?;
        Ok(())
    }

    /// `W = G Qn G'` (nx x nx), symmetrised: the covariance of the noise
    /// that enters the state, after [`Noise::validate`].
    ///
    /// # Errors
    /// As [`Noise::validate`].
    pub fn state_covariance(&self, nx: usize, ny: usize) -> Result<DMatrix<f64>> {
        self.validate(nx, ny)?;
        let w = match &self.input {
            Some(g) => g * &self.process * g.transpose(),
            None => self.process.clone(),
        };
        Ok((&w + w.transpose()) * 0.5)
    }
}

/// Checks that `s` is an `n x n` covariance: finite, symmetric (to
/// [`SYMMETRY_TOL`] relative) and positive semi-definite (`strict = false`)
/// or positive definite (`strict = true`), by the eigenvalues of its
/// symmetric part to [`DEFINITENESS_TOL`] relative.
///
/// ```
/// use nalgebra::dmatrix;
/// use recede::estimate::covariance;
/// assert!(covariance("P0", &dmatrix![1.0, 0.5; 0.5, 1.0], 2, true).is_ok());
/// assert!(covariance("P0", &dmatrix![1.0, 2.0; 2.0, 1.0], 2, false).is_err()); // eigenvalue -1
/// ```
///
/// # Errors
/// [`MpcError::Dimension`] for a wrong size, [`MpcError::NonFinite`] for NaN
/// or infinite entries, [`MpcError::Covariance`] for an asymmetric or
/// indefinite matrix, [`MpcError::Numerical`] if the eigenvalue iteration
/// does not converge; every error names `what`.
pub fn covariance(what: &str, s: &DMatrix<f64>, n: usize, strict: bool) -> Result<()> {
    check::shape(what, s, n, n)?;
    check::finite_matrix(what, s)?;
    let required = if strict {
        "symmetric positive definite"
    } else {
        "symmetric positive semi-definite"
    };
    let fail = |reason: String| MpcError::Covariance {
        what: what.into(),
        required: required.into(),
        reason,
    };
    let scale = s.amax();
    for i in 0..n {
        for j in 0..i {
            let gap = (s[(i, j)] - s[(j, i)]).abs();
            if gap > SYMMETRY_TOL * scale {
                return Err(fail(format!(
                    "not symmetric: entry ({i}, {j}) = {} but ({j}, {i}) = {}",
                    s[(i, j)],
                    s[(j, i)]
                )));
            }
        }
    }
    if n == 0 {
        return Ok(());
    }
    let sym = (s + s.transpose()) * 0.5;
    let eig = sym
        .try_symmetric_eigen(f64::EPSILON, super::MAX_FACTOR_ITER)
        .ok_or_else(|| {
            MpcError::numerical(
                what,
                "the symmetric eigenvalue iteration did not converge (badly scaled matrix?)",
            )
        })?
        .eigenvalues;
    let min = eig.min();
    let max = eig.amax();
    let tol = DEFINITENESS_TOL * max;
    if strict && min <= tol {
        return Err(fail(format!(
            "smallest eigenvalue is {min:e} (largest {max:e})"
        )));
    }
    if !strict && min < -tol {
        return Err(fail(format!(
            "negative eigenvalue {min:e} (largest {max:e})"
        )));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn bad_covariances_are_typed_errors_that_name_the_matrix() {
        let asym = dmatrix![1.0, 0.1; 0.0, 1.0];
        let e = covariance("Qn", &asym, 2, false).unwrap_err();
        assert!(matches!(e, MpcError::Covariance { .. }), "{e}");
        assert!(e.to_string().contains("not symmetric"), "{e}");
        let indefinite = dmatrix![1.0, 0.0; 0.0, -1e-3];
        let e = covariance("Qn", &indefinite, 2, false).unwrap_err();
        assert!(matches!(e, MpcError::Covariance { .. }), "{e}");
        // Semi-definite is a covariance, but not a non-singular one.
        let semi = dmatrix![1.0, 1.0; 1.0, 1.0];
        assert!(covariance("Qn", &semi, 2, false).is_ok());
        let e = covariance("Rn", &semi, 2, true).unwrap_err();
        assert!(matches!(e, MpcError::Covariance { .. }), "{e}");
        let e = covariance("Rn", &semi, 3, true).unwrap_err();
        assert!(matches!(e, MpcError::Dimension { .. }), "{e}");
        let e = covariance("Rn", &dmatrix![f64::NAN], 1, true).unwrap_err();
        assert!(matches!(e, MpcError::NonFinite { .. }), "{e}");
        assert!(e.to_string().contains("Rn"), "{e}");
    }

    #[test]
    fn noise_validation_checks_every_matrix() {
        let ok = Noise::diagonal(&[1.0, 1.0], &[0.1]);
        assert!(ok.validate(2, 1).is_ok());
        let e = ok.validate(3, 1).unwrap_err();
        assert!(e.to_string().contains("Qn"), "{e}");
        let e = Noise::diagonal(&[1.0, 1.0], &[0.0])
            .validate(2, 1)
            .unwrap_err();
        assert!(matches!(e, MpcError::Covariance { .. }) && e.to_string().contains("Rn"));
        let g = Noise::diagonal(&[1.0], &[0.1]).with_input(dmatrix![1.0; 0.5]);
        assert!(g.validate(2, 1).is_ok());
        let w = g.state_covariance(2, 1).unwrap();
        assert_eq!(w, dmatrix![1.0, 0.5; 0.5, 0.25]);
        let e = g.validate(3, 1).unwrap_err();
        assert!(e.to_string().contains("G (process noise input)"), "{e}");
    }
}
