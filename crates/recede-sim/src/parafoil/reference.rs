//! The guidance references of 9.2 and a simple baseline guidance law.

use super::drop::Guidance;
use recede_plants::parafoil::{wrap_angle, ParafoilParams, PSI, X, Y, YAW_RATE};
use recede_plants::wind::WindProfile;

/// The heading whose ground velocity points at the target at the origin
/// (9.1): with `psi_LOS = atan2(-y, -x)`,
/// `psi_ref = psi_LOS + asin(clamp((Wx sin psi_LOS - Wy cos psi_LOS) / h0, -1, 1))`.
///
/// ```
/// use recede_sim::parafoil::heading_reference;
/// // South of the target in a west-to-east cross wind: crab to the west of north.
/// let psi = heading_reference(-1000.0, 0.0, [0.0, 10.0], 47.54);
/// assert!(psi < 0.0 && (psi + (10.0f64 / 47.54).asin()).abs() < 1e-12);
/// ```
pub fn heading_reference(x: f64, y: f64, wind: [f64; 2], h0: f64) -> f64 {
    let los = (-y).atan2(-x);
    let (s, c) = los.sin_cos();
    let cross = ((wind[0] * s - wind[1] * c) / h0).clamp(-1.0, 1.0);
    wrap_angle(los + cross.asin())
}

/// The radius reference against altitude (Fig 9-2): `((h0 - 25) / v0) · altitude`.
pub fn radius_reference(params: &ParafoilParams, altitude: f64) -> f64 {
    params.radius_slope() * altitude.max(0.0)
}

/// A baseline (not from the thesis): proportional line-of-sight heading
/// control `u = clamp(k_psi · wrap(psi_ref - psi) - k_rate · psidot, -1, 1)`,
/// one control per `dt`. It ignores the preview and the radius reference;
/// it serves as a yardstick and to exercise the drop machinery.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LineOfSight {
    /// Sample time (s).
    pub dt: f64,
    /// Heading gain (per rad).
    pub k_psi: f64,
    /// Yaw-rate damping (per rad/s).
    pub k_rate: f64,
    /// Horizontal airspeed h0 (ft/s).
    pub h0: f64,
}

impl Default for LineOfSight {
    fn default() -> Self {
        LineOfSight {
            dt: 0.5,
            k_psi: 1.0,
            k_rate: 2.0,
            h0: ParafoilParams::default().horizontal_speed,
        }
    }
}

impl Guidance for LineOfSight {
    fn dt(&self) -> f64 {
        self.dt
    }
    fn applied(&self) -> usize {
        1
    }
    fn command(
        &mut self,
        _t: f64,
        x: &[f64],
        wind_now: [f64; 2],
        _preview: &WindProfile,
        u: &mut [f64],
    ) -> recede::Result<()> {
        let psi_ref = heading_reference(x[X], x[Y], wind_now, self.h0);
        let e = wrap_angle(psi_ref - x[PSI]);
        u[0] = (self.k_psi * e - self.k_rate * x[YAW_RATE]).clamp(-1.0, 1.0);
        Ok(())
    }
}
