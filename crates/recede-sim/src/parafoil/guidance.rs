//! The guidance laws a study can use, as plain data.

use super::drop::Guidance;
use super::nmpc::{NmpcGuidance, NmpcGuidanceSettings};
use super::reference::LineOfSight;
use crate::error::{Result, SimError};
use recede_plants::parafoil::Parafoil;
use serde::{Deserialize, Serialize};

/// Which guidance flies the drops.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum GuidanceSpec {
    /// The docs/models.md §3 nonlinear MPC ([`NmpcGuidance`]).
    Nmpc(NmpcGuidanceSettings),
    /// The proportional line-of-sight baseline ([`LineOfSight`]; not from the thesis).
    LineOfSight {
        /// Sample time (s). Default 0.5.
        #[serde(default = "half")]
        dt: f64,
        /// Heading gain. Default 1.
        #[serde(default = "one")]
        k_psi: f64,
        /// Yaw-rate damping. Default 2.
        #[serde(default = "two")]
        k_rate: f64,
    },
}

fn half() -> f64 {
    0.5
}
fn one() -> f64 {
    1.0
}
fn two() -> f64 {
    2.0
}

impl Default for GuidanceSpec {
    fn default() -> Self {
        GuidanceSpec::Nmpc(NmpcGuidanceSettings::default())
    }
}

impl GuidanceSpec {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`SimError::Mpc`] with a setting error naming the field.
    pub fn validate(&self) -> Result<()> {
        match *self {
            GuidanceSpec::Nmpc(s) => Ok(s.validate()?),
            GuidanceSpec::LineOfSight { dt, k_psi, k_rate } => {
                for (name, v) in [("dt", dt), ("k_psi", k_psi), ("k_rate", k_rate)] {
                    if !(v.is_finite() && v >= 0.0) || (name == "dt" && v == 0.0) {
                        return Err(SimError::Mpc(recede::MpcError::setting(
                            name,
                            format!("must be finite and positive, got {v}"),
                        )));
                    }
                }
                Ok(())
            }
        }
    }

    /// Builds the guidance for a drop with LIDAR look-ahead `look_ahead` ft.
    ///
    /// # Errors
    /// Construction errors of the controller.
    pub fn build(&self, parafoil: &Parafoil, look_ahead: f64) -> Result<Box<dyn Guidance>> {
        match *self {
            GuidanceSpec::Nmpc(s) => Ok(Box::new(NmpcGuidance::new(parafoil, look_ahead, s)?)),
            GuidanceSpec::LineOfSight { dt, k_psi, k_rate } => Ok(Box::new(LineOfSight {
                dt,
                k_psi,
                k_rate,
                h0: parafoil.params().horizontal_speed,
            })),
        }
    }
}
