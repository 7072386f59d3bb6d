//! Trajectories (7.18-7.26): the nominal prediction and the perturbed ones
//! that give the sensitivity columns, each in its own preallocated lane so
//! that they can run in parallel without allocating.

use super::model::{DisturbancePreview, PredictionModel};
use super::settings::Sensitivity;
use crate::error::{MpcError, Result};
use crate::integrate::IntegratorKind;
use nalgebra::DMatrix;
use rayon::prelude::*;

/// The fixed data of one linearisation, shared by all lanes.
pub(crate) struct Shared<'a, M: PredictionModel, P: DisturbancePreview> {
    pub model: &'a M,
    pub preview: &'a P,
    /// Time of `x0`.
    pub t0: f64,
    pub dt: f64,
    pub substeps: usize,
    pub horizon: usize,
    pub control_horizon: usize,
    pub x0: &'a [f64],
    /// Nominal control history (m·nu).
    pub ubar: &'a [f64],
    /// Time-indexed disturbance preview (l·nv), or empty to use `preview`.
    pub v_fixed: &'a [f64],
}

/// The workspace of one trajectory.
pub(crate) struct Lane<S> {
    stepper: S,
    x: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    /// The second trajectory of a central difference (l·ny).
    y_minus: Vec<f64>,
}

impl<S> Lane<S> {
    /// A lane for `model`, with a second output buffer when `central`.
    pub(crate) fn new<M: PredictionModel<Stepper = S>>(
        model: &M,
        kind: IntegratorKind,
        horizon: usize,
        central: bool,
    ) -> Self {
        Lane {
            stepper: model.stepper(kind),
            x: vec![0.0; model.nx()],
            u: vec![0.0; model.nu()],
            v: vec![0.0; model.nv()],
            y_minus: vec![0.0; if central { horizon * model.ny() } else { 0 }],
        }
    }
}

/// Propagates `x0` over the horizon with `u(i) = ubar(i) + eps·dir(i)`
/// (`dir` m·nu, or none) and writes `y(k), ..., y(k+l-1)` into `y` (l·ny).
/// After step m-1 the last control is held (7.21).
pub(crate) fn propagate<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    lane: &mut Lane<M::Stepper>,
    dir: Option<(&[f64], f64)>,
    y: &mut [f64],
) -> Result<()> {
    let model = sh.model;
    let (nu, nv, ny) = (model.nu(), model.nv(), model.ny());
    let h = sh.dt / sh.substeps as f64;
    model.restart(&mut lane.stepper);
    lane.x.copy_from_slice(sh.x0);
    for i in 0..sh.horizon {
        let t = sh.t0 + i as f64 * sh.dt;
        let j = i.min(sh.control_horizon - 1) * nu;
        lane.u.copy_from_slice(&sh.ubar[j..j + nu]);
        if let Some((d, eps)) = dir {
            for (u, d) in lane.u.iter_mut().zip(&d[j..j + nu]) {
                *u += eps * d;
            }
        }
        if sh.v_fixed.is_empty() {
            sh.preview.disturbance(t, &lane.x, &mut lane.v);
        } else {
            lane.v.copy_from_slice(&sh.v_fixed[i * nv..(i + 1) * nv]);
        }
        model.output(t, &lane.x, &lane.u, &lane.v, &mut y[i * ny..(i + 1) * ny]);
        if i + 1 < sh.horizon {
            for s in 0..sh.substeps {
                let ts = t + s as f64 * h;
                model.advance(&mut lane.stepper, ts, h, &mut lane.x, &lane.u, &lane.v)?;
            }
        }
    }
    Ok(())
}

/// One sensitivity column: `theta_col = dY/d(coefficient h)` along `dir`.
fn column<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    lane: &mut Lane<M::Stepper>,
    dir: &[f64],
    eps: f64,
    how: Sensitivity,
    ybar: &[f64],
    col: &mut [f64],
) -> Result<()> {
    propagate(sh, lane, Some((dir, eps)), col)?;
    match how {
        Sensitivity::Forward => {
            for (c, yb) in col.iter_mut().zip(ybar) {
                *c = (*c - yb) / eps;
            }
        }
        Sensitivity::Central => {
            let mut ym = std::mem::take(&mut lane.y_minus);
            let r = propagate(sh, lane, Some((dir, -eps)), &mut ym);
            for (c, m) in col.iter_mut().zip(&ym) {
                *c = (*c - m) / (2.0 * eps);
            }
            lane.y_minus = ym;
            r?;
        }
    }
    Ok(())
}

/// Fills the sensitivity matrix `theta` (l·ny x n) column by column along the
/// columns of `dirs` (m·nu x n), on the rayon pool when `parallel`.
/// `lanes` has one lane per column. Does not allocate (the parallel path
/// allocates nothing of its own; rayon's scheduler may).
#[allow(clippy::too_many_arguments)]
pub(crate) fn sensitivities<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    lanes: &mut [Lane<M::Stepper>],
    dirs: &DMatrix<f64>,
    eps: f64,
    how: Sensitivity,
    ybar: &[f64],
    theta: &mut DMatrix<f64>,
    parallel: bool,
) -> Result<()> {
    let rows = theta.nrows();
    let dlen = dirs.nrows();
    let d = dirs.as_slice();
    if rows == 0 {
        return Ok(());
    }
    if parallel {
        theta
            .as_mut_slice()
            .par_chunks_mut(rows)
            .zip(lanes.par_iter_mut())
            .enumerate()
            .try_for_each(|(h, (col, lane))| {
                column(sh, lane, &d[h * dlen..(h + 1) * dlen], eps, how, ybar, col)
            })
    } else {
        let cols = theta.as_mut_slice().chunks_mut(rows);
        for (h, (col, lane)) in cols.zip(lanes.iter_mut()).enumerate() {
            column(sh, lane, &d[h * dlen..(h + 1) * dlen], eps, how, ybar, col)?;
        }
        Ok(())
    }
}

/// The first non-finite entry of `v`, as an error naming `what`.
pub(crate) fn finite(what: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(MpcError::NonFinite {
            what: what.into(),
            index: format!("[{i}]"),
        }),
    }
}
