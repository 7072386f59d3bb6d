//! `future-pilot` (thesis Section 10.1, beyond the thesis): a pilot's stick
//! as the helicopter's reference. The stick is not known ahead, so the
//! controller's reference over the horizon is a prediction of it: held
//! constant (preview off), extrapolated from the last samples, or (for
//! comparison) the true future of the signal.

use super::common::DEG;
use super::future_common::{fly, heli_mpc, settings_note, Feed, Loop, ROLL_LIMIT_DEG};
use crate::error::Result;
use crate::report::{num, nums, Check, Experiment};
use recede::linear::Constraints;
use recede_sim::helicopter::CH6_DT;
use recede_sim::plot::{Figure, Panel};
use serde_json::json;

/// Horizon (steps at 40 Hz, 1 s).
pub const HORIZON: usize = 40;
/// Length of the flight (s).
pub const RUN_S: f64 = 40.0;
/// The seed of the stick signal.
pub const SEED: u64 = 19;
/// Sinusoids per axis of the stick signal.
const TONES: usize = 8;
/// The band of the stick signal (Hz).
pub const BAND_HZ: (f64, f64) = (0.02, 0.3);
/// Stick amplitudes: pitch and travel (deg, the largest the signal reaches).
pub const AMPLITUDE_DEG: (f64, f64) = (10.0, 60.0);
/// The stick leaves the centre smoothly over this time (s): the pilot starts
/// from hover, not with a step.
pub const FADE_IN_S: f64 = 2.0;
/// The extrapolation looks at the slope over this many samples.
pub const SLOPE_SAMPLES: usize = 8;

/// A seeded band-limited signal: a sum of sinusoids with frequencies spread
/// over [`BAND_HZ`] and phases from SplitMix64, scaled to `amplitude` peak,
/// faded in from 0 over [`FADE_IN_S`] (smoothstep).
#[derive(Debug, Clone)]
pub struct Stick {
    tones: Vec<(f64, f64, f64)>,
}

fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl Stick {
    /// The signal of `seed` with peak `amplitude` (rad): the tones'
    /// amplitudes sum to it, so the signal never exceeds it.
    pub fn new(seed: u64, amplitude: f64) -> Self {
        let mut s = seed;
        let (lo, hi) = BAND_HZ;
        let raw: Vec<(f64, f64, f64)> = (0..TONES)
            .map(|i| {
                let f = lo + (hi - lo) * (i as f64 + splitmix(&mut s)) / TONES as f64;
                // Amplitude falling as 1/f (a pilot moves slowly more than fast).
                (f, 1.0 / f, std::f64::consts::TAU * splitmix(&mut s))
            })
            .collect();
        let total: f64 = raw.iter().map(|t| t.1).sum();
        Stick {
            tones: raw
                .into_iter()
                .map(|(f, a, p)| (f, amplitude * a / total, p))
                .collect(),
        }
    }

    /// The value at `t` (rad).
    pub fn at(&self, t: f64) -> f64 {
        let w = (t / FADE_IN_S).clamp(0.0, 1.0);
        let fade = w * w * (3.0 - 2.0 * w);
        fade * self
            .tones
            .iter()
            .map(|&(f, a, p)| a * (std::f64::consts::TAU * f * t + p).sin())
            .sum::<f64>()
    }
}

/// How the controller predicts the stick over its horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prediction {
    /// The present value held (reference preview off).
    Constant,
    /// The present value plus the slope over the last [`SLOPE_SAMPLES`].
    Extrapolated,
    /// The true future of the signal (not available to a real pilot).
    Known,
}

impl Prediction {
    /// Key in the values.
    pub fn name(self) -> &'static str {
        match self {
            Prediction::Constant => "constant",
            Prediction::Extrapolated => "extrapolated",
            Prediction::Known => "known",
        }
    }
}

struct Pilot {
    pitch: Stick,
    yaw: Stick,
    how: Prediction,
}

impl Feed for Pilot {
    fn now(&mut self, _k: usize, t: f64, r: &mut [f64]) {
        r.fill(0.0);
        r[0] = self.pitch.at(t);
        r[2] = self.yaw.at(t);
    }
    fn horizon(&mut self, _k: usize, t: f64, past: &[[f64; 6]], out: &mut [f64]) {
        out.fill(0.0);
        let now = past[past.len() - 1];
        let back = past.len().saturating_sub(SLOPE_SAMPLES + 1);
        let span = (past.len() - 1 - back) as f64 * CH6_DT;
        for (i, row) in out.chunks_mut(6).enumerate() {
            let ahead = i as f64 * CH6_DT;
            for j in [0usize, 2] {
                row[j] = match self.how {
                    // The controller's preview setting is off: it uses row 0 only.
                    Prediction::Constant => now[j],
                    Prediction::Extrapolated if span > 0.0 => {
                        now[j] + ahead * (now[j] - past[back][j]) / span
                    }
                    Prediction::Extrapolated => now[j],
                    Prediction::Known => {
                        let s = if j == 0 { &self.pitch } else { &self.yaw };
                        s.at(t + ahead)
                    }
                };
            }
        }
    }
}

/// Flies the stick for [`RUN_S`] s at l = [`HORIZON`], predicted `how`.
///
/// # Errors
/// Controller or plant errors.
pub fn pilot_run(how: Prediction) -> Result<Loop> {
    let mut feed = Pilot {
        pitch: Stick::new(SEED, AMPLITUDE_DEG.0.to_radians()),
        yaw: Stick::new(SEED + 1, AMPLITUDE_DEG.1.to_radians()),
        how,
    };
    let mut mpc = heli_mpc(
        HORIZON,
        how != Prediction::Constant,
        |_: &mut Constraints| {},
        None,
    )?;
    fly(&mut mpc, HORIZON, &mut feed, RUN_S)
}

/// `sqrt((a^2 + b^2) / 2)`: one number for the pitch and travel RMS.
pub fn combined(a: f64, b: f64) -> f64 {
    ((a * a + b * b) / 2.0).sqrt()
}

/// The RMS (deg) of the stick itself over a recorded flight, `[pitch,
/// travel]`: the error of a helicopter that stays at hover.
pub fn stick_rms_deg(run: &Loop) -> [f64; 2] {
    let n = run.r.len().max(1) as f64;
    [0usize, 2].map(|i| (run.r.iter().map(|r| (r[i] * DEG).powi(2)).sum::<f64>() / n).sqrt())
}

/// The experiment.
///
/// # Errors
/// Controller or plant errors.
pub fn future_pilot() -> Result<Experiment> {
    let preds = [
        Prediction::Constant,
        Prediction::Extrapolated,
        Prediction::Known,
    ];
    let mut rms = serde_json::Map::new();
    let mut rms_pitch = serde_json::Map::new();
    let mut rms_yaw = serde_json::Map::new();
    let mut roll_peak = serde_json::Map::new();
    let mut pitch_panel = Panel::new("Pitch", "t (s)", "pitch (deg)");
    let mut yaw_panel = Panel::new("Travel (yaw)", "t (s)", "yaw (deg)");
    let mut roll_panel = Panel::new("Roll", "t (s)", "roll (deg)")
        .hline(ROLL_LIMIT_DEG, format!("+{ROLL_LIMIT_DEG} deg (soft)"))
        .hline(-ROLL_LIMIT_DEG, format!("-{ROLL_LIMIT_DEG} deg"));
    let mut overall = Vec::new();
    let mut pitch_rms = Vec::new();
    let mut hover = [0.0; 2];
    for (i, how) in preds.into_iter().enumerate() {
        let run = pilot_run(how)?;
        let (p, y) = (run.rms_deg(0), run.rms_deg(2));
        let both = combined(p, y);
        overall.push(both);
        pitch_rms.push(p);
        rms.insert(how.name().into(), num(both));
        rms_pitch.insert(how.name().into(), num(p));
        rms_yaw.insert(how.name().into(), num(y));
        let peak = run.deg(4).iter().fold(0.0f64, |m, v| m.max(v.abs()));
        roll_peak.insert(how.name().into(), num(peak));
        if i == 0 {
            hover = stick_rms_deg(&run);
            pitch_panel = pitch_panel.dashed("stick", run.t.clone(), run.ref_deg(0));
            yaw_panel = yaw_panel.dashed("stick", run.t.clone(), run.ref_deg(2));
        }
        pitch_panel = pitch_panel.line(how.name(), run.t.clone(), run.deg(0));
        yaw_panel = yaw_panel.line(how.name(), run.t.clone(), run.deg(2));
        roll_panel = roll_panel.line(how.name(), run.t.clone(), run.deg(4));
    }
    let why = "the thesis names piloted references as future work (Section 10.1) without results";
    let fig = Figure::new(
        "future-pilot",
        "A pilot's stick as the reference, predicted three ways (l = 40, 40 Hz)",
    )
    .panel(pitch_panel)
    .panel(yaw_panel)
    .panel(roll_panel);
    let mut e = Experiment::new(
        "future-pilot",
        "Piloted reference: the stick predicted as constant, extrapolated, known (10.1)",
    )
    .summary(format!(
        "A generated pilot's stick (seed {SEED}, {TONES} sinusoids per axis in {}..{} Hz, peak \
         {} deg pitch and {} deg travel) is the helicopter's reference for {RUN_S} s at l = \
         {HORIZON} (1 s). The controller sees it over its horizon as the present value held \
         (preview off), as extrapolated with the slope of the last {SLOPE_SAMPLES} samples, or \
         as the true future (an upper bound a real pilot cannot give). The stick starts \
         centred and is faded in over {FADE_IN_S} s.",
        BAND_HZ.0, BAND_HZ.1, AMPLITUDE_DEG.0, AMPLITUDE_DEG.1
    ))
    .value("horizon", json!(HORIZON))
    .value("tracking_rms_deg", serde_json::Value::Object(rms))
    .value(
        "tracking_rms_pitch_deg",
        serde_json::Value::Object(rms_pitch),
    )
    .value("tracking_rms_yaw_deg", serde_json::Value::Object(rms_yaw))
    .value("stick_rms_deg", nums(&hover))
    .value("stick_rms_combined_deg", num(combined(hover[0], hover[1])))
    .value("max_abs_roll_deg", serde_json::Value::Object(roll_peak));
    for how in preds {
        e = e.check(Check::beyond(
            format!("tracking RMS, {} (deg)", how.name()),
            format!("/tracking_rms_deg/{}", how.name()),
            why,
        ));
    }
    let (c, x, k) = (overall[0], overall[1], overall[2]);
    let (cp, xp) = (pitch_rms[0], pitch_rms[1]);
    Ok(e.figure(fig)
        .note(
            "tracking_rms_deg: sqrt of the mean of the squared RMS errors (true pitch and \
             travel against the stick) over the whole flight; per axis in \
             tracking_rms_pitch_deg and tracking_rms_yaw_deg. stick_rms_deg: the RMS of the \
             stick itself [pitch, travel] (the error of a helicopter that stays at hover), \
             stick_rms_combined_deg combined the same way. max_abs_roll_deg: the largest \
             |roll| of the true state.",
        )
        .note(settings_note(&format!("l = m = {HORIZON}")))
        .note(format!(
            "Expected (Section 10.1): a pilot's input is not known ahead, so the preview that \
             helps a planned reference is lost. Found: held {c:.3} deg, extrapolated {x:.3} \
             deg, known {k:.3} deg, against {hv:.3} deg for staying at hover. {verdict} The \
             travel lags the stick by about a second even when its future is known: the \
             travel is driven through the roll, which the soft limit keeps within \
             +-{ROLL_LIMIT_DEG} deg, so the travel acceleration is limited.",
            hv = combined(hover[0], hover[1]),
            verdict = if x < c && (c - k).abs() > 1e-12 {
                format!(
                    "The extrapolation recovers {:.0} % of what knowing the future gains over \
                     holding the present value.",
                    100.0 * (c - x) / (c - k)
                )
            } else {
                format!(
                    "The extrapolation does worse than holding the present value: the slope \
                     of the last {SLOPE_SAMPLES} samples (0.2 s) carried over the whole 1 s \
                     horizon overshoots each reversal of the stick (the travel overshoots \
                     them in the figure); it helps the pitch ({:.3} against {:.3} deg held) \
                     but the travel error dominates.",
                    xp, cp
                )
            }
        )))
}
