//! Loading, solving and reading out the stagewise solver - inputs, states, outputs and multipliers.

use super::probe::ProbeOutcome;
use super::*;

impl StagewiseSolver {
    /// Writes the per-step linear terms and row bounds into the stages.
    pub(super) fn load(&mut self) {
        let (l, nx, nu, ny) = (self.l, self.nx, self.nu, self.ny);
        // Output constants: e_k, plus C_0 x_0 at stage 0.
        self.yconst.copy_from_slice(&self.offset);
        for r in 0..ny {
            let mut v = 0.0;
            for c in 0..nx {
                v += self.c0[(r, c)] * self.x0[c];
            }
            self.yconst[r] += v;
        }
        if let Some(s) = &self.s_weight {
            for r in 0..nu {
                let mut v = 0.0;
                for c in 0..nu {
                    v += s[(r, c)] * self.u_prev[c];
                }
                self.su[r] = v;
            }
        }
        for k in 0..l {
            let st = &mut self.ipm.ocp.stages[k];
            let nwk = st.nw();
            // lin = Yw' Q (yconst - r) (- S u_prev on u_0).
            st.lin.fill(0.0);
            for j in 0..ny {
                let e = self.yconst[k * ny + j] - self.reference[k * ny + j];
                if e != 0.0 {
                    let col = &self.yq[k][j * nwk..(j + 1) * nwk];
                    for (o, c) in st.lin.iter_mut().zip(col) {
                        *o += c * e;
                    }
                }
            }
            if k == 0 && self.s_weight.is_some() {
                for r in 0..nu {
                    st.lin[r] -= self.su[r];
                }
            }
            let rows = &self.rows[k];
            let mut r = 0;
            for &j in &rows.u {
                st.lg[r] = self.u_lo[k * nu + j];
                st.ug[r] = self.u_hi[k * nu + j];
                r += 1;
            }
            for &j in &rows.du {
                let p = if k == 0 { self.u_prev[j] } else { 0.0 };
                st.lg[r] = self.du_lo[k * nu + j] + p;
                st.ug[r] = self.du_hi[k * nu + j] + p;
                r += 1;
            }
            for &j in &rows.y {
                let c = self.yconst[k * ny + j];
                st.lg[r] = self.y_lo[k * ny + j] - c;
                st.ug[r] = self.y_hi[k * ny + j] - c;
                r += 1;
            }
        }
    }

    pub(super) fn start_from_warm(&mut self) {
        let (m, nu) = (self.m, self.nu);
        if self.explicit_warm || !self.last_ok {
            for k in 0..self.l {
                let w = self.ipm.w_mut(k);
                w.fill(0.0);
                if k < m && self.explicit_warm {
                    w[..nu].copy_from_slice(&self.warm[k * nu..(k + 1) * nu]);
                }
            }
            if self.explicit_warm {
                self.ipm.rollout();
            }
            self.explicit_warm = false;
        }
        self.ipm.save_start();
    }

    /// Solves the problem with the current step data: the hard problem, and
    /// when it is infeasible and output limits are soft, the soft one. The
    /// solution becomes the next warm start. Does not allocate.
    pub fn solve(&mut self) -> StagewiseInfo {
        self.load();
        self.start_from_warm();
        self.ipm.soft_on = false;
        // With soft limits, the first stages alone first: when they are
        // infeasible, so is the whole hard problem (see `probe`).
        let probe = match &mut self.probe {
            Some(p) => p.run(&self.ipm),
            None => ProbeOutcome {
                infeasible: false,
                iterations: 0,
            },
        };
        let mut info = StagewiseInfo {
            status: QpStatus::Infeasible,
            iterations: 0,
            objective: f64::INFINITY,
            relaxed: 0,
            max_relaxation: 0.0,
            softened: false,
            probe_iterations: probe.iterations,
            probe_infeasible: probe.infeasible,
        };
        if !probe.infeasible {
            let hard = self.ipm.solve();
            info.status = hard.status;
            info.iterations = hard.iterations;
            info.objective = hard.objective;
        }
        if info.status == QpStatus::Infeasible && self.soft.is_some() {
            self.ipm.restore_start();
            self.ipm.soft_on = true;
            let soft: RiccatiInfo = self.ipm.solve();
            info.status = soft.status;
            info.iterations += soft.iterations;
            info.objective = soft.objective;
            info.softened = true;
            for k in 0..self.l {
                for i in 0..self.ipm.ocp.stages[k].ng {
                    let s = self.ipm.slack(k, i);
                    if s > 1e-9 {
                        info.relaxed += 1;
                    }
                    info.max_relaxation = info.max_relaxation.max(s);
                }
            }
        }
        self.extract();
        self.last_ok = info.status.is_solved();
        self.last_info = Some(info);
        info
    }

    pub(super) fn extract(&mut self) {
        let (l, m, nx, nu, ny) = (self.l, self.m, self.nx, self.nu, self.ny);
        for k in 0..l {
            let w = self.ipm.w(k);
            let nuk = self.ipm.ocp.stages[k].nu;
            let nwk = w.len();
            if k < m {
                self.u_plan[k * nu..(k + 1) * nu].copy_from_slice(&w[..nu]);
            }
            if k == 0 {
                self.x_traj[..nx].copy_from_slice(&self.x0);
            } else {
                self.x_traj[k * nx..(k + 1) * nx].copy_from_slice(&w[nuk..nuk + nx]);
            }
            let y = &mut self.y_traj[k * ny..(k + 1) * ny];
            y.copy_from_slice(&self.yconst[k * ny..(k + 1) * ny]);
            super::super::kernels::gemv_n(&self.yw[k], ny, nwk, w, 1.0, y);
        }
    }

    /// The input plan `u_0..u_{m-1}` of the last solve (`m·nu`).
    pub fn inputs(&self) -> &[f64] {
        &self.u_plan
    }

    /// The predicted states `x_0..x_{l-1}` (`l·nx`).
    pub fn states(&self) -> &[f64] {
        &self.x_traj
    }

    /// The predicted outputs `y_0..y_{l-1}` (`l·ny`).
    pub fn outputs(&self) -> &[f64] {
        &self.y_traj
    }

    /// The multipliers of the output limits of stage `k` (`ny` entries, 0
    /// for a component without a row): positive at an active upper limit,
    /// negative at a lower one, in the units of the objective `J/2`.
    ///
    /// # Panics
    /// If `k >= l` or `out` is shorter than `ny`.
    pub fn output_multipliers(&self, k: usize, out: &mut [f64]) {
        let rows = &self.rows[k];
        self.row_multipliers(k, rows.u.len() + rows.du.len(), &rows.y, out);
    }

    /// The multipliers of the input limits of stage `k < m` (`nu`
    /// entries; signs as [`StagewiseSolver::output_multipliers`]).
    ///
    /// # Panics
    /// If `k >= l` or `out` is shorter than `nu`.
    pub fn input_multipliers(&self, k: usize, out: &mut [f64]) {
        self.row_multipliers(k, 0, &self.rows[k].u, out);
    }

    /// The multipliers of the move limits on `u_k - u_{k-1}`, `k < m`.
    ///
    /// # Panics
    /// If `k >= l` or `out` is shorter than `nu`.
    pub fn move_multipliers(&self, k: usize, out: &mut [f64]) {
        let rows = &self.rows[k];
        self.row_multipliers(k, rows.u.len(), &rows.du, out);
    }

    /// The multipliers of the dynamics `x_{k+1} = A_k x_k + B_k u_k + c_k`
    /// (`nx` entries, `k < l - 1`): the gradient of the optimal cost to go
    /// with respect to `x_{k+1}`.
    ///
    /// # Panics
    /// If `k >= l - 1`.
    pub fn dynamics_multipliers(&self, k: usize) -> &[f64] {
        &self.ipm.pi(k)[..self.nx]
    }

    pub(super) fn row_multipliers(&self, k: usize, first: usize, comps: &[usize], out: &mut [f64]) {
        out.fill(0.0);
        for (r, &j) in comps.iter().enumerate() {
            out[j] = self.ipm.row_multiplier(k, first + r);
        }
    }
}
