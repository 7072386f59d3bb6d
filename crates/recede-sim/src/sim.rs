//! The closed-loop simulator: the controller runs every `N·Ts`, its controls
//! are held (zero-order hold) for `Ts` each, the plant integrates finely.

use crate::error::Result;
use crate::plant::Plant;
use recede::{Controller, MpcError};
use serde::Serialize;

/// A reference signal: the output reference at time `t`, written into `r` (ny).
pub trait Reference: Send + Sync {
    /// Writes `yref(t)` into `r`.
    fn at(&self, t: f64, r: &mut [f64]);
}

/// A constant reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Constant(pub Vec<f64>);

impl Reference for Constant {
    fn at(&self, _t: f64, r: &mut [f64]) {
        r.copy_from_slice(&self.0);
    }
}

impl<F: Fn(f64, &mut [f64]) + Send + Sync> Reference for F {
    fn at(&self, t: f64, r: &mut [f64]) {
        self(t, r)
    }
}

/// Everything recorded in a closed-loop run, one entry per sample `k·Ts`.
#[derive(Debug, Clone, Default, Serialize)]
pub struct SimResult {
    /// Sample times (s).
    pub t: Vec<f64>,
    /// True plant states at the samples.
    pub x: Vec<Vec<f64>>,
    /// Measured signals the controller saw.
    pub y: Vec<Vec<f64>>,
    /// True plant outputs `y = g(x, u)` at the samples ([`Plant::outputs`]).
    pub outputs: Vec<Vec<f64>>,
    /// Controls applied from each sample on.
    pub u: Vec<Vec<f64>>,
    /// Output reference at the samples.
    pub reference: Vec<Vec<f64>>,
    /// Controller computation time (s) at samples where it ran, NaN elsewhere.
    pub solve_time: Vec<f64>,
    /// QP iterations where the controller ran (0 elsewhere).
    pub iterations: Vec<usize>,
    /// Number of control computations whose QP was not solved to tolerance.
    pub failures: usize,
    /// Largest relaxation of a soft constraint over the run.
    pub max_relaxation: f64,
    /// The run stopped early on a stop request ([`crate::interrupt`]):
    /// the samples are those simulated so far (a partial run).
    pub interrupted: bool,
}

impl SimResult {
    /// The column `i` of a recorded signal (e.g. `result.column(&result.x, 2)`).
    pub fn column(rows: &[Vec<f64>], i: usize) -> Vec<f64> {
        rows.iter().map(|r| r[i]).collect()
    }

    /// Solve times of the samples where the controller ran.
    pub fn solve_times(&self) -> Vec<f64> {
        self.solve_time
            .iter()
            .copied()
            .filter(|t| !t.is_nan())
            .collect()
    }
}

/// Most samples [`simulate`] runs (scenario files have their own, lower,
/// documented limit, `limits.max_steps`).
pub const MAX_SAMPLES: f64 = 1e9;

/// Runs `controller` against `plant` for `duration` seconds from the plant's
/// current state. The controller's horizon and `Ts` come from the controller.
///
/// Everything is recorded in the [`SimResult`]; [`simulate_observed`] also
/// shows the controller to a callback after every control step.
///
/// # Errors
/// Controller errors (dimension mismatches between plant and controller, NaN
/// states from a diverging plant) are returned with the time they occurred.
pub fn simulate(
    plant: &mut dyn Plant,
    controller: &mut dyn Controller,
    reference: &dyn Reference,
    duration: f64,
) -> Result<SimResult> {
    simulate_observed(plant, controller, reference, duration, &mut |_, _| Ok(()))
}

/// As [`simulate`], calling `observe(t, controller)` after every control step
/// (e.g. to record the QP the controller just solved, [`Controller::last_qp`]).
/// A stop request ([`crate::interrupt::requested`]) ends the run before
/// the next sample, with [`SimResult::interrupted`] set.
///
/// # Errors
/// As [`simulate`], and the first error `observe` returns.
pub fn simulate_observed(
    plant: &mut dyn Plant,
    controller: &mut dyn Controller,
    reference: &dyn Reference,
    duration: f64,
    observe: &mut dyn FnMut(f64, &dyn Controller) -> Result<()>,
) -> Result<SimResult> {
    let ts = controller.dt();
    let (ny, nu) = (plant.ny(), plant.nu());
    if controller.nu() != nu {
        return Err(MpcError::dim("controller inputs (nu) vs plant", nu, controller.nu()).into());
    }
    if controller.nx() != ny {
        return Err(MpcError::dim(
            "controller states (nx) vs plant measurements",
            ny,
            controller.nx(),
        )
        .into());
    }
    let l = controller.horizon();
    let nr = controller.ny();
    let steps = (duration / ts).round();
    if !(0.0..=MAX_SAMPLES).contains(&steps) {
        return Err(MpcError::setting(
            "duration",
            format!(
                "{duration} s at Ts = {ts} s is {steps:e} samples (the simulator runs at most {MAX_SAMPLES:e})"
            ),
        )
        .into());
    }
    let steps = steps as usize;
    let mut res = SimResult::default();
    let mut y = vec![0.0; ny];
    let mut y_out = vec![0.0; plant.n_outputs()];
    let mut preview = vec![0.0; l * nr];
    let mut r_now = vec![0.0; nr];
    let mut pending: Vec<f64> = Vec::new();
    let mut next = 0usize;
    for k in 0..=steps {
        if crate::interrupt::requested() {
            res.interrupted = true;
            break;
        }
        let t = k as f64 * ts;
        plant.measure(&mut y);
        reference.at(t, &mut r_now);
        res.t.push(t);
        res.x.push(plant.state().to_vec());
        res.y.push(y.clone());
        res.reference.push(r_now.clone());
        if next * nu >= pending.len() {
            for i in 0..l {
                reference.at(t + i as f64 * ts, &mut preview[i * nr..(i + 1) * nr]);
            }
            let out = controller
                .control(t, &y, &preview, &[])
                .map_err(|e| crate::error::SimError::At { t, source: e })?;
            pending.clear();
            pending.extend_from_slice(out.u);
            res.solve_time.push(out.stats.solve_time);
            res.iterations.push(out.stats.iterations);
            if !out.stats.status.is_solved() {
                res.failures += 1;
            }
            res.max_relaxation = res.max_relaxation.max(out.stats.max_relaxation);
            next = 0;
            observe(t, controller)?;
        } else {
            res.solve_time.push(f64::NAN);
            res.iterations.push(0);
        }
        let u = &pending[next * nu..(next + 1) * nu];
        plant.outputs(u, &mut y_out);
        res.outputs.push(y_out.clone());
        res.u.push(u.to_vec());
        next += 1;
        if k < steps {
            plant
                .advance(t, ts, u)
                .map_err(|e| crate::error::SimError::At { t, source: e })?;
        }
    }
    Ok(res)
}
