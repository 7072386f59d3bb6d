//! Axis ticks: where they go and how they are written.
//!
//! Rules, for every figure alike:
//! - linear axes: steps of 1, 2 or 5 times a power of ten; a tick is
//!   `k * step` for an integer `k`, so a tick at zero is exactly zero and
//!   floating-point noise (`-1.11e-16`) never becomes a label; all labels of
//!   an axis have the same number of decimals;
//! - logarithmic axes: decades, or 1-2-5 in each decade when fewer than
//!   three decades are shown; the decades are thinned (every 2nd, 5th, ...)
//!   until the labels fit;
//! - labels never collide: the step is the finest whose labels, with their
//!   measured widths (see [`text_width`]), leave a gap between neighbours.

use crate::numfmt::sig;

/// One tick: its value and its label.
#[derive(Debug, Clone, PartialEq)]
pub struct Tick {
    /// The value on the axis.
    pub value: f64,
    /// The label written at it.
    pub label: String,
}

/// The width of `text` in pixels at `size` px, estimated from the advance
/// widths of DejaVu Sans (the widest of the common sans-serif fonts, so the
/// estimate errs on the wide side for Arial, Helvetica or Liberation Sans).
pub fn text_width(text: &str, size: f64) -> f64 {
    let em: f64 = text
        .chars()
        .map(|c| match c {
            '0'..='9' => 0.636,
            '.' | ',' | ':' | ';' | '\'' | '|' | '!' => 0.32,
            ' ' => 0.32,
            '-' | '(' | ')' | '[' | ']' | '/' => 0.39,
            'i' | 'j' | 'l' => 0.28,
            'f' | 't' | 'r' => 0.41,
            'm' => 0.974,
            'w' => 0.818,
            'W' => 0.99,
            'M' => 0.863,
            'A'..='Z' => 0.72,
            'a'..='z' => 0.62,
            '+' | '=' | '<' | '>' | '~' => 0.838,
            '_' => 0.5,
            c if (c as u32) < 128 => 0.65,
            _ => 0.8,
        })
        .sum();
    em * size
}

/// Ticks of a linear axis over `[lo, hi]`, `length` px long. `horizontal`
/// axes need room for the label widths, vertical ones for the label height.
pub fn linear_ticks(lo: f64, hi: f64, length: f64, horizontal: bool, size: f64) -> Vec<Tick> {
    let span = hi - lo;
    if !(span > 0.0 && span.is_finite() && length > 0.0) {
        return Vec::new();
    }
    // Steps from fine to coarse: 1, 2, 5 x 10^e.
    let e0 = (span / 50.0).log10().floor() as i32;
    let mut last = Vec::new();
    for e in e0..e0 + 8 {
        for m in [1.0, 2.0, 5.0] {
            let step = m * 10f64.powi(e);
            let ticks = linear_at(lo, hi, step);
            if ticks.len() > 11 {
                continue;
            }
            if fits(&ticks, lo, hi, length, horizontal, size) {
                return ticks;
            }
            last = ticks;
        }
    }
    // Even the coarsest step does not fit: keep its ticks (two at most).
    last.truncate(2);
    last
}

/// The multiples of `step` in `[lo, hi]`, labelled with the decimals the
/// step needs.
fn linear_at(lo: f64, hi: f64, step: f64) -> Vec<Tick> {
    let k0 = (lo / step - 1e-9).ceil() as i64;
    let k1 = (hi / step + 1e-9).floor() as i64;
    if k1 < k0 || k1 - k0 > 1000 {
        return Vec::new();
    }
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    let big = lo.abs().max(hi.abs());
    let sci = big >= 1e6 || step < 1e-4;
    (k0..=k1)
        .map(|k| {
            let value = k as f64 * step;
            let label = if k == 0 {
                "0".to_string()
            } else if sci {
                // Enough significant digits to tell neighbours apart.
                let digits = (value.abs().log10().floor() - step.log10().floor()) as usize + 1;
                sig(value, digits.clamp(1, 6))
            } else {
                format!("{value:.decimals$}")
            };
            Tick { value, label }
        })
        .collect()
}

/// Whether the labels fit without touching: neighbours are at least their
/// half-widths (or one label height) plus a gap apart.
fn fits(ticks: &[Tick], lo: f64, hi: f64, length: f64, horizontal: bool, size: f64) -> bool {
    let px = |v: f64| (v - lo) / (hi - lo) * length;
    fits_px(ticks, px, horizontal, size)
}

fn fits_px(ticks: &[Tick], px: impl Fn(f64) -> f64, horizontal: bool, size: f64) -> bool {
    let gap = 0.8 * size;
    ticks.windows(2).all(|w| {
        let d = (px(w[1].value) - px(w[0].value)).abs();
        let need = if horizontal {
            0.5 * (text_width(&w[0].label, size) + text_width(&w[1].label, size)) + gap
        } else {
            2.0 * size
        };
        d >= need
    })
}

/// The label of a value on a log axis.
fn log_label(v: f64) -> String {
    sig(v, 3)
}

/// The tick values of a log axis over `[lo, hi]` with the mantissas `ms`
/// in every `every`-th decade.
fn log_at(lo: f64, hi: f64, ms: &[f64], every: i32) -> Vec<Tick> {
    let (d0, d1) = (lo.log10().floor() as i32, hi.log10().ceil() as i32);
    let mut out = Vec::new();
    for d in d0..=d1 {
        if d.rem_euclid(every) != 0 {
            continue;
        }
        for &m in ms {
            // Round to 12 significant digits: 3 * 10^-2 is written 0.03, not 0.030000000000000002.
            let v = m * 10f64.powi(d);
            let v = format!("{v:.11e}").parse().unwrap_or(v);
            if v >= lo * (1.0 - 1e-9) && v <= hi * (1.0 + 1e-9) {
                out.push(Tick {
                    value: v,
                    label: log_label(v),
                });
            }
        }
    }
    out
}

/// The candidate tick sets of a log axis, densest first.
fn log_sets(lo: f64, hi: f64) -> Vec<(Vec<f64>, i32)> {
    let decades = hi.log10() - lo.log10();
    let mut sets = Vec::new();
    if decades < 3.0 {
        sets.push((vec![1.0, 2.0, 5.0], 1));
    }
    for every in [1, 2, 5, 10, 20, 50] {
        sets.push((vec![1.0], every));
    }
    sets
}

/// The range `[lo, hi]` widened to the nearest ticks of the densest tick
/// set of a log axis whose labels fit, and those ticks. Widening stops at
/// the next 1-2-5 value or decade, so the labelled ticks enclose the data.
pub fn log_ticks(
    lo: f64,
    hi: f64,
    length: f64,
    horizontal: bool,
    size: f64,
) -> (f64, f64, Vec<Tick>) {
    if !(lo > 0.0 && hi > lo && hi.is_finite() && length > 0.0) {
        return (lo, hi, Vec::new());
    }
    for (ms, every) in log_sets(lo, hi) {
        // The enclosing ticks of this set (one decade-set step beyond at most).
        let all = log_at(lo / 10f64.powi(every), hi * 10f64.powi(every), &ms, every);
        let below = all.iter().rev().find(|t| t.value <= lo * (1.0 + 1e-9));
        let above = all.iter().find(|t| t.value >= hi * (1.0 - 1e-9));
        let (Some(a), Some(b)) = (below, above) else {
            continue;
        };
        let (a, b) = (a.value, b.value);
        let ticks = log_at(a, b, &ms, every);
        if ticks.len() < 2 || ticks.len() > 12 {
            continue;
        }
        let px = |v: f64| (v.log10() - a.log10()) / (b.log10() - a.log10()) * length;
        if fits_px(&ticks, px, horizontal, size) {
            return (a, b, ticks);
        }
    }
    // Nothing fits (a very short axis): the two ends.
    (
        lo,
        hi,
        vec![
            Tick {
                value: lo,
                label: log_label(lo),
            },
            Tick {
                value: hi,
                label: log_label(hi),
            },
        ],
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn labels(t: &[Tick]) -> Vec<&str> {
        t.iter().map(|t| t.label.as_str()).collect()
    }

    #[test]
    fn linear_ticks_are_round_and_noise_free() {
        let t = linear_ticks(-1.11e-16 - 0.5, 1.0, 400.0, true, 14.0);
        assert_eq!(
            labels(&t),
            ["-0.4", "-0.2", "0", "0.2", "0.4", "0.6", "0.8", "1.0"]
        );
        let t = linear_ticks(0.0, 100.0, 600.0, true, 14.0);
        assert_eq!(
            labels(&t),
            ["0", "10", "20", "30", "40", "50", "60", "70", "80", "90", "100"]
        );
        // A short axis thins the labels.
        let t = linear_ticks(0.0, 100.0, 120.0, true, 14.0);
        assert!(t.len() <= 3, "{:?}", labels(&t));
        let t = linear_ticks(1.0e-6, 5.0e-6, 300.0, false, 14.0);
        assert!(labels(&t).contains(&"2e-6"), "{:?}", labels(&t));
    }

    #[test]
    fn log_ticks_use_decades_or_1_2_5_and_enclose_the_data() {
        let (a, b, t) = log_ticks(8.0, 180.0, 350.0, true, 14.0);
        assert_eq!(labels(&t), ["5", "10", "20", "50", "100", "200"]);
        assert!(a <= 8.0 && b >= 180.0);
        let (_, _, t) = log_ticks(0.008, 0.55, 300.0, true, 14.0);
        assert!(
            labels(&t).contains(&"0.01") && labels(&t).contains(&"0.1"),
            "{:?}",
            labels(&t)
        );
        let (_, _, t) = log_ticks(1e-12, 1.0, 250.0, false, 14.0);
        assert!(t.len() >= 3 && t.len() <= 8, "{:?}", labels(&t));
    }
}
