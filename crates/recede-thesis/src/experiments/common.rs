//! Shared set-up of the experiments: the pendulum plant and its controllers.

use crate::error::Result;
use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
use recede::LinearModel;
use recede_plants::pendulum::Pendulum;
use recede_sim::plant::{Plant, SimulatedPlant};
use recede_sim::plot::Panel;
use recede_sim::sim::{simulate, Constant, SimResult};

/// Degrees per radian.
pub const DEG: f64 = 180.0 / std::f64::consts::PI;

/// The Table A.1 pendulum.
pub fn pendulum() -> Pendulum {
    // Default parameters are valid by construction (tested in recede-plants).
    Pendulum::new(Default::default()).unwrap_or_else(|_| unreachable!())
}

/// The ZOH model of A.17 at sample time `ts`.
///
/// # Errors
/// Propagates discretisation errors (none for positive `ts`).
pub fn pendulum_model(ts: f64) -> Result<LinearModel> {
    Ok(pendulum().linear_upright()?.zoh(ts)?)
}

/// The thesis linear MPC of the pendulum: Q = I4, R = 1, l = m = `l`.
///
/// # Errors
/// Controller construction errors.
pub fn pendulum_mpc(ts: f64, l: usize) -> Result<LinearMpc> {
    let settings = LinearMpcSettings {
        // The thesis's condensed controller at every horizon (Fig. 3-9 runs to l = 500).
        qp_path: recede::linear::QpPath::Condensed,
        ..LinearMpcSettings::new(l, Weights::diagonal(&[1.0; 4], &[1.0]))
    };
    Ok(LinearMpc::new(pendulum_model(ts)?, settings)?)
}

/// The nonlinear pendulum at `x0`, integrated with RK4 at `ts / 20`.
///
/// # Errors
/// [`recede::MpcError`] for a wrong-length or non-finite `x0` or a bad `ts`.
pub fn pendulum_plant(x0: &[f64], ts: f64) -> Result<SimulatedPlant<Pendulum>> {
    Ok(SimulatedPlant::new(pendulum(), x0, ts / 20.0)?)
}

/// Runs `mpc` on the nonlinear pendulum from `theta0` (rad) for `duration` s
/// with `Yref = 0`.
///
/// # Errors
/// Simulation errors.
pub fn run_pendulum(
    mpc: &mut dyn recede::Controller,
    theta0: f64,
    duration: f64,
) -> Result<SimResult> {
    let mut plant = pendulum_plant(&[0.0, 0.0, theta0, 0.0], mpc.dt())?;
    let reference = Constant(vec![0.0; 4]);
    Ok(simulate(
        &mut plant as &mut dyn Plant,
        mpc,
        &reference,
        duration,
    )?)
}

/// Peak absolute value of a signal.
pub fn peak(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

/// The time after which `|v| <= band` for good (NaN if never).
pub fn settle_time(t: &[f64], v: &[f64], band: f64) -> f64 {
    match v.iter().rposition(|x| x.abs() > band) {
        None => t.first().copied().unwrap_or(f64::NAN),
        Some(i) if i + 1 < t.len() => t[i + 1],
        Some(_) => f64::NAN,
    }
}

/// Three panels (theta in degrees, cart position, force) comparing runs.
pub fn pendulum_panels(runs: &[(String, &SimResult)]) -> Vec<Panel> {
    let mut th = Panel::new("Pendulum angle", "t (s)", "theta (deg)");
    let mut x = Panel::new("Cart position", "t (s)", "x (ft)");
    let mut u = Panel::new("Control force", "t (s)", "u (lbf)");
    for (label, r) in runs {
        let theta: Vec<f64> = SimResult::column(&r.x, 2).iter().map(|v| v * DEG).collect();
        th = th.line(label.clone(), r.t.clone(), theta);
        x = x.line(label.clone(), r.t.clone(), SimResult::column(&r.x, 0));
        u = u.line(label.clone(), r.t.clone(), SimResult::column(&r.u, 0));
    }
    vec![th, x, u]
}
