//! Right-hand sides, the recovered step, step length, scaling and the infeasibility certificate of the interior point.

use super::*;

/// The complementarity right-hand sides `rc* = lambda t` plus, for the
/// corrector, `dlambda_aff dt_aff - sigma mu` (without the product when
/// `second_order` is false: pure centring); from them the row corrections
/// `c` and the LQ linear terms `ell = r0 - G' c` of one stage. Reads the
/// inverses `stage_weights` set this iteration.
pub(super) fn stage_linear_terms(
    st: &OcpStage,
    wk: &mut Work,
    soft_on: bool,
    corrector: Option<f64>,
    second_order: bool,
) {
    let nw = st.nw();
    kernels::copy(&mut wk.ell, &wk.r0);
    for i in 0..st.ng {
        let row = &mut wk.rows[i];
        let (add_l, add_u, add_s) = match corrector {
            Some(sm) if !second_order => (-sm, -sm, -sm),
            Some(sm) => (
                row.dll * row.dtl - sm,
                row.dlu * row.dtu - sm,
                row.dls * row.ds - sm,
            ),
            None => (0.0, 0.0, 0.0),
        };
        let soft = soft_on && st.soft[i];
        let (el, zl) = if has(st.lg[i]) {
            row.rcl = row.ll * row.tl + add_l;
            ((row.rcl + row.ll * row.rpl) * row.itl, row.ll * row.itl)
        } else {
            row.rcl = 0.0;
            (0.0, 0.0)
        };
        let (eu, zu) = if has(st.ug[i]) {
            row.rcu = row.lu * row.tu + add_u;
            ((row.rcu + row.lu * row.rpu) * row.itu, row.lu * row.itu)
        } else {
            row.rcu = 0.0;
            (0.0, 0.0)
        };
        let c = if soft {
            row.rcs = row.ls * row.s + add_s;
            let es = row.rcs * row.is;
            let rr = row.rs + el + eu + es;
            (zl - zu) * rr * row.iws - el + eu
        } else {
            row.rcs = 0.0;
            -el + eu
        };
        row.c = c;
        if c != 0.0 {
            wk.grow[i].axpy(-c, &st.gt[i * nw..(i + 1) * nw], &mut wk.ell);
        }
    }
}

/// Slack and multiplier steps of one stage from its `dw`; returns the
/// largest step in `(0, 1]` that keeps them non-negative. Reads the
/// inverses `stage_weights` set this iteration.
pub(super) fn stage_recover(st: &OcpStage, wk: &mut Work, soft_on: bool) -> f64 {
    let mut alpha = 1.0f64;
    // The largest a <= alpha with v + a dv >= 0 (v > 0): a division only
    // where the bound is below the current step (for dv < 0, -v/dv < a is
    // v + a dv < 0).
    let ratio = |v: f64, dv: f64, a: &mut f64| {
        if v + *a * dv < 0.0 {
            *a = a.min(-v / dv);
        }
    };
    let nw = st.nw();
    for i in 0..st.ng {
        let dg = wk.grow[i].dot(&st.gt[i * nw..(i + 1) * nw], &wk.dw);
        let row = &mut wk.rows[i];
        let soft = soft_on && st.soft[i];
        let ds = if soft {
            let (zl, el) = if has(st.lg[i]) {
                (row.ll * row.itl, (row.rcl + row.ll * row.rpl) * row.itl)
            } else {
                (0.0, 0.0)
            };
            let (zu, eu) = if has(st.ug[i]) {
                (row.lu * row.itu, (row.rcu + row.lu * row.rpu) * row.itu)
            } else {
                (0.0, 0.0)
            };
            let es = row.rcs * row.is;
            -(row.rs + el + eu + es + (zl - zu) * dg) * row.iws
        } else {
            0.0
        };
        row.ds = ds;
        if has(st.lg[i]) {
            let dt = dg + ds + row.rpl;
            row.dtl = dt;
            row.dll = -(row.rcl + row.ll * dt) * row.itl;
            ratio(row.tl, dt, &mut alpha);
            ratio(row.ll, row.dll, &mut alpha);
        } else {
            row.dtl = 0.0;
            row.dll = 0.0;
        }
        if has(st.ug[i]) {
            let dt = -dg + ds + row.rpu;
            row.dtu = dt;
            row.dlu = -(row.rcu + row.lu * dt) * row.itu;
            ratio(row.tu, dt, &mut alpha);
            ratio(row.lu, row.dlu, &mut alpha);
        } else {
            row.dtu = 0.0;
            row.dlu = 0.0;
        }
        if soft {
            row.dls = -(row.rcs + row.ls * ds) * row.is;
            ratio(row.s, ds, &mut alpha);
            ratio(row.ls, row.dls, &mut alpha);
        } else {
            row.dls = 0.0;
        }
    }
    alpha
}

/// The step `alpha` of one stage: primal, dynamics multipliers, slacks and
/// row multipliers.
pub(super) fn take_stage_step(st: &OcpStage, wk: &mut Work, soft_on: bool, alpha: f64) {
    kernels::axpy(alpha, &wk.dw, &mut wk.w);
    for (p, pn) in wk.pi.iter_mut().zip(&wk.pin) {
        *p += alpha * (pn - *p);
    }
    for (i, row) in wk.rows.iter_mut().enumerate() {
        if has(st.lg[i]) {
            row.tl += alpha * row.dtl;
            row.ll += alpha * row.dll;
        }
        if has(st.ug[i]) {
            row.tu += alpha * row.dtu;
            row.lu += alpha * row.dlu;
        }
        if soft_on && st.soft[i] {
            row.s += alpha * row.ds;
            row.ls += alpha * row.dls;
        }
    }
}

impl RiccatiIpm {
    /// Slack and multiplier steps from `dw` (all stages); returns the
    /// largest step in `(0, 1]` that keeps them non-negative.
    pub(super) fn recover(&mut self) -> f64 {
        let soft_on = self.soft_on;
        let mut alpha = 1.0f64;
        for (st, wk) in self.ocp.stages.iter().zip(self.work.iter_mut()) {
            alpha = alpha.min(stage_recover(st, wk, soft_on));
        }
        alpha
    }

    /// Complementarity after a step `alpha` along the current direction.
    pub(super) fn mu_after(&self, alpha: f64) -> f64 {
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
    pub(super) fn scales(&self) -> (f64, f64) {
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
    pub(super) fn infeasibility_certificate(&mut self) -> bool {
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
                    let g = &st.gt[i * nw..(i + 1) * nw];
                    wk.grow[i].axpy(-d, g, &mut wk.tmp[..nw]);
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
}
