//! The docs/models.md §3 parafoil controller: nonlinear MPC on [`NonlinearMpc`].
//!
//! Each call (every `N·Ts`): prediction distance `d = min(L, -z)`, horizon
//! `l = m = max(round(d / (v0 Ts)), 1)` (9.2, 9.3); weights
//! `Q = diag(q_r, q_psi)` on `[r, psi]` and `R` (9.4), the last stage
//! weighted by `q_terminal` when `L > -z` (9.5); a Legendre basis of
//! `max(round(l / basis_divisor), 1)` coefficients; RK4 predictions of the
//! unsaturated model with the wind preview `v(x) = W_preview(-z)` (the
//! LIDAR measurement, zero without LIDAR) evaluated at the *predicted*
//! altitude; references: the line-of-sight heading of (9.1) with the
//! current wind, held over the horizon, and the radius
//! `r_ref = ((h0 - 25) / v0) · altitude` at each predicted altitude
//! (`-z - v0 Ts i`, exact since the sink rate is constant).
//!
//! The horizon, and so the controller's workspace, changes only in the last
//! `L` ft of the descent; then [`NonlinearMpc::reconfigure`] rebuilds it
//! (this allocates, once per change). Otherwise a call does not allocate.

use super::drop::Guidance;
use super::reference::{heading_reference, radius_reference};
use recede::basis::{BasisKind, BasisSpec};
use recede::integrate::IntegratorKind;
use recede::linear::{Constraints, Weights};
use recede::nonlinear::{DisturbancePreview, NonlinearMpc, NonlinearMpcSettings, Parallelism};
use recede::{Controller, MpcError};
use recede_plants::parafoil::{Parafoil, ParafoilParams, X, Y, Z};
use recede_plants::wind::WindProfile;
use serde::{Deserialize, Serialize};

/// Settings of [`NmpcGuidance`] (docs/models.md §3 defaults).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NmpcGuidanceSettings {
    /// Sample time Ts (s). Default 0.5.
    pub dt: f64,
    /// Controls applied per solve N. Default 2.
    pub applied: usize,
    /// Output weights `[r (per ft^2), psi (per rad^2)]` (9.4). Default `[1, 100]`.
    pub q: [f64; 2],
    /// Input weight R (9.4). Default 100.
    pub r: f64,
    /// Last-stage output weights when `L > -z` (9.5). Default `[100, 10000]`.
    pub q_terminal: [f64; 2],
    /// Legendre coefficients are `max(round(l / basis_divisor), 1)`; 0 for
    /// no basis (one unknown per control). Default 2 (the OCR shows
    /// `round(l/?)`; docs/models.md §3 reads 2).
    pub basis_divisor: f64,
    /// Perturbation size of the sensitivities (control units, or basis
    /// coefficients). Default 1 (the thesis's unit pulse).
    pub perturbation: f64,
    /// Enforce `|u| <= 1` in the optimisation (a QP each step); otherwise
    /// least squares and the plant's saturation. Default true.
    pub constrained: bool,
    /// Prediction integrator. Default RK4 (9.3.1).
    pub integrator: IntegratorKind,
}

impl Default for NmpcGuidanceSettings {
    fn default() -> Self {
        NmpcGuidanceSettings {
            dt: 0.5,
            applied: 2,
            q: [1.0, 100.0],
            r: 100.0,
            q_terminal: [100.0, 10000.0],
            basis_divisor: 2.0,
            perturbation: 1.0,
            constrained: true,
            integrator: IntegratorKind::Rk4,
        }
    }
}

impl NmpcGuidanceSettings {
    /// Checks the settings.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> recede::Result<()> {
        let pos = |name: &str, v: f64, zero: bool| {
            if v.is_finite() && (v > 0.0 || (zero && v == 0.0)) {
                Ok(())
            } else {
                Err(MpcError::setting(
                    name,
                    format!(
                        "must be finite and {}, got {v}",
                        if zero { ">= 0" } else { "> 0" }
                    ),
                ))
            }
        };
        pos("dt", self.dt, false)?;
        pos("r", self.r, true)?;
        pos("perturbation", self.perturbation, false)?;
        pos("basis_divisor", self.basis_divisor, true)?;
        for (i, &q) in self.q.iter().chain(&self.q_terminal).enumerate() {
            pos(&format!("q[{i}]"), q, true)?;
        }
        if self.applied == 0 {
            return Err(MpcError::setting("applied", "must be at least 1"));
        }
        Ok(())
    }

    /// The horizon for prediction distance `d` ft: `max(round(d / (v0 Ts)), 1)`.
    pub fn horizon(&self, params: &ParafoilParams, d: f64) -> usize {
        ((d / (params.sink_rate * self.dt)).round() as usize).max(1)
    }

    /// The nonlinear MPC settings for horizon `l`, with the terminal weight or not.
    pub fn mpc_settings(&self, l: usize, terminal: bool) -> NonlinearMpcSettings {
        let mut w = Weights::diagonal(&self.q, &[self.r]);
        if terminal {
            w.q_terminal = Some(Weights::diagonal(&self.q_terminal, &[self.r]).q);
        }
        let basis = (self.basis_divisor > 0.0).then(|| {
            let n = ((l as f64 / self.basis_divisor).round() as usize).clamp(1, l);
            BasisSpec::new(BasisKind::Legendre, n)
        });
        NonlinearMpcSettings {
            dt: self.dt,
            horizon: l,
            control_horizon: l,
            weights: Some(w),
            applied: self.applied.min(l),
            integrator: self.integrator,
            substeps: 1,
            perturbation: self.perturbation,
            perturbation_units: recede::nonlinear::PerturbationUnits::Absolute,
            basis,
            constraints: self.constrained.then(|| Constraints::input_limits(&[1.0])),
            angle_outputs: vec![1],
            parallel: Parallelism::Sequential,
            ..NonlinearMpcSettings::default()
        }
    }
}

/// The wind the predictor sees: the LIDAR preview at the predicted altitude.
#[derive(Debug, Clone)]
pub struct PreviewWind(pub WindProfile);

impl DisturbancePreview for PreviewWind {
    fn disturbance(&self, _t: f64, x: &[f64], v: &mut [f64]) {
        let w = self.0.at(-x[Z]);
        v[0] = w[0];
        v[1] = w[1];
    }
}

/// The docs/models.md §3 controller as a [`Guidance`].
pub struct NmpcGuidance {
    mpc: NonlinearMpc<Parafoil, PreviewWind>,
    settings: NmpcGuidanceSettings,
    params: ParafoilParams,
    look_ahead: f64,
    current: (usize, bool),
    reference: Vec<f64>,
}

impl std::fmt::Debug for NmpcGuidance {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("NmpcGuidance")
            .field("settings", &self.settings)
            .field("look_ahead", &self.look_ahead)
            .field("horizon", &self.current.0)
            .finish()
    }
}

impl NmpcGuidance {
    /// The controller for a parafoil with LIDAR look-ahead `look_ahead` ft
    /// (also the prediction distance without LIDAR).
    ///
    /// ```
    /// use recede_plants::parafoil::Parafoil;
    /// use recede_sim::parafoil::nmpc::{NmpcGuidance, NmpcGuidanceSettings};
    /// let p = Parafoil::new(Default::default()).unwrap();
    /// let g = NmpcGuidance::new(&p, 200.0, NmpcGuidanceSettings::default()).unwrap();
    /// assert_eq!(g.horizon(), 40);
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] for bad settings or a non-positive look-ahead.
    pub fn new(
        parafoil: &Parafoil,
        look_ahead: f64,
        settings: NmpcGuidanceSettings,
    ) -> recede::Result<Self> {
        settings.validate()?;
        if !(look_ahead.is_finite() && look_ahead > 0.0) {
            return Err(MpcError::setting(
                "look_ahead",
                format!("must be positive, got {look_ahead}"),
            ));
        }
        let params = *parafoil.params();
        let l = settings.horizon(&params, look_ahead);
        let cap = (look_ahead / (params.sink_rate * settings.dt)).ceil() as usize + 2;
        let preview = PreviewWind(WindProfile::with_capacity(
            recede_plants::lidar::LidarSettings::perfect(look_ahead)
                .capacity()
                .max(cap)
                + 64,
        ));
        let mpc = NonlinearMpc::with_preview(
            parafoil.unsaturated(),
            preview,
            settings.mpc_settings(l, false),
        )?;
        Ok(NmpcGuidance {
            mpc,
            settings,
            params,
            look_ahead,
            current: (l, false),
            reference: Vec::with_capacity(2 * (l + 2)),
        })
    }

    /// The present prediction horizon l.
    pub fn horizon(&self) -> usize {
        self.current.0
    }

    /// The controller.
    pub fn mpc(&self) -> &NonlinearMpc<Parafoil, PreviewWind> {
        &self.mpc
    }
}

impl Guidance for NmpcGuidance {
    fn dt(&self) -> f64 {
        self.settings.dt
    }

    fn applied(&self) -> usize {
        self.settings.applied
    }

    fn command(
        &mut self,
        t: f64,
        x: &[f64],
        wind_now: [f64; 2],
        preview: &WindProfile,
        u: &mut [f64],
    ) -> recede::Result<()> {
        let altitude = -x[Z];
        let d = self.look_ahead.min(altitude).max(0.0);
        let l = self.settings.horizon(&self.params, d);
        let terminal = self.look_ahead > altitude;
        if (l, terminal) != self.current {
            self.mpc
                .reconfigure(self.settings.mpc_settings(l, terminal))?;
            self.current = (l, terminal);
        }
        self.mpc.preview_mut().0.assign(preview);
        let psi_ref = heading_reference(x[X], x[Y], wind_now, self.params.horizontal_speed);
        self.reference.clear();
        let step = self.params.sink_rate * self.settings.dt;
        for i in 0..l {
            self.reference
                .push(radius_reference(&self.params, altitude - step * i as f64));
            self.reference.push(psi_ref);
        }
        let out = self.mpc.control(t, x, &self.reference, &[])?;
        let got = out.u.len();
        if got == 0 {
            return Err(MpcError::numerical(
                "parafoil guidance",
                "the controller returned no control",
            ));
        }
        for (k, uk) in u.iter_mut().enumerate() {
            // Near the ground m may be below N: hold the last control.
            *uk = out.u[k.min(got - 1)].clamp(-1.0, 1.0);
        }
        Ok(())
    }
}
