//! Offset-free tracking on the helicopter (issue 13, beyond the thesis):
//! the Q1 pitch steps with the motors 10 % weaker than the controller's
//! model, without and with an estimator of input disturbances.

use super::common::DEG;
use super::helicopter_ch6::RUN_S;
use crate::error::Result;
use crate::report::{nums, Check, Experiment};
use nalgebra::DMatrix;
use recede::estimate::{DisturbanceModel, EstimatorForm, KalmanFilter, Noise, OffsetFree};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, Weights};
use recede::{Controller, Dynamics};
use recede_plants::helicopter::Helicopter;
use recede_sim::helicopter::{
    ch6_mpc, Ch6Settings, HelicopterPlant, Run, CH6_DT, CH6_Q, CH6_R, CH6_U_MAX,
};
use recede_sim::plant::Plant;
use recede_sim::plot::{Figure, Panel};
use recede_sim::sim::{simulate, SimResult};

/// The plant's motors produce this fraction of the thrust the controller
/// commands (the model assumes 1).
pub const MOTOR_GAIN: f64 = 0.9;
/// The steady-state window: the last 10 s of the 100 s run (reference 0).
pub const STEADY_FROM_S: f64 = 90.0;
/// Start of the RMS window (s), as in Table 6.1.
pub const RMS_FROM_S: f64 = 10.0;

/// The helicopter whose motors deliver `gain` times the commanded thrust
/// `P_trim + u`: the plant sees `u' = gain (P_trim + u) - P_trim`.
struct WeakMotors {
    inner: HelicopterPlant,
    gain: f64,
    trim: f64,
}

impl Plant for WeakMotors {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn state(&self) -> &[f64] {
        self.inner.state()
    }
    fn set_state(&mut self, x: &[f64]) {
        self.inner.set_state(x);
    }
    fn advance(&mut self, t: f64, dt: f64, u: &[f64]) -> recede::Result<()> {
        recede::check::len("helicopter input u", u, 2)?;
        let thrust = |ui: f64| self.gain * (self.trim + ui) - self.trim;
        self.inner.advance(t, dt, &[thrust(u[0]), thrust(u[1])])
    }
    fn measure(&self, y: &mut [f64]) {
        self.inner.measure(y);
    }
}

fn weak_plant() -> WeakMotors {
    let inner = HelicopterPlant::at_rest();
    let trim = inner.model().trim_thrust();
    WeakMotors {
        inner,
        gain: MOTOR_GAIN,
        trim,
    }
}

/// The Chapter 6 constraints and Q with the input weight moved to a move
/// penalty: `R = 0`, `S = 0.25 I2` (a cost whose steady state is exact
/// tracking, which offset-free tracking needs; see `OffsetFree`).
fn move_penalty_settings(model_nu: usize) -> LinearMpcSettings {
    LinearMpcSettings {
        constraints: Some(Constraints::input_limits(&[CH6_U_MAX, CH6_U_MAX])),
        ..LinearMpcSettings::new(
            Ch6Settings::default().horizon,
            Weights::diagonal(&CH6_Q, &vec![0.0; model_nu]).with_move_penalty(&[CH6_R, CH6_R]),
        )
    }
}

/// Encoder quantum (rad) of the default 4096-count encoders.
fn encoder_quantum() -> f64 {
    std::f64::consts::TAU / 4096.0
}

/// The estimator's noise: measurement variances of a quantised angle
/// (`q^2 / 12`) and of a filtered rate (`(10 q / Ts)^2 / 12`, the rate of a
/// few counts per sample), small process noise on the rates, and the
/// increments of the motor disturbances.
fn noise() -> (Noise, DMatrix<f64>) {
    let q = encoder_quantum();
    let angle = q * q / 12.0;
    let rate = (10.0 * q / CH6_DT).powi(2) / 12.0;
    let noise = Noise::diagonal(
        &[1e-8, 1e-6, 1e-8, 1e-6, 1e-8, 1e-6],
        &[angle, rate, angle, rate, angle, rate],
    );
    (noise, DMatrix::identity(2, 2) * 1e-6)
}

/// The offset-free controller: Kalman filter on the hover model augmented
/// with one integrating disturbance per motor (input disturbances; output
/// disturbances are not detectable, yaw integrates), and the move-penalty
/// controller predicting with the disturbance estimate.
fn offset_free_controller() -> Result<OffsetFree<LinearMpc, KalmanFilter>> {
    let heli = Helicopter::new(Ch6Settings::default().params)?;
    let model = heli.hover_model(CH6_DT)?;
    let aug = DisturbanceModel::Input.augment(&model)?;
    let (plant_noise, qd) = noise();
    let mut kf = KalmanFilter::new(aug.model.clone(), &aug.noise(&plant_noise, &qd)?)?;
    // Start from the rest state on the table, no disturbance.
    let mut x0 = heli.rest_state().to_vec();
    x0.extend([0.0, 0.0]);
    recede::estimate::Estimator::set_state(&mut kf, &x0)?;
    let mpc = LinearMpc::new(aug.controller_model()?, move_penalty_settings(heli.nu()))?;
    Ok(OffsetFree::new(
        mpc,
        kf,
        aug.nd(),
        0,
        EstimatorForm::Filter,
    )?)
}

/// Mean |pitch error| over the last 10 s and the pitch RMS over [10, 100] s,
/// of the sensed pitch and of the true pitch (deg).
fn pitch_metrics(r: &SimResult) -> ([f64; 2], [f64; 2]) {
    let (mut ss, mut n_ss, mut sq, mut n) = ([0.0; 2], 0usize, [0.0; 2], 0usize);
    for (k, &t) in r.t.iter().enumerate() {
        let e = [
            (r.y[k][0] - r.reference[k][0]) * DEG,
            (r.x[k][0] - r.reference[k][0]) * DEG,
        ];
        if t + 1e-9 >= RMS_FROM_S {
            for j in 0..2 {
                sq[j] += e[j] * e[j];
            }
            n += 1;
        }
        if t + 1e-9 >= STEADY_FROM_S {
            for j in 0..2 {
                ss[j] += e[j].abs();
            }
            n_ss += 1;
        }
    }
    (
        ss.map(|s| s / n_ss.max(1) as f64),
        sq.map(|s| (s / n.max(1) as f64).sqrt()),
    )
}

fn fly(controller: &mut dyn Controller) -> Result<SimResult> {
    let mut plant = weak_plant();
    let reference = |t: f64, r: &mut [f64]| Run::Q1.reference(t, r);
    Ok(simulate(&mut plant, controller, &reference, RUN_S)?)
}

/// `offset-free`: Q1 pitch steps with 10 % weak motors, the Chapter 6
/// controller without an estimator against the offset-free loop.
///
/// # Errors
/// Controller construction or simulation errors.
pub fn offset_free() -> Result<Experiment> {
    let mut plain = ch6_mpc(&Ch6Settings::default())?;
    let without = fly(&mut plain)?;
    let mut of = offset_free_controller()?;
    let with = fly(&mut of)?;
    let d_hat = of.disturbance_estimate().to_vec();
    // The move-penalty controller alone (no estimator): shows that the
    // estimator, not the changed weights, removes the offset.
    let mut mp = LinearMpc::new(
        Helicopter::new(Ch6Settings::default().params)?.hover_model(CH6_DT)?,
        move_penalty_settings(2),
    )?;
    let move_only = fly(&mut mp)?;
    let (ss0, rms0) = pitch_metrics(&without);
    let (ss1, rms1) = pitch_metrics(&with);
    let (ss2, rms2) = pitch_metrics(&move_only);
    let trim = weak_plant().trim;
    // The input disturbance the estimator should see at the end of the run:
    // u' - u = (gain - 1) (P_trim + u) at the last applied u.
    let d_expected: Vec<f64> = with.u[with.u.len() - 1]
        .iter()
        .map(|u| (MOTOR_GAIN - 1.0) * (trim + u))
        .collect();
    let deg = |r: &SimResult, rows: &[Vec<f64>]| -> Vec<f64> {
        let _ = r;
        rows.iter().map(|v| v[0] * DEG).collect()
    };
    let fig = Figure::new("offset-free", "Q1 pitch with 10 % weak motors")
        .panel(
            Panel::new("Pitch (deg)", "t (s)", "pitch (deg)")
                .line(
                    "without estimator (Chapter 6)",
                    without.t.clone(),
                    deg(&without, &without.y),
                )
                .line(
                    "offset-free (KF, input disturbances)",
                    with.t.clone(),
                    deg(&with, &with.y),
                )
                .dashed("reference", with.t.clone(), deg(&with, &with.reference)),
        )
        .panel(
            Panel::new("Thrust deviations", "t (s)", "u1 (N)")
                .line(
                    "without",
                    without.t.clone(),
                    SimResult::column(&without.u, 0),
                )
                .line("offset-free", with.t.clone(), SimResult::column(&with.u, 0)),
        )
        .columns(1);
    Ok(Experiment::new(
        "offset-free",
        "Offset-free tracking: Q1 pitch steps with 10 % weak motors, without and with an estimator",
    )
    .summary(format!(
        "The plant's motors give {MOTOR_GAIN} times the thrust the controller commands \
         (u' = 0.9 (P_trim + u) - P_trim). Without an estimator the Chapter 6 controller \
         (Q of (6.1), R = 0.25 I2, |u| <= 1.25 N, l = m = 10) settles below the reference. \
         With offset-free estimation a steady-state Kalman filter on the hover model augmented \
         with one integrating input disturbance per motor estimates the missing thrust, and the \
         controller (same Q and limits, the input weight moved to a move penalty S = 0.25 I2, \
         R = 0) predicts with it."
    ))
    .value("steady_state_pitch_error_deg", nums(&[ss0[0], ss1[0]]))
    .value("pitch_rms_deg", nums(&[rms0[0], rms1[0]]))
    .value("steady_state_pitch_error_true_deg", nums(&[ss0[1], ss1[1]]))
    .value("pitch_rms_true_deg", nums(&[rms0[1], rms1[1]]))
    .value("steady_state_pitch_error_move_penalty_only_deg", nums(&ss2))
    .value("pitch_rms_move_penalty_only_deg", nums(&rms2))
    .value("disturbance_estimate_n", nums(&d_hat))
    .value("disturbance_expected_n", nums(&d_expected))
    .value(
        "qp_failures",
        nums(&[without.failures as f64, with.failures as f64]),
    )
    .check(
        Check::beyond(
            "steady-state pitch error, sensed (deg)",
            "/steady_state_pitch_error_deg",
            OFFSET_FREE_WHY,
        )
        .labels(["without estimator", "offset-free"]),
    )
    .check(
        Check::beyond(
            "pitch RMS error, sensed (deg)",
            "/pitch_rms_deg",
            OFFSET_FREE_WHY,
        )
        .labels(["without estimator", "offset-free"]),
    )
    .figure(fig)
    .note(format!(
        "Errors in deg, [without, with]: steady state = mean |pitch - reference| over the last \
         10 s (reference 0), RMS over [10, 100] s, of the sensed (encoder) pitch as in Table 6.1; \
         the *_true_* values use the true pitch. The encoder quantum is {:.3} deg: a loop that \
         holds its estimate on the reference leaves the true pitch within about half a count, \
         which bounds what any estimator on these sensors can show.",
        encoder_quantum() * DEG
    ))
    .note(format!(
        "Where the improvement comes from: the same move-penalty controller (R = 0) without an \
         estimator settles at {:.3} deg sensed, {:.3} deg true ([sensed, true] in \
         steady_state_pitch_error_move_penalty_only_deg): dropping the input weight raises the \
         loop's DC gain and already removes most of the 10 % thrust offset; the estimator removes \
         the rest, to {:.3} deg true, i.e. to the encoder resolution. With the thesis weights \
         (R = 0.25) no estimator can make this loop offset-free: R trades pitch error against \
         thrust. The final disturbance estimate is {:.4} N per motor, against u' - u = \
         (0.9 - 1)(P_trim + u) = {:.4} N at the final thrust (the estimate also absorbs the \
         other model errors: the derivative-filtered rates, the linearisation).",
        ss2[0],
        ss2[1],
        ss1[1],
        d_hat.first().copied().unwrap_or(f64::NAN),
        d_expected.first().copied().unwrap_or(f64::NAN)
    )))
}

/// Why the offset-free experiment has nothing to compare with the thesis.
const OFFSET_FREE_WHY: &str = "beyond the thesis: Chapter 6 used no estimator and no model \
     mismatch; the check is the issue's (with-estimator error below 0.05 deg and at least ten \
     times smaller than without)";
