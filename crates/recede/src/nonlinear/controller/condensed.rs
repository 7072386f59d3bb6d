//! The condensed QP path of [`NonlinearMpc`]: one perturbed trajectory per
//! unknown gives the sensitivity matrix `Theta`, then the least-squares
//! problem or the dense QP in the coefficients (7.51 / 7.55).

use super::*;
use crate::linear::constraints::QpOutcome;
use crate::nonlinear::predict::{finite, sensitivities_from, Shared};
use crate::nonlinear::settings::Sensitivity;
use crate::qp::QpStatus;

/// The workspace of the condensed path.
pub(crate) struct Condensed<S> {
    /// Perturbation directions: the basis matrix, or `I` for pulses (m·nu x n).
    pub(crate) dirs: DMatrix<f64>,
    pub(crate) pulses: bool,
    pub(crate) form: Formulation,
    /// Square roots of the stage weights `Q` and of the last stage's.
    sq: StageRoots,
    pub(crate) qp: Option<QpStage>,
    lsq: LeastSquares,
    lanes: Vec<Lane<S>>,
    has_move_penalty: bool,
    b: DVector<f64>,
    zero: Vec<f64>,
    /// `M c` (rows) and `B c` (n), for the predicted decrease and the
    /// residual; `F c` (rows) for the curvature model `B = F'F`.
    mz: DVector<f64>,
    mtmz: DVector<f64>,
    fz: DVector<f64>,
    /// The quasi-Newton curvature model of the Gauss-Newton loop
    /// ([`Hessian::Bfgs`] with `max_iterations > 1`).
    pub(crate) curv: Option<Curvature>,
    /// The perturbation of each direction.
    pub(crate) eps: Vec<f64>,
}

impl<S> Condensed<S> {
    pub(crate) fn new<M: PredictionModel<Stepper = S>>(
        model: &M,
        settings: &NonlinearMpcSettings,
        weights: &crate::linear::Weights,
        u_scale: &[f64],
    ) -> Result<Self> {
        let (nu, ny) = (model.nu(), model.ny());
        let (l, m) = (settings.horizon, settings.control_horizon);
        let dirs = match &settings.basis {
            Some(spec) => Basis::new(spec, m, nu)?.matrix().clone(),
            None => DMatrix::identity(m * nu, m * nu),
        };
        let pulses = crate::linalg::is_identity(&dirs);
        let nz = dirs.ncols();
        // G is a placeholder of ones until the first linearisation, so that
        // the QP keeps every bounded output row (see QpStage::update_matrices).
        let form = Formulation::new(
            DMatrix::from_element(l * ny, nz, 1.0),
            dirs.clone(),
            DMatrix::identity(m * nu, m * nu),
            weights,
            l,
            m,
        )?;
        let qp = match &settings.constraints {
            Some(c) => Some(QpStage::new(&form, c, l, m, settings.applied)?),
            None => None,
        };
        let sq = sqrt_psd(&weights.q)?;
        let sq_last = match &weights.q_terminal {
            Some(qt) => sqrt_psd(qt)?,
            None => sq.clone(),
        };
        let central = settings.sensitivity == Sensitivity::Central;
        let lanes = (0..nz)
            .map(|_| Lane::new(model, settings.integrator, l, central))
            .collect();
        let rows = form.m.nrows();
        let eps = (0..nz)
            .map(|h| match settings.perturbation_units {
                PerturbationUnits::Absolute => settings.perturbation,
                PerturbationUnits::InputScale => {
                    let s = (0..m * nu)
                        .filter(|&r| dirs[(r, h)] != 0.0)
                        .fold(0.0f64, |a, r| a.max(u_scale[r % nu]));
                    settings.perturbation * if s > 0.0 { s } else { 1.0 }
                }
            })
            .collect();
        Ok(Condensed {
            eps,
            mz: DVector::zeros(rows),
            mtmz: DVector::zeros(nz),
            fz: DVector::zeros(rows),
            // The factor F = [L'; 0] needs rows >= nz (always so: M has a
            // row per control, and nz <= m nu).
            curv: (settings.iterations.max_iterations > 1
                && settings.iterations.hessian == Hessian::Bfgs
                && rows >= nz)
                .then(|| Curvature::new(rows, nz)),
            pulses,
            sq: StageRoots::new(&sq, &sq_last, l),
            lsq: LeastSquares::new(rows, nz),
            lanes,
            has_move_penalty: weights.s.is_some(),
            b: DVector::zeros(rows),
            zero: vec![0.0; nz],
            dirs,
            form,
            qp,
        })
    }

    /// The least-squares right-hand side `b` of the tracking error `e`
    /// (l·ny, wrapped) and the plan `ubar`; returns the cost `||b||^2`.
    pub(crate) fn cost(
        &mut self,
        e: &DVector<f64>,
        ubar: &DVector<f64>,
        u_prev: &DVector<f64>,
    ) -> f64 {
        // b = be E + bx Ubar + bu u(k-1) with be = [blockdiag(Sq); 0] and
        // bx, bu zero in the output rows: the output rows are Sq E block
        // by block, the rest two small products.
        let lny = e.len();
        self.sq
            .apply(e.as_slice(), &mut self.b.as_mut_slice()[..lny]);
        let f = &self.form;
        let rest = f.bx.nrows() - lny;
        let mut tail = self.b.rows_mut(lny, rest);
        tail.gemv(1.0, &f.bx.rows(lny, rest), ubar, 0.0);
        if self.has_move_penalty {
            tail.gemv(1.0, &f.bu.rows(lny, rest), u_prev, 1.0);
        }
        self.b.norm_squared()
    }

    /// The perturbed trajectories (7.23-7.26, 7.29-7.31) into `G`, then
    /// `M = [Sq G; ...]` and, for the QP, `H = M'M` or the quasi-Newton
    /// model `B` (after the `first` linearisation of a step, see
    /// [`Curvature`]).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn linearise<M: PredictionModel<Stepper = S>, P: DisturbancePreview>(
        &mut self,
        sh: &Shared<'_, M, P>,
        nominal: &Lane<S>,
        how: Sensitivity,
        ybar: &[f64],
        parallel: bool,
        first: bool,
    ) -> Result<()>
    where
        S: Send,
    {
        // Perturbed trajectories restart from the nominal's recording at
        // their first changed sample (bit for bit the full trajectories).
        sensitivities_from(
            sh,
            Some(nominal),
            &mut self.lanes,
            &self.dirs,
            &self.eps,
            how,
            ybar,
            &mut self.form.g,
            parallel,
        )?;
        finite(
            "sensitivity matrix (perturbed trajectories)",
            self.form.g.as_slice(),
        )?;
        let lny = ybar.len();
        let nz = self.form.g.ncols();
        let Formulation { g, m, h, .. } = &mut self.form;
        // M = [Sq G; (constant rows)]: the output rows, column by column
        // (both column-major; M has `rows >= l ny` rows).
        let rows = m.nrows();
        for (gc, mc) in g
            .as_slice()
            .chunks_exact(lny.max(1))
            .zip(m.as_mut_slice().chunks_exact_mut(rows))
            .take(nz)
        {
            self.sq.apply(gc, &mut mc[..lny]);
        }
        if self.qp.is_some() || self.curv.is_some() {
            h.gemm_tr(1.0, m, m, 0.0);
        }
        if let Some(c) = &mut self.curv {
            if first {
                c.begin(m, &self.b);
            } else {
                c.update(m, &self.b, h);
            }
        }
        if let Some(qp) = &mut self.qp {
            match &self.curv {
                Some(c) if c.active() => qp.update_matrices_factored(&self.form, c.factor())?,
                _ => qp.update_matrices(&self.form)?,
            }
        }
        Ok(())
    }

    /// Solves for the coefficients `z` of the perturbation (7.51 / 7.55,
    /// B.28 / B.29, B.32 / B.38) and expands `dU = Phi_b z`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn solve(
        &mut self,
        e: &DVector<f64>,
        ubar: &DVector<f64>,
        u_prev: &DVector<f64>,
        ybar: &DVector<f64>,
        z: &mut DVector<f64>,
        du: &mut DVector<f64>,
    ) -> Result<QpOutcome> {
        let out = match &mut self.qp {
            Some(qp) => qp.solve(e, ubar, u_prev, ybar, &self.form, &self.zero, z)?,
            None => {
                match &self.curv {
                    Some(c) if c.active() => c.newton_step(z),
                    _ => self.lsq.solve(&self.form.m, &self.b, z)?,
                }
                QpOutcome {
                    status: QpStatus::Solved,
                    iterations: 0,
                    relaxed: 0,
                    max_relaxation: 0.0,
                }
            }
        };
        if self.pulses {
            du.copy_from(z);
        } else {
            du.gemv(1.0, &self.dirs, z, 0.0);
        }
        Ok(out)
    }

    /// `M c`, `B c` (`B = M'M`, or `F'F` for the quasi-Newton model);
    /// returns the first-order residual `max |B c|` (at the subproblem's
    /// solution `B c = M'b - A'lambda`, minus half the gradient of the
    /// Lagrangian at `c = 0`, whatever the model `B`).
    pub(crate) fn residual(&mut self, z: &DVector<f64>) -> f64 {
        self.mz.gemv(1.0, &self.form.m, z, 0.0);
        match &self.curv {
            Some(c) if c.active() => {
                self.fz.gemv(1.0, c.factor(), z, 0.0);
                self.mtmz.gemv_tr(1.0, c.factor(), &self.fz, 0.0);
            }
            _ => self.mtmz.gemv_tr(1.0, &self.form.m, &self.mz, 0.0),
        }
        self.mtmz.amax()
    }

    /// The change of the cost the subproblem predicts for the step `c`:
    /// `|M c - b|^2 - |b|^2`, or `c'Bc - 2 b'M c` with the quasi-Newton model
    /// (after [`Condensed::residual`]).
    pub(crate) fn predicted_change(&self, cost: f64) -> f64 {
        match &self.curv {
            Some(c) if c.active() => self.fz.norm_squared() - 2.0 * self.b.dot(&self.mz),
            // |M dz - b|^2 without a temporary vector (the step allocates nothing).
            _ => {
                self.mz
                    .iter()
                    .zip(self.b.iter())
                    .map(|(a, b)| (a - b) * (a - b))
                    .sum::<f64>()
                    - cost
            }
        }
    }

    /// The linearised prediction `y = yb + G z`.
    pub(crate) fn predict(&self, yb: &DVector<f64>, z: &DVector<f64>, y: &mut DVector<f64>) {
        y.copy_from(yb);
        y.gemv(1.0, &self.form.g, z, 1.0);
    }
}
