//! Small dense linear algebra shared by the core: iteration-capped SVD,
//! symmetric eigen- and real Schur decompositions, the pseudoinverse,
//! condition numbers, square roots of weights and block-diagonal stacks.
//!
//! Every SVD, symmetric eigendecomposition and Schur form of the crate goes
//! through this module. nalgebra's plain `svd()` / `symmetric_eigen()` iterate
//! without a limit, and on a matrix with a non-finite entry (or one whose
//! entries span more than the double range) they never return. Here a
//! non-finite input is rejected before the iteration starts and the iteration
//! is capped ([`max_iterations`]); both are a [`MpcError::Numerical`] naming
//! the matrix (`what`), never a hang or a silently wrong answer. On input that
//! converges the results are bit for bit those of nalgebra's plain calls (the
//! same algorithm and tolerance).

use crate::error::{MpcError, Result};
use nalgebra::{DMatrix, DVector, Dyn, Schur, SymmetricEigen, SVD};

/// Iteration cap of the SVD, symmetric eigen and Schur iterations for a
/// matrix whose larger dimension is `n`: `max(1000, 30 n^2)`.
///
/// LAPACK's bidiagonal SVD (`dbdsqr`) allows `6 n^2` implicit QR sweeps
/// (`MAXITR = 6`); nalgebra counts one iteration per sweep as well. Typical
/// convergence takes about `2 n`, so five times LAPACK's bound never cuts a
/// decomposition that would converge and still ends one that cannot.
pub fn max_iterations(n: usize) -> usize {
    n.saturating_mul(n).saturating_mul(30).max(1000)
}

/// The first non-finite entry of `m` as `(row, col)`, if any.
fn non_finite(m: &DMatrix<f64>) -> Option<(usize, usize)> {
    let k = m.iter().position(|v| !v.is_finite())?;
    Some((k % m.nrows(), k / m.nrows()))
}

fn reject_non_finite(what: &str, routine: &str, m: &DMatrix<f64>) -> Result<()> {
    match non_finite(m) {
        None => Ok(()),
        Some((i, j)) => Err(MpcError::numerical(
            what,
            format!(
                "{routine} of a {}x{} matrix with a non-finite entry at ({i}, {j}) = {} \
                 (an overflow upstream: e.g. a prediction over a horizon far longer than \
                 the plant's time constants)",
                m.nrows(),
                m.ncols(),
                m[(i, j)]
            ),
        )),
    }
}

fn not_converged(what: &str, routine: &str, shape: (usize, usize, f64), cap: usize) -> MpcError {
    let (rows, cols, scale) = shape;
    MpcError::numerical(
        what,
        format!(
            "{routine} of a {}x{} matrix (largest |entry| {scale:e}) did not converge in \
             {cap} iterations (entries spanning the whole floating-point range: e.g. a \
             sample time far beyond the plant's time constants)",
            rows, cols
        ),
    )
}

/// Singular value decomposition with an iteration cap.
///
/// # Errors
/// [`MpcError::Numerical`] naming `what` if `m` has a non-finite entry or the
/// iteration does not converge within [`max_iterations`].
pub fn svd(
    what: &str,
    m: DMatrix<f64>,
    compute_u: bool,
    compute_v: bool,
) -> Result<SVD<f64, Dyn, Dyn>> {
    reject_non_finite(what, "SVD", &m)?;
    let cap = max_iterations(m.nrows().max(m.ncols()));
    let shape = (m.nrows(), m.ncols(), m.amax());
    // nalgebra's own tolerance of `svd()`: 5 eps.
    SVD::try_new(m, compute_u, compute_v, 5.0 * f64::EPSILON, cap)
        .ok_or_else(|| not_converged(what, "SVD", shape, cap))
}

/// The singular values of `m` (in no particular order), iteration-capped.
///
/// # Errors
/// As [`svd`].
pub fn singular_values(what: &str, m: &DMatrix<f64>) -> Result<DVector<f64>> {
    Ok(svd(what, m.clone(), false, false)?.singular_values)
}

/// Eigendecomposition of a symmetric matrix (the lower triangle is read),
/// iteration-capped.
///
/// # Errors
/// [`MpcError::Numerical`] naming `what` if `m` has a non-finite entry or the
/// iteration does not converge within [`max_iterations`].
pub fn symmetric_eigen(what: &str, m: DMatrix<f64>) -> Result<SymmetricEigen<f64, Dyn>> {
    reject_non_finite(what, "symmetric eigendecomposition", &m)?;
    let cap = max_iterations(m.nrows());
    let shape = (m.nrows(), m.ncols(), m.amax());
    SymmetricEigen::try_new(m, f64::EPSILON, cap)
        .ok_or_else(|| not_converged(what, "symmetric eigendecomposition", shape, cap))
}

/// Real Schur form of a square matrix, iteration-capped.
///
/// # Errors
/// [`MpcError::Numerical`] naming `what` if `m` has a non-finite entry or the
/// iteration does not converge within [`max_iterations`].
pub fn schur(what: &str, m: DMatrix<f64>) -> Result<Schur<f64, Dyn>> {
    reject_non_finite(what, "Schur decomposition", &m)?;
    let cap = max_iterations(m.nrows());
    let shape = (m.nrows(), m.ncols(), m.amax());
    Schur::try_new(m, f64::EPSILON, cap)
        .ok_or_else(|| not_converged(what, "Schur decomposition", shape, cap))
}

/// Moore-Penrose pseudoinverse by SVD with MATLAB's default tolerance
/// `max(rows, cols) · eps · sigma_max`: singular values at or below it are
/// dropped (the minimum-norm least-squares solver of (3.35-3.40); `H` is never
/// inverted).
///
/// # Errors
/// [`MpcError::Numerical`] if `m` has a non-finite entry or the SVD does not
/// converge (see [`svd`]).
pub fn pinv(m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    pinv_of("pseudoinverse (SVD)", m)
}

/// [`pinv`] with the name of the matrix for the error message.
///
/// # Errors
/// As [`pinv`], naming `what`.
pub fn pinv_of(what: &str, m: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let (r, c) = m.shape();
    if r == 0 || c == 0 {
        return Ok(DMatrix::zeros(c, r));
    }
    let svd = svd(what, m.clone(), true, true)?;
    let smax = svd.singular_values.max();
    let tol = r.max(c) as f64 * f64::EPSILON * smax;
    svd.pseudo_inverse(tol)
        .map_err(|e| MpcError::numerical(what, e.to_string()))
}

/// 2-norm condition number `sigma_max / sigma_min` (infinite when singular,
/// 1 for an empty matrix).
///
/// # Errors
/// As [`svd`].
pub fn try_condition_number(m: &DMatrix<f64>) -> Result<f64> {
    if m.is_empty() {
        return Ok(1.0);
    }
    let s = singular_values("condition number (SVD)", m)?;
    let (max, min) = (s.max(), s.min());
    Ok(if min > 0.0 { max / min } else { f64::INFINITY })
}

/// 2-norm condition number `sigma_max / sigma_min` of a matrix (infinite when
/// singular), e.g. of the least-squares matrix `M` or the QP Hessian. NaN
/// when it cannot be computed (a non-finite entry, or an SVD that does not
/// converge: [`try_condition_number`] says which).
pub fn condition_number(m: &DMatrix<f64>) -> f64 {
    try_condition_number(m).unwrap_or(f64::NAN)
}

/// Householder QR in place: `a` (rows x cols, column-major, `rows >= cols`)
/// is overwritten by the reflectors below the diagonal and the strict upper
/// triangle of `R` above it; `diag` (cols) receives the diagonal of `R`.
/// Column k is reflected onto `-sign(a_kk) |a_k:| e_k`; a zero column gives
/// a zero diagonal entry (the caller decides what rank deficiency means).
/// `Q` is not formed; nothing is allocated.
pub(crate) fn householder_r(a: &mut [f64], rows: usize, cols: usize, diag: &mut [f64]) {
    debug_assert!(rows >= cols && a.len() == rows * cols && diag.len() == cols);
    for k in 0..cols {
        let (head, tail) = a.split_at_mut((k + 1) * rows);
        let v = &mut head[k * rows + k..];
        let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        if norm == 0.0 {
            diag[k] = 0.0;
            continue;
        }
        let alpha = if v[0] > 0.0 { -norm } else { norm };
        // v = a_k: - alpha e_k in place; v'v = 2 norm (norm + |a_kk|).
        v[0] -= alpha;
        let vtv: f64 = v.iter().map(|x| x * x).sum();
        for j in 0..cols - k - 1 {
            let col = &mut tail[j * rows + k..(j + 1) * rows];
            let s: f64 = v.iter().zip(col.iter()).map(|(p, q)| p * q).sum();
            let f = 2.0 * s / vtv;
            for (c, p) in col.iter_mut().zip(v.iter()) {
                *c -= f * p;
            }
        }
        diag[k] = alpha;
    }
}

/// True if `m` is a square identity matrix.
pub fn is_identity(m: &DMatrix<f64>) -> bool {
    m.is_square()
        && m.iter().enumerate().all(|(k, &v)| {
            let (i, j) = (k % m.nrows(), k / m.nrows());
            v == if i == j { 1.0 } else { 0.0 }
        })
}

/// True if `m` is square and zero off the diagonal.
pub fn is_diagonal(m: &DMatrix<f64>) -> bool {
    let n = m.nrows();
    m.is_square() && (0..n).all(|i| (0..n).all(|j| i == j || m[(i, j)] == 0.0))
}

/// Symmetric square root of a symmetric positive semi-definite matrix
/// (elementwise for a diagonal matrix; negative eigenvalues, round-off of a
/// semi-definite weight, are clipped to 0).
///
/// # Errors
/// [`MpcError::Numerical`] if the eigendecomposition of a non-diagonal `w`
/// fails (see [`symmetric_eigen`]).
pub fn sqrt_psd(w: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = w.nrows();
    if is_diagonal(w) {
        return Ok(DMatrix::from_fn(n, n, |i, j| {
            if i == j {
                w[(i, i)].max(0.0).sqrt()
            } else {
                0.0
            }
        }));
    }
    let eig = symmetric_eigen("square root of a weight", w.clone())?;
    let d = eig.eigenvalues.map(|e| e.max(0.0).sqrt());
    Ok(&eig.eigenvectors * DMatrix::from_diagonal(&d) * eig.eigenvectors.transpose())
}

/// Block-diagonal stack of `n` copies of `w` (the last replaced by `last`, of
/// the same shape); `w` may be rectangular.
pub fn block_diag(w: &DMatrix<f64>, n: usize, last: Option<&DMatrix<f64>>) -> DMatrix<f64> {
    let (r, c) = w.shape();
    let mut out = DMatrix::zeros(n * r, n * c);
    for i in 0..n {
        let b = if i + 1 == n { last.unwrap_or(w) } else { w };
        out.view_mut((i * r, i * c), (r, c)).copy_from(b);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn sqrt_of_full_matrix_squares_back() {
        let w = dmatrix![4.0, 1.0; 1.0, 3.0];
        let s = sqrt_psd(&w).unwrap();
        // O(1) entries: round-off of one 2x2 eigendecomposition.
        assert!((&s * &s - &w).amax() < 1e-12);
    }

    #[test]
    fn pinv_is_minimum_norm() {
        // x1 + x2 = 2 has minimum-norm solution [1, 1].
        let p = pinv(&dmatrix![1.0, 1.0]).unwrap();
        let x = p * dmatrix![2.0];
        assert!((x[0] - 1.0).abs() < 1e-14 && (x[1] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn condition_number_of_a_diagonal_matrix() {
        // Singular values of diag(1e3, 1, 1e-2) are exact: cond = 1e5.
        let c = condition_number(&dmatrix![1e3, 0.0, 0.0; 0.0, 1.0, 0.0; 0.0, 0.0, 1e-2]);
        assert!((c / 1e5 - 1.0).abs() < 1e-14, "{c}");
        assert_eq!(
            condition_number(&dmatrix![1.0, 1.0; 1.0, 1.0]),
            f64::INFINITY
        );
    }

    #[test]
    fn the_capped_svd_equals_nalgebras_plain_one() {
        let m = DMatrix::from_fn(9, 5, |i, j| ((i * 5 + j) as f64 * 0.37).sin());
        let a = svd("test", m.clone(), true, true).unwrap();
        let b = m.svd(true, true);
        assert_eq!(a.singular_values, b.singular_values);
        assert_eq!(a.u, b.u);
        assert_eq!(a.v_t, b.v_t);
    }

    #[test]
    fn non_finite_input_is_an_error_not_a_hang() {
        for bad in [f64::NAN, f64::INFINITY] {
            let m = dmatrix![1.0, 2.0; bad, 4.0];
            let e = pinv_of("M (least-squares matrix)", &m).unwrap_err();
            let msg = e.to_string();
            assert!(matches!(e, MpcError::Numerical { .. }), "{msg}");
            assert!(
                msg.contains("M (least-squares matrix)") && msg.contains("(1, 0)"),
                "{msg}"
            );
            assert!(symmetric_eigen("w", m.clone()).is_err());
            assert!(schur("a", m.clone()).is_err());
            assert!(condition_number(&m).is_nan());
        }
    }

    #[test]
    fn householder_r_gives_the_triangular_factor_of_m() {
        // R'R = M'M (the Gram matrix), to round-off of O(1) entries.
        let (rows, cols) = (7, 4);
        let m = DMatrix::from_fn(rows, cols, |i, j| {
            ((i * cols + j) as f64 * 0.61).cos() + (i == j) as u8 as f64
        });
        let mut a = m.as_slice().to_vec();
        let mut d = vec![0.0; cols];
        householder_r(&mut a, rows, cols, &mut d);
        let r = DMatrix::from_fn(cols, cols, |i, j| match i.cmp(&j) {
            std::cmp::Ordering::Equal => d[i],
            std::cmp::Ordering::Less => a[j * rows + i],
            std::cmp::Ordering::Greater => 0.0,
        });
        let gram = m.transpose() * &m;
        assert!((r.transpose() * &r - gram).amax() < 1e-12);
        // The same |diagonal| as nalgebra's QR (R is unique up to row signs).
        let rn = m.qr().r();
        for i in 0..cols {
            assert!((rn[(i, i)].abs() - d[i].abs()).abs() < 1e-12);
        }
    }

    #[test]
    fn identity_and_diagonal_tests() {
        assert!(is_identity(&DMatrix::identity(3, 3)));
        assert!(!is_identity(&DMatrix::identity(3, 2)));
        assert!(!is_identity(&dmatrix![1.0, 0.0; 0.0, 2.0]));
        assert!(is_diagonal(&dmatrix![1.0, 0.0; 0.0, 2.0]));
        assert!(!is_diagonal(&dmatrix![1.0, 0.1; 0.0, 2.0]));
    }
}
