//! Column generators of the basis families on the grids of Appendix D.3, raw
//! (the recurrences C.1-C.21 and the Fourier columns) and orthonormalised.

use super::BasisKind;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;

/// The grid (M = `m` equispaced points) a family is evaluated on (D.3), or
/// `None` for [`BasisKind::Pulse`] and [`BasisKind::MoveBlocking`], which
/// have no grid.
///
/// - Legendre, Chebyshev: `[-1, 1]`;
/// - Laguerre: `[1/(M-1), 50]` (D.3 starts just right of 0, as in the listing);
/// - Hermite: `[-25, 25]`;
/// - Fourier: `[-pi, pi]` (both ends included, as in D.3).
///
/// Points are `a + (b - a) i/(M-1)`, so both ends are exact. For `m = 1` the
/// grid is the left end alone (`0` for Laguerre).
///
/// ```
/// use recede::basis::{grid, BasisKind};
/// let x = grid(&BasisKind::Legendre, 5).unwrap();
/// assert_eq!(x, vec![-1.0, -0.5, 0.0, 0.5, 1.0]);
/// assert!(grid(&BasisKind::Pulse, 5).is_none());
/// ```
pub fn grid(kind: &BasisKind, m: usize) -> Option<Vec<f64>> {
    let (a, b) = match kind {
        BasisKind::Legendre | BasisKind::Chebyshev => (-1.0, 1.0),
        BasisKind::Laguerre if m > 1 => (1.0 / (m - 1) as f64, 50.0),
        BasisKind::Laguerre => (0.0, 50.0),
        BasisKind::Hermite => (-25.0, 25.0),
        BasisKind::Fourier => (-std::f64::consts::PI, std::f64::consts::PI),
        BasisKind::Pulse | BasisKind::MoveBlocking(_) => return None,
    };
    if m <= 1 {
        return Some(vec![a; m]);
    }
    let h = (m - 1) as f64;
    Some(
        (0..m)
            .map(|i| {
                if i + 1 == m {
                    b
                } else {
                    a + (b - a) * (i as f64 / h)
                }
            })
            .collect(),
    )
}

/// Checks `1 <= n <= m` and the kind-specific rules shared by the generators.
fn check_counts(kind: &BasisKind, m: usize, n: usize) -> Result<()> {
    if m == 0 {
        return Err(MpcError::setting(
            "control_horizon",
            "the control history must have at least one step (m >= 1)",
        ));
    }
    if n == 0 || n > m {
        return Err(MpcError::setting(
            "count",
            format!("a basis needs 1 <= n <= m basis vectors per input; got n = {n} with m = {m}"),
        ));
    }
    match kind {
        BasisKind::Pulse if n != m => Err(MpcError::setting(
            "count",
            format!("the pulse basis has exactly m = {m} columns; got n = {n} (use another family to reduce the unknowns)"),
        )),
        BasisKind::MoveBlocking(blocks) => {
            let sum: usize = blocks.iter().sum();
            if sum != m {
                return Err(MpcError::setting(
                    "move_blocking",
                    format!("block lengths {blocks:?} sum to {sum}, not to m = {m}"),
                ));
            }
            if blocks.len() != n || blocks.contains(&0) {
                return Err(MpcError::setting(
                    "move_blocking",
                    format!("{} blocks (none empty) are needed for n = {n}; got {blocks:?}", n),
                ));
            }
            Ok(())
        }
        _ => Ok(()),
    }
}

/// The raw `m x n` columns of a family, degree (or index) 0 .. n-1, by the
/// recurrences of Appendix C (C.1-C.21) on the [`grid`]:
///
/// - Legendre (C.1-C.3): `P0 = 1, P1 = x, Pk = (2 - 1/k) x P(k-1) + (1/k - 1) P(k-2)`;
/// - Chebyshev (C.7-C.9): `T0 = 1, T1 = x, Tk = 2x T(k-1) - T(k-2)`;
/// - Laguerre (C.13-C.15): `L0 = 1, L1 = 1 - x, Lk = ((2k - 1 - x) L(k-1) - (k-1) L(k-2))/k`;
/// - Hermite, probabilists' (C.19-C.21): `He0 = 1, He1 = x, Hek = x He(k-1) - (k-1) He(k-2)`;
/// - Fourier: column k = 1..n is `cos((k-1)x/2)` for odd k, `sin(kx/2)` for even k;
/// - Pulse: the identity (only `n = m`);
/// - MoveBlocking: column b is 1 on the steps of block b.
///
/// These are what D.3 puts into the basis matrix. The polynomial columns are
/// badly conditioned on these grids (raw Hermite on `[-25, 25]` is
/// numerically rank-deficient for larger n); see [`orthonormal_columns`].
///
/// ```
/// use recede::basis::{raw_columns, BasisKind};
/// let p = raw_columns(&BasisKind::Chebyshev, 3, 3).unwrap();
/// // T2 = 2x^2 - 1 at x = -1, 0, 1
/// assert_eq!(p.column(2).as_slice(), &[1.0, -1.0, 1.0]);
/// ```
///
/// # Errors
/// [`MpcError::Setting`] if `m = 0`, `n = 0`, `n > m`, a pulse basis with
/// `n != m`, or move blocks that do not sum to `m` or do not number `n`.
pub fn raw_columns(kind: &BasisKind, m: usize, n: usize) -> Result<DMatrix<f64>> {
    check_counts(kind, m, n)?;
    let mut b = DMatrix::zeros(m, n);
    match kind {
        BasisKind::Pulse => b.fill_with_identity(),
        BasisKind::MoveBlocking(blocks) => {
            let mut row = 0;
            for (col, &len) in blocks.iter().enumerate() {
                b.view_mut((row, col), (len, 1)).fill(1.0);
                row += len;
            }
        }
        BasisKind::Fourier => {
            let x = grid(kind, m).unwrap_or_default();
            for k in 1..=n {
                for (i, &xi) in x.iter().enumerate() {
                    b[(i, k - 1)] = if k % 2 == 0 {
                        (k as f64 * xi / 2.0).sin()
                    } else {
                        ((k - 1) as f64 * xi / 2.0).cos()
                    };
                }
            }
        }
        BasisKind::Legendre | BasisKind::Chebyshev | BasisKind::Laguerre | BasisKind::Hermite => {
            let x = grid(kind, m).unwrap_or_default();
            for (i, &xi) in x.iter().enumerate() {
                let (mut p2, mut p1) = (0.0, 1.0); // P(k-2), P(k-1)
                b[(i, 0)] = 1.0;
                for k in 1..n {
                    let kf = k as f64;
                    let p = match (kind, k) {
                        (BasisKind::Laguerre, 1) => 1.0 - xi,
                        (_, 1) => xi,
                        (BasisKind::Legendre, _) => {
                            (2.0 - 1.0 / kf) * xi * p1 + (1.0 / kf - 1.0) * p2
                        }
                        (BasisKind::Chebyshev, _) => 2.0 * xi * p1 - p2,
                        (BasisKind::Laguerre, _) => {
                            ((2.0 * kf - 1.0 - xi) * p1 - (kf - 1.0) * p2) / kf
                        }
                        _ => xi * p1 - (kf - 1.0) * p2, // Hermite
                    };
                    b[(i, k)] = p;
                    (p2, p1) = (p1, p);
                }
            }
        }
    }
    Ok(b)
}

/// The orthonormalised `m x n` columns of a family: the thin `Q` of the QR
/// factorisation of [`raw_columns`] with a positive diagonal of `R`, so
/// column k spans the same space as raw columns 0..=k and the block's column
/// space is unchanged.
///
/// How `Q` is computed matters for the polynomial families, whose raw columns
/// are too ill-conditioned for a Householder QR to recover their column space
/// (raw Hermite on `[-25, 25]` has a condition number far beyond `1/eps` at
/// m = 40): every degree-ordered polynomial family spans the polynomials of
/// degree `< n` on the grid, the Krylov space `K_n(diag(x), 1)`, and QR of
/// such columns is Gram-Schmidt in degree order, so `Q` is computed by the
/// Arnoldi process on `diag(x)` started from the ones vector, with full
/// re-orthogonalisation ("Vandermonde with Arnoldi", Brubeck, Nakatsukasa and
/// Trefethen, SIAM Review 2021). Column signs follow the raw leading
/// coefficients (`(-1)^k` for Laguerre). Fourier columns are well conditioned
/// and go through a Householder QR; move blocks are already orthogonal and are
/// scaled to unit length.
///
/// Consequence (Chapter 4): on a given `m`, Legendre, Chebyshev, Laguerre and
/// Hermite give the same `Q` up to column signs and round-off.
///
/// ```
/// use recede::basis::{orthonormal_columns, BasisKind};
/// let q = orthonormal_columns(&BasisKind::Hermite, 40, 30).unwrap();
/// let err = (q.transpose() * &q - nalgebra::DMatrix::<f64>::identity(30, 30)).amax();
/// assert!(err < 1e-12);
/// ```
///
/// # Errors
/// As [`raw_columns`], plus [`MpcError::Setting`] if the Fourier columns are
/// linearly dependent on the grid. They are when `n = m` (the two ends of the
/// closed grid `[-pi, pi]` alias, so every Fourier column has rank `<= m-1`)
/// and when `n = m-1` with `m` odd (the Nyquist sine vanishes on the grid).
pub fn orthonormal_columns(kind: &BasisKind, m: usize, n: usize) -> Result<DMatrix<f64>> {
    check_counts(kind, m, n)?;
    match kind {
        BasisKind::Pulse => raw_columns(kind, m, n),
        BasisKind::MoveBlocking(blocks) => {
            let mut b = raw_columns(kind, m, n)?;
            for (col, &len) in blocks.iter().enumerate() {
                b.column_mut(col).scale_mut(1.0 / (len as f64).sqrt());
            }
            Ok(b)
        }
        BasisKind::Fourier => householder_q(raw_columns(kind, m, n)?, kind),
        BasisKind::Legendre | BasisKind::Chebyshev | BasisKind::Laguerre | BasisKind::Hermite => {
            let x = grid(kind, m).unwrap_or_default();
            let mut q = arnoldi(&x, n)?;
            if *kind == BasisKind::Laguerre {
                for k in (1..n).step_by(2) {
                    q.column_mut(k).neg_mut();
                }
            }
            Ok(q)
        }
    }
}

/// Orthonormal polynomials of degree 0..n-1 on the points `x` (discrete inner
/// product, unit weights), by Arnoldi on `diag(x)` with two passes of
/// modified Gram-Schmidt per column.
fn arnoldi(x: &[f64], n: usize) -> Result<DMatrix<f64>> {
    let m = x.len();
    let mut q = DMatrix::zeros(m, n);
    q.column_mut(0).fill(1.0 / (m as f64).sqrt());
    let mut w = vec![0.0; m];
    for k in 1..n {
        for (i, wi) in w.iter_mut().enumerate() {
            *wi = x[i] * q[(i, k - 1)];
        }
        let before = norm(&w);
        for _pass in 0..2 {
            for j in 0..k {
                let qj = q.column(j);
                let h: f64 = qj.iter().zip(&w).map(|(a, b)| a * b).sum();
                for (wi, qi) in w.iter_mut().zip(qj.iter()) {
                    *wi -= h * qi;
                }
            }
        }
        let after = norm(&w);
        if after.partial_cmp(&(1e-13 * before)) != Some(std::cmp::Ordering::Greater) {
            return Err(MpcError::numerical(
                "basis orthonormalisation",
                format!("polynomial of degree {k} vanishes on the {m}-point grid"),
            ));
        }
        for (i, wi) in w.iter().enumerate() {
            q[(i, k)] = wi / after;
        }
    }
    Ok(q)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Thin Householder Q with a positive diagonal of R; errors on a (numerically)
/// dependent column.
fn householder_q(raw: DMatrix<f64>, kind: &BasisKind) -> Result<DMatrix<f64>> {
    let n = raw.ncols();
    // Relative to the largest column: a column that vanishes on the grid
    // (the Nyquist sine) is tiny in absolute terms, not only against itself.
    let scale = raw.column_iter().map(|c| c.norm()).fold(0.0, f64::max);
    let qr = raw.qr();
    let r = qr.r();
    let mut q = qr.q();
    for k in 0..n {
        let rkk = r[(k, k)];
        if rkk.abs().partial_cmp(&(1e-10 * scale)) != Some(std::cmp::Ordering::Greater) {
            return Err(MpcError::setting(
                "count",
                format!(
                    "{kind} column {} is linearly dependent on the previous ones on the {}-point grid; use fewer basis vectors",
                    k + 1,
                    q.nrows()
                ),
            ));
        }
        if rkk < 0.0 {
            q.column_mut(k).neg_mut();
        }
    }
    Ok(q)
}
