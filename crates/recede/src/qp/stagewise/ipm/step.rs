//! Right-hand sides, the recovered step, step length, scaling and the infeasibility certificate of the interior point.

use super::*;

impl RiccatiIpm {
    /// The complementarity right-hand sides `rc* = lambda t` plus, for the
    /// corrector, `dlambda_aff dt_aff - sigma mu`; from them the row
    /// corrections `c` and the LQ linear terms `ell = r0 - G' c`.
    pub(super) fn linear_terms(&mut self, corrector: Option<f64>) {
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
    pub(super) fn recover(&mut self) -> f64 {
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

    pub(super) fn take_step(&mut self, alpha: f64) {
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
}
