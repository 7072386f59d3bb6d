//! Look-ahead sensitivity of Table 9.1 - wind assumptions, paired differences.

use super::*;

/// How a [`Variant`] changes what the NMPC guidance sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum WindAssumption {
    /// As the study flies it: the LIDAR preview, zero wind without LIDAR.
    AsIs,
    /// Without LIDAR the predictor holds the current wind over the horizon
    /// (instead of zero wind).
    HeldWithoutLidar,
    /// The heading reference (9.1) uses the mean of the LIDAR preview
    /// instead of the current wind.
    HeadingFromPreview,
}

/// A guidance wrapper that rewrites the wind handed to the NMPC guidance.
pub(super) struct Assumed {
    pub(super) inner: Box<dyn recede_sim::parafoil::Guidance>,
    pub(super) how: WindAssumption,
    pub(super) held: recede_plants::wind::WindProfile,
}

impl recede_sim::parafoil::Guidance for Assumed {
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn applied(&self) -> usize {
        self.inner.applied()
    }
    fn command(
        &mut self,
        t: f64,
        x: &[f64],
        wind_now: [f64; 2],
        preview: &recede_plants::wind::WindProfile,
        u: &mut [f64],
    ) -> recede::Result<()> {
        match self.how {
            WindAssumption::HeldWithoutLidar if preview.altitudes().is_empty() => {
                // One sample: WindProfile::at holds it at every altitude.
                self.held.clear();
                self.held.push(0.0, wind_now[0], wind_now[1]);
                self.inner.command(t, x, wind_now, &self.held, u)
            }
            WindAssumption::HeadingFromPreview if !preview.altitudes().is_empty() => {
                let n = preview.north().len() as f64;
                let mean = [
                    preview.north().iter().sum::<f64>() / n,
                    preview.east().iter().sum::<f64>() / n,
                ];
                self.inner.command(t, x, mean, preview, u)
            }
            _ => self.inner.command(t, x, wind_now, preview, u),
        }
    }
}

/// Flies the cases of `study` with `lidar` on or off under `guidance` and
/// `how`; returns the misses (ft) per look-ahead of [`LOOK_AHEADS`], each in
/// drop-point order.
pub(super) fn fly_variant(
    study: &recede_sim::parafoil::study::Study,
    guidance: GuidanceSpec,
    how: WindAssumption,
    lidar: bool,
) -> Result<Vec<Vec<f64>>> {
    use rayon::prelude::*;
    let cases: Vec<_> = study
        .cases
        .iter()
        .filter(|c| c.lidar.enabled == lidar)
        .collect();
    let flown: Vec<(f64, usize, f64)> = cases
        .par_iter()
        .map(|c| -> Result<(f64, usize, f64)> {
            let inner = guidance.build(&study.parafoil, c.lidar.look_ahead)?;
            let mut g = Assumed {
                inner,
                how,
                held: recede_plants::wind::WindProfile::with_capacity(1),
            };
            let r = recede_sim::parafoil::fly(
                &study.parafoil,
                &study.winds[c.wind].profile,
                c.start,
                c.lidar,
                c.seed,
                &mut g,
                recede_sim::parafoil::DropSettings::default(),
            )?;
            Ok((c.lidar.look_ahead, c.point, r.miss()))
        })
        .collect::<Result<_>>()?;
    Ok(per_look_ahead(&flown))
}

/// Groups `(look_ahead, point, miss)` by look-ahead, each in point order.
pub(super) fn per_look_ahead(flown: &[(f64, usize, f64)]) -> Vec<Vec<f64>> {
    LOOK_AHEADS
        .iter()
        .map(|&l| {
            let mut v: Vec<(usize, f64)> = flown
                .iter()
                .filter(|f| f.0 == l)
                .map(|f| (f.1, f.2))
                .collect();
            v.sort_by_key(|p| p.0);
            v.into_iter().map(|p| p.1).collect()
        })
        .collect()
}

pub(super) fn mean_of(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len().max(1) as f64
}

/// Mean and standard error of the paired difference `b - a` (same drops).
pub(super) fn paired(a: &[f64], b: &[f64]) -> (f64, f64) {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let m = mean_of(&d);
    let n = d.len() as f64;
    let var = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, (var / n).sqrt())
}

/// The variants of the look-ahead sensitivity: name, guidance, wind
/// assumption, and whether they fly with LIDAR, without, or both.
pub(super) fn sensitivity_variants() -> Vec<(&'static str, GuidanceSpec, WindAssumption, Vec<bool>)>
{
    let nmpc = |f: &dyn Fn(&mut NmpcGuidanceSettings)| {
        let mut s = NmpcGuidanceSettings::default();
        f(&mut s);
        GuidanceSpec::Nmpc(s)
    };
    vec![
        (
            "no LIDAR: predictor holds the current wind (default: zero wind)",
            nmpc(&|_| {}),
            WindAssumption::HeldWithoutLidar,
            vec![false],
        ),
        (
            "LIDAR: heading reference from the mean previewed wind (default: current wind)",
            nmpc(&|_| {}),
            WindAssumption::HeadingFromPreview,
            vec![true],
        ),
        (
            "no terminal weight near the ground (q_terminal = q; default (9.5))",
            nmpc(&|s| s.q_terminal = s.q),
            WindAssumption::AsIs,
            vec![false, true],
        ),
        (
            "Legendre round(l/4) (default round(l/2))",
            nmpc(&|s| s.basis_divisor = 4.0),
            WindAssumption::AsIs,
            vec![false, true],
        ),
    ]
}

/// The Table 9.1 look-ahead sensitivity on the scaled profiles: the paired
/// standard errors of the default's trends, and the mean miss under each
/// variant of [`sensitivity_variants`].
pub(super) fn look_ahead_sensitivity(
    mut e: Experiment,
    study: &recede_sim::parafoil::study::Study,
    records: &[recede_sim::parafoil::study::DropRecord],
) -> Result<Experiment> {
    let by = |lidar: bool| -> Vec<Vec<f64>> {
        let flown: Vec<(f64, usize, f64)> = records
            .iter()
            .filter(|r| r.case.lidar.enabled == lidar)
            .map(|r| (r.case.lidar.look_ahead, r.case.point, r.result.miss()))
            .collect();
        per_look_ahead(&flown)
    };
    let fmt_means = |m: &[Vec<f64>]| -> Vec<String> {
        m.iter().map(|v| format!("{:.1}", mean_of(v))).collect()
    };
    let trend = |m: &[Vec<f64>]| -> String {
        let steps: Vec<String> = [(0, 1), (1, 2)]
            .iter()
            .map(|&(a, b)| {
                let (d, se) = paired(&m[a], &m[b]);
                format!("{d:+.0} \u{b1} {se:.0}")
            })
            .collect();
        steps.join(", ")
    };
    // Whether the paired steps have the thesis's signs (no LIDAR: growing,
    // LIDAR: falling) and how many of them exceed two standard errors.
    let judge = |m: &[Vec<f64>], lidar: bool| -> (bool, usize) {
        let steps = [paired(&m[0], &m[1]), paired(&m[1], &m[2])];
        let signs = steps
            .iter()
            .all(|s| if lidar { s.0 < 0.0 } else { s.0 > 0.0 });
        let resolved = steps.iter().filter(|s| s.0.abs() > 2.0 * s.1).count();
        (signs, resolved)
    };
    let mut findings: Vec<String> = Vec::new();
    let mut ses: Vec<f64> = Vec::new();
    let mut rows = Vec::new();
    for (lidar, key) in [(false, "no_lidar"), (true, "lidar")] {
        let m = by(lidar);
        let (signs, resolved) = judge(&m, lidar);
        findings.push(format!(
            "default, {}: thesis trend {}, {resolved} of 2 steps beyond 2 standard errors",
            if lidar { "LIDAR" } else { "no LIDAR" },
            if signs { "followed" } else { "not followed" }
        ));
        ses.extend([paired(&m[0], &m[1]).1, paired(&m[1], &m[2]).1]);
        let steps: Vec<(f64, f64)> = [(0, 1), (1, 2)]
            .iter()
            .map(|&(a, b)| paired(&m[a], &m[b]))
            .collect();
        e = e
            .value(
                format!("{key}_scaled_step_ft"),
                nums(&steps.iter().map(|s| s.0).collect::<Vec<_>>()),
            )
            .value(
                format!("{key}_scaled_step_se_ft"),
                nums(&steps.iter().map(|s| s.1).collect::<Vec<_>>()),
            );
        let mut row = vec![
            "default (docs/models.md \u{a7}3)".to_string(),
            if lidar { "yes" } else { "no" }.to_string(),
        ];
        row.extend(fmt_means(&m));
        row.push(trend(&m));
        rows.push(row);
    }
    let mut sens = serde_json::Map::new();
    for (name, guidance, how, lidars) in sensitivity_variants() {
        for lidar in lidars {
            let m = fly_variant(study, guidance.clone(), how, lidar)?;
            let (signs, resolved) = judge(&m, lidar);
            findings.push(format!(
                "{name}, {}: thesis trend {}, {resolved} of 2 steps beyond 2 standard errors",
                if lidar { "LIDAR" } else { "no LIDAR" },
                if signs { "followed" } else { "not followed" }
            ));
            let means: Vec<f64> = m.iter().map(|v| mean_of(v)).collect();
            sens.insert(
                format!("{name} | {}", if lidar { "LIDAR" } else { "no LIDAR" }),
                nums(&means),
            );
            let mut row = vec![
                name.to_string(),
                if lidar { "yes" } else { "no" }.to_string(),
            ];
            row.extend(fmt_means(&m));
            row.push(trend(&m));
            rows.push(row);
        }
    }
    e = e.value("look_ahead_sensitivity_scaled", Value::Object(sens));
    let mut thesis_row = |lidar: bool, v: [f64; 3]| {
        let mut row = vec![
            "thesis Table 9.1".to_string(),
            if lidar { "yes" } else { "no" }.to_string(),
        ];
        row.extend(v.iter().map(|x| format!("{x:.1}")));
        row.push(format!("{:+.0}, {:+.0}", v[1] - v[0], v[2] - v[1]));
        rows.push(row);
    };
    thesis_row(false, THESIS_NO_LIDAR);
    thesis_row(true, THESIS_LIDAR);
    let (se_lo, se_hi) = ses
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &x| (a.min(x), b.max(x)));
    e = e.note(format!(
        "Look-ahead sensitivity (issue 16; table below, measured profiles scaled to 7.1 ft/s). The \
         steps of the mean miss from L = 100 to 200 to 300 ft are paired differences over the same \
         32 drop points; their standard errors are {se_lo:.0}-{se_hi:.0} ft, and the thesis's \
         steps (19-37 ft, 32 drops too) are {:.1}-{:.1} of those standard errors: that is how \
         well 32 drops resolve a trend with L. Variants, one change each from the default: {}. \
         The default is \
         kept: it is the controller docs/models.md \u{a7}3 reads from the thesis (zero wind \
         without LIDAR, the current wind in the heading reference, the terminal weight (9.5), \
         round(l/2) coefficients), and a variant is adopted only if the thesis text supports it.",
        19.0 / se_hi,
        37.0 / se_lo,
        findings.join("; ")
    ));
    Ok(e.table(Table {
        caption: "Look-ahead sensitivity, measured profiles scaled to 7.1 ft/s (32 drops per cell): \
                  mean miss (ft) and the paired steps 100 -> 200 -> 300 ft (mean \u{b1} standard error \
                  over the same 32 drop points)"
            .into(),
        header: [
            "variant",
            "LIDAR",
            "L = 100 ft",
            "L = 200 ft",
            "L = 300 ft",
            "steps (ft)",
        ]
        .map(String::from)
        .to_vec(),
        rows,
    }))
}
