//! The MPC problem in stagewise form and its solver.

use super::ipm::{RiccatiInfo, RiccatiIpm, RiccatiSettings};
use super::ocp::{Ocp, OcpStage};
use crate::check;
use crate::error::{MpcError, Result};
use crate::linear::{SoftPenalty, Weights};
use crate::qp::QpStatus;
use nalgebra::DMatrix;

/// Largest horizon accepted (stages are allocated up front).
pub const MAX_HORIZON: usize = 1_000_000;

/// Per-stage bounds. Each vector is empty (no bound of that kind), one value
/// per component held over the horizon (`nu` or `ny` entries) or one value
/// per stage and component, stage-major (`m·nu` for `u` and `du`, `l·ny` for
/// `y`). Infinite entries mean no bound. Which components are bounded at all
/// is fixed when the solver is built: a later update may change any value of
/// a component that had a finite bound somewhere, and may make it infinite.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct StageBounds {
    /// Lower limits on `u_k`, `k < m`.
    pub u_min: Vec<f64>,
    /// Upper limits on `u_k`.
    pub u_max: Vec<f64>,
    /// Lower limits on the moves `u_k - u_{k-1}`, `k < m` (`u_{-1}` given).
    pub du_min: Vec<f64>,
    /// Upper limits on the moves.
    pub du_max: Vec<f64>,
    /// Lower limits on `y_k`, `k < l`.
    pub y_min: Vec<f64>,
    /// Upper limits on `y_k`.
    pub y_max: Vec<f64>,
}

/// Expands a bound vector to `stages·n` entries (`fill` for an empty one).
fn expand_into(
    what: &str,
    v: &[f64],
    n: usize,
    stages: usize,
    fill: f64,
    out: &mut [f64],
) -> Result<()> {
    if v.is_empty() {
        out.fill(fill);
    } else if v.len() == n {
        for (i, o) in out.iter_mut().enumerate() {
            *o = v[i % n];
        }
    } else if v.len() == n * stages {
        out.copy_from_slice(v);
    } else {
        return Err(MpcError::dim(
            what,
            format!("0, {n} (held) or {} (per stage)", n * stages),
            v.len(),
        ));
    }
    if let Some(i) = out.iter().position(|x| x.is_nan()) {
        return Err(MpcError::NonFinite {
            what: what.into(),
            index: format!("[{i}] (NaN)"),
        });
    }
    Ok(())
}

/// `lower <= upper` entry by entry (NaN already excluded); allocates only
/// for the error.
fn crossing(what: &str, lower: &[f64], upper: &[f64]) -> Result<()> {
    for (i, (&l, &u)) in lower.iter().zip(upper).enumerate() {
        if l > u {
            return Err(MpcError::Bounds {
                what: what.into(),
                index: i,
                lower: l,
                upper: u,
            });
        }
    }
    Ok(())
}

/// The linear MPC problem over a horizon, stage by stage (plain data):
///
/// ```text
/// x_{k+1} = A_k x_k + B_k u_k + c_k           k = 0..l-2, x_0 given
/// y_k     = C_k x_k + D_k u_k + e_k           k = 0..l-1
/// u_k     = u_{m-1}                           k >= m (move blocking)
/// minimise 1/2 sum_k (y_k - r_k)' Q (y_k - r_k)     (Q terminal at k = l-1)
///        + 1/2 sum_{k<m} u_k' R u_k + (u_k - u_{k-1})' S (u_k - u_{k-1})
/// ```
///
/// with per-stage limits on `u_k`, `u_k - u_{k-1}` (`k < m`) and `y_k`
/// ([`StageBounds`]), output limits optionally soft. This is the QP of
/// [`crate::linear::LinearMpc`] (3.15-3.30 with the limits 3.41-3.42) with
/// the states kept as variables: half its cost `J`, the same minimiser, and
/// the same soft-constraint penalty (`l1 s + 1/2 quadratic s^2` per relaxed
/// output limit, [`crate::qp::soft`]), so the same weights give the same
/// solution. As there, an output limit at `k = 0` whose row of `D_0` is zero
/// is left out (no control moves it). `c_k` and `e_k` (e.g. a disturbance
/// preview `Bd v_k`, `Dd v_k`, or a linearisation's offsets) are step data,
/// set on the solver.
#[derive(Debug, Clone, PartialEq)]
pub struct StagewiseProblem {
    /// Prediction horizon `l`: outputs `y_0..y_{l-1}`.
    pub horizon: usize,
    /// Control horizon `m <= l`: free inputs `u_0..u_{m-1}`, then held.
    pub control_horizon: usize,
    /// `A_k`: one matrix (time-invariant) or `l-1` (`A_0..A_{l-2}`).
    pub a: Vec<DMatrix<f64>>,
    /// `B_k`: one or `l-1`.
    pub b: Vec<DMatrix<f64>>,
    /// `C_k`: one or `l`.
    pub c: Vec<DMatrix<f64>>,
    /// `D_k`: one or `l`.
    pub d: Vec<DMatrix<f64>>,
    /// Cost weights (the controller's: `Q`, `R`, `S`, terminal `Q`, held-control scaling).
    pub weights: Weights,
    /// Limits at construction (see [`StageBounds`] for what may change later).
    pub bounds: StageBounds,
    /// Soften the output limits when the hard problem is infeasible.
    pub soft_outputs: Option<SoftPenalty>,
}

impl StagewiseProblem {
    /// A time-invariant problem `(A, B, C, D)` with `l = m = horizon`, no limits.
    pub fn lti(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        horizon: usize,
        weights: Weights,
    ) -> Self {
        StagewiseProblem {
            horizon,
            control_horizon: horizon,
            a: vec![a],
            b: vec![b],
            c: vec![c],
            d: vec![d],
            weights,
            bounds: StageBounds::default(),
            soft_outputs: None,
        }
    }

    /// `(nx, nu, ny)`.
    pub fn sizes(&self) -> (usize, usize, usize) {
        let nx = self.a.first().map_or(0, |a| a.nrows());
        let nu = self.b.first().map_or(0, |b| b.ncols());
        let ny = self.c.first().map_or(0, |c| c.nrows());
        (nx, nu, ny)
    }

    /// Checks sizes, shapes, finiteness, weights and bounds.
    ///
    /// # Errors
    /// [`MpcError::Setting`] (horizons, soft penalty), [`MpcError::Dimension`],
    /// [`MpcError::NonFinite`], [`MpcError::Bounds`], weight errors.
    pub fn validate(&self) -> Result<()> {
        let (l, m) = (self.horizon, self.control_horizon);
        if l == 0 || l > MAX_HORIZON {
            return Err(MpcError::setting(
                "horizon",
                format!("must be in 1..={MAX_HORIZON}, got {l}"),
            ));
        }
        if m == 0 || m > l {
            return Err(MpcError::setting(
                "control_horizon",
                format!("must be in 1..={l} (the horizon), got {m}"),
            ));
        }
        if self.a.is_empty() || self.b.is_empty() || self.c.is_empty() || self.d.is_empty() {
            return Err(MpcError::setting(
                "a/b/c/d",
                "each needs at least one matrix",
            ));
        }
        let (nx, nu, ny) = self.sizes();
        if nx == 0 || nu == 0 || ny == 0 || nx > 10_000 || nu > 10_000 || ny > 10_000 {
            return Err(MpcError::dim(
                "stagewise problem sizes (nx, nu, ny)",
                "each in 1..=10000",
                format!("({nx}, {nu}, {ny})"),
            ));
        }
        let count = |what: &str, n: usize, stages: usize| -> Result<()> {
            if n != 1 && n != stages {
                return Err(MpcError::dim(what, format!("1 or {stages}"), n));
            }
            Ok(())
        };
        let trans = (l - 1).max(1);
        count("A_k (number of matrices)", self.a.len(), trans)?;
        count("B_k (number of matrices)", self.b.len(), trans)?;
        count("C_k (number of matrices)", self.c.len(), l)?;
        count("D_k (number of matrices)", self.d.len(), l)?;
        for (k, a) in self.a.iter().enumerate() {
            check::shape(&format!("A_{k}"), a, nx, nx)?;
            check::finite_matrix(&format!("A_{k}"), a)?;
        }
        for (k, b) in self.b.iter().enumerate() {
            check::shape(&format!("B_{k}"), b, nx, nu)?;
            check::finite_matrix(&format!("B_{k}"), b)?;
        }
        for (k, c) in self.c.iter().enumerate() {
            check::shape(&format!("C_{k}"), c, ny, nx)?;
            check::finite_matrix(&format!("C_{k}"), c)?;
        }
        for (k, d) in self.d.iter().enumerate() {
            check::shape(&format!("D_{k}"), d, ny, nu)?;
            check::finite_matrix(&format!("D_{k}"), d)?;
        }
        self.weights.validate(ny, nu)?;
        if let Some(p) = self.soft_outputs {
            if !(p.l1.is_finite() && p.l1 >= 0.0 && p.quadratic.is_finite() && p.quadratic > 0.0) {
                return Err(MpcError::setting(
                    "soft_outputs",
                    format!("need l1 >= 0 and quadratic > 0, got {p:?}"),
                ));
            }
        }
        let mut lo = vec![0.0; l * ny.max(nu)];
        let mut hi = vec![0.0; l * ny.max(nu)];
        let b = &self.bounds;
        for (what, vlo, vhi, n, stages) in [
            ("u bounds", &b.u_min, &b.u_max, nu, m),
            ("du bounds", &b.du_min, &b.du_max, nu, m),
            ("y bounds", &b.y_min, &b.y_max, ny, l),
        ] {
            let len = n * stages;
            expand_into(what, vlo, n, stages, f64::NEG_INFINITY, &mut lo[..len])?;
            expand_into(what, vhi, n, stages, f64::INFINITY, &mut hi[..len])?;
            check::bounds(what, &lo[..len], &hi[..len])?;
        }
        Ok(())
    }
}

/// Outcome of a [`StagewiseSolver::solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StagewiseInfo {
    /// Status of the problem whose solution is reported (the soft one when
    /// the hard problem was infeasible and limits are soft).
    pub status: QpStatus,
    /// Interior-point iterations (hard plus soft attempt).
    pub iterations: usize,
    /// Objective `J/2` (plus slack penalties) at the returned point.
    pub objective: f64,
    /// Number of output limits relaxed (slack above 1e-9).
    pub relaxed: usize,
    /// Largest relaxation (output units).
    pub max_relaxation: f64,
    /// Whether the soft problem was solved (the hard one was infeasible).
    pub softened: bool,
}

/// Where the rows of a stage are.
#[derive(Debug, Clone)]
struct StageRows {
    /// Input components with a row (`k < m`).
    u: Vec<usize>,
    /// Move components with a row (`k < m`).
    du: Vec<usize>,
    /// Output components with a row.
    y: Vec<usize>,
}

/// The stagewise solver of a [`StagewiseProblem`]: the Riccati
/// interior-point method (see the module docs) with everything allocated
/// at construction. Step data is written with the `set_*` methods; a solve
/// does not allocate.
#[derive(Debug, Clone)]
pub struct StagewiseSolver {
    ipm: RiccatiIpm,
    l: usize,
    m: usize,
    nx: usize,
    nu: usize,
    ny: usize,
    aug: bool,
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    /// Output map of each stage: `y_k = yw_k w_k + yconst_k` (ny x nw).
    yw: Vec<Vec<f64>>,
    /// `yw_k' Q_k` (nw x ny), for the linear term.
    yq: Vec<Vec<f64>>,
    /// `C_0` (ny x nx) for the constant of stage 0.
    c0: DMatrix<f64>,
    s_weight: Option<DMatrix<f64>>,
    rows: Vec<StageRows>,
    bounded_u: Vec<bool>,
    bounded_du: Vec<bool>,
    bounded_y: Vec<bool>,
    soft: Option<SoftPenalty>,
    // Step data.
    x0: Vec<f64>,
    u_prev: Vec<f64>,
    reference: Vec<f64>,
    affine: Vec<f64>,
    offset: Vec<f64>,
    u_lo: Vec<f64>,
    u_hi: Vec<f64>,
    du_lo: Vec<f64>,
    du_hi: Vec<f64>,
    y_lo: Vec<f64>,
    y_hi: Vec<f64>,
    yconst: Vec<f64>,
    su: Vec<f64>,
    // Warm start and results.
    warm: Vec<f64>,
    /// The next solve starts from `warm` (inputs, states simulated) instead
    /// of the stage primal the last solve left.
    explicit_warm: bool,
    /// The last solve's primal is a usable start (it was solved).
    last_ok: bool,
    u_plan: Vec<f64>,
    x_traj: Vec<f64>,
    y_traj: Vec<f64>,
}

fn nw_of(k: usize, m: usize, nx: usize, nu: usize, aug: bool) -> (usize, usize) {
    let nuk = if k < m { nu } else { 0 };
    let nxk = if k == 0 {
        0
    } else if aug {
        nx + nu
    } else {
        nx
    };
    (nuk, nxk)
}

impl StagewiseSolver {
    /// Builds the solver (the stage matrices, rows and workspace).
    ///
    /// # Errors
    /// Those of [`StagewiseProblem::validate`] and [`RiccatiSettings::validate`].
    pub fn new(problem: &StagewiseProblem, settings: RiccatiSettings) -> Result<Self> {
        problem.validate()?;
        settings.validate()?;
        let (l, m) = (problem.horizon, problem.control_horizon);
        let (nx, nu, ny) = problem.sizes();
        let w = &problem.weights;
        let bnd = &problem.bounds;
        let any_finite = |lo: &[f64], hi: &[f64], n: usize, j: usize| -> bool {
            let f = |v: &[f64]| {
                if v.len() == n {
                    v[j].is_finite()
                } else {
                    v.iter().skip(j).step_by(n).any(|x| x.is_finite())
                }
            };
            f(lo) || f(hi)
        };
        let bounded_u: Vec<bool> = (0..nu)
            .map(|j| any_finite(&bnd.u_min, &bnd.u_max, nu, j))
            .collect();
        let bounded_du: Vec<bool> = (0..nu)
            .map(|j| any_finite(&bnd.du_min, &bnd.du_max, nu, j))
            .collect();
        let bounded_y: Vec<bool> = (0..ny)
            .map(|j| any_finite(&bnd.y_min, &bnd.y_max, ny, j))
            .collect();
        // The last input is carried in the state when a move penalty, a move
        // limit or move blocking needs it.
        let aug = w.s.is_some() || bounded_du.iter().any(|&v| v) || m < l;
        let at = |v: &[DMatrix<f64>], k: usize| v[k.min(v.len() - 1)].clone();
        let a: Vec<DMatrix<f64>> = (0..l.saturating_sub(1))
            .map(|k| at(&problem.a, k))
            .collect();
        let b: Vec<DMatrix<f64>> = (0..l.saturating_sub(1))
            .map(|k| at(&problem.b, k))
            .collect();
        let mut stages = Vec::with_capacity(l);
        let mut yw = Vec::with_capacity(l);
        let mut yq = Vec::with_capacity(l);
        let mut rows = Vec::with_capacity(l);
        let rw = &w.r;
        for k in 0..l {
            let (nuk, nxk) = nw_of(k, m, nx, nu, aug);
            let nwk = nuk + nxk;
            let nx1 = if k + 1 < l {
                nw_of(k + 1, m, nx, nu, aug).1
            } else {
                0
            };
            let ck = at(&problem.c, k);
            let dk = at(&problem.d, k);
            // Output map y = Yw w (+ const).
            let mut ywk = DMatrix::zeros(ny, nwk);
            if k == 0 {
                ywk.view_mut((0, 0), (ny, nu)).copy_from(&dk);
            } else {
                ywk.view_mut((0, nuk), (ny, nx)).copy_from(&ck);
                if k < m {
                    ywk.view_mut((0, 0), (ny, nu)).copy_from(&dk);
                } else {
                    ywk.view_mut((0, nuk + nx), (ny, nu)).copy_from(&dk);
                }
            }
            let qk = if k + 1 == l {
                w.q_terminal.as_ref().unwrap_or(&w.q)
            } else {
                &w.q
            };
            let yqk = ywk.transpose() * qk;
            let mut h = &yqk * &ywk;
            if k < m {
                let mut rk = rw.clone();
                if w.scale_held_control && l > m && k + 1 == m {
                    rk *= (l - m + 1) as f64;
                }
                let mut v = h.view_mut((0, 0), (nu, nu));
                v += &rk;
                if let Some(s) = &w.s {
                    // (u - p)' S (u - p); at k = 0, p = u_{-1} is data.
                    let mut v = h.view_mut((0, 0), (nu, nu));
                    v += s;
                    if k > 0 {
                        let po = nuk + nx;
                        let mut v = h.view_mut((po, po), (nu, nu));
                        v += s;
                        let mut v = h.view_mut((0, po), (nu, nu));
                        v -= s;
                        let mut v = h.view_mut((po, 0), (nu, nu));
                        v -= s;
                    }
                }
            }
            // Rows.
            let ru: Vec<usize> = if k < m {
                (0..nu).filter(|&j| bounded_u[j]).collect()
            } else {
                Vec::new()
            };
            let rdu: Vec<usize> = if k < m {
                (0..nu).filter(|&j| bounded_du[j]).collect()
            } else {
                Vec::new()
            };
            let ry: Vec<usize> = (0..ny)
                .filter(|&j| bounded_y[j] && (k > 0 || dk.row(j).iter().any(|&v| v != 0.0)))
                .collect();
            let ng = ru.len() + rdu.len() + ry.len();
            let mut st = OcpStage::zeros(nuk, nxk, nx1, ng);
            st.hess.copy_from_slice(h.as_slice());
            let mut r = 0;
            for &j in &ru {
                st.gt[r * nwk + j] = 1.0;
                r += 1;
            }
            for &j in &rdu {
                st.gt[r * nwk + j] = 1.0;
                if k > 0 {
                    st.gt[r * nwk + nuk + nx + j] = -1.0;
                }
                r += 1;
            }
            for &j in &ry {
                for c in 0..nwk {
                    st.gt[r * nwk + c] = ywk[(j, c)];
                }
                if let Some(p) = problem.soft_outputs {
                    st.soft[r] = true;
                    st.rho[r] = p.l1;
                    st.wq[r] = p.quadratic;
                }
                r += 1;
            }
            stages.push(st);
            yw.push(ywk.as_slice().to_vec());
            yq.push(yqk.as_slice().to_vec());
            rows.push(StageRows {
                u: ru,
                du: rdu,
                y: ry,
            });
        }
        let ipm = RiccatiIpm::new(Ocp { stages }, settings)?;
        let mut out = StagewiseSolver {
            ipm,
            l,
            m,
            nx,
            nu,
            ny,
            aug,
            a,
            b,
            yw,
            yq,
            c0: at(&problem.c, 0),
            s_weight: w.s.clone(),
            rows,
            bounded_u,
            bounded_du,
            bounded_y,
            soft: problem.soft_outputs,
            x0: vec![0.0; nx],
            u_prev: vec![0.0; nu],
            reference: vec![0.0; l * ny],
            affine: vec![0.0; l.saturating_sub(1) * nx],
            offset: vec![0.0; l * ny],
            u_lo: vec![0.0; m * nu],
            u_hi: vec![0.0; m * nu],
            du_lo: vec![0.0; m * nu],
            du_hi: vec![0.0; m * nu],
            y_lo: vec![0.0; l * ny],
            y_hi: vec![0.0; l * ny],
            yconst: vec![0.0; l * ny],
            su: vec![0.0; nu],
            warm: vec![0.0; m * nu],
            explicit_warm: false,
            last_ok: false,
            u_plan: vec![0.0; m * nu],
            x_traj: vec![0.0; l * nx],
            y_traj: vec![0.0; l * ny],
        };
        for k in 0..l.saturating_sub(1) {
            out.write_dynamics(k);
        }
        out.set_bounds(&problem.bounds)?;
        Ok(out)
    }

    /// `(l, m, nx, nu, ny)`.
    pub fn sizes(&self) -> (usize, usize, usize, usize, usize) {
        (self.l, self.m, self.nx, self.nu, self.ny)
    }

    /// Whether the previous input is carried in the stage state (a move
    /// penalty or limit, or `m < l`).
    pub fn carries_last_input(&self) -> bool {
        self.aug
    }

    fn write_dynamics(&mut self, k: usize) {
        let (nx, nu, m) = (self.nx, self.nu, self.m);
        let st = &mut self.ipm.ocp.stages[k];
        let (nuk, nwk, nx1) = (st.nu, st.nw(), st.nx1);
        st.ba.fill(0.0);
        let (a, b) = (&self.a[k], &self.b[k]);
        let mut set = |r: usize, c: usize, v: f64| st.ba[r + c * nx1] = v;
        // u columns (or p columns when held) get B; x columns get A.
        let ucol = if k < m { 0 } else { nwk - nu };
        for c in 0..nu {
            for r in 0..nx {
                set(r, ucol + c, b[(r, c)]);
            }
            if self.aug {
                set(nx + c, ucol + c, 1.0);
            }
        }
        if k > 0 {
            for c in 0..nx {
                for r in 0..nx {
                    set(r, nuk + c, a[(r, c)]);
                }
            }
        }
        self.write_affine(k);
    }

    fn write_affine(&mut self, k: usize) {
        let nx = self.nx;
        let st = &mut self.ipm.ocp.stages[k];
        st.b.fill(0.0);
        st.b[..nx].copy_from_slice(&self.affine[k * nx..(k + 1) * nx]);
        if k == 0 {
            let a = &self.a[0];
            for r in 0..nx {
                let mut v = 0.0;
                for c in 0..nx {
                    v += a[(r, c)] * self.x0[c];
                }
                st.b[r] += v;
            }
        }
    }

    /// Replaces `A_k`, `B_k` of the transition `k -> k+1` (`k < l-1`), e.g.
    /// from a linearisation along a trajectory. Does not allocate.
    ///
    /// # Errors
    /// [`MpcError::Setting`] for `k` out of range, [`MpcError::Dimension`],
    /// [`MpcError::NonFinite`].
    pub fn set_dynamics(&mut self, k: usize, a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<()> {
        if k + 1 >= self.l {
            return Err(MpcError::setting(
                "stage",
                format!("transition {k} out of range 0..{}", self.l - 1),
            ));
        }
        check::shape("A_k", a, self.nx, self.nx)?;
        check::finite_matrix("A_k", a)?;
        check::shape("B_k", b, self.nx, self.nu)?;
        check::finite_matrix("B_k", b)?;
        self.a[k].copy_from(a);
        self.b[k].copy_from(b);
        self.write_dynamics(k);
        Ok(())
    }

    /// Sets the state offsets `c_k` of the dynamics, `(l-1)·nx` entries
    /// stage-major (empty: zero).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_affine(&mut self, c: &[f64]) -> Result<()> {
        if c.is_empty() {
            self.affine.fill(0.0);
        } else {
            check::len("state offsets c_k", c, self.affine.len())?;
            check::finite("state offsets c_k", c)?;
            self.affine.copy_from_slice(c);
        }
        for k in 0..self.l.saturating_sub(1) {
            self.write_affine(k);
        }
        Ok(())
    }

    /// Sets the output offsets `e_k`, `l·ny` entries (empty: zero).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_output_offset(&mut self, e: &[f64]) -> Result<()> {
        if e.is_empty() {
            self.offset.fill(0.0);
        } else {
            check::len("output offsets e_k", e, self.offset.len())?;
            check::finite("output offsets e_k", e)?;
            self.offset.copy_from_slice(e);
        }
        Ok(())
    }

    /// Sets the initial state `x_0` and the previous input `u_{-1}`.
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_initial(&mut self, x0: &[f64], u_prev: &[f64]) -> Result<()> {
        check::len("state x", x0, self.nx)?;
        check::finite("state x", x0)?;
        check::len("previous control u(k-1)", u_prev, self.nu)?;
        check::finite("previous control u(k-1)", u_prev)?;
        self.x0.copy_from_slice(x0);
        self.u_prev.copy_from_slice(u_prev);
        if self.l > 1 {
            self.write_affine(0);
        }
        Ok(())
    }

    /// Sets the reference: `ny` entries (held) or `l·ny` (one per stage).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_reference(&mut self, r: &[f64]) -> Result<()> {
        let ny = self.ny;
        if r.len() == ny {
            for k in 0..self.l {
                self.reference[k * ny..(k + 1) * ny].copy_from_slice(r);
            }
        } else if r.len() == self.l * ny {
            self.reference.copy_from_slice(r);
        } else {
            return Err(MpcError::dim(
                "reference",
                format!("{ny} (held) or {} (l·ny)", self.l * ny),
                r.len(),
            ));
        }
        check::finite("reference", r)?;
        Ok(())
    }

    /// Sets the limits. A finite limit on a component that had none at
    /// construction is an error (its rows do not exist).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`] (NaN),
    /// [`MpcError::Bounds`], [`MpcError::Setting`] (name `bounds`).
    pub fn set_bounds(&mut self, b: &StageBounds) -> Result<()> {
        let (l, m, nu, ny) = (self.l, self.m, self.nu, self.ny);
        let ninf = f64::NEG_INFINITY;
        let inf = f64::INFINITY;
        expand_into("u_min", &b.u_min, nu, m, ninf, &mut self.u_lo)?;
        expand_into("u_max", &b.u_max, nu, m, inf, &mut self.u_hi)?;
        expand_into("du_min", &b.du_min, nu, m, ninf, &mut self.du_lo)?;
        expand_into("du_max", &b.du_max, nu, m, inf, &mut self.du_hi)?;
        expand_into("y_min", &b.y_min, ny, l, ninf, &mut self.y_lo)?;
        expand_into("y_max", &b.y_max, ny, l, inf, &mut self.y_hi)?;
        crossing("u bounds", &self.u_lo, &self.u_hi)?;
        crossing("du bounds", &self.du_lo, &self.du_hi)?;
        crossing("y bounds", &self.y_lo, &self.y_hi)?;
        for (what, lo, hi, n, has) in [
            ("u", &self.u_lo, &self.u_hi, nu, &self.bounded_u),
            ("du", &self.du_lo, &self.du_hi, nu, &self.bounded_du),
            ("y", &self.y_lo, &self.y_hi, ny, &self.bounded_y),
        ] {
            for (i, (a, b)) in lo.iter().zip(hi.iter()).enumerate() {
                if (a.is_finite() || b.is_finite()) && !has[i % n] {
                    return Err(MpcError::setting(
                        "bounds",
                        format!(
                            "{what} component {} at stage {} is bounded but had no limit when the solver was built",
                            i % n,
                            i / n
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Supplies the input plan (`m·nu`) the next solve starts from; the
    /// states follow by simulation. For an unstable plant over a long
    /// horizon the simulated states grow without bound: prefer the default,
    /// the previous solution shifted by [`StagewiseSolver::shift_warm_start`].
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn warm_start(&mut self, u: &[f64]) -> Result<()> {
        check::len("warm start (m·nu inputs)", u, self.warm.len())?;
        check::finite("warm start (m·nu inputs)", u)?;
        self.warm.copy_from_slice(u);
        self.explicit_warm = true;
        Ok(())
    }

    /// Forgets the previous solution: the next solve starts cold (zero
    /// inputs and states) unless [`StagewiseSolver::warm_start`] supplies a
    /// plan.
    pub fn cold_start(&mut self) {
        self.last_ok = false;
    }

    /// Shifts the previous solution (inputs and states, stage by stage) by
    /// `n` stages, holding the last stage, as the start of the next solve:
    /// the shifted warm start of 3.43 on the whole primal, so the dynamics
    /// hold except at the new initial state and the end. After a solve that
    /// did not succeed the next one starts cold (zero inputs and states).
    pub fn shift_warm_start(&mut self, n: usize) {
        if !self.last_ok {
            return;
        }
        let (l, nx, nu, aug) = (self.l, self.nx, self.nu, self.aug);
        let np = if aug { nu } else { 0 };
        for k in 0..l {
            let j = (k + n).min(l - 1);
            if j == k {
                continue;
            }
            let (nuk, nuj) = (self.ipm.ocp.stages[k].nu, self.ipm.ocp.stages[j].nu);
            let (dst, src) = self.ipm.w_pair(k, j);
            if nuk > 0 {
                // u_k from u_j, or from the held input p_j (j >= m).
                let from = if nuj > 0 { 0 } else { nx };
                if nuj > 0 || aug {
                    dst[..nu].copy_from_slice(&src[from..from + nu]);
                }
            }
            if k > 0 {
                dst[nuk..nuk + nx + np].copy_from_slice(&src[nuj..nuj + nx + np]);
            }
        }
    }

    /// Writes the per-step linear terms and row bounds into the stages.
    fn load(&mut self) {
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

    fn start_from_warm(&mut self) {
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
        let hard = self.ipm.solve();
        let mut info = StagewiseInfo {
            status: hard.status,
            iterations: hard.iterations,
            objective: hard.objective,
            relaxed: 0,
            max_relaxation: 0.0,
            softened: false,
        };
        if hard.status == QpStatus::Infeasible && self.soft.is_some() {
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
        info
    }

    fn extract(&mut self) {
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
            super::kernels::gemv_n(&self.yw[k], ny, nwk, w, 1.0, y);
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

    fn row_multipliers(&self, k: usize, first: usize, comps: &[usize], out: &mut [f64]) {
        out.fill(0.0);
        for (r, &j) in comps.iter().enumerate() {
            out[j] = self.ipm.row_multiplier(k, first + r);
        }
    }
}
