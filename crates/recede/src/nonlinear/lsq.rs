//! Least squares `min ||M z - b||` by Householder QR in a preallocated
//! workspace (the unconstrained solve, 7.51 / B.28 / B.32), exploiting the
//! zeros of `M`.
//!
//! `M` changes every control step in nonlinear MPC, so the factorisation is
//! redone each time; it never forms `M'M`. A numerically rank-deficient `M`
//! (possible only with a singular `R`) falls back to the SVD pseudoinverse,
//! the minimum-norm solution of (3.35-3.40) (that fallback allocates).
//!
//! With unit pulses (or move blocking) `M = [Sq G; Sr]` is block lower
//! triangular: the output rows of sample `i` depend only on the controls
//! before `i`. Taken from the last column to the first, each column's
//! non-zeros then lie in the rows of a prefix (rows ordered by the first
//! column, in that order, that they touch), and a Householder reflection
//! needs only that prefix: the columns below it are still zero, and stay
//! so. For the swing-up (100 x 20) this is a quarter of the dense
//! factorisation's work. The order is read from the zeros of `M` at every
//! solve (the forward order when the reverse saves nothing, which for a
//! dense `M` is the plain dense QR).

use crate::error::Result;
use crate::linalg::pinv_of;
use nalgebra::{DMatrix, DVector};

/// Workspace of [`LeastSquares::solve`] for a fixed shape.
#[derive(Debug, Clone)]
pub(crate) struct LeastSquares {
    qr: DMatrix<f64>,
    rhs: DVector<f64>,
    diag: DVector<f64>,
    /// The solution in the column order of the factorisation.
    w: DVector<f64>,
    /// Row `i` of the factorisation is row `perm[i]` of `M`.
    perm: Vec<usize>,
    /// The rows that column `k` (in the factorisation's order) may touch:
    /// `0..end[k]`.
    end: Vec<usize>,
    /// Per row of `M`: the first column in the factorisation's order with a
    /// non-zero (`cols` for a zero row), for both orders.
    first: Vec<usize>,
    last: Vec<usize>,
    /// Counting-sort buckets (cols + 1).
    count: Vec<usize>,
}

impl LeastSquares {
    /// Workspace for `rows x cols` problems (`rows >= cols`).
    pub(crate) fn new(rows: usize, cols: usize) -> Self {
        LeastSquares {
            qr: DMatrix::zeros(rows, cols),
            rhs: DVector::zeros(rows),
            diag: DVector::zeros(cols),
            w: DVector::zeros(cols),
            perm: vec![0; rows],
            end: vec![0; cols],
            first: vec![0; rows],
            last: vec![0; rows],
            count: vec![0; cols + 1],
        }
    }

    /// The rows each column of an order may touch, from `key` (per row:
    /// its first non-zero column in the order, `cols` for a zero row):
    /// `end[k]` is the number of rows with key <= k, at least k + 1 (the
    /// diagonal, which may hold fill-in from earlier reflections). Leaves
    /// the keys' histogram in `count`; returns the multiply-adds of the
    /// factorisation in that order.
    fn plan(key: &[usize], count: &mut [usize], end: &mut [usize]) -> usize {
        let (rows, cols) = (key.len(), end.len());
        count.fill(0);
        for &k in key {
            count[k] += 1;
        }
        let (mut acc, mut work) = (0, 0);
        for (k, e) in end.iter_mut().enumerate() {
            acc += count[k];
            *e = acc.max(k + 1).min(rows);
            work += (cols - k) * (*e - k.min(*e));
        }
        work
    }

    /// Stable counting sort of the rows by `key` into `perm` (`count`: the
    /// histogram [`LeastSquares::plan`] left).
    fn sort(key: &[usize], count: &mut [usize], perm: &mut [usize]) {
        let mut start = 0;
        for c in count.iter_mut() {
            let n = *c;
            *c = start;
            start += n;
        }
        for (r, &k) in key.iter().enumerate() {
            perm[count[k]] = r;
            count[k] += 1;
        }
    }

    /// Writes the least-squares solution of `m z = b` into `z`.
    ///
    /// # Errors
    /// [`crate::MpcError::Numerical`] if the SVD fallback fails.
    pub(crate) fn solve(
        &mut self,
        m: &DMatrix<f64>,
        b: &DVector<f64>,
        z: &mut DVector<f64>,
    ) -> Result<()> {
        let (rows, cols) = m.shape();
        if cols == 0 {
            return Ok(());
        }
        if rows == 0 {
            // No equations: the minimum-norm solution.
            z.fill(0.0);
            return Ok(());
        }
        // The first non-zero of each row in the forward order (`first`) and
        // in the reverse order (`last`, from the last non-zero column).
        self.first.fill(cols);
        self.last.fill(cols);
        // (Selects, not branches: the scan vectorises.)
        for (j, col) in m.as_slice().chunks_exact(rows.max(1)).enumerate() {
            let rev = cols - 1 - j;
            let rows = col
                .iter()
                .zip(self.first.iter_mut().zip(self.last.iter_mut()));
            for (&x, (f, l)) in rows {
                let nz = x != 0.0;
                *f = if nz { (*f).min(j) } else { *f };
                *l = if nz { rev } else { *l };
            }
        }
        let forward = Self::plan(&self.first, &mut self.count, &mut self.end);
        let reverse = Self::plan(&self.last, &mut self.count, &mut self.end);
        let reversed = reverse < forward;
        let key = if reversed { &self.last } else { &self.first };
        Self::plan(key, &mut self.count, &mut self.end);
        Self::sort(key, &mut self.count, &mut self.perm);
        // The permuted copy: column k of the factorisation is column k of M
        // (or cols - 1 - k reversed), row i is row perm[i]. Only its rows
        // 0..end[k] are copied: the rest are zero and are never read (the
        // reflections of the columns before it stop at their end <= end[k],
        // and its own at end[k]).
        let a = self.qr.as_mut_slice();
        let src = m.as_slice();
        for (k, (col, &hi)) in a.chunks_exact_mut(rows).zip(&self.end).enumerate() {
            let j = if reversed { cols - 1 - k } else { k };
            let mc = &src[j * rows..(j + 1) * rows];
            for (x, &p) in col[..hi].iter_mut().zip(&self.perm) {
                *x = mc[p];
            }
        }
        for (x, &p) in self.rhs.iter_mut().zip(&self.perm) {
            *x = b[p];
        }
        // Column-major storage: column k is `a[k*rows..(k+1)*rows]`; the loops
        // run over contiguous slices (no index arithmetic or bounds checks in
        // the inner loops; about 60% of a swing-up step's instructions went
        // to the indexed version).
        let rhs = self.rhs.as_mut_slice();
        // Householder: column k is reflected onto -sign(a_kk)·||a_k:|| e_k,
        // over its rows k..end[k] (the rest are zero).
        for k in 0..cols {
            let hi = self.end[k];
            if k >= hi {
                // (Only if rows < cols: no diagonal entry, rank-deficient.)
                self.diag[k] = 0.0;
                continue;
            }
            let (head, tail) = a.split_at_mut((k + 1) * rows);
            let vk = &mut head[k * rows + k..k * rows + hi];
            let norm = dot(vk, vk).sqrt();
            if norm == 0.0 {
                self.diag[k] = 0.0;
                continue;
            }
            let alpha = if vk[0] > 0.0 { -norm } else { norm };
            // v = a_k: - alpha e_k, stored in place; v'v = 2 norm (norm + |a_kk|).
            vk[0] -= alpha;
            let vk = &*vk;
            let vtv = dot(vk, vk);
            for col in tail.chunks_exact_mut(rows) {
                let aj = &mut col[k..hi];
                let f = 2.0 * dot(vk, aj) / vtv;
                for (x, v) in aj.iter_mut().zip(vk) {
                    *x -= f * v;
                }
            }
            let r = &mut rhs[k..hi];
            let f = 2.0 * dot(vk, r) / vtv;
            for (x, v) in r.iter_mut().zip(vk) {
                *x -= f * v;
            }
            self.diag[k] = alpha;
        }
        let a = &self.qr;
        let dmax = self.diag.amax();
        let tol = rows.max(cols) as f64 * f64::EPSILON * dmax;
        if dmax == 0.0 || self.diag.iter().any(|d| d.abs() <= tol) {
            let p = pinv_of("least-squares matrix M (rank-deficient fallback)", m)?;
            z.gemv(1.0, &p, b, 0.0);
            return Ok(());
        }
        // Back substitution R w = Q'b (R: diag and the strict upper triangle of qr).
        let w = &mut self.w;
        for k in (0..cols).rev() {
            let mut s = self.rhs[k];
            for j in k + 1..cols {
                s -= a[(k, j)] * w[j];
            }
            w[k] = s / self.diag[k];
        }
        for k in 0..cols {
            z[if reversed { cols - 1 - k } else { k }] = w[k];
        }
        Ok(())
    }
}

/// `a'b`, one running sum in order (the dense case stays the plain
/// Householder QR to the bit; four partial sums were tried: no measurable
/// gain in time, 5k more instructions per swing-up step).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut s = 0.0;
    for (x, y) in a.iter().zip(b) {
        s += x * y;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_pseudoinverse() {
        // An overdetermined full-rank problem: QR and SVD give the same
        // solution to round-off (condition number ~ 10, so 1e-12 is ample).
        let m = DMatrix::from_fn(7, 3, |i, j| {
            ((i * 3 + j) as f64 * 0.7).sin() + (i == j) as u8 as f64
        });
        let b = DVector::from_fn(7, |i, _| (i as f64).cos());
        let mut ls = LeastSquares::new(7, 3);
        let mut z = DVector::zeros(3);
        ls.solve(&m, &b, &mut z).unwrap();
        let want = crate::linalg::pinv(&m).unwrap() * &b;
        assert!((&z - &want).amax() < 1e-12, "{z} vs {want}");
    }

    #[test]
    fn rank_deficient_gives_minimum_norm() {
        // Two equal columns: z1 + z2 = 2 is solved by the minimum-norm [1, 1].
        let m = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 1.0, 1.0]);
        let b = DVector::from_row_slice(&[2.0, 2.0]);
        let mut ls = LeastSquares::new(2, 2);
        let mut z = DVector::zeros(2);
        ls.solve(&m, &b, &mut z).unwrap();
        assert!(
            (z[0] - 1.0).abs() < 1e-12 && (z[1] - 1.0).abs() < 1e-12,
            "{z}"
        );
    }
}
