//! Wind profiles: the north and east wind (ft/s, toward north `Wx` and
//! toward east `Wy`, NED frame) against altitude above ground (ft).
//!
//! A [`WindProfile`] holds samples at strictly increasing altitudes and
//! interpolates linearly between them; below the lowest and above the
//! highest sample the end values are held. Profiles come from
//! [`WindProfile::constant`], from a file in the docs/models.md §4 format
//! ([`WindProfile::load`], [`WindProfile::parse`]; see [`mod@file`]), scaled to a
//! target mean speed ([`WindProfile::scaled_to_mean`]), or from the seeded
//! synthetic generator [`synthetic::SyntheticWind`] (log or power law,
//! random direction, veer, Dryden turbulence).

pub mod file;
pub mod synthetic;

use crate::error::{PlantError, Result};
use crate::parafoil::WindField;

/// Wind samples against altitude, interpolated linearly.
#[derive(Debug, Clone, PartialEq)]
pub struct WindProfile {
    altitude: Vec<f64>,
    north: Vec<f64>,
    east: Vec<f64>,
}

impl WindProfile {
    /// A profile from samples: altitudes (ft, strictly increasing, finite)
    /// and the north and east components (ft/s, finite), all of one length >= 1.
    ///
    /// ```
    /// use recede_plants::wind::WindProfile;
    /// let w = WindProfile::new(vec![0.0, 100.0], vec![0.0, 10.0], vec![5.0, 5.0]).unwrap();
    /// assert_eq!(w.at(50.0), [5.0, 5.0]);
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Setting`] for mismatched lengths, no samples, a
    /// non-finite value or altitudes that do not increase.
    pub fn new(altitude: Vec<f64>, north: Vec<f64>, east: Vec<f64>) -> Result<Self> {
        let bad = |reason: String| PlantError::Setting {
            name: "wind profile".into(),
            reason,
        };
        if altitude.is_empty() {
            return Err(bad("no samples".into()));
        }
        if north.len() != altitude.len() || east.len() != altitude.len() {
            return Err(bad(format!(
                "{} altitudes but {} north and {} east components",
                altitude.len(),
                north.len(),
                east.len()
            )));
        }
        for i in 0..altitude.len() {
            if !(altitude[i].is_finite() && north[i].is_finite() && east[i].is_finite()) {
                return Err(bad(format!("sample {i} is not finite")));
            }
            if i > 0 && altitude[i] <= altitude[i - 1] {
                return Err(bad(format!(
                    "altitudes must increase strictly: sample {i} at {} after {}",
                    altitude[i],
                    altitude[i - 1]
                )));
            }
        }
        Ok(WindProfile {
            altitude,
            north,
            east,
        })
    }

    /// The same wind `(north, east)` at every altitude.
    pub fn constant(north: f64, east: f64) -> Self {
        WindProfile {
            altitude: vec![0.0],
            north: vec![north],
            east: vec![east],
        }
    }

    /// An empty profile with room for `capacity` samples, to be filled in
    /// place with [`WindProfile::clear`] and [`WindProfile::push`] (the LIDAR
    /// preview). An empty profile gives zero wind.
    pub fn with_capacity(capacity: usize) -> Self {
        WindProfile {
            altitude: Vec::with_capacity(capacity),
            north: Vec::with_capacity(capacity),
            east: Vec::with_capacity(capacity),
        }
    }

    /// Removes all samples (keeps the capacity).
    pub fn clear(&mut self) {
        self.altitude.clear();
        self.north.clear();
        self.east.clear();
    }

    /// Appends a sample. The caller keeps altitudes increasing; a sample at
    /// or below the last altitude is ignored, so the profile stays valid.
    pub fn push(&mut self, altitude: f64, north: f64, east: f64) {
        if self.altitude.last().is_some_and(|&a| altitude <= a) {
            return;
        }
        self.altitude.push(altitude);
        self.north.push(north);
        self.east.push(east);
    }

    /// Replaces the samples by those of `other`; does not allocate when the
    /// capacity suffices (the LIDAR preview handed to a predictor).
    pub fn assign(&mut self, other: &WindProfile) {
        self.clear();
        self.altitude.extend_from_slice(&other.altitude);
        self.north.extend_from_slice(&other.north);
        self.east.extend_from_slice(&other.east);
    }

    /// The sample altitudes (ft).
    pub fn altitudes(&self) -> &[f64] {
        &self.altitude
    }

    /// The north components (ft/s).
    pub fn north(&self) -> &[f64] {
        &self.north
    }

    /// The east components (ft/s).
    pub fn east(&self) -> &[f64] {
        &self.east
    }

    /// The wind `[north, east]` at `altitude` (linear interpolation, end
    /// values held outside the samples; zero for an empty profile).
    pub fn at(&self, altitude: f64) -> [f64; 2] {
        let n = self.altitude.len();
        if n == 0 {
            return [0.0, 0.0];
        }
        if n == 1 || altitude <= self.altitude[0] {
            return [self.north[0], self.east[0]];
        }
        if altitude >= self.altitude[n - 1] {
            return [self.north[n - 1], self.east[n - 1]];
        }
        // altitude[0] < altitude < altitude[n-1], so 1 <= i <= n-1.
        let i = self.altitude.partition_point(|&a| a <= altitude);
        let (a0, a1) = (self.altitude[i - 1], self.altitude[i]);
        let f = (altitude - a0) / (a1 - a0);
        [
            self.north[i - 1] + f * (self.north[i] - self.north[i - 1]),
            self.east[i - 1] + f * (self.east[i] - self.east[i - 1]),
        ]
    }

    /// The mean wind speed over altitudes `[lo, hi]` (ft/s): the average of
    /// `|W(h)|` by the trapezoidal rule on a 1 ft grid (at least 2 points).
    pub fn mean_speed(&self, lo: f64, hi: f64) -> f64 {
        let (lo, hi) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        let n = ((hi - lo).ceil() as usize).max(1);
        let h = (hi - lo) / n as f64;
        if h == 0.0 {
            let [a, b] = self.at(lo);
            return a.hypot(b);
        }
        let speed = |k: usize| {
            let [a, b] = self.at(lo + k as f64 * h);
            a.hypot(b)
        };
        let mut s = 0.5 * (speed(0) + speed(n));
        for k in 1..n {
            s += speed(k);
        }
        s / n as f64
    }

    /// The profile multiplied by a factor (both components).
    pub fn scaled(&self, factor: f64) -> Self {
        WindProfile {
            altitude: self.altitude.clone(),
            north: self.north.iter().map(|w| w * factor).collect(),
            east: self.east.iter().map(|w| w * factor).collect(),
        }
    }

    /// The profile scaled so that its mean speed over `[lo, hi]` ft is
    /// `target` ft/s (directions unchanged).
    ///
    /// # Errors
    /// [`PlantError::Setting`] if `target` is negative or not finite, or the
    /// profile is calm over `[lo, hi]` while `target > 0`.
    pub fn scaled_to_mean(&self, target: f64, lo: f64, hi: f64) -> Result<Self> {
        if !(target.is_finite() && target >= 0.0) {
            return Err(PlantError::Setting {
                name: "target mean speed".into(),
                reason: format!("must be finite and >= 0, got {target}"),
            });
        }
        let mean = self.mean_speed(lo, hi);
        if mean == 0.0 {
            if target == 0.0 {
                return Ok(self.clone());
            }
            return Err(PlantError::Setting {
                name: "target mean speed".into(),
                reason: format!("a calm profile over [{lo}, {hi}] ft cannot be scaled"),
            });
        }
        Ok(self.scaled(target / mean))
    }
}

impl WindField for WindProfile {
    fn wind_at(&self, altitude: f64) -> [f64; 2] {
        self.at(altitude)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn interpolates_and_holds_ends() {
        let w = WindProfile::new(
            vec![10.0, 20.0, 40.0],
            vec![1.0, 3.0, 7.0],
            vec![0.0, -2.0, -2.0],
        )
        .unwrap();
        assert_eq!(w.at(0.0), [1.0, 0.0]);
        assert_eq!(w.at(15.0), [2.0, -1.0]);
        assert_eq!(w.at(20.0), [3.0, -2.0]);
        assert_eq!(w.at(30.0), [5.0, -2.0]);
        assert_eq!(w.at(99.0), [7.0, -2.0]);
    }

    #[test]
    fn scaling_hits_the_target_mean() {
        let w = WindProfile::new(vec![0.0, 1000.0], vec![0.0, 30.0], vec![4.0, 0.0]).unwrap();
        let s = w.scaled_to_mean(7.1, 0.0, 1000.0).unwrap();
        // The trapezoidal mean on a 1 ft grid of a smooth speed: error far below 1e-6.
        assert!((s.mean_speed(0.0, 1000.0) - 7.1).abs() < 1e-9);
        assert!(WindProfile::constant(0.0, 0.0)
            .scaled_to_mean(1.0, 0.0, 10.0)
            .is_err());
    }

    #[test]
    fn push_keeps_the_profile_increasing() {
        let mut w = WindProfile::with_capacity(4);
        assert_eq!(w.at(3.0), [0.0, 0.0]);
        w.push(0.0, 1.0, 1.0);
        w.push(0.0, 9.0, 9.0);
        w.push(10.0, 3.0, 1.0);
        assert_eq!(w.altitudes(), &[0.0, 10.0]);
        assert_eq!(w.at(5.0), [2.0, 1.0]);
    }

    #[test]
    fn bad_samples_are_rejected() {
        assert!(WindProfile::new(vec![], vec![], vec![]).is_err());
        assert!(WindProfile::new(vec![0.0, 0.0], vec![1.0, 1.0], vec![1.0, 1.0]).is_err());
        assert!(WindProfile::new(vec![0.0], vec![f64::NAN], vec![1.0]).is_err());
    }
}
