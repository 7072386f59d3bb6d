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
    /// The control before the run (nu): the previous control of the move
    /// penalty and rate limits, and the first nominal control history
    /// (default zero).
    #[serde(default)]
    pub initial_input: Option<Vec<f64>>,
    /// Reference preview (default true), as for the linear controller.
    #[serde(default = "yes")]
    pub preview: bool,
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

/// Builds the controller for the controller's model `model`.
///
/// # Errors
/// [`crate::SimError::Scenario`] at the key the library or the checks reject.
pub fn build(
    spec: &ControllerSpec,
    doc: &Doc<'_>,
    model: &PlantModel,
    bounds: Option<&super::BoundsSpec>,
    limits: &super::limits::Limits,
) -> Result<Box<dyn Controller>> {
    let c = spec.common();
    let (nx, nu, ny) = model.kind.dims();
    if let Some(cs) = c.constraints {
        check_limits(doc, cs, nu, ny)?;
    }
    let w = weights(doc, &c, ny, nu)?;
    match spec {
        ControllerSpec::Linear(s) => {
            let op = s.operating_point.clone().unwrap_or_default();
            let x_op = op.x.unwrap_or_else(|| vec![0.0; nx]);
            let u_op = op.u.unwrap_or_else(|| vec![0.0; nu]);
            for (k, v, n) in [("x", &x_op, nx), ("u", &u_op, nu)] {
                let key = format!("controller.operating_point.{k}");
                if v.len() != n {
                    return Err(doc.error(&key, format!("expected {n} entries, got {}", v.len())));
                }
                if v.iter().any(|x| !x.is_finite()) {
                    return Err(doc.error(&key, "entries must be finite"));
                }
            }
            let analytic = s.linearization == Linearization::Analytic;
            if analytic
                && !matches!(
                    model.kind,
                    ModelKind::Pendulum(_) | ModelKind::Helicopter(..)
                )
            {
                return Err(doc.error(
                    "controller.linearization",
                    format!(
                        "the {} plant has no analytic linear model; use \"numerical\"",
                        model.kind.name()
                    ),
                ));
            }
            let lin = model
                .linear(&x_op, &u_op, analytic)
                .map_err(|e| doc.error("controller.operating_point", e.to_string()))?;
            let discrete = match lin.dt {
                Some(dt) if (dt - c.dt).abs() > 1e-9 * dt => {
                    return Err(doc.error(
                        "controller.dt",
                        format!("the model is discrete with dt = {dt} s; the controller's dt must equal it, got {}", c.dt),
                    ))
                }
                Some(_) => lin,
                None => discretize(&lin, c.dt, s.discretization)
                    .map_err(|e| doc.error("controller.dt", e.to_string()))?,
            };
            let y_op = if matches!(model.kind, ModelKind::Linear(_)) && s.operating_point.is_none()
            {
                vec![0.0; ny]
            } else {
                model.output_at(&x_op, &u_op)
            };
            let mut settings = LinearMpcSettings {
                horizon: c.horizon,
                control_horizon: c.control_horizon,
                weights: Some(w),
                applied: c.applied,
                prestabilize: None,
                constraints: c.constraints.map(|cs| cs.build(&u_op, &y_op)),
                basis: c.basis.cloned(),
                qp_path: s.qp_path,
                preview: s.preview,
                ..Default::default()
            };
            let steps = match bounds {
                None => None,
                Some(b) => {
                    let fixed = settings.constraints.clone().unwrap_or_default();
                    let full = |v: &[f64], n: usize, none: f64| {
                        if v.is_empty() {
                            vec![none; n]
                        } else {
                            v.to_vec()
                        }
                    };
                    let inf = f64::INFINITY;
                    let st = b.build(
                        doc,
                        (ny, nu),
                        [
                            full(&fixed.y_min, ny, -inf),
                            full(&fixed.y_max, ny, inf),
                            full(&fixed.u_min, nu, -inf),
                            full(&fixed.u_max, nu, inf),
                        ],
                        [&y_op, &u_op],
                        limits,
                    )?;
                    let (y, u) = st.channels();
                    let cons = settings.constraints.get_or_insert_with(Default::default);
                    cons.per_step.y = y;
                    cons.per_step.u = u;
                    Some(st)
                }
            };
            let mpc = LinearMpc::new(discrete, settings)
                .map_err(|e| doc.error(&mpc_key(&e), e.to_string()))?;
            let zero = x_op.iter().chain(&u_op).chain(&y_op).all(|v| *v == 0.0);
            match (steps, zero) {
                (None, true) => Ok(Box::new(mpc)),
                (None, false) => Ok(Box::new(Offset::new(mpc, x_op, u_op, y_op))),
                (Some(st), true) => Ok(Box::new(super::Scheduled::new(mpc, c.control_horizon, st))),
                (Some(st), false) => Ok(Box::new(Offset::new(
                    super::Scheduled::new(mpc, c.control_horizon, st),
                    x_op,
                    u_op,
                    y_op,
                ))),
            }
        }
        ControllerSpec::Nonlinear(_) if bounds.is_some() => Err(doc.error(
            "bounds",
            "a bound schedule needs a linear controller (kind = \"linear\")",
        )),
        ControllerSpec::Nonlinear(s) => {
            let defaults = NonlinearMpcSettings::default();
            let angle_default = match model.kind {
                ModelKind::Pendulum(_) => vec![2],
                _ => Vec::new(),
            };
            let settings = NonlinearMpcSettings {
                dt: c.dt,
                horizon: c.horizon,
                control_horizon: c.control_horizon,
                weights: Some(w),
                applied: c.applied,
                integrator: s.integrator,
                substeps: s.prediction_substeps,
                perturbation: s.perturbation.unwrap_or(1.0),
                perturbation_units: recede::nonlinear::PerturbationUnits::Absolute,
                sensitivity: s.sensitivity,
                constraints: c.constraints.map(|cs| cs.build(&[], &[])),
                angle_outputs: s.angle_outputs.clone().unwrap_or(angle_default),
                preview: s.preview,
                basis: c.basis.cloned(),
                iterations: Iterations {
                    max_iterations: s.max_iterations,
                    ..Iterations::default()
                },
                ..defaults
            };
            let wrap = |e: MpcError| doc.error(&mpc_key(&e), e.to_string());
            let u0 = match &s.initial_input {
                None => vec![0.0; nu],
                Some(u0) if u0.len() == nu && u0.iter().all(|v| v.is_finite()) => u0.clone(),
                Some(u0) => {
                    return Err(doc.error(
                        "controller.initial_input",
                        format!("expected {nu} finite values, got {u0:?}"),
                    ))
                }
            };
            let boxed = |c: Box<dyn InitialInput>| -> Result<Box<dyn Controller>> {
                let mut c = c;
                let m = c.control_horizon();
                c.set_initial(&u0, m)
                    .map_err(|e| doc.error("controller.initial_input", e.to_string()))?;
                Ok(c.into_controller())
            };
            fn make<M>(m: M, s: NonlinearMpcSettings) -> recede::Result<Box<dyn InitialInput>>
            where
                M: PredictionModel + Send + 'static,
                M::Stepper: Send,
            {
                Ok(Box::new(NonlinearMpc::new(m, s)?))
            }
            let c = match &model.kind {
                ModelKind::Pendulum(p) => make(SecondOrderForm::interleaved(*p), settings).map_err(wrap)?,
                ModelKind::Helicopter(h, ..) => make(*h, settings).map_err(wrap)?,
                ModelKind::Ode(m) => make(m.clone(), settings).map_err(wrap)?,
                ModelKind::Linear(m) if m.is_discrete() => {
                    return Err(doc.error(
                        "controller.kind",
                        "nonlinear MPC predicts by integrating a continuous model; this state_space model is discrete (has dt)",
                    ))
                }
                ModelKind::Linear(m) => make(StateSpace::new(m.clone()), settings).map_err(wrap)?,
            };
            boxed(c)
        }
    }
}

/// A nonlinear controller whose previous control and first plan can be set.
trait InitialInput {
    fn control_horizon(&self) -> usize;
    fn set_initial(&mut self, u0: &[f64], m: usize) -> recede::Result<()>;
    fn into_controller(self: Box<Self>) -> Box<dyn Controller>;
}

impl<M> InitialInput for NonlinearMpc<M>
where
    M: PredictionModel + Send + 'static,
    M::Stepper: Send,
{
    fn control_horizon(&self) -> usize {
        self.settings().control_horizon
    }
    fn set_initial(&mut self, u0: &[f64], m: usize) -> recede::Result<()> {
        self.set_previous_control(u0)?;
        if u0.iter().any(|v| *v != 0.0) {
            let plan: Vec<f64> = (0..m).flat_map(|_| u0.iter().copied()).collect();
            self.set_plan(&plan)?;
        }
        Ok(())
    }
    fn into_controller(self: Box<Self>) -> Box<dyn Controller> {
        self
    }
}

/// Discretises a continuous model.
///
/// # Errors
/// As [`LinearModel::zoh`].
pub fn discretize(
    model: &LinearModel,
    dt: f64,
    how: Discretization,
) -> recede::Result<LinearModel> {
    match how {
        Discretization::Zoh => model.zoh(dt),
        Discretization::Euler => model.euler(dt),
    }
}

/// A controller working in deviations from an operating point: it sees
/// `x - x_op` and `r - y_op` and returns `u_op + du` (plan and prediction
/// shifted back likewise). Buffers are allocated once.
pub struct Offset<C> {
    inner: C,
    x_op: Vec<f64>,
    u_op: Vec<f64>,
    y_op: Vec<f64>,
    dx: Vec<f64>,
    dr: Vec<f64>,
    u: Vec<f64>,
    plan: Vec<f64>,
    predicted: Vec<f64>,
}

impl<C: Controller> Offset<C> {
    /// Wraps `inner`.
    pub fn new(inner: C, x_op: Vec<f64>, u_op: Vec<f64>, y_op: Vec<f64>) -> Self {
        let (l, ny) = (inner.horizon(), inner.ny());
        Offset {
            dx: vec![0.0; x_op.len()],
            dr: Vec::with_capacity(l * ny),
            u: Vec::new(),
            plan: Vec::new(),
            predicted: Vec::new(),
            inner,
            x_op,
            u_op,
            y_op,
        }
    }
}

fn shifted(out: &mut Vec<f64>, v: &[f64], op: &[f64], sign: f64) {
    out.clear();
    if op.is_empty() {
        out.extend_from_slice(v);
        return;
    }
    out.extend(
        v.iter()
            .enumerate()
            .map(|(i, x)| x + sign * op[i % op.len()]),
    );
}

impl<C: Controller> Controller for Offset<C> {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn applied(&self) -> usize {
        self.inner.applied()
    }
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        recede::check::len("state x", x, self.x_op.len())?;
        for ((d, xi), o) in self.dx.iter_mut().zip(x).zip(&self.x_op) {
            *d = xi - o;
        }
        // The buffers reach their final sizes on the first call (capacity
        // l·ny, m·nu, N·nu) and are reused after that.
        shifted(&mut self.dr, reference, &self.y_op, -1.0);
        let out = self.inner.control(t, &self.dx, &self.dr, disturbance)?;
        let stats = out.stats;
        shifted(&mut self.u, out.u, &self.u_op, 1.0);
        shifted(&mut self.plan, out.plan, &self.u_op, 1.0);
        shifted(&mut self.predicted, out.predicted, &self.y_op, 1.0);
        Ok(ControlOutput {
            u: &self.u,
            plan: &self.plan,
            predicted: &self.predicted,
            stats,
        })
    }
    fn reset(&mut self) {
        self.inner.reset()
    }
    fn last_qp(&self) -> Option<recede::linear::QpView<'_>> {
        self.inner.last_qp()
    }
}
