//! Frequency response of single-input single-output discrete systems:
//! the plant `P(z) = C (zI - A)^-1 B + D` (3.69) and the MPC loop transfer
//! `L(z) = K0 Psi (zI - A)^-1 B` (3.70), evaluated on `z = e^{j w dt}`.

use crate::check;
use crate::error::{MpcError, Result};
use crate::model::LinearModel;
use nalgebra::{Complex, DMatrix};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A single-input single-output discrete system `C (zI - A)^-1 B + D` with
/// sample time `dt`, checked at construction.
#[derive(Debug, Clone, PartialEq)]
pub struct SisoDiscrete {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: DMatrix<f64>,
    d: f64,
    dt: f64,
}

impl SisoDiscrete {
    /// Builds the system from `A` (nx x nx), `B` (nx x 1), `C` (1 x nx),
    /// `D` (1 x 1) and the sample time `dt` in seconds.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::analysis::SisoDiscrete;
    /// // L(z) = 1 / (z - 0.5), dt = 0.1: L(1) = 2 at w = 0.
    /// let l = SisoDiscrete::new(&dmatrix![0.5], &dmatrix![1.0], &dmatrix![1.0], &dmatrix![0.0], 0.1)
    ///     .unwrap();
    /// assert!((l.eval(0.0).unwrap().re - 2.0).abs() < 1e-15);
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Dimension`] for wrong shapes, [`MpcError::NonFinite`] for
    /// NaN or infinite entries, [`MpcError::Setting`] for a non-positive `dt`.
    pub fn new(
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        c: &DMatrix<f64>,
        d: &DMatrix<f64>,
        dt: f64,
    ) -> Result<Self> {
        let nx = a.nrows();
        check::shape("A (state matrix)", a, nx, nx)?;
        check::shape("B (input matrix, single input)", b, nx, 1)?;
        check::shape("C (output matrix, single output)", c, 1, nx)?;
        check::shape("D (feedthrough)", d, 1, 1)?;
        for (name, m) in [("A", a), ("B", b), ("C", c), ("D", d)] {
            check::finite_matrix(name, m)?;
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(MpcError::setting(
                "dt",
                format!("sample time must be positive and finite, got {dt}"),
            ));
        }
        Ok(SisoDiscrete {
            a: a.clone(),
            b: b.clone(),
            c: c.clone(),
            d: d[(0, 0)],
            dt,
        })
    }

    /// The plant `P(z) = C (zI - A)^-1 B + D` (3.69) of a discrete
    /// single-input single-output model.
    ///
    /// # Errors
    /// [`MpcError::Setting`] if the model is continuous,
    /// [`MpcError::Dimension`] if it has more than one input or output.
    pub fn from_model(model: &LinearModel) -> Result<Self> {
        let dt = require_discrete(model)?;
        Self::new(&model.a, &model.b, &model.c, &model.d, dt)
    }

    /// The loop transfer `L(z) = K (zI - A)^-1 B` of the state feedback
    /// `u = -K x` on a single-input discrete model, broken at the plant input
    /// (3.70 with `K = K0 Psi`, 1 x nx). The closed loop of `L` under unit
    /// negative feedback has the poles of `A - B K`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] if the model is continuous,
    /// [`MpcError::Dimension`] if it has more than one input or `k` is not
    /// `1 x nx`, [`MpcError::NonFinite`] for a non-finite gain.
    pub fn loop_transfer(model: &LinearModel, k: &DMatrix<f64>) -> Result<Self> {
        let dt = require_discrete(model)?;
        Self::new(&model.a, &model.b, k, &DMatrix::zeros(1, 1), dt)
    }

    /// Sample time in seconds.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// Number of states.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }

    /// The Nyquist frequency `pi / dt` in rad/s.
    pub fn nyquist(&self) -> f64 {
        PI / self.dt
    }

    /// The state matrix of the closed loop under unit negative feedback
    /// `u = -y`: `A - B (1 + D)^-1 C`, or `None` if `1 + D = 0` (the loop is
    /// not well posed).
    pub fn closed_loop_a(&self) -> Option<DMatrix<f64>> {
        let s = 1.0 + self.d;
        (s != 0.0).then(|| &self.a - &self.b * &self.c / s)
    }

    /// The response at frequency `omega` (rad/s), `z = e^{j omega dt}`.
    ///
    /// # Errors
    /// [`MpcError::Numerical`] if `z` is (numerically) a pole, so that the
    /// response is not finite.
    pub fn eval(&self, omega: f64) -> Result<Complex<f64>> {
        self.eval_opt(omega).ok_or_else(|| {
            MpcError::numerical(
                "frequency response",
                format!("pole on the unit circle at w = {omega} rad/s"),
            )
        })
    }

    /// The response at each of `omegas` (rad/s).
    ///
    /// # Errors
    /// As [`SisoDiscrete::eval`].
    pub fn response(&self, omegas: &[f64]) -> Result<Vec<Complex<f64>>> {
        omegas.iter().map(|&w| self.eval(w)).collect()
    }

    /// The response, or `None` at a pole.
    pub(crate) fn eval_opt(&self, omega: f64) -> Option<Complex<f64>> {
        let n = self.nx();
        let theta = omega * self.dt;
        // Use the exact values at the real-axis points, so L(1), L(-1) are real.
        let z = if theta == 0.0 {
            Complex::new(1.0, 0.0)
        } else if theta == PI {
            Complex::new(-1.0, 0.0)
        } else {
            Complex::from_polar(1.0, theta)
        };
        if n == 0 {
            return Some(Complex::new(self.d, 0.0));
        }
        let m = DMatrix::from_fn(n, n, |i, j| {
            let aij = Complex::new(-self.a[(i, j)], 0.0);
            if i == j {
                aij + z
            } else {
                aij
            }
        });
        let rhs = self.b.map(|x| Complex::new(x, 0.0));
        let x = m.lu().solve(&rhs)?;
        let mut v = Complex::new(self.d, 0.0);
        for i in 0..n {
            v += x[(i, 0)] * self.c[(0, i)];
        }
        if theta == 0.0 || theta == PI {
            v.im = 0.0;
        }
        (v.re.is_finite() && v.im.is_finite()).then_some(v)
    }
}

fn require_discrete(model: &LinearModel) -> Result<f64> {
    model.dt.ok_or_else(|| {
        MpcError::setting("dt", "frequency analysis needs a discrete model (use zoh)")
    })
}

/// Frequency response `C (e^{j w dt} I - A)^-1 B + D` of a single-input
/// single-output discrete system at each `omegas[i]` (rad/s), one complex
/// linear solve per frequency. See [`SisoDiscrete`] for the loop transfer of
/// a state feedback.
///
/// ```
/// use nalgebra::dmatrix;
/// // One-step delay z^-1 at w dt = pi/2: e^{-j pi/2} = -j.
/// let h = recede::analysis::freq_response_discrete(&dmatrix![0.0], &dmatrix![1.0],
///     &dmatrix![1.0], &dmatrix![0.0], 0.1, &[std::f64::consts::PI / 0.2]).unwrap();
/// assert!((h[0].im + 1.0).abs() < 1e-12 && h[0].re.abs() < 1e-12);
/// ```
///
/// # Errors
/// As [`SisoDiscrete::new`] and [`SisoDiscrete::eval`].
pub fn freq_response_discrete(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    dt: f64,
    omegas: &[f64],
) -> Result<Vec<Complex<f64>>> {
    SisoDiscrete::new(a, b, c, d, dt)?.response(omegas)
}

/// A logarithmic frequency grid ending at the Nyquist frequency `pi/dt`
/// (inclusive), used by [`bode`] and [`crate::analysis::margins`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FreqGrid {
    /// How many decades below the Nyquist frequency the grid starts.
    /// Default 5 (for `dt = 0.1`: from 3.1e-4 to 31.4 rad/s).
    pub decades: f64,
    /// Grid points per decade. Default 400.
    pub points_per_decade: usize,
}

impl Default for FreqGrid {
    fn default() -> Self {
        FreqGrid {
            decades: 5.0,
            points_per_decade: 400,
        }
    }
}

impl FreqGrid {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`MpcError::Setting`] if `decades` is not positive and finite or
    /// `points_per_decade` is zero.
    pub fn validate(&self) -> Result<()> {
        if !(self.decades.is_finite() && self.decades > 0.0) {
            return Err(MpcError::setting("decades", "must be positive and finite"));
        }
        if self.points_per_decade == 0 {
            return Err(MpcError::setting("points_per_decade", "must be at least 1"));
        }
        Ok(())
    }

    /// The grid for sample time `dt`: increasing, log-spaced, the last point
    /// exactly `pi/dt`.
    ///
    /// # Errors
    /// As [`FreqGrid::validate`], and [`MpcError::Setting`] for a
    /// non-positive `dt`.
    pub fn omegas(&self, dt: f64) -> Result<Vec<f64>> {
        self.validate()?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(MpcError::setting("dt", "must be positive and finite"));
        }
        let nyq = PI / dt;
        let steps = (self.decades * self.points_per_decade as f64)
            .ceil()
            .max(1.0) as usize;
        let mut w: Vec<f64> = (0..=steps)
            .map(|i| nyq * 10f64.powf(-self.decades * (steps - i) as f64 / steps as f64))
            .collect();
        w[steps] = nyq;
        Ok(w)
    }
}

/// A Bode diagram: magnitude in dB and phase in degrees at each frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Bode {
    /// Frequencies in rad/s, increasing, the last the Nyquist frequency.
    pub omega: Vec<f64>,
    /// Magnitude `20 log10 |H|` in dB.
    pub mag_db: Vec<f64>,
    /// Phase in degrees, unwrapped (continuous along the grid; the first
    /// point is in (-180, 180]).
    pub phase_deg: Vec<f64>,
}

/// The Bode diagram of `sys` on `grid` (up to the Nyquist frequency
/// inclusive).
///
/// ```
/// use nalgebra::dmatrix;
/// use recede::analysis::{bode, FreqGrid, SisoDiscrete};
/// // Two-step delay: phase -2 w dt, unwrapped to -360 deg at Nyquist.
/// let l = SisoDiscrete::new(&dmatrix![0.0, 0.0; 1.0, 0.0], &dmatrix![1.0; 0.0],
///     &dmatrix![0.0, 1.0], &dmatrix![0.0], 0.1).unwrap();
/// let b = bode(&l, &FreqGrid::default()).unwrap();
/// assert!((b.phase_deg.last().unwrap() + 360.0).abs() < 1e-9);
/// ```
///
/// # Errors
/// As [`FreqGrid::omegas`] and [`SisoDiscrete::eval`] (a pole on the unit
/// circle at a grid frequency).
pub fn bode(sys: &SisoDiscrete, grid: &FreqGrid) -> Result<Bode> {
    let omega = grid.omegas(sys.dt())?;
    let h = sys.response(&omega)?;
    let mag_db = h.iter().map(|v| 20.0 * v.norm().log10()).collect();
    Ok(Bode {
        omega,
        mag_db,
        phase_deg: unwrap_deg(&h),
    })
}

/// Phases in degrees, each shifted by a multiple of 360 to be within 180 of
/// the previous one.
pub(crate) fn unwrap_deg(h: &[Complex<f64>]) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::with_capacity(h.len());
    for v in h {
        let p = v.arg().to_degrees();
        let p = match out.last() {
            Some(&prev) => p + 360.0 * ((prev - p) / 360.0).round(),
            None => p,
        };
        out.push(p);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn first_order_lag_matches_closed_form() {
        // H(z) = 1/(z - a): H(e^{jt}) = 1/(e^{jt} - a).
        let a = 0.6;
        let dt = 0.05;
        let sys = SisoDiscrete::new(
            &dmatrix![a],
            &dmatrix![1.0],
            &dmatrix![1.0],
            &dmatrix![0.0],
            dt,
        )
        .unwrap();
        for w in [0.1, 3.0, 20.0, PI / dt] {
            let want = Complex::new(1.0, 0.0) / (Complex::from_polar(1.0, w * dt) - a);
            assert!((sys.eval(w).unwrap() - want).norm() < 1e-12);
        }
    }

    #[test]
    fn grid_ends_at_nyquist_and_phase_is_continuous() {
        let g = FreqGrid::default().omegas(0.1).unwrap();
        assert_eq!(*g.last().unwrap(), PI / 0.1);
        assert!(g.windows(2).all(|w| w[0] < w[1]));
        // Three-step delay: phase -3 w dt, reaching -540 at Nyquist.
        let sys = SisoDiscrete::new(
            &dmatrix![0.0, 0.0, 0.0; 1.0, 0.0, 0.0; 0.0, 1.0, 0.0],
            &dmatrix![1.0; 0.0; 0.0],
            &dmatrix![0.0, 0.0, 1.0],
            &dmatrix![0.0],
            0.1,
        )
        .unwrap();
        let b = bode(&sys, &FreqGrid::default()).unwrap();
        for (w, p) in b.omega.iter().zip(&b.phase_deg) {
            assert!((p + 3.0 * (w * 0.1).to_degrees()).abs() < 1e-8, "{w} {p}");
        }
        assert!(b.mag_db.iter().all(|m| m.abs() < 1e-10));
    }

    #[test]
    fn pole_on_unit_circle_is_an_error_not_a_panic() {
        let sys = SisoDiscrete::new(
            &dmatrix![1.0],
            &dmatrix![1.0],
            &dmatrix![1.0],
            &dmatrix![0.0],
            0.1,
        )
        .unwrap();
        assert!(matches!(sys.eval(0.0), Err(MpcError::Numerical { .. })));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let a = dmatrix![0.5];
        assert!(
            SisoDiscrete::new(&a, &dmatrix![1.0, 1.0], &dmatrix![1.0], &dmatrix![0.0], 0.1)
                .is_err()
        );
        assert!(
            SisoDiscrete::new(&a, &dmatrix![1.0], &dmatrix![1.0], &dmatrix![0.0], 0.0).is_err()
        );
        let cont = LinearModel::continuous(a.clone(), dmatrix![1.0], dmatrix![1.0], dmatrix![0.0])
            .unwrap();
        assert!(SisoDiscrete::loop_transfer(&cont, &dmatrix![1.0]).is_err());
        assert!(FreqGrid {
            decades: 0.0,
            points_per_decade: 10
        }
        .validate()
        .is_err());
    }
}
