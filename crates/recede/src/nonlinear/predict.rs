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
    pub(crate) stepper: S,
    pub(crate) x: Vec<f64>,
    pub(crate) u: Vec<f64>,
    pub(crate) v: Vec<f64>,
    /// The second trajectory of a central difference (l·ny).
    y_minus: Vec<f64>,
    /// The state (l·nx) and the integrator workspace (l) saved at the start
    /// of the samples of a recorded trajectory (the nominal, or a perturbed
    /// one before its perturbation starts), so that perturbed trajectories
    /// can restart there.
    snap_x: Vec<f64>,
    snap: Vec<S>,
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
            snap_x: vec![0.0; horizon * model.nx()],
            snap: (0..horizon).map(|_| model.stepper(kind)).collect(),
        }
    }

    /// The state at the start of sample `i` of the last recorded
    /// (nominal) trajectory (`i < horizon`).
    pub(crate) fn recorded_state(&self, i: usize) -> &[f64] {
        let nx = self.x.len();
        &self.snap_x[i * nx..(i + 1) * nx]
    }

    /// The integrator workspace at the start of sample `i` of the last
    /// recorded trajectory.
    pub(crate) fn recorded_stepper(&self, i: usize) -> &S {
        &self.snap[i]
    }

    /// Records `x` as the state at the start of sample `i`, with a restarted
    /// integrator workspace (multiple shooting: the states are iterates, not
    /// a simulation; the stagewise path has one-step integrators only, whose
    /// step depends on nothing before the sample). Does not allocate.
    pub(crate) fn record_state<M: PredictionModel<Stepper = S>>(
        &mut self,
        model: &M,
        i: usize,
        x: &[f64],
    ) {
        let nx = self.x.len();
        self.snap_x[i * nx..(i + 1) * nx].copy_from_slice(x);
        model.restart(&mut self.snap[i]);
    }
}

/// Propagates `x0` over the horizon with `u(i) = ubar(i) + eps·dir(i)`
/// (`dir` m·nu, or none) and writes `y(k), ..., y(k+l-1)` into `y` (l·ny).
/// After step m-1 the last control is held (7.21). The nominal (`dir` none)
/// saves its state at every sample.
pub(crate) fn propagate<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    lane: &mut Lane<M::Stepper>,
    dir: Option<(&[f64], f64)>,
    y: &mut [f64],
) -> Result<()> {
    sh.model.restart(&mut lane.stepper);
    lane.x.copy_from_slice(sh.x0);
    let record = if dir.is_none() { sh.horizon } else { 0 };
    run(sh, lane, dir, 0, record, y)
}

/// The trajectory from sample `start` on, from the state and integrator
/// workspace already in `lane`; writes rows `start..l` of `y` and saves the
/// state at the start of the samples before `record`.
fn run<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    lane: &mut Lane<M::Stepper>,
    dir: Option<(&[f64], f64)>,
    start: usize,
    record: usize,
    y: &mut [f64],
) -> Result<()> {
    let model = sh.model;
    let (nx, nu, nv, ny) = (model.nx(), model.nu(), model.nv(), model.ny());
    let h = sh.dt / sh.substeps as f64;
    let Lane {
        stepper,
        x,
        u,
        v,
        snap_x,
        snap,
        ..
    } = lane;
    for i in start..sh.horizon {
        if i < record {
            snap_x[i * nx..(i + 1) * nx].copy_from_slice(x);
            snap[i].clone_from(stepper);
        }
        let t = sh.t0 + i as f64 * sh.dt;
        let j = i.min(sh.control_horizon - 1) * nu;
        let ubar = &sh.ubar[j..j + nu];
        // The nominal control is used in place unless this sample is perturbed.
        let ui: &[f64] = match dir {
            Some((d, eps)) if d[j..j + nu].iter().any(|&dk| dk != 0.0) => {
                for ((uk, ub), dk) in u.iter_mut().zip(ubar).zip(&d[j..j + nu]) {
                    *uk = ub + eps * dk;
                }
                u
            }
            _ => ubar,
        };
        let vi: &[f64] = if sh.v_fixed.is_empty() {
            sh.preview.disturbance(t, x, v);
            v
        } else {
            &sh.v_fixed[i * nv..(i + 1) * nv]
        };
        let yi = &mut y[i * ny..(i + 1) * ny];
        model.output(t, x, ui, vi, yi);
        if let Some(o) = yi.iter().position(|v| !v.is_finite()) {
            return Err(non_finite(sh, dir, i, o));
        }
        if i + 1 < sh.horizon {
            for s in 0..sh.substeps {
                let ts = t + s as f64 * h;
                model.advance(stepper, ts, h, x, ui, vi)?;
            }
        }
    }
    Ok(())
}

/// The error of a trajectory whose output `o` at step `i` is not finite:
/// names the trajectory (nominal or perturbed, with its perturbation) and
/// carries the input plan it was propagated with (allocates: error path).
#[cold]
fn non_finite<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    dir: Option<(&[f64], f64)>,
    i: usize,
    o: usize,
) -> MpcError {
    let mut plan = sh.ubar.to_vec();
    let trajectory = match dir {
        None => "nominal trajectory".to_string(),
        Some((d, eps)) => {
            for (p, dk) in plan.iter_mut().zip(d) {
                *p += eps * dk;
            }
            let first = first_changed_sample(d, sh.model.nu(), sh.horizon);
            format!("perturbed trajectory (eps {eps}, first changed sample {first})")
        }
    };
    MpcError::NonFinitePrediction {
        trajectory,
        step: i,
        output: o,
        plan,
    }
}

/// The first sample whose control `dir` changes (m·nu, time-major), or
/// `horizon` if it changes none.
fn first_changed_sample(dir: &[f64], nu: usize, horizon: usize) -> usize {
    dir.iter()
        .position(|&d| d != 0.0)
        .map_or(horizon, |r| (r / nu).min(horizon))
}

/// One sensitivity column: `theta_col = dY/d(coefficient h)` along `dir`.
///
/// With a recording `nominal` lane, the perturbed trajectory starts at the
/// first sample `s` that `dir` changes, from the nominal's saved state there:
/// before `s` the perturbed and nominal trajectories are the same
/// computation, so rows before `s` are exactly zero and the rest is bit for
/// bit the column of the full propagation.
#[allow(clippy::too_many_arguments)]
fn column<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    nominal: Option<&Lane<M::Stepper>>,
    lane: &mut Lane<M::Stepper>,
    dir: &[f64],
    eps: f64,
    how: Sensitivity,
    ybar: &[f64],
    col: &mut [f64],
) -> Result<()> {
    let ny = sh.model.ny();
    let start = match nominal {
        Some(_) => first_changed_sample(dir, sh.model.nu(), sh.horizon),
        None => 0,
    };
    let rows = start.min(sh.horizon) * ny;
    col[..rows].fill(0.0);
    match how {
        Sensitivity::Forward => {
            trajectory(sh, nominal, lane, dir, eps, start, col)?;
            for (c, yb) in col[rows..].iter_mut().zip(&ybar[rows..]) {
                *c = (*c - yb) / eps;
            }
        }
        Sensitivity::Central => {
            trajectory(sh, nominal, lane, dir, eps, start, col)?;
            let mut ym = std::mem::take(&mut lane.y_minus);
            let r = trajectory(sh, nominal, lane, dir, -eps, start, &mut ym);
            for (c, m) in col[rows..].iter_mut().zip(&ym[rows..]) {
                *c = (*c - m) / (2.0 * eps);
            }
            lane.y_minus = ym;
            r?;
        }
    }
    Ok(())
}

/// The perturbed trajectory `Ubar + eps dir` from sample `start` (from the
/// nominal's saved state) or from the beginning (`start = 0`).
fn trajectory<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    nominal: Option<&Lane<M::Stepper>>,
    lane: &mut Lane<M::Stepper>,
    dir: &[f64],
    eps: f64,
    start: usize,
    y: &mut [f64],
) -> Result<()> {
    let nx = sh.model.nx();
    match nominal {
        Some(nom) if start > 0 => {
            if start >= sh.horizon {
                return Ok(());
            }
            lane.x
                .copy_from_slice(&nom.snap_x[start * nx..(start + 1) * nx]);
            lane.stepper.clone_from(&nom.snap[start]);
            run(sh, lane, Some((dir, eps)), start, 0, y)
        }
        _ => propagate(sh, lane, Some((dir, eps)), y),
    }
}

/// Fills the sensitivity matrix `theta` (l·ny x n) column by column along the
/// columns of `dirs` (m·nu x n), on the rayon pool when `parallel`, every
/// perturbed trajectory from the beginning. `lanes` has one lane per column.
/// Does not allocate (the parallel path allocates nothing of its own;
/// rayon's scheduler may). The controller restarts them instead
/// ([`sensitivities_from`]); this is the reference the tests compare with.
#[cfg(test)]
#[allow(clippy::too_many_arguments)]
pub(crate) fn sensitivities<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    lanes: &mut [Lane<M::Stepper>],
    dirs: &DMatrix<f64>,
    eps: &[f64],
    how: Sensitivity,
    ybar: &[f64],
    theta: &mut DMatrix<f64>,
    parallel: bool,
) -> Result<()> {
    sensitivities_from(sh, None, lanes, dirs, eps, how, ybar, theta, parallel)
}

/// [`sensitivities`] with the perturbed trajectories restarted from the
/// `nominal` lane's recording (which must be the last propagation of the
/// nominal `sh.ubar` from `sh.x0`) at the first sample each direction
/// changes (for unit pulses about half the integration steps), or all from
/// the beginning (`nominal` none).
///
/// `eps` holds the perturbation of each column.
#[allow(clippy::too_many_arguments)]
pub(crate) fn sensitivities_from<M: PredictionModel, P: DisturbancePreview>(
    sh: &Shared<'_, M, P>,
    nominal: Option<&Lane<M::Stepper>>,
    lanes: &mut [Lane<M::Stepper>],
    dirs: &DMatrix<f64>,
    eps: &[f64],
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
                let dir = &d[h * dlen..(h + 1) * dlen];
                column(sh, nominal, lane, dir, eps[h], how, ybar, col)
            })
    } else {
        let cols = theta.as_mut_slice().chunks_mut(rows);
        for (h, (col, lane)) in cols.zip(lanes.iter_mut()).enumerate() {
            let dir = &d[h * dlen..(h + 1) * dlen];
            column(sh, nominal, lane, dir, eps[h], how, ybar, col)?;
        }
        Ok(())
    }
}

/// The first non-finite entry of `v`, as an error naming `what`.
pub(crate) fn finite(what: &str, v: &[f64]) -> Result<()> {
    // A reduction without an early exit (it vectorises; the sensitivity
    // matrix is checked every step), then the position only on failure.
    if v.iter().fold(true, |ok, x| ok & x.is_finite()) {
        return Ok(());
    }
    match v.iter().position(|x| !x.is_finite()) {
        None => Ok(()),
        Some(i) => Err(MpcError::NonFinite {
            what: what.into(),
            index: format!("[{i}]"),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::integrate::SecondOrder;
    use crate::model::Dynamics;
    use crate::nonlinear::SecondOrderForm;

    /// A cart-pendulum-like second-order model, `q'' = [u - 0.1 q0', -sin q1 - cos q1 u]`.
    struct Cart;
    impl SecondOrder for Cart {
        fn nq(&self) -> usize {
            2
        }
        fn nu(&self) -> usize {
            1
        }
        fn accel(&self, _t: f64, q: &[f64], qd: &[f64], u: &[f64], _v: &[f64], a: &mut [f64]) {
            a[0] = u[0] - 0.1 * qd[0];
            a[1] = -q[1].sin() - q[1].cos() * u[0];
        }
    }

    /// Two inputs and a disturbance, with an output that feeds `u` through.
    struct TwoInputs;
    impl Dynamics for TwoInputs {
        fn nx(&self) -> usize {
            2
        }
        fn nu(&self) -> usize {
            2
        }
        fn nv(&self) -> usize {
            1
        }
        fn ny(&self) -> usize {
            3
        }
        fn rhs(&self, _t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
            dx[0] = x[1] + u[0] * x[1].cos();
            dx[1] = -x[0].powi(3) + u[1] + v[0];
        }
        fn output(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], y: &mut [f64]) {
            y[0] = x[0];
            y[1] = x[1];
            y[2] = x[0] * u[1];
        }
    }

    /// Directions: pulses, then blocks, then a dense column (m·nu x n).
    fn directions(m: usize, nu: usize) -> DMatrix<f64> {
        let n = m * nu;
        let mut d = DMatrix::zeros(n, n + 3);
        for h in 0..n {
            d[(h, h)] = 1.0;
        }
        for r in nu * 3..nu * 7 {
            d[(r, n)] = 0.5;
        }
        for r in n - nu..n {
            d[(r, n + 1)] = 1.0;
        }
        for r in 0..n {
            d[(r, n + 2)] = (r as f64 * 0.7).sin();
        }
        d
    }

    fn check<M: PredictionModel, P: DisturbancePreview>(
        model: &M,
        preview: &P,
        kind: IntegratorKind,
    ) {
        let (l, m, nu) = (12, 9, model.nu());
        let x0: Vec<f64> = (0..model.nx()).map(|i| 0.3 + 0.2 * i as f64).collect();
        let ubar: Vec<f64> = (0..m * nu).map(|i| (i as f64 * 0.37).cos()).collect();
        let dirs = directions(m, nu);
        for how in [Sensitivity::Forward, Sensitivity::Central] {
            for substeps in [1, 3] {
                for parallel in [false, true] {
                    let sh = Shared {
                        model,
                        preview,
                        t0: 0.4,
                        dt: 0.1,
                        substeps,
                        horizon: l,
                        control_horizon: m,
                        x0: &x0,
                        ubar: &ubar,
                        v_fixed: &[],
                    };
                    let central = how == Sensitivity::Central;
                    let mut nominal = Lane::new(model, kind, l, false);
                    let mut ybar = vec![0.0; l * model.ny()];
                    propagate(&sh, &mut nominal, None, &mut ybar).unwrap();
                    let mut lanes: Vec<_> = (0..dirs.ncols())
                        .map(|_| Lane::new(model, kind, l, central))
                        .collect();
                    let mut full = DMatrix::zeros(l * model.ny(), dirs.ncols());
                    let mut fast = full.clone();
                    let eps = vec![0.01; dirs.ncols()];
                    sensitivities(
                        &sh, &mut lanes, &dirs, &eps, how, &ybar, &mut full, parallel,
                    )
                    .unwrap();
                    sensitivities_from(
                        &sh,
                        Some(&nominal),
                        &mut lanes,
                        &dirs,
                        &eps,
                        how,
                        &ybar,
                        &mut fast,
                        parallel,
                    )
                    .unwrap();
                    // The restarted trajectories are the same floating-point
                    // computation: equal bit for bit (up to the sign of zero).
                    assert_eq!(full, fast, "{kind} {how:?} substeps {substeps}");
                    assert!(full.iter().any(|&g| g != 0.0));
                }
            }
        }
    }

    #[test]
    fn restarted_perturbed_trajectories_give_the_full_columns() {
        let wind = |t: f64, x: &[f64], v: &mut [f64]| v[0] = 0.1 * (t + x[0]).sin();
        for kind in [
            IntegratorKind::Pc4,
            IntegratorKind::Rk4,
            IntegratorKind::Radau2,
        ] {
            check(&SecondOrderForm::interleaved(Cart), &NoPreviewForTest, kind);
            check(&TwoInputs, &wind, kind);
        }
    }

    struct NoPreviewForTest;
    impl DisturbancePreview for NoPreviewForTest {
        fn disturbance(&self, _t: f64, _x: &[f64], v: &mut [f64]) {
            v.fill(0.0);
        }
    }

    #[test]
    fn first_changed_sample_of_a_direction() {
        assert_eq!(first_changed_sample(&[0.0, 0.0, 1.0, 0.0], 1, 4), 2);
        assert_eq!(first_changed_sample(&[0.0, 0.0, 0.0, 1.0], 2, 4), 1);
        assert_eq!(first_changed_sample(&[0.0; 4], 1, 6), 6);
    }
}
