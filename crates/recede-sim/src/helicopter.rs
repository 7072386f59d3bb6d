//! The 3DOF helicopter as a simulated [`Plant`] (fine RK4, the table stop,
//! the rig's sensors) and the Chapter 6 controller and reference runs.

use crate::error::Result;
use crate::plant::Plant;
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::Dynamics;
use recede_plants::helicopter::{Helicopter, HelicopterParams, SensorParams, Sensors};

/// Sample time of the Chapter 6 controller (s), 40 Hz.
pub const CH6_DT: f64 = 0.025;
/// Output weights of (6.1) on `[theta, thetadot, psi, psidot, phi, phidot]`.
pub const CH6_Q: [f64; 6] = [100.0, 0.0, 50.0, 0.0, 0.1, 0.0];
/// Input weight of (6.1), per motor.
pub const CH6_R: f64 = 0.25;
/// Thrust-deviation limit |u_i| (N).
pub const CH6_U_MAX: f64 = 1.25;

/// The nonlinear helicopter integrated by RK4 with steps of at most
/// `max_step`, the table stop enforced after each step and the sensors
/// sampled at the same fine rate. [`Plant::measure`] returns the sensed
/// signals (quantised angles, filtered rates), not the true state.
#[derive(Debug, Clone)]
pub struct HelicopterPlant {
    model: Helicopter,
    x: [f64; 6],
    sensors: Sensors,
    max_step: f64,
}

impl HelicopterPlant {
    /// A plant at `x0` (6 states) with integration steps of at most `max_step` s.
    ///
    /// # Errors
    /// Plant parameter errors, a wrong-length or non-finite `x0`, or a
    /// non-positive `max_step`.
    pub fn new(
        params: HelicopterParams,
        sensors: SensorParams,
        x0: &[f64],
        max_step: f64,
    ) -> Result<Self> {
        let model = Helicopter::new(params)?;
        recede::check::len("helicopter initial state", x0, 6)?;
        recede::check::finite("helicopter initial state", x0)?;
        if !(max_step.is_finite() && max_step > 0.0) {
            return Err(recede::MpcError::setting("max_step", "must be positive").into());
        }
        let mut x = [0.0; 6];
        x.copy_from_slice(x0);
        model.enforce_stop(&mut x);
        let sensors = Sensors::new(sensors, &x)?;
        Ok(HelicopterPlant {
            model,
            x,
            sensors,
            max_step,
        })
    }

    /// The default helicopter resting on the table, 1 ms integration steps.
    pub fn at_rest() -> Self {
        let model = default_helicopter();
        let x = model.rest_state();
        // Defaults are valid (tested in recede-plants); the rest state is finite.
        Self::new(
            HelicopterParams::default(),
            SensorParams::default(),
            &x,
            1e-3,
        )
        .unwrap_or_else(|_| unreachable!())
    }

    /// The model.
    pub fn model(&self) -> &Helicopter {
        &self.model
    }

    fn rk4(&mut self, h: f64, u: &[f64]) {
        let m = &self.model;
        let x = self.x;
        let (mut k1, mut k2, mut k3, mut k4) = ([0.0; 6], [0.0; 6], [0.0; 6], [0.0; 6]);
        let mut tmp = [0.0; 6];
        m.rhs(0.0, &x, u, &[], &mut k1);
        for i in 0..6 {
            tmp[i] = x[i] + 0.5 * h * k1[i];
        }
        m.rhs(0.0, &tmp, u, &[], &mut k2);
        for i in 0..6 {
            tmp[i] = x[i] + 0.5 * h * k2[i];
        }
        m.rhs(0.0, &tmp, u, &[], &mut k3);
        for i in 0..6 {
            tmp[i] = x[i] + h * k3[i];
        }
        m.rhs(0.0, &tmp, u, &[], &mut k4);
        for i in 0..6 {
            self.x[i] = x[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        self.model.enforce_stop(&mut self.x);
        self.sensors.update(&self.x, h);
    }
}

/// The default (docs/models.md §2) helicopter model.
pub fn default_helicopter() -> Helicopter {
    // Default parameters are valid by construction (tested in recede-plants).
    Helicopter::new(HelicopterParams::default()).unwrap_or_else(|_| unreachable!())
}

impl Plant for HelicopterPlant {
    fn nx(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        2
    }
    fn state(&self) -> &[f64] {
        &self.x
    }
    fn set_state(&mut self, x: &[f64]) {
        self.x.copy_from_slice(x);
        self.model.enforce_stop(&mut self.x);
        self.sensors.reset(&self.x);
    }
    fn advance(&mut self, _t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        recede::check::len("helicopter input u", u, 2)?;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(recede::MpcError::setting(
                "dt",
                format!("plant step must be positive and finite, got {dt}"),
            ));
        }
        let steps = (dt / self.max_step).ceil().max(1.0) as usize;
        let h = dt / steps as f64;
        for _ in 0..steps {
            self.rk4(h, u);
        }
        Ok(())
    }
    fn measure(&self, y: &mut [f64]) {
        self.sensors.read(y);
    }
}

/// Settings of the Chapter 6 controller (6.2); defaults are the thesis's.
#[derive(Debug, Clone, PartialEq)]
pub struct Ch6Settings {
    /// Sample time (s). Default 0.025.
    pub dt: f64,
    /// l = m. Default 10.
    pub horizon: usize,
    /// Symmetric roll limit (deg), softened; `None` for input limits only.
    pub roll_limit_deg: Option<f64>,
    /// Control-history basis (the basis variant); `None` for pulses.
    pub basis: Option<recede::basis::BasisSpec>,
    /// Output weights (diagonal of Q). Default (6.1).
    pub q: [f64; 6],
    /// Plant and model parameters. Default docs/models.md §2.
    pub params: HelicopterParams,
}

impl Default for Ch6Settings {
    fn default() -> Self {
        Ch6Settings {
            dt: CH6_DT,
            horizon: 10,
            roll_limit_deg: None,
            basis: None,
            q: CH6_Q,
            params: HelicopterParams::default(),
        }
    }
}

/// The Chapter 6 linear MPC: the hover linearisation with ZOH at `dt`,
/// Q and R of (6.1), |u| <= 1.25 N, the optional roll limit as a soft output
/// constraint (the loop never stops on an infeasible QP; violations are
/// reported by the experiments).
///
/// # Errors
/// Controller construction errors (e.g. a zero horizon, a basis that does
/// not fit the control horizon).
pub fn ch6_mpc(s: &Ch6Settings) -> Result<LinearMpc> {
    let model = Helicopter::new(s.params)?.hover_model(s.dt)?;
    let mut c = Constraints::input_limits(&[CH6_U_MAX, CH6_U_MAX]);
    if let Some(deg) = s.roll_limit_deg {
        let r = deg.to_radians();
        let inf = f64::INFINITY;
        c.y_min = vec![-inf, -inf, -inf, -inf, -r, -inf];
        c.y_max = vec![inf, inf, inf, inf, r, inf];
        c.soft_outputs = Some(SoftPenalty::default());
    }
    let settings = LinearMpcSettings {
        constraints: Some(c),
        basis: s.basis.clone(),
        ..LinearMpcSettings::new(s.horizon, Weights::diagonal(&s.q, &[CH6_R, CH6_R]))
    };
    Ok(LinearMpc::new(model, settings)?)
}

/// The reference runs of docs/models.md §2 (100 s each). Angles in rad.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Run {
    /// Pitch steps, yaw 0.
    Q1,
    /// Yaw steps, pitch 0.
    Q2,
    /// Pitch sinusoid 10 deg at 0.05 Hz, yaw ramp 3.4 deg/s.
    Q3,
}

impl Run {
    /// `(pitch, yaw)` reference (rad) at time `t`.
    pub fn pitch_yaw(self, t: f64) -> (f64, f64) {
        let d = |v: f64| v.to_radians();
        match self {
            Run::Q1 => {
                let p = match t {
                    t if t < 20.0 => 0.0,
                    t if t < 40.0 => 10.0,
                    t if t < 60.0 => -10.0,
                    t if t < 80.0 => 15.0,
                    _ => 0.0,
                };
                (d(p), 0.0)
            }
            Run::Q2 => {
                let y = match t {
                    t if t < 10.0 => 0.0,
                    t if t < 22.0 => 90.0,
                    t if t < 34.0 => 180.0,
                    t if t < 60.0 => -180.0,
                    t if t < 75.0 => -90.0,
                    _ => 0.0,
                };
                (0.0, d(y))
            }
            Run::Q3 => (
                d(10.0) * (std::f64::consts::TAU * 0.05 * t).sin(),
                d(3.4) * t,
            ),
        }
    }

    /// The full output reference `[theta, 0, psi, 0, 0, 0]` at `t`.
    pub fn reference(self, t: f64, r: &mut [f64]) {
        let (p, y) = self.pitch_yaw(t);
        r.fill(0.0);
        r[0] = p;
        r[2] = y;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trimmed_hover_drifts_less_than_a_microradian_in_10_s() {
        let mut p = HelicopterPlant::new(
            HelicopterParams::default(),
            SensorParams::default(),
            &[0.0; 6],
            1e-3,
        )
        .unwrap();
        p.advance(0.0, 10.0, &[0.0, 0.0]).unwrap();
        // Hover is an exact equilibrium of docs/models.md §2 (the rhs is 0 to rounding),
        // so RK4 stays within a few ulps; 1e-9 rad leaves room for rounding.
        assert!(p.state().iter().all(|v| v.abs() < 1e-9), "{:?}", p.state());
        // A 0.01 rad roll perturbation stays bounded: roll is damped by
        // lambda and d_phi, and yaw (driven by roll) drifts only a little.
        p.set_state(&[0.0, 0.0, 0.0, 0.0, 0.01, 0.0]);
        p.advance(0.0, 10.0, &[0.0, 0.0]).unwrap();
        let x = p.state();
        assert!(
            x[4].abs() < 0.01 && x[0].abs() < 1e-3 && x[2].abs() < 0.05,
            "{x:?}"
        );
    }

    #[test]
    fn from_rest_with_motors_off_it_sits_on_the_stop() {
        let mut p = HelicopterPlant::at_rest();
        let off = -p.model().trim_thrust();
        let stop = p.model().params().pitch_stop;
        for _ in 0..400 {
            p.advance(0.0, 0.025, &[off, off]).unwrap();
            assert_eq!(p.state()[0], stop);
        }
        assert_eq!(p.state()[1], 0.0);
        // Pushing down harder does not pass it either.
        p.advance(0.0, 1.0, &[-1.25, -1.25]).unwrap();
        assert_eq!(p.state()[0], stop);
    }

    #[test]
    fn the_controller_sees_quantised_angles() {
        let mut p = HelicopterPlant::at_rest();
        p.set_state(&[0.1234567, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let mut y = [0.0; 6];
        p.measure(&mut y);
        let q = std::f64::consts::TAU / 4096.0;
        assert!((y[0] / q - (y[0] / q).round()).abs() < 1e-9);
        assert!((y[0] - 0.1234567).abs() <= q / 2.0 + 1e-12);
    }
}
