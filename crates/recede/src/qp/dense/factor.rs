//! Linear algebra of the dual active-set method (Goldfarb & Idnani 1983) in
//! range-space form (as DAQP, Arnström, Bemporad & Axehill 2022, does it for
//! its dual problem).
//!
//! With `H = L L'` (Cholesky), every constraint `k` (bound `j`: `a = e_j`;
//! row `i`: `a = a_i`) has `m_k = L^{-1} a_k` (the rows of `M = A L^{-T}`;
//! for a bound, column j of `L^{-1}`), computed once per `H`. Inner products
//! in the metric of `H^{-1}` are `a_c' H^{-1} a_k = m_c' m_k = K[c, k]`.
//! For a candidate normal `n_p` and the working-set normals `N_W` (signs
//! `n = ±a`) the method needs
//!
//! * `d1 = R^{-T} N_W' H^{-1} n_p` and `|d2|^2 = n_p' H^{-1} n_p - |d1|^2`,
//!   where `R'R = N_W' H^{-1} N_W` (the `R` of the QR factorisation of
//!   `L^{-1} N_W`, as in the `J = L^{-T} Q` form);
//! * the dual step `r = R^{-1} d1`;
//! * the change of every constraint value along the primal step
//!   `z = H^{-1} (n_p - N_W r)`: `a_c' z = K[c, p] - K[c, W] r`.
//!
//! So an iteration costs O(q^2) for `R` plus O((n + m) q) for the constraint
//! values, instead of the O(n^2) rotations of `J`; `x` itself is formed only
//! when the iteration ends (`x = L^{-T} (M_W' u - L^{-1} f)`). A column of
//! `K` costs O((n + m) n) and is computed the first time its constraint is
//! a candidate, then kept until `H` or `A` change.
//!
//! Accuracy: `K` is formed from `m_c' m_k`, whose round-off is relative to
//! `|m_c| |m_k|` (as the `J` form's `J' n`), and `R` is appended column by
//! column as a Cholesky factorisation of the Gram matrix would be. `|d2|^2`
//! by subtraction loses digits when the candidate is nearly dependent on the
//! working set: below `1e-8 K[p, p]` it is recomputed as
//! `|L^{-1} (n_p - N_W r)|^2` (see `iterate.rs`). The values `a_c' x` updated
//! along the steps drift by round-off; the solver recomputes `x` and `A x`
//! exactly before it accepts a point as optimal.
//!
//! A removal drops a column of `R` and restores its triangular shape by
//! Givens rotations of its rows (O(q^2)). `R` keeps a positive diagonal whose
//! reciprocals are stored, so the triangular solves multiply instead of
//! divide. All matrices are column-major in `Vec<f64>` buffers allocated once.

use super::kernel::{self, givens, madd};

/// A Cholesky pivot that is not positive (or not finite): H is not PD.
#[derive(Debug, Clone, Copy)]
pub(super) struct NotPositiveDefinite {
    /// Column of the failing pivot.
    pub(super) index: usize,
    /// The pivot `H_jj - sum L_jk^2`.
    pub(super) pivot: f64,
}

/// `L^{-1}`, the constraint vectors `m_k`, the cached Gram columns and the
/// `R` of the working set.
#[derive(Debug, Clone)]
pub(super) struct Factor {
    n: usize,
    /// Number of constraints, `n + m` (bounds then rows).
    nc: usize,
    /// `R`, upper triangular in its leading q x q block (n x n buffer, column-major).
    pub(super) r: Vec<f64>,
    /// Number of active constraints (columns of `R`).
    pub(super) q: usize,
    /// Cholesky factor `L` (lower, column-major).
    lfac: Vec<f64>,
    /// `L^{-1}` (lower triangular, column-major, zeros above the diagonal).
    linv: Vec<f64>,
    /// `m_k = L^{-1} a_k` for every constraint k, stored by rows ((n + m) x n).
    mvec: Vec<f64>,
    /// Columns of `K = [m_k' m_c]` ((n + m) x (n + m), column-major); column
    /// k is valid when `kvalid[k]`.
    kmat: Vec<f64>,
    kvalid: Vec<bool>,
    /// Whether `L` is well enough conditioned for the range-space form
    /// (`|L|_F |L^{-1}|_F <= RANGE_SPACE_MAX_COND`).
    range: bool,
    /// `1 / R[i, i]` for the leading q entries.
    inv_diag: Vec<f64>,
    /// `delta` of a regularised factorisation `L L' = H + delta I` (0 when
    /// `H` itself was factorised); the solver then refines (see `iterate.rs`).
    pub(super) shift: f64,
    /// The caller's linear term during a refined solve (n).
    pub(super) f_orig: Vec<f64>,
    /// The previous proximal iterate of a refined solve (n).
    pub(super) x_prev: Vec<f64>,
}

/// Shifts `delta / max_i H_ii` tried, in order, when `H` itself fails the
/// Cholesky test: a positive semidefinite `H` formed in floating point (a
/// condensed MPC Hessian `M'M` with cond ~ 1e15) passes at the first or
/// second; a negative eigenvalue below `-1e-8 max H_ii` fails all and `H` is
/// rejected as indefinite.
const SHIFTS: [f64; 6] = [1e-13, 1e-12, 1e-11, 1e-10, 1e-9, 1e-8];

/// Largest `|L|_F |L^{-1}|_F` (an estimate of cond(`L`) = sqrt(cond `H`),
/// within a factor n) for which the range-space form is used. Its `R` is a
/// Cholesky factor of the Gram matrix `N_W' H^{-1} N_W`, whose condition is
/// cond(`L^{-1} N_W`)^2: with an `L` this well conditioned that costs at most
/// ~8 of the 16 digits on well-scaled normals (the recorded l = 40 pendulum
/// has 5.7e3). Beyond it, the `J = L^{-T} Q` form (`jform.rs`), whose
/// accuracy goes with cond(`L^{-1} N_W`) itself, is used.
pub(super) const RANGE_SPACE_MAX_COND: f64 = 1e5;

/// Largest ratio of the norms `|m_k| = |L^{-1} n_k|` over the constraints
/// (bounds and rows, zero rows left out) for which the range-space form is
/// kept: the Gram matrix `K` carries the squares of these norms, so rows of
/// very different scale cost digits in its Cholesky factor `R` that the
/// `J` form does not lose. The recorded l = 40 pendulum has 317; a mutated
/// sequence with one row scaled by 1e12 (3e14) gave "solved" points that
/// violated their limits by up to 19 before this check (fuzz probe, seed 13).
pub(super) const RANGE_SPACE_MAX_SCALE: f64 = 1e4;

/// `a . b` (the baseline kernel; the solver's hot loops use [`kernel::dot`]).
#[inline]
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
    kernel::dot::<false>(a, b)
}

/// `y += alpha x` (baseline kernel).
#[inline]
pub(super) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    kernel::axpy::<false>(alpha, x, y)
}

impl Factor {
    /// Buffers for n variables and m rows (not yet factorised).
    pub(super) fn new(n: usize, m: usize) -> Self {
        let nc = n + m;
        Factor {
            n,
            nc,
            r: vec![0.0; n * n],
            q: 0,
            lfac: vec![0.0; n * n],
            linv: vec![0.0; n * n],
            mvec: vec![0.0; nc * n],
            kmat: vec![0.0; nc * nc],
            kvalid: vec![false; nc],
            range: true,
            inv_diag: vec![0.0; n],
            shift: 0.0,
            f_orig: vec![0.0; n],
            x_prev: vec![0.0; n],
        }
    }

    /// Cholesky-factorises `h` (n x n column-major, the lower triangle is
    /// read), sets `L^{-1}` and empties the working set; the caller then
    /// sets the rows ([`Factor::set_rows`]). On failure `L^{-1}`, `R` are
    /// untouched.
    ///
    /// A pivot below `1e-14 max_i H_ii` (or non-finite) counts as not positive
    /// definite: beyond that the dual step operators lose all accuracy.
    ///
    /// When `H` fails, `H + delta I` is tried for the [`SHIFTS`] (relative to
    /// `max_i H_ii`); the first that passes is kept in `shift` and the solver
    /// refines each solution to the QP of `H` by proximal-point iterations.
    /// The error names the pivot of `H` itself.
    pub(super) fn factorize(&mut self, h: &[f64]) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        let dmax = (0..n).map(|i| h[i * n + i].abs()).fold(0.0f64, f64::max);
        let first = match self.cholesky(h, 0.0, dmax) {
            Ok(()) => {
                self.shift = 0.0;
                self.finish_factor();
                return Ok(());
            }
            Err(e) => e,
        };
        // A zero or negative diagonal entry is a direction without curvature
        // (or a negative one), not round-off of a formed product: no shift for
        // that. (A tiny positive one is legitimate: the late inputs of a
        // condensed unstable plant have |M_j|^2 ~ 1e-16 max_k |M_k|^2.)
        let dmin = (0..n).map(|i| h[i * n + i]).fold(f64::INFINITY, f64::min);
        if !dmax.is_finite() || dmin <= 0.0 {
            return Err(first);
        }
        for rel in SHIFTS {
            if self.cholesky(h, rel * dmax, dmax).is_ok() {
                self.shift = rel * dmax;
                self.finish_factor();
                return Ok(());
            }
        }
        Err(first)
    }

    fn finish_factor(&mut self) {
        self.set_inverse();
        self.reset();
    }

    /// Whether the range-space form is in use (else the `J` form).
    #[inline(always)]
    pub(super) fn range_space(&self) -> bool {
        self.range
    }

    /// Switches a range-space factorisation to the `J` form (tests compare
    /// the two on one problem): `L^{-1}` back to `L^{-T}` in the buffer.
    #[cfg(test)]
    pub(super) fn force_j_form(&mut self) {
        assert!(self.range);
        self.switch_to_j_form();
    }

    /// Forgets the cached columns of `K` (the `J` form does not use them).
    pub(super) fn forget_rows(&mut self) {
        self.kvalid.iter_mut().for_each(|v| *v = false);
    }

    /// Cholesky factor of `H + delta I` into `lfac`.
    fn cholesky(&mut self, h: &[f64], delta: f64, dmax: f64) -> Result<(), NotPositiveDefinite> {
        let n = self.n;
        let l = &mut self.lfac;
        let tiny = 1e-14 * dmax.max(f64::MIN_POSITIVE);
        for jc in 0..n {
            // L[jc.., jc] = H[jc.., jc] - sum_k L[jc.., k] L[jc, k]
            for i in jc..n {
                l[jc * n + i] = h[jc * n + i];
            }
            l[jc * n + jc] += delta;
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
        self.shift = 0.0;
        self.finish_factor();
        Ok(())
    }

    /// `L^{-T}` into the `linv` buffer (upper triangular, column c solves
    /// `L' x = e_c`, by the back substitution main used for `J`'s initial
    /// value), the form's choice from `|L|_F |L^{-T}|_F`, and for the
    /// range-space form the transposition to `L^{-1}` (O(n^2)): the `J`
    /// form's set-up costs what it did before.
    fn set_inverse(&mut self) {
        let n = self.n;
        let l = &self.lfac;
        let ji = &mut self.linv;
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
        let frob = |m: &[f64]| m.iter().map(|v| v * v).sum::<f64>().sqrt();
        let kappa = frob(&self.lfac) * frob(&self.linv);
        self.range = kappa <= RANGE_SPACE_MAX_COND;
        if self.range {
            for c in 0..n {
                for i in 0..c {
                    self.linv.swap(c * n + i, i * n + c);
                }
            }
        }
    }

    /// `L^{-T}` (n x n column-major, upper triangular) when the `J` form is
    /// in use (the buffer holds `L^{-1}` for the range-space form).
    pub(super) fn linv_t(&self) -> &[f64] {
        debug_assert!(!self.range);
        &self.linv
    }

    /// Sets `m_k` for the bounds (columns of `L^{-1}`) and for the rows
    /// `at` (m x n, by rows) after a factorisation, and forgets the cached
    /// columns of `K`.
    pub(super) fn set_rows(&mut self, at: &[f64]) {
        let n = self.n;
        self.mvec[..n * n].copy_from_slice(&self.linv);
        let rows = &mut self.mvec[n * n..];
        for i in 0..self.nc - n {
            lower_mul::<false>(
                &self.linv,
                n,
                &at[i * n..(i + 1) * n],
                &mut rows[i * n..(i + 1) * n],
            );
        }
        self.kvalid.iter_mut().for_each(|v| *v = false);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        for k in 0..self.nc {
            let mk = &self.mvec[k * n..(k + 1) * n];
            let norm = dot(mk, mk).sqrt();
            if norm > 0.0 {
                lo = lo.min(norm);
                hi = hi.max(norm);
            }
        }
        if hi > RANGE_SPACE_MAX_SCALE * lo {
            self.switch_to_j_form();
        }
    }

    /// Switches a range-space factorisation to the `J` form: `L^{-1}` back
    /// to `L^{-T}` in the buffer, the rows forgotten.
    fn switch_to_j_form(&mut self) {
        let n = self.n;
        for c in 0..n {
            for i in 0..c {
                self.linv.swap(c * n + i, i * n + c);
            }
        }
        self.range = false;
        self.forget_rows();
    }

    /// Empties the working set.
    pub(super) fn reset(&mut self) {
        self.q = 0;
    }

    /// `m_k = L^{-1} a_k` of constraint k (n entries).
    #[inline(always)]
    pub(super) fn mrow(&self, k: usize) -> &[f64] {
        &self.mvec[k * self.n..(k + 1) * self.n]
    }

    /// Column k of `K` (`a_c' H^{-1} a_k` for every constraint c); valid
    /// after [`Factor::ensure_col`] for k.
    #[inline(always)]
    pub(super) fn kcol(&self, k: usize) -> &[f64] {
        &self.kmat[k * self.nc..(k + 1) * self.nc]
    }

    /// The whole `K` buffer and the number of constraints (its leading
    /// dimension).
    #[inline(always)]
    pub(super) fn kmat(&self) -> (&[f64], usize) {
        (&self.kmat, self.nc)
    }

    /// Computes column k of `K` unless it is cached: O((n + m) n).
    #[inline(always)]
    pub(super) fn ensure_col<const F: bool>(&mut self, k: usize) {
        if self.kvalid[k] {
            return;
        }
        let (n, nc) = (self.n, self.nc);
        let mk = &self.mvec[k * n..(k + 1) * n];
        let col = &mut self.kmat[k * nc..(k + 1) * nc];
        let row = |c: usize| &self.mvec[c * n..(c + 1) * n];
        let mut c = 0;
        while c + 4 <= nc {
            let v = kernel::dot4::<F>([row(c), row(c + 1), row(c + 2), row(c + 3)], mk);
            col[c..c + 4].copy_from_slice(&v);
            c += 4;
        }
        while c < nc {
            col[c] = kernel::dot::<F>(row(c), mk);
            c += 1;
        }
        self.kvalid[k] = true;
    }

    /// `out = L^{-1} v` (n entries each).
    #[inline(always)]
    pub(super) fn linv_mul<const F: bool>(&self, v: &[f64], out: &mut [f64]) {
        lower_mul::<F>(&self.linv, self.n, v, out);
    }

    /// `out = L^{-T} v` (n entries each).
    #[inline(always)]
    pub(super) fn linv_t_mul<const F: bool>(&self, v: &[f64], out: &mut [f64]) {
        let n = self.n;
        let li = &self.linv;
        // out_i = (column i of L^{-1}) . v, over rows i.. (zero above row i)
        let col = |c: usize, i0: usize| &li[c * n + i0..(c + 1) * n];
        let mut i = 0;
        while i + 4 <= n {
            let r = kernel::dot4::<F>(
                [col(i, i), col(i + 1, i), col(i + 2, i), col(i + 3, i)],
                &v[i..n],
            );
            out[i..i + 4].copy_from_slice(&r);
            i += 4;
        }
        while i < n {
            out[i] = kernel::dot::<F>(col(i, i), &v[i..n]);
            i += 1;
        }
    }

    /// `R[i, k]`.
    #[cfg(test)]
    pub(super) fn rij(&self, i: usize, k: usize) -> f64 {
        self.r[k * self.n + i]
    }

    /// Solves `R v = v` in place (back substitution on the leading q entries).
    #[inline(always)]
    pub(super) fn solve_r_k<const F: bool>(&self, v: &mut [f64]) {
        let n = self.n;
        for i in (0..self.q).rev() {
            let vi = v[i] * self.inv_diag[i];
            v[i] = vi;
            // column i of R above the diagonal
            kernel::axpy::<F>(-vi, &self.r[i * n..i * n + i], &mut v[..i]);
        }
    }

    /// Solves `R' v = v` in place (forward substitution on the leading q entries).
    #[inline(always)]
    pub(super) fn solve_rt_k<const F: bool>(&self, v: &mut [f64]) {
        let n = self.n;
        for i in 0..self.q {
            let s = kernel::dot::<F>(&self.r[i * n..i * n + i], &v[..i]);
            v[i] = (v[i] - s) * self.inv_diag[i];
        }
    }

    /// Appends the constraint whose `d1 = R^{-T} N_W' H^{-1} n_p` (the
    /// leading q entries of `d1`) and `|d2|^2 > 0` are given: column q of `R`
    /// becomes `[d1; |d2|]`.
    #[inline(always)]
    pub(super) fn append(&mut self, d1: &[f64], d2sq: f64) {
        let n = self.n;
        let q = self.q;
        debug_assert!(q < n && d2sq > 0.0);
        let norm = d2sq.sqrt();
        let col = &mut self.r[q * n..q * n + q + 1];
        col[..q].copy_from_slice(&d1[..q]);
        col[q] = norm;
        self.inv_diag[q] = 1.0 / norm;
        self.q = q + 1;
    }

    /// Removes the active constraint at position `l` (0-based): `R` loses
    /// column l and is made triangular again by Givens rotations of rows
    /// `i, i+1` (`i = l..q-1`). `R'R` is then the Gram matrix of the
    /// remaining normals (the rotations are orthogonal).
    #[inline(always)]
    pub(super) fn drop_k<const F: bool>(&mut self, l: usize) {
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
                let (c, s, h) = givens(a, b);
                self.r[i * n + i] = h;
                self.r[i * n + i + 1] = 0.0;
                for k in i + 1..q - 1 {
                    let x = self.r[k * n + i];
                    let y = self.r[k * n + i + 1];
                    self.r[k * n + i] = madd::<F>(c, x, s * y);
                    self.r[k * n + i + 1] = madd::<F>(c, y, -(s * x));
                }
            }
            self.inv_diag[i] = 1.0 / self.r[i * n + i];
        }
        self.q = q - 1;
    }
}

/// `out = L v` for the lower-triangular `l` (n x n column-major, zeros above
/// the diagonal): four columns at a time over their rows from the first.
#[inline(always)]
fn lower_mul<const F: bool>(l: &[f64], n: usize, v: &[f64], out: &mut [f64]) {
    out[..n].iter_mut().for_each(|o| *o = 0.0);
    let mut j = 0;
    while j + 4 <= n {
        kernel::gemv_n::<F>(&l[j * n + j..], n, &v[j..j + 4], &mut out[j..n]);
        j += 4;
    }
    while j < n {
        kernel::axpy::<F>(v[j], &l[j * n + j..(j + 1) * n], &mut out[j..n]);
        j += 1;
    }
}

#[cfg(test)]
mod tests;
