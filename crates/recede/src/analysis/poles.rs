//! Open- and closed-loop poles: eigenvalues of `A` (3.65) and `A - B K` (3.66).

use crate::check;
use crate::error::Result;
use crate::model::LinearModel;
use nalgebra::{Complex, DMatrix};

/// Eigenvalues of a real square matrix, sorted by real part and then by
/// imaginary part (so a conjugate pair appears as `re - i im`, `re + i im`).
///
/// Computed from the real Schur form ([`crate::linalg::schur`]); real eigenvalues
/// have an imaginary part of exactly zero.
///
/// ```
/// use nalgebra::dmatrix;
/// // Companion matrix of (z - 1)(z - 2) = z^2 - 3z + 2.
/// let p = recede::analysis::poles(&dmatrix![3.0, -2.0; 1.0, 0.0]).unwrap();
/// assert!((p[0].re - 1.0).abs() < 1e-12 && (p[1].re - 2.0).abs() < 1e-12);
/// ```
///
/// # Errors
/// [`crate::MpcError::Dimension`] if `a` is not square, [`crate::MpcError::NonFinite`] for
/// NaN or infinite entries, [`crate::MpcError::Numerical`] if the Schur iteration
/// does not converge.
pub fn poles(a: &DMatrix<f64>) -> Result<Vec<Complex<f64>>> {
    let n = a.nrows();
    check::shape("A (state matrix)", a, n, n)?;
    check::finite_matrix("A (state matrix)", a)?;
    if n == 0 {
        return Ok(Vec::new());
    }
    let schur = crate::linalg::schur("poles (eigenvalues of A)", a.clone())?;
    let mut p: Vec<Complex<f64>> = schur.complex_eigenvalues().iter().copied().collect();
    sort_complex(&mut p);
    Ok(p)
}

/// Closed-loop poles of the state feedback `u = -K x` on a (discrete or
/// continuous) model: the eigenvalues of `A - B K` (3.64, 3.66), sorted as
/// in [`poles`]. For unconstrained MPC, `K = K0 Psi`.
///
/// # Errors
/// [`crate::MpcError::Dimension`] if `k` is not `nu x nx`, [`crate::MpcError::NonFinite`],
/// or [`crate::MpcError::Numerical`] as in [`poles`].
pub fn closed_loop_poles(model: &LinearModel, k: &DMatrix<f64>) -> Result<Vec<Complex<f64>>> {
    check::shape("K (feedback gain)", k, model.nu(), model.nx())?;
    check::finite_matrix("K (feedback gain)", k)?;
    poles(&(&model.a - &model.b * k))
}

/// The largest modulus among the eigenvalues of `a` (discrete-time
/// stability: `< 1`).
///
/// # Errors
/// As [`poles`].
pub fn spectral_radius(a: &DMatrix<f64>) -> Result<f64> {
    Ok(poles(a)?.iter().map(|z| z.norm()).fold(0.0, f64::max))
}

/// Sorts by real part, then imaginary part (total order, NaN last).
pub(crate) fn sort_complex(p: &mut [Complex<f64>]) {
    p.sort_by(|x, y| x.re.total_cmp(&y.re).then(x.im.total_cmp(&y.im)));
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::error::MpcError;
    use nalgebra::dmatrix;

    #[test]
    fn companion_matrix_of_known_polynomial() {
        // (z - 0.5)(z^2 + 1) = z^3 - 0.5 z^2 + z - 0.5: roots 0.5, -i, +i.
        let a = dmatrix![0.5, -1.0, 0.5; 1.0, 0.0, 0.0; 0.0, 1.0, 0.0];
        let p = poles(&a).unwrap();
        let want = [
            Complex::new(0.0, -1.0),
            Complex::new(0.0, 1.0),
            Complex::new(0.5, 0.0),
        ];
        assert_eq!(p.len(), 3);
        for (g, w) in p.iter().zip(want) {
            assert!((g - w).norm() < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn rotation_has_conjugate_pair_sorted_by_imaginary_part() {
        let (c, s) = (0.3f64.cos(), 0.3f64.sin());
        let p = poles(&dmatrix![c, -s; s, c]).unwrap();
        assert!(p[0].im < 0.0 && p[1].im > 0.0);
        assert!((p[1] - Complex::new(c, s)).norm() < 1e-14);
    }

    #[test]
    fn non_square_and_nan_are_errors() {
        assert!(matches!(
            poles(&DMatrix::zeros(2, 3)),
            Err(MpcError::Dimension { .. })
        ));
        assert!(matches!(
            poles(&dmatrix![f64::NAN]),
            Err(MpcError::NonFinite { .. })
        ));
        assert!(poles(&DMatrix::zeros(0, 0)).unwrap().is_empty());
    }

    #[test]
    fn closed_loop_of_scalar_feedback() {
        let m = LinearModel::discrete(
            dmatrix![1.2],
            dmatrix![1.0],
            dmatrix![1.0],
            dmatrix![0.0],
            0.1,
        )
        .unwrap();
        let p = closed_loop_poles(&m, &dmatrix![0.7]).unwrap();
        assert!((p[0].re - 0.5).abs() < 1e-15);
        assert!(closed_loop_poles(&m, &dmatrix![0.7, 1.0]).is_err());
    }
}
