//! The Newton system of the interior point - starting duals, residuals, barrier weights, the Riccati factorisation and solve, refinement.

use super::*;

impl RiccatiIpm {
    pub(super) fn is_soft(&self, k: usize, i: usize) -> bool {
        self.soft_on && self.ocp.stages[k].soft[i]
    }

    /// Slacks and multipliers from the current primal (cold dual start).
    pub(super) fn init_duals(&mut self) {
        let t0 = self.settings.init;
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
                let g = kernels::dot(&st.gt[i * nw..(i + 1) * nw], &wk.w);
                wk.rows[i].gw = g;
                let soft = soft_on && st.soft[i];
                let s = if soft {
                    let mut viol = 0.0f64;
                    if has(st.lg[i]) {
                        viol = viol.max(st.lg[i] - g);
                    }
                    if has(st.ug[i]) {
                        viol = viol.max(g - st.ug[i]);
                    }
                    ncomp += 1;
                    viol + t0
                } else {
                    0.0
                };
                wk.rows[i].s = s;
                wk.rows[i].ls = if soft { t0 / s } else { 0.0 };
                if has(st.lg[i]) {
                    wk.rows[i].tl = (g - st.lg[i] + s).max(t0);
                    wk.rows[i].ll = t0 / wk.rows[i].tl;
                    ncomp += 1;
                } else {
                    wk.rows[i].tl = 1.0;
                    wk.rows[i].ll = 0.0;
                }
                if has(st.ug[i]) {
                    wk.rows[i].tu = (st.ug[i] - g + s).max(t0);
                    wk.rows[i].lu = t0 / wk.rows[i].tu;
                    ncomp += 1;
                } else {
                    wk.rows[i].tu = 1.0;
                    wk.rows[i].lu = 0.0;
                }
            }
        }
        self.ncomp = ncomp;
    }

    /// Residuals of the current iterate; fills `r0`, `rdyn`, `rpl`, `rpu`, `rs`.
    pub(super) fn residuals(&mut self) -> Residuals {
        let n = self.work.len();
        let mut r = Residuals::default();
        let mut comp = 0.0;
        for k in 0..n {
            let soft_on = self.soft_on;
            let (head, tail) = self.work.split_at_mut(k);
            let st = &self.ocp.stages[k];
            let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
            let wk = &mut tail[0];
            // r0 = H w + h - G' (ll - lu)
            wk.r0.copy_from_slice(&st.lin);
            kernels::gemv_n(&st.hess, nw, nw, &wk.w, 1.0, &mut wk.r0);
            // w'(H w + h) + w'h = 2 (1/2 w'Hw + h'w)
            r.obj += 0.5 * (kernels::dot(&wk.w, &wk.r0) + kernels::dot(&wk.w, &st.lin));
            for (j, v) in wk.r0.iter().enumerate() {
                r.dual_scale = r.dual_scale.max(v.abs()).max(st.lin[j].abs());
            }
            for i in 0..st.ng {
                let g = kernels::dot(&st.gt[i * nw..(i + 1) * nw], &wk.w);
                wk.rows[i].gw = g;
                let d = wk.rows[i].ll - wk.rows[i].lu;
                if d != 0.0 {
                    kernels::axpy(-d, &st.gt[i * nw..(i + 1) * nw], &mut wk.r0);
                    let gmax = st.gt[i * nw..(i + 1) * nw]
                        .iter()
                        .fold(0.0f64, |a, v| a.max(v.abs()));
                    r.dual_scale = r.dual_scale.max(d.abs() * gmax);
                }
                let soft = soft_on && st.soft[i];
                let s = if soft { wk.rows[i].s } else { 0.0 };
                if has(st.lg[i]) {
                    wk.rows[i].rpl = g - st.lg[i] + s - wk.rows[i].tl;
                    r.ineq = r.ineq.max(wk.rows[i].rpl.abs());
                    comp += wk.rows[i].ll * wk.rows[i].tl;
                    r.lambda_max = r.lambda_max.max(wk.rows[i].ll);
                } else {
                    wk.rows[i].rpl = 0.0;
                }
                if has(st.ug[i]) {
                    wk.rows[i].rpu = st.ug[i] - g + s - wk.rows[i].tu;
                    r.ineq = r.ineq.max(wk.rows[i].rpu.abs());
                    comp += wk.rows[i].lu * wk.rows[i].tu;
                    r.lambda_max = r.lambda_max.max(wk.rows[i].lu);
                } else {
                    wk.rows[i].rpu = 0.0;
                }
                if soft {
                    wk.rows[i].rs =
                        st.rho[i] + st.wq[i] * s - wk.rows[i].ll - wk.rows[i].lu - wk.rows[i].ls;
                    r.stat = r.stat.max(wk.rows[i].rs.abs());
                    comp += wk.rows[i].ls * s;
                } else {
                    wk.rows[i].rs = 0.0;
                }
            }
            // Stationarity with the dynamics multipliers:
            // r_w = r0 + BA' pi_k - [0; pi_{k-1}].
            let mut m = 0.0f64;
            for j in 0..nw {
                let mut v = wk.r0[j];
                if nx1 > 0 {
                    let t = kernels::dot(&st.ba[j * nx1..(j + 1) * nx1], &wk.pi);
                    r.dual_scale = r.dual_scale.max(t.abs());
                    v += t;
                }
                if j >= nu && k > 0 {
                    let t = head[k - 1].pi[j - nu];
                    r.dual_scale = r.dual_scale.max(t.abs());
                    v -= t;
                }
                m = m.max(v.abs());
            }
            r.stat = r.stat.max(m);
            // Dynamics: rdyn = BA w + b - x_{k+1}.
            if nx1 > 0 {
                wk.rdyn.copy_from_slice(&st.b);
                kernels::gemv_n(&st.ba, nx1, nw, &wk.w, 1.0, &mut wk.rdyn);
            }
        }
        for k in 0..n.saturating_sub(1) {
            let nu1 = self.ocp.stages[k + 1].nu;
            let nx1 = self.ocp.stages[k].nx1;
            let (a, b) = self.work.split_at_mut(k + 1);
            for j in 0..nx1 {
                a[k].rdyn[j] -= b[0].w[nu1 + j];
                r.eq = r.eq.max(a[k].rdyn[j].abs());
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

    /// `z` (and the soft elimination weights) from the current duals;
    /// returns the largest `z`.
    pub(super) fn barrier_weights(&mut self) -> f64 {
        let mut zmax = 0.0f64;
        for k in 0..self.work.len() {
            let soft_on = self.soft_on;
            let st = &self.ocp.stages[k];
            let wk = &mut self.work[k];
            for i in 0..st.ng {
                let zl = if has(st.lg[i]) {
                    wk.rows[i].ll / wk.rows[i].tl
                } else {
                    0.0
                };
                let zu = if has(st.ug[i]) {
                    wk.rows[i].lu / wk.rows[i].tu
                } else {
                    0.0
                };
                if soft_on && st.soft[i] {
                    let ws = st.wq[i] + zl + zu + wk.rows[i].ls / wk.rows[i].s;
                    wk.rows[i].wsoft = ws;
                    wk.rows[i].z = zl + zu - (zl - zu) * (zl - zu) / ws;
                } else {
                    wk.rows[i].z = zl + zu;
                }
                zmax = zmax.max(wk.rows[i].z);
            }
        }
        zmax
    }

    /// Backward Riccati factorisation of the Newton matrix.
    pub(super) fn factorize(&mut self) -> std::result::Result<(), ()> {
        let n = self.work.len();
        for k in (0..n).rev() {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let st = &self.ocp.stages[k];
            let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
            let wk = &mut head[k];
            wk.fac.copy_from_slice(&st.hess);
            for i in 0..st.ng {
                let z = wk.rows[i].z;
                if z == 0.0 {
                    continue;
                }
                let g = &st.gt[i * nw..(i + 1) * nw];
                for b in 0..nw {
                    let zb = z * g[b];
                    if zb == 0.0 {
                        continue;
                    }
                    for (a, ga) in g.iter().enumerate().skip(b) {
                        wk.fac[a + b * nw] += zb * ga;
                    }
                }
            }
            if nx1 > 0 {
                let next = &tail[0];
                let nst = &self.ocp.stages[k + 1];
                let nw1 = nst.nw();
                let tt = &mut self.tt[..nx1 * nw];
                kernels::lt_times(&next.fac, nw1, nst.nu, nx1, &st.ba, nw, tt);
                kernels::syrk_lower_add(tt, nx1, nw, &mut wk.fac);
            }
            match kernels::chol_lower(&mut wk.fac, nw, nu) {
                Chol::Ok => {}
                Chol::NotPositive => return Err(()),
            }
        }
        Ok(())
    }

    /// Solves the LQ problem with the stored factorisation and linear terms
    /// `ell`; writes `dw` and the new dynamics multipliers `pin`.
    pub(super) fn solve_lq(&mut self) {
        let n = self.work.len();
        // Backward: v_u = Luu^{-1} m_u, p_k = m_x - Lxu v_u with
        // m = ell + BA' (P_{k+1} rdyn + p_{k+1}).
        for k in (0..n).rev() {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let st = &self.ocp.stages[k];
            let (nu, nx, nw, nx1) = (st.nu, st.nx, st.nw(), st.nx1);
            let wk = &mut head[k];
            // m into dw (as scratch).
            wk.dw.copy_from_slice(&wk.ell);
            if nx1 > 0 {
                let next = &tail[0];
                let nst = &self.ocp.stages[k + 1];
                let (nu1, nw1) = (nst.nu, nst.nw());
                // tmp = L' rdyn; pb = L tmp + p
                let t1 = &mut wk.tmp[..nx1];
                kernels::lt_vec(&next.fac, nw1, nu1, nx1, &wk.rdyn, t1);
                wk.pin.copy_from_slice(&next.p);
                kernels::l_vec_add(&next.fac, nw1, nu1, nx1, t1, &mut wk.pin);
                kernels::gemv_t(&st.ba, nx1, nw, &wk.pin, 1.0, &mut wk.dw);
            }
            kernels::trsv_lower(&wk.fac, nw, nu, &mut wk.dw);
            wk.vu.copy_from_slice(&wk.dw[..nu]);
            for j in 0..nx {
                let row = nu + j;
                let mut v = wk.dw[row];
                for c in 0..nu {
                    v -= wk.fac[row + c * nw] * wk.vu[c];
                }
                wk.p[j] = v;
            }
        }
        // Forward: u = -Luu'^{-1} (Lxu' x + v_u); x_{k+1} = BA w + rdyn;
        // pi_k = P_{k+1} x_{k+1} + p_{k+1}.
        for k in 0..n {
            let (head, tail) = self.work.split_at_mut(k + 1);
            let st = &self.ocp.stages[k];
            let (nu, nx, nw, nx1) = (st.nu, st.nx, st.nw(), st.nx1);
            let wk = &mut head[k];
            for c in 0..nu {
                let mut v = wk.vu[c];
                for j in 0..nx {
                    v += wk.fac[(nu + j) + c * nw] * wk.dw[nu + j];
                }
                wk.dw[c] = -v;
            }
            kernels::trsv_lower_t(&wk.fac, nw, nu, &mut wk.dw);
            if nx1 > 0 {
                let next = &mut tail[0];
                let nst = &self.ocp.stages[k + 1];
                let (nu1, nw1) = (nst.nu, nst.nw());
                let x1 = &mut next.dw[nu1..nu1 + nx1];
                x1.copy_from_slice(&wk.rdyn);
                kernels::gemv_n(&st.ba, nx1, nw, &wk.dw, 1.0, x1);
                let t1 = &mut wk.tmp[..nx1];
                kernels::lt_vec(&next.fac, nw1, nu1, nx1, x1, t1);
                wk.pin.copy_from_slice(&next.p);
                kernels::l_vec_add(&next.fac, nw1, nu1, nx1, t1, &mut wk.pin);
            }
        }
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
            wk.dw0.copy_from_slice(&wk.dw);
            wk.pin0.copy_from_slice(&wk.pin);
            wk.rdyn0.copy_from_slice(&wk.rdyn);
            wk.ell0.copy_from_slice(&wk.ell);
            // rho_w = H dw + G' Z G dw + ell + BA' pin - [0; pin_prev]
            let rho = &mut wk.ell;
            kernels::gemv_n(&st.hess, nw, nw, &wk.dw, 1.0, rho);
            for i in 0..st.ng {
                let z = wk.rows[i].z;
                if z != 0.0 {
                    let g = &st.gt[i * nw..(i + 1) * nw];
                    let zg = z * kernels::dot(g, &wk.dw);
                    kernels::axpy(zg, g, rho);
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
        self.solve_lq();
        for wk in self.work.iter_mut() {
            for (d, d0) in wk.dw.iter_mut().zip(&wk.dw0) {
                *d += d0;
            }
            for (p, p0) in wk.pin.iter_mut().zip(&wk.pin0) {
                *p += p0;
            }
            wk.rdyn.copy_from_slice(&wk.rdyn0);
            wk.ell.copy_from_slice(&wk.ell0);
        }
    }
}
