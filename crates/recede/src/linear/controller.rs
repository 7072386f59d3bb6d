//! [`LinearMpc`]: the linear MPC controller (unconstrained by least squares,
//! or constrained by a QP) behind the [`Controller`] trait.

use super::condense::{stack, Prediction};
use super::constraints::{Constraints, QpStage};
use super::cost::{pinv, Formulation, Weights};
use crate::check;
use crate::controller::{ControlOutput, Controller, SolveStats};
use crate::error::{MpcError, Result};
use crate::model::LinearModel;
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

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

    /// Checks the horizon settings.
    ///
    /// # Errors
    /// [`MpcError::Setting`].
    pub fn validate(&self) -> Result<()> {
        super::condense::check_horizons(self.horizon, self.control_horizon)?;
        if self.applied == 0 || self.applied > self.control_horizon {
            return Err(MpcError::setting(
                "applied",
                format!(
                    "controls applied per solve must be in 1..={} (the control horizon), got {}",
                    self.control_horizon, self.applied
                ),
            ));
        }
        Ok(())
    }
}

/// A borrowed view of a constrained controller's QP
/// (`min 1/2 z'Hz + f'z`, `lb <= z <= ub`, `bl <= A z <= bu`).
#[derive(Debug, Clone, Copy)]
pub struct QpView<'a> {
    /// Hessian.
    pub h: &'a DMatrix<f64>,
    /// Constraint rows.
    pub a: &'a DMatrix<f64>,
    /// Linear term of the last step.
    pub f: &'a [f64],
    /// Variable lower bounds of the last step.
    pub lb: &'a [f64],
    /// Variable upper bounds.
    pub ub: &'a [f64],
    /// Row lower bounds.
    pub bl: &'a [f64],
    /// Row upper bounds.
    pub bu: &'a [f64],
    /// Name of the QP backend.
    pub backend: &'static str,
}

/// The unconstrained solution `z = Ke E + Kx x + Ku u(k-1)` (3.62).
#[derive(Debug, Clone)]
struct Gains {
    ke: DMatrix<f64>,
    kx: DMatrix<f64>,
    ku: DMatrix<f64>,
}

/// Linear MPC of a discrete LTI model.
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
    prediction: Prediction,
    form: Formulation,
    gains: Gains,
    plain: bool,
    qp: Option<QpStage>,
    warm: DVector<f64>,
    // Workspace (allocated once).
    x: DVector<f64>,
    yref: DVector<f64>,
    v: DVector<f64>,
    free: DVector<f64>,
    e: DVector<f64>,
    z: DVector<f64>,
    u_full: DVector<f64>,
    y_pred: DVector<f64>,
    u_prev: DVector<f64>,
}

impl LinearMpc {
    /// Builds the controller: prediction matrices, cost and the unconstrained
    /// gain by SVD least squares.
    ///
    /// # Errors
    /// [`MpcError::Setting`] for a continuous model or bad horizons, weight and
    /// dimension errors from the weights or the pre-stabilising gain,
    /// [`MpcError::Numerical`] if the SVD fails.
    pub fn new(model: LinearModel, mut settings: LinearMpcSettings) -> Result<Self> {
        settings.validate()?;
        let (nx, nu, ny, nv) = (model.nx(), model.nu(), model.ny(), model.nv());
        let (l, m) = (settings.horizon, settings.control_horizon);
        if settings.weights.is_none() {
            settings.weights = Some(Weights {
                q: DMatrix::identity(ny, ny),
                r: DMatrix::identity(nu, nu),
                s: None,
                q_terminal: None,
                scale_held_control: false,
            });
        }
        let weights = settings.weights.clone().unwrap_or_else(|| unreachable!());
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
        let form = Formulation::new(g, gu, ux, &weights, l, m)?;
        let plain = form.is_plain();
        let mut prediction = prediction;
        prediction.psi = psi_pred;
        let gains = unconstrained_gains(&form)?;
        let _ = nv;
        let qp = match &settings.constraints {
            Some(c) => Some(QpStage::new(&form, c, l, m, settings.applied)?),
            None => None,
        };
        Ok(LinearMpc {
            x: DVector::zeros(nx),
            yref: DVector::zeros(l * ny),
            v: DVector::zeros(l * model.nv()),
            free: DVector::zeros(l * ny),
            e: DVector::zeros(l * ny),
            z: DVector::zeros(form.nz()),
            warm: DVector::zeros(form.nz()),
            qp,
            u_full: DVector::zeros(m * nu),
            y_pred: DVector::zeros(l * ny),
            u_prev: DVector::zeros(nu),
            model,
            settings,
            prediction,
            form,
            gains,
            plain,
        })
    }

    /// The prediction matrices (Psi is the closed-loop one when pre-stabilised).
    pub fn prediction(&self) -> &Prediction {
        &self.prediction
    }

    /// The cost in least-squares form.
    pub fn formulation(&self) -> &Formulation {
        &self.form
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
    /// map from `E` to `U` at `x = 0`, `u(k-1) = 0`.
    pub fn gain(&self) -> DMatrix<f64> {
        &self.form.gu * &self.gains.ke
    }

    /// `K0`: the first `nu` rows of [`LinearMpc::gain`] (3.63), so that
    /// `u(k) = K0 E(k)`.
    pub fn k0(&self) -> DMatrix<f64> {
        let nu = self.model.nu();
        self.gain().rows(0, nu).into_owned()
    }

    /// The equivalent state feedback `K` with `u(k) = -K x(k)` for `Yref = 0`,
    /// no disturbance and `u(k-1) = 0`; equals `K0 Psi` for plain MPC (3.64).
    pub fn state_feedback(&self) -> DMatrix<f64> {
        let nu = self.model.nu();
        // U = Ux x + Gu z, z = Ke (-Psi x) + Kx x.
        let zx = -(&self.gains.ke * &self.prediction.psi) + &self.gains.kx;
        let ux = &self.form.ux + &self.form.gu * zx;
        -ux.rows(0, nu).into_owned()
    }

    /// The QP of the last control step (`None` for the unconstrained
    /// controller): `H` and `A` (fixed), and the step's `f` and bounds.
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

    /// Sets the previous control `u(k-1)` used by the move penalty.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `u` does not have `nu` entries.
    pub fn set_previous_control(&mut self, u: &[f64]) -> Result<()> {
        check::len("previous control u(k-1)", u, self.model.nu())?;
        self.u_prev.copy_from_slice(u);
        Ok(())
    }

    /// Loads `x`, the reference and the disturbance into the workspace and forms
    /// the free response `Psi x + Phi V` and the tracking error `E` (3.20).
    fn load(&mut self, x: &[f64], reference: &[f64], disturbance: &[f64]) -> Result<()> {
        let (nx, ny, nv) = (self.model.nx(), self.model.ny(), self.model.nv());
        let l = self.settings.horizon;
        check::len("state x", x, nx)?;
        check::finite("state x", x)?;
        if reference.len() == ny {
            for i in 0..l {
                self.yref.rows_mut(i * ny, ny).copy_from_slice(reference);
            }
        } else if reference.len() == l * ny {
            self.yref.copy_from_slice(reference);
        } else {
            return Err(MpcError::dim(
                "reference",
                format!("{ny} (held) or {} (l·ny)", l * ny),
                reference.len(),
            ));
        }
        check::finite("reference", reference)?;
        self.x.copy_from_slice(x);
        self.free.gemv(1.0, &self.prediction.psi, &self.x, 0.0);
        if nv > 0 {
            if disturbance.len() == l * nv {
                check::finite("disturbance preview", disturbance)?;
                self.v.copy_from_slice(disturbance);
                self.free.gemv(1.0, &self.prediction.phi, &self.v, 1.0);
            } else if !disturbance.is_empty() {
                return Err(MpcError::dim(
                    "disturbance preview",
                    format!("0 or {} (l·nv)", l * nv),
                    disturbance.len(),
                ));
            }
        }
        self.e.copy_from(&self.yref);
        self.e -= &self.free;
        Ok(())
    }

    /// Expands `z` into `U` and the predicted outputs `Y = free + G z`.
    fn expand(&mut self) {
        if self.plain {
            self.u_full.copy_from(&self.z);
        } else {
            self.u_full.gemv(1.0, &self.form.gu, &self.z, 0.0);
            self.u_full.gemv(1.0, &self.form.ux, &self.x, 1.0);
        }
        self.y_pred.copy_from(&self.free);
        self.y_pred.gemv(1.0, &self.form.g, &self.z, 1.0);
    }
}

impl Controller for LinearMpc {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn ny(&self) -> usize {
        self.model.ny()
    }
    fn horizon(&self) -> usize {
        self.settings.horizon
    }
    fn dt(&self) -> f64 {
        self.model.dt.unwrap_or(f64::NAN)
    }
    fn applied(&self) -> usize {
        self.settings.applied
    }

    fn control(
        &mut self,
        _t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<ControlOutput<'_>> {
        let start = Instant::now();
        self.load(x, reference, disturbance)?;
        let nu = self.model.nu();
        let mut stats = SolveStats::default();
        if let Some(qp) = &mut self.qp {
            // Warm start: the previous plan shifted by the applied controls,
            // the last value held (3.43); coefficients of a basis are reused as they are.
            let n = self.z.len();
            let shift = if self.plain {
                self.settings.applied * nu
            } else {
                0
            };
            for i in 0..n {
                let j = if i + shift < n {
                    i + shift
                } else {
                    n - nu + i % nu
                };
                self.warm[i] = self.z[j];
            }
            let out = qp.solve(
                &self.e,
                &self.x,
                &self.u_prev,
                &self.free,
                &self.form,
                self.warm.as_slice(),
                &mut self.z,
            )?;
            stats.status = out.status;
            stats.iterations = out.iterations;
            stats.relaxed = out.relaxed;
            stats.max_relaxation = out.max_relaxation;
        } else {
            self.z.gemv(1.0, &self.gains.ke, &self.e, 0.0);
            if !self.plain {
                self.z.gemv(1.0, &self.gains.kx, &self.x, 1.0);
            }
            if self
                .settings
                .weights
                .as_ref()
                .is_some_and(|w| w.s.is_some())
            {
                self.z.gemv(1.0, &self.gains.ku, &self.u_prev, 1.0);
            }
        }
        self.expand();
        let n_apply = self.settings.applied * nu;
        self.u_prev.copy_from(&self.u_full.rows(n_apply - nu, nu));
        stats.solve_time = start.elapsed().as_secs_f64();
        Ok(ControlOutput {
            u: &self.u_full.as_slice()[..n_apply],
            plan: self.u_full.as_slice(),
            predicted: self.y_pred.as_slice(),
            stats,
        })
    }

    fn reset(&mut self) {
        self.u_prev.fill(0.0);
        self.z.fill(0.0);
    }

    fn last_qp(&self) -> Option<QpView<'_>> {
        LinearMpc::last_qp(self)
    }
}

/// The decision-variable maps of [`Formulation`] plus the free-response `Psi`.
struct Parametrisation {
    g: DMatrix<f64>,
    gu: DMatrix<f64>,
    ux: DMatrix<f64>,
    psi: DMatrix<f64>,
}

fn unconstrained_gains(form: &Formulation) -> Result<Gains> {
    let p = pinv(&form.m)?;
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
    let kbar = super::cost::block_diag(k, m, None);
    let lam_m = super::condense::hold_matrix(nu, m, m);
    let gu = &lam_m - &kbar * &theta_x * &lam_m;
    let ux = -(&kbar * &psi_x);
    Ok(Parametrisation { g, gu, ux, psi })
}
