//! The Quanser 3DOF helicopter (thesis Chapters 5, 6; docs/models.md §2).
//!
//! State `[theta, thetadot, psi, psidot, phi, phidot]`: pitch (elevation),
//! yaw (travel) and roll in rad and rad/s. Inputs: the thrust deviations
//! `u_i = P_i - P_trim` (N) from the hover trim `P_trim = gamma / (2 l)`
//! (0.25 N per motor with the defaults). The motor voltage is `v_i = 2 P_i`
//! (5.5). The equations of motion, reconstructed from the Lagrangian (5.23):
//!
//! ```text
//! I_theta thetaddot + I_psi sin(theta) cos(theta) psidot^2 + gamma cos(theta)
//!     + lambda cos(phi) sin(theta) + d_theta thetadot = l (P1 + P2) cos(phi)
//! I_psi cos^2(theta) psiddot - 2 I_psi sin(theta) cos(theta) thetadot psidot
//!     + d_psi psidot = l (P1 + P2) sin(phi)
//! I_phi phiddot + lambda sin(phi) cos(theta) + d_phi phidot = l_h (P1 - P2)
//! ```
//!
//! At rest the arm lies on the table at `theta = -25 deg`: a hard stop the
//! plant never passes ([`Helicopter::enforce_stop`] after every integration
//! step, and a contact force in [`Dynamics::rhs`] while it rests there).
//! [`Sensors`] model what the controller sees: quantised encoder angles and
//! rates from the derivative filter `w s / (s + w)`.

use crate::error::{positive, PlantError, Result};
use nalgebra::DMatrix;
use recede::model::{linearize, LinearizeSettings};
use recede::{Dynamics, LinearModel};
use serde::{Deserialize, Serialize};

/// Physical parameters (Table 5.1 as reconstructed in docs/models.md §2).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct HelicopterParams {
    /// Arm length from the pivot to the propeller frame, l (m). Default 0.66.
    pub arm_length: f64,
    /// Half the distance between the propellers, l_h (m). Default 0.18.
    pub half_span: f64,
    /// Pitch inertia I_theta (kg m^2). Default 0.99.
    pub inertia_pitch: f64,
    /// Yaw inertia I_psi at theta = 0 (kg m^2). Default 0.99.
    pub inertia_yaw: f64,
    /// Roll inertia I_phi (kg m^2). Default 0.03.
    pub inertia_roll: f64,
    /// Net gravity torque of the arm, gamma (N m). Default 0.33.
    pub gamma: f64,
    /// Pendulum torque of the propeller frame, lambda (N m). Default 0.05.
    pub lambda: f64,
    /// Pitch damping d_theta (N m s). Default 0.10 (unreadable in the thesis).
    pub damping_pitch: f64,
    /// Yaw damping d_psi (N m s). Default 0.16.
    pub damping_yaw: f64,
    /// Roll damping d_phi (N m s). Default 0.14.
    pub damping_roll: f64,
    /// The table: the lowest pitch (rad). Default -25 deg.
    pub pitch_stop: f64,
    /// Motor voltage per newton of thrust (5.5). Default 2 V/N.
    pub volts_per_newton: f64,
}

impl Default for HelicopterParams {
    fn default() -> Self {
        HelicopterParams {
            arm_length: 0.66,
            half_span: 0.18,
            inertia_pitch: 0.99,
            inertia_yaw: 0.99,
            inertia_roll: 0.03,
            gamma: 0.33,
            lambda: 0.05,
            damping_pitch: 0.10,
            damping_yaw: 0.16,
            damping_roll: 0.14,
            pitch_stop: -25f64.to_radians(),
            volts_per_newton: 2.0,
        }
    }
}

impl HelicopterParams {
    /// Checks lengths, inertias and gamma positive; lambda and dampings
    /// non-negative; the stop in (-90, 0] deg.
    ///
    /// # Errors
    /// [`PlantError::Parameter`] naming the parameter.
    pub fn validate(&self) -> Result<()> {
        positive("arm_length", self.arm_length, false)?;
        positive("half_span", self.half_span, false)?;
        positive("inertia_pitch", self.inertia_pitch, false)?;
        positive("inertia_yaw", self.inertia_yaw, false)?;
        positive("inertia_roll", self.inertia_roll, false)?;
        positive("gamma", self.gamma, false)?;
        positive("lambda", self.lambda, true)?;
        positive("damping_pitch", self.damping_pitch, true)?;
        positive("damping_yaw", self.damping_yaw, true)?;
        positive("damping_roll", self.damping_roll, true)?;
        positive("volts_per_newton", self.volts_per_newton, false)?;
        let s = self.pitch_stop;
        if !(s.is_finite() && s > -std::f64::consts::FRAC_PI_2 && s <= 0.0) {
            return Err(PlantError::Parameter {
                name: "pitch_stop".into(),
                value: s,
                reason: "must lie in (-pi/2, 0] rad".into(),
            });
        }
        Ok(())
    }
}

/// The nonlinear helicopter model; inputs are thrust deviations from hover.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Helicopter {
    p: HelicopterParams,
}

impl Helicopter {
    /// Builds the model.
    ///
    /// ```
    /// let h = recede_plants::helicopter::Helicopter::new(Default::default()).unwrap();
    /// assert!((h.trim_thrust() - 0.25).abs() < 1e-12);
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Parameter`] for a non-physical parameter.
    pub fn new(params: HelicopterParams) -> Result<Self> {
        params.validate()?;
        Ok(Helicopter { p: params })
    }

    /// The parameters.
    pub fn params(&self) -> &HelicopterParams {
        &self.p
    }

    /// Thrust per motor at hover, `gamma / (2 l)` (N).
    pub fn trim_thrust(&self) -> f64 {
        self.p.gamma / (2.0 * self.p.arm_length)
    }

    /// Motor voltage for a thrust deviation `u` (N): `v = 2 (P_trim + u)`.
    pub fn voltage(&self, u: f64) -> f64 {
        self.p.volts_per_newton * (self.trim_thrust() + u)
    }

    /// Thrust deviation (N) for a motor voltage `v`: the inverse of [`Helicopter::voltage`].
    pub fn deviation(&self, v: f64) -> f64 {
        v / self.p.volts_per_newton - self.trim_thrust()
    }

    /// The state resting on the table: `theta` at the stop, all else zero.
    pub fn rest_state(&self) -> [f64; 6] {
        [self.p.pitch_stop, 0.0, 0.0, 0.0, 0.0, 0.0]
    }

    /// The inelastic impact with the table: if `theta` is below the stop it
    /// is put on the stop and a downward pitch rate is removed.
    pub fn enforce_stop(&self, x: &mut [f64]) {
        if x[0] < self.p.pitch_stop {
            x[0] = self.p.pitch_stop;
            x[1] = x[1].max(0.0);
        }
    }

    /// The accelerations `(thetaddot, psiddot, phiddot)` without the table.
    pub fn accelerations(&self, x: &[f64], thrust: [f64; 2]) -> [f64; 3] {
        let p = &self.p;
        let (st, ct) = x[0].sin_cos();
        let (sp, cp) = x[4].sin_cos();
        let (thd, psd, phd) = (x[1], x[3], x[5]);
        let total = thrust[0] + thrust[1];
        let thdd = (p.arm_length * total * cp
            - p.inertia_yaw * st * ct * psd * psd
            - p.gamma * ct
            - p.lambda * cp * st
            - p.damping_pitch * thd)
            / p.inertia_pitch;
        let psdd = (p.arm_length * total * sp + 2.0 * p.inertia_yaw * st * ct * thd * psd
            - p.damping_yaw * psd)
            / (p.inertia_yaw * ct * ct);
        let phdd =
            (p.half_span * (thrust[0] - thrust[1]) - p.lambda * sp * ct - p.damping_roll * phd)
                / p.inertia_roll;
        [thdd, psdd, phdd]
    }

    /// The analytic Jacobians `(A, B)` of docs/models.md §2 at hover (all angles and
    /// rates zero, thrust deviations zero), continuous time.
    pub fn hover_jacobian(&self) -> (DMatrix<f64>, DMatrix<f64>) {
        let p = &self.p;
        let total = 2.0 * self.trim_thrust();
        let mut a = DMatrix::zeros(6, 6);
        a[(0, 1)] = 1.0;
        a[(1, 0)] = -p.lambda / p.inertia_pitch;
        a[(1, 1)] = -p.damping_pitch / p.inertia_pitch;
        a[(2, 3)] = 1.0;
        a[(3, 3)] = -p.damping_yaw / p.inertia_yaw;
        a[(3, 4)] = p.arm_length * total / p.inertia_yaw;
        a[(4, 5)] = 1.0;
        a[(5, 4)] = -p.lambda / p.inertia_roll;
        a[(5, 5)] = -p.damping_roll / p.inertia_roll;
        let mut b = DMatrix::zeros(6, 2);
        b[(1, 0)] = p.arm_length / p.inertia_pitch;
        b[(1, 1)] = p.arm_length / p.inertia_pitch;
        b[(5, 0)] = p.half_span / p.inertia_roll;
        b[(5, 1)] = -p.half_span / p.inertia_roll;
        (a, b)
    }

    /// The controller's model (the `dlinmod` step): numerical linearisation
    /// at hover by central differences, then zero-order hold at `dt`;
    /// outputs are the six states (`C = I`, `D = 0`).
    ///
    /// # Errors
    /// [`recede::MpcError::Setting`] for a non-positive `dt`.
    pub fn hover_model(&self, dt: f64) -> recede::Result<LinearModel> {
        linearize(
            self,
            0.0,
            &[0.0; 6],
            &[0.0; 2],
            &[],
            LinearizeSettings::default(),
        )?
        .zoh(dt)
    }
}

impl Dynamics for Helicopter {
    fn nx(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        2
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        let trim = self.trim_thrust();
        let [mut thdd, psdd, phdd] = self.accelerations(x, [trim + u[0], trim + u[1]]);
        // Resting on the table: the contact force cancels a downward pull.
        if x[0] <= self.p.pitch_stop && x[1] <= 0.0 && thdd < 0.0 {
            thdd = 0.0;
        }
        dx[0] = x[1];
        dx[1] = thdd;
        dx[2] = x[3];
        dx[3] = psdd;
        dx[4] = x[5];
        dx[5] = phdd;
    }
}

/// Sensor settings: encoder resolution and the derivative filter.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorParams {
    /// Encoder counts per revolution (0: no quantisation). Default 4096.
    pub counts_per_rev: u32,
    /// Bandwidth w of the derivative filter `w s / (s + w)` (rad/s). Default 50.
    pub filter_bandwidth: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        SensorParams {
            counts_per_rev: 4096,
            filter_bandwidth: 50.0,
        }
    }
}

/// The rig's sensors: three quantised encoders and a derivative filter per
/// angle. Updated at the plant's fine integration rate; the filter input is
/// held between updates, so each update is the exact discretisation
/// `z <- q + (z - q) e^{-w h}`, rate `= w (q - z)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Sensors {
    quantum: f64,
    w: f64,
    z: [f64; 3],
    q: [f64; 3],
}

impl Sensors {
    /// Sensors initialised at the angles of `x` with zero rates.
    ///
    /// # Errors
    /// [`PlantError::Parameter`] for a non-positive filter bandwidth.
    pub fn new(params: SensorParams, x: &[f64]) -> Result<Self> {
        positive("filter_bandwidth", params.filter_bandwidth, false)?;
        let quantum = if params.counts_per_rev == 0 {
            0.0
        } else {
            std::f64::consts::TAU / f64::from(params.counts_per_rev)
        };
        let mut s = Sensors {
            quantum,
            w: params.filter_bandwidth,
            z: [0.0; 3],
            q: [0.0; 3],
        };
        s.reset(x);
        Ok(s)
    }

    fn quantise(&self, a: f64) -> f64 {
        if self.quantum > 0.0 {
            (a / self.quantum).round() * self.quantum
        } else {
            a
        }
    }

    /// Resets the filters to the angles of `x` at rest.
    pub fn reset(&mut self, x: &[f64]) {
        for i in 0..3 {
            self.q[i] = self.quantise(x[2 * i]);
            self.z[i] = self.q[i];
        }
    }

    /// Samples the encoders at the true state `x` and advances the filters by `h` s.
    pub fn update(&mut self, x: &[f64], h: f64) {
        let decay = (-self.w * h).exp();
        for i in 0..3 {
            self.q[i] = self.quantise(x[2 * i]);
            self.z[i] = self.q[i] + (self.z[i] - self.q[i]) * decay;
        }
    }

    /// The sensed signals `[theta, thetadot, psi, psidot, phi, phidot]`.
    pub fn read(&self, y: &mut [f64]) {
        for i in 0..3 {
            y[2 * i] = self.q[i];
            y[2 * i + 1] = self.w * (self.q[i] - self.z[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn heli() -> Helicopter {
        Helicopter::new(HelicopterParams::default()).unwrap()
    }

    #[test]
    fn numerical_linearisation_matches_the_analytic_jacobian() {
        let h = heli();
        let num = linearize(
            &h,
            0.0,
            &[0.0; 6],
            &[0.0; 2],
            &[],
            LinearizeSettings::default(),
        )
        .unwrap();
        let (a, b) = h.hover_jacobian();
        // Central differences with h ~ 6e-6 on entries of size <= 7:
        // truncation ~ h^2 |f'''| ~ 1e-10, round-off ~ eps |f| / h ~ 1e-10.
        assert!((&num.a - &a).amax() < 1e-8, "{} vs {}", num.a, a);
        assert!((&num.b - &b).amax() < 1e-8, "{} vs {}", num.b, b);
        let d = h.hover_model(0.025).unwrap();
        assert_eq!(d.dt, Some(0.025));
    }

    #[test]
    fn hover_trim_is_an_equilibrium() {
        let h = heli();
        let mut dx = [1.0; 6];
        h.rhs(0.0, &[0.0; 6], &[0.0, 0.0], &[], &mut dx);
        assert!(dx.iter().all(|d| d.abs() < 1e-15), "{dx:?}");
    }

    #[test]
    fn voltage_round_trip_and_hover_voltage() {
        let h = heli();
        // 0.25 N per motor at 2 V/N: 0.5 V at hover.
        assert!((h.voltage(0.0) - 0.5).abs() < 1e-12);
        assert!((h.deviation(h.voltage(0.7)) - 0.7).abs() < 1e-12);
    }

    #[test]
    fn stop_removes_downward_motion() {
        let h = heli();
        let mut x = [-0.5, -1.0, 0.0, 0.0, 0.0, 0.0];
        h.enforce_stop(&mut x);
        assert_eq!(x[0], h.params().pitch_stop);
        assert_eq!(x[1], 0.0);
    }

    #[test]
    fn sensors_quantise_and_differentiate_a_ramp() {
        let mut s = Sensors::new(SensorParams::default(), &[0.0; 6]).unwrap();
        let q = std::f64::consts::TAU / 4096.0;
        let mut y = [0.0; 6];
        // A yaw ramp of 0.5 rad/s: after 1 s (50 filter time constants) the
        // filtered rate is 0.5 up to the quantisation (q / h per sample at
        // most, smoothed by the filter to about w q = 0.08 rad/s).
        let h = 0.001;
        for k in 1..=1000 {
            let t = k as f64 * h;
            s.update(&[0.0, 0.0, 0.5 * t, 0.0, 0.0, 0.0], h);
        }
        s.read(&mut y);
        assert!((y[2] / q - (y[2] / q).round()).abs() < 1e-9);
        assert!((y[3] - 0.5).abs() < 0.1, "{y:?}");
        assert_eq!(y[1], 0.0);
    }

    #[test]
    fn bad_parameter_is_named() {
        let err = Helicopter::new(HelicopterParams {
            inertia_roll: 0.0,
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("inertia_roll"), "{err}");
    }
}
