//! The `[controller]` table: a serde-tagged enum over the controller kinds
//! whose fields are the library's own settings types ([`IntegratorKind`],
//! [`Sensitivity`], [`Backend`], [`BasisSpec`]).

use super::doc::Doc;
use super::limits::{product, sum, Limits};
use super::plant::{ModelKind, PlantModel, PlantSpec};
use crate::error::Result;
use recede::basis::{BasisSpec, Counts};
use recede::integrate::IntegratorKind;
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::nonlinear::{
    Iterations, NonlinearMpc, NonlinearMpcSettings, PredictionModel, SecondOrderForm, Sensitivity,
};
use recede::qp::Backend;
use recede::{ControlOutput, Controller, LinearModel, MpcError};
use recede_plants::state_space::StateSpace;
use serde::Deserialize;

mod construct;
mod offset;
#[cfg(test)]
mod tests;
#[allow(unused_imports)]
pub use construct::*;
#[allow(unused_imports)]
pub use offset::*;

/// The controller.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum ControllerSpec {
    /// Linear MPC of a linear model (a linear plant, or a linearisation).
    Linear(LinearSpec),
    /// Nonlinear MPC of the model itself (Chapter 7).
    Nonlinear(NonlinearSpec),
}

/// How the controller's linear model is obtained.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Linearization {
    /// Numerical Jacobians of the nonlinear plant at the operating point (`dlinmod`).
    #[default]
    Numerical,
    /// The plant's analytic linear model (A.17 for the pendulum, the hover
    /// Jacobian of the helicopter).
    Analytic,
}

/// How a continuous model is discretised.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Discretization {
    /// Zero-order hold (matrix exponential, 3.51-3.57).
    #[default]
    Zoh,
    /// Forward Euler.
    Euler,
}

/// The operating point of a linearisation; the linear controller works in
/// deviations from it (`x - x`, `u - u`, `y - g(x, u)`).
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OperatingPoint {
    /// State (default zero).
    #[serde(default)]
    pub x: Option<Vec<f64>>,
    /// Input (default zero).
    #[serde(default)]
    pub u: Option<Vec<f64>>,
}

/// `kind = "linear"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearSpec {
    /// Sample time Ts (s).
    pub dt: f64,
    /// Prediction horizon l (steps).
    pub horizon: usize,
    /// Control horizon m (default l).
    #[serde(default)]
    pub control_horizon: Option<usize>,
    /// Diagonal of Q (one per output).
    pub q: Vec<f64>,
    /// Diagonal of R (one per input).
    pub r: Vec<f64>,
    /// Diagonal of the move penalty S.
    #[serde(default)]
    pub s: Option<Vec<f64>>,
    /// Controls applied per solve, N (default 1).
    #[serde(default)]
    pub applied: Option<usize>,
    /// Limits; absent for the unconstrained (least-squares) controller.
    #[serde(default)]
    pub constraints: Option<ConstraintSpec>,
    /// Basis of the control history (absent: pulses).
    #[serde(default)]
    pub basis: Option<BasisSpec>,
    /// The controller's own model (same keys as `[plant]`); default: the plant.
    #[serde(default)]
    pub model: Option<PlantSpec>,
    /// Linear model source for a nonlinear model (default numerical).
    #[serde(default)]
    pub linearization: Linearization,
    /// Discretisation of a continuous model (default ZOH).
    #[serde(default)]
    pub discretization: Discretization,
    /// Operating point of the linearisation (default zero state and input).
    #[serde(default)]
    pub operating_point: Option<OperatingPoint>,
    /// Condensed or stagewise QP (default `auto`: `recede::linear::QpPath::resolve`).
    #[serde(default)]
    pub qp_path: recede::linear::QpPath,
    /// Reference preview (default true): the controller sees the reference
    /// over its horizon; false: only its present value, held.
    #[serde(default = "yes")]
    pub preview: bool,
}

fn yes() -> bool {
    true
}

fn pc4() -> IntegratorKind {
    IntegratorKind::Pc4
}
fn one() -> usize {
    1
}

/// `kind = "nonlinear"`.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NonlinearSpec {
    /// Sample time Ts (s).
    pub dt: f64,
    /// Prediction horizon l (steps).
    pub horizon: usize,
    /// Control horizon m (default l).
    #[serde(default)]
    pub control_horizon: Option<usize>,
    /// Diagonal of Q (one per output).
    pub q: Vec<f64>,
    /// Diagonal of R (one per input).
    pub r: Vec<f64>,
    /// Diagonal of the move penalty S.
    #[serde(default)]
    pub s: Option<Vec<f64>>,
    /// Controls applied per solve, N (default 1).
    #[serde(default)]
    pub applied: Option<usize>,
    /// Limits; absent for the unconstrained (least-squares) controller.
    #[serde(default)]
    pub constraints: Option<ConstraintSpec>,
    /// Basis of the perturbations (absent: pulses).
    #[serde(default)]
    pub basis: Option<BasisSpec>,
    /// The controller's own model (same keys as `[plant]`); default: the plant.
    #[serde(default)]
    pub model: Option<PlantSpec>,
    /// Prediction integrator (default pc4).
    #[serde(default = "pc4")]
    pub integrator: IntegratorKind,
    /// Perturbation size in control units (default 1).
    #[serde(default)]
    pub perturbation: Option<f64>,
    /// Forward (default) or central differences.
    #[serde(default)]
    pub sensitivity: Sensitivity,
    /// Indices of angle outputs whose errors are wrapped (default for the
    /// pendulum `[2]`, none otherwise).
    #[serde(default)]
    pub angle_outputs: Option<Vec<usize>>,
    /// Integrator steps per sample in the prediction (default 1).
    #[serde(default = "one")]
    pub prediction_substeps: usize,
    /// Linearisations per control step (default 1).
    #[serde(default = "one")]
    pub max_iterations: usize,
    /// Curvature model of the iterations beyond the first (default
    /// `bfgs`; `gauss_newton` for M'M alone): `recede::nonlinear::Hessian`.
    #[serde(default)]
    pub hessian: recede::nonlinear::Hessian,
    /// The control before the run (nu): the previous control of the move
    /// penalty and rate limits, and the first nominal control history
    /// (default zero).
    #[serde(default)]
    pub initial_input: Option<Vec<f64>>,
    /// Reference preview (default true), as for the linear controller.
    #[serde(default = "yes")]
    pub preview: bool,
    /// Condensed or stagewise QP of each linearisation (default `auto`:
    /// `recede::nonlinear::NonlinearMpcSettings::qp_path`).
    #[serde(default)]
    pub qp_path: recede::linear::QpPath,
    /// Single (default) or multiple shooting on the stagewise path:
    /// `recede::nonlinear::NonlinearMpcSettings::shooting`.
    #[serde(default)]
    pub shooting: recede::nonlinear::Shooting,
}

/// Limits of a constrained controller; `inf`/`-inf` and absent mean none.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ConstraintSpec {
    /// Input lower limits (nu).
    #[serde(default)]
    pub u_min: Option<Vec<f64>>,
    /// Input upper limits (nu).
    #[serde(default)]
    pub u_max: Option<Vec<f64>>,
    /// Lower limits on `u(k+i) - u(k+i-1)` (nu).
    #[serde(default)]
    pub du_min: Option<Vec<f64>>,
    /// Upper limits on the moves (nu).
    #[serde(default)]
    pub du_max: Option<Vec<f64>>,
    /// Output lower limits over the horizon (ny).
    #[serde(default)]
    pub y_min: Option<Vec<f64>>,
    /// Output upper limits (ny).
    #[serde(default)]
    pub y_max: Option<Vec<f64>>,
    /// Soften the output limits (slack variables) so an infeasible QP never stops the loop.
    #[serde(default)]
    pub soft: bool,
    /// QP backend (default builtin).
    #[serde(default)]
    pub backend: Backend,
}

impl ConstraintSpec {
    /// The library constraints, shifted into deviations from `u_op`, `y_op`
    /// (validated against the model later, by the controller).
    pub fn build(&self, u_op: &[f64], y_op: &[f64]) -> Constraints {
        let shift = |o: &Option<Vec<f64>>, op: &[f64]| -> Vec<f64> {
            o.as_ref().map_or_else(Vec::new, |v| {
                v.iter()
                    .enumerate()
                    .map(|(i, x)| x - op.get(i).copied().unwrap_or(0.0))
                    .collect()
            })
        };
        let keep = |o: &Option<Vec<f64>>| o.clone().unwrap_or_default();
        Constraints {
            u_min: shift(&self.u_min, u_op),
            u_max: shift(&self.u_max, u_op),
            du_min: keep(&self.du_min),
            du_max: keep(&self.du_max),
            y_min: shift(&self.y_min, y_op),
            y_max: shift(&self.y_max, y_op),
            soft_outputs: self.soft.then(SoftPenalty::default),
            backend: self.backend,
            per_step: Default::default(),
        }
    }
}

/// The keys both kinds share.
pub struct Common<'a> {
    /// Ts.
    pub dt: f64,
    /// l.
    pub horizon: usize,
    /// m.
    pub control_horizon: usize,
    /// Q diagonal.
    pub q: &'a [f64],
    /// R diagonal.
    pub r: &'a [f64],
    /// S diagonal.
    pub s: Option<&'a [f64]>,
    /// N.
    pub applied: usize,
    /// Limits.
    pub constraints: Option<&'a ConstraintSpec>,
    /// Basis.
    pub basis: Option<&'a BasisSpec>,
    /// Own model.
    pub model: Option<&'a PlantSpec>,
}

impl ControllerSpec {
    /// `"linear"` or `"nonlinear"`.
    pub fn kind(&self) -> &'static str {
        match self {
            ControllerSpec::Linear(_) => "linear",
            ControllerSpec::Nonlinear(_) => "nonlinear",
        }
    }

    /// The shared keys.
    pub fn common(&self) -> Common<'_> {
        macro_rules! common {
            ($c:expr) => {
                Common {
                    dt: $c.dt,
                    horizon: $c.horizon,
                    control_horizon: $c.control_horizon.unwrap_or($c.horizon),
                    q: &$c.q,
                    r: &$c.r,
                    s: $c.s.as_deref(),
                    applied: $c.applied.unwrap_or(1),
                    constraints: $c.constraints.as_ref(),
                    basis: $c.basis.as_ref(),
                    model: $c.model.as_ref(),
                }
            };
        }
        match self {
            ControllerSpec::Linear(c) => common!(c),
            ControllerSpec::Nonlinear(c) => common!(c),
        }
    }
}

/// Checks the sizes of the controller against the limits before anything
/// is allocated: returns the estimated memory (bytes) of its matrices.
///
/// # Errors
/// [`crate::SimError::Scenario`] at the offending key.
pub fn check_sizes(
    spec: &ControllerSpec,
    doc: &Doc<'_>,
    dims: (usize, usize, usize),
    limits: &Limits,
) -> Result<u128> {
    let c = spec.common();
    let key = |k: &str| format!("controller.{k}");
    if !(c.dt.is_finite() && c.dt > 0.0) {
        return Err(doc.error(
            &key("dt"),
            format!("must be finite and positive, got {}", c.dt),
        ));
    }
    let l = c.horizon;
    if l == 0 || l as u64 > limits.max_horizon {
        return Err(doc.error(
            &key("horizon"),
            format!(
                "must be in 1..={} (limits.max_horizon), got {l}",
                limits.max_horizon
            ),
        ));
    }
    let m = c.control_horizon;
    if m == 0 || m > l {
        return Err(doc.error(
            &key("control_horizon"),
            format!("must be in 1..=horizon ({l}), got {m}"),
        ));
    }
    if c.applied == 0 || c.applied > m {
        return Err(doc.error(
            &key("applied"),
            format!("must be in 1..=control_horizon ({m}), got {}", c.applied),
        ));
    }
    let (nx, nu, ny) = dims;
    let n = match c.basis {
        None => m.checked_mul(nu),
        Some(b) => {
            let counts: Vec<usize> = match &b.counts {
                Counts::Same(k) => vec![*k; nu],
                Counts::PerInput(v) => v.clone(),
            };
            if let Some(k) = counts.iter().find(|&&k| k == 0 || k > m) {
                return Err(doc.error(
                    &key("basis.counts"),
                    format!("each count must be in 1..=control_horizon ({m}), got {k}"),
                ));
            }
            counts.iter().try_fold(0usize, |a, &k| a.checked_add(k))
        }
    };
    let n = n.unwrap_or(usize::MAX) as u64;
    let (l, m, nx, nu, ny) = (l as u64, m as u64, nx as u64, nu as u64, ny as u64);
    // The condensed matrices (3.30-3.38): Psi (l ny x nx), Theta (l ny x l nu),
    // G and the least-squares matrix M ((l ny + 2 m nu) x n, and a copy for
    // the QR), H = M'M (n x n) and its factor, the constraint rows
    // (2 (l ny + 2 m nu) x n) and the basis (m nu x n).
    let rows = sum(&[product(&[l, ny]), product(&[2, m, nu])]);
    let entries = sum(&[
        product(&[l, ny, nx]),
        product(&[l, ny, l, nu]),
        rows.and_then(|r| r.checked_mul(u128::from(n) * 4)),
        product(&[3, n, n]),
        product(&[m, nu, n]),
    ]);
    let bytes = entries.and_then(|e| e.checked_mul(8));
    let limit = u128::from(limits.max_memory_mib) << 20;
    match bytes {
        Some(b) if b <= limit => {}
        _ => {
            let shown = bytes.map_or("more than 2^128".to_string(), |b| {
                format!("{:.1} MiB", b as f64 / (1u64 << 20) as f64)
            });
            return Err(doc.error(
                &key("horizon"),
                format!(
                    "the condensed matrices of l = {l}, m = {m} with nx = {nx}, nu = {nu}, ny = {ny} \
                     take about {shown}, more than limits.max_memory_mib = {} MiB",
                    limits.max_memory_mib
                ),
            ));
        }
    }
    if let ControllerSpec::Nonlinear(s) = spec {
        if s.prediction_substeps == 0 {
            return Err(doc.error(&key("prediction_substeps"), "must be at least 1"));
        }
        if s.max_iterations == 0 || s.max_iterations > 1000 {
            return Err(doc.error(&key("max_iterations"), "must be in 1..=1000"));
        }
        let per_unknown = if s.sensitivity == Sensitivity::Central {
            2
        } else {
            1
        };
        let work = product(&[
            n.saturating_mul(per_unknown).saturating_add(1),
            l,
            s.prediction_substeps as u64,
            s.max_iterations as u64,
        ]);
        if work.map_or(true, |w| w > u128::from(limits.max_prediction_steps)) {
            return Err(doc.error(
                &key("prediction_substeps"),
                format!(
                    "one control step integrates ({n} unknowns x {per_unknown} + 1) trajectories x \
                     {l} samples x {} substeps x {} iterations, more than \
                     limits.max_prediction_steps = {}",
                    s.prediction_substeps, s.max_iterations, limits.max_prediction_steps
                ),
            ));
        }
        if let Some(p) = s.perturbation {
            if !(p.is_finite() && p > 0.0) {
                return Err(doc.error(
                    &key("perturbation"),
                    format!("must be finite and positive, got {p}"),
                ));
            }
        }
    }
    Ok(bytes.unwrap_or(0))
}

/// The key of a library error (a setting's name, a weight) under `controller`.
fn mpc_key(e: &MpcError) -> String {
    match e {
        MpcError::Setting { name, .. } => match name.as_str() {
            "substeps" => "controller.prediction_substeps".into(),
            "iterations.max_iterations" => "controller.max_iterations".into(),
            "dt" => "controller.dt".into(),
            n if n.starts_with("constraints")
                || n.starts_with("u_")
                || n.starts_with("y_")
                || n.starts_with("du_") =>
            {
                "controller.constraints".into()
            }
            n => format!("controller.{n}"),
        },
        MpcError::Weight { what, .. } if what.starts_with('R') => "controller.r".into(),
        MpcError::Weight { what, .. } if what.starts_with('S') => "controller.s".into(),
        MpcError::Weight { .. } => "controller.q".into(),
        // `R (input weight) contains a non-finite value`: the weight's key.
        MpcError::NonFinite { what, .. } if what.starts_with("R ") => "controller.r".into(),
        MpcError::NonFinite { what, .. } if what.starts_with("Q ") => "controller.q".into(),
        MpcError::NonFinite { what, .. } if what.starts_with("S ") => "controller.s".into(),
        MpcError::Dimension { what, .. } if what.contains("Q") => "controller.q".into(),
        MpcError::Dimension { what, .. } if what.contains("R ") => "controller.r".into(),
        MpcError::Dimension { .. } => "controller.constraints".into(),
        _ => "controller".into(),
    }
}

fn weights(doc: &Doc<'_>, c: &Common<'_>, ny: usize, nu: usize) -> Result<Weights> {
    if c.q.len() != ny {
        return Err(doc.error(
            "controller.q",
            MpcError::dim("Q diagonal", ny, c.q.len()).to_string(),
        ));
    }
    if c.r.len() != nu {
        return Err(doc.error(
            "controller.r",
            MpcError::dim("R diagonal", nu, c.r.len()).to_string(),
        ));
    }
    let mut w = Weights::diagonal(c.q, c.r);
    if let Some(s) = c.s {
        if s.len() != nu {
            return Err(doc.error(
                "controller.s",
                MpcError::dim("S diagonal", nu, s.len()).to_string(),
            ));
        }
        w = w.with_move_penalty(s);
    }
    w.validate(ny, nu)
        .map_err(|e| doc.error(&mpc_key(&e), e.to_string()))?;
    Ok(w)
}

/// Checks a list of limits: `n` long and not NaN.
fn check_limits(doc: &Doc<'_>, spec: &ConstraintSpec, nu: usize, ny: usize) -> Result<()> {
    for (name, v, n) in [
        ("u_min", &spec.u_min, nu),
        ("u_max", &spec.u_max, nu),
        ("du_min", &spec.du_min, nu),
        ("du_max", &spec.du_max, nu),
        ("y_min", &spec.y_min, ny),
        ("y_max", &spec.y_max, ny),
    ] {
        let key = format!("controller.constraints.{name}");
        if let Some(v) = v {
            if v.len() != n {
                return Err(doc.error(&key, format!("expected {n} entries, got {}", v.len())));
            }
            if let Some(i) = v.iter().position(|x| x.is_nan()) {
                return Err(doc.error(
                    &format!("{key}[{i}]"),
                    "NaN is not a limit (use inf for none)",
                ));
            }
        }
    }
    Ok(())
}
