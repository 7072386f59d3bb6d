//! The inverted pendulum on a cart (thesis Chapters 3.5, 7.4, Appendix A).
//!
//! State `[x, xdot, theta, thetadot]` (ft, ft/s, rad, rad/s), `theta = 0`
//! upright and `theta = pi` hanging; input: the force on the cart `u` (lbf).
//! The equations of motion (A.5, A.8) form a 2x2 linear system in the
//! accelerations:
//!
//! ```text
//! (M + m) xddot + m l cos(theta) thetaddot = u - b xdot + m l thetadot^2 sin(theta)
//! m l cos(theta) xddot + (4/3) m l^2 thetaddot = m g l sin(theta) - h thetadot
//! ```

use crate::error::{positive, Result};
use nalgebra::DMatrix;
use recede::integrate::SecondOrder;
use recede::{Dynamics, LinearModel};
use serde::{Deserialize, Serialize};

/// Physical parameters (Table A.1 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PendulumParams {
    /// Cart mass M (slug). Default 1.
    pub cart_mass: f64,
    /// Pendulum mass m (slug), a uniform rod. Default 0.5.
    pub pole_mass: f64,
    /// Half length of the rod l (ft). Default 4.
    pub half_length: f64,
    /// Gravity g (ft/s^2). Default 32.14.
    pub gravity: f64,
    /// Cart friction b (slug/s). Default 1.
    pub cart_friction: f64,
    /// Hinge friction h (slug ft^2/s). Default 0.01.
    pub hinge_friction: f64,
}

impl Default for PendulumParams {
    fn default() -> Self {
        PendulumParams {
            cart_mass: 1.0,
            pole_mass: 0.5,
            half_length: 4.0,
            gravity: 32.14,
            cart_friction: 1.0,
            hinge_friction: 0.01,
        }
    }
}

impl PendulumParams {
    /// Checks that masses, length and gravity are positive and frictions non-negative.
    ///
    /// # Errors
    /// [`crate::PlantError::Parameter`] naming the parameter.
    pub fn validate(&self) -> Result<()> {
        positive("cart_mass", self.cart_mass, false)?;
        positive("pole_mass", self.pole_mass, false)?;
        positive("half_length", self.half_length, false)?;
        positive("gravity", self.gravity, false)?;
        positive("cart_friction", self.cart_friction, true)?;
        positive("hinge_friction", self.hinge_friction, true)?;
        Ok(())
    }
}

/// The nonlinear pendulum-on-a-cart model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pendulum {
    p: PendulumParams,
}

impl Pendulum {
    /// Builds the model.
    ///
    /// ```
    /// let p = recede_plants::pendulum::Pendulum::new(Default::default()).unwrap();
    /// assert_eq!(recede::Dynamics::nx(&p), 4);
    /// ```
    ///
    /// # Errors
    /// [`crate::PlantError::Parameter`] for a non-physical parameter.
    pub fn new(params: PendulumParams) -> Result<Self> {
        params.validate()?;
        Ok(Pendulum { p: params })
    }

    /// The parameters.
    pub fn params(&self) -> &PendulumParams {
        &self.p
    }

    /// The accelerations `(xddot, thetaddot)` from the 2x2 system (A.5, A.8).
    pub fn accelerations(&self, xdot: f64, theta: f64, thetadot: f64, u: f64) -> (f64, f64) {
        let PendulumParams {
            cart_mass: big_m,
            pole_mass: m,
            half_length: l,
            gravity: g,
            cart_friction: b,
            hinge_friction: h,
        } = self.p;
        let (s, c) = theta.sin_cos();
        let a11 = big_m + m;
        let a12 = m * l * c;
        let a22 = 4.0 / 3.0 * m * l * l;
        let r1 = u - b * xdot + m * l * thetadot * thetadot * s;
        let r2 = m * g * l * s - h * thetadot;
        // det = (M+m)(4/3)ml^2 - (ml cos)^2 > 0 for all theta since 4/3 (M+m) > m.
        let det = a11 * a22 - a12 * a12;
        ((a22 * r1 - a12 * r2) / det, (a11 * r2 - a12 * r1) / det)
    }

    /// The linearisation about upright (A.17), continuous, `C = I`, `D = 0`.
    ///
    /// # Errors
    /// Never for validated parameters (dimension checks of [`LinearModel`]).
    pub fn linear_upright(&self) -> recede::Result<LinearModel> {
        let PendulumParams {
            cart_mass: big_m,
            pole_mass: m,
            half_length: l,
            gravity: g,
            cart_friction: b,
            hinge_friction: h,
        } = self.p;
        let den = 4.0 * big_m + m;
        #[rustfmt::skip]
        let a = DMatrix::from_row_slice(4, 4, &[
            0.0, 1.0, 0.0, 0.0,
            0.0, -4.0 * b / den, -3.0 * m * g / den, 3.0 * h / (l * den),
            0.0, 0.0, 0.0, 1.0,
            0.0, 3.0 * b / (l * den), 3.0 * g * (big_m + m) / (l * den),
            -3.0 * h * (big_m + m) / (m * l * l * den),
        ]);
        let bm = DMatrix::from_column_slice(4, 1, &[0.0, 4.0 / den, 0.0, -3.0 / (l * den)]);
        LinearModel::continuous(a, bm, DMatrix::identity(4, 4), DMatrix::zeros(4, 1))
    }
}

impl Dynamics for Pendulum {
    fn nx(&self) -> usize {
        4
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        let (xdd, thdd) = self.accelerations(x[1], x[2], x[3], u[0]);
        dx[0] = x[1];
        dx[1] = xdd;
        dx[2] = x[3];
        dx[3] = thdd;
    }
}

/// The second-order form (7.60): positions `q = [x, theta]`, velocities
/// `qdot = [xdot, thetadot]`, `qddot = f(qdot, q, u)`. With
/// [`recede::nonlinear::SecondOrderForm::interleaved`] the state is the
/// usual `[x, xdot, theta, thetadot]`.
impl SecondOrder for Pendulum {
    fn nq(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn accel(&self, _t: f64, q: &[f64], qdot: &[f64], u: &[f64], _v: &[f64], qddot: &mut [f64]) {
        let (xdd, thdd) = self.accelerations(qdot[0], q[1], qdot[1], u[0]);
        qddot[0] = xdd;
        qddot[1] = thdd;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use recede::model::{linearize, LinearizeSettings};

    #[test]
    fn second_order_form_matches_the_first_order_rhs() {
        let p = Pendulum::new(PendulumParams::default()).unwrap();
        let x = [0.3, -1.2, 2.0, 0.7];
        let mut dx = [0.0; 4];
        p.rhs(0.0, &x, &[3.0], &[], &mut dx);
        let mut acc = [0.0; 2];
        p.accel(0.0, &[x[0], x[2]], &[x[1], x[3]], &[3.0], &[], &mut acc);
        // The same arithmetic in the same order: bit-identical.
        assert_eq!([dx[1], dx[3]], acc);
    }

    #[test]
    fn numerical_linearisation_reproduces_a17() {
        let p = Pendulum::new(PendulumParams::default()).unwrap();
        let num = linearize(
            &p,
            0.0,
            &[0.0; 4],
            &[0.0],
            &[],
            LinearizeSettings::default(),
        )
        .unwrap();
        let ana = p.linear_upright().unwrap();
        // Central differences with h ~ 6e-6: truncation O(h^2 f''') ~ 1e-10 and
        // round-off O(eps f / h) ~ 1e-10 for entries of size ~10; 1e-8 is safe.
        assert!((&num.a - &ana.a).amax() < 1e-8, "{} vs {}", num.a, ana.a);
        assert!((&num.b - &ana.b).amax() < 1e-8);
    }

    #[test]
    fn hanging_is_an_equilibrium() {
        let p = Pendulum::new(PendulumParams::default()).unwrap();
        let mut dx = [0.0; 4];
        p.rhs(
            0.0,
            &[0.0, 0.0, std::f64::consts::PI, 0.0],
            &[0.0],
            &[],
            &mut dx,
        );
        assert!(dx.iter().all(|d| d.abs() < 1e-12));
    }

    #[test]
    fn bad_parameter_is_named() {
        let err = Pendulum::new(PendulumParams {
            pole_mass: -1.0,
            ..Default::default()
        })
        .unwrap_err();
        assert!(err.to_string().contains("pole_mass"));
    }
}
