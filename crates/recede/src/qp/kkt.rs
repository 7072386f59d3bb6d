//! KKT residuals of a candidate primal-dual pair, for tests and benchmarks.

use super::QpProblem;

/// Relative KKT residuals of `(x, y)` for a [`QpProblem`] (all >= 0; 0 at an
/// exact solution). `y` follows the [`super::QpSolver::multipliers`]
/// convention: n bound multipliers then m row multipliers, positive at an
/// active upper side, negative at an active lower side.
///
/// With `v = [x; A x]` (the constrained quantities), `lo = [lb; bl]`,
/// `hi = [ub; bu]` and `|.|` the max-norm:
/// - `stationarity = |H x + f + A' y_r + y_b| / max(1, |H x|, |f|, |A' y_r|, |y_b|)`;
/// - `primal = max_k max(lo_k - v_k, v_k - hi_k, 0) / max(1, |v|)`;
/// - `dual`: the largest multiplier on an infinite side (a positive `y_k`
///   with `hi_k = inf` or a negative one with `lo_k = -inf`), over `max(1, |y|)`;
/// - `complementarity = max_k |y_k| gap_k / (max(1, |y|) max(1, |v|))`, with
///   `gap_k = hi_k - v_k` for `y_k > 0` and `v_k - lo_k` for `y_k < 0`
///   (finite sides only).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct KktResiduals {
    /// Relative stationarity (gradient of the Lagrangian) residual.
    pub stationarity: f64,
    /// Relative primal infeasibility.
    pub primal: f64,
    /// Relative dual infeasibility (multipliers of the wrong sign).
    pub dual: f64,
    /// Relative complementarity violation.
    pub complementarity: f64,
}

impl KktResiduals {
    /// The largest of the four residuals.
    pub fn max(&self) -> f64 {
        self.stationarity
            .max(self.primal)
            .max(self.dual)
            .max(self.complementarity)
    }
}

fn amax(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |a, x| a.max(x.abs()))
}

/// Computes the [`KktResiduals`] of `(x, y)` for `problem`. Wrong lengths of
/// `x` (n) or `y` (n + m) give infinite residuals.
pub fn kkt_residuals(problem: &QpProblem, x: &[f64], y: &[f64]) -> KktResiduals {
    let (n, m) = (problem.n(), problem.m());
    if x.len() != n || y.len() != n + m {
        return KktResiduals {
            stationarity: f64::INFINITY,
            primal: f64::INFINITY,
            dual: f64::INFINITY,
            complementarity: f64::INFINITY,
        };
    }
    let xv = nalgebra::DVector::from_column_slice(x);
    let hx = &problem.h * &xv;
    let ax = &problem.a * &xv;
    let yr = nalgebra::DVector::from_column_slice(&y[n..]);
    let aty = problem.a.transpose() * &yr;
    let yb = &y[..n];
    let mut worst = 0.0f64;
    for i in 0..n {
        let r = hx[i] + problem.f[i] + aty[i] + yb[i];
        worst = worst.max(r.abs());
    }
    let sscale = 1f64
        .max(amax(hx.as_slice()))
        .max(amax(problem.f.as_slice()))
        .max(amax(aty.as_slice()))
        .max(amax(yb));
    let stationarity = worst / sscale;

    let vscale = 1f64.max(amax(x)).max(amax(ax.as_slice()));
    let yscale = 1f64.max(amax(y));
    let (mut pri, mut dua, mut comp) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..n + m {
        let (v, lo, hi) = if k < n {
            (x[k], problem.lb[k], problem.ub[k])
        } else {
            (ax[k - n], problem.bl[k - n], problem.bu[k - n])
        };
        pri = pri.max(lo - v).max(v - hi);
        let yk = y[k];
        if yk > 0.0 {
            if hi.is_finite() {
                comp = comp.max(yk * (hi - v).abs());
            } else {
                dua = dua.max(yk);
            }
        } else if yk < 0.0 {
            if lo.is_finite() {
                comp = comp.max(-yk * (v - lo).abs());
            } else {
                dua = dua.max(-yk);
            }
        }
    }
    KktResiduals {
        stationarity,
        primal: pri.max(0.0) / vscale,
        dual: dua / yscale,
        complementarity: comp / (yscale * vscale),
    }
}
