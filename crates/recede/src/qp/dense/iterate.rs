//! Execution of the dual active-set method: warm start, iterations, results.
//! Nothing here allocates (all buffers have their final capacity).

use super::factor::{axpy, dot};
use super::{DenseSolver, Infeasibility};
use crate::qp::{QpInfo, QpStatus};

/// `+1` for a lower side (`n = a`), `-1` for an upper side (`n = -a`).
#[inline]
fn sigma(c: usize) -> f64 {
    if c & 1 == 0 {
        1.0
    } else {
        -1.0
    }
}

impl DenseSolver {
    /// Right-hand side `b` of constraint id `c` written as `n'x >= b`.
    #[inline]
    fn rhs(&self, c: usize) -> f64 {
        let k = c >> 1;
        if c & 1 == 0 {
            self.lo[k]
        } else {
            -self.hi[k]
        }
    }

    /// Whether the side of `c` is finite (an infinite side is no constraint).
    #[inline]
    pub(super) fn side_finite(&self, c: usize) -> bool {
        self.rhs(c).is_finite()
    }

    /// Equality constraints (equal sides) are never dropped.
    #[inline]
    fn is_equality(&self, c: usize) -> bool {
        let k = c >> 1;
        self.lo[k] == self.hi[k]
    }

    /// `a_k' v` (a lookup for a bound).
    #[inline]
    fn a_dot(&self, k: usize, v: &[f64]) -> f64 {
        let n = self.n;
        if k < n {
            v[k]
        } else {
            let i = k - n;
            dot(&self.at[i * n..(i + 1) * n], v)
        }
    }

    /// `n_c' x - b_c` (negative when violated).
    #[inline]
    fn slack(&self, c: usize) -> f64 {
        sigma(c) * self.a_dot(c >> 1, &self.x) - self.rhs(c)
    }

    /// `work.d = J' n_c`.
    pub(super) fn compute_d(&mut self, c: usize) {
        let n = self.n;
        let k = c >> 1;
        let sg = sigma(c);
        let d = &mut self.work.d;
        if k < n {
            // J' e_k is row k of J
            for (i, di) in d.iter_mut().enumerate() {
                *di = sg * self.fac.j[i * n + k];
            }
        } else {
            let i0 = (k - n) * n;
            let row = &self.at[i0..i0 + n];
            for (i, di) in d.iter_mut().enumerate() {
                *di = sg * dot(self.fac.jcol(i), row);
            }
        }
    }

    /// `|d[q..]|^2` if the constraint in `work.d` is independent of the active
    /// set, `None` if it is (numerically) dependent.
    pub(super) fn free_part(&self) -> Option<f64> {
        let q = self.fac.q;
        let d = &self.work.d;
        let d1 = dot(&d[..q], &d[..q]);
        let d2 = dot(&d[q..], &d[q..]);
        let tol = self.settings.dependence_tol;
        if d2 > 0.0 && d2 > tol * tol * (d1 + d2) {
            Some(d2)
        } else {
            None
        }
    }

    /// Removes the active constraint at position `l`.
    fn drop_at(&mut self, l: usize) {
        self.fac.drop(l);
        let c = self.active.remove(l);
        self.u.remove(l);
        self.is_active[c >> 1] = false;
    }

    /// The minimiser of the objective on the active set (as equalities) and
    /// its multipliers: `x = J1 R^{-T} b - J2 J2' f`, `u = R^{-1} (R^{-T} b + J1' f)`.
    fn primal_dual_on_active(&mut self) {
        let n = self.n;
        let q = self.fac.q;
        for i in 0..n {
            self.work.g[i] = dot(self.fac.jcol(i), &self.f);
        }
        for l in 0..q {
            let b = self.rhs(self.active[l]);
            self.work.w[l] = b;
        }
        self.fac.solve_rt(&mut self.work.w);
        for l in 0..q {
            self.work.r[l] = self.work.w[l] + self.work.g[l];
        }
        self.fac.solve_r(&mut self.work.r);
        self.u.copy_from_slice(&self.work.r[..q]);
        self.x.iter_mut().for_each(|v| *v = 0.0);
        for i in 0..q {
            axpy(self.work.w[i], self.fac.jcol(i), &mut self.x);
        }
        for i in q..n {
            axpy(-self.work.g[i], self.fac.jcol(i), &mut self.x);
        }
    }

    /// The inactive constraint with the largest violation (scaled by `1/|a|`)
    /// beyond the tolerance; with `bland`, the first violated one.
    fn most_violated(&self, bland: bool) -> Option<usize> {
        let n = self.n;
        let tol = self.settings.primal_tol;
        let mut best = 0.0;
        let mut pick = None;
        for j in 0..n {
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
        for &i in &self.rows_used {
            let k = n + i;
            if self.is_active[k] {
                continue;
            }
            let ax = dot(&self.at[i * n..(i + 1) * n], &self.x);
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
        pick
    }

    /// One full solve from the current active set.
    pub(super) fn run(&mut self) -> QpInfo {
        self.infeasibility = None;
        if !self.settings.warm_start {
            self.reset();
        }
        let limit = self.settings.iteration_limit(self.n, self.m);
        let mut iters = 0usize;
        // 1. constraints whose side became infinite are no longer constraints
        let mut l = 0;
        while l < self.active.len() {
            if self.side_finite(self.active[l]) {
                l += 1;
            } else {
                self.drop_at(l);
                iters += 1;
            }
        }
        // 2. a dual-feasible start: drop negative multipliers one at a time
        loop {
            self.primal_dual_on_active();
            let mut worst = None;
            let mut wv = 0.0;
            for (l, &c) in self.active.iter().enumerate() {
                if self.u[l] < wv && !self.is_equality(c) {
                    wv = self.u[l];
                    worst = Some(l);
                }
            }
            match worst {
                Some(l) => {
                    self.drop_at(l);
                    iters += 1;
                }
                None => break,
            }
        }
        // 3. Goldfarb-Idnani iterations
        let status = self.iterate(&mut iters, limit);
        self.finish(status, iters)
    }

    /// The main loop: add violated constraints until none is left.
    fn iterate(&mut self, iters: &mut usize, limit: usize) -> QpStatus {
        let n = self.n;
        let mut degenerate = 0usize;
        loop {
            if *iters >= limit {
                return QpStatus::MaxIterations;
            }
            let bland = degenerate >= self.settings.degenerate_switch;
            let Some(p) = self.most_violated(bland) else {
                return QpStatus::Solved;
            };
            let mut up = 0.0;
            loop {
                if *iters >= limit {
                    return QpStatus::MaxIterations;
                }
                *iters += 1;
                let sp = self.slack(p);
                self.compute_d(p);
                let free = self.free_part();
                let q = self.fac.q;
                // dual step direction r = R^{-1} d1
                self.work.r[..q].copy_from_slice(&self.work.d[..q]);
                self.fac.solve_r(&mut self.work.r);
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
                    self.drop_at(blk);
                    continue;
                };
                // primal step direction z = J2 d2
                self.work.z.iter_mut().for_each(|v| *v = 0.0);
                for i in q..n {
                    axpy(self.work.d[i], self.fac.jcol(i), &mut self.work.z);
                }
                let t2 = (-sp / d2).max(0.0);
                let t = t1.min(t2);
                axpy(t, &self.work.z, &mut self.x);
                self.dual_step(t, q);
                up += t;
                if t2 <= t1 {
                    self.fac.add(&mut self.work.d);
                    self.active.push(p);
                    self.u.push(up);
                    self.is_active[p >> 1] = true;
                    degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                    break;
                }
                degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                self.drop_at(blk);
            }
        }
    }

    /// `u -= t r` on the active set (inequality multipliers clipped at 0
    /// against round-off).
    fn dual_step(&mut self, t: f64, q: usize) {
        for l in 0..q {
            let v = self.u[l] - t * self.work.r[l];
            self.u[l] = if v < 0.0 && !self.is_equality(self.active[l]) {
                0.0
            } else {
                v
            };
        }
    }

    /// Fills the multipliers and the info.
    fn finish(&mut self, status: QpStatus, iterations: usize) -> QpInfo {
        self.y.iter_mut().for_each(|v| *v = 0.0);
        let mut ub = 0.0;
        for (l, &c) in self.active.iter().enumerate() {
            let ul = self.u[l];
            // n = sigma a, so H x + f = sum u n  =>  y_k = -sigma u
            self.y[c >> 1] = -sigma(c) * ul;
            ub += ul * self.rhs(c);
        }
        let fx = dot(&self.f, &self.x);
        let objective = if status == QpStatus::Solved {
            // x'Hx = u'b - f'x at a KKT point: avoids the O(n^2) product
            0.5 * (ub + fx)
        } else {
            let n = self.n;
            let mut xhx = 0.0;
            for j in 0..n {
                xhx += self.x[j] * dot(&self.h[j * n..(j + 1) * n], &self.x);
            }
            0.5 * xhx + fx
        };
        QpInfo {
            status,
            iterations,
            objective,
        }
    }
}
