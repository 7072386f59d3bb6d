//! The range-space pieces of an iteration (see `factor.rs`): the probe of a
//! candidate constraint against the working set, the constraint values
//! `a'x` along a step, the choice of the most violated constraint and the
//! formation of `x`. Nothing here allocates.

use super::iterate::sigma;
use super::kernel;
use super::DenseSolver;

/// Below this fraction of `n_p' H^{-1} n_p`, `|d2|^2 = n_p' H^{-1} n_p -
/// |d1|^2` has lost too many digits to the subtraction and is recomputed
/// from its definition.
const RECOMPUTE_D2: f64 = 1e-8;

impl DenseSolver {
    /// Probes constraint id `p` against the working set: `work.d = d1 =
    /// R^{-T} N_W' H^{-1} n_p`, `work.r = R^{-1} d1` (the dual step
    /// direction) and `Some(|d2|^2)` if `n_p` is independent of the active
    /// normals (`|d2|^2 > dependence_tol^2 n_p' H^{-1} n_p`), `None` if it is
    /// (numerically) dependent. Computes column `p` of `K` if needed.
    #[inline(always)]
    pub(super) fn probe<const F: bool>(&mut self, p: usize) -> Option<f64> {
        let kp = p >> 1;
        let sp = sigma(p);
        self.fac.ensure_col::<F>(kp);
        let q = self.fac.q;
        let kcol = self.fac.kcol(kp);
        for (l, &c) in self.active.iter().enumerate() {
            self.work.d[l] = sigma(c) * sp * kcol[c >> 1];
        }
        let kpp = kcol[kp];
        self.fac.solve_rt_k::<F>(&mut self.work.d);
        self.work.r[..q].copy_from_slice(&self.work.d[..q]);
        self.fac.solve_r_k::<F>(&mut self.work.r);
        if q == self.n {
            // n independent active normals span the space
            return None;
        }
        let d1 = kernel::dot::<F>(&self.work.d[..q], &self.work.d[..q]);
        let mut d2 = kpp - d1;
        if d2 <= RECOMPUTE_D2 * kpp {
            d2 = self.d2_direct::<F>(p);
        }
        let tol = self.settings.dependence_tol;
        if d2 > 0.0 && d2 > tol * tol * kpp {
            Some(d2)
        } else {
            None
        }
    }

    /// `|L^{-1} (n_p - N_W r)|^2` with `r` in `work.r` (O(q n)): the
    /// squared component of `n_p` (in the metric of `H^{-1}`) orthogonal to
    /// the active normals, without cancellation.
    #[inline(always)]
    fn d2_direct<const F: bool>(&mut self, p: usize) -> f64 {
        let n = self.n;
        let y = &mut self.work.z;
        let mp = self.fac.mrow(p >> 1);
        let sp = sigma(p);
        for i in 0..n {
            y[i] = sp * mp[i];
        }
        for (l, &c) in self.active.iter().enumerate() {
            kernel::axpy::<F>(-sigma(c) * self.work.r[l], self.fac.mrow(c >> 1), y);
        }
        kernel::dot::<F>(y, y)
    }

    /// The constraints whose values `ax` are kept: bounds `[0, n)` when any
    /// bound is finite, rows `[n, n + m)` when any row is.
    #[inline(always)]
    fn value_range(&self) -> (usize, usize) {
        let n = self.n;
        let lo = if self.bounds_used.is_empty() { n } else { 0 };
        let hi = if self.rows_used.is_empty() {
            n
        } else {
            n + self.m
        };
        (lo, hi.max(lo))
    }

    /// `ax += t A z` along the primal step `z = H^{-1} (n_p - N_W r)` of
    /// length `t`: `a_c' z = sigma_p K[c, p] - sum_w sigma_w r_w K[c, w]`
    /// from the cached columns (O((n + m) q)).
    #[inline(always)]
    pub(super) fn step_values<const F: bool>(&mut self, t: f64, p: usize) {
        let (lo, hi) = self.value_range();
        let (kmat, nc) = self.fac.kmat();
        let col = |k: usize| &kmat[k * nc + lo..k * nc + hi];
        let ax = &mut self.ax[lo..hi];
        let r = &self.work.r;
        let act = &self.active;
        let coef = |l: usize| -t * sigma(act[l]) * r[l];
        let ck = |l: usize| act[l] >> 1;
        let q = act.len();
        let mut l = 0;
        // the candidate's column with the first three active ones
        if q >= 3 {
            kernel::axpy4::<F>(
                [t * sigma(p), coef(0), coef(1), coef(2)],
                [col(p >> 1), col(ck(0)), col(ck(1)), col(ck(2))],
                ax,
            );
            l = 3;
        } else {
            kernel::axpy::<F>(t * sigma(p), col(p >> 1), ax);
        }
        while l + 4 <= q {
            kernel::axpy4::<F>(
                [coef(l), coef(l + 1), coef(l + 2), coef(l + 3)],
                [col(ck(l)), col(ck(l + 1)), col(ck(l + 2)), col(ck(l + 3))],
                ax,
            );
            l += 4;
        }
        while l < q {
            kernel::axpy::<F>(coef(l), col(ck(l)), ax);
            l += 1;
        }
    }

    /// `x = L^{-T} (sum_w sigma_w u_w m_w - phi)`, `phi = L^{-1} f` in
    /// `work.g`: the point with `H x + f = N_W u` (plus `u_p n_p` for a
    /// constraint `p` being added with multiplier `u_p`).
    #[inline(always)]
    pub(super) fn form_x<const F: bool>(&mut self, partial: Option<(usize, f64)>) {
        let y = &mut self.work.z;
        for (yi, gi) in y.iter_mut().zip(&self.work.g) {
            *yi = -gi;
        }
        let fac = &self.fac;
        let act = &self.active;
        let u = &self.u;
        let coef = |l: usize| sigma(act[l]) * u[l];
        let row = |l: usize| fac.mrow(act[l] >> 1);
        let q = act.len();
        let mut l = 0;
        while l + 4 <= q {
            kernel::axpy4::<F>(
                [coef(l), coef(l + 1), coef(l + 2), coef(l + 3)],
                [row(l), row(l + 1), row(l + 2), row(l + 3)],
                y,
            );
            l += 4;
        }
        while l < q {
            kernel::axpy::<F>(coef(l), row(l), y);
            l += 1;
        }
        if let Some((p, up)) = partial {
            kernel::axpy::<F>(sigma(p) * up, fac.mrow(p >> 1), y);
        }
        fac.linv_t_mul::<F>(y, &mut self.x);
    }

    /// `ax = A x` exactly for the finite constraints (`x_j` for a bound).
    #[inline(always)]
    pub(super) fn scan_values<const F: bool>(&mut self) {
        let n = self.n;
        for &j in &self.bounds_used {
            self.ax[j] = self.x[j];
        }
        let row = |i: usize| &self.at[i * n..(i + 1) * n];
        let used = &self.rows_used;
        let mut t = 0;
        while t + 4 <= used.len() {
            let v = kernel::dot4::<F>(
                [
                    row(used[t]),
                    row(used[t + 1]),
                    row(used[t + 2]),
                    row(used[t + 3]),
                ],
                &self.x,
            );
            for e in 0..4 {
                self.ax[n + used[t + e]] = v[e];
            }
            t += 4;
        }
        while t < used.len() {
            let i = used[t];
            self.ax[n + i] = kernel::dot::<F>(row(i), &self.x);
            t += 1;
        }
    }

    /// The inactive constraint with the largest violation (scaled by `1/|a|`)
    /// beyond the tolerance, from the values `ax`; with `bland`, the first
    /// violated one.
    #[inline(always)]
    pub(super) fn pick(&self, bland: bool) -> Option<usize> {
        let n = self.n;
        let tol = self.settings.primal_tol;
        // (scaled violation, id) of a violated side of constraint k
        let check = |k: usize, scale: f64| -> Option<(f64, usize)> {
            let v = self.ax[k];
            let (lo, hi) = (self.lo[k], self.hi[k]);
            if v < lo {
                let viol = lo - v;
                (viol > tol * lo.abs().max(1.0)).then_some((viol * scale, 2 * k))
            } else if v > hi {
                let viol = v - hi;
                (viol > tol * hi.abs().max(1.0)).then_some((viol * scale, 2 * k + 1))
            } else {
                None
            }
        };
        let mut best = 0.0;
        let mut pick = None;
        let bounds = self.bounds_used.iter().map(|&j| (j, 1.0));
        let rows = self.rows_used.iter().map(|&i| (n + i, self.inv_norm[i]));
        for (k, scale) in bounds.chain(rows) {
            if self.is_active[k] {
                continue;
            }
            if let Some((vs, id)) = check(k, scale) {
                if vs > best {
                    best = vs;
                    pick = Some(id);
                }
                if bland && pick.is_some() {
                    return pick;
                }
            }
        }
        pick
    }
}
