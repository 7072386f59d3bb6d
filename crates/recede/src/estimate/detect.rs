//! Detectability by the Popov-Belevitch-Hautus (PBH) test.
//!
//! `(C, A)` is detectable iff `rank [A - lambda I; C] = nx` for every
//! eigenvalue `lambda` of `A` with `|lambda| >= 1`. The augmented system of
//! an integrating disturbance model, `[A, Bd; 0, I]`, `[C, Cd]`, is
//! detectable iff `(C, A)` is and
//! `rank [A - I, Bd; C, Cd] = nx + nd` (Pannocchia & Rawlings 2003, Lemma 1;
//! Muske & Badgwell 2002), which needs `nd <= ny`.
//!
//! Numerically a rank is a singular value against a tolerance: a mode is
//! called unobservable when `sigma_min([A - lambda I; C]) <= PBH_TOL * scale`
//! with `scale = max(1, ||[A; C]||_F)`. [`PBH_TOL`] is `1e-6`: eigenvalues
//! of a defective (Jordan) block are computed only to about
//! `sqrt(eps) ~ 1.5e-8`, and `sigma_min` at such a computed eigenvalue is of
//! that order even when the exact mode is unobservable, so the tolerance
//! must sit well above it; a genuinely observable mode of a well-scaled
//! model has `sigma_min` orders of magnitude above `1e-6`. Modes with
//! `|lambda| >= 1 - PBH_TOL` count as not asymptotically stable (an
//! integrator computed as `0.9999999999` must be tested too). The
//! disturbance condition is tested at `lambda = 1` exactly.

use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::{Complex, ComplexField, DMatrix, SVD};

/// Relative tolerance of the PBH rank test (module docs).
pub const PBH_TOL: f64 = 1e-6;

/// The smallest singular value of `m`, by an iteration-capped SVD.
fn sigma_min<T: ComplexField<RealField = f64>>(m: DMatrix<T>, what: &str) -> Result<f64> {
    SVD::try_new(m, false, false, f64::EPSILON, super::MAX_FACTOR_ITER)
        .map(|svd| svd.singular_values.min())
        .ok_or_else(|| {
            MpcError::numerical(
                what,
                "the SVD of the PBH test matrix did not converge (badly scaled model?)",
            )
        })
}

/// The PBH value of one mode: `sigma_min([A - lambda I; C])`.
fn pbh_value(a: &DMatrix<f64>, c: &DMatrix<f64>, lambda: Complex<f64>) -> Result<f64> {
    let (n, ny) = (a.nrows(), c.nrows());
    let h = DMatrix::<Complex<f64>>::from_fn(n + ny, n, |i, j| {
        if i < n {
            let d = if i == j {
                lambda
            } else {
                Complex::new(0.0, 0.0)
            };
            Complex::new(a[(i, j)], 0.0) - d
        } else {
            Complex::new(c[(i - n, j)], 0.0)
        }
    });
    sigma_min(h, "detectability test")
}

/// Checks that `(C, A)` (discrete time) is detectable (module docs).
///
/// ```
/// use nalgebra::dmatrix;
/// use recede::estimate::check_detectable;
/// let a = dmatrix![1.0, 0.1; 0.0, 1.0]; // double integrator
/// assert!(check_detectable("position sensor", &a, &dmatrix![1.0, 0.0]).is_ok());
/// assert!(check_detectable("velocity sensor", &a, &dmatrix![0.0, 1.0]).is_err());
/// ```
///
/// # Errors
/// [`MpcError::Dimension`] / [`MpcError::NonFinite`] for bad matrices,
/// [`MpcError::NotDetectable`] naming `what`, the mode and its PBH value;
/// [`MpcError::Numerical`] if an eigenvalue or SVD iteration does not
/// converge.
pub fn check_detectable(what: &str, a: &DMatrix<f64>, c: &DMatrix<f64>) -> Result<()> {
    let n = a.nrows();
    check::shape("A (state matrix)", a, n, n)?;
    check::shape("C (output matrix)", c, c.nrows(), n)?;
    check::finite_matrix("A (state matrix)", a)?;
    check::finite_matrix("C (output matrix)", c)?;
    if n == 0 {
        return Ok(());
    }
    let scale = a.norm().hypot(c.norm()).max(1.0);
    for lambda in crate::analysis::poles(a)? {
        if lambda.norm() < 1.0 - PBH_TOL {
            continue;
        }
        let s = pbh_value(a, c, lambda)?;
        if s <= PBH_TOL * scale {
            return Err(MpcError::NotDetectable {
                what: what.into(),
                reason: format!(
                    "the mode at {:.6}{:+.6}i (|lambda| = {:.6}) is not observable from the outputs: \
                     sigma_min([A - lambda I; C]) = {s:.3e} <= {PBH_TOL:e} * {scale:.3e}",
                    lambda.re,
                    lambda.im,
                    lambda.norm()
                ),
            });
        }
    }
    Ok(())
}

/// Checks that the plant `(C, A)` augmented with the integrating
/// disturbances `d(k+1) = d(k)` that enter as `Bd d` (state) and `Cd d`
/// (outputs) is detectable: `nd <= ny`, `(C, A)` detectable, and
/// `rank [A - I, Bd; C, Cd] = nx + nd` (module docs).
///
/// ```
/// use nalgebra::{dmatrix, DMatrix};
/// use recede::estimate::check_disturbance_detectable;
/// // A plant with an integrator and an output disturbance on the integrated
/// // output: the disturbance cannot be told apart from the integrator state.
/// let (a, c) = (dmatrix![1.0, 0.1; 0.0, 0.5], dmatrix![1.0, 0.0]);
/// let e = check_disturbance_detectable("output disturbance", &a, &c,
///     &DMatrix::zeros(2, 1), &dmatrix![1.0]);
/// assert!(e.is_err());
/// // An input disturbance on the same plant is fine.
/// assert!(check_disturbance_detectable("input disturbance", &a, &c,
///     &dmatrix![0.0; 0.1], &DMatrix::zeros(1, 1)).is_ok());
/// ```
///
/// # Errors
/// [`MpcError::Dimension`] / [`MpcError::NonFinite`] for bad matrices,
/// [`MpcError::NotDetectable`] naming `what` with the failed condition;
/// [`MpcError::Numerical`] as [`check_detectable`].
pub fn check_disturbance_detectable(
    what: &str,
    a: &DMatrix<f64>,
    c: &DMatrix<f64>,
    bd: &DMatrix<f64>,
    cd: &DMatrix<f64>,
) -> Result<()> {
    let (n, ny, nd) = (a.nrows(), c.nrows(), bd.ncols());
    check::shape("Bd (disturbance to state)", bd, n, nd)?;
    check::shape("Cd (disturbance to outputs)", cd, ny, nd)?;
    check::finite_matrix("Bd (disturbance to state)", bd)?;
    check::finite_matrix("Cd (disturbance to outputs)", cd)?;
    if nd > ny {
        return Err(MpcError::NotDetectable {
            what: what.into(),
            reason: format!(
                "{nd} integrating disturbances but only {ny} outputs (at most one per output)"
            ),
        });
    }
    check_detectable(what, a, c)?;
    if nd == 0 {
        return Ok(());
    }
    let mut m = DMatrix::<f64>::zeros(n + ny, n + nd);
    m.view_mut((0, 0), (n, n))
        .copy_from(&(a - DMatrix::<f64>::identity(n, n)));
    m.view_mut((0, n), (n, nd)).copy_from(bd);
    m.view_mut((n, 0), (ny, n)).copy_from(c);
    m.view_mut((n, n), (ny, nd)).copy_from(cd);
    let scale = (a.norm().powi(2) + bd.norm().powi(2) + c.norm().powi(2) + cd.norm().powi(2))
        .sqrt()
        .max(1.0);
    let s = sigma_min(m, "disturbance detectability test")?;
    if s <= PBH_TOL * scale {
        return Err(MpcError::NotDetectable {
            what: what.into(),
            reason: format!(
                "rank [A - I, Bd; C, Cd] < nx + nd = {} (sigma_min = {s:.3e} <= {PBH_TOL:e} * {scale:.3e}): \
                 a constant disturbance is indistinguishable from a plant mode at 1 \
                 (e.g. an output disturbance on an output the plant integrates); \
                 use input disturbances or fewer disturbance channels",
                n + nd
            ),
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn eigenvalue_at_one_with_output_disturbances_is_not_detectable() {
        // A has eigenvalues 1, 1.05 and 0.9 (found by accident while writing
        // the Kalman reference script); (C, A) is observable, but output
        // disturbances on both outputs make the augmented system lose rank.
        let a = dmatrix![1.1, 0.1, 0.0; -0.05, 0.95, 0.1; 0.0, 0.0, 0.9];
        let c = dmatrix![1.0, 0.0, 0.0; 0.0, 0.0, 1.0];
        assert!(check_detectable("plant", &a, &c).is_ok());
        let e = check_disturbance_detectable(
            "plant with output disturbances",
            &a,
            &c,
            &DMatrix::zeros(3, 2),
            &DMatrix::identity(2, 2),
        )
        .unwrap_err();
        assert!(matches!(e, MpcError::NotDetectable { .. }), "{e}");
        assert!(e.to_string().contains("rank [A - I, Bd; C, Cd]"), "{e}");
        // With A(0,0) = 1.12 there is no eigenvalue at 1: detectable.
        let mut a2 = a.clone();
        a2[(0, 0)] = 1.12;
        check_disturbance_detectable(
            "ok",
            &a2,
            &c,
            &DMatrix::zeros(3, 2),
            &DMatrix::identity(2, 2),
        )
        .unwrap();
    }

    #[test]
    fn unobservable_unstable_mode_is_named() {
        let a = dmatrix![1.2, 0.0; 0.0, 0.5];
        let e = check_detectable("plant", &a, &dmatrix![0.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("1.200000"), "{e}");
        // The same mode stable is fine (detectable, not observable).
        assert!(
            check_detectable("plant", &dmatrix![0.8, 0.0; 0.0, 0.5], &dmatrix![0.0, 1.0]).is_ok()
        );
    }

    #[test]
    fn more_disturbances_than_outputs_is_not_detectable() {
        let a = dmatrix![0.5];
        let e = check_disturbance_detectable(
            "x",
            &a,
            &dmatrix![1.0],
            &dmatrix![1.0, 0.0],
            &dmatrix![0.0, 1.0],
        )
        .unwrap_err();
        assert!(
            e.to_string()
                .contains("2 integrating disturbances but only 1"),
            "{e}"
        );
    }
}
