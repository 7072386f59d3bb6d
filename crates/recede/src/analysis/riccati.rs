//! Linear-quadratic regulators from the algebraic Riccati equations.
//!
//! Hand-written: the Rust crates that offer a DARE at the time of writing
//! either use a plain fixed-point (value) iteration, which converges slowly
//! and cannot tell an unstabilisable system from a slow one, or depend on
//! ndarray/LAPACK; recede keeps to nalgebra. The methods here are the
//! standard robust ones:
//!
//! - DARE: the structure-preserving doubling algorithm (SDA; Chu, Fan, Lin,
//!   Wang 2004), quadratically convergent whenever the stabilising solution
//!   exists and the symplectic pencil has no eigenvalues on the unit circle.
//! - CARE: the matrix sign function of the Hamiltonian with determinant
//!   scaling (Roberts 1971, Byers 1987); the stabilising solution is read off
//!   the stable invariant subspace by least squares.
//!
//! Both finish with up to three Newton corrections (Hewer / Kleinman, a
//! Kronecker solve, only for `nx <= 24`), each kept only if it lowers the
//! residual,
//! and a residual and closed-loop stability check.

use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;

/// Doubling or sign iterations before giving up.
const MAX_ITER: usize = 100;
/// Largest relative Riccati residual accepted as a solution.
const RESIDUAL_TOL: f64 = 1e-8;
/// Largest state dimension for the Kronecker-product Newton correction
/// (the linear system has `nx^2` unknowns).
const NEWTON_MAX_NX: usize = 24;
/// Newton corrections at most (each is kept only if it lowers the residual).
const NEWTON_STEPS: usize = 3;

/// A linear-quadratic regulator: the gain `K` of the law `u = -K x` and the
/// Riccati solution `P` (the cost-to-go is `x' P x`).
#[derive(Debug, Clone, PartialEq)]
pub struct Lqr {
    /// Feedback gain (nu x nx), for `u = -K x`.
    pub k: DMatrix<f64>,
    /// Stabilising symmetric positive semi-definite Riccati solution (nx x nx).
    pub p: DMatrix<f64>,
    /// Relative residual of the Riccati equation at `P`
    /// (see [`dare_residual`], [`care_residual`]).
    pub residual: f64,
}

/// Discrete-time LQR (MATLAB `dlqr` convention): minimises
/// `sum_k x'Qx + u'Ru` for `x(k+1) = A x(k) + B u(k)` with `u = -K x`, where
/// `P` is the stabilising solution of the DARE
///
/// ```text
/// P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q,      K = (R + B'PB)^-1 B'PA.
/// ```
///
/// Solved by the structured doubling algorithm (module docs).
///
/// ```
/// use nalgebra::dmatrix;
/// // Scalar: p = a^2 p - a^2 p^2 / (1 + p) + 1 with a = 2, b = r = q = 1
/// // gives p^2 - 4p - 1 = 0, p = 2 + sqrt(5).
/// let lqr = recede::analysis::dlqr(&dmatrix![2.0], &dmatrix![1.0], &dmatrix![1.0], &dmatrix![1.0])
///     .unwrap();
/// assert!((lqr.p[(0, 0)] - (2.0 + 5f64.sqrt())).abs() < 1e-12);
/// ```
///
/// # Errors
/// [`MpcError::Dimension`] or [`MpcError::NonFinite`] for bad shapes or
/// entries; [`MpcError::Weight`] if `Q` is not symmetric positive
/// semi-definite or `R` not symmetric positive definite;
/// [`MpcError::Numerical`] if the iteration does not converge, the residual
/// is above `1e-8`, or the closed loop is not stable (e.g. `(A, B)` not
/// stabilisable, or an unobservable mode of `(Q, A)` on the unit circle).
pub fn dlqr(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<Lqr> {
    let (n, _) = validate(a, b, q, r)?;
    let g = input_gram(b, r)?;
    let mut p = sda(a, &g, q)?;
    let mut res = dare_residual(a, b, q, r, &p)?;
    for _ in 0..NEWTON_STEPS {
        if n > NEWTON_MAX_NX || res <= f64::EPSILON {
            break;
        }
        match hewer_step(a, b, r, q, &p) {
            Some(p2) => {
                let res2 = dare_residual(a, b, q, r, &p2)?;
                if res2.is_nan() || res2 >= res {
                    break;
                }
                p = p2;
                res = res2;
            }
            None => break,
        }
    }
    if res.is_nan() || res > RESIDUAL_TOL {
        return Err(MpcError::numerical(
            "dlqr",
            format!("DARE residual {res:e} too large (not stabilisable or ill-conditioned?)"),
        ));
    }
    let k = dlqr_gain(a, b, r, &p)?;
    let rho = super::spectral_radius(&(a - b * &k))?;
    if n > 0 && (rho.is_nan() || rho >= 1.0) {
        return Err(MpcError::numerical(
            "dlqr",
            format!("closed loop not stable (spectral radius {rho})"),
        ));
    }
    Ok(Lqr {
        k,
        p,
        residual: res,
    })
}

/// Continuous-time LQR (MATLAB `lqr` convention): minimises
/// `integral x'Qx + u'Ru dt` for `xdot = A x + B u` with `u = -K x`, where
/// `P` is the stabilising solution of the CARE
///
/// ```text
/// A'P + PA - PBR^-1B'P + Q = 0,      K = R^-1 B'P.
/// ```
///
/// Solved by the scaled matrix sign function of the Hamiltonian (module docs).
///
/// ```
/// use nalgebra::dmatrix;
/// // Double integrator, Q = I, R = 1: K = [1, sqrt(3)].
/// let lqr = recede::analysis::lqr(&dmatrix![0.0, 1.0; 0.0, 0.0], &dmatrix![0.0; 1.0],
///     &dmatrix![1.0, 0.0; 0.0, 1.0], &dmatrix![1.0]).unwrap();
/// assert!((lqr.k[(0, 1)] - 3f64.sqrt()).abs() < 1e-10);
/// ```
///
/// # Errors
/// As [`dlqr`], with "stable" meaning all closed-loop poles in the open left
/// half plane (a Hamiltonian eigenvalue on the imaginary axis is
/// [`MpcError::Numerical`]).
pub fn lqr(a: &DMatrix<f64>, b: &DMatrix<f64>, q: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<Lqr> {
    let (n, _) = validate(a, b, q, r)?;
    let g = input_gram(b, r)?;
    let mut p = sign_care(a, &g, q)?;
    let mut res = care_residual(a, b, q, r, &p)?;
    for _ in 0..NEWTON_STEPS {
        if n > NEWTON_MAX_NX || res <= f64::EPSILON {
            break;
        }
        match kleinman_step(a, &g, q, &p) {
            Some(p2) => {
                let res2 = care_residual(a, b, q, r, &p2)?;
                if res2.is_nan() || res2 >= res {
                    break;
                }
                p = p2;
                res = res2;
            }
            None => break,
        }
    }
    if res.is_nan() || res > RESIDUAL_TOL {
        return Err(MpcError::numerical(
            "lqr",
            format!("CARE residual {res:e} too large (not stabilisable or ill-conditioned?)"),
        ));
    }
    let k = solve_spd(r, &(b.transpose() * &p), "lqr")?;
    let max_re = super::poles(&(a - b * &k))?
        .iter()
        .map(|z| z.re)
        .fold(f64::NEG_INFINITY, f64::max);
    if n > 0 && (max_re.is_nan() || max_re >= 0.0) {
        return Err(MpcError::numerical(
            "lqr",
            format!("closed loop not stable (largest real part {max_re})"),
        ));
    }
    Ok(Lqr {
        k,
        p,
        residual: res,
    })
}

/// Relative residual of the DARE at `p`:
/// `||A'PA - P - A'PB (R + B'PB)^-1 B'PA + Q||_F` divided by
/// `||A'PA||_F + ||P||_F + ||Q||_F` (or 1 if that is zero).
///
/// # Errors
/// [`MpcError::Dimension`] for mismatched shapes, [`MpcError::Numerical`] if
/// `R + B'PB` is not positive definite.
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<f64> {
    let (n, _) = shapes(a, b, q, r)?;
    check::shape("P (Riccati solution)", p, n, n)?;
    let k = dlqr_gain(a, b, r, p)?;
    let apa = a.transpose() * p * a;
    let res = &apa - p - a.transpose() * p * b * &k + q;
    Ok(relative(res.norm(), apa.norm() + p.norm() + q.norm()))
}

/// Relative residual of the CARE at `p`:
/// `||A'P + PA - PBR^-1B'P + Q||_F` divided by
/// `2 ||A'P||_F + ||PBR^-1B'P||_F + ||Q||_F` (or 1 if that is zero).
///
/// # Errors
/// [`MpcError::Dimension`] for mismatched shapes, [`MpcError::Numerical`] if
/// `R` cannot be factorised.
pub fn care_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<f64> {
    let (n, _) = shapes(a, b, q, r)?;
    check::shape("P (Riccati solution)", p, n, n)?;
    let g = input_gram(b, r)?;
    let ap = a.transpose() * p;
    let pgp = p * &g * p;
    let res = &ap + ap.transpose() - &pgp + q;
    Ok(relative(
        res.norm(),
        2.0 * ap.norm() + pgp.norm() + q.norm(),
    ))
}

fn relative(num: f64, den: f64) -> f64 {
    if den > 0.0 {
        num / den
    } else {
        num
    }
}

fn shapes(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(usize, usize)> {
    let n = a.nrows();
    let m = b.ncols();
    check::shape("A (state matrix)", a, n, n)?;
    check::shape("B (input matrix)", b, n, m)?;
    check::shape("Q (state weight)", q, n, n)?;
    check::shape("R (input weight)", r, m, m)?;
    Ok((n, m))
}

fn validate(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(usize, usize)> {
    let (n, m) = shapes(a, b, q, r)?;
    check::finite_matrix("A (state matrix)", a)?;
    check::finite_matrix("B (input matrix)", b)?;
    check::weight("Q (state weight)", q, n, false)?;
    check::weight("R (input weight)", r, m, true)?;
    Ok((n, m))
}

/// Solves `S X = rhs` for symmetric positive definite `S` (Cholesky).
fn solve_spd(s: &DMatrix<f64>, rhs: &DMatrix<f64>, what: &str) -> Result<DMatrix<f64>> {
    let chol = s
        .clone()
        .cholesky()
        .ok_or_else(|| MpcError::numerical(what, "matrix expected positive definite is not"))?;
    Ok(chol.solve(rhs))
}

/// `G = B R^-1 B'`, symmetrised.
fn input_gram(b: &DMatrix<f64>, r: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let g = b * solve_spd(r, &b.transpose(), "R (input weight)")?;
    Ok(symmetric(&g))
}

fn symmetric(m: &DMatrix<f64>) -> DMatrix<f64> {
    (m + m.transpose()) * 0.5
}

/// `K = (R + B'PB)^-1 B'PA`.
fn dlqr_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Result<DMatrix<f64>> {
    let btp = b.transpose() * p;
    let s = symmetric(&(r + &btp * b));
    solve_spd(&s, &(btp * a), "dlqr (R + B'PB)")
}

fn all_finite(m: &DMatrix<f64>) -> bool {
    m.iter().all(|x| x.is_finite())
}

/// Structure-preserving doubling for `X = A'X (I + G X)^-1 A + H`, which is
/// the DARE with `G = B R^-1 B'`, `H = Q`:
/// `A+ = A W^-1 A`, `G+ = G + A W^-1 G A'`, `H+ = H + A' H W^-1 A`,
/// `W = I + G H`; `H_k` converges to `X` quadratically.
fn sda(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    let (mut ak, mut gk, mut hk) = (a.clone(), g.clone(), q.clone());
    let eye = DMatrix::<f64>::identity(n, n);
    for _ in 0..MAX_ITER {
        let w = &eye + &gk * &hk;
        let lu = w.lu();
        let (x1, x2) = match (lu.solve(&ak), lu.solve(&gk)) {
            (Some(x1), Some(x2)) => (x1, x2),
            _ => {
                return Err(MpcError::numerical(
                    "dlqr (doubling)",
                    "I + G H became singular",
                ))
            }
        };
        let a_next = &ak * &x1;
        let g_next = symmetric(&(&gk + &ak * x2 * ak.transpose()));
        let h_next = symmetric(&(&hk + ak.transpose() * &hk * x1));
        if !(all_finite(&a_next) && all_finite(&g_next) && all_finite(&h_next)) {
            return Err(MpcError::numerical(
                "dlqr (doubling)",
                "the iteration diverged: (A, B) is probably not stabilisable",
            ));
        }
        let change = (&h_next - &hk).norm();
        let scale = h_next.norm();
        ak = a_next;
        gk = g_next;
        hk = h_next;
        if change <= 4.0 * f64::EPSILON * scale || ak.norm() <= f64::EPSILON {
            return Ok(hk);
        }
    }
    Err(MpcError::numerical(
        "dlqr (doubling)",
        format!("no convergence in {MAX_ITER} doubling steps (eigenvalues on the unit circle?)"),
    ))
}

/// Stabilising CARE solution from the sign of the Hamiltonian
/// `Z = [A, -G; -Q, -A']`: with `W = sign(Z)`, `X` solves
/// `[W12; W22 + I] X = -[W11 + I; W21]` (least squares).
fn sign_care(a: &DMatrix<f64>, g: &DMatrix<f64>, q: &DMatrix<f64>) -> Result<DMatrix<f64>> {
    let n = a.nrows();
    if n == 0 {
        return Ok(DMatrix::zeros(0, 0));
    }
    let nn = 2 * n;
    let mut z = DMatrix::<f64>::zeros(nn, nn);
    z.view_mut((0, 0), (n, n)).copy_from(a);
    z.view_mut((0, n), (n, n)).copy_from(&(-g));
    z.view_mut((n, 0), (n, n)).copy_from(&(-q));
    z.view_mut((n, n), (n, n)).copy_from(&(-a.transpose()));
    let mut converged = false;
    for _ in 0..MAX_ITER {
        let lu = z.clone().lu();
        let u = lu.u();
        let log_det: f64 = u.diagonal().iter().map(|d| d.abs().ln()).sum();
        let inv = lu.try_inverse().filter(all_finite).ok_or_else(|| {
            MpcError::numerical(
                "lqr (sign function)",
                "singular Hamiltonian iterate (eigenvalue on the imaginary axis?)",
            )
        })?;
        let c = (log_det / nn as f64).exp();
        let c = if c.is_finite() && c > 0.0 { c } else { 1.0 };
        let z_next = (&z / c + inv * c) * 0.5;
        let change = (&z_next - &z).norm();
        let scale = z_next.norm();
        z = z_next;
        if !all_finite(&z) {
            break;
        }
        if change <= 1e-13 * scale {
            converged = true;
            break;
        }
    }
    if !converged {
        return Err(MpcError::numerical(
            "lqr (sign function)",
            "the sign iteration did not converge (eigenvalue on the imaginary axis?)",
        ));
    }
    let eye = DMatrix::<f64>::identity(n, n);
    let mut lhs = DMatrix::<f64>::zeros(nn, n);
    lhs.view_mut((0, 0), (n, n))
        .copy_from(&z.view((0, n), (n, n)));
    lhs.view_mut((n, 0), (n, n))
        .copy_from(&(z.view((n, n), (n, n)) + &eye));
    let mut rhs = DMatrix::<f64>::zeros(nn, n);
    rhs.view_mut((0, 0), (n, n))
        .copy_from(&(-(z.view((0, 0), (n, n)) + &eye)));
    rhs.view_mut((n, 0), (n, n))
        .copy_from(&(-z.view((n, 0), (n, n))));
    let x = crate::linalg::svd("lqr (sign function)", lhs, true, true)?
        .solve(&rhs, f64::EPSILON * nn as f64)
        .map_err(|e| MpcError::numerical("lqr (sign function)", e))?;
    if !all_finite(&x) {
        return Err(MpcError::numerical(
            "lqr (sign function)",
            "non-finite solution",
        ));
    }
    Ok(symmetric(&x))
}

/// One Newton (Hewer) step for the DARE: `D - Acl' D Acl = Res(P)`,
/// `Acl = A - B K(P)`; returns `P + D`.
fn hewer_step(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    q: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let k = dlqr_gain(a, b, r, p).ok()?;
    let acl_t = (a - b * &k).transpose();
    let res = a.transpose() * p * a - p - a.transpose() * p * b * &k + q;
    let lhs = DMatrix::<f64>::identity(n * n, n * n) - acl_t.kronecker(&acl_t);
    let d = kron_solve(lhs, &res, n)?;
    Some(symmetric(&(p + d)))
}

/// One Newton (Kleinman) step for the CARE: `Acl' D + D Acl = -Res(X)`,
/// `Acl = A - G X`; returns `X + D`.
fn kleinman_step(
    a: &DMatrix<f64>,
    g: &DMatrix<f64>,
    q: &DMatrix<f64>,
    x: &DMatrix<f64>,
) -> Option<DMatrix<f64>> {
    let n = a.nrows();
    let acl_t = (a - g * x).transpose();
    let ap = a.transpose() * x;
    let res = -(&ap + ap.transpose() - x * g * x + q);
    let eye = DMatrix::<f64>::identity(n, n);
    let lhs = eye.kronecker(&acl_t) + acl_t.kronecker(&eye);
    let d = kron_solve(lhs, &res, n)?;
    Some(symmetric(&(x + d)))
}

/// Solves `lhs vec(D) = vec(rhs)` (column-major vec) for an `n x n` `D`.
fn kron_solve(lhs: DMatrix<f64>, rhs: &DMatrix<f64>, n: usize) -> Option<DMatrix<f64>> {
    let v = DMatrix::from_column_slice(n * n, 1, rhs.as_slice());
    let d = lhs.lu().solve(&v)?;
    all_finite(&d).then(|| DMatrix::from_column_slice(n, n, d.as_slice()))
}

#[cfg(test)]
mod tests;
