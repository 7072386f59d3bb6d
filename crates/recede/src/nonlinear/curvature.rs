//! The curvature model of the Gauss-Newton loop
//! ([`Hessian::Bfgs`](super::Hessian::Bfgs)): Gauss-Newton's `M'M` plus a
//! correction `A` for the term it neglects, learnt between linearisations.
//!
//! The half Hessian of the cost `J(z) = |r(z)|^2` is `M'M + sum_i r_i
//! grad^2 r_i`. Gauss-Newton drops the second term, which is small only when
//! the residuals or the curvature of the predictions are. When both are
//! large (tracking errors of tens of kelvin on an exothermic reactor, whose
//! temperature depends on the coolant nearly exponentially) the dropped term
//! dominates: the Gauss-Newton step is then many times too long, the line
//! search cuts it to a few per cent, and the loop crawls (measured on the
//! CSTR of issue 18: `alpha = 1/32` at every iteration, the curvature along
//! the step about 40 times the model's).
//!
//! After each accepted step `s` (in the coefficients `z`) and the
//! linearisation at the new plan, with `g = -M'b` the half gradient there,
//! `B = M'M + A` (the new `M`, the old correction) takes the damped BFGS
//! update (Powell; Nocedal and Wright, Procedure 18.2) for the pair
//! `(s, y = g_new - g_old)`; linear limits drop out of `y`, so it is also
//! the Lagrangian's difference. The damping keeps `B` positive definite
//! when `B = M'M + A` was; should round-off or a change of `M` break that
//! (the Cholesky factorisation fails), the correction is dropped and the
//! step is a Gauss-Newton one. The correction is reset at every control
//! step: the first linearisation of a step always uses `M'M`.
//!
//! The QP takes `B` through a least-squares factor `F = [L'; 0]` (`L L' =
//! B`, as many rows as `M`), so the built-in solver keeps factorising by QR.

use crate::estimate::covariance::cholesky_in_place;
use nalgebra::{DMatrix, DVector};

/// Workspace and state of the curvature correction (fixed shape, no
/// allocation after construction).
#[derive(Debug, Clone)]
pub(crate) struct Curvature {
    /// The correction `A` to `M'M` (nz x nz).
    corr: DMatrix<f64>,
    /// The lower Cholesky factor of `B` (lower triangle, nz x nz).
    chol: DMatrix<f64>,
    /// `F = [L'; 0]` (rows x nz), `F'F = B`.
    factor: DMatrix<f64>,
    /// The half gradient `-M'b` at the last linearisation, and at the one
    /// before.
    grad: DVector<f64>,
    grad_prev: DVector<f64>,
    /// The last accepted step `s` (coefficients), `B s`, and `y` / the
    /// damped `r`.
    step: DVector<f64>,
    bs: DVector<f64>,
    r: DVector<f64>,
    /// `B != M'M`: the factor is current.
    active: bool,
}

impl Curvature {
    /// Workspace for `rows x nz` least-squares matrices (`rows >= nz`).
    pub(crate) fn new(rows: usize, nz: usize) -> Self {
        Curvature {
            corr: DMatrix::zeros(nz, nz),
            chol: DMatrix::zeros(nz, nz),
            factor: DMatrix::zeros(rows, nz),
            grad: DVector::zeros(nz),
            grad_prev: DVector::zeros(nz),
            step: DVector::zeros(nz),
            bs: DVector::zeros(nz),
            r: DVector::zeros(nz),
            active: false,
        }
    }

    /// True when the model is `B = M'M + A` with a non-zero correction
    /// (then [`Curvature::factor`] is its factor).
    pub(crate) fn active(&self) -> bool {
        self.active
    }

    /// `F` with `F'F = B` (valid while [`Curvature::active`]).
    pub(crate) fn factor(&self) -> &DMatrix<f64> {
        &self.factor
    }

    /// The first linearisation of a control step: no correction, the
    /// gradient `-M'b` recorded.
    pub(crate) fn begin(&mut self, m: &DMatrix<f64>, b: &DVector<f64>) {
        self.corr.fill(0.0);
        self.active = false;
        self.grad.gemv_tr(-1.0, m, b, 0.0);
    }

    /// Records the accepted step `alpha z`.
    pub(crate) fn accept(&mut self, alpha: f64, z: &DVector<f64>) {
        self.step.copy_from(z);
        self.step *= alpha;
    }

    /// After the linearisation at the accepted plan: `h` holds `M'M` of the
    /// new `M` on entry and the model `B` on exit.
    pub(crate) fn update(&mut self, m: &DMatrix<f64>, b: &DVector<f64>, h: &mut DMatrix<f64>) {
        std::mem::swap(&mut self.grad, &mut self.grad_prev);
        self.grad.gemv_tr(-1.0, m, b, 0.0);
        // y = g_new - g_old, into r.
        self.r.copy_from(&self.grad);
        self.r -= &self.grad_prev;
        *h += &self.corr;
        self.bs.gemv(1.0, h, &self.step, 0.0);
        let sbs = self.step.dot(&self.bs);
        let sy = self.step.dot(&self.r);
        // A step of zero length (or a B^- that is not positive along it)
        // carries no curvature information: no update.
        if sbs.is_finite() && sbs > 0.0 && sy.is_finite() {
            // Powell's damping: r = theta y + (1 - theta) B s with
            // s'r >= 0.2 s'Bs, so the update stays positive definite.
            if sy < 0.2 * sbs {
                let theta = 0.8 * sbs / (sbs - sy);
                self.r *= theta;
                self.r.axpy(1.0 - theta, &self.bs, 1.0);
            }
            let sr = self.step.dot(&self.r);
            // B+ = B - Bs (Bs)' / s'Bs + r r' / s'r, applied to A and to B.
            for mat in [&mut self.corr, &mut *h] {
                mat.ger(-1.0 / sbs, &self.bs, &self.bs, 1.0);
                mat.ger(1.0 / sr, &self.r, &self.r, 1.0);
            }
        }
        self.chol.copy_from(h);
        if !cholesky_in_place(&mut self.chol) {
            // Not positive definite to round-off: back to Gauss-Newton.
            *h -= &self.corr;
            h.gemm_tr(1.0, m, m, 0.0);
            self.corr.fill(0.0);
            self.active = false;
            return;
        }
        let nz = self.chol.nrows();
        for j in 0..nz {
            for i in 0..nz {
                self.factor[(i, j)] = if i <= j { self.chol[(j, i)] } else { 0.0 };
            }
        }
        self.active = true;
    }

    /// The unconstrained step `z = -B^{-1} g` (`g` the gradient of the last
    /// [`Curvature::update`]; valid while [`Curvature::active`]).
    pub(crate) fn newton_step(&self, z: &mut DVector<f64>) {
        let l = &self.chol;
        let n = l.nrows();
        for i in 0..n {
            let mut s = -self.grad[i];
            for k in 0..i {
                s -= l[(i, k)] * z[k];
            }
            z[i] = s / l[(i, i)];
        }
        for i in (0..n).rev() {
            let mut s = z[i];
            for k in (i + 1)..n {
                s -= l[(k, i)] * z[k];
            }
            z[i] = s / l[(i, i)];
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_update_satisfies_the_secant_condition_and_factors_b() {
        // J = |M z - b|^2 + a quartic term: a pair (s, y) with s'y > 0.2 s'Bs
        // is taken undamped, so B+ s = y to round-off (1e-12 relative).
        let m = DMatrix::from_fn(5, 3, |i, j| {
            ((i * 3 + j) as f64 * 0.37).sin() + (i == j) as u8 as f64
        });
        let b = DVector::from_fn(5, |i, _| (i as f64).cos());
        let mut c = Curvature::new(5, 3);
        c.begin(&m, &b);
        let z = DVector::from_row_slice(&[0.3, -0.2, 0.1]);
        c.accept(1.0, &z);
        // The gradient at the new point grows by 3 M'M s (stiffer than M'M).
        let mut b2 = &b - &m * &z;
        b2 -= &m * &z * 2.0;
        let mut h = m.transpose() * &m;
        c.update(&m, &b2, &mut h);
        assert!(c.active());
        let y = &c.grad - &c.grad_prev;
        assert!((&h * &z - &y).amax() < 1e-12 * y.amax(), "{}", &h * &z - &y);
        let f = c.factor();
        assert!((f.transpose() * f - &h).amax() < 1e-12 * h.amax());
        let mut step = DVector::zeros(3);
        c.newton_step(&mut step);
        assert!((&h * &step + &c.grad).amax() < 1e-12 * c.grad.amax());
    }
}
