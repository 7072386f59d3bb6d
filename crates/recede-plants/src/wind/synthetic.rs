//! Seeded synthetic wind profiles (docs/models.md §3).
//!
//! Mean wind speed against height by the log law
//! `U(h) = U20 ln(h / z0) / ln(20 / z0)` (z0 = 0.15 ft, MIL-F-8785C) or the
//! power law `U(h) = U20 (h / 20)^alpha`; `U20` is chosen so that the mean
//! speed over `[0, top]` equals a drawn speed (log-normal with the thesis's
//! mean 7.1 ft/s and standard deviation 8.3 ft/s by default). The direction
//! the wind blows toward is uniform on `[0, 2 pi)` at the ground and turns
//! linearly with height (veer, rate uniform in `[0.02, 0.1]` deg/m, random
//! sense). Turbulence is Dryden with the MIL-F-8785C low-altitude lengths
//! and intensities, `L_u = L_v = h / (0.177 + 0.000823 h)^1.2`,
//! `sigma_u = sigma_v = 0.1 U20 / (0.177 + 0.000823 h)^0.4`, frozen in
//! altitude: a first-order Gauss-Markov sequence along the height grid with
//! correlation `exp(-dz / L)` and unit variance, scaled by the local
//! `sigma(h)` (the Dryden longitudinal form, used for both
//! horizontal components; the vertical gust is not modelled since the
//! parafoil model has a fixed sink rate).

use super::WindProfile;
use crate::error::{PlantError, Result};
use crate::random::{normal, Rng};
use serde::{Deserialize, Serialize};

/// Feet per metre.
const FT_PER_M: f64 = 3.280_839_895;

/// The mean-wind law against height.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum MeanLaw {
    /// `U20 ln(h / z0) / ln(20 / z0)`, zero below `z0` (ft).
    Log {
        /// Roughness length z0 (ft).
        z0: f64,
    },
    /// `U20 (h / 20)^alpha`.
    Power {
        /// The exponent alpha.
        alpha: f64,
    },
}

impl MeanLaw {
    /// The speed at height `h` (ft) relative to the speed at 20 ft.
    pub fn shape(&self, h: f64) -> f64 {
        match *self {
            MeanLaw::Log { z0 } => {
                if h <= z0 {
                    0.0
                } else {
                    (h / z0).ln() / (20.0 / z0).ln()
                }
            }
            MeanLaw::Power { alpha } => (h.max(0.0) / 20.0).powf(alpha),
        }
    }
}

/// Settings of the synthetic wind generator.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SyntheticWind {
    /// Mean-wind law. Default log law with z0 = 0.15 ft.
    pub law: MeanLaw,
    /// Mean of the drawn mean speed over `[0, top]` (ft/s). Default 7.1 (thesis).
    pub mean_speed: f64,
    /// Standard deviation of the drawn mean speed (ft/s), log-normal; 0
    /// fixes the speed at `mean_speed`. Default 8.3 (thesis).
    pub speed_std: f64,
    /// Smallest veer rate (deg/m). Default 0.02.
    pub veer_min: f64,
    /// Largest veer rate (deg/m). Default 0.1.
    pub veer_max: f64,
    /// Dryden turbulence on or off. Default on.
    pub turbulence: bool,
    /// Height of the profile's top (ft). Default 1000.
    pub top: f64,
    /// Spacing of the samples (ft). Default 10.
    pub spacing: f64,
}

impl Default for SyntheticWind {
    fn default() -> Self {
        SyntheticWind {
            law: MeanLaw::Log { z0: 0.15 },
            mean_speed: 7.1,
            speed_std: 8.3,
            veer_min: 0.02,
            veer_max: 0.1,
            turbulence: true,
            top: 1000.0,
            spacing: 10.0,
        }
    }
}

impl SyntheticWind {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`PlantError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: &str| {
            Err(PlantError::Setting {
                name: name.into(),
                reason: reason.into(),
            })
        };
        match self.law {
            MeanLaw::Log { z0 } if !(z0.is_finite() && z0 > 0.0 && z0 < 20.0) => {
                return bad("law.z0", "must be in (0, 20) ft")
            }
            MeanLaw::Power { alpha } if !(alpha.is_finite() && alpha > 0.0) => {
                return bad("law.alpha", "must be positive")
            }
            _ => {}
        }
        if !(self.mean_speed.is_finite() && self.mean_speed >= 0.0) {
            return bad("mean_speed", "must be finite and >= 0");
        }
        if !(self.speed_std.is_finite() && self.speed_std >= 0.0) {
            return bad("speed_std", "must be finite and >= 0");
        }
        if !(self.veer_min.is_finite() && self.veer_max.is_finite())
            || self.veer_min < 0.0
            || self.veer_max < self.veer_min
        {
            return bad("veer_min/veer_max", "need 0 <= veer_min <= veer_max");
        }
        if !(self.top.is_finite() && self.top > 0.0) {
            return bad("top", "must be positive");
        }
        if !(self.spacing.is_finite() && self.spacing > 0.0 && self.spacing <= self.top) {
            return bad("spacing", "must be positive and at most top");
        }
        Ok(())
    }

    /// Draws a profile from `seed` (the same seed gives the same profile).
    ///
    /// ```
    /// use recede_plants::wind::synthetic::SyntheticWind;
    /// let s = SyntheticWind { speed_std: 0.0, turbulence: false, ..Default::default() };
    /// let w = s.generate(7).unwrap();
    /// assert!((w.mean_speed(0.0, 1000.0) - 7.1).abs() < 0.05);
    /// assert_eq!(w, s.generate(7).unwrap());
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Setting`] for invalid settings.
    pub fn generate(&self, seed: u64) -> Result<WindProfile> {
        self.validate()?;
        let mut rng = Rng::seed(seed);
        let speed = if self.speed_std == 0.0 || self.mean_speed == 0.0 {
            self.mean_speed
        } else {
            // Log-normal with the given mean and standard deviation.
            let s2 = (1.0 + (self.speed_std / self.mean_speed).powi(2)).ln();
            let mu = self.mean_speed.ln() - 0.5 * s2;
            (mu + s2.sqrt() * normal(&mut rng)).exp()
        };
        let dir0 = std::f64::consts::TAU * rng.uniform();
        let sense = if rng.uniform() < 0.5 { -1.0 } else { 1.0 };
        let veer = sense
            * (self.veer_min + (self.veer_max - self.veer_min) * rng.uniform())
            * std::f64::consts::PI
            / 180.0
            / FT_PER_M; // rad per ft
        let n = (self.top / self.spacing).ceil() as usize;
        let heights: Vec<f64> = (0..=n)
            .map(|k| (k as f64 * self.spacing).min(self.top))
            .collect();
        // Mean of the shape over [0, top] (trapezoid on the sample grid
        // refined 10x), to set U20 from the drawn mean speed.
        let fine = 10 * n;
        let mut mean_shape = 0.5 * (self.law.shape(0.0) + self.law.shape(self.top));
        for k in 1..fine {
            mean_shape += self.law.shape(self.top * k as f64 / fine as f64);
        }
        mean_shape /= fine as f64;
        let u20 = if mean_shape > 0.0 {
            speed / mean_shape
        } else {
            0.0
        };
        // Unit-variance Gauss-Markov sequences, scaled by the local intensity.
        let (mut gu, mut gv) = (0.0, 0.0);
        let (mut alt, mut north, mut east) = (Vec::new(), Vec::new(), Vec::new());
        for (k, &h) in heights.iter().enumerate() {
            if k > 0 && h <= heights[k - 1] {
                continue;
            }
            let mean = u20 * self.law.shape(h);
            let (mut tu, mut tv) = (0.0, 0.0);
            if self.turbulence {
                let hh = h.max(10.0);
                let base = 0.177 + 0.000823 * hh;
                let length = hh / base.powf(1.2);
                let sigma = 0.1 * u20 / base.powf(0.4);
                if k == 0 {
                    gu = normal(&mut rng);
                    gv = normal(&mut rng);
                } else {
                    let a = (-(h - heights[k - 1]) / length).exp();
                    let b = (1.0 - a * a).sqrt();
                    gu = a * gu + b * normal(&mut rng);
                    gv = a * gv + b * normal(&mut rng);
                }
                tu = sigma * gu;
                tv = sigma * gv;
            }
            let dir = dir0 + veer * h;
            let (s, c) = dir.sin_cos();
            // Along-wind (mean + gu) and cross-wind (gv) into north/east.
            let along = mean + tu;
            north.push(along * c - tv * s);
            east.push(along * s + tv * c);
            alt.push(h);
        }
        WindProfile::new(alt, north, east)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_law_is_one_at_20_ft() {
        let l = MeanLaw::Log { z0: 0.15 };
        assert!((l.shape(20.0) - 1.0).abs() < 1e-12);
        assert_eq!(l.shape(0.1), 0.0);
        let p = MeanLaw::Power { alpha: 1.0 / 7.0 };
        assert!((p.shape(20.0) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn drawn_speeds_match_the_requested_statistics() {
        let s = SyntheticWind {
            turbulence: false,
            ..Default::default()
        };
        let speeds: Vec<f64> = (0..2000)
            .map(|seed| s.generate(seed).unwrap().mean_speed(0.0, 1000.0))
            .collect();
        let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
        let var = speeds.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / speeds.len() as f64;
        // 2000 log-normal draws: standard error of the mean 8.3/sqrt(2000) = 0.19;
        // of the standard deviation (heavy tail) roughly 0.5. Bounds at about 3 sigma.
        assert!((mean - 7.1).abs() < 0.6, "mean {mean}");
        assert!((var.sqrt() - 8.3).abs() < 2.0, "std {}", var.sqrt());
    }

    #[test]
    fn veer_turns_the_wind_with_height() {
        let s = SyntheticWind {
            speed_std: 0.0,
            turbulence: false,
            veer_min: 0.05,
            veer_max: 0.05,
            ..Default::default()
        };
        let w = s.generate(3).unwrap();
        let d = |h: f64| {
            let [n, e] = w.at(h);
            e.atan2(n)
        };
        let turn = crate::parafoil::wrap_angle(d(1000.0) - d(100.0)).abs();
        let want = 0.05_f64.to_radians() * 900.0 / FT_PER_M;
        assert!((turn - want).abs() < 1e-9, "{turn} vs {want}");
    }

    #[test]
    fn turbulence_has_the_dryden_intensity() {
        let s = SyntheticWind {
            speed_std: 0.0,
            mean_speed: 20.0,
            veer_min: 0.0,
            veer_max: 0.0,
            ..Default::default()
        };
        let calm = SyntheticWind {
            turbulence: false,
            ..s
        };
        // Residual at 500 ft over many seeds against the intensity formula.
        let mut sq = 0.0;
        let n = 1000;
        for seed in 0..n {
            let (w, m) = (s.generate(seed).unwrap(), calm.generate(seed).unwrap());
            let (a, b) = (w.at(500.0), m.at(500.0));
            sq += (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2);
        }
        let rms = (sq / (2 * n) as f64).sqrt();
        let u20 = 20.0 / {
            let l = MeanLaw::Log { z0: 0.15 };
            (0..=10000).map(|k| l.shape(k as f64 * 0.1)).sum::<f64>() / 10001.0
        };
        let sigma = 0.1 * u20 / (0.177 + 0.000823 * 500.0f64).powf(0.4);
        // 2000 squared normal samples: relative error of the rms about 1.6 %; 6 % bound.
        assert!((rms / sigma - 1.0).abs() < 0.06, "rms {rms} vs {sigma}");
    }
}
