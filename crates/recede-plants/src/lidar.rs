//! A LIDAR wind sensor looking down from the parafoil (thesis 9.3, 10.1).
//!
//! At altitude `a` the sensor measures the wind at heights from
//! `max(a - d, 0)` to `a` every `spacing` ft, with the prediction distance
//! `d = min(L, a)` and `L` the look-ahead. The measurement is the true
//! profile, plus (optionally) a per-drop bias drawn once per sensor (per
//! component, `N(0, bias_std^2)`) and a Gaussian error drawn afresh for
//! every sample (`N(0, noise_std^2)` per component). A disabled sensor
//! ("no LIDAR") gives an empty preview, i.e. zero wind for the predictor.
//!
//! [`Lidar::measure`] fills a preallocated [`WindProfile`] in place: it does
//! not allocate.

use crate::error::{PlantError, Result};
use crate::parafoil::WindField;
use crate::random::{normal, Rng};
use crate::wind::WindProfile;
use serde::{Deserialize, Serialize};

/// Settings of the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LidarSettings {
    /// Whether there is a sensor at all. Default true.
    pub enabled: bool,
    /// Look-ahead L (ft). Default 200.
    pub look_ahead: f64,
    /// Spacing of the measured heights (ft). Default 10.
    pub spacing: f64,
    /// Standard deviation of the per-drop bias, per component (ft/s). Default 0.
    pub bias_std: f64,
    /// Standard deviation of the per-sample error, per component (ft/s). Default 0.
    pub noise_std: f64,
}

impl Default for LidarSettings {
    fn default() -> Self {
        LidarSettings {
            enabled: true,
            look_ahead: 200.0,
            spacing: 10.0,
            bias_std: 0.0,
            noise_std: 0.0,
        }
    }
}

impl LidarSettings {
    /// A perfect sensor with look-ahead `look_ahead` ft.
    pub fn perfect(look_ahead: f64) -> Self {
        LidarSettings {
            look_ahead,
            ..Default::default()
        }
    }

    /// No sensor: the predictor sees zero wind (`look_ahead` still sets the
    /// prediction distance).
    pub fn off(look_ahead: f64) -> Self {
        LidarSettings {
            enabled: false,
            look_ahead,
            ..Default::default()
        }
    }

    /// Checks that the look-ahead and spacing are positive and the error
    /// levels non-negative, all finite.
    ///
    /// # Errors
    /// [`PlantError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        for (name, v, zero_ok) in [
            ("look_ahead", self.look_ahead, false),
            ("spacing", self.spacing, false),
            ("bias_std", self.bias_std, true),
            ("noise_std", self.noise_std, true),
        ] {
            if !(v.is_finite() && (v > 0.0 || (zero_ok && v == 0.0))) {
                return Err(PlantError::Setting {
                    name: format!("lidar.{name}"),
                    reason: format!(
                        "must be finite and {}, got {v}",
                        if zero_ok { ">= 0" } else { "> 0" }
                    ),
                });
            }
        }
        Ok(())
    }

    /// The number of samples a preview holds at most.
    pub fn capacity(&self) -> usize {
        (self.look_ahead / self.spacing).ceil() as usize + 2
    }
}

/// The sensor: settings, its per-drop bias and its random stream.
#[derive(Debug, Clone)]
pub struct Lidar {
    settings: LidarSettings,
    bias: [f64; 2],
    rng: Rng,
    preview: WindProfile,
}

impl Lidar {
    /// A sensor; `seed` draws its bias and its per-sample errors.
    ///
    /// ```
    /// use recede_plants::lidar::{Lidar, LidarSettings};
    /// use recede_plants::wind::WindProfile;
    /// let mut lidar = Lidar::new(LidarSettings::perfect(100.0), 1).unwrap();
    /// let p = lidar.measure(&WindProfile::constant(3.0, -1.0), 500.0);
    /// assert_eq!(p.at(450.0), [3.0, -1.0]);
    /// assert_eq!((p.altitudes()[0], *p.altitudes().last().unwrap()), (400.0, 500.0));
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Setting`] for invalid settings.
    pub fn new(settings: LidarSettings, seed: u64) -> Result<Self> {
        settings.validate()?;
        let mut rng = Rng::seed(seed);
        let bias = [
            settings.bias_std * normal(&mut rng),
            settings.bias_std * normal(&mut rng),
        ];
        Ok(Lidar {
            settings,
            bias,
            rng,
            preview: WindProfile::with_capacity(settings.capacity()),
        })
    }

    /// The settings.
    pub fn settings(&self) -> &LidarSettings {
        &self.settings
    }

    /// The bias of this drop `[north, east]` (ft/s).
    pub fn bias(&self) -> [f64; 2] {
        self.bias
    }

    /// The prediction distance at `altitude`: `min(L, altitude)`, at least 0.
    pub fn distance(&self, altitude: f64) -> f64 {
        self.settings.look_ahead.min(altitude).max(0.0)
    }

    /// Measures the wind `truth` below `altitude` and returns the preview
    /// (empty, i.e. zero wind, when the sensor is disabled).
    pub fn measure<W: WindField + ?Sized>(&mut self, truth: &W, altitude: f64) -> &WindProfile {
        self.preview.clear();
        if !self.settings.enabled {
            return &self.preview;
        }
        let d = self.distance(altitude);
        let lo = altitude - d;
        let n = (d / self.settings.spacing).ceil() as usize;
        let ns = self.settings.noise_std;
        for k in 0..=n {
            let h = if k == n {
                altitude
            } else {
                lo + k as f64 * self.settings.spacing
            };
            let [wn, we] = truth.wind_at(h);
            let (en, ee) = if ns > 0.0 {
                (ns * normal(&mut self.rng), ns * normal(&mut self.rng))
            } else {
                (0.0, 0.0)
            };
            self.preview
                .push(h, wn + self.bias[0] + en, we + self.bias[1] + ee);
        }
        &self.preview
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disabled_sensor_sees_no_wind() {
        let mut l = Lidar::new(LidarSettings::off(200.0), 0).unwrap();
        assert_eq!(
            l.measure(&WindProfile::constant(9.0, 9.0), 300.0).at(250.0),
            [0.0, 0.0]
        );
    }

    #[test]
    fn range_shrinks_near_the_ground() {
        let mut l = Lidar::new(LidarSettings::perfect(300.0), 0).unwrap();
        let w = WindProfile::new(vec![0.0, 1000.0], vec![0.0, 100.0], vec![0.0, 0.0]).unwrap();
        let p = l.measure(&w, 45.0);
        assert_eq!(p.altitudes().first().copied(), Some(0.0));
        assert_eq!(p.altitudes().last().copied(), Some(45.0));
        assert!((p.at(20.0)[0] - 2.0).abs() < 1e-12);
    }

    #[test]
    fn bias_and_noise_have_their_levels() {
        let s = LidarSettings {
            bias_std: 2.0,
            noise_std: 0.0,
            ..LidarSettings::perfect(100.0)
        };
        // 2000 drops of bias: std error of the std about 1.6 %, bound 6 %.
        let b: Vec<f64> = (0..2000)
            .map(|k| Lidar::new(s, k).unwrap().bias()[0])
            .collect();
        let sd = (b.iter().map(|v| v * v).sum::<f64>() / b.len() as f64).sqrt();
        assert!((sd / 2.0 - 1.0).abs() < 0.06, "bias std {sd}");
        let mut l = Lidar::new(
            LidarSettings {
                noise_std: 1.5,
                spacing: 0.1,
                ..LidarSettings::perfect(200.0)
            },
            5,
        )
        .unwrap();
        let p = l.measure(&WindProfile::constant(0.0, 0.0), 500.0);
        // 2001 samples per component: relative error of the rms about 1.6 %, bound 6 %.
        let rms = (p.north().iter().map(|v| v * v).sum::<f64>() / p.north().len() as f64).sqrt();
        assert!((rms / 1.5 - 1.0).abs() < 0.06, "noise rms {rms}");
    }
}
