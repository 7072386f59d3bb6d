//! The `J = L^{-T} Q` form of the Goldfarb-Idnani factorisation, used
//! instead of the range-space form (`factor.rs`) when `L` is
//! ill-conditioned (see `RANGE_SPACE_MAX_COND` in `factor.rs`).
//!
//! With `H = L L'` and the active normals `N` (n x q), the method keeps
//! `J = L^{-T} Q` and the upper-triangular `R` of the QR factorisation
//! `L^{-1} N = Q [R; 0]`. Then `J1' N = R` and `J2' N = 0`, where `J1` are the
//! first q columns of `J` and `J2` the rest: `J2 J2'` is the reduced inverse
//! Hessian (primal step) and `R^{-1} J1'` the dual step operator. Its
//! accuracy depends on cond(`L^{-1} N`), where the range-space form's `R`
//! (a Cholesky factor of the Gram matrix) depends on its square.
//!
//! An addition uses one Householder reflection of the trailing columns of `J`
//! (2 n (n - q) flops given the primal direction `J2 d2` the iteration has
//! already formed); a removal applies its Givens rotations to `J` in one
//! fused pass. Both cost O(n^2). `R` keeps a positive diagonal whose
//! reciprocals are stored.

use super::kernel::{self, givens, madd};

/// The `J`, `R` pair of the Goldfarb-Idnani method.
#[derive(Debug, Clone)]
pub(super) struct JFactor {
    n: usize,
    /// `J = L^{-T} Q` (n x n, column-major).
    pub(super) j: Vec<f64>,
    /// `R`, upper triangular in its leading q x q block (n x n buffer, column-major).
    pub(super) r: Vec<f64>,
    /// Number of active constraints (columns of `R`).
    pub(super) q: usize,
    /// `L^{-T}`: `J` of the empty active set, copied back on a cold start.
    jinit: Vec<f64>,
    /// `1 / R[i, i]` for the leading q entries.
    inv_diag: Vec<f64>,
    /// Rotation pairs `(c, s)` of one removal (2 n).
    cs: Vec<f64>,
    /// Scratch for [`JFactor::add`] (n).
    w: Vec<f64>,
}

impl JFactor {
    /// Buffers for n variables.
    pub(super) fn new(n: usize) -> Self {
        JFactor {
            n,
            j: vec![0.0; n * n],
            r: vec![0.0; n * n],
            q: 0,
            jinit: vec![0.0; n * n],
            inv_diag: vec![0.0; n],
            cs: vec![0.0; 2 * n],
            w: vec![0.0; n],
        }
    }

    /// `jinit = L^{-T}` (n x n column-major, upper triangular, as the
    /// range-space factor forms it) and an empty active set.
    pub(super) fn set_from_upper(&mut self, linv_t: &[f64]) {
        self.jinit.copy_from_slice(linv_t);
        self.reset();
    }

    /// Empties the active set: `J = L^{-T}`, `q = 0`.
    pub(super) fn reset(&mut self) {
        self.j.copy_from_slice(&self.jinit);
        self.q = 0;
    }

    /// Column `i` of `J`.
    #[cfg(test)]
    pub(super) fn jcol(&self, i: usize) -> &[f64] {
        &self.j[i * self.n..(i + 1) * self.n]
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

    /// `z = J2 d2`: the primal step direction of the constraint whose
    /// `d = J' n_p` is given (n entries each).
    #[inline(always)]
    pub(super) fn primal_direction<const F: bool>(&self, d: &[f64], z: &mut [f64]) {
        let (n, q) = (self.n, self.q);
        z.iter_mut().for_each(|v| *v = 0.0);
        kernel::gemv_n::<F>(&self.j[q * n..], n, &d[q..n], z);
    }

    /// As [`JFactor::add_k`], forming the primal direction itself (baseline
    /// kernels; used outside the iteration, when the active set is re-added).
    pub(super) fn add(&mut self, d: &mut [f64]) {
        let mut w = std::mem::take(&mut self.w);
        self.primal_direction::<false>(d, &mut w);
        self.add_k::<false>(d, &mut w);
        self.w = w;
    }

    /// Appends the constraint whose `d = J' n_p` (n entries; clobbered) and
    /// primal direction `z = J2 d2` (n entries; clobbered) are given. The
    /// caller has checked that `d[q..]` is not (numerically) zero.
    ///
    /// One Householder reflection `P = I - beta v v'` with
    /// `v = d2 + sign(d2[0]) |d2| e1` maps `d2` to `-sign(d2[0]) |d2| e1`;
    /// `J2 <- J2 P = J2 - beta (J2 v) v'` with `J2 v = z + sign(d2[0]) |d2| J e_q`.
    /// Column q of `J` is then negated so that `R[q, q] = |d2| > 0`.
    #[inline(always)]
    pub(super) fn add_k<const F: bool>(&mut self, d: &mut [f64], z: &mut [f64]) {
        let n = self.n;
        let q = self.q;
        debug_assert!(q < n);
        let d2 = &mut d[q..n];
        let norm = kernel::dot::<F>(d2, d2).sqrt();
        if q + 1 < n && d2[1..].iter().any(|&v| v != 0.0) {
            let sg = if d2[0] < 0.0 { -1.0 } else { 1.0 };
            let alpha = sg * norm;
            // w = J2 v, in z
            kernel::axpy::<F>(alpha, &self.j[q * n..(q + 1) * n], z);
            // beta = 2 / v'v = 1 / (|d2| (|d2| + |d2[0]|)); v = d2 + alpha e1
            let beta = 1.0 / (norm * (norm + d2[0].abs()));
            d2[0] += alpha;
            for (i, &vi) in d2.iter().enumerate() {
                if vi != 0.0 {
                    let col = &mut self.j[(q + i) * n..(q + i + 1) * n];
                    kernel::axpy::<F>(-beta * vi, z, col);
                }
            }
            // P d2 = -alpha e1: for alpha > 0 negate column q so that R[q, q] = |d2|
            if sg > 0.0 {
                for v in &mut self.j[q * n..(q + 1) * n] {
                    *v = -*v;
                }
            }
        } else if d2[0] < 0.0 {
            // d2 = d2[0] e1 already: only the sign of column q
            for v in &mut self.j[q * n..(q + 1) * n] {
                *v = -*v;
            }
        }
        let col = &mut self.r[q * n..q * n + q + 1];
        col[..q].copy_from_slice(&d[..q]);
        col[q] = norm;
        self.inv_diag[q] = 1.0 / norm;
        self.q = q + 1;
    }

    /// Removes the active constraint at position `l` (0-based): `R` loses
    /// column l and is made triangular again by Givens rotations of rows
    /// `i, i+1` (`i = l..q-1`), applied to the columns of `J` in one pass.
    #[inline(always)]
    pub(super) fn drop_k<const F: bool>(&mut self, l: usize) {
        self.drop_rotating::<F>(l, None);
    }

    /// As [`JFactor::drop_k`], also applying the rotations to a vector `d =
    /// J' v` (n entries) given in `rotate`: afterwards it is `J' v` for the
    /// new `J` (only entries `l..q` change; O(q) instead of an O(n^2) product).
    #[inline(always)]
    pub(super) fn drop_rotating<const F: bool>(&mut self, l: usize, rotate: Option<&mut [f64]>) {
        let n = self.n;
        let q = self.q;
        debug_assert!(l < q);
        // shift columns l+1..q of R one to the left: R becomes upper Hessenberg
        self.r.copy_within((l + 1) * n..q * n, l * n);
        let steps = q - 1 - l;
        for (t, i) in (l..q - 1).enumerate() {
            // zero R[i+1, i] by rotating rows i, i+1 (columns i..q-1 of the new R)
            let a = self.r[i * n + i];
            let b = self.r[i * n + i + 1];
            let (c, s) = if b != 0.0 {
                let (c, s, h) = givens(a, b);
                self.r[i * n + i] = h;
                self.r[i * n + i + 1] = 0.0;
                for k in i + 1..q - 1 {
                    let x = self.r[k * n + i];
                    let y = self.r[k * n + i + 1];
                    self.r[k * n + i] = madd::<F>(c, x, s * y);
                    self.r[k * n + i + 1] = madd::<F>(c, y, -(s * x));
                }
                (c, s)
            } else {
                (1.0, 0.0)
            };
            self.cs[2 * t] = c;
            self.cs[2 * t + 1] = s;
            self.inv_diag[i] = 1.0 / self.r[i * n + i];
        }
        kernel::rotate_chain::<F>(&mut self.j, n, l, &self.cs[..2 * steps]);
        if let Some(d) = rotate {
            // a vector of products with the columns of J rotates as they do
            kernel::rotate_chain::<F>(d, 1, l, &self.cs[..2 * steps]);
        }
        self.q = q - 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::dense::factor::{dot, Factor};

    /// `J = L^{-T}` of `h` from the factor's `L^{-T}`.
    fn jfactor(h: &[f64], n: usize) -> JFactor {
        let mut fr = Factor::new(n, 0);
        fr.factorize(h).expect("spd");
        fr.force_j_form();
        let mut f = JFactor::new(n);
        f.set_from_upper(fr.linv_t());
        f
    }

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
        let mut f = jfactor(&h, n);
        let mut d = vec![0.0; n];
        for p in 0..3 {
            for (i, di) in d.iter_mut().enumerate() {
                *di = f.jcol(i)[p] + 0.5 * f.jcol(i)[(p + 1) % n];
            }
            f.add(&mut d);
        }
        f.drop_k::<false>(1);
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

    /// `J' N = [R; 0]` for the active normals after additions (normals whose
    /// `J' n` starts with either sign, so both Householder branches run) and a
    /// removal, with `R` upper triangular with a positive diagonal: the
    /// defining property of the factorisation (independent of the code).
    #[test]
    fn j_transpose_normals_is_r() {
        let n = 6;
        let h = spd(n);
        let normal = |p: usize| -> Vec<f64> {
            let mut v = vec![0.0; n];
            let sg = if p % 2 == 0 { 1.0 } else { -1.0 };
            v[p] = sg;
            v[(p + 1) % n] = 0.5;
            v[(p + 3) % n] = -0.25 * sg;
            v
        };
        let jt =
            |f: &JFactor, v: &[f64]| -> Vec<f64> { (0..n).map(|i| dot(f.jcol(i), v)).collect() };
        for remove in [0usize, 1, 3] {
            let mut f = jfactor(&h, n);
            let mut active = Vec::new();
            for p in 0..4 {
                let mut d = jt(&f, &normal(p));
                f.add(&mut d);
                active.push(p);
            }
            f.drop_k::<true>(remove);
            active.remove(remove);
            assert_eq!(f.q, 3);
            for (l, &p) in active.iter().enumerate() {
                let d = jt(&f, &normal(p));
                for (i, di) in d.iter().enumerate() {
                    let want = if i <= l { f.rij(i, l) } else { 0.0 };
                    // round-off of a few O(n^2) updates on O(1) data
                    assert!(
                        (di - want).abs() < 1e-12,
                        "remove {remove} col {l} row {i}: {di} vs {want}"
                    );
                }
                assert!(f.rij(l, l) > 0.0 && (f.inv_diag[l] * f.rij(l, l) - 1.0).abs() < 1e-15);
            }
        }
    }
}
