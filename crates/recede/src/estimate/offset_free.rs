//! Offset-free MPC: an estimator with a disturbance model in the loop of
//! any [`Controller`], the disturbance estimate entering the controller's
//! prediction.

use super::disturbance::{AugmentedModel, DisturbanceModel};
use super::noise::Noise;
use super::{Estimator, EstimatorForm, KalmanFilter};
use crate::check;
use crate::controller::{ControlOutput, Controller};
use crate::error::{MpcError, Result};
use crate::linear::{LinearMpc, LinearMpcSettings};
use crate::model::LinearModel;
use nalgebra::DMatrix;

impl AugmentedModel {
    /// The plant model for the controller's prediction: the plant with the
    /// estimated disturbances appended to its measured disturbance inputs,
    /// `Bv' = [Bv, Bd]`, `Dv' = [Dv, Cd]` (nv' = nv + nd). An input
    /// disturbance thus enters the prediction through `B`, an output
    /// disturbance shifts the predicted outputs. [`OffsetFree`] passes
    /// `[v(k+i); d(k|k)]` as the disturbance preview of every step `i`.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if the matrices do not fit (an invariant of
    /// [`super::DisturbanceModel::augment`]).
    pub fn controller_model(&self) -> Result<LinearModel> {
        let (nx, nd) = (self.nx, self.nd());
        let m = &self.model;
        let (ny, nv) = (m.ny(), m.nv());
        let a = m.a.view((0, 0), (nx, nx)).into_owned();
        let b = m.b.rows(0, nx).into_owned();
        let mut bv = DMatrix::zeros(nx, nv + nd);
        bv.view_mut((0, 0), (nx, nv)).copy_from(&m.bd.rows(0, nx));
        bv.view_mut((0, nv), (nx, nd)).copy_from(&self.state_map);
        let c = m.c.columns(0, nx).into_owned();
        let mut dv = DMatrix::zeros(ny, nv + nd);
        dv.view_mut((0, 0), (ny, nv)).copy_from(&m.dd);
        dv.view_mut((0, nv), (ny, nd)).copy_from(&self.output_map);
        LinearModel::new(a, b, bv, c, m.d.clone(), dv, m.dt)
    }
}

/// A controller with an estimator in the loop: takes the **measurement**
/// `y(k)` (not the state) and makes tracking offset-free against constant
/// disturbances and model mismatch.
///
/// Each [`Controller::control`] call, in the filter form (default):
///
/// 1. `update(y(k))` of the estimator on the augmented state `[x; d]`;
/// 2. the inner controller computes the control from the plant part
///    `x(k|k)` with the disturbance estimate `d(k|k)` appended to the
///    measured disturbance preview and held over the horizon (the inner
///    controller must predict with [`AugmentedModel::controller_model`], or
///    any model whose last `nd` disturbance inputs are `d`);
/// 3. `predict` with each of the `applied()` controls it returns.
///
/// In the predictor form the controller uses `x(k|k-1)` and the update with
/// `y(k)` follows the control ([`EstimatorForm`]).
///
/// The steady state is offset-free when the inner controller's own steady
/// state tracks exactly for a known constant disturbance: a cost with a
/// move penalty but no absolute input weight (`R = 0`, `S > 0`, the MPC
/// Toolbox default), and a reference that is reachable. An input weight
/// `R > 0` trades tracking against `|u|` and leaves the offset that trade
/// costs, with or without an estimator.
///
/// [`Controller::nx`] of this wrapper is the number of measurements it
/// expects (`y`, the estimator's `ny`).
#[derive(Debug)]
pub struct OffsetFree<C: Controller, E: Estimator = KalmanFilter> {
    controller: C,
    estimator: E,
    form: EstimatorForm,
    /// Plant states (the first `nx` of the estimate) and disturbances.
    nx: usize,
    nd: usize,
    /// Measured disturbances of the controller's model (before the `nd`).
    nv: usize,
    x0: Vec<f64>,
    // Workspace (allocated once).
    /// The estimate `[x; d]` the last control step used.
    used: Vec<f64>,
    preview: Vec<f64>,
    u_last: Vec<f64>,
}

impl<C: Controller, E: Estimator> OffsetFree<C, E> {
    /// Combines `controller` (on `nx` plant states, predicting with `nv`
    /// measured disturbances followed by the `nd` estimated ones) with
    /// `estimator` (on `[x; d]`, `nx + nd` states). The estimator's current
    /// state is the initial estimate (restored by [`Controller::reset`]).
    ///
    /// ```
    /// use nalgebra::{dmatrix, DMatrix};
    /// use recede::estimate::{DisturbanceModel, EstimatorForm, KalmanFilter, Noise, OffsetFree};
    /// use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
    /// use recede::{Controller, LinearModel};
    /// let plant = LinearModel::discrete(dmatrix![0.9], dmatrix![0.1], dmatrix![1.0],
    ///     dmatrix![0.0], 0.1).unwrap();
    /// let aug = DisturbanceModel::Input.augment(&plant).unwrap();
    /// let noise = aug.noise(&Noise::diagonal(&[1e-4], &[1e-4]), &dmatrix![1e-2]).unwrap();
    /// let kf = KalmanFilter::new(aug.model.clone(), &noise).unwrap();
    /// let weights = Weights::diagonal(&[1.0], &[0.0]).with_move_penalty(&[0.1]);
    /// let mpc = LinearMpc::new(aug.controller_model().unwrap(), LinearMpcSettings::new(10, weights))
    ///     .unwrap();
    /// let mut of = OffsetFree::new(mpc, kf, aug.nd(), 0, EstimatorForm::Filter).unwrap();
    /// // The plant has an unknown input offset of 0.3.
    /// let mut x = 0.0;
    /// for k in 0..300 {
    ///     let u = of.control(0.1 * k as f64, &[x], &[1.0], &[]).unwrap().u[0];
    ///     x = 0.9 * x + 0.1 * (u + 0.3);
    /// }
    /// assert!((x - 1.0).abs() < 1e-9);
    /// assert!((of.disturbance_estimate()[0] - 0.3).abs() < 1e-9);
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if the estimator's states, inputs or measured
    /// disturbances do not match `controller.nx() + nd`, `controller.nu()`
    /// and `nv`; [`MpcError::Setting`] if the sample times differ (relative
    /// 1e-9).
    pub fn new(
        controller: C,
        estimator: E,
        nd: usize,
        nv: usize,
        form: EstimatorForm,
    ) -> Result<Self> {
        let (nx, nu, l) = (controller.nx(), controller.nu(), controller.horizon());
        if estimator.nx() != nx + nd {
            return Err(MpcError::dim(
                "estimator states (controller nx + nd)",
                nx + nd,
                estimator.nx(),
            ));
        }
        if estimator.nu() != nu {
            return Err(MpcError::dim(
                "estimator inputs (controller nu)",
                nu,
                estimator.nu(),
            ));
        }
        if estimator.nv() != nv {
            return Err(MpcError::dim(
                "estimator measured disturbances (nv)",
                nv,
                estimator.nv(),
            ));
        }
        let (ts, te) = (controller.dt(), estimator.dt());
        let same = (ts - te).abs() <= 1e-9 * ts.abs().max(te.abs());
        if !same {
            return Err(MpcError::setting(
                "dt",
                format!("controller sample time {ts} s differs from the estimator's {te} s"),
            ));
        }
        Ok(OffsetFree {
            x0: estimator.state().to_vec(),
            used: estimator.state().to_vec(),
            preview: vec![0.0; l * (nv + nd)],
            u_last: vec![0.0; nu],
            controller,
            estimator,
            form,
            nx,
            nd,
            nv,
        })
    }

    /// The inner controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// The estimator.
    pub fn estimator(&self) -> &E {
        &self.estimator
    }

    /// The present plant-state estimate (after a control step, the
    /// prediction `x(k+N|k)` for the next call).
    pub fn state_estimate(&self) -> &[f64] {
        &self.estimator.state()[..self.nx]
    }

    /// The present disturbance estimate `d` (nd).
    pub fn disturbance_estimate(&self) -> &[f64] {
        &self.estimator.state()[self.nx..]
    }

    /// The estimate `[x; d]` (`nx + nd`) the last [`Controller::control`]
    /// call controlled from: `[x(k|k); d(k|k)]` in the filter form,
    /// `[x(k|k-1); d(k|k-1)]` in the predictor form (before any call: the
    /// initial estimate). [`OffsetFree::state_estimate`] is the estimate
    /// after the call's time updates.
    pub fn used_estimate(&self) -> &[f64] {
        &self.used
    }

    /// Checks the measured preview (`l·nv`, `nv` held, or empty for zero)
    /// and fills the controller's preview `[v(k+i); d]` for every step `i`.
    fn fill_preview(&mut self, disturbance: &[f64]) -> Result<()> {
        let (nv, nd, nx) = (self.nv, self.nd, self.nx);
        let l = self.controller.horizon();
        let held = disturbance.len() == nv;
        if !(disturbance.is_empty() || held || disturbance.len() == l * nv) {
            return Err(MpcError::dim(
                "measured disturbance preview",
                format!("0, {nv} (held) or {} (l·nv)", l * nv),
                disturbance.len(),
            ));
        }
        check::finite("measured disturbance preview", disturbance)?;
        let w = nv + nd;
        let d = &self.estimator.state()[nx..nx + nd];
        for i in 0..l {
            let row = &mut self.preview[i * w..(i + 1) * w];
            if disturbance.is_empty() {
                row[..nv].fill(0.0);
            } else if held {
                row[..nv].copy_from_slice(disturbance);
            } else {
                row[..nv].copy_from_slice(&disturbance[i * nv..(i + 1) * nv]);
            }
            row[nv..].copy_from_slice(d);
        }
        Ok(())
    }
}

impl OffsetFree<LinearMpc, KalmanFilter> {
    /// The usual combination in one call: `plant` augmented with
    /// `disturbance`, a steady-state [`KalmanFilter`] with the plant noise
    /// and the disturbance increments' covariance `qd`, and a [`LinearMpc`]
    /// with `settings` on [`AugmentedModel::controller_model`].
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::estimate::{DisturbanceModel, EstimatorForm, Noise, OffsetFree};
    /// use recede::linear::{LinearMpcSettings, Weights};
    /// use recede::LinearModel;
    /// let plant = LinearModel::discrete(dmatrix![0.9], dmatrix![0.1], dmatrix![1.0],
    ///     dmatrix![0.0], 0.1).unwrap();
    /// let weights = Weights::diagonal(&[1.0], &[0.0]).with_move_penalty(&[0.1]);
    /// let of = OffsetFree::linear(&plant, &DisturbanceModel::Output,
    ///     &Noise::diagonal(&[1e-4], &[1e-4]), &dmatrix![1e-2],
    ///     LinearMpcSettings::new(10, weights), EstimatorForm::Filter).unwrap();
    /// assert_eq!(of.disturbance_estimate().len(), 1);
    /// ```
    ///
    /// # Errors
    /// The errors of [`DisturbanceModel::augment`] (e.g.
    /// [`MpcError::NotDetectable`]), [`AugmentedModel::noise`],
    /// [`KalmanFilter::new`], [`LinearMpc::new`] and [`OffsetFree::new`].
    pub fn linear(
        plant: &LinearModel,
        disturbance: &DisturbanceModel,
        noise: &Noise,
        qd: &DMatrix<f64>,
        settings: LinearMpcSettings,
        form: EstimatorForm,
    ) -> Result<Self> {
        let aug = disturbance.augment(plant)?;
        let kf = KalmanFilter::new(aug.model.clone(), &aug.noise(noise, qd)?)?;
        let mpc = LinearMpc::new(aug.controller_model()?, settings)?;
        OffsetFree::new(mpc, kf, aug.nd(), plant.nv(), form)
    }
}

impl<C: Controller, E: Estimator> Controller for OffsetFree<C, E> {
    /// The number of measurements `y` expected in place of the state.
    fn nx(&self) -> usize {
        self.estimator.ny()
    }
    fn nu(&self) -> usize {
        self.controller.nu()
    }
    fn ny(&self) -> usize {
        self.controller.ny()
    }
    fn horizon(&self) -> usize {
        self.controller.horizon()
    }
    fn dt(&self) -> f64 {
        self.controller.dt()
    }
    fn applied(&self) -> usize {
        self.controller.applied()
    }

    /// `x` is the measurement `y(k)`; `disturbance` the measured disturbance
    /// preview of the plant (`l·nv`, `nv` held, or empty), without `d`.
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> Result<ControlOutput<'_>> {
        let y = x;
        check::len("measurement y", y, self.estimator.ny())?;
        let (nu, nv, w) = (self.controller.nu(), self.nv, self.nv + self.nd);
        let last = self.controller.horizon().saturating_sub(1);
        // The preview holds v(k+i) (checked here) and the previous d; in the
        // filter form it is refilled after the update, with d(k|k).
        self.fill_preview(disturbance)?;
        if self.form == EstimatorForm::Filter {
            self.estimator
                .update(y, &self.u_last, &self.preview[..nv])?;
            self.fill_preview(disturbance)?;
        }
        self.used.copy_from_slice(self.estimator.state());
        let out = self.controller.control(
            t,
            &self.estimator.state()[..self.nx],
            reference,
            &self.preview,
        )?;
        if self.form == EstimatorForm::Predictor {
            self.estimator
                .update(y, &out.u[..nu], &self.preview[..nv])?;
        }
        // One time update per applied control (the next call measures after
        // all of them), with v(k+i).
        let n = out.u.len().checked_div(nu).unwrap_or(0);
        for i in 0..n {
            // v beyond the horizon (a controller applying more than l
            // controls) holds the last previewed value.
            let j = i.min(last);
            let v = &self.preview[j * w..j * w + nv];
            self.estimator.predict(&out.u[i * nu..(i + 1) * nu], v)?;
        }
        if n > 0 {
            self.u_last.copy_from_slice(&out.u[(n - 1) * nu..n * nu]);
        }
        Ok(out)
    }

    fn reset(&mut self) {
        self.controller.reset();
        self.u_last.fill(0.0);
        // Invariant: x0 came from this estimator's state (right length, finite).
        let _ = self.estimator.set_state(&self.x0);
        self.used.copy_from_slice(&self.x0);
    }
}
