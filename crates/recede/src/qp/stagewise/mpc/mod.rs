//! The MPC problem in stagewise form and its solver.

use super::ipm::{RiccatiInfo, RiccatiIpm, RiccatiSettings};
use super::ocp::{Ocp, OcpStage};
use crate::check;
use crate::error::{MpcError, Result};
use crate::qp::QpStatus;
use crate::weights::{SoftPenalty, Weights};
use nalgebra::DMatrix;

mod nonlinear;
mod probe;
mod solve;
mod update;
pub use probe::{PROBE_FROM_HORIZON, PROBE_STAGES};
#[allow(unused_imports)]
pub use solve::*;
#[allow(unused_imports)]
pub use update::*;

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
    /// Interior-point iterations of the feasibility probe (0 without one;
    /// not in `iterations`, which counts those on the whole problem).
    pub probe_iterations: usize,
    /// The probe proved the hard problem infeasible, so the hard solve was
    /// skipped.
    pub probe_infeasible: bool,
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
    /// The short-horizon feasibility probe of a softened solve
    /// ([`probe`](self::probe)); `None` without soft output limits or on
    /// short horizons.
    probe: Option<probe::Probe>,
    settings: RiccatiSettings,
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
    /// The outcome of the last solve (`None` before the first).
    last_info: Option<StagewiseInfo>,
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
            probe: None,
            settings,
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
            last_info: None,
        };
        for k in 0..l.saturating_sub(1) {
            out.write_dynamics(k);
        }
        out.set_bounds(&problem.bounds)?;
        if problem.soft_outputs.is_some() && l >= PROBE_FROM_HORIZON {
            out.set_probe_stages(PROBE_STAGES)?;
        }
        Ok(out)
    }

    /// Sets the stages of the feasibility probe of a softened solve (see
    /// [`PROBE_STAGES`]; the default is that many from a horizon of
    /// [`PROBE_FROM_HORIZON`] when output limits are soft, else none); 0
    /// turns it off. The probe never changes a solution, only how quickly
    /// an infeasible hard problem is recognised.
    ///
    /// # Errors
    /// Those of the interior point's construction (none for valid sizes).
    pub fn set_probe_stages(&mut self, stages: usize) -> Result<()> {
        self.probe = if self.soft.is_some() {
            probe::Probe::new(&self.ipm, stages, self.settings)?
        } else {
            None
        };
        Ok(())
    }

    /// The outcome of the last [`StagewiseSolver::solve`] (`None` before
    /// the first), with the probe's iterations.
    pub fn last_info(&self) -> Option<StagewiseInfo> {
        self.last_info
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
}
