//! Limits that change over the horizon (beyond the thesis, its Section 10.1:
//! obstacles as constraints): a [`BoundSchedule`] gives `y_min[k]`,
//! `y_max[k]` for every predicted step `k = 0..l` (and `u`, `du` for the `m`
//! free controls) in place of the constant `Ymin`, `Ymax`, `Umin`, `Umax`
//! of (3.41)-(3.42). The QP keeps its shape: the rows of the channels a
//! schedule may bound are reserved at construction
//! ([`Constraints::per_step`](super::Constraints::per_step)), and a step
//! only rewrites their bounds (an infinite bound makes a row inactive), so
//! the soft output limits, the shifted warm start and every backend apply
//! unchanged.

use super::QpStage;
use crate::error::{MpcError, Result};
use nalgebra::DVector;

/// The channels a [`BoundSchedule`] may bound at individual steps, beyond
/// those the static [`Constraints`](super::Constraints) already limit (which
/// a schedule may always change). Indices of inputs (`u`, `du`) and outputs
/// (`y`).
///
/// With plain predictions (no basis, no pre-stabilisation) input limits are
/// simple bounds on the decision variables, so every input may be
/// scheduled whether listed in `u` or not.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PerStepChannels {
    /// Inputs whose limits may change per step.
    pub u: Vec<usize>,
    /// Inputs whose move limits may change per step.
    pub du: Vec<usize>,
    /// Outputs whose limits may change per step.
    pub y: Vec<usize>,
}

impl PerStepChannels {
    /// Every input, move and output of a plant with `nu` inputs and `ny` outputs.
    pub fn all(nu: usize, ny: usize) -> Self {
        PerStepChannels {
            u: (0..nu).collect(),
            du: (0..nu).collect(),
            y: (0..ny).collect(),
        }
    }

    /// The outputs `y` only.
    pub fn outputs(y: &[usize]) -> Self {
        PerStepChannels {
            y: y.to_vec(),
            ..Default::default()
        }
    }

    /// Checks every index against `nu` and `ny`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming `per_step.<u|du|y>` for an index out of range.
    pub fn validate(&self, nu: usize, ny: usize) -> Result<()> {
        for (what, list, n) in [("u", &self.u, nu), ("du", &self.du, nu), ("y", &self.y, ny)] {
            if let Some(&j) = list.iter().find(|&&j| j >= n) {
                return Err(MpcError::setting(
                    format!("per_step.{what}"),
                    format!("channel {j} out of range (the plant has {n})"),
                ));
            }
        }
        Ok(())
    }
}

/// Limits over the horizon for one control step, passed like the reference
/// ([`LinearMpc::set_bounds`](crate::linear::LinearMpc::set_bounds), then
/// `control`): time-major, entry `k·n + j` is channel `j` at predicted step
/// `k` (the order of `Y` and `U`: `y_min` has `l·ny` entries for
/// `y(t), ..., y(t + (l-1) Ts)`, the input fields `m·nu` for the `m` free
/// controls; the held control after them keeps the last step's limit).
///
/// An empty field means the static limit of that field
/// ([`Constraints`](super::Constraints)) tiled over the horizon; a full one
/// replaces it. Infinite entries mean no limit. A finite entry on a channel
/// that is neither statically limited nor declared in
/// [`Constraints::per_step`](super::Constraints::per_step) is an error.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct BoundSchedule {
    /// Input lower limits (`m·nu` or empty).
    pub u_min: Vec<f64>,
    /// Input upper limits (`m·nu` or empty).
    pub u_max: Vec<f64>,
    /// Move lower limits on `u(k+i) - u(k+i-1)` (`m·nu` or empty).
    pub du_min: Vec<f64>,
    /// Move upper limits (`m·nu` or empty).
    pub du_max: Vec<f64>,
    /// Output lower limits (`l·ny` or empty).
    pub y_min: Vec<f64>,
    /// Output upper limits (`l·ny` or empty).
    pub y_max: Vec<f64>,
}

impl BoundSchedule {
    /// A schedule with every field full and without limits (`l·ny` output
    /// and `m·nu` input entries, all infinite), to be filled in place step
    /// after step (no allocation in the loop).
    pub fn unbounded(l: usize, m: usize, nu: usize, ny: usize) -> Self {
        let (ni, no) = (m * nu, l * ny);
        BoundSchedule {
            u_min: vec![f64::NEG_INFINITY; ni],
            u_max: vec![f64::INFINITY; ni],
            du_min: vec![f64::NEG_INFINITY; ni],
            du_max: vec![f64::INFINITY; ni],
            y_min: vec![f64::NEG_INFINITY; no],
            y_max: vec![f64::INFINITY; no],
        }
    }
}

/// The static limits tiled over the horizon.
#[derive(Debug, Clone)]
pub(super) struct Tiled {
    pub(super) y_lo: DVector<f64>,
    pub(super) y_hi: DVector<f64>,
    pub(super) u_lo: DVector<f64>,
    pub(super) u_hi: DVector<f64>,
    pub(super) du_lo: DVector<f64>,
    pub(super) du_hi: DVector<f64>,
}

/// Which entries of the horizon have a row (or, for plain inputs, a bound).
#[derive(Debug, Clone)]
pub(super) struct Reserved {
    pub(super) y: Vec<bool>,
    pub(super) u: Vec<bool>,
    pub(super) du: Vec<bool>,
}

impl Reserved {
    /// An entry is reserved when its static limit is finite on either side
    /// or its channel is listed in `per_step`; with `gu_identity` every input
    /// entry is (input limits are simple bounds).
    pub(super) fn new(
        t: &Tiled,
        per_step: &super::PerStepChannels,
        gu_identity: bool,
        (nu, ny): (usize, usize),
    ) -> Self {
        let mark = |lo: &DVector<f64>, hi: &DVector<f64>, list: &[usize], n: usize| -> Vec<bool> {
            (0..lo.len())
                .map(|i| lo[i].is_finite() || hi[i].is_finite() || list.contains(&(i % n)))
                .collect()
        };
        Reserved {
            y: mark(&t.y_lo, &t.y_hi, &per_step.y, ny),
            u: if gu_identity {
                vec![true; t.u_lo.len()]
            } else {
                mark(&t.u_lo, &t.u_hi, &per_step.u, nu)
            },
            du: mark(&t.du_lo, &t.du_hi, &per_step.du, nu),
        }
    }
}

/// Checks one side of a schedule field: empty or `len` entries, no NaN,
/// finite only where reserved. Messages are built only on failure.
fn check_side(name: &str, v: &[f64], len: usize, reserved: &[bool], n: usize) -> Result<()> {
    if v.is_empty() {
        return Ok(());
    }
    if v.len() != len {
        return Err(MpcError::dim(
            format!("bound schedule {name}"),
            format!("0 or {len}"),
            v.len(),
        ));
    }
    if let Some(i) = v.iter().position(|x| x.is_nan()) {
        return Err(MpcError::NonFinite {
            what: format!("bound schedule {name}"),
            index: format!("[{i}] (NaN)"),
        });
    }
    if let Some(i) = (0..len).find(|&i| v[i].is_finite() && !reserved[i]) {
        return Err(MpcError::setting(
            format!("bound schedule {name}"),
            format!(
                "entry {i} (step {}, channel {}) is finite but that channel has no per-step \
                 rows: list it in Constraints::per_step or give it a static limit",
                i / n,
                i % n
            ),
        ));
    }
    Ok(())
}

/// `dst = src` if `src` is not empty, else `fallback`.
fn load(dst: &mut DVector<f64>, src: &[f64], fallback: &DVector<f64>) {
    if src.is_empty() {
        dst.copy_from(fallback);
    } else {
        dst.copy_from_slice(src);
    }
}

impl QpStage {
    /// Replaces the limits of the following steps by `s` (see
    /// [`BoundSchedule`]); does not allocate when the schedule is valid.
    pub(crate) fn set_bounds(&mut self, s: &BoundSchedule) -> Result<()> {
        let (ny_l, nu_m) = (self.y_lo.len(), self.u_lo.len());
        let (nyc, nuc) = (self.ny, self.nu);
        let r = &self.reserved;
        check_side("y_min", &s.y_min, ny_l, &r.y, nyc)?;
        check_side("y_max", &s.y_max, ny_l, &r.y, nyc)?;
        check_side("u_min", &s.u_min, nu_m, &r.u, nuc)?;
        check_side("u_max", &s.u_max, nu_m, &r.u, nuc)?;
        check_side("du_min", &s.du_min, nu_m, &r.du, nuc)?;
        check_side("du_max", &s.du_max, nu_m, &r.du, nuc)?;
        // Crossing pairs, against the static side where a field is empty.
        let pick = |v: &[f64], fallback: &DVector<f64>, i: usize| {
            if v.is_empty() {
                fallback[i]
            } else {
                v[i]
            }
        };
        let f = &self.fixed;
        for (what, lo, hi, flo, fhi, len) in [
            ("y", &s.y_min, &s.y_max, &f.y_lo, &f.y_hi, ny_l),
            ("u", &s.u_min, &s.u_max, &f.u_lo, &f.u_hi, nu_m),
            ("du", &s.du_min, &s.du_max, &f.du_lo, &f.du_hi, nu_m),
        ] {
            for i in 0..len {
                let (a, b) = (pick(lo, flo, i), pick(hi, fhi, i));
                if a > b {
                    return Err(MpcError::Bounds {
                        what: format!("bound schedule {what}"),
                        index: i,
                        lower: a,
                        upper: b,
                    });
                }
            }
        }
        load(&mut self.y_lo, &s.y_min, &self.fixed.y_lo);
        load(&mut self.y_hi, &s.y_max, &self.fixed.y_hi);
        load(&mut self.u_lo, &s.u_min, &self.fixed.u_lo);
        load(&mut self.u_hi, &s.u_max, &self.fixed.u_hi);
        load(&mut self.du_lo, &s.du_min, &self.fixed.du_lo);
        load(&mut self.du_hi, &s.du_max, &self.fixed.du_hi);
        self.refresh_simple_bounds();
        Ok(())
    }

    /// Back to the static limits of the constraints.
    pub(crate) fn clear_bounds(&mut self) {
        self.y_lo.copy_from(&self.fixed.y_lo);
        self.y_hi.copy_from(&self.fixed.y_hi);
        self.u_lo.copy_from(&self.fixed.u_lo);
        self.u_hi.copy_from(&self.fixed.u_hi);
        self.du_lo.copy_from(&self.fixed.du_lo);
        self.du_hi.copy_from(&self.fixed.du_hi);
        self.refresh_simple_bounds();
    }

    /// With plain predictions the input limits are the variable bounds
    /// themselves (with `Ux != 0` they are recomputed every step).
    fn refresh_simple_bounds(&mut self) {
        if self.gu_identity && self.plain {
            self.lb.copy_from(&self.u_lo);
            self.ub.copy_from(&self.u_hi);
        }
    }
}
