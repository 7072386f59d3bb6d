//! The Newton system of the interior point - starting duals, residuals, barrier weights, the Riccati factorisation and solve, refinement.

use super::fixed;
use super::*;

/// Runs `fixed::$f::<NU, NX, NU + NX, F>` for the stage shapes with a
/// fixed-size implementation; `None` for any other shape.
macro_rules! fixed_shape {
    ($nu:expr, $nx:expr, $f:ident::<$F:tt>($($a:expr),* $(,)?)) => {
        match ($nu, $nx) {
            (2, 6) => fixed::$f::<2, 6, 8, $F>($($a),*),
            (2, 8) => fixed::$f::<2, 8, 10, $F>($($a),*),
            (1, 4) => fixed::$f::<1, 4, 5, $F>($($a),*),
            (1, 5) => fixed::$f::<1, 5, 6, $F>($($a),*),
            // Blocks of 4 stages of the shapes above (partial condensing).
            (8, 6) => fixed::$f::<8, 6, 14, $F>($($a),*),
            (4, 4) => fixed::$f::<4, 4, 8, $F>($($a),*),
            _ => None,
        }
    };
}

impl RiccatiIpm {
    pub(super) fn is_soft(&self, k: usize, i: usize) -> bool {
        self.soft_on && self.ocp.stages[k].soft[i]
    }

    /// Slacks and multipliers from the current primal (cold dual start):
    /// slacks at least `init` from their bound (`min(init, init_range (ug -
    /// lg))` on a row with both bounds), multipliers `init / slack`.
    pub(super) fn init_duals(&mut self) {
        let t0 = self.settings.init;
        let (range, s0) = (
            self.settings.init_range,
            self.settings.soft_init.unwrap_or(self.settings.init),
        );
        let mut ncomp = 0;
        for k in 0..self.work.len() {
            let soft_on = self.soft_on;
            let st = &self.ocp.stages[k];
            let wk = &mut self.work[k];
            let nw = st.nw();
            for v in wk.pi.iter_mut() {
                *v = 0.0;
            }
            for i in 0..st.ng {
                let g = wk.grow[i].dot(&st.gt[i * nw..(i + 1) * nw], &wk.w);
                wk.rows[i].gw = g;
                let soft = soft_on && st.soft[i];
                // The least slack: the row's width limits it, to no less
                // than `init / 100` (a nearly fixed row would start with
                // multipliers and barrier weights of 1e10 and more), and not
                // at all on a fixed row (`lg = ug`, width 0).
                let tmin = if let (Some(range), true) = (range, has(st.lg[i]) && has(st.ug[i])) {
                    let wd = range * (st.ug[i] - st.lg[i]);
                    if wd > 0.0 {
                        t0.min(wd.max(1e-2 * t0))
                    } else {
                        t0
                    }
                } else {
                    t0
                };
                let s = if soft {
                    let mut viol = 0.0f64;
                    if has(st.lg[i]) {
                        viol = viol.max(st.lg[i] - g);
                    }
                    if has(st.ug[i]) {
                        viol = viol.max(g - st.ug[i]);
                    }
                    ncomp += 1;
                    viol + s0
                } else {
                    0.0
                };
                wk.rows[i].s = s;
                wk.rows[i].ls = if soft { t0 / s } else { 0.0 };
                if has(st.lg[i]) {
                    wk.rows[i].tl = (g - st.lg[i] + s).max(tmin);
                    wk.rows[i].ll = t0 / wk.rows[i].tl;
                    ncomp += 1;
                } else {
                    wk.rows[i].tl = 1.0;
                    wk.rows[i].ll = 0.0;
                }
                if has(st.ug[i]) {
                    wk.rows[i].tu = (st.ug[i] - g + s).max(tmin);
                    wk.rows[i].lu = t0 / wk.rows[i].tu;
                    ncomp += 1;
                } else {
                    wk.rows[i].tu = 1.0;
                    wk.rows[i].lu = 0.0;
                }
                if soft {
                    // The slack's multiplier starts where its stationarity
                    // `rho + q s - ll - lu - ls = 0` holds: at `init / s`
                    // the residual was the penalty itself (rho = 1e5 by
                    // default) and the first soft iterations took steps of
                    // ~1e-3 (issue 15: 27-29 soft iterations on the realtime
                    // helicopter, 17-21 with this start; 21-27 against 14-20
                    // in tests/stagewise_soft.rs).
                    let row = &mut wk.rows[i];
                    row.ls = row.ls.max(st.rho[i] + st.wq[i] * s - row.ll - row.lu);
                }
            }
        }
        self.ncomp = ncomp;
    }

    /// `BA'` of the fixed-shape stages into `bat` (once per solve: the
    /// nonlinear controller changes `BA` between solves).
    pub(super) fn transpose_dynamics(&mut self) {
        for (st, wk) in self.ocp.stages.iter().zip(self.work.iter_mut()) {
            if middle(st) {
                let _ = fixed_shape!(st.nu, st.nx, transpose::<false>(st, wk));
            }
        }
    }

    /// Takes the step `alpha` along the current direction when given, then
    /// computes the residuals of the (new) iterate, in one pass over the
    /// stages; fills `r0`, `rdyn`, `rpl`, `rpu`, `rs`.
    pub(super) fn residuals(&mut self, step: Option<f64>) -> Residuals {
        crate::qp::arch().dispatch(ResidualsPass(self, step))
    }

    #[inline(always)]
    fn residuals_k<const F: bool>(&mut self, step: Option<f64>) -> Residuals {
        let n = self.work.len();
        let soft_on = self.soft_on;
        let mut r = Residuals::default();
        let mut comp = 0.0;
        for k in 0..n {
            let (head, tail) = self.work.split_at_mut(k);
            let st = &self.ocp.stages[k];
            let (nu, nx, nw, nx1) = (st.nu, st.nx, st.nw(), st.nx1);
            let wk = &mut tail[0];
            if let Some(alpha) = step {
                take_stage_step(st, wk, soft_on, alpha);
            }
            // r0 = H w + h - G' (ll - lu)
            if let Some((obj, scale)) = fixed_shape!(nu, nx, cost_residual::<F>(st, wk)) {
                r.obj += 0.5 * obj;
                r.dual_scale = r.dual_scale.max(scale);
            } else {
                kernels::copy(&mut wk.r0, &st.lin);
                kernels::gemv_n(&st.hess, nw, nw, &wk.w, 1.0, &mut wk.r0);
                // w'(H w + h) + w'h = 2 (1/2 w'Hw + h'w)
                r.obj += 0.5 * (kernels::dot(&wk.w, &wk.r0) + kernels::dot(&wk.w, &st.lin));
                for (v, h) in wk.r0.iter().zip(&st.lin) {
                    r.dual_scale = r.dual_scale.max(v.abs()).max(h.abs());
                }
            }
            for i in 0..st.ng {
                let gt = &st.gt[i * nw..(i + 1) * nw];
                let gr = wk.grow[i];
                let g = gr.dot(gt, &wk.w);
                let row = &mut wk.rows[i];
                row.gw = g;
                let d = row.ll - row.lu;
                if d != 0.0 {
                    gr.axpy(-d, gt, &mut wk.r0);
                    r.dual_scale = r.dual_scale.max(d.abs() * gr.max);
                }
                let soft = soft_on && st.soft[i];
                let s = if soft { row.s } else { 0.0 };
                if has(st.lg[i]) {
                    row.rpl = g - st.lg[i] + s - row.tl;
                    r.ineq = r.ineq.max(row.rpl.abs());
                    comp += row.ll * row.tl;
                    r.lambda_max = r.lambda_max.max(row.ll);
                } else {
                    row.rpl = 0.0;
                }
                if has(st.ug[i]) {
                    row.rpu = st.ug[i] - g + s - row.tu;
                    r.ineq = r.ineq.max(row.rpu.abs());
                    comp += row.lu * row.tu;
                    r.lambda_max = r.lambda_max.max(row.lu);
                } else {
                    row.rpu = 0.0;
                }
                if soft {
                    row.rs = st.rho[i] + st.wq[i] * s - row.ll - row.lu - row.ls;
                    r.stat = r.stat.max(row.rs.abs());
                    comp += row.ls * s;
                } else {
                    row.rs = 0.0;
                }
            }
            // Stationarity with the dynamics multipliers:
            // r_w = r0 + BA' pi_k - [0; pi_{k-1}].
            let prev = if k > 0 { &head[k - 1].pi[..] } else { &[][..] };
            let fixed = if middle(st) {
                fixed_shape!(nu, nx, dynamics_residual::<F>(st, wk, prev))
            } else {
                None
            };
            if let Some((m, scale)) = fixed {
                r.stat = r.stat.max(m);
                r.dual_scale = r.dual_scale.max(scale);
            } else {
                let bt = &mut wk.tmp[..nw];
                kernels::gemv_t(&st.ba, nx1, nw, &wk.pi, 0.0, bt);
                let mut m = 0.0f64;
                for (j, (&r0, &t)) in wk.r0.iter().zip(bt.iter()).enumerate() {
                    r.dual_scale = r.dual_scale.max(t.abs());
                    let mut v = r0 + t;
                    if j >= nu && k > 0 {
                        let t = prev[j - nu];
                        r.dual_scale = r.dual_scale.max(t.abs());
                        v -= t;
                    }
                    m = m.max(v.abs());
                }
                r.stat = r.stat.max(m);
                // Dynamics: rdyn = BA w + b - x_{k+1}; the last term once
                // the next stage has taken its step.
                if nx1 > 0 {
                    kernels::copy(&mut wk.rdyn, &st.b);
                    kernels::gemv_n(&st.ba, nx1, nw, &wk.w, 1.0, &mut wk.rdyn);
                }
            }
            if k > 0 {
                let prev = &mut head[k - 1];
                for (rd, x) in prev.rdyn.iter_mut().zip(&wk.w[nu..nu + nx]) {
                    *rd -= x;
                    r.eq = r.eq.max(rd.abs());
                }
            }
        }
        r.gap = comp;
        r.mu = if self.ncomp > 0 {
            comp / self.ncomp as f64
        } else {
            0.0
        };
        r
    }

    /// Backward Riccati factorisation of the Newton matrix, with the
    /// barrier weights `z` (and the soft elimination weights) from the
    /// current duals, fused with the predictor
    /// `solve_lq(Rhs::Newton(None), true)`: stage `k` is factorised, then
    /// its backward solve step taken, before stage `k - 1` (one pass over
    /// the stages fewer). Returns the largest `z` and the predictor's step
    /// bound.
    pub(super) fn factorize_and_predict(&mut self) -> std::result::Result<(f64, f64), ()> {
        crate::qp::arch().dispatch(FactorPass(self))
    }

    #[inline(always)]
    fn factorize_and_predict_k<const F: bool>(&mut self) -> std::result::Result<(f64, f64), ()> {
        let n = self.work.len();
        let soft_on = self.soft_on;
        let mut zmax = 0.0f64;
        for k in (0..n).rev() {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let (st, nst) = (&self.ocp.stages[k], self.ocp.stages.get(k + 1));
            let (wk, next) = (&mut head[k], tail.first());
            zmax = zmax.max(stage_weights(st, wk, soft_on));
            let fixed = match next {
                Some(next) if middle(st) => fixed_shape!(st.nu, st.nx, factor::<F>(st, wk, next)),
                _ => None,
            };
            match fixed {
                Some(true) => {}
                Some(false) => return Err(()),
                None => factor_stage(st, nst, wk, next, &mut self.tt)?,
            }
            backward_any::<F>(st, nst, wk, next, soft_on, Rhs::Newton(None));
        }
        Ok((zmax, self.forward_k::<F>(true)))
    }

    /// Solves the LQ problem with the stored factorisation; writes `dw` and
    /// the new dynamics multipliers `pin`. With `rhs` of
    /// [`Rhs::Newton`] the linear terms `ell` of each stage are formed on the
    /// way (predictor or corrector), with [`Rhs::Keep`] those in `ell` are
    /// used. With `recover` the slack and multiplier steps follow stage by
    /// stage on the forward pass and the largest step in `(0, 1]` that keeps
    /// them non-negative is returned (else 1).
    pub(super) fn solve_lq(&mut self, rhs: Rhs, recover: bool) -> f64 {
        crate::qp::arch().dispatch(SolvePass(self, rhs, recover))
    }

    #[inline(always)]
    fn solve_lq_k<const F: bool>(&mut self, rhs: Rhs, recover: bool) -> f64 {
        let n = self.work.len();
        let soft_on = self.soft_on;
        for k in (0..n).rev() {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let (st, nst) = (&self.ocp.stages[k], self.ocp.stages.get(k + 1));
            backward_any::<F>(st, nst, &mut head[k], tail.first(), soft_on, rhs);
        }
        self.forward_k::<F>(recover)
    }

    /// The forward pass of [`RiccatiIpm::solve_lq`]: u = -Luu'^{-1} (Lxu' x
    /// + v_u); x_{k+1} = BA w + rdyn; pi_k = P_{k+1} x_{k+1} + p_{k+1}.
    #[inline(always)]
    fn forward_k<const F: bool>(&mut self, recover: bool) -> f64 {
        let n = self.work.len();
        let soft_on = self.soft_on;
        let mut alpha = 1.0f64;
        for k in 0..n {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let st = &self.ocp.stages[k];
            let nst = self.ocp.stages.get(k + 1);
            let wk = &mut head[k];
            let fixed = match (tail.first_mut(), nst) {
                (Some(next), Some(nst)) if middle(st) => {
                    fixed_shape!(st.nu, st.nx, forward::<F>(st, wk, next, nst.nu))
                }
                _ => None,
            };
            if fixed.is_none() {
                forward_stage(st, nst, wk, tail.first_mut());
            }
            if recover {
                alpha = alpha.min(stage_recover(st, wk, soft_on));
            }
        }
        alpha
    }

    /// One step of iterative refinement of the last [`RiccatiIpm::solve_lq`]:
    /// the residual of the LQ optimality conditions
    /// (`H~ dw + ell + BA' pi - [0; pi_prev]`, `BA dw + rdyn - dx_next`) is
    /// solved for with the same factorisation and added. Near the end of a
    /// solve the barrier weights reach 1e10 and more and the Cholesky
    /// factors lose digits in proportion; one refinement restores them.
    pub(super) fn refine(&mut self) {
        let n = self.work.len();
        // Residuals into ell / rdyn (originals saved).
        for k in 0..n {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let st = &self.ocp.stages[k];
            let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
            let (before, cur) = head.split_at_mut(k);
            let wk = &mut cur[0];
            kernels::copy(&mut wk.dw0, &wk.dw);
            kernels::copy(&mut wk.pin0, &wk.pin);
            kernels::copy(&mut wk.rdyn0, &wk.rdyn);
            kernels::copy(&mut wk.ell0, &wk.ell);
            // rho_w = H dw + G' Z G dw + ell + BA' pin - [0; pin_prev]
            let rho = &mut wk.ell;
            kernels::gemv_n(&st.hess, nw, nw, &wk.dw, 1.0, rho);
            for i in 0..st.ng {
                let z = wk.rows[i].z;
                if z != 0.0 {
                    let g = &st.gt[i * nw..(i + 1) * nw];
                    let gr = wk.grow[i];
                    gr.axpy(z * gr.dot(g, &wk.dw), g, rho);
                }
            }
            if nx1 > 0 {
                kernels::gemv_t(&st.ba, nx1, nw, &wk.pin, 1.0, rho);
                // rho_x = BA dw + rdyn - dx_next
                let next = &tail[0];
                let nu1 = self.ocp.stages[k + 1].nu;
                kernels::gemv_n(&st.ba, nx1, nw, &wk.dw, 1.0, &mut wk.rdyn);
                for j in 0..nx1 {
                    wk.rdyn[j] -= next.dw[nu1 + j];
                }
            }
            if k > 0 {
                let prev = &before[k - 1];
                for j in 0..st.nx {
                    wk.ell[nu + j] -= prev.pin0[j];
                }
            }
        }
        self.solve_lq(Rhs::Keep, false);
        for wk in self.work.iter_mut() {
            for (d, d0) in wk.dw.iter_mut().zip(&wk.dw0) {
                *d += d0;
            }
            for (p, p0) in wk.pin.iter_mut().zip(&wk.pin0) {
                *p += p0;
            }
            kernels::copy(&mut wk.rdyn, &wk.rdyn0);
            kernels::copy(&mut wk.ell, &wk.ell0);
        }
    }
}

/// A middle stage: states on both sides, as many as the next stage has
/// (the shapes of [`fixed`] need `BA` to be `nx x nw`).
#[inline(always)]
fn middle(st: &OcpStage) -> bool {
    st.nx1 > 0 && st.nx1 == st.nx
}

/// The barrier weights `z` of a stage's rows (and the soft elimination
/// weights) from the current duals; returns the largest.
#[inline(always)]
pub(super) fn stage_weights(st: &OcpStage, wk: &mut Work, soft_on: bool) -> f64 {
    let mut zmax = 0.0f64;
    for i in 0..st.ng {
        let row = &mut wk.rows[i];
        row.itl = if has(st.lg[i]) { 1.0 / row.tl } else { 0.0 };
        row.itu = if has(st.ug[i]) { 1.0 / row.tu } else { 0.0 };
        let (zl, zu) = (row.ll * row.itl, row.lu * row.itu);
        let z = if soft_on && st.soft[i] {
            row.is = 1.0 / row.s;
            let iws = 1.0 / (st.wq[i] + zl + zu + row.ls * row.is);
            row.iws = iws;
            zl + zu - (zl - zu) * (zl - zu) * iws
        } else {
            zl + zu
        };
        row.z = z;
        zmax = zmax.max(z);
    }
    zmax
}

/// One stage of [`RiccatiIpm::factorize_and_predict`]'s factorisation
/// (any shape; the barrier weights already in the rows): the Cholesky
/// factor of `H~_k + (L' BA)' (L' BA)` (`L` from the next stage, already
/// factorised), and `P_k` into `pxx`.
#[inline(never)]
pub(super) fn factor_stage(
    st: &OcpStage,
    nst: Option<&OcpStage>,
    wk: &mut Work,
    next: Option<&Work>,
    tt: &mut [f64],
) -> std::result::Result<(), ()> {
    let (nu, nx, nw, nx1) = (st.nu, st.nx, st.nw(), st.nx1);
    wk.fac.copy_from_slice(&st.hess);
    for i in 0..st.ng {
        let z = wk.rows[i].z;
        if z == 0.0 {
            continue;
        }
        let gr = wk.grow[i];
        if gr.idx != usize::MAX {
            wk.fac[gr.idx * (nw + 1)] += z * gr.val * gr.val;
            continue;
        }
        let g = &st.gt[i * nw..(i + 1) * nw];
        for (b, fcol) in wk.fac.chunks_exact_mut(nw).enumerate() {
            let zb = z * g[b];
            kernels::axpy(zb, &g[b..], &mut fcol[b..]);
        }
    }
    if let (true, Some(next), Some(nst)) = (nx1 > 0, next, nst) {
        let nw1 = nst.nw();
        let tt = &mut tt[..nx1 * nw];
        kernels::lt_times(&next.fac, nw1, nst.nu, nx1, &st.ba, nw, tt);
        kernels::syrk_lower_add(tt, nx1, nw, &mut wk.fac);
    }
    match kernels::chol_lower(&mut wk.fac, nw, nu) {
        Chol::Ok => {}
        Chol::NotPositive => return Err(()),
    }
    // P_k = L L' (L the state block of the factor) for the previous stage's
    // fixed-shape operations: column j is sum_{c <= j} L[j, c] L[c.., c]
    // (the strict upper triangle of `fac` is not read).
    wk.pxx.fill(0.0);
    for j in 0..nx {
        for c in 0..=j {
            let lc = &wk.fac[(nu + c) * nw + nu..(nu + c + 1) * nw];
            let s = lc[j];
            kernels::axpy(s, &lc[c..], &mut wk.pxx[j * nx + c..(j + 1) * nx]);
        }
    }
    Ok(())
}

/// [`backward_stage`] with the linear terms of a Newton right-hand side
/// formed first, on a stage of a [`fixed`] shape when it is one.
#[inline(always)]
fn backward_any<const F: bool>(
    st: &OcpStage,
    nst: Option<&OcpStage>,
    wk: &mut Work,
    next: Option<&Work>,
    soft_on: bool,
    rhs: Rhs,
) {
    match rhs {
        Rhs::Newton(corrector) => stage_linear_terms(st, wk, soft_on, corrector, true),
        Rhs::Centring(smu) => stage_linear_terms(st, wk, soft_on, Some(smu), false),
        Rhs::Keep => {}
    }
    let fixed = match next {
        Some(next) if middle(st) => fixed_shape!(st.nu, st.nx, backward::<F>(st, wk, next)),
        _ => None,
    };
    if fixed.is_none() {
        backward_stage(st, nst, wk, next);
    }
}

/// One stage of the backward pass of [`RiccatiIpm::solve_lq`] (any shape):
/// `v_u = Luu^{-1} m_u`, `p_k = m_x - Lxu v_u` with
/// `m = ell + BA' (P_{k+1} rdyn + p_{k+1})`.
#[inline(never)]
pub(super) fn backward_stage(
    st: &OcpStage,
    nst: Option<&OcpStage>,
    wk: &mut Work,
    next: Option<&Work>,
) {
    let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
    // m into dw (as scratch).
    kernels::copy(&mut wk.dw, &wk.ell);
    if let (true, Some(next), Some(nst)) = (nx1 > 0, next, nst) {
        let (nu1, nw1) = (nst.nu, nst.nw());
        // tmp = L' rdyn; pb = L tmp + p
        let t1 = &mut wk.tmp[..nx1];
        kernels::lt_vec(&next.fac, nw1, nu1, nx1, &wk.rdyn, t1);
        kernels::copy(&mut wk.pin, &next.p);
        kernels::l_vec_add(&next.fac, nw1, nu1, nx1, t1, &mut wk.pin);
        kernels::gemv_t(&st.ba, nx1, nw, &wk.pin, 1.0, &mut wk.dw);
    }
    kernels::trsv_lower(&wk.fac, nw, nu, &mut wk.dw);
    kernels::copy(&mut wk.vu, &wk.dw[..nu]);
    kernels::copy(&mut wk.p, &wk.dw[nu..]);
    kernels::gemv_n_sub_ld(&wk.fac, nw, nu, nw - nu, nu, &wk.vu, &mut wk.p);
}

/// One stage of the forward pass (any shape): the input step, the next
/// stage's state step and the dynamics multipliers.
#[inline(never)]
pub(super) fn forward_stage(
    st: &OcpStage,
    nst: Option<&OcpStage>,
    wk: &mut Work,
    next: Option<&mut Work>,
) {
    let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
    let (du, dx) = wk.dw.split_at_mut(nu);
    kernels::neg_gemv_t_add_ld(&wk.fac, nw, nu, nw - nu, &wk.vu, dx, du);
    kernels::trsv_lower_t(&wk.fac, nw, nu, &mut wk.dw);
    if let (true, Some(next), Some(nst)) = (nx1 > 0, next, nst) {
        let (nu1, nw1) = (nst.nu, nst.nw());
        let x1 = &mut next.dw[nu1..nu1 + nx1];
        kernels::copy(x1, &wk.rdyn);
        kernels::gemv_n(&st.ba, nx1, nw, &wk.dw, 1.0, x1);
        let t1 = &mut wk.tmp[..nx1];
        kernels::lt_vec(&next.fac, nw1, nu1, nx1, x1, t1);
        kernels::copy(&mut wk.pin, &next.p);
        kernels::l_vec_add(&next.fac, nw1, nu1, nx1, t1, &mut wk.pin);
    }
}

/// The passes over the stages, each compiled for the baseline target
/// (`F = false`: separate multiply and add) and for the vector targets
/// with hardware FMA (`F = true`), and dispatched once per pass on the
/// machine's features: a dispatch per pass, not per kernel (a dispatch per
/// kernel cost more than it saved; one per solve multiplied the compile
/// time by the inlined generic kernels).
struct FactorPass<'a>(&'a mut RiccatiIpm);

impl pulp::WithSimd for FactorPass<'_> {
    type Output = std::result::Result<(f64, f64), ()>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Self::Output {
        if S::IS_SCALAR {
            self.0.factorize_and_predict_k::<false>()
        } else {
            self.0.factorize_and_predict_k::<true>()
        }
    }
}

struct SolvePass<'a>(&'a mut RiccatiIpm, Rhs, bool);

impl pulp::WithSimd for SolvePass<'_> {
    type Output = f64;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> f64 {
        if S::IS_SCALAR {
            self.0.solve_lq_k::<false>(self.1, self.2)
        } else {
            self.0.solve_lq_k::<true>(self.1, self.2)
        }
    }
}

struct ResidualsPass<'a>(&'a mut RiccatiIpm, Option<f64>);

impl pulp::WithSimd for ResidualsPass<'_> {
    type Output = Residuals;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> Residuals {
        if S::IS_SCALAR {
            self.0.residuals_k::<false>(self.1)
        } else {
            self.0.residuals_k::<true>(self.1)
        }
    }
}
