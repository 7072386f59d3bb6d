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

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{dmatrix, DMatrix};

    const DT: f64 = 0.1;

    /// `L(z) = k / (z - a)`.
    fn lag(k: f64, a: f64) -> SisoDiscrete {
        SisoDiscrete::new(
            &dmatrix![a],
            &dmatrix![1.0],
            &dmatrix![k],
            &dmatrix![0.0],
            DT,
        )
        .unwrap()
    }

    /// `L(z) = k z^-n` as a delay line.
    fn delay(k: f64, n: usize) -> SisoDiscrete {
        let mut a = DMatrix::zeros(n, n);
        for i in 1..n {
            a[(i, i - 1)] = 1.0;
        }
        let mut b = DMatrix::zeros(n, 1);
        b[(0, 0)] = 1.0;
        let mut c = DMatrix::zeros(1, n);
        c[(0, n - 1)] = k;
        SisoDiscrete::new(&a, &b, &c, &dmatrix![0.0], DT).unwrap()
    }

    fn db(x: f64) -> f64 {
        20.0 * x.log10()
    }

    /// Phase margin of `k / (e^{j t} - a)` at the gain crossover
    /// `cos t = (1 + a^2 - k^2) / (2a)`: `180 - angle(e^{j t} - a)`.
    fn lag_phase_margin(k: f64, a: f64) -> (f64, f64) {
        let t = ((1.0 + a * a - k * k) / (2.0 * a)).acos();
        let pm = 180.0 - (t.sin()).atan2(t.cos() - a).to_degrees();
        (pm, t / DT)
    }

    #[test]
    fn nyquist_end_point_is_the_only_phase_crossover() {
        // k/(z - a), 0 < a < 1: the phase falls from 0 to -180 deg, reached
        // only at w = pi/dt, where L = -k/(1 + a). A crossing search alone
        // finds no gain margin here.
        let (k, a) = (1.2, 0.5);
        let m = margins(&lag(k, a), &FreqGrid::default()).unwrap();
        assert_eq!(m.gain_margins.len(), 1, "{m:?}");
        assert_eq!(m.gain_margins[0].omega, PI / DT);
        assert!((m.gain_margin_db - db((1.0 + a) / k)).abs() < 1e-12);
        let (pm, w) = lag_phase_margin(k, a);
        assert_eq!(m.phase_margins.len(), 1);
        assert!(
            (m.phase_margin_deg - pm).abs() < 1e-9,
            "{} vs {pm}",
            m.phase_margin_deg
        );
        assert!((m.phase_margin_omega.unwrap() - w).abs() < 1e-9 * w);
        assert!(m.closed_loop_stable);
    }

    #[test]
    fn unstable_plant_has_reduction_and_upper_margins() {
        // k/(z - 1.5), k = 1: closed-loop pole 0.5, stable for 0.5 < k < 2.5.
        // Phase crossovers at w = 0 (L = -2, GM = -6.02 dB, a reduction
        // margin) and at Nyquist (L = -0.4, GM = +7.96 dB).
        let (k, a) = (1.0, 1.5);
        let m = margins(&lag(k, a), &FreqGrid::default()).unwrap();
        assert_eq!(m.gain_margins.len(), 2, "{m:?}");
        assert_eq!(m.gain_margins[0].omega, 0.0);
        assert!((m.gain_margins[0].db - db((a - 1.0) / k)).abs() < 1e-12);
        assert!((m.gain_margins[1].db - db((a + 1.0) / k)).abs() < 1e-12);
        // The reported one is the smaller in magnitude: the reduction margin.
        assert!((m.gain_margin_db - db(0.5)).abs() < 1e-12);
        assert_eq!(m.gain_margin_omega, Some(0.0));
        let (pm, _) = lag_phase_margin(k, a);
        assert!(
            (m.phase_margin_deg - pm).abs() < 1e-9,
            "{} vs {pm}",
            m.phase_margin_deg
        );
        assert!((pm - 41.40962210927086).abs() < 1e-9);
        assert!(m.closed_loop_stable);
    }

    #[test]
    fn two_step_delay_crosses_at_quarter_sample_rate() {
        // 0.5 z^-2: phase -2 w dt = -180 at w = pi/(2 dt); |L| = 0.5 < 1, so no
        // gain crossover; L(-1) = +0.5 is not a crossover.
        let m = margins(&delay(0.5, 2), &FreqGrid::default()).unwrap();
        assert_eq!(m.gain_margins.len(), 1, "{m:?}");
        let w = PI / (2.0 * DT);
        assert!((m.gain_margins[0].omega - w).abs() < 1e-12 * w);
        assert!((m.gain_margin_db - db(2.0)).abs() < 1e-10);
        assert!(m.phase_margins.is_empty() && m.phase_margin_deg.is_infinite());
        assert!(m.closed_loop_stable);
        // Gain 2: unstable closed loop (z^2 = -2), margin -6.02 dB.
        let m = margins(&delay(2.0, 2), &FreqGrid::default()).unwrap();
        assert!((m.gain_margin_db + db(2.0)).abs() < 1e-10);
        assert!(!m.closed_loop_stable);
    }

    #[test]
    fn three_step_delay_has_interior_and_end_point_crossovers() {
        // 0.8 z^-3: -180 at w dt = pi/3 and -540 at w dt = pi (end point).
        let m = margins(&delay(0.8, 3), &FreqGrid::default()).unwrap();
        let w: Vec<f64> = m.gain_margins.iter().map(|g| g.omega * DT).collect();
        assert_eq!(w.len(), 2, "{m:?}");
        assert!((w[0] - PI / 3.0).abs() < 1e-12 && w[1] == PI);
        for g in &m.gain_margins {
            assert!((g.db - db(1.25)).abs() < 1e-10);
        }
        // Equal margins: the lower frequency is reported.
        assert_eq!(m.gain_margin_omega, Some(m.gain_margins[0].omega));
    }

    #[test]
    fn integrator_loop_with_pole_on_the_unit_circle() {
        // k/(z - 1): pole at w = 0 (no DC end point), phase -90 - w dt/2 deg
        // reaching -180 at Nyquist where L = -k/2: GM = 20 log10(2/k).
        // Gain crossover |e^{jt} - 1| = 2 sin(t/2) = k; PM = 90 - t/2 (deg).
        let k = 0.6;
        let m = margins(&lag(k, 1.0), &FreqGrid::default()).unwrap();
        assert_eq!(m.gain_margins.len(), 1);
        assert!((m.gain_margin_db - db(2.0 / k)).abs() < 1e-12);
        let t = 2.0 * (k / 2.0).asin();
        assert!((m.phase_margin_deg - (90.0 - t.to_degrees() / 2.0)).abs() < 1e-9);
    }
}
