//! Constrained linear MPC (3.41-3.43): input, rate and output limits as a QP
//! in the decision variable of [`super::cost::Formulation`], with optional
//! soft output limits for the case the thesis notes after (3.43): a QP
//! without a solution when the current output is outside its limits.

use super::cost::Formulation;
use crate::check;
use crate::error::{MpcError, Result};
use crate::qp::{
    make_solver, Backend, ConstraintKind, ConstraintRef, DenseSettings, DenseSolver, QpProblem,
    QpSolver, QpStatus, SoftRow, SoftenedProblem,
};
use nalgebra::{DMatrix, DVector};

mod schedule;
pub use schedule::{BoundSchedule, PerStepChannels};

/// Limits of a constrained controller. An empty vector means "no limit";
/// otherwise one value per input (`u_*`, `du_*`) or output (`y_*`), held over
/// the horizon. Infinite entries are allowed and mean no limit.
///
/// Limits that change over the horizon (a different `y_min` at every
/// predicted step, beyond the thesis's constant `Ymin`, `Ymax` of (3.41)) are
/// set per control step with a [`BoundSchedule`]
/// ([`LinearMpc::set_bounds`](super::LinearMpc::set_bounds)); the channels
/// they may bound are declared here in [`Constraints::per_step`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Constraints {
    /// Input lower limits `Umin` (nu or empty).
    pub u_min: Vec<f64>,
    /// Input upper limits `Umax` (nu or empty).
    pub u_max: Vec<f64>,
    /// Move lower limits on `u(k+i) - u(k+i-1)` (nu or empty).
    pub du_min: Vec<f64>,
    /// Move upper limits (nu or empty).
    pub du_max: Vec<f64>,
    /// Output lower limits `Ymin` over the horizon (ny or empty).
    pub y_min: Vec<f64>,
    /// Output upper limits `Ymax` (ny or empty).
    pub y_max: Vec<f64>,
    /// Soften the output limits when the hard QP is infeasible (`None`: hard).
    pub soft_outputs: Option<SoftPenalty>,
    /// The QP backend (default: the built-in dual active-set solver).
    pub backend: Backend,
    /// Channels (besides those limited above) that a [`BoundSchedule`] may
    /// bound at individual predicted steps: the QP reserves a row for every
    /// step of each (default: none).
    pub per_step: PerStepChannels,
}

pub use crate::weights::SoftPenalty;

impl Constraints {
    /// Symmetric input limits `|u_j| <= limit_j`.
    pub fn input_limits(limit: &[f64]) -> Self {
        Constraints {
            u_min: limit.iter().map(|v| -v).collect(),
            u_max: limit.to_vec(),
            ..Default::default()
        }
    }

    /// Checks lengths against `nu`, `ny` and that no lower limit exceeds its upper.
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::Bounds`], [`MpcError::NonFinite`] (NaN).
    pub fn validate(&self, nu: usize, ny: usize) -> Result<()> {
        let pair = |what: &str, lo: &[f64], hi: &[f64], n: usize| -> Result<()> {
            for (side, v) in [("min", lo), ("max", hi)] {
                if !v.is_empty() && v.len() != n {
                    return Err(MpcError::dim(format!("{what}_{side}"), n, v.len()));
                }
            }
            let lo = expand(lo, n, f64::NEG_INFINITY);
            let hi = expand(hi, n, f64::INFINITY);
            check::bounds(what, &lo, &hi)
        };
        pair("u", &self.u_min, &self.u_max, nu)?;
        pair("du", &self.du_min, &self.du_max, nu)?;
        pair("y", &self.y_min, &self.y_max, ny)?;
        self.per_step.validate(nu, ny)?;
        if let Some(p) = self.soft_outputs {
            if !(p.l1.is_finite() && p.l1 >= 0.0 && p.quadratic.is_finite() && p.quadratic > 0.0) {
                return Err(MpcError::setting(
                    "soft_outputs",
                    format!("need l1 >= 0 and quadratic > 0, got {p:?}"),
                ));
            }
        }
        Ok(())
    }
}

fn expand(v: &[f64], n: usize, fill: f64) -> Vec<f64> {
    if v.is_empty() {
        vec![fill; n]
    } else {
        v.to_vec()
    }
}

fn tile(v: &[f64], n: usize, times: usize, fill: f64) -> DVector<f64> {
    let e = expand(v, n, fill);
    DVector::from_fn(n * times, |i, _| e[i % n])
}

/// The stage's solver: the built-in one from the least-squares matrix `M`
/// (`H = M'M`), any other backend from the problem.
fn make_stage_solver(
    backend: Backend,
    problem: &QpProblem,
    m: &DMatrix<f64>,
) -> Result<Box<dyn QpSolver>> {
    match backend {
        Backend::Builtin => Ok(Box::new(DenseSolver::from_least_squares(
            problem,
            m,
            DenseSettings::default(),
        )?)),
        other => make_solver(other, problem),
    }
}

/// What the last constrained solve did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct QpOutcome {
    /// Status of the QP whose solution was used.
    pub status: QpStatus,
    /// Iterations (hard plus soft attempt).
    pub iterations: usize,
    /// Number of output limits relaxed.
    pub relaxed: usize,
    /// Largest relaxation (output units).
    pub max_relaxation: f64,
}

impl QpOutcome {
    /// Records the outcome in a step's statistics (iterations add up over
    /// the linearisations of one nonlinear step).
    pub(crate) fn record(&self, stats: &mut crate::controller::SolveStats) {
        stats.iterations += self.iterations;
        stats.status = self.status;
        stats.relaxed = self.relaxed;
        stats.max_relaxation = self.max_relaxation;
    }
}

/// The QP of a constrained controller, with its workspace.
pub(crate) struct QpStage {
    solver: Box<dyn QpSolver>,
    /// The softened problem, its solver and its least-squares matrix
    /// `M_aug = [M 0; 0 diag(sqrt(quadratic))]` (`H_aug = M_aug' M_aug`).
    soft: Option<(SoftenedProblem, Box<dyn QpSolver>, DMatrix<f64>)>,
    /// `f = fe E + fx x + fu u(k-1)`.
    fe: DMatrix<f64>,
    fx: DMatrix<f64>,
    fu: DMatrix<f64>,
    plain: bool,
    /// `Gu = I` (the controls are the variables, offset by `Ux x`): input
    /// limits are simple bounds `u_lo - Ux x <= z <= u_hi - Ux x`.
    gu_identity: bool,
    out_rows: Vec<usize>,
    in_rows: Vec<usize>,
    rate_rows: Vec<usize>,
    gamma_ux: DMatrix<f64>,
    /// The limits of this step over the horizon (`l·ny`, `m·nu`): the
    /// static ones tiled, or a [`BoundSchedule`]'s.
    y_lo: DVector<f64>,
    y_hi: DVector<f64>,
    u_lo: DVector<f64>,
    u_hi: DVector<f64>,
    du_lo: DVector<f64>,
    du_hi: DVector<f64>,
    /// The static limits tiled over the horizon (what an empty field of a
    /// schedule, or no schedule, means).
    fixed: schedule::Tiled,
    /// Entries that have a row (or a simple bound): statically limited or
    /// declared in [`Constraints::per_step`].
    reserved: schedule::Reserved,
    h: DMatrix<f64>,
    a: DMatrix<f64>,
    // Per-step buffers.
    pub(crate) f: DVector<f64>,
    pub(crate) lb: DVector<f64>,
    pub(crate) ub: DVector<f64>,
    pub(crate) bl: DVector<f64>,
    pub(crate) bu: DVector<f64>,
    ux_x: DVector<f64>,
    gux_x: DVector<f64>,
    z_soft: Vec<f64>,
    relax: Vec<f64>,
    nu: usize,
    ny: usize,
    /// Time shift of the horizon between solves, in output (`applied ny`)
    /// and input (`applied nu`) entries.
    shift_y: usize,
    shift_u: usize,
    /// Hand the solver the shifted active set (time-local decision
    /// variables); off for a basis, see [`QpStage::without_active_set_shift`].
    shift_active: bool,
    /// Row of the QP of output entry `i` (`usize::MAX`: no row), and of input
    /// and rate entries.
    out_pos: Vec<usize>,
    in_pos: Vec<usize>,
    rate_pos: Vec<usize>,
    /// The last active set and its time-shifted image (capacity nz).
    active: Vec<ConstraintRef>,
    shifted: Vec<ConstraintRef>,
}

impl std::fmt::Debug for QpStage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("QpStage")
            .field("backend", &self.solver.name())
            .field("n", &self.solver.n())
            .field("rows", &self.solver.m())
            .field("soft", &self.soft.is_some())
            .finish()
    }
}

impl QpStage {
    pub(crate) fn new(
        form: &Formulation,
        c: &Constraints,
        l: usize,
        m: usize,
        applied: usize,
    ) -> Result<Self> {
        let nz = form.nz();
        let ny = form.g.nrows() / l;
        let nu = form.gu.nrows() / m;
        c.validate(nu, ny)?;
        let plain = form.is_plain();
        let gu_identity = crate::linalg::is_identity(&form.gu);
        let y_lo = tile(&c.y_min, ny, l, f64::NEG_INFINITY);
        let y_hi = tile(&c.y_max, ny, l, f64::INFINITY);
        let u_lo = tile(&c.u_min, nu, m, f64::NEG_INFINITY);
        let u_hi = tile(&c.u_max, nu, m, f64::INFINITY);
        let du_lo = tile(&c.du_min, nu, m, f64::NEG_INFINITY);
        let du_hi = tile(&c.du_max, nu, m, f64::INFINITY);
        let fixed = schedule::Tiled {
            y_lo: y_lo.clone(),
            y_hi: y_hi.clone(),
            u_lo: u_lo.clone(),
            u_hi: u_hi.clone(),
            du_lo: du_lo.clone(),
            du_hi: du_hi.clone(),
        };
        let reserved = schedule::Reserved::new(&fixed, &c.per_step, gu_identity, (nu, ny));
        // Output rows the controls can move (a zero row of G, e.g. y(k) with
        // D = 0, is either satisfied or infeasible whatever U is: dropped).
        let out_rows: Vec<usize> = (0..l * ny)
            .filter(|&i| reserved.y[i] && form.g.row(i).iter().any(|&v| v != 0.0))
            .collect();
        let in_rows: Vec<usize> = if gu_identity {
            Vec::new()
        } else {
            (0..m * nu).filter(|&i| reserved.u[i]).collect()
        };
        let rate_rows: Vec<usize> = (0..m * nu).filter(|&i| reserved.du[i]).collect();
        let gamma = super::condense::difference_matrix(nu, m);
        let gamma_gu = &gamma * &form.gu;
        let nrows = out_rows.len() + in_rows.len() + rate_rows.len();
        let mut a = DMatrix::zeros(nrows, nz);
        let mut r = 0;
        for &i in &out_rows {
            a.row_mut(r).copy_from(&form.g.row(i));
            r += 1;
        }
        for &i in &in_rows {
            a.row_mut(r).copy_from(&form.gu.row(i));
            r += 1;
        }
        for &i in &rate_rows {
            a.row_mut(r).copy_from(&gamma_gu.row(i));
            r += 1;
        }
        let mt = form.m.transpose();
        let h = form.h.clone();
        let (lb, ub) = if gu_identity {
            (u_lo.clone(), u_hi.clone())
        } else {
            (
                DVector::from_element(nz, f64::NEG_INFINITY),
                DVector::from_element(nz, f64::INFINITY),
            )
        };
        let problem = QpProblem {
            h: h.clone(),
            f: DVector::zeros(nz),
            a: a.clone(),
            bl: DVector::from_element(nrows, f64::NEG_INFINITY),
            bu: DVector::from_element(nrows, f64::INFINITY),
            lb: lb.clone(),
            ub: ub.clone(),
        };
        // The built-in solver factors H = M'M through the QR of M (condition
        // sqrt(cond H)): the plain condensed QP of an unstable plant stays
        // solvable at horizons where the formed H is numerically indefinite.
        let solver = make_stage_solver(c.backend, &problem, &form.m)?;
        let soft = match c.soft_outputs {
            Some(p) if !out_rows.is_empty() => {
                let rows: Vec<SoftRow> = (0..out_rows.len())
                    .map(|row| SoftRow {
                        row,
                        l1: p.l1,
                        quadratic: p.quadratic,
                    })
                    .collect();
                let sp = SoftenedProblem::new(&problem, &rows)?;
                // H_aug = blockdiag(H, diag(quadratic)) = M_aug' M_aug.
                let ns = rows.len();
                let mut m_aug = DMatrix::zeros(form.m.nrows() + ns, nz + ns);
                m_aug
                    .view_mut((0, 0), (form.m.nrows(), nz))
                    .copy_from(&form.m);
                for (k, r) in rows.iter().enumerate() {
                    m_aug[(form.m.nrows() + k, nz + k)] = r.quadratic.sqrt();
                }
                let s = make_stage_solver(c.backend, sp.problem(), &m_aug)?;
                Some((sp, s, m_aug))
            }
            _ => None,
        };
        let position = |rows: &[usize], len: usize, offset: usize| {
            let mut pos = vec![usize::MAX; len];
            for (r, &i) in rows.iter().enumerate() {
                pos[i] = offset + r;
            }
            pos
        };
        let out_pos = position(&out_rows, l * ny, 0);
        let in_pos = position(&in_rows, m * nu, out_rows.len());
        let rate_pos = position(&rate_rows, m * nu, out_rows.len() + in_rows.len());
        let n_out = out_rows.len();
        // The softened problem has the slacks after the n hard variables.
        let z_len = soft.as_ref().map_or(0, |(sp, _, _)| sp.problem().n());
        Ok(QpStage {
            solver,
            soft,
            fe: -(&mt * &form.be),
            fx: -(&mt * &form.bx),
            fu: -(&mt * &form.bu),
            plain,
            gu_identity,
            out_rows,
            in_rows,
            rate_rows,
            gamma_ux: &gamma * &form.ux,
            y_lo,
            y_hi,
            u_lo,
            u_hi,
            du_lo,
            du_hi,
            fixed,
            reserved,
            h,
            a,
            f: DVector::zeros(nz),
            lb,
            ub,
            bl: DVector::zeros(nrows),
            bu: DVector::zeros(nrows),
            ux_x: DVector::zeros(m * nu),
            gux_x: DVector::zeros(m * nu),
            z_soft: vec![0.0; z_len],
            relax: vec![0.0; n_out],
            nu,
            ny,
            shift_y: applied * ny,
            shift_u: applied * nu,
            shift_active: true,
            out_pos,
            in_pos,
            rate_pos,
            active: Vec::with_capacity(nz + nrows),
            shifted: Vec::with_capacity(nz + nrows),
        })
    }

    /// The shared QP matrices `(H, A)`.
    pub(crate) fn matrices(&self) -> (&DMatrix<f64>, &DMatrix<f64>) {
        (&self.h, &self.a)
    }

    /// The solver of the hard QP (tests read its solution and multipliers).
    #[cfg(test)]
    pub(crate) fn solver(&self) -> &dyn QpSolver {
        self.solver.as_ref()
    }

    /// The backend's name.
    pub(crate) fn backend(&self) -> &'static str {
        self.solver.name()
    }

    /// Keeps the solver's own previous working set instead of the shifted
    /// one. For a basis of the control history: the coefficients do not move
    /// with time as pulses do, and the shifted plan is only projected onto the
    /// basis, so the constraints active one step earlier are a poor guess.
    /// Measured on the pendulum (|x| <= 6 ft, l = m = 40, Legendre n = 10,
    /// table-4.3-basis): 61 QP iterations per step with the shifted set, 1.3
    /// with the previous one; n = 5, 15, 20, 30 within 30 % of each other.
    pub(crate) fn without_active_set_shift(mut self) -> Self {
        self.shift_active = false;
        self
    }

    /// Takes new `G` and `M` (and `H`) of `form` (same shapes and `Gu` as at
    /// construction; nonlinear MPC, whose sensitivities change every step):
    /// rebuilds `H`, the output rows of `A` and the maps to `f` in place and
    /// refactorises the solvers (the built-in one from the QR of `M`, so the
    /// formed `H` is never factorised). Output rows are those bounded at
    /// construction; a row of `G` that is zero in a step is left out of that
    /// step by [`QpStage::solve`]. Does not allocate.
    pub(crate) fn update_matrices(&mut self, form: &Formulation) -> Result<()> {
        self.update_matrices_factored(form, &form.m)
    }

    /// As [`QpStage::update_matrices`] with a Hessian `form.h` that is not
    /// `M'M` but `F'F` (`factor` with the rows of `M`; the quasi-Newton model
    /// of the Gauss-Newton loop): the linear term still comes from `M`.
    pub(crate) fn update_matrices_factored(
        &mut self,
        form: &Formulation,
        factor: &DMatrix<f64>,
    ) -> Result<()> {
        self.h.copy_from(&form.h);
        for (r, &i) in self.out_rows.iter().enumerate() {
            self.a.row_mut(r).copy_from(&form.g.row(i));
        }
        self.fe.gemm_tr(-1.0, &form.m, &form.be, 0.0);
        self.fx.gemm_tr(-1.0, &form.m, &form.bx, 0.0);
        self.fu.gemm_tr(-1.0, &form.m, &form.bu, 0.0);
        // The built-in solver refactorises from the QR of M, not from H.
        self.solver.update_least_squares(factor, &self.h, &self.a)?;
        if let Some((sp, s, m_aug)) = &mut self.soft {
            sp.update_matrices(&self.h, &self.a)?;
            m_aug
                .view_mut((0, 0), (factor.nrows(), factor.ncols()))
                .copy_from(factor);
            let p = sp.problem();
            s.update_least_squares(m_aug, &p.h, &p.a)?;
        }
        Ok(())
    }

    /// Maps the active set of the last solve one step ahead in time: the
    /// constraint on entry `i` of the horizon becomes the one on entry
    /// `i - shift`; constraints on the entries that leave the horizon are
    /// dropped. This is the active-set half of the shifted warm start (3.43).
    fn shift_active_set(&mut self) {
        self.solver.active_set_into(&mut self.active);
        self.shifted.clear();
        let n_out = self.out_rows.len();
        let n_in = self.in_rows.len();
        for c in &self.active {
            let moved = match c.kind {
                ConstraintKind::Bound => c.index.checked_sub(self.shift_u),
                ConstraintKind::Row => {
                    let r = c.index;
                    let (rows, pos, shift) = if r < n_out {
                        (&self.out_rows, &self.out_pos, self.shift_y)
                    } else if r < n_out + n_in {
                        (&self.in_rows, &self.in_pos, self.shift_u)
                    } else {
                        (&self.rate_rows, &self.rate_pos, self.shift_u)
                    };
                    let first = if r < n_out {
                        0
                    } else if r < n_out + n_in {
                        n_out
                    } else {
                        n_out + n_in
                    };
                    rows.get(r - first)
                        .and_then(|&i| i.checked_sub(shift))
                        .map(|i| pos[i])
                        .filter(|&p| p != usize::MAX)
                }
            };
            if let Some(index) = moved {
                self.shifted.push(ConstraintRef { index, ..*c });
            }
        }
    }

    /// Forms `f` and the bounds for this step and solves; writes `z`.
    /// `free = Psi x + Phi V`; does not allocate.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn solve(
        &mut self,
        e: &DVector<f64>,
        x: &DVector<f64>,
        u_prev: &DVector<f64>,
        free: &DVector<f64>,
        form: &Formulation,
        warm: &[f64],
        z: &mut DVector<f64>,
    ) -> Result<QpOutcome> {
        self.f.gemv(1.0, &self.fe, e, 0.0);
        self.f.gemv(1.0, &self.fu, u_prev, 1.0);
        if !self.plain {
            self.f.gemv(1.0, &self.fx, x, 1.0);
            self.ux_x.gemv(1.0, &form.ux, x, 0.0);
            self.gux_x.gemv(1.0, &self.gamma_ux, x, 0.0);
        }
        if self.gu_identity && !self.plain {
            for i in 0..self.lb.len() {
                self.lb[i] = self.u_lo[i] - self.ux_x[i];
                self.ub[i] = self.u_hi[i] - self.ux_x[i];
            }
        }
        let mut r = 0;
        for &i in &self.out_rows {
            if self.a.row(r).iter().all(|&v| v == 0.0) {
                // A row the controls cannot move this step (only possible
                // after `update_matrices`): satisfied or not whatever z is.
                self.bl[r] = f64::NEG_INFINITY;
                self.bu[r] = f64::INFINITY;
            } else {
                self.bl[r] = self.y_lo[i] - free[i];
                self.bu[r] = self.y_hi[i] - free[i];
            }
            r += 1;
        }
        for &i in &self.in_rows {
            self.bl[r] = self.u_lo[i] - self.ux_x[i];
            self.bu[r] = self.u_hi[i] - self.ux_x[i];
            r += 1;
        }
        for &i in &self.rate_rows {
            // Gamma U - T u(k-1) in [du_lo, du_hi], U = Ux x + Gu z.
            let prev = if i < self.nu { u_prev[i] } else { 0.0 };
            self.bl[r] = self.du_lo[i] + prev - self.gux_x[i];
            self.bu[r] = self.du_hi[i] + prev - self.gux_x[i];
            r += 1;
        }
        self.solver.update_linear(self.f.as_slice())?;
        self.solver.update_bounds(
            self.lb.as_slice(),
            self.ub.as_slice(),
            self.bl.as_slice(),
            self.bu.as_slice(),
        )?;
        self.solver.warm_start(warm);
        if self.shift_active {
            self.solver.set_active_set(&self.shifted);
        }
        let info = self.solver.solve();
        self.shift_active_set();
        let mut out = QpOutcome {
            status: info.status,
            iterations: info.iterations,
            relaxed: 0,
            max_relaxation: 0.0,
        };
        if info.status.is_solved() {
            z.copy_from_slice(self.solver.solution());
            return Ok(out);
        }
        if info.status == QpStatus::Infeasible {
            if let Some((sp, s, _)) = &mut self.soft {
                sp.update_linear(self.f.as_slice())?;
                sp.update_bounds(
                    self.lb.as_slice(),
                    self.ub.as_slice(),
                    self.bl.as_slice(),
                    self.bu.as_slice(),
                )?;
                sp.apply(s.as_mut())?;
                let si = s.solve();
                out.iterations += si.iterations;
                out.status = si.status;
                if si.status.is_solved() {
                    self.z_soft.copy_from_slice(s.solution());
                    sp.extract(&self.z_soft, z.as_mut_slice(), &mut self.relax);
                    // Slacks below 1e-9 are solver round-off, not relaxations.
                    out.relaxed = self.relax.iter().filter(|&&v| v > 1e-9).count();
                    out.max_relaxation = self.relax.iter().copied().fold(0.0, f64::max);
                    return Ok(out);
                }
            }
        }
        // No usable solution: keep the warm start (the shifted previous plan).
        z.copy_from_slice(warm);
        Ok(out)
    }
}
