//! Execution of the dual active-set method: warm start, iterations, results.
//! Nothing here allocates (all buffers have their final capacity).
//!
//! A solve is dispatched once on the CPU's features ([`pulp::Arch`], detected
//! once per process): the whole solve below [`DenseSolver::run`] is
//! `#[inline(always)]` and generic over the kernels' `F` (fused multiply-add),
//! so it is compiled once for the baseline target and once for AVX2 + FMA.

use super::kernel::{self, dot4, madd};
use super::{DenseSolver, Infeasibility};
use crate::qp::{QpInfo, QpStatus};
use std::sync::OnceLock;

/// The instruction set of this machine, detected on first use.
fn arch() -> pulp::Arch {
    static ARCH: OnceLock<pulp::Arch> = OnceLock::new();
    *ARCH.get_or_init(pulp::Arch::new)
}

/// A solve, as an operation [`pulp::Arch::dispatch`] compiles per target.
struct Run<'a>(&'a mut DenseSolver);

impl pulp::WithSimd for Run<'_> {
    type Output = QpInfo;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> QpInfo {
        // A vector target has hardware FMA (x86-64 v3/v4, NEON); the scalar
        // fallback would call the software `fma`, so it multiplies and adds.
        if S::IS_SCALAR {
            self.0.run_k::<false>()
        } else {
            self.0.run_k::<true>()
        }
    }
}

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
    #[inline(always)]
    fn rhs(&self, c: usize) -> f64 {
        let k = c >> 1;
        if c & 1 == 0 {
            self.lo[k]
        } else {
            -self.hi[k]
        }
    }

    /// Whether the side of `c` is finite (an infinite side is no constraint).
    #[inline(always)]
    pub(super) fn side_finite(&self, c: usize) -> bool {
        self.rhs(c).is_finite()
    }

    /// Equality constraints (equal sides) are never dropped.
    #[inline(always)]
    fn is_equality(&self, c: usize) -> bool {
        let k = c >> 1;
        self.lo[k] == self.hi[k]
    }

    /// `a_k' v` (a lookup for a bound).
    #[inline(always)]
    fn a_dot<const F: bool>(&self, k: usize, v: &[f64]) -> f64 {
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
    fn slack<const F: bool>(&self, c: usize) -> f64 {
        sigma(c) * self.a_dot::<F>(c >> 1, &self.x) - self.rhs(c)
    }

    /// `work.d = J' n_c` (baseline kernels).
    pub(super) fn compute_d(&mut self, c: usize) {
        self.compute_d_k::<false>(c);
    }

    /// `work.d = J' n_c`.
    #[inline(always)]
    fn compute_d_k<const F: bool>(&mut self, c: usize) {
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
            kernel::gemv_t::<F>(&self.fac.j, n, &self.at[i0..i0 + n], sg, d);
        }
    }

    /// `|d[q..]|^2` if the constraint in `work.d` is independent of the active
    /// set, `None` if it is (numerically) dependent.
    #[inline(always)]
    pub(super) fn free_part(&self) -> Option<f64> {
        let q = self.fac.q;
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
    fn drop_at<const F: bool>(&mut self, l: usize) {
        self.fac.drop_k::<F>(l);
        self.forget_at(l);
    }

    /// Removes the active constraint at position `l` and keeps `work.d =
    /// J' n_p` current for the new factorisation.
    #[inline(always)]
    fn drop_at_keeping_d<const F: bool>(&mut self, l: usize) {
        self.fac.drop_rotating::<F>(l, Some(&mut self.work.d));
        self.forget_at(l);
    }

    /// The bookkeeping of a removal at position `l`.
    #[inline(always)]
    fn forget_at(&mut self, l: usize) {
        let c = self.active.remove(l);
        self.u.remove(l);
        self.is_active[c >> 1] = false;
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
    fn primal_dual_on_active<const F: bool>(&mut self) -> usize {
        let n = self.n;
        kernel::gemv_t::<F>(&self.fac.j, n, &self.f, 1.0, &mut self.work.g);
        let mut drops = 0;
        loop {
            let q = self.fac.q;
            for l in 0..q {
                let b = self.rhs(self.active[l]);
                self.work.w[l] = b;
            }
            self.fac.solve_rt_k::<F>(&mut self.work.w);
            for l in 0..q {
                self.work.r[l] = self.work.w[l] + self.work.g[l];
            }
            self.fac.solve_r_k::<F>(&mut self.work.r);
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
            self.fac.drop_rotating::<F>(l, Some(&mut self.work.g));
            self.forget_at(l);
            drops += 1;
        }
        // x = J c with c = [w1; -g2]
        let q = self.fac.q;
        let c = &mut self.work.z;
        c[..q].copy_from_slice(&self.work.w[..q]);
        for (ci, gi) in c[q..].iter_mut().zip(&self.work.g[q..]) {
            *ci = -*gi;
        }
        self.x.iter_mut().for_each(|v| *v = 0.0);
        kernel::gemv_n::<F>(&self.fac.j, n, c, &mut self.x);
        drops
    }

    /// The inactive constraint with the largest violation (scaled by `1/|a|`)
    /// beyond the tolerance; with `bland`, the first violated one.
    #[inline(always)]
    fn most_violated<const F: bool>(&self, bland: bool) -> Option<usize> {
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

    /// One full solve from the current active set, on the best kernels for
    /// this CPU; refined when `H` was factorised with a shift.
    pub(super) fn run(&mut self) -> QpInfo {
        if self.fac.shift > 0.0 {
            self.run_refined()
        } else {
            arch().dispatch(Run(self))
        }
    }

    /// The diagonal shift `delta` of a regularised set-up: `H` (formed, e.g.
    /// `M'M` of a condensed MPC with cond H ~ 1e15) failed the Cholesky test
    /// but `H + delta I` passed, with `delta / max_i H_ii` in `1e-13..=1e-8`.
    /// Each solve then solves the QP of `H` by proximal-point refinement:
    /// `x_{k+1} = argmin 1/2 x'(H + delta I)x + (f - delta x_k)'x` subject to
    /// the constraints, warm-started (only the linear term changes, so the
    /// factorisation is reused), until the stationarity residual of the QP of
    /// `H`, `delta max |x_{k+1} - x_k|`, is below `1e-13 max(1, max |f|)`, at
    /// most 50 times; a fixed point is a KKT point of the QP of `H`. Not
    /// converging returns [`QpStatus::MaxIterations`]. `0` when `H` itself was
    /// factorised (or the factor came from [`DenseSolver::from_least_squares`],
    /// the better remedy when `M` is known; pre-stabilised predictions are
    /// better conditioned still).
    pub fn hessian_shift(&self) -> f64 {
        self.fac.shift
    }

    /// [`DenseSolver::run`] for a shifted factorisation (see
    /// [`DenseSolver::hessian_shift`]).
    fn run_refined(&mut self) -> QpInfo {
        const MAX_REFINE: usize = 50;
        let n = self.n;
        let delta = self.fac.shift;
        self.fac.f_orig.copy_from_slice(&self.f);
        // start from the last solution (the warm start of a sequence)
        self.fac.x_prev.copy_from_slice(&self.x);
        let fscale = self.f.iter().fold(1.0f64, |a, v| a.max(v.abs()));
        let mut iterations = 0;
        let mut status = QpStatus::MaxIterations;
        for _ in 0..MAX_REFINE {
            for i in 0..n {
                self.f[i] = self.fac.f_orig[i] - delta * self.fac.x_prev[i];
            }
            let info = arch().dispatch(Run(self));
            iterations += info.iterations;
            if !info.status.is_solved() {
                status = info.status;
                break;
            }
            let mut diff = 0.0f64;
            for i in 0..n {
                diff = diff.max((self.x[i] - self.fac.x_prev[i]).abs());
            }
            self.fac.x_prev.copy_from_slice(&self.x);
            // H x + f - N u = delta (x_prev - x): stationarity of the QP of H
            // at round-off relative to the gradient's scale (>= |f|)
            if delta * diff <= 1e-13 * fscale {
                status = QpStatus::Solved;
                break;
            }
        }
        self.f.copy_from_slice(&self.fac.f_orig);
        // the objective of the caller's QP, with H itself
        let mut xhx = 0.0;
        for j in 0..n {
            xhx += self.x[j] * kernel::dot::<false>(&self.h[j * n..(j + 1) * n], &self.x);
        }
        QpInfo {
            status,
            iterations,
            objective: 0.5 * xhx + kernel::dot::<false>(&self.f, &self.x),
        }
    }

    /// One full solve from the current active set.
    #[inline(always)]
    pub(super) fn run_k<const F: bool>(&mut self) -> QpInfo {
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
                self.drop_at::<F>(l);
                iters += 1;
            }
        }
        // 2. a dual-feasible start: drop negative multipliers one at a time
        iters += self.primal_dual_on_active::<F>();
        // 3. Goldfarb-Idnani iterations
        let status = self.iterate::<F>(&mut iters, limit);
        self.finish::<F>(status, iters)
    }

    /// The main loop: add violated constraints until none is left.
    #[inline(always)]
    fn iterate<const F: bool>(&mut self, iters: &mut usize, limit: usize) -> QpStatus {
        let mut degenerate = 0usize;
        loop {
            if *iters >= limit {
                return QpStatus::MaxIterations;
            }
            let bland = degenerate >= self.settings.degenerate_switch;
            let Some(p) = self.most_violated::<F>(bland) else {
                return QpStatus::Solved;
            };
            let mut up = 0.0;
            // After a partial step `d = J' n_p` is rotated with `J` by the
            // removal, and `z = J2 d2` gains one column of `J` (the columns
            // of `J2` before it are untouched): neither is formed again.
            self.compute_d_k::<F>(p);
            let mut z_valid = false;
            loop {
                if *iters >= limit {
                    return QpStatus::MaxIterations;
                }
                *iters += 1;
                let sp = self.slack::<F>(p);
                let free = self.free_part();
                let q = self.fac.q;
                // dual step direction r = R^{-1} d1
                self.work.r[..q].copy_from_slice(&self.work.d[..q]);
                self.fac.solve_r_k::<F>(&mut self.work.r);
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
                    self.drop_at_keeping_d::<F>(blk);
                    z_valid = false;
                    continue;
                };
                // primal step direction z = J2 d2
                if !z_valid {
                    self.fac
                        .primal_direction::<F>(&self.work.d, &mut self.work.z);
                }
                let t2 = (-sp / d2).max(0.0);
                let t = t1.min(t2);
                kernel::axpy::<F>(t, &self.work.z, &mut self.x);
                self.dual_step(t, q);
                up += t;
                if t2 <= t1 {
                    self.fac.add_k::<F>(&mut self.work.d, &mut self.work.z);
                    self.active.push(p);
                    self.u.push(up);
                    self.is_active[p >> 1] = true;
                    degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                    break;
                }
                degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                self.drop_at_keeping_d::<F>(blk);
                // J2 d2 gains column q - 1 of the new J
                let (n, q) = (self.n, self.fac.q);
                let dq = self.work.d[q];
                kernel::axpy::<F>(dq, &self.fac.j[q * n..(q + 1) * n], &mut self.work.z);
                z_valid = true;
            }
        }
    }

    /// `u -= t r` on the active set (inequality multipliers clipped at 0
    /// against round-off).
    #[inline(always)]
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
    #[inline(always)]
    fn finish<const F: bool>(&mut self, status: QpStatus, iterations: usize) -> QpInfo {
        self.y.iter_mut().for_each(|v| *v = 0.0);
        let mut ub = 0.0;
        for (l, &c) in self.active.iter().enumerate() {
            let ul = self.u[l];
            // n = sigma a, so H x + f = sum u n  =>  y_k = -sigma u
            self.y[c >> 1] = -sigma(c) * ul;
            ub = madd::<F>(ul, self.rhs(c), ub);
        }
        // A "solution" with a non-finite entry (huge data overflowed on the
        // way) is a numerical breakdown, never presented as solved.
        let status = if status == QpStatus::Solved && !self.x.iter().all(|v| v.is_finite()) {
            QpStatus::NumericalError
        } else {
            status
        };
        let fx = kernel::dot::<F>(&self.f, &self.x);
        let objective = if status == QpStatus::Solved {
            // x'Hx = u'b - f'x at a KKT point: avoids the O(n^2) product
            0.5 * (ub + fx)
        } else {
            let n = self.n;
            let mut xhx = 0.0;
            for j in 0..n {
                xhx += self.x[j] * kernel::dot::<F>(&self.h[j * n..(j + 1) * n], &self.x);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::qp::{kkt_residuals, DenseSettings, QpProblem, QpSolver};
    use nalgebra::{DMatrix, DVector};

    /// The baseline (`F = false`) and the FMA (`F = true`) compilations of a
    /// solve give the same active set and solutions equal to round-off, on a
    /// sequence of QPs with many constraint changes; both satisfy KKT to 1e-9.
    #[test]
    fn both_kernel_variants_agree() {
        let n = 13;
        let h = DMatrix::from_fn(n, n, |i, j| {
            1.0 / (1.0 + (i as f64 - j as f64).abs()) + if i == j { 1.0 } else { 0.0 }
        });
        let mut p = QpProblem::unconstrained(h, DVector::zeros(n));
        p.a = DMatrix::from_fn(9, n, |i, j| ((i * n + j) as f64 * 0.37).sin());
        p.bl = DVector::from_element(9, -0.3);
        p.bu = DVector::from_element(9, 0.4);
        p.lb = DVector::from_element(n, -0.5);
        p.ub = DVector::from_element(n, 0.6);
        let mut a = DenseSolver::new(&p, DenseSettings::default()).unwrap();
        let mut b = a.clone();
        for k in 0..30 {
            let f: Vec<f64> = (0..n)
                .map(|i| 3.0 * ((k * 7 + i) as f64 * 0.9).cos())
                .collect();
            a.update_linear(&f).unwrap();
            b.update_linear(&f).unwrap();
            p.f = DVector::from_vec(f);
            let (ia, ib) = (a.run_k::<false>(), b.run_k::<true>());
            assert_eq!(ia.status, ib.status, "qp {k}");
            assert_eq!(a.active, b.active, "qp {k}");
            for (x, y) in a.solution().iter().zip(b.solution()) {
                // different rounding of O(n^2) sums of O(1) terms
                assert!((x - y).abs() < 1e-12, "qp {k}: {x} vs {y}");
            }
            for s in [&a, &b] {
                let r = kkt_residuals(&p, s.solution(), s.multipliers());
                assert!(r.max() < 1e-9, "qp {k}: {r:?}");
            }
        }
    }
}
