//! Gain and phase margins of a single-input single-output discrete loop
//! `L(z)` under unit negative feedback (thesis 3.5.4, Fig 3-7).
//!
//! Crossings are bracketed on a dense logarithmic grid ([`FreqGrid`]) and
//! refined by bisection to about 1e-14 relative in frequency:
//! - phase crossovers, where `L` is real and negative (phase -180 mod 360),
//!   by sign changes of `Im L`;
//! - gain crossovers, where `|L| = 1`, by sign changes of `ln |L|`.
//!
//! The end points `w = 0` (`z = 1`) and the Nyquist frequency `w = pi/dt`
//! (`z = -1`) are checked separately: for real coefficients `L` is real
//! there, so a negative value is a phase crossover that a sign-change search
//! misses. Crossings between 0 and the first grid point are not searched.

use super::freq::{FreqGrid, SisoDiscrete};
use crate::error::Result;
use std::f64::consts::PI;

/// A gain margin: the loop gain can be multiplied by `10^(db/20)` before the
/// closed loop crosses the stability boundary at frequency `omega`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainMargin {
    /// `-20 log10 |L(e^{j omega dt})|` in dB at a phase crossover. Positive:
    /// the gain may rise by that much; negative (open-loop-unstable plants):
    /// a gain *reduction* margin, the gain may fall by that much.
    pub db: f64,
    /// Phase-crossover frequency in rad/s (0 and `pi/dt` included).
    pub omega: f64,
}

/// A phase margin: the extra phase lag that brings `L` to -1 at `omega`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhaseMargin {
    /// `180 + angle L` in degrees, wrapped to (-180, 180], at a gain
    /// crossover.
    pub deg: f64,
    /// Gain-crossover frequency (`|L| = 1`) in rad/s.
    pub omega: f64,
}

/// All margins of a loop and the single ones a report quotes.
#[derive(Debug, Clone, PartialEq)]
pub struct Margins {
    /// Every phase crossover in `[0, pi/dt]`, by increasing frequency.
    pub gain_margins: Vec<GainMargin>,
    /// Every gain crossover in `(0, pi/dt]`, by increasing frequency.
    pub phase_margins: Vec<PhaseMargin>,
    /// The reported gain margin in dB: of all `gain_margins`, the one with the
    /// smallest `|db|` (the crossing nearest to instability on a log scale,
    /// as MATLAB's `margin` reports), the lower frequency on a tie;
    /// `f64::INFINITY` if there is no phase crossover.
    pub gain_margin_db: f64,
    /// Frequency of the reported gain margin (rad/s), `None` if there is none.
    pub gain_margin_omega: Option<f64>,
    /// The reported phase margin in degrees: of all `phase_margins`, the one
    /// with the smallest `|deg|`, the lower frequency on a tie;
    /// `f64::INFINITY` if there is no gain crossover.
    pub phase_margin_deg: f64,
    /// Frequency of the reported phase margin (rad/s), `None` if there is none.
    pub phase_margin_omega: Option<f64>,
    /// Whether the closed loop `A - B (1 + D)^-1 C` is stable (spectral
    /// radius below 1). Margins describe distance to instability only when
    /// this is true.
    pub closed_loop_stable: bool,
}

/// Gain and phase margins of the loop `sys` (e.g.
/// [`SisoDiscrete::loop_transfer`], `L(z) = K0 Psi (zI - A)^-1 B`) under unit
/// negative feedback; see the module docs for the method and
/// [`Margins`] for how the reported single margins are chosen.
///
/// ```
/// use nalgebra::dmatrix;
/// use recede::analysis::{margins, FreqGrid, SisoDiscrete};
/// // L(z) = 0.5 z^-2: phase -180 deg at w dt = pi/2, gain margin 20 log10 2.
/// let l = SisoDiscrete::new(&dmatrix![0.0, 0.0; 1.0, 0.0], &dmatrix![1.0; 0.0],
///     &dmatrix![0.0, 0.5], &dmatrix![0.0], 0.1).unwrap();
/// let m = margins(&l, &FreqGrid::default()).unwrap();
/// assert!((m.gain_margin_db - 20.0 * 2f64.log10()).abs() < 1e-9);
/// assert!(m.phase_margin_deg.is_infinite());
/// ```
///
/// # Errors
/// [`crate::MpcError::Setting`] for an invalid grid,
/// [`crate::MpcError::Numerical`] if the closed-loop poles cannot be computed.
pub fn margins(sys: &SisoDiscrete, grid: &FreqGrid) -> Result<Margins> {
    let omegas = grid.omegas(sys.dt())?;
    let nyq = sys.nyquist();
    let vals: Vec<_> = omegas.iter().map(|&w| sys.eval_opt(w)).collect();

    // Phase crossovers: Im L = 0 with Re L < 0.
    let mut pc: Vec<f64> = Vec::new();
    if let Some(v) = sys.eval_opt(0.0) {
        if v.re < 0.0 {
            pc.push(0.0);
        }
    }
    let im = |w: f64| sys.eval_opt(w).map(|v| v.im);
    for (i, pair) in omegas.windows(2).enumerate() {
        let (Some(v0), Some(v1)) = (vals[i], vals[i + 1]) else {
            continue;
        };
        let root = if v0.im == 0.0 && i > 0 {
            Some(pair[0])
        } else if v0.im * v1.im < 0.0 {
            bisect(&im, pair[0], pair[1], v0.im)
        } else {
            None
        };
        if let Some(w) = root {
            if let Some(v) = sys.eval_opt(w) {
                if v.re < 0.0 && v.im.abs() <= 1e-6 * v.norm() {
                    pc.push(w);
                }
            }
        }
    }
    if let Some(v) = sys.eval_opt(nyq) {
        if v.re < 0.0 {
            pc.push(nyq);
        }
    }
    dedup(&mut pc);

    // Gain crossovers: ln |L| = 0.
    let mut gc: Vec<f64> = Vec::new();
    let lmag = |w: f64| sys.eval_opt(w).map(|v| v.norm().ln());
    for (i, pair) in omegas.windows(2).enumerate() {
        let (Some(v0), Some(v1)) = (vals[i], vals[i + 1]) else {
            continue;
        };
        let (s0, s1) = (v0.norm().ln(), v1.norm().ln());
        if s0 == 0.0 {
            gc.push(pair[0]);
        } else if s1 == 0.0 && i + 2 == omegas.len() {
            gc.push(pair[1]);
        } else if s0 * s1 < 0.0 {
            if let Some(w) = bisect(&lmag, pair[0], pair[1], s0) {
                gc.push(w);
            }
        }
    }
    dedup(&mut gc);

    let gain_margins: Vec<GainMargin> = pc
        .iter()
        .filter_map(|&w| {
            let v = sys.eval_opt(w)?;
            Some(GainMargin {
                db: -20.0 * v.norm().log10(),
                omega: w,
            })
        })
        .collect();
    let phase_margins: Vec<PhaseMargin> = gc
        .iter()
        .filter_map(|&w| {
            let v = sys.eval_opt(w)?;
            let mut deg = 180.0 + v.arg().to_degrees();
            if deg > 180.0 {
                deg -= 360.0;
            }
            Some(PhaseMargin { deg, omega: w })
        })
        .collect();

    // Smallest |margin|; `min_by` keeps the first (lowest frequency) on ties.
    let gm = gain_margins
        .iter()
        .min_by(|x, y| x.db.abs().total_cmp(&y.db.abs()));
    let pm = phase_margins
        .iter()
        .min_by(|x, y| x.deg.abs().total_cmp(&y.deg.abs()));
    let closed_loop_stable = match sys.closed_loop_a() {
        Some(acl) => super::spectral_radius(&acl)? < 1.0,
        None => false,
    };
    Ok(Margins {
        gain_margin_db: gm.map_or(f64::INFINITY, |g| g.db),
        gain_margin_omega: gm.map(|g| g.omega),
        phase_margin_deg: pm.map_or(f64::INFINITY, |p| p.deg),
        phase_margin_omega: pm.map(|p| p.omega),
        gain_margins,
        phase_margins,
        closed_loop_stable,
    })
}

/// Bisection for a sign change of `f` on `[lo, hi]`, `f(lo) = flo`.
/// Returns `None` if `f` is undefined (a pole) somewhere along the way.
fn bisect(f: &impl Fn(f64) -> Option<f64>, mut lo: f64, mut hi: f64, mut flo: f64) -> Option<f64> {
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if hi - lo <= 1e-15 * hi || mid <= lo || mid >= hi {
            break;
        }
        let fm = f(mid)?;
        if fm == 0.0 {
            return Some(mid);
        }
        if (fm < 0.0) == (flo < 0.0) {
            lo = mid;
            flo = fm;
        } else {
            hi = mid;
        }
    }
    Some(0.5 * (lo + hi))
}

/// Sorts and merges frequencies closer than 1e-9 relative (a root found both
/// by bracketing and as an end point).
fn dedup(w: &mut Vec<f64>) {
    w.sort_by(f64::total_cmp);
    w.dedup_by(|b, a| (*b - *a).abs() <= 1e-9 * a.abs().max(*b).max(PI * 1e-9));
}
