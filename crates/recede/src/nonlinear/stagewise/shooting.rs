//! What the multiple-shooting outer loop
//! ([`Shooting::Multiple`](crate::nonlinear::Shooting)) reads from the
//! stagewise QP: the step on the states and the dynamics multipliers.

use super::StagewiseLin;

impl<S> StagewiseLin<S> {
    /// After [`StagewiseLin::solve`]: the state step `dx = x_QP - xbar`
    /// (l·nx, `dx_0 = 0`: the QP's initial state is the measured one) and
    /// the linearised output change `dy = y_QP - ybar` (l·ny) of the whole
    /// step, the defects' part included (the forward sweep of the single
    /// shooting path sees the inputs only). Both zero when the QP was not
    /// `solved`. Does not allocate.
    pub(crate) fn shooting_step(&mut self, xs: &[f64], ybar: &[f64], dx: &mut [f64], solved: bool) {
        if !solved {
            dx.fill(0.0);
            self.dy.fill(0.0);
            return;
        }
        for ((d, x), xb) in dx.iter_mut().zip(self.solver.states()).zip(xs) {
            *d = x - xb;
        }
        dx[..self.nx].fill(0.0);
        for ((d, y), yb) in self.dy.iter_mut().zip(self.solver.outputs()).zip(ybar) {
            *d = y - yb;
        }
    }

    /// `max_k |pi_k|_inf` over the dynamics multipliers of the last QP (in
    /// the units of the QP's objective, half the cost `J`).
    pub(crate) fn max_dynamics_multiplier(&self) -> f64 {
        (0..self.l.saturating_sub(1)).fold(0.0f64, |m, k| {
            self.solver
                .dynamics_multipliers(k)
                .iter()
                .fold(m, |m, p| m.max(p.abs()))
        })
    }

    /// The first-order residual of a multiple-shooting step: `max |H p|`,
    /// `H` the Gauss-Newton Hessian of the stagewise QP (block diagonal:
    /// `[C_k D_k]' Q [C_k D_k]` per stage, plus `R` and the move penalty
    /// `Gamma' S Gamma` on the inputs, the held inputs after `m` summed onto
    /// `u_{m-1}`) and `p = (dx, du)` the step (after
    /// [`StagewiseLin::shooting_step`]). At `p = 0` the gradient of the
    /// QP's Lagrangian is `-H p` (the QP's stationarity), which is half the
    /// gradient of the Lagrangian of the nonlinear problem with the QP's
    /// multipliers: it vanishes at a KKT point. The single shooting residual
    /// (the condensed Hessian `Theta' Q Theta + ...`) multiplies by products
    /// of the `A_k` over the horizon, which overflow the meaning of a
    /// residual on an unstable plant over a long horizon; this one does not.
    // (Index loops: matrix entries and the vectors they multiply together.)
    #[allow(clippy::needless_range_loop)]
    pub(crate) fn shooting_residual(&mut self, du: &[f64]) -> f64 {
        let (nx, nu, ny, l, m) = (self.nx, self.nu, self.ny, self.l, self.m);
        let w = &self.weights;
        self.grad.fill(0.0);
        let mut worst = 0.0f64;
        for k in 0..l {
            let q = match &w.q_terminal {
                Some(qt) if k + 1 == l => qt,
                _ => &w.q,
            };
            let dyk = &self.dy[k * ny..(k + 1) * ny];
            for r in 0..ny {
                let mut v = 0.0;
                for i in 0..ny {
                    v += q[(r, i)] * dyk[i];
                }
                self.qdy[r] = v;
            }
            let (c, d) = (&self.c[k], &self.d[k]);
            if k > 0 {
                for i in 0..nx {
                    let mut v = 0.0;
                    for r in 0..ny {
                        v += c[(r, i)] * self.qdy[r];
                    }
                    worst = worst.max(v.abs());
                }
            }
            let j = k.min(m - 1) * nu;
            for i in 0..nu {
                let mut v = 0.0;
                for r in 0..ny {
                    v += d[(r, i)] * self.qdy[r];
                }
                self.grad[j + i] += v;
            }
        }
        for i in 0..m {
            let f = if i + 1 == m { self.r_last } else { 1.0 };
            for r in 0..nu {
                let mut v = 0.0;
                for c in 0..nu {
                    v += w.r[(r, c)] * du[i * nu + c];
                }
                self.grad[i * nu + r] += f * v;
            }
            if let Some(s) = &w.s {
                for r in 0..nu {
                    let mut v = 0.0;
                    for c in 0..nu {
                        let cur = du[i * nu + c] - if i > 0 { du[(i - 1) * nu + c] } else { 0.0 };
                        v += s[(r, c)] * cur;
                        if i + 1 < m {
                            v -= s[(r, c)] * (du[(i + 1) * nu + c] - du[i * nu + c]);
                        }
                    }
                    self.grad[i * nu + r] += v;
                }
            }
        }
        self.grad.iter().fold(worst, |a, g| a.max(g.abs()))
    }
}
