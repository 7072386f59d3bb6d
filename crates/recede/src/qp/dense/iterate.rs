//! Execution of the dual active-set method: warm start, iterations, results.
//! Nothing here allocates (all buffers have their final capacity).
//!
//! A solve is dispatched once on the CPU's features ([`pulp::Arch`], detected
//! once per process): the whole solve below [`DenseSolver::run`] is
//! `#[inline(always)]` and generic over the kernels' `F` (fused multiply-add),
//! so it is compiled once for the baseline target and once for AVX2 + FMA.

use super::kernel::{self, madd};
use super::{DenseSolver, Infeasibility};
use crate::qp::arch;
use crate::qp::{QpInfo, QpStatus};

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
pub(super) fn sigma(c: usize) -> f64 {
    if c & 1 == 0 {
        1.0
    } else {
        -1.0
    }
}

impl DenseSolver {
    /// Right-hand side `b` of constraint id `c` written as `n'x >= b`.
    #[inline(always)]
    pub(super) fn rhs(&self, c: usize) -> f64 {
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
    pub(super) fn is_equality(&self, c: usize) -> bool {
        let k = c >> 1;
        self.lo[k] == self.hi[k]
    }

    /// Removes the active constraint at position `l`.
    #[inline(always)]
    fn drop_at<const F: bool>(&mut self, l: usize) {
        self.fac.drop_k::<F>(l);
        self.forget_at(l);
    }

    /// The bookkeeping of a removal at position `l`.
    #[inline(always)]
    pub(super) fn forget_at(&mut self, l: usize) {
        let c = self.active.remove(l);
        self.u.remove(l);
        self.is_active[c >> 1] = false;
    }

    /// The minimiser of the objective on the active set (as equalities) and
    /// its multipliers, after dropping from the set, one at a time, the
    /// inequality with the most negative multiplier until none is negative
    /// (a dual-feasible start). Returns the number of drops.
    ///
    /// With `phi = L^{-1} f` (so `x0 = -L^{-T} phi` minimises without
    /// constraints), `u = (N_W' H^{-1} N_W)^{-1} (b_W - N_W' x0)` takes two
    /// triangular solves with `R` (O(q^2)) per set; `b_W - N_W' x0` is formed
    /// once (O(q n)) and loses an entry per removal. `x` is formed once, for
    /// the final set.
    #[inline(always)]
    fn primal_dual_on_active<const F: bool>(&mut self) -> usize {
        self.fac.linv_mul::<F>(&self.f, &mut self.work.g);
        self.active_rhs::<F>();
        let mut drops = 0;
        loop {
            self.equality_multipliers::<F>();
            let mut worst = None;
            let mut wv = 0.0;
            for (l, &c) in self.active.iter().enumerate() {
                if self.u[l] < wv && !self.is_equality(c) {
                    wv = self.u[l];
                    worst = Some(l);
                }
            }
            let Some(l) = worst else { break };
            let q = self.fac.q;
            self.fac.drop_k::<F>(l);
            self.forget_at(l);
            self.work.w.copy_within(l + 1..q, l);
            drops += 1;
        }
        self.form_x::<F>(None);
        drops
    }

    /// `work.w[l] = b_l - n_l' x0 = b_l + sigma_l m_l' phi` for the active
    /// constraints (`phi = L^{-1} f` in `work.g`).
    #[inline(always)]
    fn active_rhs<const F: bool>(&mut self) {
        let n = self.n;
        for l in 0..self.fac.q {
            let c = self.active[l];
            let k = c >> 1;
            // m_k of a bound is zero above entry k
            let k0 = if k < n { k } else { 0 };
            let mphi = kernel::dot::<F>(&self.fac.mrow(k)[k0..], &self.work.g[k0..]);
            self.work.w[l] = self.rhs(c) + sigma(c) * mphi;
        }
    }

    /// `u = R^{-1} R^{-T} work.w`: the multipliers of the equality-constrained
    /// minimiser on the active set.
    #[inline(always)]
    fn equality_multipliers<const F: bool>(&mut self) {
        let q = self.fac.q;
        self.work.r[..q].copy_from_slice(&self.work.w[..q]);
        self.fac.solve_rt_k::<F>(&mut self.work.r);
        self.fac.solve_r_k::<F>(&mut self.work.r);
        self.u.copy_from_slice(&self.work.r[..q]);
    }

    /// After iterations: the multipliers recomputed for the final active set
    /// (free of the round-off the steps accumulated; a round-off negative
    /// inequality multiplier, above `-1e-12 max |u|`, is clipped at 0) and
    /// `x` formed from them. If the recomputed multipliers are negative
    /// beyond round-off (an ill-conditioned `R`), the accumulated ones,
    /// which are non-negative, are kept.
    #[inline(always)]
    fn refresh<const F: bool>(&mut self) {
        let q = self.fac.q;
        self.work.d[..q].copy_from_slice(&self.u);
        self.active_rhs::<F>();
        self.equality_multipliers::<F>();
        let umax = self.u.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut ok = true;
        for l in 0..q {
            if self.u[l] < 0.0 && !self.is_equality(self.active[l]) {
                ok &= self.u[l] >= -1e-12 * umax;
                self.u[l] = 0.0;
            }
        }
        if !ok {
            self.u.copy_from_slice(&self.work.d[..q]);
        }
        self.form_x::<F>(None);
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
        let range = self.fac.range_space();
        let mut l = 0;
        while l < self.active.len() {
            if self.side_finite(self.active[l]) {
                l += 1;
            } else {
                if range {
                    self.drop_at::<F>(l);
                } else {
                    self.j_drop_at::<F>(l);
                }
                iters += 1;
            }
        }
        // 2. a dual-feasible start: drop negative multipliers one at a time;
        // 3. Goldfarb-Idnani iterations
        let status = if range {
            iters += self.primal_dual_on_active::<F>();
            self.iterate::<F>(&mut iters, limit)
        } else {
            iters += self.j_primal_dual_on_active::<F>();
            self.j_iterate::<F>(&mut iters, limit)
        };
        self.finish::<F>(status, iters)
    }

    /// The main loop: add violated constraints until none is left. The
    /// constraint values `a'x` are updated along the steps from the cached
    /// columns of `K`; before a point is accepted as optimal, the multipliers
    /// are recomputed for its active set, `x` is formed and `A x` evaluated
    /// exactly, and the iteration goes on if that finds a violation.
    #[inline(always)]
    fn iterate<const F: bool>(&mut self, iters: &mut usize, limit: usize) -> QpStatus {
        let mut degenerate = 0usize;
        self.scan_values::<F>();
        // whether `ax` is the exact `A x` of the formed `x`
        let mut fresh = true;
        let mut refined = false;
        loop {
            if *iters >= limit {
                self.form_x::<F>(None);
                return QpStatus::MaxIterations;
            }
            let bland = degenerate >= self.settings.degenerate_switch;
            let Some(p) = self.pick(bland) else {
                if !fresh {
                    self.refresh::<F>();
                    self.scan_values::<F>();
                    fresh = true;
                    continue;
                }
                if !refined {
                    refined = true;
                    if self.refine::<F>() {
                        self.scan_values::<F>();
                        continue;
                    }
                }
                return QpStatus::Solved;
            };
            let mut up = 0.0;
            loop {
                if *iters >= limit {
                    self.form_x::<F>(Some((p, up)));
                    return QpStatus::MaxIterations;
                }
                *iters += 1;
                let sp = sigma(p) * self.ax[p >> 1] - self.rhs(p);
                let free = self.probe::<F>(p);
                let q = self.fac.q;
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
                        self.form_x::<F>(Some((p, up)));
                        return QpStatus::Infeasible;
                    }
                    // step in the dual only, then drop the blocking constraint
                    self.dual_step(t1, q);
                    up += t1;
                    degenerate = if t1 > 0.0 { 0 } else { degenerate + 1 };
                    self.drop_at::<F>(blk);
                    continue;
                };
                let t2 = (-sp / d2).max(0.0);
                let t = t1.min(t2);
                if t > 0.0 {
                    self.step_values::<F>(t, p);
                    fresh = false;
                }
                self.dual_step(t, q);
                up += t;
                degenerate = if t > 0.0 { 0 } else { degenerate + 1 };
                if t2 <= t1 {
                    self.fac.append(&self.work.d, d2);
                    self.active.push(p);
                    self.u.push(up);
                    self.is_active[p >> 1] = true;
                    break;
                }
                self.drop_at::<F>(blk);
            }
        }
    }

    /// One step of iterative refinement of `x` on the active set when an
    /// active constraint's residual `|b - n'x|` (from the exact `ax`) exceeds
    /// the feasibility tolerance `primal_tol max(1, |b|)` (an active
    /// constraint is held as an equality, to that tolerance as any other
    /// constraint): `R'R du = b_W - N_W' x`, `u += du`,
    /// `x += H^{-1} N_W du` (a small correction, formed with a small
    /// rounding error where `x` itself, through `L^{-T}` of an
    /// ill-conditioned `H`, has a large one). Returns whether `x` changed.
    #[inline(always)]
    fn refine<const F: bool>(&mut self) -> bool {
        let q = self.fac.q;
        let tol = self.settings.primal_tol;
        let mut need = false;
        for l in 0..q {
            let c = self.active[l];
            let b = self.rhs(c);
            let e = b - sigma(c) * self.ax[c >> 1];
            self.work.w[l] = e;
            need |= e.abs() > tol * b.abs().max(1.0);
        }
        if !need {
            return false;
        }
        self.work.r[..q].copy_from_slice(&self.work.w[..q]);
        self.fac.solve_rt_k::<F>(&mut self.work.r);
        self.fac.solve_r_k::<F>(&mut self.work.r);
        self.work.z.iter_mut().for_each(|v| *v = 0.0);
        for l in 0..q {
            let c = self.active[l];
            let du = self.work.r[l];
            kernel::axpy::<F>(sigma(c) * du, self.fac.mrow(c >> 1), &mut self.work.z);
            let v = self.u[l] + du;
            self.u[l] = if v < 0.0 && !self.is_equality(c) {
                0.0
            } else {
                v
            };
        }
        self.fac.linv_t_mul::<F>(&self.work.z, &mut self.work.d);
        for (xi, di) in self.x.iter_mut().zip(&self.work.d) {
            *xi += di;
        }
        true
    }

    /// `u -= t r` on the active set (inequality multipliers clipped at 0
    /// against round-off).
    #[inline(always)]
    pub(super) fn dual_step(&mut self, t: f64, q: usize) {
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
mod tests;
