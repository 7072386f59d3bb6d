//! Factorisation kernel of the dual active-set method (Goldfarb & Idnani 1983).
//!
//! With `H = L L'` (Cholesky) and the active normals `N` (n x q), the method
//! keeps `J = L^{-T} Q` and the upper-triangular `R` of the QR factorisation
//! `L^{-1} N = Q [R; 0]`. Then `J1' N = R` and `J2' N = 0`, where `J1` are the
//! first q columns of `J` and `J2` the rest: `J2 J2'` is the reduced inverse
//! Hessian (primal step) and `R^{-1} J1'` the dual step operator.
//!
//! Adding a constraint appends a column to `R` after Givens rotations of the
//! trailing columns of `J`; dropping one removes a column of `R` and restores
//! its triangular shape by Givens rotations of rows (and the matching columns
//! of `J`). Both cost O(n^2); nothing is refactorised.
//!
//! All matrices are column-major in `Vec<f64>` buffers of n x n allocated once.

/// A Cholesky pivot that is not positive (or not finite): H is not PD.
#[derive(Debug, Clone, Copy)]
pub(super) struct NotPositiveDefinite {
    /// Column of the failing pivot.
    pub(super) index: usize,
    /// The pivot `H_jj - sum L_jk^2`.
    pub(super) pivot: f64,
}

/// The `J`, `R` pair of the Goldfarb-Idnani method plus the Cholesky factor.
#[derive(Debug, Clone)]
pub(super) struct Factor {
    n: usize,
    /// `J = L^{-T} Q` (n x n, column-major).
    pub(super) j: Vec<f64>,
    /// `R`, upper triangular in its leading q x q block (n x n buffer, column-major).
    pub(super) r: Vec<f64>,
    /// Number of active constraints (columns of `R`).
    pub(super) q: usize,
    /// Cholesky factor `L` (lower, column-major), kept for refactorisation checks.
    lfac: Vec<f64>,
    /// `L^{-T}`: `J` of the empty active set, copied back on a cold start.
    jinit: Vec<f64>,
}

/// Dot product with four accumulators (no fast-math in Rust, so this gives
/// the compiler independent chains to vectorise).
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0f64; 4];
    let ca = a.chunks_exact(4);
    let cb = b.chunks_exact(4);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let mut t = (s[0] + s[2]) + (s[1] + s[3]);
    for (x, y) in ra.iter().zip(rb) {
        t += x * y;
    }
    t
}

/// `y += alpha x`.
#[inline]
pub(super) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// Applies the rotation `[c s; -s c]` to the pair of columns `(a, b)`:
/// `a <- c a + s b`, `b <- -s a + c b`.
#[inline]
fn rotate(c: f64, s: f64, a: &mut [f64], b: &mut [f64]) {
    for (ai, bi) in a.iter_mut().zip(b.iter_mut()) {
        let (x, y) = (*ai, *bi);
        *ai = c * x + s * y;
        *bi = c * y - s * x;
    }
}

/// Two disjoint columns `i < k` of an n-row column-major buffer.
#[inline]
fn two_cols(m: &mut [f64], n: usize, i: usize, k: usize) -> (&mut [f64], &mut [f64]) {
    debug_assert!(i < k);
    let (lo, hi) = m.split_at_mut(k * n);
    (&mut lo[i * n..(i + 1) * n], &mut hi[..n])
}

impl Factor {
    /// Buffers for n variables (not yet factorised).
    pub(super) fn new(n: usize) -> Self {
        Factor {
            n,
            j: vec![0.0; n * n],
            r: vec![0.0; n * n],
            q: 0,
            lfac: vec![0.0; n * n],
            jinit: vec![0.0; n * n],
        }
    }

    /// Cholesky-factorises `h` (n x n column-major, the lower triangle is
    /// read) and sets `J = L^{-T}`, `q = 0`. On failure `J`, `R` are untouched.
    ///
    /// A pivot below `1e-14 max_i H_ii` (or non-finite) counts as not positive
    /// definite: beyond that the dual step operators lose all accuracy.
    pub(super) fn factorize(&mut self, h: &[f64]) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        let l = &mut self.lfac;
        let dmax = (0..n).map(|i| h[i * n + i].abs()).fold(0.0f64, f64::max);
        let tiny = 1e-14 * dmax.max(f64::MIN_POSITIVE);
        for jc in 0..n {
            // L[jc.., jc] = H[jc.., jc] - sum_k L[jc.., k] L[jc, k]
            for i in jc..n {
                l[jc * n + i] = h[jc * n + i];
            }
            for k in 0..jc {
                let ljk = l[k * n + jc];
                if ljk != 0.0 {
                    let (src, dst) = l.split_at_mut(jc * n);
                    axpy(-ljk, &src[k * n + jc..k * n + n], &mut dst[jc..n]);
                }
            }
            let pivot = l[jc * n + jc];
            if pivot.is_nan() || pivot <= tiny || !pivot.is_finite() {
                return Err(NotPositiveDefinite { index: jc, pivot });
            }
            let d = pivot.sqrt();
            for v in &mut l[jc * n + jc..jc * n + n] {
                *v /= d;
            }
            for i in 0..jc {
                l[jc * n + i] = 0.0;
            }
        }
        self.set_jinit();
        self.reset();
        Ok(())
    }

    /// Takes a given lower-triangular factor `L` of `H = L L'` (n x n
    /// column-major; its strict upper triangle is ignored), e.g. `R'` of the
    /// QR factorisation of a least-squares matrix `M` with `H = M'M`. That
    /// factor has the condition number sqrt(cond H), where a Cholesky
    /// factorisation of a formed `H` fails first. A diagonal entry at or below
    /// `1e-14 max_k |L_kk|` (or not finite, or negative) is rejected.
    pub(super) fn set_lower(&mut self, lower: &[f64]) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        let dmax = (0..n)
            .map(|i| lower[i * n + i].abs())
            .fold(0.0f64, f64::max);
        let tiny = 1e-14 * dmax.max(f64::MIN_POSITIVE);
        for jc in 0..n {
            let d = lower[jc * n + jc];
            if d.is_nan() || d <= tiny || !d.is_finite() {
                return Err(NotPositiveDefinite {
                    index: jc,
                    pivot: d * d,
                });
            }
        }
        for jc in 0..n {
            for i in 0..n {
                self.lfac[jc * n + i] = if i >= jc { lower[jc * n + i] } else { 0.0 };
            }
        }
        self.set_jinit();
        self.reset();
        Ok(())
    }

    /// `jinit = L^{-T}`: upper triangular, column c solves `L' x = e_c`.
    fn set_jinit(&mut self) {
        let n = self.n;
        let l = &self.lfac;
        let ji = &mut self.jinit;
        ji.iter_mut().for_each(|v| *v = 0.0);
        for c in 0..n {
            for i in (0..=c).rev() {
                let mut s = if i == c { 1.0 } else { 0.0 };
                // sum_{k=i+1..=c} L[k, i] x[k]
                s -= dot(
                    &l[i * n + i + 1..i * n + c + 1],
                    &ji[c * n + i + 1..c * n + c + 1],
                );
                ji[c * n + i] = s / l[i * n + i];
            }
        }
    }

    /// Empties the active set: `J = L^{-T}`, `q = 0`.
    pub(super) fn reset(&mut self) {
        self.j.copy_from_slice(&self.jinit);
        self.q = 0;
    }

    /// Column `i` of `J`.
    #[inline]
    pub(super) fn jcol(&self, i: usize) -> &[f64] {
        &self.j[i * self.n..(i + 1) * self.n]
    }

    /// `R[i, k]`.
    #[cfg(test)]
    pub(super) fn rij(&self, i: usize, k: usize) -> f64 {
        self.r[k * self.n + i]
    }

    /// Solves `R v = v` in place (back substitution on the leading q entries).
    pub(super) fn solve_r(&self, v: &mut [f64]) {
        let n = self.n;
        for i in (0..self.q).rev() {
            let vi = v[i] / self.r[i * n + i];
            v[i] = vi;
            // column i of R above the diagonal
            let col = &self.r[i * n..i * n + i];
            for (vk, rk) in v[..i].iter_mut().zip(col) {
                *vk -= rk * vi;
            }
        }
    }

    /// Solves `R' v = v` in place (forward substitution on the leading q entries).
    pub(super) fn solve_rt(&self, v: &mut [f64]) {
        let n = self.n;
        for i in 0..self.q {
            let s = dot(&self.r[i * n..i * n + i], &v[..i]);
            v[i] = (v[i] - s) / self.r[i * n + i];
        }
    }

    /// Appends the constraint whose `d = J' n_p` is given (n entries; clobbered).
    /// The caller has checked that `d[q..]` is not (numerically) zero.
    pub(super) fn add(&mut self, d: &mut [f64]) {
        let n = self.n;
        let q = self.q;
        debug_assert!(q < n);
        // zero d[q+1..] from the bottom, rotating the matching columns of J
        for i in (q + 1..n).rev() {
            let (a, b) = (d[i - 1], d[i]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (c, s) = (a / h, b / h);
            d[i - 1] = h;
            d[i] = 0.0;
            let (ca, cb) = two_cols(&mut self.j, n, i - 1, i);
            rotate(c, s, ca, cb);
        }
        self.r[q * n..q * n + q + 1].copy_from_slice(&d[..=q]);
        self.q = q + 1;
    }

    /// Removes the active constraint at position `l` (0-based).
    pub(super) fn drop(&mut self, l: usize) {
        let n = self.n;
        let q = self.q;
        debug_assert!(l < q);
        // shift columns l+1..q of R one to the left: R becomes upper Hessenberg
        self.r.copy_within((l + 1) * n..q * n, l * n);
        for i in l..q - 1 {
            // zero R[i+1, i] by rotating rows i, i+1 (columns i..q-1 of the new R)
            let a = self.r[i * n + i];
            let b = self.r[i * n + i + 1];
            if b != 0.0 {
                let h = a.hypot(b);
                let (c, s) = (a / h, b / h);
                for k in i..q - 1 {
                    let x = self.r[k * n + i];
                    let y = self.r[k * n + i + 1];
                    self.r[k * n + i] = c * x + s * y;
                    self.r[k * n + i + 1] = c * y - s * x;
                }
                self.r[i * n + i + 1] = 0.0;
                let (ca, cb) = two_cols(&mut self.j, n, i, i + 1);
                rotate(c, s, ca, cb);
            }
        }
        self.q = q - 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize) -> Vec<f64> {
        let mut h = vec![0.0; n * n];
        for i in 0..n {
            for k in 0..n {
                h[k * n + i] = 1.0 / (1.0 + (i as f64 - k as f64).abs());
            }
            h[i * n + i] += n as f64;
        }
        h
    }

    /// `J' H J = I` holds after factorising and after any add/drop (J = L^{-T} Q).
    #[test]
    fn j_stays_h_orthogonal() {
        let n = 5;
        let h = spd(n);
        let mut f = Factor::new(n);
        f.factorize(&h).expect("spd");
        let mut d = vec![0.0; n];
        for p in 0..3 {
            for (i, di) in d.iter_mut().enumerate() {
                *di = f.jcol(i)[p] + 0.5 * f.jcol(i)[(p + 1) % n];
            }
            f.add(&mut d);
        }
        f.drop(1);
        assert_eq!(f.q, 2);
        for a in 0..n {
            for b in 0..n {
                let mut s = 0.0;
                for i in 0..n {
                    for k in 0..n {
                        s += f.jcol(a)[i] * h[k * n + i] * f.jcol(b)[k];
                    }
                }
                let want = if a == b { 1.0 } else { 0.0 };
                // round-off of a handful of O(n^2) rotations on O(1) data
                assert!((s - want).abs() < 1e-12, "({a},{b}) {s}");
            }
        }
        // R stays upper triangular
        assert!(f.rij(1, 0).abs() < 1e-15);
    }

    #[test]
    fn indefinite_is_rejected() {
        let h = vec![1.0, 2.0, 2.0, 1.0];
        let mut f = Factor::new(2);
        let e = f.factorize(&h).expect_err("indefinite");
        assert_eq!(e.index, 1);
    }
}
