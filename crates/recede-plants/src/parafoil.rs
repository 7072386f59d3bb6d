//! The Para-Flite 10K guided parafoil in trim (thesis Chapters 8, 9; docs/models.md §3).
//!
//! NED frame: x north, y east, z down (altitude = `-z`), feet and seconds.
//! State `[x, y, z, psi, s1, s2, s3]`, input `u = delta |delta|` (delta the
//! brake deflection fraction in `[-1, 1]`, so `|u| <= 1`), disturbance
//! `v = [Wx, Wy]` (wind toward north and east, ft/s):
//!
//! ```text
//! xdot = h0 cos(psi) + Wx,   ydot = h0 sin(psi) + Wy,   zdot = v0,   psidot = s1
//! s1' = -a2 s1 + s2 + b2 u,  s2' = -a1 s1 + s3 + b1 u,  s3' = -a0 s1 + b0 u
//! ```
//!
//! The last three lines are the observer-canonical realisation of the
//! yaw-rate transfer function (8.6)
//! `psidot(s)/u(s) = 1e-2 (0.1 s^2 + 1.5 s + 7.2) / (s^3 + 2.8 s^2 + 1.3 s + 0.3)`,
//! whose DC gain is `0.072 / 0.3 = 0.24` rad/s. The output is `[r, psi]`
//! with `r = sqrt(x^2 + y^2)` the distance to the target at the origin.
//!
//! [`Parafoil`] takes the wind as the disturbance input `v`;
//! [`ParafoilInWind`] looks the wind up from the altitude inside the
//! right-hand side (the true plant in a wind profile, or the predictor with
//! a LIDAR preview). [`touchdown`] interpolates the landing point within the
//! step that crosses `z = 0`.

use crate::error::{positive, PlantError, Result};
use nalgebra::DMatrix;
use recede::{Dynamics, LinearModel};
use serde::{Deserialize, Serialize};

/// Number of states of the parafoil model.
pub const NX: usize = 7;
/// Index of the north position x (ft).
pub const X: usize = 0;
/// Index of the east position y (ft).
pub const Y: usize = 1;
/// Index of the down position z (ft; altitude is `-z`).
pub const Z: usize = 2;
/// Index of the heading psi (rad, from north toward east).
pub const PSI: usize = 3;
/// Index of the yaw rate `s1 = psidot` (rad/s).
pub const YAW_RATE: usize = 4;

/// Parameters of the trimmed parafoil (docs/models.md §3 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ParafoilParams {
    /// Horizontal airspeed h0 (ft/s). Default 47.54 (48.59 ft/s at 11.93 deg glide).
    pub horizontal_speed: f64,
    /// Sink rate v0 (ft/s). Default 10.04.
    pub sink_rate: f64,
    /// Numerator `[b2, b1, b0]` of the yaw-rate transfer function (rad/s per
    /// unit u). Default `[0.001, 0.015, 0.072]`.
    pub numerator: [f64; 3],
    /// Denominator `[a2, a1, a0]` of `s^3 + a2 s^2 + a1 s + a0`. Default `[2.8, 1.3, 0.3]`.
    pub denominator: [f64; 3],
}

impl Default for ParafoilParams {
    fn default() -> Self {
        ParafoilParams {
            horizontal_speed: 47.54,
            sink_rate: 10.04,
            numerator: [0.001, 0.015, 0.072],
            denominator: [2.8, 1.3, 0.3],
        }
    }
}

impl ParafoilParams {
    /// Checks that the speeds are positive, the coefficients finite and the
    /// yaw-rate denominator stable (Routh-Hurwitz for a cubic:
    /// `a2, a1, a0 > 0` and `a2 a1 > a0`).
    ///
    /// # Errors
    /// [`PlantError::Parameter`] naming the parameter.
    pub fn validate(&self) -> Result<()> {
        positive("horizontal_speed", self.horizontal_speed, false)?;
        positive("sink_rate", self.sink_rate, false)?;
        for (i, b) in self.numerator.iter().enumerate() {
            if !b.is_finite() {
                return Err(PlantError::Parameter {
                    name: format!("numerator[{i}]"),
                    value: *b,
                    reason: "must be finite".into(),
                });
            }
        }
        for (i, a) in self.denominator.iter().enumerate() {
            positive(&format!("denominator[{i}]"), *a, false)?;
        }
        let [a2, a1, a0] = self.denominator;
        if a2 * a1 <= a0 {
            return Err(PlantError::Parameter {
                name: "denominator".into(),
                value: a2 * a1 - a0,
                reason: "the yaw-rate dynamics must be stable (a2 a1 > a0)".into(),
            });
        }
        Ok(())
    }

    /// The DC gain of the yaw-rate transfer function, `b0 / a0` (rad/s per unit u).
    pub fn dc_gain(&self) -> f64 {
        self.numerator[2] / self.denominator[2]
    }

    /// The radius-reference slope `(h0 - 25) / v0` of Fig 9-2 (ft of
    /// distance per ft of altitude; 2.244 for the defaults).
    pub fn radius_slope(&self) -> f64 {
        (self.horizontal_speed - 25.0) / self.sink_rate
    }

    /// Time to descend `altitude` ft, `altitude / v0` (s).
    pub fn descent_time(&self, altitude: f64) -> f64 {
        altitude / self.sink_rate
    }
}

/// The control `u = delta |delta|` of a deflection fraction `delta`
/// (clamped to `[-1, 1]`).
pub fn deflection_to_u(delta: f64) -> f64 {
    let d = delta.clamp(-1.0, 1.0);
    d * d.abs()
}

/// The deflection fraction of a control, the inverse of [`deflection_to_u`]
/// on `[-1, 1]`: `delta = sign(u) sqrt(|u|)`.
pub fn u_to_deflection(u: f64) -> f64 {
    let u = u.clamp(-1.0, 1.0);
    u.signum() * u.abs().sqrt()
}

/// Wraps an angle to `[-pi, pi)`.
pub fn wrap_angle(a: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let w = (a + PI).rem_euclid(TAU) - PI;
    if w >= PI {
        w - TAU
    } else {
        w
    }
}

/// The parafoil model with the wind as the disturbance input (`nv = 2`).
///
/// By default the model saturates the input (`u` clamped to `[-1, 1]`
/// inside [`Dynamics::rhs`], as the real brakes do); a predictor whose
/// sensitivities come from perturbed controls uses
/// [`Parafoil::unsaturated`], so that a perturbation beyond the limits is
/// not flattened.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Parafoil {
    p: ParafoilParams,
    saturate: bool,
}

impl Parafoil {
    /// Builds the model.
    ///
    /// ```
    /// use recede::Dynamics;
    /// let p = recede_plants::parafoil::Parafoil::new(Default::default()).unwrap();
    /// assert_eq!((p.nx(), p.nu(), p.nv(), p.ny()), (7, 1, 2, 2));
    /// assert!((p.params().dc_gain() - 0.24).abs() < 1e-12);
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Parameter`] for a bad parameter.
    pub fn new(params: ParafoilParams) -> Result<Self> {
        params.validate()?;
        Ok(Parafoil {
            p: params,
            saturate: true,
        })
    }

    /// The same model without input saturation (for predictors).
    pub fn unsaturated(self) -> Self {
        Parafoil {
            saturate: false,
            ..self
        }
    }

    /// Whether the input is clamped to `[-1, 1]`.
    pub fn saturates(&self) -> bool {
        self.saturate
    }

    /// The parameters.
    pub fn params(&self) -> &ParafoilParams {
        &self.p
    }

    /// The right-hand side with the wind `(wx, wy)` given.
    pub fn rhs_with_wind(&self, x: &[f64], u: f64, wx: f64, wy: f64, dx: &mut [f64]) {
        let ParafoilParams {
            horizontal_speed: h0,
            sink_rate: v0,
            numerator: [b2, b1, b0],
            denominator: [a2, a1, a0],
        } = self.p;
        let u = if self.saturate { u.clamp(-1.0, 1.0) } else { u };
        let (s, c) = x[PSI].sin_cos();
        let s1 = x[4];
        dx[X] = h0 * c + wx;
        dx[Y] = h0 * s + wy;
        dx[Z] = v0;
        dx[PSI] = s1;
        dx[4] = -a2 * s1 + x[5] + b2 * u;
        dx[5] = -a1 * s1 + x[6] + b1 * u;
        dx[6] = -a0 * s1 + b0 * u;
    }

    /// The yaw-rate dynamics `[s1, s2, s3]` as a continuous state-space
    /// model with output `psidot = s1`.
    ///
    /// # Errors
    /// Never for validated parameters (dimension checks of [`LinearModel`]).
    pub fn yaw_rate_model(&self) -> recede::Result<LinearModel> {
        let [b2, b1, b0] = self.p.numerator;
        let [a2, a1, a0] = self.p.denominator;
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(3, 3, &[
            -a2, 1.0, 0.0,
            -a1, 0.0, 1.0,
            -a0, 0.0, 0.0,
        ]);
        let b = DMatrix::from_column_slice(3, 1, &[b2, b1, b0]);
        let c = DMatrix::from_row_slice(1, 3, &[1.0, 0.0, 0.0]);
        LinearModel::continuous(a, b, c, DMatrix::zeros(1, 1))
    }

    /// The initial state at `(x, y)`, altitude `altitude` ft, heading `psi`,
    /// yaw dynamics at rest.
    pub fn initial_state(x: f64, y: f64, altitude: f64, psi: f64) -> [f64; NX] {
        [x, y, -altitude, psi, 0.0, 0.0, 0.0]
    }
}

impl Dynamics for Parafoil {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        1
    }
    fn nv(&self) -> usize {
        2
    }
    fn ny(&self) -> usize {
        2
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        self.rhs_with_wind(x, u[0], v[0], v[1], dx);
    }
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        y[0] = x[X].hypot(x[Y]);
        y[1] = x[PSI];
    }
}

/// Wind as a function of altitude: north and east components (ft/s) at
/// `altitude` ft above ground.
pub trait WindField {
    /// The wind `[Wx, Wy]` (toward north, toward east) at `altitude`.
    fn wind_at(&self, altitude: f64) -> [f64; 2];
}

/// No wind.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Calm;

impl WindField for Calm {
    fn wind_at(&self, _altitude: f64) -> [f64; 2] {
        [0.0, 0.0]
    }
}

impl<W: WindField + ?Sized> WindField for &W {
    fn wind_at(&self, altitude: f64) -> [f64; 2] {
        (**self).wind_at(altitude)
    }
}

/// The parafoil in a wind field: the wind is looked up from the altitude
/// `-z` at every evaluation of the right-hand side (`nv = 0`).
#[derive(Debug, Clone, Copy)]
pub struct ParafoilInWind<W> {
    /// The parafoil model.
    pub parafoil: Parafoil,
    /// The wind field.
    pub wind: W,
}

impl<W: WindField> ParafoilInWind<W> {
    /// The parafoil in `wind`.
    pub fn new(parafoil: Parafoil, wind: W) -> Self {
        ParafoilInWind { parafoil, wind }
    }
}

impl<W: WindField> Dynamics for ParafoilInWind<W> {
    fn nx(&self) -> usize {
        NX
    }
    fn nu(&self) -> usize {
        1
    }
    fn ny(&self) -> usize {
        2
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        let [wx, wy] = self.wind.wind_at(-x[Z]);
        self.parafoil.rhs_with_wind(x, u[0], wx, wy, dx);
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        self.parafoil.output(t, x, u, v, y);
    }
}

/// The landing point of a step that crosses the ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Touchdown {
    /// Time of touchdown (s).
    pub t: f64,
    /// North position (ft).
    pub x: f64,
    /// East position (ft).
    pub y: f64,
    /// Heading at touchdown (rad).
    pub psi: f64,
}

impl Touchdown {
    /// Distance from the target at the origin (ft).
    pub fn miss(&self) -> f64 {
        self.x.hypot(self.y)
    }
}

/// The touchdown within the step from `(t0, x0)` to `(t1, x1)` if it
/// crosses `z = 0` (from above, `z0 < 0 <= z1`), by linear interpolation in
/// `z` (exact in time, since `zdot = v0` is constant; the horizontal error
/// is of the order of the step's curvature times its length squared).
pub fn touchdown(t0: f64, x0: &[f64], t1: f64, x1: &[f64]) -> Option<Touchdown> {
    let (z0, z1) = (x0[Z], x1[Z]);
    if !(z0 < 0.0 && z1 >= 0.0) {
        return None;
    }
    let f = -z0 / (z1 - z0);
    let lerp = |a: f64, b: f64| a + f * (b - a);
    Some(Touchdown {
        t: lerp(t0, t1),
        x: lerp(x0[X], x1[X]),
        y: lerp(x0[Y], x1[Y]),
        psi: lerp(x0[PSI], x1[PSI]),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deflection_roundtrip_and_saturation() {
        for d in [-1.0, -0.5, -0.1, 0.0, 0.3, 1.0] {
            assert!((u_to_deflection(deflection_to_u(d)) - d).abs() < 1e-12);
        }
        assert_eq!(deflection_to_u(2.0), 1.0);
        assert_eq!(deflection_to_u(-0.5), -0.25);
    }

    #[test]
    fn wrap_is_half_open() {
        use std::f64::consts::PI;
        assert!((wrap_angle(PI) + PI).abs() < 1e-15);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-0.25) + 0.25).abs() < 1e-15);
    }

    #[test]
    fn touchdown_interpolates_between_samples() {
        let a = [0.0, 0.0, -5.0, 0.0, 0.0, 0.0, 0.0];
        let b = [10.0, 20.0, 5.0, 0.2, 0.0, 0.0, 0.0];
        let td = touchdown(1.0, &a, 2.0, &b).unwrap();
        assert!((td.t - 1.5).abs() < 1e-12 && (td.x - 5.0).abs() < 1e-12);
        assert!((td.y - 10.0).abs() < 1e-12 && (td.miss() - 125f64.sqrt()).abs() < 1e-12);
        assert!(touchdown(0.0, &b, 1.0, &b).is_none());
    }

    #[test]
    fn unstable_denominator_is_rejected() {
        let err = Parafoil::new(ParafoilParams {
            denominator: [0.1, 0.1, 0.3],
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("denominator"));
    }

    #[test]
    fn wind_field_drives_ground_speed() {
        struct Head;
        impl WindField for Head {
            fn wind_at(&self, _a: f64) -> [f64; 2] {
                [-10.0, 0.0]
            }
        }
        let m = ParafoilInWind::new(Parafoil::new(Default::default()).unwrap(), Head);
        let mut dx = [0.0; NX];
        m.rhs(
            0.0,
            &Parafoil::initial_state(0.0, 0.0, 100.0, 0.0),
            &[0.0],
            &[],
            &mut dx,
        );
        assert!((dx[X] - 37.54).abs() < 1e-12 && (dx[Z] - 10.04).abs() < 1e-12);
    }
}
