//! Soft constraints: general rows relaxed by non-negative slacks with an exact
//! (L1) plus quadratic penalty.
//!
//! For soft rows `i` with slacks `s_k >= 0` (one per soft row), the augmented
//! problem in `z = [x; s]` is
//!
//! ```text
//! minimise    1/2 x'Hx + f'x + sum_k (rho_k s_k + 1/2 w_k s_k^2)
//! subject to  lb <= x <= ub,  s >= 0
//!             bl_i <= a_i'x <= bu_i          (hard rows)
//!             a_i'x + s_k >= bl_i            (soft row, lower side; row i)
//!             a_i'x - s_k <= bu_i            (soft row, upper side; row m + k)
//! ```
//!
//! An infinite side makes its row inactive, so the structure does not depend
//! on which sides are finite and the augmented data can be updated in place
//! every step ([`SoftenedProblem::update_linear`],
//! [`SoftenedProblem::update_bounds`], [`SoftenedProblem::apply`]).
//!
//! **Exact penalty.** If the hard problem is feasible and every `rho_k` exceeds
//! the absolute value of the hard problem's multiplier of row `i`, the soft
//! problem has the same solution with `s = 0` (the quadratic weight does not
//! change this: its gradient vanishes at `s = 0`). The quadratic weights make
//! the augmented `H` positive definite, which the built-in solver needs
//! (`w_k > 0`); Clarabel and OSQP also accept `w_k = 0` (pure L1).

use super::{QpProblem, QpSolver};
use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::{DMatrix, DVector};

/// A general row to soften, with its penalty weights.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SoftRow {
    /// Index of the row of `A`.
    pub row: usize,
    /// L1 (exact) penalty weight `rho >= 0` of the slack.
    pub l1: f64,
    /// Quadratic penalty weight `w >= 0` of the slack (`1/2 w s^2`).
    pub quadratic: f64,
}

/// A [`QpProblem`] with some rows softened: the description of the augmented
/// problem plus the maps between hard and augmented data. See the module docs.
///
/// ```
/// use nalgebra::{dmatrix, dvector};
/// use recede::qp::{DenseSettings, DenseSolver, QpProblem, QpSolver, SoftRow, SoftenedProblem};
/// // x >= 2 and x <= 1 (rows) cannot both hold; soften the first.
/// let mut p = QpProblem::unconstrained(dmatrix![1.0], dvector![0.0]);
/// p.a = dmatrix![1.0; 1.0];
/// p.bl = dvector![2.0, f64::NEG_INFINITY];
/// p.bu = dvector![f64::INFINITY, 1.0];
/// let soft = SoftenedProblem::new(&p, &[SoftRow { row: 0, l1: 10.0, quadratic: 1.0 }])?;
/// let mut s = DenseSolver::new(soft.problem(), DenseSettings::default())?;
/// assert!(s.solve().status.is_solved());
/// let (mut x, mut relax) = ([0.0], [0.0]);
/// soft.extract(s.solution(), &mut x, &mut relax);
/// assert!((x[0] - 1.0).abs() < 1e-9 && (relax[0] - 1.0).abs() < 1e-9);
/// # Ok::<(), recede::MpcError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct SoftenedProblem {
    n: usize,
    m: usize,
    soft: Vec<SoftRow>,
    problem: QpProblem,
}

impl SoftenedProblem {
    /// Builds the augmented problem.
    ///
    /// # Errors
    /// Those of [`QpProblem::validate`]; [`MpcError::Setting`] (name
    /// `soft_rows`) for a row index out of range, a repeated row, or a weight
    /// that is negative or not finite.
    pub fn new(hard: &QpProblem, soft: &[SoftRow]) -> Result<Self> {
        hard.validate()?;
        let (n, m) = (hard.n(), hard.m());
        let ns = soft.len();
        let mut seen = vec![false; m];
        for s in soft {
            if s.row >= m {
                return Err(MpcError::setting(
                    "soft_rows",
                    format!("row {} out of range (m = {m})", s.row),
                ));
            }
            if seen[s.row] {
                return Err(MpcError::setting(
                    "soft_rows",
                    format!("row {} given twice", s.row),
                ));
            }
            seen[s.row] = true;
            for (what, w) in [("l1", s.l1), ("quadratic", s.quadratic)] {
                if !(w.is_finite() && w >= 0.0) {
                    return Err(MpcError::setting(
                        "soft_rows",
                        format!(
                            "{what} weight of row {} must be finite and >= 0, got {w}",
                            s.row
                        ),
                    ));
                }
            }
        }
        let na = n + ns;
        let ma = m + ns;
        let mut h = DMatrix::zeros(na, na);
        h.view_mut((0, 0), (n, n)).copy_from(&hard.h);
        let mut a = DMatrix::zeros(ma, na);
        a.view_mut((0, 0), (m, n)).copy_from(&hard.a);
        let mut f = DVector::zeros(na);
        for (k, s) in soft.iter().enumerate() {
            h[(n + k, n + k)] = s.quadratic;
            f[n + k] = s.l1;
            a[(s.row, n + k)] = 1.0;
            for j in 0..n {
                a[(m + k, j)] = hard.a[(s.row, j)];
            }
            a[(m + k, n + k)] = -1.0;
        }
        let problem = QpProblem {
            h,
            f,
            a,
            bl: DVector::zeros(ma),
            bu: DVector::zeros(ma),
            lb: DVector::zeros(na),
            ub: DVector::from_element(na, f64::INFINITY),
        };
        let mut out = SoftenedProblem {
            n,
            m,
            soft: soft.to_vec(),
            problem,
        };
        out.write_linear(hard.f.as_slice());
        out.write_bounds(
            hard.lb.as_slice(),
            hard.ub.as_slice(),
            hard.bl.as_slice(),
            hard.bu.as_slice(),
        );
        Ok(out)
    }

    /// The augmented problem (variables `[x; s]`).
    pub fn problem(&self) -> &QpProblem {
        &self.problem
    }

    /// The softened rows, in slack order.
    pub fn soft_rows(&self) -> &[SoftRow] {
        &self.soft
    }

    /// Number of variables of the hard problem.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Number of rows of the hard problem.
    pub fn m(&self) -> usize {
        self.m
    }

    fn write_linear(&mut self, f: &[f64]) {
        self.problem.f.as_mut_slice()[..self.n].copy_from_slice(f);
    }

    fn write_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) {
        let (n, m) = (self.n, self.m);
        let p = &mut self.problem;
        p.lb.as_mut_slice()[..n].copy_from_slice(lb);
        p.ub.as_mut_slice()[..n].copy_from_slice(ub);
        p.bl.as_mut_slice()[..m].copy_from_slice(bl);
        p.bu.as_mut_slice()[..m].copy_from_slice(bu);
        for (k, s) in self.soft.iter().enumerate() {
            p.bu[s.row] = f64::INFINITY;
            p.bl[m + k] = f64::NEG_INFINITY;
            p.bu[m + k] = bu[s.row];
        }
    }

    /// Maps new hard matrices `H` (n x n) and `A` (m x n) into the augmented
    /// ones, in place (the slack columns and weights are kept); push them
    /// into a solver with its `update_matrices`. Does not allocate.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`].
    pub fn update_matrices(&mut self, h: &DMatrix<f64>, a: &DMatrix<f64>) -> Result<()> {
        let (n, m) = (self.n, self.m);
        check::shape("QP Hessian H", h, n, n)?;
        check::finite_matrix("QP Hessian H", h)?;
        check::shape("QP constraint matrix A", a, m, n)?;
        check::finite_matrix("QP constraint matrix A", a)?;
        let p = &mut self.problem;
        p.h.view_mut((0, 0), (n, n)).copy_from(h);
        p.a.view_mut((0, 0), (m, n)).copy_from(a);
        for (k, s) in self.soft.iter().enumerate() {
            for j in 0..n {
                p.a[(m + k, j)] = a[(s.row, j)];
            }
        }
        Ok(())
    }

    /// Maps a new hard linear term `f` (n) into the augmented one, in place.
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn update_linear(&mut self, f: &[f64]) -> Result<()> {
        check::len("QP linear term f", f, self.n)?;
        check::finite("QP linear term f", f)?;
        self.write_linear(f);
        Ok(())
    }

    /// Maps new hard bounds into the augmented ones, in place.
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`], [`MpcError::Bounds`].
    pub fn update_bounds(&mut self, lb: &[f64], ub: &[f64], bl: &[f64], bu: &[f64]) -> Result<()> {
        check::bounds_of_len("QP variable bounds", lb, ub, self.n)?;
        check::bounds_of_len("QP row bounds", bl, bu, self.m)?;
        self.write_bounds(lb, ub, bl, bu);
        Ok(())
    }

    /// Pushes the augmented linear term and bounds into a solver built from
    /// [`SoftenedProblem::problem`] (no allocation).
    ///
    /// # Errors
    /// Those of the solver's `update_linear` and `update_bounds`.
    pub fn apply(&self, solver: &mut dyn QpSolver) -> Result<()> {
        let p = &self.problem;
        solver.update_linear(p.f.as_slice())?;
        solver.update_bounds(
            p.lb.as_slice(),
            p.ub.as_slice(),
            p.bl.as_slice(),
            p.bu.as_slice(),
        )
    }

    /// Splits an augmented solution `z = [x; s]` into `x` (n) and the
    /// relaxation of each soft row (`max(s_k, 0)`, in [`SoftenedProblem::soft_rows`] order).
    ///
    /// # Panics
    /// If the lengths do not match (`z`: n + number of soft rows).
    pub fn extract(&self, z: &[f64], x: &mut [f64], relaxation: &mut [f64]) {
        let n = self.n;
        x.copy_from_slice(&z[..n]);
        for (r, s) in relaxation.iter_mut().zip(&z[n..]) {
            *r = s.max(0.0);
        }
    }

    /// Maps augmented multipliers (`n + ns` bounds, `m + ns` rows) to those of
    /// the hard problem (n + m): a soft row's multiplier is the sum of its two sides.
    ///
    /// # Panics
    /// If the lengths do not match.
    pub fn hard_multipliers(&self, y_aug: &[f64], y: &mut [f64]) {
        let (n, m, ns) = (self.n, self.m, self.soft.len());
        y[..n].copy_from_slice(&y_aug[..n]);
        let rows = &y_aug[n + ns..];
        y[n..].copy_from_slice(&rows[..m]);
        for (k, s) in self.soft.iter().enumerate() {
            y[n + s.row] += rows[m + k];
        }
    }
}
