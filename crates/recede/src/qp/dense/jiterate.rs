//! The iteration on the `J = L^{-T} Q` factorisation (`jform.rs`), used
//! when `L` is too ill-conditioned for the range-space form: `J' n_p` and
//! the primal direction `J2 d2` are formed per candidate (O(n^2)), `x` is
//! updated along each step and every outer iteration scans `A x`.

use super::iterate::sigma;
use super::kernel::{self, dot4};
use super::{DenseSolver, Infeasibility};
use crate::qp::QpStatus;

impl DenseSolver {
    /// `a_k' v` (a lookup for a bound).
    #[inline(always)]
    fn j_a_dot<const F: bool>(&self, k: usize, v: &[f64]) -> f64 {
        let n = self.n;
        if k < n {
            v[k]
        } else {
            let i = k - n;
            kernel::dot::<F>(&self.at[i * n..(i + 1) * n], v)
        }
    }

    /// `n_c' x - b_c` (negative when violated).
    #[inline(always)]
    fn j_slack<const F: bool>(&self, c: usize) -> f64 {
        sigma(c) * self.j_a_dot::<F>(c >> 1, &self.x) - self.rhs(c)
    }

    /// `work.d = J' n_c` (baseline kernels).
    pub(super) fn j_compute_d(&mut self, c: usize) {
        self.j_compute_d_k::<false>(c);
    }

    /// `work.d = J' n_c`.
    #[inline(always)]
    fn j_compute_d_k<const F: bool>(&mut self, c: usize) {
        let n = self.n;
        let k = c >> 1;
        let sg = sigma(c);
        let d = &mut self.work.d;
        if k < n {
            // J' e_k is row k of J
            for (i, di) in d.iter_mut().enumerate() {
                *di = sg * self.jfac.j[i * n + k];
            }
        } else {
            let i0 = (k - n) * n;
            kernel::gemv_t::<F>(&self.jfac.j, n, &self.at[i0..i0 + n], sg, d);
        }
    }

    /// `|d[q..]|^2` if the constraint in `work.d` is independent of the active
    /// set, `None` if it is (numerically) dependent.
    #[inline(always)]
    pub(super) fn j_free_part(&self) -> Option<f64> {
        let q = self.jfac.q;
        let d = &self.work.d;
        let d1 = kernel::dot::<false>(&d[..q], &d[..q]);
        let d2 = kernel::dot::<false>(&d[q..], &d[q..]);
        let tol = self.settings.dependence_tol;
        if d2 > 0.0 && d2 > tol * tol * (d1 + d2) {
            Some(d2)
        } else {
            None
        }
    }

    /// Removes the active constraint at position `l`.
    #[inline(always)]
    pub(super) fn j_drop_at<const F: bool>(&mut self, l: usize) {
        self.jfac.drop_k::<F>(l);
        self.forget_at(l);
    }

    /// Removes the active constraint at position `l` and keeps `work.d =
    /// J' n_p` current for the new factorisation.
    #[inline(always)]
    fn j_drop_at_keeping_d<const F: bool>(&mut self, l: usize) {
        self.jfac.drop_rotating::<F>(l, Some(&mut self.work.d));
        self.forget_at(l);
    }

    /// The minimiser of the objective on the active set (as equalities) and
    /// its multipliers, `x = J1 R^{-T} b - J2 J2' f` and
    /// `u = R^{-1} (R^{-T} b + J1' f)`, after dropping from the set, one at a
    /// time, the inequality with the most negative multiplier until none is
    /// negative (a dual-feasible start). Returns the number of drops.
    ///
    /// `g = J' f` is formed once and rotated with `J` by each removal (O(q)),
    /// the multipliers take two triangular solves (O(q^2)) per set, and `x`
    /// is formed once, for the final set.
    #[inline(always)]
    pub(super) fn j_primal_dual_on_active<const F: bool>(&mut self) -> usize {
        let n = self.n;
        kernel::gemv_t::<F>(&self.jfac.j, n, &self.f, 1.0, &mut self.work.g);
        let mut drops = 0;
        loop {
            let q = self.jfac.q;
            for l in 0..q {
                let b = self.rhs(self.active[l]);
                self.work.w[l] = b;
            }
            self.jfac.solve_rt_k::<F>(&mut self.work.w);
            for l in 0..q {
                self.work.r[l] = self.work.w[l] + self.work.g[l];
            }
            self.jfac.solve_r_k::<F>(&mut self.work.r);
            self.u.copy_from_slice(&self.work.r[..q]);
            let mut worst = None;
            let mut wv = 0.0;
            for (l, &c) in self.active.iter().enumerate() {
                if self.u[l] < wv && !self.is_equality(c) {
                    wv = self.u[l];
                    worst = Some(l);
                }
            }
            let Some(l) = worst else { break };
            self.jfac.drop_rotating::<F>(l, Some(&mut self.work.g));
            self.forget_at(l);
            drops += 1;
        }
        // x = J c with c = [w1; -g2]
        let q = self.jfac.q;
        let c = &mut self.work.z;
        c[..q].copy_from_slice(&self.work.w[..q]);
        for (ci, gi) in c[q..].iter_mut().zip(&self.work.g[q..]) {
            *ci = -*gi;
        }
        self.x.iter_mut().for_each(|v| *v = 0.0);
        kernel::gemv_n::<F>(&self.jfac.j, n, c, &mut self.x);
        drops
    }

    /// The inactive constraint with the largest violation (scaled by `1/|a|`)
    /// beyond the tolerance; with `bland`, the first violated one.
    #[inline(always)]
    fn j_most_violated<const F: bool>(&self, bland: bool) -> Option<usize> {
        let n = self.n;
        let tol = self.settings.primal_tol;
        let mut best = 0.0;
        let mut pick = None;
        for &j in &self.bounds_used {
            if self.is_active[j] {
                continue;
            }
            let xj = self.x[j];
            let (lo, hi) = (self.lo[j], self.hi[j]);
            if xj < lo {
                let v = lo - xj;
                if v > tol * lo.abs().max(1.0) && v > best {
                    best = v;
                    pick = Some(2 * j);
                }
            } else if xj > hi {
                let v = xj - hi;
                if v > tol * hi.abs().max(1.0) && v > best {
                    best = v;
                    pick = Some(2 * j + 1);
                }
            }
            if bland && pick.is_some() {
                return pick;
            }
        }
        let row = |i: usize| &self.at[i * n..(i + 1) * n];
        let used = &self.rows_used;
        let mut t = 0;
        let mut ax = [0.0f64; 4];
        while t < used.len() {
            // four rows' products at once (the inactive ones are skipped below)
            let len = (used.len() - t).min(4);
            if len == 4 {
                ax = dot4::<F>(
                    [
                        row(used[t]),
                        row(used[t + 1]),
                        row(used[t + 2]),
                        row(used[t + 3]),
                    ],
                    &self.x,
                );
            } else {
                for (e, &i) in used[t..t + len].iter().enumerate() {
                    if !self.is_active[n + i] {
                        ax[e] = kernel::dot::<F>(row(i), &self.x);
                    }
                }
            }
            for (e, &i) in used[t..t + len].iter().enumerate() {
                let k = n + i;
                if self.is_active[k] {
                    continue;
                }
                let ax = ax[e];
                let (lo, hi) = (self.lo[k], self.hi[k]);
                if ax < lo {
                    let v = lo - ax;
                    let vs = v * self.inv_norm[i];
                    if v > tol * lo.abs().max(1.0) && vs > best {
                        best = vs;
                        pick = Some(2 * k);
                    }
                } else if ax > hi {
                    let v = ax - hi;
                    let vs = v * self.inv_norm[i];
                    if v > tol * hi.abs().max(1.0) && vs > best {
                        best = vs;
                        pick = Some(2 * k + 1);
                    }
                }
                if bland && pick.is_some() {
                    return pick;
                }
            }
            t += len;
        }
        pick
    }

    /// The main loop: add violated constraints until none is left.
    #[inline(always)]
    pub(super) fn j_iterate<const F: bool>(&mut self, iters: &mut usize, limit: usize) -> QpStatus {
        let mut degenerate = 0usize;
        loop {
            if *iters >= limit {
                return QpStatus::MaxIterations;
            }
            let bland = degenerate >= self.settings.degenerate_switch;
            let Some(p) = self.j_most_violated::<F>(bland) else {
                return QpStatus::Solved;
            };
            let mut up = 0.0;
            // After a partial step `d = J' n_p` is rotated with `J` by the
            // removal, and `z = J2 d2` gains one column of `J` (the columns
            // of `J2` before it are untouched): neither is formed again.
            self.j_compute_d_k::<F>(p);
            let mut z_valid = false;
            loop {
                if *iters >= limit {
                    return QpStatus::MaxIterations;
                }
                *iters += 1;
                let sp = self.j_slack::<F>(p);
                let free = self.j_free_part();
                let q = self.jfac.q;
                // dual step direction r = R^{-1} d1
                self.work.r[..q].copy_from_slice(&self.work.d[..q]);
                self.jfac.solve_r_k::<F>(&mut self.work.r);
                let rmax = self.work.r[..q].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let rtol = 1e-13 * rmax;
                let mut t1 = f64::INFINITY;
                let mut blk = usize::MAX;
                for l in 0..q {
                    let rl = self.work.r[l];
                    if rl > rtol && !self.is_equality(self.active[l]) {
                        let t = self.u[l] / rl;
                        if t < t1 {
                            t1 = t;
                            blk = l;
                        }
                    }
                }
                let Some(d2) = free else {
                    if blk == usize::MAX {
                        self.infeasibility = Some(Infeasibility {
                            constraint: self.constraint_ref(p),
                            violation: -sp,
                        });
                        return QpStatus::Infeasible;
                    }
                    // step in the dual only, then drop the blocking constraint
                    self.dual_step(t1, q);
                    up += t1;
                    degenerate = if t1 > 0.0 { 0 } else { degenerate + 1 };
                    self.j_drop_at_keeping_d::<F>(blk);
                    z_valid = false;
                    continue;
                };
                // primal step direction z = J2 d2
                if !z_valid {
                    self.jfac
                        .primal_direction::<F>(&self.work.d, &mut self.work.z);
                }
                let t2 = (-sp / d2).max(0.0);
                let t = t1.min(t2);
                kernel::axpy::<F>(t, &self.work.z, &mut self.x);
                self.dual_step(t, q);
                up += t;
                if t2 <= t1 {
                    self.jfac.add_k::<F>(&mut self.work.d, &mut self.work.z);
                    self.active.push(p);
                    self.u.push(up);
                    self.is_active[p >> 1] = true;
                    degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                    break;
                }
                degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                self.j_drop_at_keeping_d::<F>(blk);
                // J2 d2 gains column q - 1 of the new J
                let (n, q) = (self.n, self.jfac.q);
                let dq = self.work.d[q];
                kernel::axpy::<F>(dq, &self.jfac.j[q * n..(q + 1) * n], &mut self.work.z);
                z_valid = true;
            }
        }
    }
}
