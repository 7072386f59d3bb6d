//! The OSQP (ADMM) backend, cargo feature `osqp`.
//!
//! OSQP's form is `l <= C x <= u` with one constraint matrix, so the simple
//! bounds become the first n rows of `C = [I; A]`. Its multipliers follow the
//! same sign convention as [`QpSolver::multipliers`] (`H x + f + C' y = 0`,
//! positive at an upper bound), so they are copied as they are. Infinite
//! bounds are passed as `+-1e30` (OSQP's `OSQP_INFTY`).
//!
//! `H` (upper triangle) and `C` are stored with their full dense sparsity
//! pattern (explicit zeros kept), so that [`QpSolver::update_matrices`] can
//! update the values in place (OSQP requires an unchanged pattern).
//!
//! The crate used is `osqp` 0.6, which ships the OSQP C sources including its
//! QDLDL linear solver; building it needs `cmake`.

use super::{QpInfo, QpProblem, QpSolver, QpStatus};
use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;
use osqp::{CscMatrix, Problem, Settings, Status};
use std::borrow::Cow;

/// OSQP's infinity: bounds beyond it are treated as absent.
const OSQP_INFTY: f64 = 1e30;

/// Settings of [`OsqpSolver`] (a subset of OSQP's).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct OsqpSettings {
    /// Absolute tolerance `eps_abs`. Default `1e-9`.
    pub eps_abs: f64,
    /// Relative tolerance `eps_rel`. Default `1e-9`.
    pub eps_rel: f64,
    /// ADMM iteration limit. Default `100_000`.
    pub max_iter: u32,
    /// Polish the ADMM solution by solving the KKT system of the guessed
    /// active set. Default `true`.
    pub polish: bool,
    /// Warm start from the previous solution (and from [`QpSolver::warm_start`]). Default `true`.
    pub warm_start: bool,
    /// Print OSQP's progress. Default `false`.
    pub verbose: bool,
}

impl Default for OsqpSettings {
    fn default() -> Self {
        OsqpSettings {
            eps_abs: 1e-9,
            eps_rel: 1e-9,
            max_iter: 100_000,
            polish: true,
            warm_start: true,
            verbose: false,
        }
    }
}

impl OsqpSettings {
    /// Checks the ranges.
    ///
    /// # Errors
    /// [`MpcError::Setting`] if a tolerance is not in `[0, 1)` (and not both
    /// zero) or `max_iter` is 0.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("eps_abs", self.eps_abs), ("eps_rel", self.eps_rel)] {
            if !(v.is_finite() && (0.0..1.0).contains(&v)) {
                return Err(MpcError::setting(
                    name,
                    format!("must be in [0, 1), got {v}"),
                ));
            }
        }
        if self.eps_abs == 0.0 && self.eps_rel == 0.0 {
            return Err(MpcError::setting(
                "eps_abs",
                "eps_abs and eps_rel cannot both be 0",
            ));
        }
        if self.max_iter == 0 {
            return Err(MpcError::setting("max_iter", "must be positive"));
        }
        Ok(())
    }

    fn to_osqp(self) -> Settings {
        Settings::default()
            .eps_abs(self.eps_abs)
            .eps_rel(self.eps_rel)
            .max_iter(self.max_iter)
            .polish(self.polish)
            .warm_start(self.warm_start)
            .verbose(self.verbose)
    }
}

/// [`QpSolver`] backed by OSQP. See the module docs.
pub struct OsqpSolver {
    n: usize,
    m: usize,
    inner: Problem,
    x: Vec<f64>,
    y: Vec<f64>,
    /// Clamped lower/upper bounds of `[x; A x]` (n + m), reused on update.
    l: Vec<f64>,
    u: Vec<f64>,
}

impl std::fmt::Debug for OsqpSolver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OsqpSolver")
            .field("n", &self.n)
            .field("m", &self.m)
            .finish_non_exhaustive()
    }
}

/// Upper triangle of `h`, dense pattern.
fn p_csc(h: &DMatrix<f64>) -> CscMatrix<'static> {
    let n = h.nrows();
    let mut indptr = Vec::with_capacity(n + 1);
    let mut indices = Vec::with_capacity(n * (n + 1) / 2);
    let mut data = Vec::with_capacity(n * (n + 1) / 2);
    indptr.push(0);
    for j in 0..n {
        for i in 0..=j {
            indices.push(i);
            data.push(h[(i, j)]);
        }
        indptr.push(indices.len());
    }
    CscMatrix {
        nrows: n,
        ncols: n,
        indptr: Cow::Owned(indptr),
        indices: Cow::Owned(indices),
        data: Cow::Owned(data),
    }
}

/// `[I; A]` with the identity's diagonal and all of `A` stored.
fn c_csc(a: &DMatrix<f64>) -> CscMatrix<'static> {
    let (m, n) = (a.nrows(), a.ncols());
    let mut indptr = Vec::with_capacity(n + 1);
    let mut indices = Vec::with_capacity(n * (m + 1));
    let mut data = Vec::with_capacity(n * (m + 1));
    indptr.push(0);
    for j in 0..n {
        indices.push(j);
        data.push(1.0);
        for i in 0..m {
            indices.push(n + i);
            data.push(a[(i, j)]);
        }
        indptr.push(indices.len());
    }
    CscMatrix {
        nrows: n + m,
        ncols: n,
        indptr: Cow::Owned(indptr),
        indices: Cow::Owned(indices),
        data: Cow::Owned(data),
    }
}

fn clamp_into(dst: &mut [f64], src: &[f64]) {
    for (d, s) in dst.iter_mut().zip(src) {
        *d = s.clamp(-OSQP_INFTY, OSQP_INFTY);
    }
}

impl OsqpSolver {
    /// Sets up OSQP for the problem.
    ///
    /// # Errors
    /// Those of [`QpProblem::validate`] and [`OsqpSettings::validate`];
    /// [`MpcError::Numerical`] if OSQP's setup fails (e.g. `H` not convex).
    pub fn new(problem: &QpProblem, settings: OsqpSettings) -> Result<Self> {
        problem.validate()?;
        settings.validate()?;
        let (n, m) = (problem.n(), problem.m());
        let mut l = vec![0.0; n + m];
        let mut u = vec![0.0; n + m];
        clamp_into(&mut l[..n], problem.lb.as_slice());
        clamp_into(&mut l[n..], problem.bl.as_slice());
        clamp_into(&mut u[..n], problem.ub.as_slice());
        clamp_into(&mut u[n..], problem.bu.as_slice());
        let inner = Problem::new(
            p_csc(&problem.h),
            problem.f.as_slice(),
            c_csc(&problem.a),
            &l,
            &u,
            &settings.to_osqp(),
        )
        .map_err(|e| MpcError::numerical("OSQP setup", e.to_string()))?;
        Ok(OsqpSolver {
            n,
            m,
            inner,
            x: vec![0.0; n],
            y: vec![0.0; n + m],
            l,
            u,
        })
    }
}

impl QpSolver for OsqpSolver {
    fn name(&self) -> &'static str {
        "osqp"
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
        self.inner.update_lin_cost(f);
        Ok(())
    }

    fn update_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) -> Result<()> {
        let (n, m) = (self.n, self.m);
        check::bounds_of_len("QP variable bounds", lb, ub, n)?;
        check::bounds_of_len("QP row bounds", bl, bu, m)?;
        clamp_into(&mut self.l[..n], lb);
        clamp_into(&mut self.l[n..], bl);
        clamp_into(&mut self.u[..n], ub);
        clamp_into(&mut self.u[n..], bu);
        self.inner.update_bounds(&self.l, &self.u);
        Ok(())
    }

    fn update_matrices(&mut self, h: &DMatrix<f64>, a: &DMatrix<f64>) -> Result<()> {
        let (n, m) = (self.n, self.m);
        check::shape("QP Hessian H", h, n, n)?;
        check::finite_matrix("QP Hessian H", h)?;
        check::shape("QP constraint matrix A", a, m, n)?;
        check::finite_matrix("QP constraint matrix A", a)?;
        self.inner.update_P_A(p_csc(h), c_csc(a));
        Ok(())
    }

    fn warm_start(&mut self, x: &[f64]) {
        if x.len() == self.n && x.iter().all(|v| v.is_finite()) {
            self.inner.warm_start_x(x);
        }
    }

    fn solve(&mut self) -> QpInfo {
        let result = self.inner.solve();
        let iterations = result.iter() as usize;
        let (status, sol) = match &result {
            Status::Solved(s) | Status::SolvedInaccurate(s) => (QpStatus::Solved, Some(s)),
            Status::MaxIterationsReached(s) | Status::TimeLimitReached(s) => {
                (QpStatus::MaxIterations, Some(s))
            }
            Status::PrimalInfeasible(_) | Status::PrimalInfeasibleInaccurate(_) => {
                (QpStatus::Infeasible, None)
            }
            Status::DualInfeasible(_) | Status::DualInfeasibleInaccurate(_) => {
                (QpStatus::Unbounded, None)
            }
            _ => (QpStatus::NumericalError, None),
        };
        let objective = match sol {
            Some(s) => {
                self.x.copy_from_slice(s.x());
                self.y.copy_from_slice(s.y());
                s.obj_val()
            }
            None => f64::NAN,
        };
        QpInfo {
            status,
            iterations,
            objective,
        }
    }

    fn solution(&self) -> &[f64] {
        &self.x
    }

    fn multipliers(&self) -> &[f64] {
        &self.y
    }
}
