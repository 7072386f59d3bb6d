//! Adaptive Dormand-Prince 5(4) for reference ("actual") solutions.
//!
//! Hand-written rather than taken from a crate: the candidates found
//! (`ode_solvers`, `differential-equations`, `russell_ode`, `numra-ode`)
//! either fix their own state types (nalgebra static vectors or their own
//! vectors, with a possibly different nalgebra version), pull in BLAS/LAPACK,
//! or are very young; adapting [`Dynamics`] with its `u`, `v` arguments costs
//! about as much as these 150 lines, which are checked against an analytic
//! solution in the tests.

use super::check_lens;
use crate::check;
use crate::error::{MpcError, Result};
use crate::model::Dynamics;
use serde::{Deserialize, Serialize};

/// Settings of [`solve_reference`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ReferenceSettings {
    /// Relative tolerance per component. Default `1e-10`.
    pub rtol: f64,
    /// Absolute tolerance per component. Default `1e-12`.
    pub atol: f64,
    /// Largest step, seconds. Default infinity.
    pub max_step: f64,
    /// Largest number of attempted steps over the whole call. Default 10^7.
    pub max_steps: usize,
}

impl Default for ReferenceSettings {
    fn default() -> Self {
        ReferenceSettings {
            rtol: 1e-10,
            atol: 1e-12,
            max_step: f64::INFINITY,
            max_steps: 10_000_000,
        }
    }
}

impl ReferenceSettings {
    /// Checks `rtol >= 0`, `atol >= 0` (not both 0, both finite),
    /// `max_step > 0` and `max_steps >= 1`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        for (name, tol) in [("rtol", self.rtol), ("atol", self.atol)] {
            if !(tol.is_finite() && tol >= 0.0) {
                return Err(MpcError::setting(
                    name,
                    format!("must be finite and >= 0, got {tol}"),
                ));
            }
        }
        if self.rtol == 0.0 && self.atol == 0.0 {
            return Err(MpcError::setting(
                "rtol",
                "rtol and atol cannot both be zero",
            ));
        }
        if self.max_step.is_nan() || self.max_step <= 0.0 {
            return Err(MpcError::setting("max_step", "must be positive"));
        }
        if self.max_steps == 0 {
            return Err(MpcError::setting("max_steps", "must be at least 1"));
        }
        Ok(())
    }
}

// Dormand-Prince 5(4) tableau (Hairer, Norsett, Wanner, Solving ODEs I, II.5).
pub(super) const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
pub(super) const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// Fifth-order weights minus the embedded fourth-order weights.
pub(super) const E: [f64; 7] = [
    71.0 / 57600.0,
    0.0,
    -71.0 / 16695.0,
    71.0 / 1920.0,
    -17253.0 / 339200.0,
    22.0 / 525.0,
    -1.0 / 40.0,
];

/// Integrates `xdot = f(t, x, u, v)` from `(t0, x0)` with `u`, `v` held
/// constant, by adaptive Dormand-Prince 5(4) (the method of MATLAB's
/// `ode45`), and returns the state at each time of `t_out`. Steps are
/// shortened to land exactly on each output time, so no interpolation error
/// is added. Error control: the RMS over components of
/// `err_i / (atol + rtol·max(|x_i|, |x_new_i|))` must be `<= 1`.
///
/// ```
/// use recede::integrate::{solve_reference, ReferenceSettings};
/// use recede::Dynamics;
/// struct Decay;
/// impl Dynamics for Decay {
///     fn nx(&self) -> usize { 1 }
///     fn nu(&self) -> usize { 0 }
///     fn rhs(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], dx: &mut [f64]) { dx[0] = -x[0]; }
/// }
/// let x = solve_reference(&Decay, 0.0, &[1.0], &[], &[], &[1.0, 2.0], ReferenceSettings::default()).unwrap();
/// assert!((x[1][0] - (-2.0f64).exp()).abs() < 1e-10);
/// ```
///
/// # Errors
/// [`MpcError::Dimension`] for `x0`, `u`, `v` of the wrong length;
/// [`MpcError::NonFinite`] for non-finite inputs; [`MpcError::Setting`] for
/// invalid settings or output times that decrease or precede `t0`;
/// [`MpcError::Numerical`] if the step size underflows, the step budget is
/// spent or the state stops being finite.
pub fn solve_reference<D: Dynamics + ?Sized>(
    model: &D,
    t0: f64,
    x0: &[f64],
    u: &[f64],
    v: &[f64],
    t_out: &[f64],
    settings: ReferenceSettings,
) -> Result<Vec<Vec<f64>>> {
    settings.validate()?;
    let nx = model.nx();
    check_lens(
        nx,
        x0.len(),
        model.nu(),
        u.len(),
        model.nv(),
        v.len(),
        "initial state x0",
    )?;
    check::finite("initial state x0", x0)?;
    check::finite("input u", u)?;
    check::finite("disturbance v", v)?;
    check::finite("output times t_out", t_out)?;
    if !t0.is_finite() {
        return Err(MpcError::setting("t0", "must be finite"));
    }
    let mut prev = t0;
    for (i, &t) in t_out.iter().enumerate() {
        if t < prev {
            return Err(MpcError::setting(
                "t_out",
                format!("output times must be non-decreasing and >= t0; t_out[{i}] = {t} < {prev}"),
            ));
        }
        prev = t;
    }

    let mut x = x0.to_vec();
    let mut xnew = vec![0.0; nx];
    let mut tmp = vec![0.0; nx];
    let mut k: [Vec<f64>; 7] = std::array::from_fn(|_| vec![0.0; nx]);
    let mut t = t0;
    model.rhs(t, &x, u, v, &mut k[0]);
    let scale =
        |x: &[f64], i: usize, y: f64| settings.atol + settings.rtol * x[i].abs().max(y.abs());
    // Initial step (Hairer's first guess): 1% of |x|/|f| in the scaled norm.
    let rms = |a: &[f64], x: &[f64]| {
        (a.iter()
            .enumerate()
            .map(|(i, ai)| (ai / scale(x, i, x[i])).powi(2))
            .sum::<f64>()
            / nx.max(1) as f64)
            .sqrt()
    };
    let (d0, d1) = (rms(&x, &x), rms(&k[0], &x));
    let mut h = if d0 > 1e-5 && d1 > 1e-5 {
        0.01 * d0 / d1
    } else {
        1e-6
    };
    h = h.min(settings.max_step);
    let mut steps = 0usize;
    let mut out = Vec::with_capacity(t_out.len());
    for &target in t_out {
        // Output times closer than round-off to the current time count as reached.
        while target - t > 16.0 * f64::EPSILON * t.abs().max(1.0) {
            steps += 1;
            if steps > settings.max_steps {
                return Err(MpcError::numerical(
                    "reference solver",
                    format!("step budget of {} spent at t = {t}", settings.max_steps),
                ));
            }
            // Stretch by up to 1% rather than leave a sliver before the target.
            let last = t + 1.01 * h >= target;
            let step = if last { target - t } else { h };
            if step <= 16.0 * f64::EPSILON * t.abs().max(1.0) {
                return Err(MpcError::numerical(
                    "reference solver",
                    format!("step size underflow at t = {t}"),
                ));
            }
            for s in 1..7 {
                let (done, rest) = k.split_at_mut(s);
                for i in 0..nx {
                    let acc: f64 = done.iter().zip(&A[s]).map(|(kj, a)| a * kj[i]).sum();
                    tmp[i] = x[i] + step * acc;
                }
                model.rhs(t + C[s] * step, &tmp, u, v, &mut rest[0]);
            }
            // Stage 7 was evaluated at the 5th-order solution (FSAL).
            xnew.copy_from_slice(&tmp);
            let mut err = 0.0;
            for i in 0..nx {
                let e: f64 = (0..7).map(|s| E[s] * k[s][i]).sum::<f64>() * step;
                err += (e / scale(&x, i, xnew[i])).powi(2);
            }
            let err = (err / nx.max(1) as f64).sqrt();
            if !err.is_finite() {
                return Err(MpcError::numerical(
                    "reference solver",
                    format!("non-finite state near t = {t}"),
                ));
            }
            let factor = if err == 0.0 {
                5.0
            } else {
                (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
            };
            if err <= 1.0 {
                t = if last { target } else { t + step };
                x.copy_from_slice(&xnew);
                let (first, rest) = k.split_at_mut(1);
                first[0].copy_from_slice(&rest[5]);
                // A step cut short to hit the target does not shrink the next one.
                h = if last && factor >= 1.0 {
                    h.max(step * factor)
                } else {
                    step * factor
                };
                h = h.min(settings.max_step);
            } else {
                h = step * factor.min(1.0);
            }
        }
        out.push(x.clone());
    }
    Ok(out)
}
