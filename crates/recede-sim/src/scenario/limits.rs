//! Work limits: every size, count, duration and step of a file is checked
//! against these before anything is allocated or run. The defaults are
//! generous for the shipped examples and small enough that a typo (a horizon
//! of 1e9, a step of 1e-300 s) is an error instead of an out-of-memory abort
//! or a run that never ends. A file raises them explicitly in its `[limits]`
//! table (docs/scenarios.md).

use serde::{Deserialize, Serialize};

/// The limits of a run scenario (`[limits]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Limits {
    /// Most controller samples in a run (`duration / controller.dt`). Default 1e6.
    pub max_steps: u64,
    /// Most plant integration steps in a run (samples times substeps). Default
    /// 1e7 (about 10 s of a small plant; raise it for longer runs).
    pub max_plant_steps: u64,
    /// Largest prediction horizon (steps). Default 5000.
    pub max_horizon: u64,
    /// Most memory the controller's condensed matrices may take (MiB),
    /// estimated from the horizon and the model sizes. Default 512.
    pub max_memory_mib: u64,
    /// Nonlinear MPC: most integrator steps per control step (trajectories
    /// times horizon times substeps times iterations). Default 1e8.
    pub max_prediction_steps: u64,
    /// Most states, inputs or outputs of a model. Default 1000.
    pub max_dimension: u64,
    /// Most rows of a reference CSV file or breakpoints of a reference. Default 1e6.
    pub max_reference_rows: u64,
}

impl Default for Limits {
    fn default() -> Self {
        Limits {
            max_steps: 1_000_000,
            max_plant_steps: 10_000_000,
            max_horizon: 5_000,
            max_memory_mib: 512,
            max_prediction_steps: 100_000_000,
            max_dimension: 1000,
            max_reference_rows: 1_000_000,
        }
    }
}

/// The product of `factors`, or `None` if it does not fit in a u128.
pub fn product(factors: &[u64]) -> Option<u128> {
    factors
        .iter()
        .try_fold(1u128, |acc, &f| acc.checked_mul(u128::from(f)))
}

/// `a + b` of optional products (`None` = overflow).
pub fn sum(terms: &[Option<u128>]) -> Option<u128> {
    terms
        .iter()
        .try_fold(0u128, |acc, t| t.and_then(|t| acc.checked_add(t)))
}

/// The number of samples `duration / dt` (rounded) if both are finite and
/// positive and the count is at most `max`; otherwise what is wrong.
pub fn sample_count(duration: f64, dt: f64, max: u64) -> Result<u64, String> {
    if !(dt.is_finite() && dt > 0.0) {
        return Err(format!(
            "the sample time must be finite and positive, got {dt}"
        ));
    }
    if !(duration.is_finite() && duration > 0.0) {
        return Err(format!("must be finite and positive, got {duration}"));
    }
    let n = (duration / dt).round();
    // `n` is finite (both operands are) but may exceed u64: compare as f64.
    if n > max as f64 {
        return Err(format!(
            "{duration} s at a sample time of {dt} s is {n:e} samples, more than the limit \
             of {max} (raise limits.max_steps if you mean it)"
        ));
    }
    Ok(n as u64)
}
