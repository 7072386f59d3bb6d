//! The Clarabel interior-point backend (cargo feature `clarabel`): the
//! reference solver the built-in one is checked against.
//!
//! Conversion to Clarabel's conic form `A_c x + s = b, s in K`: an equality
//! (equal finite sides) gives a row `a' x + s = b` in the zero cone; a finite
//! upper side `a' x <= hi` a row `a` with `b = hi` in the non-negative cone, a
//! finite lower side `a' x >= lo` a row `-a` with `b = -lo`. Infinite sides
//! are dropped. The multiplier of a side is `y = sign z`, which matches
//! [`QpSolver::multipliers`]'s convention.
//!
//! An interior-point method has no useful warm start, and which sides are
//! finite may change with every [`QpSolver::update_bounds`], so each solve
//! rebuilds the Clarabel solver from the stored data; the upper triangle of
//! `H` in CSC form is built once (and again on [`QpSolver::update_matrices`]).

use super::{QpInfo, QpProblem, QpSolver, QpStatus};
use crate::check;
use crate::error::{MpcError, Result};
use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSolver, IPSolver, SolverStatus, SupportedConeT};
use nalgebra::DMatrix;

/// Settings of [`ClarabelSolver`] (a subset of Clarabel's).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct ClarabelSettings {
    /// Absolute and relative duality-gap tolerance and feasibility tolerance
    /// (`tol_gap_abs`, `tol_gap_rel`, `tol_feas`). Default `1e-8`, Clarabel's
    /// own default, so that benchmarks compare it as users run it; tighten it
    /// when Clarabel serves as a reference solution.
    pub tol: f64,
    /// Iteration limit. Default `200`.
    pub max_iter: u32,
    /// Print Clarabel's progress. Default `false`.
    pub verbose: bool,
}

impl Default for ClarabelSettings {
    fn default() -> Self {
        ClarabelSettings {
            tol: 1e-8,
            max_iter: 200,
            verbose: false,
        }
    }
}

impl ClarabelSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`MpcError::Setting`] if `tol` is not in `(0, 1)` or `max_iter` is 0.
    pub fn validate(&self) -> Result<()> {
        if !(self.tol > 0.0 && self.tol < 1.0) {
            return Err(MpcError::setting(
                "tol",
                format!("must be in (0, 1), got {}", self.tol),
            ));
        }
        if self.max_iter == 0 {
            return Err(MpcError::setting("max_iter", "must be positive"));
        }
        Ok(())
    }

    fn to_clarabel(self) -> DefaultSettings<f64> {
        DefaultSettings {
            verbose: self.verbose,
            max_iter: self.max_iter,
            tol_gap_abs: self.tol,
            tol_gap_rel: self.tol,
            tol_feas: self.tol,
            tol_ktratio: self.tol.sqrt().min(1e-6),
            ..DefaultSettings::default()
        }
    }
}

/// [`QpSolver`] backed by Clarabel (conic interior point). See the module docs.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use recede::qp::{ClarabelSettings, ClarabelSolver, QpProblem, QpSolver};
/// let mut p = QpProblem::unconstrained(dmatrix![1.0], dvector![-2.0]);
/// p.ub[0] = 1.0;
/// let mut s = ClarabelSolver::new(&p, ClarabelSettings::default())?;
/// assert!(s.solve().status.is_solved());
/// assert!((s.solution()[0] - 1.0).abs() < 1e-7);
/// # Ok::<(), recede::MpcError>(())
/// ```
#[derive(Debug, Clone)]
pub struct ClarabelSolver {
    problem: QpProblem,
    settings: ClarabelSettings,
    p_upper: CscMatrix<f64>,
    x: Vec<f64>,
    y: Vec<f64>,
}

/// Upper triangle of a symmetric dense matrix in CSC form (zeros dropped).
fn upper_csc(h: &DMatrix<f64>) -> CscMatrix<f64> {
    let n = h.nrows();
    let mut colptr = Vec::with_capacity(n + 1);
    let mut rowval = Vec::new();
    let mut nzval = Vec::new();
    colptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            let v = h[(i, j)];
            if v != 0.0 {
                rowval.push(i);
                nzval.push(v);
            }
        }
        colptr.push(rowval.len());
    }
    CscMatrix::new(n, n, colptr, rowval, nzval)
}

/// One conic row: constraint k (bound if < n, else row k - n), sign of its normal.
#[derive(Clone, Copy)]
struct ConicRow {
    k: usize,
    sign: f64,
    b: f64,
}

impl ClarabelSolver {
    /// Copies and validates the problem (Clarabel accepts a semi-definite `H`).
    ///
    /// # Errors
    /// Those of [`QpProblem::validate`] and [`ClarabelSettings::validate`].
    pub fn new(problem: &QpProblem, settings: ClarabelSettings) -> Result<Self> {
        problem.validate()?;
        settings.validate()?;
        let (n, m) = (problem.n(), problem.m());
        Ok(ClarabelSolver {
            p_upper: upper_csc(&problem.h),
            problem: problem.clone(),
            settings,
            x: vec![0.0; n],
            y: vec![0.0; n + m],
        })
    }

    /// The conic rows of the current bounds: equalities first (zero cone), then inequalities.
    fn conic_rows(&self) -> (Vec<ConicRow>, usize) {
        let p = &self.problem;
        let n = p.n();
        let side = |k: usize| {
            if k < n {
                (p.lb[k], p.ub[k])
            } else {
                (p.bl[k - n], p.bu[k - n])
            }
        };
        let mut eq = Vec::new();
        let mut ineq = Vec::new();
        for k in 0..n + p.m() {
            let (lo, hi) = side(k);
            if lo == hi {
                eq.push(ConicRow {
                    k,
                    sign: 1.0,
                    b: hi,
                });
                continue;
            }
            if hi.is_finite() {
                ineq.push(ConicRow {
                    k,
                    sign: 1.0,
                    b: hi,
                });
            }
            if lo.is_finite() {
                ineq.push(ConicRow {
                    k,
                    sign: -1.0,
                    b: -lo,
                });
            }
        }
        let neq = eq.len();
        eq.extend(ineq);
        (eq, neq)
    }

    fn run(&mut self) -> QpInfo {
        let p = &self.problem;
        let n = p.n();
        let (rows, neq) = self.conic_rows();
        let mc = rows.len();
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::new();
        let mut nzval = Vec::new();
        colptr.push(0);
        for j in 0..n {
            for (r, row) in rows.iter().enumerate() {
                let v = if row.k < n {
                    if row.k == j {
                        row.sign
                    } else {
                        0.0
                    }
                } else {
                    row.sign * p.a[(row.k - n, j)]
                };
                if v != 0.0 {
                    rowval.push(r);
                    nzval.push(v);
                }
            }
            colptr.push(rowval.len());
        }
        let a = CscMatrix::new(mc, n, colptr, rowval, nzval);
        let b: Vec<f64> = rows.iter().map(|r| r.b).collect();
        let mut cones = Vec::new();
        if neq > 0 {
            cones.push(SupportedConeT::ZeroConeT(neq));
        }
        if mc > neq {
            cones.push(SupportedConeT::NonnegativeConeT(mc - neq));
        }
        let solver = DefaultSolver::new(
            &self.p_upper,
            p.f.as_slice(),
            &a,
            &b,
            &cones,
            self.settings.to_clarabel(),
        );
        let Ok(mut solver) = solver else {
            return QpInfo {
                status: QpStatus::NumericalError,
                iterations: 0,
                objective: f64::NAN,
            };
        };
        solver.solve();
        let sol = &solver.solution;
        self.x.copy_from_slice(&sol.x);
        self.y.iter_mut().for_each(|v| *v = 0.0);
        for (row, z) in rows.iter().zip(&sol.z) {
            self.y[row.k] += row.sign * z;
        }
        let status = match sol.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                QpStatus::Unbounded
            }
            SolverStatus::MaxIterations | SolverStatus::MaxTime => QpStatus::MaxIterations,
            _ => QpStatus::NumericalError,
        };
        QpInfo {
            status,
            iterations: sol.iterations as usize,
            objective: sol.obj_val,
        }
    }
}

impl QpSolver for ClarabelSolver {
    fn name(&self) -> &'static str {
        "clarabel"
    }

    fn n(&self) -> usize {
        self.problem.n()
    }

    fn m(&self) -> usize {
        self.problem.m()
    }

    fn update_linear(&mut self, f: &[f64]) -> Result<()> {
        check::len("QP linear term f", f, self.n())?;
        check::finite("QP linear term f", f)?;
        self.problem.f.as_mut_slice().copy_from_slice(f);
        Ok(())
    }

    fn update_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) -> Result<()> {
        let (n, m) = (self.n(), self.m());
        check::bounds_of_len("QP variable bounds", lb, ub, n)?;
        check::bounds_of_len("QP row bounds", bl, bu, m)?;
        let p = &mut self.problem;
        p.lb.as_mut_slice().copy_from_slice(lb);
        p.ub.as_mut_slice().copy_from_slice(ub);
        p.bl.as_mut_slice().copy_from_slice(bl);
        p.bu.as_mut_slice().copy_from_slice(bu);
        Ok(())
    }

    fn update_matrices(&mut self, h: &DMatrix<f64>, a: &DMatrix<f64>) -> Result<()> {
        let (n, m) = (self.n(), self.m());
        check::shape("QP Hessian H", h, n, n)?;
        check::finite_matrix("QP Hessian H", h)?;
        check::shape("QP constraint matrix A", a, m, n)?;
        check::finite_matrix("QP constraint matrix A", a)?;
        self.problem.h.copy_from(h);
        self.problem.a.copy_from(a);
        self.p_upper = upper_csc(h);
        Ok(())
    }

    fn warm_start(&mut self, _x: &[f64]) {
        // An interior-point method does not use a primal hint.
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
