//! Primal-dual interior-point method on an [`Ocp`] with a Riccati recursion
//! for the Newton step (in the manner of HPIPM, Frison and Diehl 2020).
//!
//! Each row `lg <= g = G w <= ug` has slacks `tl = g - lg + s`, `tu = ug - g + s`
//! (`s` only on soft rows in soft mode, itself `>= 0`) and multipliers
//! `ll, lu (, ls) >= 0`. Eliminating slacks and multipliers row by row from the
//! Newton system leaves an equality-constrained LQ problem with Hessian
//! `H + G' Z G`, `Z = zl + zu` (`z = lambda / t`; soft rows
//! `Z = zl + zu - (zl - zu)^2 / (q + zl + zu + zs)`), solved by the Riccati
//! recursion in Cholesky form: at stage `k`
//! `M = H~_k + (L' BA)' (L' BA)` with `L L' = P_{k+1}`, and the Cholesky
//! factor of `M` holds both the input block (the feedback) and, in its
//! state block, the factor of `P_k`. One factorisation per iteration, two
//! solves (Mehrotra predictor and corrector): `O(N (nx + nu)^3)` work.

use super::kernels::{self, Chol};
use super::ocp::Ocp;
use crate::error::{MpcError, Result};
use crate::qp::QpStatus;

/// Settings of the Riccati interior-point solver.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct RiccatiSettings {
    /// Tolerance on the scaled stationarity, equality and inequality
    /// residuals and on the complementarity `mu`. Default `1e-9`.
    pub tol: f64,
    /// Iteration cap. Default `100`.
    pub max_iter: usize,
    /// Fraction of the step to the boundary (`tau`). Default `0.995`.
    pub step_fraction: f64,
    /// Slacks start at least this far from their bound; multipliers start at
    /// `init / slack` (so `mu = init` at the start). Default `1.0`.
    pub init: f64,
}

impl Default for RiccatiSettings {
    fn default() -> Self {
        RiccatiSettings {
            tol: 1e-9,
            max_iter: 100,
            step_fraction: 0.995,
            init: 1.0,
        }
    }
}

impl RiccatiSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if !(self.tol > 0.0 && self.tol < 1.0) {
            return Err(MpcError::setting(
                "tol",
                format!("must be in (0, 1), got {}", self.tol),
            ));
        }
        if self.max_iter == 0 || self.max_iter > 10_000 {
            return Err(MpcError::setting(
                "max_iter",
                format!("must be in 1..=10000, got {}", self.max_iter),
            ));
        }
        if !(self.step_fraction > 0.5 && self.step_fraction < 1.0) {
            return Err(MpcError::setting(
                "step_fraction",
                format!("must be in (0.5, 1), got {}", self.step_fraction),
            ));
        }
        if !(self.init.is_finite() && self.init > 0.0) {
            return Err(MpcError::setting(
                "init",
                format!("must be finite and > 0, got {}", self.init),
            ));
        }
        Ok(())
    }
}

/// Result of one interior-point solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RiccatiInfo {
    /// Outcome.
    pub status: QpStatus,
    /// Interior-point iterations.
    pub iterations: usize,
    /// Objective at the returned point (including slack penalties).
    pub objective: f64,
    /// Largest scaled residual at the returned point (stationarity,
    /// equality, inequality, complementarity).
    pub residual: f64,
}

/// Slacks, multipliers, their steps and the per-row terms of one row
/// (kept together: one allocation per stage, and a row's data in one line).
#[derive(Debug, Clone, Copy, Default)]
struct Row {
    ll: f64,
    lu: f64,
    tl: f64,
    tu: f64,
    s: f64,
    ls: f64,
    dll: f64,
    dlu: f64,
    dtl: f64,
    dtu: f64,
    ds: f64,
    dls: f64,
    z: f64,
    wsoft: f64,
    c: f64,
    gw: f64,
    rpl: f64,
    rpu: f64,
    rs: f64,
    rcl: f64,
    rcu: f64,
    rcs: f64,
}

#[derive(Debug, Clone)]
struct Work {
    rows: Vec<Row>,
    w: Vec<f64>,
    dw: Vec<f64>,
    pi: Vec<f64>,
    pin: Vec<f64>,
    fac: Vec<f64>,
    ell: Vec<f64>,
    r0: Vec<f64>,
    vu: Vec<f64>,
    p: Vec<f64>,
    rdyn: Vec<f64>,
    tmp: Vec<f64>,
    dw0: Vec<f64>,
    w_start: Vec<f64>,
    pin0: Vec<f64>,
    rdyn0: Vec<f64>,
    ell0: Vec<f64>,
}

impl Work {
    fn new(nu: usize, nx: usize, nx1: usize, ng: usize) -> Self {
        let nw = nu + nx;
        let v = |n: usize| vec![0.0; n];
        Work {
            rows: vec![Row::default(); ng],
            w: v(nw),
            dw: v(nw),
            pi: v(nx1),
            pin: v(nx1),
            fac: v(nw * nw),
            ell: v(nw),
            r0: v(nw),
            vu: v(nu),
            p: v(nx),
            rdyn: v(nx1),
            tmp: v(nx1.max(nw)),
            dw0: v(nw),
            w_start: v(nw),
            pin0: v(nx1),
            rdyn0: v(nx1),
            ell0: v(nw),
        }
    }
}

/// Residual norms of the current iterate.
#[derive(Debug, Clone, Copy, Default)]
struct Residuals {
    stat: f64,
    eq: f64,
    ineq: f64,
    mu: f64,
    /// Duality gap `sum lambda t`.
    gap: f64,
    /// Objective of the current primal (without slack penalties).
    obj: f64,
    lambda_max: f64,
    /// Size of the terms of the stationarity residual (its scale).
    dual_scale: f64,
}

/// The interior-point solver with its workspace (allocated once).
#[derive(Debug, Clone)]
pub(crate) struct RiccatiIpm {
    pub ocp: Ocp,
    work: Vec<Work>,
    settings: RiccatiSettings,
    /// Soft rows are relaxed (slacks active) when true.
    pub soft_on: bool,
    /// Scratch `L' BA` of the factorisation (shared by the stages: a
    /// smaller working set per stage, which matters once hundreds of
    /// stages no longer fit in cache).
    tt: Vec<f64>,
    ncomp: usize,
}

#[inline]
fn has(v: f64) -> bool {
    v.is_finite()
}

impl RiccatiIpm {
    pub fn new(ocp: Ocp, settings: RiccatiSettings) -> Result<Self> {
        settings.validate()?;
        let work = ocp
            .stages
            .iter()
            .map(|s| Work::new(s.nu, s.nx, s.nx1, s.ng))
            .collect();
        let tt_len = ocp.stages.iter().map(|s| s.nx1 * s.nw()).max().unwrap_or(0);
        Ok(RiccatiIpm {
            ocp,
            work,
            settings,
            soft_on: false,
            tt: vec![0.0; tt_len],
            ncomp: 0,
        })
    }

    /// The primal of stage `k` (`[u_k; x_k]`).
    pub fn w(&self, k: usize) -> &[f64] {
        &self.work[k].w
    }

    /// The primal of stage `k`, to write a warm start into.
    pub fn w_mut(&mut self, k: usize) -> &mut [f64] {
        &mut self.work[k].w
    }

    /// The slack of soft row `i` of stage `k` (0 outside soft mode).
    pub fn slack(&self, k: usize, i: usize) -> f64 {
        if self.soft_on && self.ocp.stages[k].soft[i] {
            self.work[k].rows[i].s
        } else {
            0.0
        }
    }

    /// Multipliers of the rows of stage `k`: `lu - ll` (positive at an
    /// active upper side).
    pub fn row_multiplier(&self, k: usize, i: usize) -> f64 {
        self.work[k].rows[i].lu - self.work[k].rows[i].ll
    }

    /// The multipliers of the dynamics from stage `k` to `k + 1`.
    pub fn pi(&self, k: usize) -> &[f64] {
        &self.work[k].pi
    }

    /// The primals of stages `k < j`: `(&mut w_k, &w_j)`.
    pub fn w_pair(&mut self, k: usize, j: usize) -> (&mut [f64], &[f64]) {
        let (a, b) = self.work.split_at_mut(j);
        (&mut a[k].w, &b[0].w)
    }

    /// Remembers the current primal as the start of a later solve.
    pub fn save_start(&mut self) {
        for wk in self.work.iter_mut() {
            wk.w_start.copy_from_slice(&wk.w);
        }
    }

    /// Restores the primal saved by [`RiccatiIpm::save_start`].
    pub fn restore_start(&mut self) {
        for wk in self.work.iter_mut() {
            wk.w.copy_from_slice(&wk.w_start);
        }
    }

    /// Makes the states consistent with the inputs of the current primal:
    /// `x_{k+1} = BA_k w_k + b_k` (the warm start keeps the inputs).
    pub fn rollout(&mut self) {
        for k in 0..self.work.len().saturating_sub(1) {
            let st = &self.ocp.stages[k];
            let (nw, nx1) = (st.nw(), st.nx1);
            let (a, b) = self.work.split_at_mut(k + 1);
            let (wk, next) = (&a[k].w, &mut b[0]);
            let nu1 = self.ocp.stages[k + 1].nu;
            let x1 = &mut next.w[nu1..nu1 + nx1];
            x1.copy_from_slice(&st.b);
            kernels::gemv_n(&st.ba, nx1, nw, wk, 1.0, x1);
        }
    }

    fn is_soft(&self, k: usize, i: usize) -> bool {
        self.soft_on && self.ocp.stages[k].soft[i]
    }

    /// Slacks and multipliers from the current primal (cold dual start).
    fn init_duals(&mut self) {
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
    fn residuals(&mut self) -> Residuals {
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
    fn barrier_weights(&mut self) -> f64 {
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
    fn factorize(&mut self) -> std::result::Result<(), ()> {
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
    fn solve_lq(&mut self) {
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
    fn refine(&mut self) {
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

    /// The complementarity right-hand sides `rc* = lambda t` plus, for the
    /// corrector, `dlambda_aff dt_aff - sigma mu`; from them the row
    /// corrections `c` and the LQ linear terms `ell = r0 - G' c`.
    fn linear_terms(&mut self, corrector: Option<f64>) {
        for k in 0..self.work.len() {
            let soft_on = self.soft_on;
            let st = &self.ocp.stages[k];
            let nw = st.nw();
            let wk = &mut self.work[k];
            wk.ell.copy_from_slice(&wk.r0);
            for i in 0..st.ng {
                let (add_l, add_u, add_s) = match corrector {
                    Some(sm) => (
                        wk.rows[i].dll * wk.rows[i].dtl - sm,
                        wk.rows[i].dlu * wk.rows[i].dtu - sm,
                        wk.rows[i].dls * wk.rows[i].ds - sm,
                    ),
                    None => (0.0, 0.0, 0.0),
                };
                wk.rows[i].rcl = if has(st.lg[i]) {
                    wk.rows[i].ll * wk.rows[i].tl + add_l
                } else {
                    0.0
                };
                wk.rows[i].rcu = if has(st.ug[i]) {
                    wk.rows[i].lu * wk.rows[i].tu + add_u
                } else {
                    0.0
                };
                wk.rows[i].rcs = if soft_on && st.soft[i] {
                    wk.rows[i].ls * wk.rows[i].s + add_s
                } else {
                    0.0
                };
                let (el, zl) = if has(st.lg[i]) {
                    (
                        (wk.rows[i].rcl + wk.rows[i].ll * wk.rows[i].rpl) / wk.rows[i].tl,
                        wk.rows[i].ll / wk.rows[i].tl,
                    )
                } else {
                    (0.0, 0.0)
                };
                let (eu, zu) = if has(st.ug[i]) {
                    (
                        (wk.rows[i].rcu + wk.rows[i].lu * wk.rows[i].rpu) / wk.rows[i].tu,
                        wk.rows[i].lu / wk.rows[i].tu,
                    )
                } else {
                    (0.0, 0.0)
                };
                let c = if soft_on && st.soft[i] {
                    let es = wk.rows[i].rcs / wk.rows[i].s;
                    let rr = wk.rows[i].rs + el + eu + es;
                    (zl - zu) * rr / wk.rows[i].wsoft - el + eu
                } else {
                    -el + eu
                };
                wk.rows[i].c = c;
                if c != 0.0 {
                    kernels::axpy(-c, &st.gt[i * nw..(i + 1) * nw], &mut wk.ell);
                }
            }
        }
    }

    /// Slack and multiplier steps from `dw`; returns the largest step in
    /// `(0, 1]` that keeps them non-negative.
    fn recover(&mut self) -> f64 {
        let mut alpha = 1.0f64;
        let ratio = |v: f64, dv: f64, a: &mut f64| {
            if dv < 0.0 {
                *a = a.min(-v / dv);
            }
        };
        for k in 0..self.work.len() {
            let soft_on = self.soft_on;
            let st = &self.ocp.stages[k];
            let nw = st.nw();
            let wk = &mut self.work[k];
            for i in 0..st.ng {
                let dg = kernels::dot(&st.gt[i * nw..(i + 1) * nw], &wk.dw);
                let soft = soft_on && st.soft[i];
                let ds = if soft {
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
                    let el = if has(st.lg[i]) {
                        (wk.rows[i].rcl + wk.rows[i].ll * wk.rows[i].rpl) / wk.rows[i].tl
                    } else {
                        0.0
                    };
                    let eu = if has(st.ug[i]) {
                        (wk.rows[i].rcu + wk.rows[i].lu * wk.rows[i].rpu) / wk.rows[i].tu
                    } else {
                        0.0
                    };
                    let es = wk.rows[i].rcs / wk.rows[i].s;
                    -(wk.rows[i].rs + el + eu + es + (zl - zu) * dg) / wk.rows[i].wsoft
                } else {
                    0.0
                };
                wk.rows[i].ds = ds;
                if has(st.lg[i]) {
                    let dt = dg + ds + wk.rows[i].rpl;
                    wk.rows[i].dtl = dt;
                    wk.rows[i].dll = -(wk.rows[i].rcl + wk.rows[i].ll * dt) / wk.rows[i].tl;
                    ratio(wk.rows[i].tl, dt, &mut alpha);
                    ratio(wk.rows[i].ll, wk.rows[i].dll, &mut alpha);
                } else {
                    wk.rows[i].dtl = 0.0;
                    wk.rows[i].dll = 0.0;
                }
                if has(st.ug[i]) {
                    let dt = -dg + ds + wk.rows[i].rpu;
                    wk.rows[i].dtu = dt;
                    wk.rows[i].dlu = -(wk.rows[i].rcu + wk.rows[i].lu * dt) / wk.rows[i].tu;
                    ratio(wk.rows[i].tu, dt, &mut alpha);
                    ratio(wk.rows[i].lu, wk.rows[i].dlu, &mut alpha);
                } else {
                    wk.rows[i].dtu = 0.0;
                    wk.rows[i].dlu = 0.0;
                }
                if soft {
                    wk.rows[i].dls = -(wk.rows[i].rcs + wk.rows[i].ls * ds) / wk.rows[i].s;
                    ratio(wk.rows[i].s, ds, &mut alpha);
                    ratio(wk.rows[i].ls, wk.rows[i].dls, &mut alpha);
                } else {
                    wk.rows[i].dls = 0.0;
                }
            }
        }
        alpha
    }

    /// Complementarity after a step `alpha` along the current direction.
    fn mu_after(&self, alpha: f64) -> f64 {
        if self.ncomp == 0 {
            return 0.0;
        }
        let mut sum = 0.0;
        for (k, wk) in self.work.iter().enumerate() {
            let st = &self.ocp.stages[k];
            for i in 0..st.ng {
                if has(st.lg[i]) {
                    sum += (wk.rows[i].ll + alpha * wk.rows[i].dll)
                        * (wk.rows[i].tl + alpha * wk.rows[i].dtl);
                }
                if has(st.ug[i]) {
                    sum += (wk.rows[i].lu + alpha * wk.rows[i].dlu)
                        * (wk.rows[i].tu + alpha * wk.rows[i].dtu);
                }
                if self.is_soft(k, i) {
                    sum += (wk.rows[i].ls + alpha * wk.rows[i].dls)
                        * (wk.rows[i].s + alpha * wk.rows[i].ds);
                }
            }
        }
        sum / self.ncomp as f64
    }

    fn take_step(&mut self, alpha: f64) {
        for k in 0..self.work.len() {
            let soft_on = self.soft_on;
            let st = &self.ocp.stages[k];
            let wk = &mut self.work[k];
            kernels::axpy(alpha, &wk.dw, &mut wk.w);
            for j in 0..st.nx1 {
                wk.pi[j] += alpha * (wk.pin[j] - wk.pi[j]);
            }
            for i in 0..st.ng {
                if has(st.lg[i]) {
                    wk.rows[i].tl += alpha * wk.rows[i].dtl;
                    wk.rows[i].ll += alpha * wk.rows[i].dll;
                }
                if has(st.ug[i]) {
                    wk.rows[i].tu += alpha * wk.rows[i].dtu;
                    wk.rows[i].lu += alpha * wk.rows[i].dlu;
                }
                if soft_on && st.soft[i] {
                    wk.rows[i].s += alpha * wk.rows[i].ds;
                    wk.rows[i].ls += alpha * wk.rows[i].dls;
                }
            }
        }
    }

    /// Objective `sum 1/2 w'Hw + h'w` plus the slack penalties.
    pub fn objective(&self) -> f64 {
        let mut obj = 0.0;
        for (k, wk) in self.work.iter().enumerate() {
            let st = &self.ocp.stages[k];
            let nw = st.nw();
            for j in 0..nw {
                let hw = kernels::dot(&st.hess[j * nw..(j + 1) * nw], &wk.w);
                obj += wk.w[j] * (0.5 * hw + st.lin[j]);
            }
            for i in 0..st.ng {
                if self.is_soft(k, i) {
                    let s = wk.rows[i].s;
                    obj += st.rho[i] * s + 0.5 * st.wq[i] * s * s;
                }
            }
        }
        obj
    }

    /// Scales of the tolerance tests: `(dual, primal)`.
    fn scales(&self) -> (f64, f64) {
        let mut d = 1.0f64;
        let mut p = 1.0f64;
        for st in &self.ocp.stages {
            for &v in &st.lin {
                d = d.max(v.abs());
            }
            for &v in &st.b {
                p = p.max(v.abs());
            }
            for i in 0..st.ng {
                if has(st.lg[i]) {
                    p = p.max(st.lg[i].abs());
                }
                if has(st.ug[i]) {
                    p = p.max(st.ug[i].abs());
                }
                if self.soft_on && st.soft[i] {
                    d = d.max(st.rho[i]);
                }
            }
        }
        (d, p)
    }

    /// A Farkas certificate of primal infeasibility from the current duals:
    /// with `c = -G'(ll - lu) + E' pi` and `phi0 = ll'lg - lu'ug + pi'b`,
    /// every feasible `w` has `c'w + phi0 <= 0`, so `phi0 > 0` needs
    /// `|w|_1 >= phi0 / |c|_inf`. True when that bound exceeds `1e7` times
    /// the size of the current iterate (hard rows only).
    fn infeasibility_certificate(&mut self) -> bool {
        let soft_on = self.soft_on;
        let n = self.work.len();
        let mut phi0 = 0.0;
        let mut cmax = 0.0f64;
        let mut wsize = 0.0f64;
        for k in 0..n {
            let st = &self.ocp.stages[k];
            let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
            let (head, tail) = self.work.split_at_mut(k);
            let wk = &mut tail[0];
            wsize += wk.w.iter().map(|v| v.abs()).sum::<f64>();
            for j in 0..nw {
                let mut v = if nx1 > 0 {
                    kernels::dot(&st.ba[j * nx1..(j + 1) * nx1], &wk.pi)
                } else {
                    0.0
                };
                if j >= nu && k > 0 {
                    v -= head[k - 1].pi[j - nu];
                }
                wk.tmp[j] = v;
            }
            for i in 0..st.ng {
                let d = wk.rows[i].ll - wk.rows[i].lu;
                if d != 0.0 {
                    kernels::axpy(-d, &st.gt[i * nw..(i + 1) * nw], &mut wk.tmp[..nw]);
                }
                if has(st.lg[i]) {
                    phi0 += wk.rows[i].ll * st.lg[i];
                }
                if has(st.ug[i]) {
                    phi0 -= wk.rows[i].lu * st.ug[i];
                }
                if soft_on && st.soft[i] {
                    // The slack s >= 0 is a variable too: its coefficient in
                    // c is -(ll + lu + ls), which a certificate needs at 0.
                    cmax = cmax.max(wk.rows[i].ll + wk.rows[i].lu);
                    wsize += wk.rows[i].s;
                }
            }
            for j in 0..nx1 {
                phi0 += wk.pi[j] * st.b[j];
            }
            for &v in &wk.tmp[..nw] {
                cmax = cmax.max(v.abs());
            }
        }
        phi0 > 0.0 && phi0 > 1e7 * cmax * wsize.max(1.0)
    }

    /// Runs the interior-point method from the current primal (see
    /// [`RiccatiIpm::rollout`] for making it dynamically consistent).
    pub fn solve(&mut self) -> RiccatiInfo {
        let s = self.settings;
        self.init_duals();
        let (sd, sp) = self.scales();
        let mut stalls = 0;
        for it in 0..s.max_iter {
            let r = self.residuals();
            let res = self.scaled(&r, sd, sp);
            if !res.is_finite() {
                return self.info(QpStatus::NumericalError, it, res);
            }
            if res <= s.tol {
                return self.info(QpStatus::Solved, it, res);
            }
            if r.lambda_max > 1e6 * sd && self.infeasibility_certificate() {
                return self.info(QpStatus::Infeasible, it, res);
            }
            let zmax = self.barrier_weights();
            if self.factorize().is_err() {
                return self.info(QpStatus::NumericalError, it, res);
            }
            // Predictor (affine scaling).
            self.linear_terms(None);
            self.solve_lq();
            let a_aff = self.recover();
            let mu_aff = self.mu_after(a_aff);
            let sigma = if r.mu > 0.0 {
                (mu_aff / r.mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // Corrector (centring plus second-order term). The centring
            // target is kept above the complementarity the tolerance needs
            // (1e-2 of it): driving it further only inflates the barrier
            // weights (z = lambda / t ~ 1e20) until round-off breaks the step.
            let mu_floor = if self.ncomp > 0 {
                1e-2 * s.tol * r.obj.abs().max(1.0) / self.ncomp as f64
            } else {
                0.0
            };
            self.linear_terms(Some((sigma * r.mu).max(mu_floor)));
            self.solve_lq();
            // Refinement only once the barrier weights are large enough to
            // cost digits (1e8: about half the digits of the factors).
            if zmax > 1e8 {
                self.refine();
            }
            let a_max = self.recover();
            let alpha = (s.step_fraction * a_max).min(1.0);
            if !alpha.is_finite() {
                return self.info(QpStatus::NumericalError, it, res);
            }
            self.take_step(alpha);
            stalls = if alpha < 1e-8 { stalls + 1 } else { 0 };
            if stalls >= 5 {
                let st = if self.infeasibility_certificate() {
                    QpStatus::Infeasible
                } else {
                    QpStatus::NumericalError
                };
                return self.info(st, it + 1, res);
            }
        }
        let r = self.residuals();
        let res = self.scaled(&r, sd, sp);
        if res <= s.tol {
            return self.info(QpStatus::Solved, s.max_iter, res);
        }
        let st = if self.infeasibility_certificate() {
            QpStatus::Infeasible
        } else {
            QpStatus::MaxIterations
        };
        self.info(st, s.max_iter, res)
    }

    /// The largest scaled residual: stationarity over the dual scale,
    /// equality and inequality residuals over the primal scale, and the
    /// duality gap `sum lambda t` relative to `max(1, |objective|)` (a bound
    /// on the relative suboptimality of a feasible iterate).
    fn scaled(&self, r: &Residuals, sd: f64, sp: f64) -> f64 {
        (r.stat / sd.max(r.dual_scale))
            .max(r.eq / sp)
            .max(r.ineq / sp)
            .max(r.gap / r.obj.abs().max(1.0))
    }

    fn info(&self, status: QpStatus, iterations: usize, residual: f64) -> RiccatiInfo {
        RiccatiInfo {
            status,
            iterations,
            objective: self.objective(),
            residual,
        }
    }
}
