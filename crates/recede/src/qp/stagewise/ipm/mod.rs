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
use super::ocp::{Ocp, OcpStage};
use crate::error::{MpcError, Result};
use crate::qp::QpStatus;

mod fixed;
mod newton;
mod pcond;
mod step;
#[allow(unused_imports)]
pub use newton::*;
#[allow(unused_imports)]
pub use step::*;

/// Largest [`RiccatiSettings::cond_block`]: a block of `M` stages is one
/// dense stage of `M nu + nx` variables, factorised in `O((M nu + nx)^3)`.
pub const MAX_COND_BLOCK: usize = 64;

/// Iterations at the centring floor without halving the residual after
/// which a solve stops with [`QpStatus::NumericalError`]: the residual
/// sits at the round-off floor of the steps above `tol` (seen on random
/// QPs at tol 1e-10, where the stationarity wanders between 3e-10 and
/// 1e-6 for the rest of the iteration budget instead of converging), so
/// the caller learns it in a few iterations instead of at `max_iter`, and
/// a partially condensed solve falls back to the stagewise one.
const FLOOR_STALL: usize = 8;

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
    /// With `Some(r)`, on a row with both bounds the slacks start at least
    /// `min(init, r (ug - lg))` (but not below `init / 100`) from
    /// their bound instead of `init` (multipliers `init / slack` as
    /// before). A start of `init` on a narrow row (the helicopter's roll
    /// limit of +-0.61 rad) puts both slacks far outside the row, and the
    /// near-active solves spend their first iterations undoing it: with
    /// `0.1` the realtime helicopter of issue 15 (l = 1500) takes at most 12
    /// instead of 16 iterations on a hard solve at tol 1e-9, 9 instead of 12
    /// at 1e-6 (sums 15-20 % lower). It is problem dependent: on the random
    /// problems of `tests/stagewise.rs` `0.1` takes 18 % more iterations and
    /// `0.05` fails to converge on one. Default `None` (the plain `init`).
    pub init_range: Option<f64>,
    /// With `Some(s0)`, a soft row's slack `s` starts at its violation plus
    /// `s0` (its multiplier where its stationarity holds, about the penalty
    /// `rho`). Default `None`: plus `init`. With `init_range: Some(0.1)`,
    /// `0.1` helps: the softened realtime helicopter steps of issue 15 took
    /// 18 / 14 / 13 instead of 22 / 19 / 14 soft iterations (l = 640 and
    /// 1500 at tol 1e-9, 1500 at 1e-6); alone it is a wash (18 / 20 / 13
    /// against 20 / 17 / 15 with the plain start).
    pub soft_init: Option<f64>,
    /// Stages per block of the partial condensing (see `pcond`): with `M >
    /// 1` the interior point runs on the problem of `ceil(N / M)` blocks,
    /// each with the inputs of `M` stages and the first state of the
    /// block, and the states inside the blocks are expanded afterwards
    /// (the same solution). `1` (the default): no condensing.
    pub cond_block: usize,
}

impl Default for RiccatiSettings {
    fn default() -> Self {
        RiccatiSettings {
            tol: 1e-9,
            max_iter: 100,
            step_fraction: 0.995,
            init: 1.0,
            init_range: None,
            soft_init: None,
            cond_block: 1,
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
        if let Some(r) = self.init_range {
            if !(r.is_finite() && r > 0.0) {
                return Err(MpcError::setting(
                    "init_range",
                    format!("must be finite and > 0, got {r}"),
                ));
            }
        }
        if self.cond_block == 0 || self.cond_block > MAX_COND_BLOCK {
            return Err(MpcError::setting(
                "cond_block",
                format!("must be in 1..={MAX_COND_BLOCK}, got {}", self.cond_block),
            ));
        }
        if let Some(s0) = self.soft_init {
            if !(s0.is_finite() && s0 > 0.0) {
                return Err(MpcError::setting(
                    "soft_init",
                    format!("must be finite and > 0, got {s0}"),
                ));
            }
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
    /// `1 / wsoft` with `wsoft = wq + zl + zu + ls / s` (the soft
    /// elimination weight) and the inverses of the slacks `tl`, `tu`, `s`
    /// (0 for an absent side), all set by `stage_weights` once per
    /// iteration so that the two right-hand sides and step recoveries of
    /// an iteration multiply instead of divide.
    iws: f64,
    itl: f64,
    itu: f64,
    is: f64,
    c: f64,
    gw: f64,
    rpl: f64,
    rpu: f64,
    rs: f64,
    rcl: f64,
    rcu: f64,
    rcs: f64,
}

/// The shape of a row `g = G_i w`: most rows of an MPC problem (input
/// limits, output limits on a measured state) have one nonzero, and their
/// products and updates are O(1) instead of O(nw).
#[derive(Debug, Clone, Copy)]
struct GRow {
    /// Column of the single nonzero, `usize::MAX` for a dense row.
    idx: usize,
    /// Its value.
    val: f64,
    /// Largest absolute entry of the row.
    max: f64,
}

impl GRow {
    fn of(g: &[f64]) -> Self {
        let max = g.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let mut nz = g.iter().enumerate().filter(|(_, v)| **v != 0.0);
        match (nz.next(), nz.next()) {
            (Some((j, &v)), None) => GRow {
                idx: j,
                val: v,
                max,
            },
            _ => GRow {
                idx: usize::MAX,
                val: 0.0,
                max,
            },
        }
    }

    /// `G_i x` (`gt` the row, `nw` entries).
    #[inline]
    fn dot(&self, gt: &[f64], x: &[f64]) -> f64 {
        if self.idx != usize::MAX {
            self.val * x[self.idx]
        } else {
            kernels::dot(gt, x)
        }
    }

    /// `y += a G_i'`.
    #[inline]
    fn axpy(&self, a: f64, gt: &[f64], y: &mut [f64]) {
        if self.idx != usize::MAX {
            y[self.idx] += a * self.val;
        } else {
            kernels::axpy(a, gt, y);
        }
    }
}

#[derive(Debug, Clone)]
struct Work {
    rows: Vec<Row>,
    grow: Vec<GRow>,
    w: Vec<f64>,
    dw: Vec<f64>,
    pi: Vec<f64>,
    pin: Vec<f64>,
    fac: Vec<f64>,
    /// `P_k = L L'` with `L` the state block of `fac` (`nx x nx`, both
    /// triangles).
    pxx: Vec<f64>,
    /// `BA'` (`nw x nx1`), for the fixed-shape stages: set at the start of
    /// each solve.
    bat: Vec<f64>,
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
    fn new(st: &OcpStage) -> Self {
        let (nu, nx, nx1, ng) = (st.nu, st.nx, st.nx1, st.ng);
        let nw = nu + nx;
        let v = |n: usize| vec![0.0; n];
        Work {
            rows: vec![Row::default(); ng],
            grow: (0..ng)
                .map(|i| GRow::of(&st.gt[i * nw..(i + 1) * nw]))
                .collect(),
            w: v(nw),
            dw: v(nw),
            pi: v(nx1),
            pin: v(nx1),
            fac: v(nw * nw),
            pxx: v(nx * nx),
            bat: v(nw * nx1),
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

/// The right-hand side of a [`RiccatiIpm::solve_lq`].
#[derive(Debug, Clone, Copy)]
enum Rhs {
    /// The Newton step: predictor (`None`) or corrector with the centring
    /// target `sigma mu` (linear terms formed during the solve).
    Newton(Option<f64>),
    /// The linear terms already in `ell` (refinement).
    Keep,
    /// A pure centring step to the target `sigma mu` (no second-order
    /// term; the safeguard of the corrector in `solve_stagewise`).
    Centring(f64),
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
    /// The partial condensing, when [`RiccatiSettings::cond_block`] > 1.
    cond: Option<pcond::Cond>,
}

#[inline]
fn has(v: f64) -> bool {
    v.is_finite()
}

impl RiccatiIpm {
    pub fn new(ocp: Ocp, settings: RiccatiSettings) -> Result<Self> {
        settings.validate()?;
        let work = ocp.stages.iter().map(Work::new).collect();
        let tt_len = ocp.stages.iter().map(|s| s.nx1 * s.nw()).max().unwrap_or(0);
        let cond = if settings.cond_block > 1 && ocp.stages.len() > 1 {
            Some(pcond::Cond::new(&ocp, settings.cond_block, settings)?)
        } else {
            None
        };
        Ok(RiccatiIpm {
            ocp,
            work,
            settings,
            soft_on: false,
            tt: vec![0.0; tt_len],
            ncomp: 0,
            cond,
        })
    }

    /// Re-reads the shape of stage `k`'s rows from `ocp.stages[k].gt` (the
    /// single-nonzero shortcut and the row maxima of the dual scaling are
    /// cached at construction): call after changing a stage's rows.
    pub fn refresh_rows(&mut self, k: usize) {
        let st = &self.ocp.stages[k];
        let nw = st.nw();
        for (i, g) in self.work[k].grow.iter_mut().enumerate() {
            *g = GRow::of(&st.gt[i * nw..(i + 1) * nw]);
        }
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
}

impl RiccatiIpm {
    /// Runs the interior-point method from the current primal (see
    /// [`RiccatiIpm::rollout`] for making it dynamically consistent).
    ///
    /// With partial condensing ([`RiccatiSettings::cond_block`]) the
    /// block problem is solved and expanded; when that ends in a numerical
    /// error the uncondensed problem is solved from the same start (the
    /// iterations of both counted). Condensing folds the rows on the states
    /// inside a block into dense rows over the block's inputs: near the end
    /// of a tight solve their barrier weights (1e13 and more) can leave the
    /// input pivots of the block's factorisation without a correct digit,
    /// where the stagewise factorisation of the same problem keeps them.
    pub fn solve(&mut self) -> RiccatiInfo {
        let mut blocked = 0;
        if let Some(mut cond) = self.cond.take() {
            cond.condense(&self.ocp);
            cond.load_start(&self.ocp, &self.work);
            let inner = cond.inner();
            inner.soft_on = self.soft_on;
            let info = inner.solve();
            if info.status != QpStatus::NumericalError {
                cond.expand(&self.ocp, &mut self.work);
                let objective = info.objective + cond.objective_constant();
                self.cond = Some(cond);
                return RiccatiInfo { objective, ..info };
            }
            blocked = info.iterations;
            self.cond = Some(cond);
        }
        let info = self.solve_stagewise();
        RiccatiInfo {
            iterations: info.iterations + blocked,
            ..info
        }
    }

    /// [`RiccatiIpm::solve`] on the stages themselves (no condensing).
    fn solve_stagewise(&mut self) -> RiccatiInfo {
        let s = self.settings;
        self.transpose_dynamics();
        self.init_duals();
        let (sd, sp) = self.scales();
        let mut stalls = 0;
        // Round-off floor: the residual the last halving reached and the
        // iterations since, counted while the complementarity sits at the
        // centring floor below (see `FLOOR_STALL`).
        let mut anchor = f64::INFINITY;
        let mut flat = 0;
        // The step of the previous iteration, taken in the residual pass.
        let mut pending: Option<f64> = None;
        for it in 0..s.max_iter {
            let r = self.residuals(pending.take());
            let res = self.scaled(&r, sd, sp);
            if !res.is_finite() {
                return self.info(QpStatus::NumericalError, it, res);
            }
            if res <= s.tol {
                return self.info(QpStatus::Solved, it, res);
            }
            // The centring target is kept above the complementarity the
            // tolerance needs (1e-2 of it): driving it further only inflates
            // the barrier weights (z = lambda / t ~ 1e20) until round-off
            // breaks the step.
            let mu_floor = if self.ncomp > 0 {
                1e-2 * s.tol * r.obj.abs().max(1.0) / self.ncomp as f64
            } else {
                0.0
            };
            if res < 0.5 * anchor {
                anchor = res;
                flat = 0;
            } else if r.mu <= 2.0 * mu_floor {
                flat += 1;
                if flat >= FLOOR_STALL {
                    return self.info(QpStatus::NumericalError, it, res);
                }
            }
            if r.lambda_max > 1e6 * sd && self.infeasibility_certificate() {
                return self.info(QpStatus::Infeasible, it, res);
            }
            // Factorisation and predictor (affine scaling) in one backward
            // pass, the predictor's slack and multiplier steps recovered on
            // the forward pass.
            let (zmax, a_aff) = match self.factorize_and_predict() {
                Ok(v) => v,
                Err(()) => return self.info(QpStatus::NumericalError, it, res),
            };
            let mu_aff = self.mu_after(a_aff);
            let sigma = if r.mu > 0.0 {
                (mu_aff / r.mu).clamp(0.0, 1.0).powi(3)
            } else {
                0.0
            };
            // Corrector (centring plus second-order term), centred no lower
            // than the floor.
            let smu = (sigma * r.mu).max(mu_floor);
            let target = Rhs::Newton(Some(smu));
            // Refinement only once the barrier weights are large enough to
            // cost digits (1e8: about half the digits of the factors); three
            // passes from 1e11, where one left the stationarity of a random
            // QP (seed 37 of tests/stagewise.rs, tol 1e-10) wandering between
            // 3e-10 and 1e-6 for the rest of the iteration budget; with
            // three it converges). Helicopter Q3 of the horizon bench at
            // tol 1e-9 never reaches 1e8 (counted over its recordings at l =
            // 160 and 640); the realtime experiment's helicopter, with its
            // soft roll rows, does in the last iterations, and the two extra
            // passes cost it 1.0 % of the instructions (callgrind, 241 steps
            // at l = 320: 4.010e9 against 3.971e9 with one pass).
            let mut a_max = self.direction(target, zmax);
            // Safeguard: once the iterate is feasible and stationary to the
            // tolerance, only the complementarity is left to reduce; when
            // the corrector's step would raise it (well above the centring
            // floor), its second-order term, from an affine step that went
            // nowhere, is the cause, and the pure centring step replaces
            // it. Without it Mehrotra's step can cycle: seen on the
            // realtime helicopter with `init` 0.1, period-4 cycles at mu ~
            // 0.02-0.06 with every other residual at round-off until the
            // iteration cap (3 probe solves of 100 iterations in 241 steps;
            // with it they end in 28-30). It never fires there at the
            // default `init` (iterations unchanged, counted over the 241
            // steps at l = 640 and 1500). Inside the tolerance because an
            // infeasible problem (tests/stagewise.rs) also raises the
            // complementarity on its way to the certificate.
            let feasible = (r.stat / sd.max(r.dual_scale))
                .max(r.eq / sp)
                .max(r.ineq / sp)
                <= s.tol;
            if feasible
                && r.mu > 1e2 * mu_floor
                && self.ncomp > 0
                && self.mu_after(s.step_fraction * a_max) > r.mu
            {
                a_max = self.direction(Rhs::Centring(smu), zmax);
            }
            let alpha = (s.step_fraction * a_max).min(1.0);
            if !alpha.is_finite() {
                return self.info(QpStatus::NumericalError, it, res);
            }
            stalls = if alpha < 1e-8 { stalls + 1 } else { 0 };
            if stalls >= 5 {
                self.residuals(Some(alpha));
                let st = if self.infeasibility_certificate() {
                    QpStatus::Infeasible
                } else {
                    QpStatus::NumericalError
                };
                return self.info(st, it + 1, res);
            }
            pending = Some(alpha);
        }
        let r = self.residuals(pending.take());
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

    /// The search direction for the right-hand side `rhs` and its largest
    /// step in `(0, 1]`, refined when the barrier weights (largest `zmax`)
    /// cost digits (see the comment at the call in `solve_stagewise`).
    fn direction(&mut self, rhs: Rhs, zmax: f64) -> f64 {
        if zmax > 1e8 {
            self.solve_lq(rhs, false);
            for _ in 0..if zmax > 1e11 { 3 } else { 1 } {
                self.refine();
            }
            self.recover()
        } else {
            self.solve_lq(rhs, true)
        }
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
