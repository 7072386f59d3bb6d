//! Partial condensing (issue 15; HPIPM's `part_cond`, Frison et al. 2016):
//! the stages are grouped into blocks of `M` consecutive stages, each block
//! becomes one stage of a shorter problem whose inputs are the block's
//! inputs `U = [u_k0; ..; u_k1-1]` and whose state is the block's first
//! state `x_k0`, and the interior point runs on that problem.
//!
//! Inside block `[k0, k1)` every state is affine in the block's variables
//! `W = [U; x_k0]`: `x_j = S_j W + c_j` with `S_k0 = [0 I]`, `c_k0 = 0`,
//! `S_j+1 = BA_j T_j`, `c_j+1 = BA_j [0; c_j] + b_j`, where
//! `w_j = T_j W + [0; c_j]` (`T_j` stacks the selection of `u_j` from `U`
//! over `S_j`). The block stage has
//!
//! ```text
//! H = sum_j T_j' H_j T_j,   h = sum_j T_j' (H_j [0; c_j] + h_j),
//! G = [G_j T_j]_j,          bounds minus G_j [0; c_j],
//! BA = BA_k1-1 T_k1-1,      b = c_k1
//! ```
//!
//! and the rows keep their order, soft flags and penalties, so the row
//! multipliers and slacks of the block problem are those of the original
//! rows. After the solve the states inside each block are re-expanded
//! (by the dynamics from `x_k0`, which is `x_j = S_j W + c_j`) and the dynamics multipliers inside a block are
//! recovered backwards from the stationarity of the next stage's states,
//! `pi_j = [H_j+1 w_j+1 + h_j+1 - G_j+1'(ll - lu) + BA_j+1' pi_j+1]_x`.
//!
//! Why: the Riccati recursion is a chain over the stages, each link a
//! Cholesky factorisation of `nu + nx` columns. With `nu = 2, nx = 6` (the
//! helicopter) a link is an 8 x 8 factorisation, mostly latency; blocks of
//! four stages make it 14 x 14 over a quarter of the links, which the
//! vector units fill better (HPIPM with blocks of 4 was 2-3 times faster
//! than without on helicopter Q3, l = 640, on this machine).
//!
//! The block matrices (`H`, `G`, `BA`) depend only on the stages' matrices.
//! They are condensed at the first solve and again only for the blocks
//! whose stage matrices changed since (a copy is kept and compared: the
//! nonlinear controller changes `BA` between solves); the vectors are
//! condensed at every solve. Everything is allocated at construction.

use super::*;

/// The two slices hold the same bits (a `memcmp`, several times faster than
/// the float comparison of each entry; a changed NaN payload or the sign
/// of a zero counts as a change, which only costs a recondensing).
fn same_bits(a: &[f64], b: &[f64]) -> bool {
    bytemuck::cast_slice::<f64, u64>(a) == bytemuck::cast_slice::<f64, u64>(b)
}

/// The blocks, the solver on the block problem and the condensing buffers.
#[derive(Debug, Clone)]
pub(super) struct Cond {
    /// Stages of each block, `[start, end)`.
    blocks: Vec<(usize, usize)>,
    /// The interior point on the block problem (no condensing of its own).
    inner: Box<RiccatiIpm>,
    /// Per stage: the offset of its inputs in its block's `U` and of its
    /// rows in its block's rows.
    u_off: Vec<usize>,
    r_off: Vec<usize>,
    /// Per stage `j`: `S_j` (`nx_j x nw_block`, column-major) and `c_j`.
    s: Vec<Vec<f64>>,
    c: Vec<Vec<f64>>,
    /// Per stage `j`: `g_j = H_j [0; c_j] + h_j` (see
    /// [`Cond::condense_vectors`]).
    g: Vec<Vec<f64>>,
    /// The stage matrices the blocks were condensed from.
    hess0: Vec<Vec<f64>>,
    ba0: Vec<Vec<f64>>,
    gt0: Vec<Vec<f64>>,
    /// The block's matrices are condensed from `hess0`, `ba0`, `gt0`.
    valid: Vec<bool>,
    /// The objective's constant of the block problem, `sum_j 1/2 v_j' H_j
    /// v_j + h_j' v_j` with `v_j = [0; c_j]` (the block problem's objective
    /// plus this is the stages' objective).
    obj0: f64,
    /// Scratch: `T_j` and `H_j T_j` (`nw_j x nw_block`), a stage vector.
    t: Vec<f64>,
    ht: Vec<f64>,
    v: Vec<f64>,
    v2: Vec<f64>,
}

impl Cond {
    /// Blocks of `block` stages of `ocp` (the last one shorter when the
    /// stages do not divide evenly); `settings` for the block problem.
    pub(super) fn new(ocp: &Ocp, block: usize, settings: RiccatiSettings) -> Result<Self> {
        let n = ocp.stages.len();
        let block = block.max(1);
        let blocks: Vec<(usize, usize)> = (0..n.div_ceil(block))
            .map(|b| (b * block, ((b + 1) * block).min(n)))
            .collect();
        let mut u_off = vec![0; n];
        let mut r_off = vec![0; n];
        let mut stages = Vec::with_capacity(blocks.len());
        let (mut nw_max, mut nwb_max) = (0, 0);
        for &(k0, k1) in &blocks {
            let (mut nu, mut ng) = (0, 0);
            for j in k0..k1 {
                u_off[j] = nu;
                r_off[j] = ng;
                nu += ocp.stages[j].nu;
                ng += ocp.stages[j].ng;
                nw_max = nw_max.max(ocp.stages[j].nw());
            }
            let (nx, nx1) = (ocp.stages[k0].nx, ocp.stages[k1 - 1].nx1);
            nwb_max = nwb_max.max(nu + nx);
            stages.push(OcpStage::zeros(nu, nx, nx1, ng));
        }
        let nwb = |j: usize| {
            let b = j / block;
            stages[b].nw()
        };
        let s = (0..n)
            .map(|j| vec![0.0; ocp.stages[j].nx * nwb(j)])
            .collect();
        let c = (0..n).map(|j| vec![0.0; ocp.stages[j].nx]).collect();
        let g = ocp.stages.iter().map(|st| vec![0.0; st.nw()]).collect();
        let inner_settings = RiccatiSettings {
            cond_block: 1,
            ..settings
        };
        let inner = RiccatiIpm::new(Ocp { stages }, inner_settings)?;
        let nb = blocks.len();
        Ok(Cond {
            blocks,
            inner: Box::new(inner),
            u_off,
            r_off,
            s,
            c,
            g,
            hess0: ocp.stages.iter().map(|st| st.hess.clone()).collect(),
            ba0: ocp.stages.iter().map(|st| st.ba.clone()).collect(),
            gt0: ocp.stages.iter().map(|st| st.gt.clone()).collect(),
            valid: vec![false; nb],
            obj0: 0.0,
            t: vec![0.0; nw_max * nwb_max],
            ht: vec![0.0; nw_max * nwb_max],
            v: vec![0.0; nw_max],
            v2: vec![0.0; nw_max],
        })
    }

    /// `T_j` (`nw_j x nwb`) into `self.t`.
    fn fill_t(&mut self, st: &OcpStage, j: usize, nwb: usize) {
        let (nu, nx, nw) = (st.nu, st.nx, st.nw());
        let t = &mut self.t[..nw * nwb];
        t.fill(0.0);
        for r in 0..nu {
            t[r + (self.u_off[j] + r) * nw] = 1.0;
        }
        let s = &self.s[j];
        for c in 0..nwb {
            t[c * nw + nu..(c + 1) * nw].copy_from_slice(&s[c * nx..(c + 1) * nx]);
        }
    }

    /// The matrices of block `b` from the stages' matrices.
    fn condense_matrices(&mut self, ocp: &Ocp, b: usize) {
        let (k0, k1) = self.blocks[b];
        let (nub, nwb) = {
            let ist = &self.inner.ocp.stages[b];
            (ist.nu, ist.nw())
        };
        // S_k0 = [0 I].
        {
            let nx0 = ocp.stages[k0].nx;
            let s = &mut self.s[k0];
            s.fill(0.0);
            for r in 0..nx0 {
                s[r + (nub + r) * nx0] = 1.0;
            }
        }
        self.inner.ocp.stages[b].hess.fill(0.0);
        for j in k0..k1 {
            let st = &ocp.stages[j];
            let (nw, nx1) = (st.nw(), st.nx1);
            self.fill_t(st, j, nwb);
            // H_j T_j, column by column.
            for c in 0..nwb {
                let (tc, hc) = (
                    &self.t[c * nw..(c + 1) * nw],
                    &mut self.ht[c * nw..(c + 1) * nw],
                );
                kernels::gemv_n(&st.hess, nw, nw, tc, 0.0, hc);
            }
            let ist = &mut self.inner.ocp.stages[b];
            // H += T_j' (H_j T_j).
            for c in 0..nwb {
                let hc = &self.ht[c * nw..(c + 1) * nw];
                for a in 0..nwb {
                    ist.hess[a + c * nwb] += kernels::dot(&self.t[a * nw..(a + 1) * nw], hc);
                }
            }
            // The rows: G_j T_j.
            for i in 0..st.ng {
                let g = &st.gt[i * nw..(i + 1) * nw];
                let r = self.r_off[j] + i;
                for c in 0..nwb {
                    ist.gt[r * nwb + c] = kernels::dot(g, &self.t[c * nw..(c + 1) * nw]);
                }
            }
            // The next state: BA_j T_j, into S_j+1 or the block's dynamics.
            if nx1 > 0 {
                let dst: &mut [f64] = if j + 1 < k1 {
                    &mut self.s[j + 1]
                } else {
                    &mut ist.ba
                };
                for c in 0..nwb {
                    kernels::gemv_n(
                        &st.ba,
                        nx1,
                        nw,
                        &self.t[c * nw..(c + 1) * nw],
                        0.0,
                        &mut dst[c * nx1..(c + 1) * nx1],
                    );
                }
            }
            self.hess0[j].copy_from_slice(&st.hess);
            self.ba0[j].copy_from_slice(&st.ba);
            self.gt0[j].copy_from_slice(&st.gt);
        }
        self.inner.refresh_rows(b);
        self.valid[b] = true;
    }

    /// The vectors of block `b` (linear term, row bounds, affine dynamics,
    /// soft rows) and the `c_j` of its stages.
    ///
    /// The `c_j` forward (`c_j+1 = BA_j [0; c_j] + b_j`), with `g_j = H_j
    /// [0; c_j] + h_j` per stage; then `h = sum_j T_j' g_j` backward by the
    /// adjoint of the block's dynamics, `[h_uj; a_j] = g_j + BA_j' a_j+1`
    /// (`a_k1 = 0`, `h_x = a_k0`): `O(nw nx)` per stage instead of the
    /// `O(nx nw_block)` of `S_j' g_j`.
    fn condense_vectors(&mut self, ocp: &Ocp, b: usize) {
        let (k0, k1) = self.blocks[b];
        let nub = self.inner.ocp.stages[b].nu;
        self.c[k0].fill(0.0);
        let ist = &mut self.inner.ocp.stages[b];
        for j in k0..k1 {
            let st = &ocp.stages[j];
            let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
            // v = [0; c_j]; g_j = H_j v + h_j.
            let v = &mut self.v[..nw];
            v[..nu].fill(0.0);
            v[nu..].copy_from_slice(&self.c[j]);
            let g = &mut self.g[j];
            kernels::gemv_n(&st.hess, nw, nw, v, 0.0, g);
            self.obj0 += kernels::dot(v, g) * 0.5 + kernels::dot(v, &st.lin);
            kernels::axpy(1.0, &st.lin, g);
            for i in 0..st.ng {
                let gc = kernels::dot(&st.gt[i * nw + nu..(i + 1) * nw], &v[nu..]);
                let r = self.r_off[j] + i;
                ist.lg[r] = st.lg[i] - gc;
                ist.ug[r] = st.ug[i] - gc;
                ist.soft[r] = st.soft[i];
                ist.rho[r] = st.rho[i];
                ist.wq[r] = st.wq[i];
            }
            if nx1 > 0 {
                let dst: &mut [f64] = if j + 1 < k1 {
                    &mut self.c[j + 1]
                } else {
                    &mut ist.b
                };
                dst.copy_from_slice(&st.b);
                kernels::gemv_n(&st.ba, nx1, nw, v, 1.0, dst);
            }
        }
        // Backward: self.v2 holds a_j+1 (empty after the block's last stage,
        // whose next state is the block problem's).
        let mut na = 0;
        for j in (k0..k1).rev() {
            let st = &ocp.stages[j];
            let (nu, nw, nx1) = (st.nu, st.nw(), st.nx1);
            let t = &mut self.v[..nw];
            t.copy_from_slice(&self.g[j]);
            if na > 0 {
                kernels::gemv_t(&st.ba, nx1, nw, &self.v2[..na], 1.0, t);
            }
            let uo = self.u_off[j];
            ist.lin[uo..uo + nu].copy_from_slice(&t[..nu]);
            na = nw - nu;
            self.v2[..na].copy_from_slice(&t[nu..]);
        }
        ist.lin[nub..].copy_from_slice(&self.v2[..na]);
    }

    /// The block problem from `ocp` (matrices only where they changed).
    pub(super) fn condense(&mut self, ocp: &Ocp) {
        self.obj0 = 0.0;
        for b in 0..self.blocks.len() {
            let (k0, k1) = self.blocks[b];
            let changed = (k0..k1).any(|j| {
                let st = &ocp.stages[j];
                !same_bits(&st.hess, &self.hess0[j])
                    || !same_bits(&st.ba, &self.ba0[j])
                    || !same_bits(&st.gt, &self.gt0[j])
            });
            if changed || !self.valid[b] {
                self.condense_matrices(ocp, b);
            }
            self.condense_vectors(ocp, b);
        }
    }

    /// The block problem's start from the stages' primal: each block's
    /// inputs and its first state.
    pub(super) fn load_start(&mut self, ocp: &Ocp, work: &[Work]) {
        for (b, &(k0, k1)) in self.blocks.iter().enumerate() {
            let nub = self.inner.ocp.stages[b].nu;
            let wb = self.inner.w_mut(b);
            for j in k0..k1 {
                let nu = ocp.stages[j].nu;
                wb[self.u_off[j]..self.u_off[j] + nu].copy_from_slice(&work[j].w[..nu]);
            }
            let nu0 = ocp.stages[k0].nu;
            wb[nub..].copy_from_slice(&work[k0].w[nu0..]);
        }
    }

    /// The stages' primal, row duals and dynamics multipliers from the block
    /// problem's solution.
    pub(super) fn expand(&mut self, ocp: &Ocp, work: &mut [Work]) {
        for (b, &(k0, k1)) in self.blocks.iter().enumerate() {
            let nub = self.inner.ocp.stages[b].nu;
            let wb = self.inner.w(b);
            // The states by the dynamics from the block's first state (the
            // same as `S_j W + c_j`, in `O(nx nw)` per stage).
            let nu0 = ocp.stages[k0].nu;
            work[k0].w[nu0..].copy_from_slice(&wb[nub..]);
            for j in k0..k1 {
                let st = &ocp.stages[j];
                let nu = st.nu;
                let (head, tail) = work.split_at_mut(j + 1);
                let wk = &mut head[j];
                wk.w[..nu].copy_from_slice(&wb[self.u_off[j]..self.u_off[j] + nu]);
                if j + 1 < k1 && st.nx1 > 0 {
                    let nu1 = ocp.stages[j + 1].nu;
                    let x1 = &mut tail[0].w[nu1..];
                    x1.copy_from_slice(&st.b);
                    kernels::gemv_n(&st.ba, st.nx1, st.nw(), &wk.w, 1.0, x1);
                }
                let rows = &self.inner.work[b].rows;
                for (i, row) in wk.rows.iter_mut().enumerate() {
                    *row = rows[self.r_off[j] + i];
                }
            }
            // The dynamics multipliers: the block's at its last stage, then
            // backwards from the stationarity of each next stage's states.
            let last = k1 - 1;
            work[last].pi.copy_from_slice(self.inner.pi(b));
            for j in (k0..last).rev() {
                let st1 = &ocp.stages[j + 1];
                let (nu1, nw1, nx11) = (st1.nu, st1.nw(), st1.nx1);
                let (head, tail) = work.split_at_mut(j + 1);
                let next = &tail[0];
                let r = &mut self.v[..nw1];
                r.copy_from_slice(&st1.lin);
                kernels::gemv_n(&st1.hess, nw1, nw1, &next.w, 1.0, r);
                for i in 0..st1.ng {
                    let d = next.rows[i].ll - next.rows[i].lu;
                    if d != 0.0 {
                        next.grow[i].axpy(-d, &st1.gt[i * nw1..(i + 1) * nw1], r);
                    }
                }
                if nx11 > 0 {
                    kernels::gemv_t(&st1.ba, nx11, nw1, &next.pi, 1.0, r);
                }
                head[j].pi.copy_from_slice(&r[nu1..]);
            }
        }
    }

    /// See [`Cond::obj0`].
    pub(super) fn objective_constant(&self) -> f64 {
        self.obj0
    }

    /// The solver on the block problem.
    pub(super) fn inner(&mut self) -> &mut RiccatiIpm {
        &mut self.inner
    }
}
