//! The exothermic continuous stirred-tank reactor of Seborg, Edgar and
//! Mellichamp (Process Dynamics and Control, the CSTR example; the usual
//! nonlinear-MPC benchmark): a first-order irreversible reaction A -> B in a
//! cooled jacket.
//!
//! State `[CA, T]` (mol/L, K), input the coolant temperature `Tc` (K), time
//! in minutes; output the full state.
//!
//! ```text
//! dCA/dt = q/V (CAf - CA) - k(T) CA
//! dT/dt  = q/V (Tf - T) + (-dH)/(rho Cp) k(T) CA + UA/(V rho Cp) (Tc - T)
//! k(T)   = k0 exp(-E/(R T))
//! ```
//!
//! At `Tc = 300 K` the reactor has three steady states: a stable low one
//! (`T` = 324.5 K), the unstable middle one (350.0 K) and an unstable high
//! one (369.7 K); [`Cstr::steady_states`] finds them all.

use crate::error::{positive, PlantError, Result};
use recede::Dynamics;
use serde::{Deserialize, Serialize};

/// Parameters (defaults: Seborg et al.). Units: L, min, mol, K, g, J.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CstrParams {
    /// Feed flow q (L/min). Default 100.
    pub flow: f64,
    /// Volume V (L). Default 100.
    pub volume: f64,
    /// Feed concentration CAf (mol/L). Default 1.
    pub feed_concentration: f64,
    /// Feed temperature Tf (K). Default 350.
    pub feed_temperature: f64,
    /// Density rho (g/L). Default 1000.
    pub density: f64,
    /// Heat capacity Cp (J/(g K)). Default 0.239.
    pub heat_capacity: f64,
    /// Heat of reaction dH (J/mol), negative for an exothermic reaction.
    /// Default -5e4.
    pub heat_of_reaction: f64,
    /// Activation temperature E/R (K). Default 8750.
    pub activation_temperature: f64,
    /// Pre-exponential factor k0 (1/min). Default 7.2e10.
    pub rate_constant: f64,
    /// Heat-transfer coefficient times area UA (J/(min K)). Default 5e4.
    pub heat_transfer: f64,
}

impl Default for CstrParams {
    fn default() -> Self {
        CstrParams {
            flow: 100.0,
            volume: 100.0,
            feed_concentration: 1.0,
            feed_temperature: 350.0,
            density: 1000.0,
            heat_capacity: 0.239,
            heat_of_reaction: -5e4,
            activation_temperature: 8750.0,
            rate_constant: 7.2e10,
            heat_transfer: 5e4,
        }
    }
}

impl CstrParams {
    /// Checks that every parameter is finite, the heat of reaction any sign,
    /// the others positive (the feed concentration and UA may be zero).
    ///
    /// # Errors
    /// [`PlantError::Parameter`] naming the parameter.
    pub fn validate(&self) -> Result<()> {
        positive("flow", self.flow, false)?;
        positive("volume", self.volume, false)?;
        positive("feed_concentration", self.feed_concentration, true)?;
        positive("feed_temperature", self.feed_temperature, false)?;
        positive("density", self.density, false)?;
        positive("heat_capacity", self.heat_capacity, false)?;
        if !self.heat_of_reaction.is_finite() {
            return Err(PlantError::Parameter {
                name: "heat_of_reaction".into(),
                value: self.heat_of_reaction,
                reason: "must be finite".into(),
            });
        }
        positive("activation_temperature", self.activation_temperature, true)?;
        positive("rate_constant", self.rate_constant, true)?;
        positive("heat_transfer", self.heat_transfer, true)?;
        Ok(())
    }
}

/// A steady state of the reactor at a given coolant temperature.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SteadyState {
    /// Concentration CA (mol/L).
    pub concentration: f64,
    /// Reactor temperature T (K).
    pub temperature: f64,
    /// Whether both eigenvalues of the Jacobian have negative real parts.
    pub stable: bool,
}

/// The CSTR model (`nx = 2`, `nu = 1`, `y = x`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cstr {
    p: CstrParams,
    /// q / V (1/min).
    dilution: f64,
    /// (-dH) / (rho Cp) (K L/mol).
    heating: f64,
    /// UA / (V rho Cp) (1/min).
    cooling: f64,
}

impl Cstr {
    /// Builds the model.
    ///
    /// ```
    /// use recede_plants::cstr::Cstr;
    /// let c = Cstr::new(Default::default()).unwrap();
    /// assert_eq!(recede::Dynamics::nx(&c), 2);
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Parameter`] for invalid parameters.
    pub fn new(p: CstrParams) -> Result<Self> {
        p.validate()?;
        let rho_cp = p.density * p.heat_capacity;
        Ok(Cstr {
            p,
            dilution: p.flow / p.volume,
            heating: -p.heat_of_reaction / rho_cp,
            cooling: p.heat_transfer / (p.volume * rho_cp),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &CstrParams {
        &self.p
    }

    /// The rate constant `k(T) = k0 exp(-E/(R T))` (1/min).
    pub fn rate(&self, temperature: f64) -> f64 {
        self.p.rate_constant * (-self.p.activation_temperature / temperature).exp()
    }

    /// The Jacobian `df/dx` at state `[CA, T]` (independent of `Tc`),
    /// row-major.
    pub fn jacobian(&self, x: &[f64; 2]) -> [[f64; 2]; 2] {
        let (ca, t) = (x[0], x[1]);
        let k = self.rate(t);
        let dk = k * self.p.activation_temperature / (t * t);
        [
            [-self.dilution - k, -dk * ca],
            [
                self.heating * k,
                -self.dilution + self.heating * dk * ca - self.cooling,
            ],
        ]
    }

    /// The concentration balance solved for `CA` at temperature `T`.
    fn concentration_at(&self, t: f64) -> f64 {
        self.dilution * self.p.feed_concentration / (self.dilution + self.rate(t))
    }

    /// The energy balance with `CA` from the concentration balance.
    fn energy_residual(&self, t: f64, tc: f64) -> f64 {
        let ca = self.concentration_at(t);
        self.dilution * (self.p.feed_temperature - t)
            + self.heating * self.rate(t) * ca
            + self.cooling * (tc - t)
    }

    /// Every steady state at coolant temperature `tc` with a reactor
    /// temperature in `[t_low, t_high]` K, by increasing temperature.
    ///
    /// The concentration balance gives `CA(T)` in closed form; the roots of
    /// the remaining energy balance in `T` are bracketed on a grid of 4000
    /// intervals and refined by bisection to the last bit (at most 200
    /// halvings each). A double root that touches zero without a sign change
    /// between grid points can be missed (it is a bifurcation point, not a
    /// state one operates at).
    ///
    /// ```
    /// use recede_plants::cstr::Cstr;
    /// let c = Cstr::new(Default::default()).unwrap();
    /// let ss = c.steady_states(300.0, 250.0, 500.0).unwrap();
    /// assert_eq!(ss.len(), 3);
    /// assert!(ss[0].stable && !ss[1].stable);
    /// ```
    ///
    /// # Errors
    /// [`PlantError::Setting`] unless `0 < t_low < t_high` are finite and
    /// `tc` is finite and positive.
    pub fn steady_states(&self, tc: f64, t_low: f64, t_high: f64) -> Result<Vec<SteadyState>> {
        if !(tc.is_finite() && tc > 0.0) {
            return Err(PlantError::Setting {
                name: "coolant temperature".into(),
                reason: format!("must be finite and positive, got {tc}"),
            });
        }
        if !(t_low.is_finite() && t_high.is_finite() && 0.0 < t_low && t_low < t_high) {
            return Err(PlantError::Setting {
                name: "temperature range".into(),
                reason: format!("needs 0 < t_low < t_high, got [{t_low}, {t_high}]"),
            });
        }
        const GRID: usize = 4000;
        let g = |t: f64| self.energy_residual(t, tc);
        let at = |i: usize| t_low + (t_high - t_low) * i as f64 / GRID as f64;
        let mut out = Vec::new();
        let (mut a, mut ga) = (t_low, g(t_low));
        for i in 1..=GRID {
            let b = at(i);
            let gb = g(b);
            let root = if ga == 0.0 {
                Some(a)
            } else if ga.signum() != gb.signum() && gb != 0.0 {
                Some(bisect(&g, a, b, ga))
            } else {
                None
            };
            if let Some(t) = root {
                let ca = self.concentration_at(t);
                let j = self.jacobian(&[ca, t]);
                let (tr, det) = (j[0][0] + j[1][1], j[0][0] * j[1][1] - j[0][1] * j[1][0]);
                out.push(SteadyState {
                    concentration: ca,
                    temperature: t,
                    stable: tr < 0.0 && det > 0.0,
                });
            }
            (a, ga) = (b, gb);
        }
        if ga == 0.0 {
            let ca = self.concentration_at(a);
            let j = self.jacobian(&[ca, a]);
            let (tr, det) = (j[0][0] + j[1][1], j[0][0] * j[1][1] - j[0][1] * j[1][0]);
            out.push(SteadyState {
                concentration: ca,
                temperature: a,
                stable: tr < 0.0 && det > 0.0,
            });
        }
        Ok(out)
    }
}

/// Bisection of `g` on `[a, b]` with `g(a) = ga` of the other sign than
/// `g(b)`, until the bracket cannot shrink (at most 200 halvings).
fn bisect(g: &impl Fn(f64) -> f64, mut a: f64, mut b: f64, mut ga: f64) -> f64 {
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let gm = g(m);
        if gm == 0.0 {
            return m;
        }
        if gm.signum() == ga.signum() {
            (a, ga) = (m, gm);
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

impl Dynamics for Cstr {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        let (ca, t, tc) = (x[0], x[1], u[0]);
        let r = self.rate(t) * ca;
        dx[0] = self.dilution * (self.p.feed_concentration - ca) - r;
        dx[1] = self.dilution * (self.p.feed_temperature - t)
            + self.heating * r
            + self.cooling * (tc - t);
    }
}
