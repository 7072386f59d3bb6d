//! [`LinearMpc`]: the linear MPC controller (unconstrained by least squares,
//! or constrained by a QP) behind the [`Controller`](crate::Controller) trait.

use super::condense::{stack, Prediction};
use super::constraints::{BoundSchedule, Constraints, QpStage};
use super::cost::{Formulation, Weights};
use super::stagewise::{QpPath, StagewiseStage};
use crate::basis::{Basis, BasisSpec};
use crate::check;
use crate::error::{MpcError, Result};
use crate::linalg::{block_diag, pinv_of};
use crate::model::LinearModel;
use crate::mpc_common::{check_applied, check_horizons, weights_or_default, StepBuffers};
use crate::qp::stagewise::{RiccatiSettings, StageBounds};
use crate::qp::QpView;
use nalgebra::{DMatrix, DVector};
use std::sync::Arc;

mod step;

/// Settings of [`LinearMpc`] (plain data; the controller is built from them).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearMpcSettings {
    /// Prediction horizon l (steps). Default 40 (the thesis pendulum).
    pub horizon: usize,
    /// Control horizon m <= l (free controls; the last is held). Default 40.
    pub control_horizon: usize,
    /// Cost weights. Default `Q = I(ny)`, `R = I(nu)` (filled in by [`LinearMpc::new`] when empty).
    pub weights: Option<Weights>,
    /// Controls applied per solve, N (default 1).
    pub applied: usize,
    /// Pre-stabilising gain `K` (nu x nx): predictions use `u = -K x + c` and
    /// the decision variables are `c` (better conditioned for unstable plants).
    /// With `m = l` this is an exact reparametrisation of the same problem.
    pub prestabilize: Option<DMatrix<f64>>,
    /// Input, rate and output limits; `None` for the unconstrained controller
    /// (least squares, the gain `K0`). With limits every step solves a QP.
    pub constraints: Option<Constraints>,
    /// Basis of the control history, `U = Phi_b c` (4.27): the controller
    /// decides the n coefficients `c` instead of the m·nu controls, by the
    /// least squares (4.33) or the QP (4.34), with input, rate and output
    /// limits mapped through `Phi_b` (a limit on U is a row on c, not a bound).
    /// Built for `m = control_horizon` steps and the model's inputs.
    /// `None` (default) or a basis that spans everything (pulses, or a count
    /// of m for every input) is the plain controller, bit for bit.
    /// Combined with `prestabilize`, the basis parametrises the
    /// pre-stabilised `c` history.
    pub basis: Option<BasisSpec>,
    /// Condensed or stagewise QP (default [`QpPath::Auto`]: chosen from the
    /// horizon, the sizes and the stability of the model, see
    /// [`QpPath::resolve`]). Both solve the same problem.
    pub qp_path: QpPath,
    /// Settings of the Riccati interior point of the stagewise path.
    pub stagewise: RiccatiSettings,
    /// Reference preview (beyond the thesis's fixed choice, its Section
    /// 10.1): with `true` (default) a stacked `l·ny` reference is tracked as
    /// given, so the controller anticipates its changes; with `false` only
    /// the present value is used, held over the horizon (a reference that is
    /// not known ahead, e.g. a pilot's stick).
    pub preview: bool,
}

impl Default for LinearMpcSettings {
    fn default() -> Self {
        LinearMpcSettings {
            horizon: 40,
            control_horizon: 40,
            weights: None,
            applied: 1,
            prestabilize: None,
            constraints: None,
            basis: None,
            qp_path: QpPath::Auto,
            stagewise: RiccatiSettings::default(),
            preview: true,
        }
    }
}

impl LinearMpcSettings {
    /// Settings with `l = m = horizon` and the given weights.
    pub fn new(horizon: usize, weights: Weights) -> Self {
        LinearMpcSettings {
            horizon,
            control_horizon: horizon,
            weights: Some(weights),
            ..Default::default()
        }
    }

    /// Checks the horizon settings and what the basis spec can check alone
    /// (the counts against m and nu are checked by [`LinearMpc::new`]).
    ///
    /// # Errors
    /// [`MpcError::Setting`].
    pub fn validate(&self) -> Result<()> {
        check_horizons(self.horizon, self.control_horizon)?;
        if let Some(b) = &self.basis {
            b.validate().map_err(basis_error)?;
        }
        check_applied(self.applied, self.control_horizon)?;
        self.stagewise.validate().map_err(|e| match e {
            MpcError::Setting { name, reason } => MpcError::Setting {
                name: format!("stagewise.{name}"),
                reason,
            },
            other => other,
        })
    }
}

/// The unconstrained solution `z = Ke E + Kx x + Ku u(k-1)` (3.62).
#[derive(Debug, Clone)]
struct Gains {
    ke: DMatrix<f64>,
    kx: DMatrix<f64>,
    ku: DMatrix<f64>,
}

/// The condensed matrices (built only on the condensed path).
#[derive(Debug)]
struct Condensed {
    prediction: Prediction,
    form: Formulation,
    gains: Gains,
}

/// The QP path of a built controller.
#[derive(Debug)]
enum Path {
    /// Shared only so that a step can hold it beside `&mut self`.
    Condensed(Arc<Condensed>),
    Stagewise {
        stage: Box<StagewiseStage>,
        /// The state feedback of the unconstrained problem.
        k: Box<DMatrix<f64>>,
        weights: Box<Weights>,
    },
}

/// Linear MPC of a discrete LTI model.
///
/// The QP is the condensed one (decision variable `z`, prediction matrices
/// built once) or the stagewise one (states as variables, Riccati interior
/// point, nothing condensed), as [`LinearMpcSettings::qp_path`] says; the
/// controller behaves the same either way.
///
/// ```
/// use nalgebra::dmatrix;
/// use recede::{Controller, LinearModel};
/// use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
/// let model = LinearModel::discrete(dmatrix![1.0, 0.1; 0.0, 1.0], dmatrix![0.005; 0.1],
///     dmatrix![1.0, 0.0; 0.0, 1.0], dmatrix![0.0; 0.0], 0.1).unwrap();
/// let settings = LinearMpcSettings::new(20, Weights::diagonal(&[1.0, 1.0], &[1.0]));
/// let mut mpc = LinearMpc::new(model, settings).unwrap();
/// let out = mpc.control(0.0, &[1.0, 0.0], &[0.0, 0.0], &[]).unwrap();
/// assert!(out.u[0] < 0.0); // pushes the position back towards zero
/// ```
#[derive(Debug)]
pub struct LinearMpc {
    model: LinearModel,
    settings: LinearMpcSettings,
    path: Path,
    plain: bool,
    /// The basis when it is not the identity.
    basis: Option<Basis>,
    qp: Option<QpStage>,
    warm: DVector<f64>,
    /// Warm-start workspace: the inner (m·nu) history and its shift.
    inner: DVector<f64>,
    shifted: DVector<f64>,
    // Workspace (allocated once).
    x: DVector<f64>,
    v: DVector<f64>,
    free: DVector<f64>,
    e: DVector<f64>,
    z: DVector<f64>,
    /// Reference, plan, prediction and `u(k-1)`.
    io: StepBuffers,
}

impl LinearMpc {
    /// Builds the controller: prediction matrices, cost and the unconstrained
    /// gain by SVD least squares; with a basis, the coefficient form (4.33).
    ///
    /// # Errors
    /// [`MpcError::Setting`] for a continuous model, bad horizons or a basis
    /// that does not fit `m` and `nu` (named `basis.<field>`), weight and
    /// dimension errors from the weights or the pre-stabilising gain,
    /// [`MpcError::Numerical`] if the SVD fails.
    pub fn new(model: LinearModel, settings: LinearMpcSettings) -> Result<Self> {
        settings.validate()?;
        let basis = match &settings.basis {
            Some(spec) => {
                Some(Basis::new(spec, settings.control_horizon, model.nu()).map_err(basis_error)?)
            }
            None => None,
        };
        Self::build(model, settings, basis)
    }

    /// [`LinearMpc::new`] with an already built basis (any `m·nu x n`
    /// matrix of full column rank; used by tests with bases `new` cannot make).
    pub(crate) fn build(
        model: LinearModel,
        mut settings: LinearMpcSettings,
        basis: Option<Basis>,
    ) -> Result<Self> {
        settings.validate()?;
        let (nx, nu, ny, nv) = (model.nx(), model.nu(), model.ny(), model.nv());
        let (l, m) = (settings.horizon, settings.control_horizon);
        let weights = weights_or_default(&mut settings.weights, ny, nu);
        if settings.qp_path.resolve(&model, &settings) == QpPath::Stagewise {
            if basis.is_some() {
                return Err(MpcError::setting(
                    "qp_path",
                    "the stagewise path decides the controls themselves: it has no basis of the \
                     control history (use qp_path = condensed)",
                ));
            }
            let stage = StagewiseStage::new(&model, &settings, weights.clone())?;
            let k = super::stagewise::state_feedback(&model, &settings, &weights)?;
            return Ok(LinearMpc {
                x: DVector::zeros(nx),
                io: StepBuffers::new((nx, nu, ny, nv), l, m, settings.applied),
                v: DVector::zeros(l * nv),
                free: DVector::zeros(0),
                e: DVector::zeros(0),
                z: DVector::zeros(0),
                warm: DVector::zeros(0),
                inner: DVector::zeros(0),
                shifted: DVector::zeros(0),
                basis: None,
                qp: None,
                model,
                settings,
                path: Path::Stagewise {
                    stage: Box::new(stage),
                    k: Box::new(k),
                    weights: Box::new(weights),
                },
                plain: true,
            });
        }
        let prediction = Prediction::new(&model, l, m)?;
        let Parametrisation {
            g,
            gu,
            ux,
            psi: psi_pred,
        } = match &settings.prestabilize {
            None => Parametrisation {
                g: prediction.theta_lambda.clone(),
                gu: DMatrix::identity(m * nu, m * nu),
                ux: DMatrix::zeros(m * nu, nx),
                psi: prediction.psi.clone(),
            },
            Some(k) => prestabilized(&model, k, l, m)?,
        };
        // Pulses (the identity, or with several inputs a permutation of it)
        // are left out, so they are the plain controller exactly.
        let basis = basis.filter(|b| !b.is_permutation());
        let (g, gu) = match &basis {
            Some(b) => {
                if (b.m(), b.nu()) != (m, nu) {
                    return Err(MpcError::dim(
                        "basis matrix (m·nu rows)",
                        format!("m = {m}, nu = {nu}"),
                        format!("m = {}, nu = {}", b.m(), b.nu()),
                    ));
                }
                // U = Ux x + Gu Phi_b c: G = Theta Lambda Phi_b, Gu = Phi_b (4.33).
                (&g * b.matrix(), &gu * b.matrix())
            }
            None => (g, gu),
        };
        let form = Formulation::new(g, gu, ux, &weights, l, m)?;
        let plain = form.is_plain();
        let mut prediction = prediction;
        prediction.psi = psi_pred;
        let gains = unconstrained_gains(&form)?;
        let qp = match &settings.constraints {
            Some(c) => {
                let stage = QpStage::new(&form, c, l, m, settings.applied)?;
                // A basis does not shift with time: keep the previous working set.
                Some(if basis.is_some() {
                    stage.without_active_set_shift()
                } else {
                    stage
                })
            }
            None => None,
        };
        Ok(LinearMpc {
            x: DVector::zeros(nx),
            io: StepBuffers::new((nx, nu, ny, nv), l, m, settings.applied)
                .with_preview(settings.preview),
            v: DVector::zeros(l * nv),
            free: DVector::zeros(l * ny),
            e: DVector::zeros(l * ny),
            z: DVector::zeros(form.nz()),
            warm: DVector::zeros(form.nz()),
            inner: DVector::zeros(m * nu),
            shifted: DVector::zeros(m * nu),
            basis,
            qp,
            model,
            settings,
            path: Path::Condensed(Arc::new(Condensed {
                prediction,
                form,
                gains,
            })),
            plain,
        })
    }

    /// The QP path in use (never [`QpPath::Auto`]).
    pub fn qp_path(&self) -> QpPath {
        match self.path {
            Path::Condensed(_) => QpPath::Condensed,
            Path::Stagewise { .. } => QpPath::Stagewise,
        }
    }

    /// The prediction matrices (Psi is the closed-loop one when
    /// pre-stabilised); `None` on the stagewise path, which builds none.
    pub fn prediction(&self) -> Option<&Prediction> {
        match &self.path {
            Path::Condensed(c) => Some(&c.prediction),
            Path::Stagewise { .. } => None,
        }
    }

    /// The basis of the control history, `None` for the plain controller
    /// (no basis, or one that is the identity).
    pub fn basis(&self) -> Option<&Basis> {
        self.basis.as_ref()
    }

    /// The cost in least-squares form; `None` on the stagewise path.
    pub fn formulation(&self) -> Option<&Formulation> {
        match &self.path {
            Path::Condensed(c) => Some(&c.form),
            Path::Stagewise { .. } => None,
        }
    }

    /// The discrete model the controller predicts with.
    pub fn model(&self) -> &LinearModel {
        &self.model
    }

    /// The settings the controller was built from (weights filled in).
    pub fn settings(&self) -> &LinearMpcSettings {
        &self.settings
    }

    /// The gain `K` of `U* = K E` (3.62) for plain MPC without a move penalty:
    /// the full `m·nu x l·ny` matrix. With a basis or pre-stabilisation, the
    /// map from `E` to `U` at `x = 0`, `u(k-1) = 0`. On the stagewise path
    /// the same map by `l·ny` Riccati solves of the unconstrained problem
    /// (`O(l^2)`: an analysis tool, not for a control loop).
    ///
    /// # Errors
    /// [`MpcError::Numerical`] if a stagewise solve fails.
    pub fn gain(&self) -> Result<DMatrix<f64>> {
        match &self.path {
            Path::Condensed(c) => Ok(&c.form.gu * &c.gains.ke),
            Path::Stagewise { weights, .. } => {
                super::stagewise::gain(&self.model, &self.settings, weights)
            }
        }
    }

    /// `K0`: the first `nu` rows of [`LinearMpc::gain`] (3.63), so that
    /// `u(k) = K0 E(k)`.
    ///
    /// # Errors
    /// As [`LinearMpc::gain`].
    pub fn k0(&self) -> Result<DMatrix<f64>> {
        let nu = self.model.nu();
        Ok(self.gain()?.rows(0, nu).into_owned())
    }

    /// The equivalent state feedback `K` with `u(k) = -K x(k)` for `Yref = 0`,
    /// no disturbance and `u(k-1) = 0`; equals `K0 Psi` for plain MPC (3.64).
    /// On the stagewise path it is computed at construction by `nx` Riccati
    /// solves of the unconstrained problem.
    pub fn state_feedback(&self) -> DMatrix<f64> {
        match &self.path {
            Path::Condensed(c) => {
                let nu = self.model.nu();
                // U = Ux x + Gu z, z = Ke (-Psi x) + Kx x.
                let zx = -(&c.gains.ke * &c.prediction.psi) + &c.gains.kx;
                let ux = &c.form.ux + &c.form.gu * zx;
                -ux.rows(0, nu).into_owned()
            }
            Path::Stagewise { k, .. } => (**k).clone(),
        }
    }

    /// Replaces the limits of the stagewise path stage by stage (per-stage
    /// input, move and output bounds, [`StageBounds`]); a component without
    /// a limit at construction cannot be given one.
    ///
    /// # Errors
    /// [`MpcError::Setting`] (name `qp_path`) on the condensed path or
    /// without constraints; the errors of
    /// [`StagewiseSolver::set_bounds`](crate::qp::stagewise::StagewiseSolver::set_bounds).
    pub fn set_stage_bounds(&mut self, bounds: &StageBounds) -> Result<()> {
        match &mut self.path {
            Path::Stagewise { stage, .. } if self.settings.constraints.is_some() => {
                stage.set_bounds(bounds)
            }
            _ => Err(MpcError::setting(
                "qp_path",
                "per-stage bounds are set on the stagewise path of a constrained controller",
            )),
        }
    }

    /// The stagewise solver of the last step (states, multipliers); `None`
    /// on the condensed path.
    pub fn stagewise_solver(&self) -> Option<&crate::qp::stagewise::StagewiseSolver> {
        match &self.path {
            Path::Stagewise { stage, .. } => Some(stage.solver()),
            Path::Condensed(_) => None,
        }
    }

    /// The condensed QP of the last control step (`None` for the
    /// unconstrained controller and on the stagewise path): `H` and `A`
    /// (fixed), and the step's `f` and bounds.
    pub fn last_qp(&self) -> Option<QpView<'_>> {
        self.qp.as_ref().map(|q| {
            let (h, a) = q.matrices();
            QpView {
                h,
                a,
                f: q.f.as_slice(),
                lb: q.lb.as_slice(),
                ub: q.ub.as_slice(),
                bl: q.bl.as_slice(),
                bu: q.bu.as_slice(),
                backend: q.backend(),
            }
        })
    }

    /// Sets limits that change over the horizon for the following control
    /// steps (until the next call or [`LinearMpc::clear_bounds`]): call it
    /// before each [`Controller::control`](crate::Controller::control) with
    /// the limits of that step's horizon, as the reference is passed. The
    /// soft output limits, the warm start and every backend apply to them.
    /// Does not allocate.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::{Controller, LinearModel};
    /// use recede::linear::{BoundSchedule, Constraints, LinearMpc, LinearMpcSettings,
    ///     PerStepChannels, Weights};
    /// let model = LinearModel::discrete(dmatrix![1.0], dmatrix![0.1], dmatrix![1.0],
    ///     dmatrix![0.0], 0.1).unwrap();
    /// let mut s = LinearMpcSettings::new(10, Weights::diagonal(&[1.0], &[0.01]));
    /// s.constraints = Some(Constraints { per_step: PerStepChannels::outputs(&[0]),
    ///     ..Default::default() });
    /// let mut mpc = LinearMpc::new(model, s).unwrap();
    /// // Track 1, but stay below 0.5 from the fifth predicted step on.
    /// let mut b = BoundSchedule::unbounded(10, 10, 1, 1);
    /// b.y_max[4..].fill(0.5);
    /// mpc.set_bounds(&b).unwrap();
    /// let out = mpc.control(0.0, &[0.0], &[1.0], &[]).unwrap();
    /// assert!(out.predicted[4..].iter().all(|&y| y <= 0.5 + 1e-9));
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] for an unconstrained controller (no QP to bound)
    /// or a finite limit on a channel without rows (not limited statically and
    /// not in [`Constraints::per_step`]); [`MpcError::Dimension`] for a field
    /// that is neither empty nor `l·ny` (outputs) or `m·nu` (inputs) long;
    /// [`MpcError::NonFinite`] for NaN; [`MpcError::Bounds`] for a lower limit
    /// above its upper. On error the previous limits stay.
    pub fn set_bounds(&mut self, schedule: &BoundSchedule) -> Result<()> {
        if let Path::Stagewise { stage, .. } = &mut self.path {
            return if self.settings.constraints.is_some() {
                stage.set_schedule(schedule)
            } else {
                Err(unconstrained_schedule())
            };
        }
        match &mut self.qp {
            Some(q) => q.set_bounds(schedule),
            None => Err(unconstrained_schedule()),
        }
    }

    /// Returns to the static limits of [`LinearMpcSettings::constraints`].
    pub fn clear_bounds(&mut self) {
        if let Path::Stagewise { stage, .. } = &mut self.path {
            if self.settings.constraints.is_some() {
                stage.clear_schedule();
            }
        }
        if let Some(q) = &mut self.qp {
            q.clear_bounds();
        }
    }

    /// Sets the previous control `u(k-1)` used by the move penalty.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `u` does not have `nu` entries,
    /// [`MpcError::NonFinite`] for NaN or infinite entries.
    pub fn set_previous_control(&mut self, u: &[f64]) -> Result<()> {
        self.io.set_previous_control(u)
    }
}

/// The decision-variable maps of [`Formulation`] plus the free-response `Psi`.
struct Parametrisation {
    g: DMatrix<f64>,
    gu: DMatrix<f64>,
    ux: DMatrix<f64>,
    psi: DMatrix<f64>,
}

/// The error of a bound schedule given to a controller without limits.
pub(crate) fn unconstrained_schedule() -> MpcError {
    MpcError::setting(
        "constraints",
        "a bound schedule needs a constrained controller: set constraints \
         (Constraints::per_step for channels without static limits)",
    )
}

/// Names a basis error as a setting of the `basis` field.
fn basis_error(e: MpcError) -> MpcError {
    match e {
        MpcError::Setting { name, reason } => MpcError::Setting {
            name: format!("basis.{name}"),
            reason,
        },
        other => other,
    }
}

fn unconstrained_gains(form: &Formulation) -> Result<Gains> {
    let p = pinv_of("least-squares matrix M of the unconstrained gain", &form.m)?;
    Ok(Gains {
        ke: &p * &form.be,
        kx: &p * &form.bx,
        ku: &p * &form.bu,
    })
}

/// `G`, `Gu`, `Ux` and the closed-loop `Psi` for pre-stabilised predictions
/// `u(k+i) = -K x(k+i) + c(k+i)`: the model `(A - BK, B, C - DK, D)` is
/// condensed, and `U = -Kbar (Psi_x x + Theta_x Lambda c) + Lambda c` over the
/// first m steps.
fn prestabilized(
    model: &LinearModel,
    k: &DMatrix<f64>,
    l: usize,
    m: usize,
) -> Result<Parametrisation> {
    let (nx, nu) = (model.nx(), model.nu());
    check::shape("pre-stabilising gain K", k, nu, nx)?;
    check::finite_matrix("pre-stabilising gain K", k)?;
    let acl = &model.a - &model.b * k;
    let ccl = &model.c - &model.d * k;
    let (psi, theta) = stack(&acl, &model.b, &ccl, &model.d, l);
    super::condense::check_overflow(
        &acl,
        model.dt,
        l,
        &[
            ("Psi (pre-stabilised)", &psi),
            ("Theta (pre-stabilised)", &theta),
        ],
    )?;
    let lambda = super::condense::hold_matrix(nu, l, m);
    let g = &theta * &lambda;
    // State predictions over the first m steps.
    let (psi_x, theta_x) = stack(
        &acl,
        &model.b,
        &DMatrix::identity(nx, nx),
        &DMatrix::zeros(nx, nu),
        m,
    );
    let kbar = block_diag(k, m, None);
    let lam_m = super::condense::hold_matrix(nu, m, m);
    let gu = &lam_m - &kbar * &theta_x * &lam_m;
    let ux = -(&kbar * &psi_x);
    Ok(Parametrisation { g, gu, ux, psi })
}

#[cfg(test)]
mod tests;
