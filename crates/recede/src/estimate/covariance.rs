//! The covariance recursion of the time-varying and the extended Kalman
//! filter in a preallocated workspace (no allocation per step).
//!
//! Correction (measurement update) with `S = C P C' + Rn`:
//! `M = P C' S^-1`, and the Joseph form
//! `P+ = (I - M C) P (I - M C)' + M Rn M'`, which stays symmetric positive
//! semi-definite under round-off (the short form `P - M S M'` need not).
//! Propagation (time update): `P+ = F P F' + W`, `W = G Qn G'`.

use crate::error::{MpcError, Result};
use nalgebra::DMatrix;

/// Buffers of one correction and one propagation (allocated once).
#[derive(Debug, Clone)]
pub(crate) struct CovarianceStep {
    /// `S = C P C' + Rn`, then its lower Cholesky factor.
    s: DMatrix<f64>,
    /// `C P`, then `M' = S^-1 C P` (ny x nx).
    mt: DMatrix<f64>,
    /// The gain `M` (nx x ny).
    m: DMatrix<f64>,
    /// `C'` (nx x ny).
    ct: DMatrix<f64>,
    /// `(I - M C)'`, and `F'` in a propagation (nx x nx).
    square: DMatrix<f64>,
    /// Product buffer (nx x nx).
    t: DMatrix<f64>,
    /// `M Rn` (nx x ny).
    mr: DMatrix<f64>,
}

impl CovarianceStep {
    pub(crate) fn new(nx: usize, ny: usize) -> Self {
        CovarianceStep {
            s: DMatrix::zeros(ny, ny),
            mt: DMatrix::zeros(ny, nx),
            m: DMatrix::zeros(nx, ny),
            ct: DMatrix::zeros(nx, ny),
            square: DMatrix::zeros(nx, nx),
            t: DMatrix::zeros(nx, nx),
            mr: DMatrix::zeros(nx, ny),
        }
    }

    /// The gain `M` of the last [`CovarianceStep::correct`].
    pub(crate) fn gain(&self) -> &DMatrix<f64> {
        &self.m
    }

    /// Computes `M = P C' (C P C' + Rn)^-1` and replaces `p` by the
    /// corrected covariance (Joseph form). Does not allocate.
    ///
    /// # Errors
    /// [`MpcError::Numerical`] if `C P C' + Rn` is not numerically positive
    /// definite (`p` is then unchanged).
    pub(crate) fn correct(
        &mut self,
        p: &mut DMatrix<f64>,
        c: &DMatrix<f64>,
        r: &DMatrix<f64>,
    ) -> Result<()> {
        c.transpose_to(&mut self.ct);
        self.mt.gemm(1.0, c, p, 0.0);
        self.s.copy_from(r);
        self.s.gemm(1.0, &self.mt, &self.ct, 1.0);
        symmetrise(&mut self.s);
        if !cholesky_in_place(&mut self.s) {
            return Err(MpcError::numerical(
                "Kalman filter correction",
                "innovation covariance C P C' + Rn is not positive definite",
            ));
        }
        cholesky_solve_in_place(&self.s, &mut self.mt);
        self.mt.transpose_to(&mut self.m);
        // square = (I - M C)' = I - C' M'.
        self.square.fill_with_identity();
        self.square.gemm(-1.0, &self.ct, &self.mt, 1.0);
        // t = (I - M C) P, p = t (I - M C)'.
        self.t.gemm_tr(1.0, &self.square, p, 0.0);
        p.gemm(1.0, &self.t, &self.square, 0.0);
        // p += M Rn M'.
        self.mr.gemm(1.0, &self.m, r, 0.0);
        p.gemm(1.0, &self.mr, &self.mt, 1.0);
        symmetrise(p);
        Ok(())
    }

    /// Replaces `p` by `F P F' + W`. Does not allocate.
    pub(crate) fn propagate(&mut self, p: &mut DMatrix<f64>, f: &DMatrix<f64>, w: &DMatrix<f64>) {
        f.transpose_to(&mut self.square);
        self.t.gemm(1.0, f, p, 0.0);
        p.copy_from(w);
        p.gemm(1.0, &self.t, &self.square, 1.0);
        symmetrise(p);
    }
}

/// `a = (a + a')/2` in place (square `a`).
pub(crate) fn symmetrise(a: &mut DMatrix<f64>) {
    let n = a.nrows();
    for j in 0..n {
        for i in (j + 1)..n {
            let v = 0.5 * (a[(i, j)] + a[(j, i)]);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
}

/// Lower Cholesky factor of the symmetric `a`, in place (the strict upper
/// triangle is left as it was). False if `a` is not numerically positive
/// definite (a pivot that is not positive and finite).
pub(crate) fn cholesky_in_place(a: &mut DMatrix<f64>) -> bool {
    let n = a.nrows();
    for j in 0..n {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= a[(j, k)] * a[(j, k)];
        }
        if !(d.is_finite() && d > 0.0) {
            return false;
        }
        let d = d.sqrt();
        a[(j, j)] = d;
        for i in (j + 1)..n {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= a[(i, k)] * a[(j, k)];
            }
            a[(i, j)] = s / d;
        }
    }
    true
}

/// Solves `L L' X = B` for every column of `b`, in place, with the factor
/// of [`cholesky_in_place`] in the lower triangle of `l`.
pub(crate) fn cholesky_solve_in_place(l: &DMatrix<f64>, b: &mut DMatrix<f64>) {
    let n = l.nrows();
    for c in 0..b.ncols() {
        for i in 0..n {
            let mut s = b[(i, c)];
            for k in 0..i {
                s -= l[(i, k)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
        for i in (0..n).rev() {
            let mut s = b[(i, c)];
            for k in (i + 1)..n {
                s -= l[(k, i)] * b[(k, c)];
            }
            b[(i, c)] = s / l[(i, i)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn cholesky_solve_matches_nalgebra() {
        let a = dmatrix![4.0, 1.0, 0.5; 1.0, 3.0, 0.2; 0.5, 0.2, 2.0];
        let b = dmatrix![1.0, 0.0; 2.0, 1.0; -1.0, 3.0];
        let mut l = a.clone();
        assert!(cholesky_in_place(&mut l));
        let mut x = b.clone();
        cholesky_solve_in_place(&l, &mut x);
        let want = a.clone().cholesky().unwrap().solve(&b);
        // Two backward-stable solves of a condition-~3 system: round-off only.
        assert!((&x - want).amax() < 1e-14, "{x}");
        let mut not_pd = dmatrix![1.0, 2.0; 2.0, 1.0];
        assert!(!cholesky_in_place(&mut not_pd));
    }

    #[test]
    fn joseph_correction_equals_the_textbook_update() {
        let mut p = dmatrix![2.0, 0.3, 0.1; 0.3, 1.0, 0.2; 0.1, 0.2, 0.5];
        let c = dmatrix![1.0, 0.0, 1.0; 0.0, 1.0, 0.0];
        let r = dmatrix![0.1, 0.01; 0.01, 0.2];
        let s = &c * &p * c.transpose() + &r;
        let m = &p * c.transpose() * s.clone().try_inverse().unwrap();
        let want = &p - &m * &s * m.transpose();
        let mut step = CovarianceStep::new(3, 2);
        step.correct(&mut p, &c, &r).unwrap();
        assert!((step.gain() - &m).amax() < 1e-14, "{}", step.gain());
        assert!((&p - want).amax() < 1e-14, "{p}");
        let f = dmatrix![1.0, 0.1, 0.0; 0.0, 1.0, 0.1; 0.0, 0.0, 0.9];
        let w = DMatrix::identity(3, 3) * 0.01;
        let want = &f * &p * f.transpose() + &w;
        step.propagate(&mut p, &f, &w);
        assert!((&p - want).amax() < 1e-14, "{p}");
    }
}
