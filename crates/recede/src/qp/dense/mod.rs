//! The built-in dense QP solver: an exact dual active-set method
//! (Goldfarb & Idnani 1983, the algorithm of quadprog) for strictly convex QPs.
//!
//! # Method
//! Every constraint is written `n'x >= b`: a lower side `a'x >= lo` has
//! `n = a`, an upper side `a'x <= hi` has `n = -a`. Simple bounds are the same
//! with `a = e_j`; their normals are never formed (a product with `e_j` is a
//! lookup). The iterate is always *dual feasible*: `x` minimises the objective
//! on the affine set of the active constraints (taken as equalities) with
//! non-negative multipliers. Each outer iteration picks the most violated
//! constraint (violation scaled by `1/|a|`) and moves towards satisfying it,
//! dropping active constraints whose multiplier would turn negative (partial
//! steps) until it can be added (full step). When the violated constraint's
//! normal is a combination of active normals and no multiplier blocks, the
//! problem is primal infeasible. The objective rises strictly with every full
//! step, so in exact arithmetic the method cannot cycle; against round-off the
//! solver also switches to a smallest-index rule after repeated degenerate
//! steps and has an iteration limit.
//!
//! The linear algebra is in range-space form (see `factor.rs`): with
//! `H = L L'`, the vectors `m_k = L^{-1} a_k` of all constraints are formed
//! once per `H`, and the columns of their Gram matrix `K = [m_c' m_k]` the
//! first time a constraint is a candidate. A working-set change updates only
//! the triangular factor `R` of `N_W' H^{-1} N_W` (a column appended, or
//! Givens rotations of its rows), and the constraint values `a'x` follow a
//! step through `K`: an iteration costs O(q^2 + (n + m) q), and `x` is formed
//! (O(n^2)) and checked against all constraints when no violation is left.
//!
//! # Warm start
//! `R` depends only on `H` and the active normals, not on `f` or the
//! bounds. A solve therefore starts from the previous active set with its
//! factorisation as it is: it recomputes the equality-constrained minimiser and
//! multipliers on that set for the new `f` and bounds (O(n^2)), drops the
//! constraint with the most negative multiplier (if any) and repeats until the
//! multipliers are non-negative. That pair is a valid dual-feasible start, and
//! when the active set has not changed the solve ends after this one step and
//! one feasibility scan. After [`crate::qp::QpSolver::update_matrices`] the
//! previous active constraints are re-added in order to the new factorisation
//! (dependent ones are skipped). The primal hint [`crate::qp::QpSolver::warm_start`]
//! is ignored: a dual method cannot start from an arbitrary primal point, and
//! the active set already carries the information. A caller that knows how
//! the constraints move between solves (an MPC shifts its horizon by one
//! sample, so yesterday's row `i + ny` is today's row `i`) passes the mapped
//! set with [`crate::qp::QpSolver::set_active_set`]. [`DenseSolver::reset`] or
//! [`DenseSettings::warm_start`] `= false` give cold starts.

mod factor;
mod iterate;
mod jform;
mod jiterate;
mod kernel;
mod lsq;
mod settings;
mod values;

pub use settings::DenseSettings;

use super::{QpInfo, QpProblem, QpSolver};
use crate::check;
use crate::error::{MpcError, Result};
use factor::Factor;
use jform::JFactor;
use lsq::LsqWork;
use nalgebra::DMatrix;

/// Kind of a constraint: a simple bound on one variable or a general row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ConstraintKind {
    /// A simple bound `lb_j <= x_j <= ub_j`; the index is j.
    Bound,
    /// A general row `bl_i <= a_i' x <= bu_i`; the index is i.
    Row,
}

/// Which side of a two-sided constraint.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Side {
    /// The lower side (`lb` or `bl`).
    Lower,
    /// The upper side (`ub` or `bu`).
    Upper,
}

/// One side of one constraint of a [`QpProblem`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ConstraintRef {
    /// Bound or row.
    pub kind: ConstraintKind,
    /// Index of the variable (bound) or row.
    pub index: usize,
    /// Lower or upper side.
    pub side: Side,
}

/// Why the last solve returned [`QpStatus::Infeasible`](crate::qp::QpStatus::Infeasible).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Infeasibility {
    /// The violated constraint that could not be added: its normal is a
    /// combination of the active normals, with signs that certify that it
    /// contradicts them.
    pub constraint: ConstraintRef,
    /// Its violation at the last iterate (`lo - a'x` or `a'x - hi`, > 0), in
    /// the units of the constraint.
    pub violation: f64,
}

/// Preallocated vectors of one solve.
#[derive(Debug, Clone)]
struct Work {
    /// `d1 = R^{-T} N_W' H^{-1} n_p` in the leading q entries (n).
    d: Vec<f64>,
    /// Temporary (n).
    z: Vec<f64>,
    /// Dual step direction / multipliers being solved for (n).
    r: Vec<f64>,
    /// `b_W - N_W' x0` of the active set (n).
    w: Vec<f64>,
    /// `phi = L^{-1} f` (n).
    g: Vec<f64>,
}

/// Dense dual active-set QP solver (Goldfarb-Idnani); requires `H` positive
/// definite. See the [module docs](self) for the method and the warm start.
///
/// A solve does not allocate: all workspace is allocated in [`DenseSolver::new`].
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use recede::qp::{DenseSettings, DenseSolver, QpProblem, QpSolver};
/// // min 1/2 |x|^2 - x1 - x2  s.t.  x1 + x2 <= 1
/// let mut p = QpProblem::unconstrained(dmatrix![1.0, 0.0; 0.0, 1.0], dvector![-1.0, -1.0]);
/// p.a = dmatrix![1.0, 1.0];
/// p.bl = dvector![f64::NEG_INFINITY];
/// p.bu = dvector![1.0];
/// let mut s = DenseSolver::new(&p, DenseSettings::default())?;
/// assert!(s.solve().status.is_solved());
/// assert!((s.solution()[0] - 0.5).abs() < 1e-12);
/// assert!((s.multipliers()[2] - 0.5).abs() < 1e-12); // row multiplier, upper side
/// # Ok::<(), recede::MpcError>(())
/// ```
#[derive(Debug, Clone)]
pub struct DenseSolver {
    n: usize,
    m: usize,
    settings: DenseSettings,
    /// `H`, column-major n x n.
    h: Vec<f64>,
    /// `A` stored by rows: row i is `at[i n .. (i+1) n]`.
    at: Vec<f64>,
    /// `1 / |a_i|` (1 for a zero row).
    inv_norm: Vec<f64>,
    f: Vec<f64>,
    /// Lower sides, bounds then rows (n + m).
    lo: Vec<f64>,
    /// Upper sides, bounds then rows (n + m).
    hi: Vec<f64>,
    /// Rows with at least one finite side (capacity m).
    rows_used: Vec<usize>,
    /// Variables with at least one finite bound (capacity n).
    bounds_used: Vec<usize>,
    fac: Factor,
    /// The `J = L^{-T} Q` form, used instead when `L` is ill-conditioned.
    jfac: JFactor,
    /// Active constraints as ids `2 k + side` (side 0 lower, 1 upper), in the
    /// order of the columns of `R` (capacity n).
    active: Vec<usize>,
    /// Multipliers (>= 0 for inequalities) of `active`.
    u: Vec<f64>,
    /// Whether constraint k (either side) is active (n + m).
    is_active: Vec<bool>,
    /// Scratch for re-adding the active set after `update_matrices` (capacity n).
    prev: Vec<usize>,
    x: Vec<f64>,
    y: Vec<f64>,
    /// `a_k' x` of the finite constraints, bounds then rows (n + m): exact
    /// after a scan, updated along the steps of an iteration.
    ax: Vec<f64>,
    work: Work,
    infeasibility: Option<Infeasibility>,
    /// Workspace of [`DenseSolver::update_least_squares`].
    lsq: LsqWork,
}

impl DenseSolver {
    /// Builds the solver: validates the problem, checks that `H` is symmetric
    /// positive definite (Cholesky), copies the data and allocates all workspace.
    ///
    /// # Errors
    /// Those of [`QpProblem::validate`] and [`DenseSettings::validate`];
    /// [`MpcError::Weight`] if `H` is not symmetric or not positive definite.
    pub fn new(problem: &QpProblem, settings: DenseSettings) -> Result<Self> {
        Self::build(problem, settings, None)
    }

    pub(super) fn build(
        problem: &QpProblem,
        settings: DenseSettings,
        lower: Option<&[f64]>,
    ) -> Result<Self> {
        problem.validate()?;
        settings.validate()?;
        let (n, m) = (problem.n(), problem.m());
        let mut s = DenseSolver {
            n,
            m,
            settings,
            h: vec![0.0; n * n],
            at: vec![0.0; m * n],
            inv_norm: vec![1.0; m],
            f: problem.f.as_slice().to_vec(),
            lo: vec![0.0; n + m],
            hi: vec![0.0; n + m],
            rows_used: Vec::with_capacity(m),
            bounds_used: Vec::with_capacity(n),
            fac: Factor::new(n, m),
            jfac: JFactor::new(n),
            active: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            is_active: vec![false; n + m],
            prev: Vec::with_capacity(n),
            x: vec![0.0; n],
            y: vec![0.0; n + m],
            ax: vec![0.0; n + m],
            work: Work {
                d: vec![0.0; n],
                z: vec![0.0; n],
                r: vec![0.0; n],
                w: vec![0.0; n],
                g: vec![0.0; n],
            },
            infeasibility: None,
            lsq: LsqWork::default(),
        };
        s.set_matrices(&problem.h, &problem.a, lower)?;
        s.set_bounds(
            problem.lb.as_slice(),
            problem.ub.as_slice(),
            problem.bl.as_slice(),
            problem.bu.as_slice(),
        );
        Ok(s)
    }

    /// The settings in use.
    pub fn settings(&self) -> &DenseSettings {
        &self.settings
    }

    /// Forgets the active set: the next solve starts cold from the
    /// unconstrained minimiser.
    pub fn reset(&mut self) {
        self.fac.reset();
        if !self.fac.range_space() {
            self.jfac.reset();
        }
        self.active.clear();
        self.u.clear();
        self.is_active.iter_mut().for_each(|a| *a = false);
    }

    /// Diagnostic of the last solve if it returned [`QpStatus::Infeasible`](crate::qp::QpStatus::Infeasible).
    pub fn infeasibility_info(&self) -> Option<Infeasibility> {
        self.infeasibility
    }

    /// The active set of the last solve (constraints held as equalities).
    pub fn active_set(&self) -> impl Iterator<Item = ConstraintRef> + '_ {
        self.active.iter().map(|&c| self.constraint_ref(c))
    }

    /// The internal id `2 k + side` of a constraint (`None` if out of range).
    fn constraint_id(&self, c: &ConstraintRef) -> Option<usize> {
        let k = match c.kind {
            ConstraintKind::Bound if c.index < self.n => c.index,
            ConstraintKind::Row if c.index < self.m => self.n + c.index,
            _ => return None,
        };
        Some(2 * k + usize::from(c.side == Side::Upper))
    }

    fn constraint_ref(&self, c: usize) -> ConstraintRef {
        let k = c >> 1;
        let side = if c & 1 == 0 { Side::Lower } else { Side::Upper };
        if k < self.n {
            ConstraintRef {
                kind: ConstraintKind::Bound,
                index: k,
                side,
            }
        } else {
            ConstraintRef {
                kind: ConstraintKind::Row,
                index: k - self.n,
                side,
            }
        }
    }

    /// Checks and copies `H`, `A`; refactorises (or takes the given
    /// lower-triangular factor of `H`). Leaves the solver unchanged on error.
    pub(super) fn set_matrices(
        &mut self,
        h: &DMatrix<f64>,
        a: &DMatrix<f64>,
        lower: Option<&[f64]>,
    ) -> Result<()> {
        let (n, m) = (self.n, self.m);
        check::shape("QP Hessian H", h, n, n)?;
        check::finite_matrix("QP Hessian H", h)?;
        check::shape("QP constraint matrix A", a, m, n)?;
        check::finite_matrix("QP constraint matrix A", a)?;
        let hs = h.as_slice();
        let scale = h.amax().max(1.0);
        for jc in 0..n {
            for i in 0..jc {
                if (hs[jc * n + i] - hs[i * n + jc]).abs() > 1e-10 * scale {
                    return Err(MpcError::Weight {
                        what: "QP Hessian H".into(),
                        required: "positive definite".into(),
                        reason: format!("not symmetric at ({i}, {jc})"),
                    });
                }
            }
        }
        match lower {
            Some(l) => self.fac.set_lower(l),
            None => self.fac.factorize(hs),
        }
        .map_err(|e| MpcError::Weight {
            what: "QP Hessian H".into(),
            required: "positive definite (the built-in solver needs it)".into(),
            reason: if lower.is_some() {
                format!(
                    "diagonal entry {} of the QR factor of M is {:e}: M is numerically rank-deficient",
                    e.index,
                    e.pivot.sqrt()
                )
            } else {
                format!("Cholesky pivot {} is {:e}", e.index, e.pivot)
            },
        })?;
        self.h.copy_from_slice(hs);
        let asl = a.as_slice();
        for i in 0..m {
            let row = &mut self.at[i * n..(i + 1) * n];
            for (jc, v) in row.iter_mut().enumerate() {
                *v = asl[jc * m + i];
            }
            let norm = factor::dot(row, row).sqrt();
            self.inv_norm[i] = if norm > 0.0 { 1.0 / norm } else { 1.0 };
        }
        if self.fac.range_space() {
            // May switch to the J form (rows of very different scale).
            self.fac.set_rows(&self.at);
        }
        if !self.fac.range_space() {
            self.fac.forget_rows();
            self.jfac.set_from_upper(self.fac.linv_t());
        }
        Ok(())
    }

    /// Copies bounds (already validated) and refreshes the list of used rows.
    fn set_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) {
        let n = self.n;
        self.lo[..n].copy_from_slice(lb);
        self.hi[..n].copy_from_slice(ub);
        self.lo[n..].copy_from_slice(bl);
        self.hi[n..].copy_from_slice(bu);
        self.bounds_used.clear();
        for j in 0..n {
            if lb[j].is_finite() || ub[j].is_finite() {
                self.bounds_used.push(j);
            }
        }
        self.rows_used.clear();
        for i in 0..self.m {
            if bl[i].is_finite() || bu[i].is_finite() {
                self.rows_used.push(i);
            }
        }
    }

    /// Re-adds the constraints of `prev` to a fresh factorisation, skipping
    /// those that are now dependent or whose side is now infinite.
    fn readd_previous(&mut self) {
        self.prev.clear();
        self.prev.extend_from_slice(&self.active);
        self.readd_prev();
    }

    /// Resets and adds the constraints of `self.prev` in order, skipping
    /// repeated, dependent and infinite-sided ones.
    fn readd_prev(&mut self) {
        self.reset();
        for idx in 0..self.prev.len() {
            let c = self.prev[idx];
            if !self.side_finite(c) || self.is_active[c >> 1] || self.fac.q >= self.n {
                continue;
            }
            let added = if self.fac.range_space() {
                let d2 = self.probe::<false>(c);
                if let Some(d2) = d2 {
                    self.fac.append(&self.work.d, d2);
                }
                d2.is_some()
            } else {
                self.j_compute_d(c);
                let free = self.j_free_part().is_some();
                if free {
                    self.jfac.add(&mut self.work.d);
                }
                free
            };
            if added {
                self.active.push(c);
                self.u.push(0.0);
                self.is_active[c >> 1] = true;
            }
        }
    }
}

impl QpSolver for DenseSolver {
    fn name(&self) -> &'static str {
        "builtin"
    }

    fn n(&self) -> usize {
        self.n
    }

    fn m(&self) -> usize {
        self.m
    }

    fn update_linear(&mut self, f: &[f64]) -> Result<()> {
        check::len("QP linear term f", f, self.n)?;
        check::finite("QP linear term f", f)?;
        self.f.copy_from_slice(f);
        Ok(())
    }

    fn update_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) -> Result<()> {
        check::bounds_of_len("QP variable bounds", lb, ub, self.n)?;
        check::bounds_of_len("QP row bounds", bl, bu, self.m)?;
        self.set_bounds(lb, ub, bl, bu);
        Ok(())
    }

    fn update_matrices(&mut self, h: &DMatrix<f64>, a: &DMatrix<f64>) -> Result<()> {
        self.set_matrices(h, a, None)?;
        // the factorisation was reset to the empty set; rebuild the active one
        self.fac_active_lost();
        Ok(())
    }

    fn update_least_squares(
        &mut self,
        m: &DMatrix<f64>,
        h: &DMatrix<f64>,
        a: &DMatrix<f64>,
    ) -> Result<()> {
        DenseSolver::update_least_squares(self, m, h, a)
    }

    fn warm_start(&mut self, _x: &[f64]) {
        // Ignored by design: see the module docs.
    }

    fn active_set_into(&self, out: &mut Vec<ConstraintRef>) {
        out.clear();
        out.extend(self.active_set());
    }

    fn set_active_set(&mut self, active: &[ConstraintRef]) {
        // `prev` has capacity n; a working set never holds more than n
        // independent constraints, so longer hints are cut (no allocation).
        self.prev.clear();
        for c in active {
            if self.prev.len() == self.n {
                break;
            }
            if let Some(id) = self.constraint_id(c) {
                self.prev.push(id);
            }
        }
        self.readd_prev();
    }

    fn solve(&mut self) -> QpInfo {
        self.run()
    }

    fn solution(&self) -> &[f64] {
        &self.x
    }

    fn multipliers(&self) -> &[f64] {
        &self.y
    }
}

impl DenseSolver {
    /// After a refactorisation (`q = 0`) bring the active set back in.
    pub(super) fn fac_active_lost(&mut self) {
        if self.settings.warm_start {
            self.readd_previous();
        } else {
            self.reset();
        }
    }
}
