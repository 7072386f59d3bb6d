//! The `[reference]` table: constant, a schedule of steps, piecewise-linear
//! breakpoints (ramps), or a CSV file of samples; and the `[bounds]`
//! table, limits that change with time (per-step limits over the horizon).

use super::doc::Doc;
use super::limits::Limits;
use super::plant::read_bounded;
use crate::error::Result;
use crate::sim::{Constant, Reference};
use recede::linear::{BoundSchedule, LinearMpc};
use recede::{ControlOutput, Controller};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The output reference (ny values per time).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ReferenceSpec {
    /// Constant reference (default zero); with `schedule`, the value before
    /// the first step.
    #[serde(default)]
    pub value: Option<Vec<f64>>,
    /// Steps: from time `t` on the reference is `value`.
    #[serde(default)]
    pub schedule: Option<Vec<TimedValue>>,
    /// Breakpoints of a piecewise-linear reference (ramps between them,
    /// held before the first and after the last).
    #[serde(default)]
    pub points: Option<Vec<TimedValue>>,
    /// A CSV file of samples (relative to the scenario file): a header
    /// `t,<one column per output>` and rows with increasing `t`; linear
    /// interpolation between rows, held outside.
    #[serde(default)]
    pub file: Option<PathBuf>,
}

/// A time and a reference value.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedValue {
    /// Time (s).
    pub t: f64,
    /// The reference (ny).
    pub value: Vec<f64>,
}

/// A piecewise-constant reference: `steps[i].1` from `steps[i].0` on, `initial` before.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    /// Before the first step.
    pub initial: Vec<f64>,
    /// `(start time, value)`, sorted by time.
    pub steps: Vec<(f64, Vec<f64>)>,
}

impl Reference for Schedule {
    fn at(&self, t: f64, r: &mut [f64]) {
        let v = self
            .steps
            .iter()
            .rev()
            .find(|(t0, _)| t >= *t0)
            .map_or(&self.initial, |(_, v)| v);
        r.copy_from_slice(v);
    }
}

/// A piecewise-linear reference through `(t_i, v_i)` (times non-decreasing,
/// at least one point), held before the first and after the last.
#[derive(Debug, Clone, PartialEq)]
pub struct PiecewiseLinear {
    /// Breakpoint times.
    pub t: Vec<f64>,
    /// Values (one vector per breakpoint).
    pub v: Vec<Vec<f64>>,
}

impl Reference for PiecewiseLinear {
    fn at(&self, t: f64, r: &mut [f64]) {
        let n = self.t.len();
        // Index of the first breakpoint after t (binary search: O(log n)).
        let k = self.t.partition_point(|&ti| ti <= t);
        if k == 0 {
            r.copy_from_slice(&self.v[0]);
        } else if k == n {
            r.copy_from_slice(&self.v[n - 1]);
        } else {
            let (t0, t1) = (self.t[k - 1], self.t[k]);
            let w = if t1 > t0 { (t - t0) / (t1 - t0) } else { 1.0 };
            for (i, ri) in r.iter_mut().enumerate() {
                *ri = self.v[k - 1][i] + w * (self.v[k][i] - self.v[k - 1][i]);
            }
        }
    }
}

fn check_points(
    doc: &Doc<'_>,
    key: &str,
    pts: &[TimedValue],
    ny: usize,
    limits: &Limits,
) -> Result<()> {
    if pts.is_empty() {
        return Err(doc.error(key, "needs at least one entry"));
    }
    if pts.len() as u64 > limits.max_reference_rows {
        return Err(doc.error(
            key,
            format!("{} entries, more than limits.max_reference_rows", pts.len()),
        ));
    }
    for (i, p) in pts.iter().enumerate() {
        let k = format!("{key}[{i}]");
        if !p.t.is_finite() || (i > 0 && p.t < pts[i - 1].t) {
            return Err(doc.error(
                &format!("{k}.t"),
                format!("times must be finite and non-decreasing, got {}", p.t),
            ));
        }
        if p.value.len() != ny {
            return Err(doc.error(
                &format!("{k}.value"),
                format!(
                    "expected {ny} values (one per output), got {}",
                    p.value.len()
                ),
            ));
        }
        if p.value.iter().any(|v| !v.is_finite()) {
            return Err(doc.error(&format!("{k}.value"), "values must be finite"));
        }
    }
    Ok(())
}

fn read_reference_csv(
    path: &Path,
    ny: usize,
    max_rows: u64,
) -> std::result::Result<PiecewiseLinear, String> {
    let text = read_bounded(path)?;
    let mut lines = text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.trim_start().starts_with('#'));
    let Some((_, header)) = lines.next() else {
        return Err(format!(
            "{}: empty file (expected a header `t,...`)",
            path.display()
        ));
    };
    let cols: Vec<&str> = header.split(',').map(str::trim).collect();
    if cols.first() != Some(&"t") || cols.len() != ny + 1 {
        return Err(format!(
            "{}:1: the header must be `t` and {ny} output column(s), got `{header}`",
            path.display()
        ));
    }
    let (mut t, mut v) = (Vec::new(), Vec::new());
    for (i, line) in lines {
        if t.len() as u64 >= max_rows {
            return Err(format!(
                "{}: more than limits.max_reference_rows = {max_rows} rows",
                path.display()
            ));
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        if fields.len() != ny + 1 {
            return Err(format!(
                "{}:{}: {} fields, expected {}",
                path.display(),
                i + 1,
                fields.len(),
                ny + 1
            ));
        }
        let mut row = Vec::with_capacity(ny + 1);
        for (j, f) in fields.iter().enumerate() {
            match f.parse::<f64>() {
                Ok(x) if x.is_finite() => row.push(x),
                _ => {
                    return Err(format!(
                        "{}:{}: column {} ({}): `{f}` is not a finite number",
                        path.display(),
                        i + 1,
                        j + 1,
                        cols[j]
                    ))
                }
            }
        }
        if let Some(&last) = t.last() {
            if row[0] < last {
                return Err(format!(
                    "{}:{}: t = {} is before the previous row",
                    path.display(),
                    i + 1,
                    row[0]
                ));
            }
        }
        t.push(row[0]);
        v.push(row[1..].to_vec());
    }
    if t.is_empty() {
        return Err(format!("{}: no rows after the header", path.display()));
    }
    Ok(PiecewiseLinear { t, v })
}

impl ReferenceSpec {
    /// What kind of reference this is (for `recede check`).
    pub fn describe(&self) -> String {
        match (&self.schedule, &self.points, &self.file) {
            (Some(s), _, _) => format!("{} step(s)", s.len()),
            (_, Some(p), _) => format!("piecewise linear through {} point(s)", p.len()),
            (_, _, Some(f)) => format!("samples from {}", f.display()),
            _ => match &self.value {
                Some(v) => format!("constant {v:?}"),
                None => "zero".into(),
            },
        }
    }

    /// The reference for `ny` outputs; files relative to `base`.
    ///
    /// # Errors
    /// [`crate::SimError::Scenario`] at the offending key.
    pub fn build(
        &self,
        doc: &Doc<'_>,
        ny: usize,
        base: &Path,
        limits: &Limits,
    ) -> Result<Box<dyn Reference>> {
        let given = [
            self.schedule.is_some(),
            self.points.is_some(),
            self.file.is_some(),
        ];
        if given.iter().filter(|g| **g).count() > 1 {
            return Err(doc.error("reference", "give at most one of schedule, points and file"));
        }
        if self.value.is_some() && (self.points.is_some() || self.file.is_some()) {
            return Err(doc.error(
                "reference.value",
                "`value` goes with a constant or a schedule, not with points or file",
            ));
        }
        let initial = self.value.clone().unwrap_or_else(|| vec![0.0; ny]);
        if initial.len() != ny {
            return Err(doc.error(
                "reference.value",
                format!(
                    "expected {ny} values (one per output), got {}",
                    initial.len()
                ),
            ));
        }
        if initial.iter().any(|v| !v.is_finite()) {
            return Err(doc.error("reference.value", "values must be finite"));
        }
        if let Some(steps) = &self.schedule {
            check_points(doc, "reference.schedule", steps, ny, limits)?;
            return Ok(Box::new(Schedule {
                initial,
                steps: steps.iter().map(|s| (s.t, s.value.clone())).collect(),
            }));
        }
        if let Some(pts) = &self.points {
            check_points(doc, "reference.points", pts, ny, limits)?;
            return Ok(Box::new(PiecewiseLinear {
                t: pts.iter().map(|p| p.t).collect(),
                v: pts.iter().map(|p| p.value.clone()).collect(),
            }));
        }
        if let Some(f) = &self.file {
            let r = read_reference_csv(&base.join(f), ny, limits.max_reference_rows)
                .map_err(|e| doc.error("reference.file", e))?;
            return Ok(Box::new(r));
        }
        Ok(Box::new(Constant(initial)))
    }
}

/// The `[bounds]` table: limits that change with time, passed to the
/// controller over its horizon each step (like the reference schedule).
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoundsSpec {
    /// From time `t` on the limits of the entry hold (times non-decreasing);
    /// before the first entry the static `[controller.constraints]` ones.
    pub schedule: Vec<TimedBounds>,
}

/// One entry of a bound schedule: from `t` on, these limits (a key left
/// out keeps the static limit of `[controller.constraints]`; `-inf`/`inf`
/// for none).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimedBounds {
    /// Time (s).
    pub t: f64,
    /// Output lower limits (ny).
    #[serde(default)]
    pub y_min: Option<Vec<f64>>,
    /// Output upper limits (ny).
    #[serde(default)]
    pub y_max: Option<Vec<f64>>,
    /// Input lower limits (nu).
    #[serde(default)]
    pub u_min: Option<Vec<f64>>,
    /// Input upper limits (nu).
    #[serde(default)]
    pub u_max: Option<Vec<f64>>,
}

/// A checked bound schedule in the controller's coordinates: per entry the
/// full limits `[y_min, y_max, u_min, u_max]` (static ones filled in).
#[derive(Debug, Clone, PartialEq)]
pub struct BoundSteps {
    /// `(start time, [y_min (ny), y_max (ny), u_min (nu), u_max (nu)])`.
    pub steps: Vec<(f64, [Vec<f64>; 4])>,
    /// The static limits `[y_min, y_max, u_min, u_max]` (before the first entry).
    pub fixed: [Vec<f64>; 4],
}

impl BoundsSpec {
    /// Checks the schedule for `ny` outputs and `nu` inputs and fills in the
    /// static limits `fixed` (`[y_min, y_max, u_min, u_max]`, infinite where
    /// none); `op` (`[y_op, u_op]`) is subtracted from every limit.
    ///
    /// # Errors
    /// [`crate::SimError::Scenario`] at the offending key.
    pub fn build(
        &self,
        doc: &Doc<'_>,
        (ny, nu): (usize, usize),
        fixed: [Vec<f64>; 4],
        op: [&[f64]; 2],
        limits: &Limits,
    ) -> Result<BoundSteps> {
        let pts = &self.schedule;
        if pts.is_empty() {
            return Err(doc.error("bounds.schedule", "needs at least one entry"));
        }
        if pts.len() as u64 > limits.max_reference_rows {
            return Err(doc.error(
                "bounds.schedule",
                format!("{} entries, more than limits.max_reference_rows", pts.len()),
            ));
        }
        let mut steps = Vec::with_capacity(pts.len());
        for (i, p) in pts.iter().enumerate() {
            let k = format!("bounds.schedule[{i}]");
            if !p.t.is_finite() || (i > 0 && p.t < pts[i - 1].t) {
                return Err(doc.error(
                    &format!("{k}.t"),
                    format!("times must be finite and non-decreasing, got {}", p.t),
                ));
            }
            let mut full: [Vec<f64>; 4] = fixed.clone();
            for (j, (name, given, n)) in [
                ("y_min", &p.y_min, ny),
                ("y_max", &p.y_max, ny),
                ("u_min", &p.u_min, nu),
                ("u_max", &p.u_max, nu),
            ]
            .into_iter()
            .enumerate()
            {
                let Some(v) = given else { continue };
                if v.len() != n {
                    return Err(doc.error(
                        &format!("{k}.{name}"),
                        format!("expected {n} values, got {}", v.len()),
                    ));
                }
                if v.iter().any(|x| x.is_nan()) {
                    return Err(doc.error(&format!("{k}.{name}"), "NaN is never a limit"));
                }
                let o = op[j / 2];
                full[j] = v
                    .iter()
                    .enumerate()
                    .map(|(c, x)| x - o.get(c).copied().unwrap_or(0.0))
                    .collect();
            }
            for (lo, hi, name) in [(0, 1, "y"), (2, 3, "u")] {
                if let Some(c) = (0..full[lo].len()).find(|&c| full[lo][c] > full[hi][c]) {
                    return Err(doc.error(
                        &k,
                        format!(
                            "{name}_min[{c}] = {} is above {name}_max[{c}] = {}",
                            full[lo][c], full[hi][c]
                        ),
                    ));
                }
            }
            steps.push((p.t, full));
        }
        Ok(BoundSteps { steps, fixed })
    }
}

impl BoundSteps {
    /// The limits `[y_min, y_max, u_min, u_max]` in force at `t`.
    pub fn at(&self, t: f64) -> &[Vec<f64>; 4] {
        self.steps
            .iter()
            .rev()
            .find(|(t0, _)| t >= *t0)
            .map_or(&self.fixed, |(_, v)| v)
    }

    /// The channels that are limited somewhere in the schedule (finite on
    /// either side): `(outputs, inputs)`, for `Constraints::per_step`.
    pub fn channels(&self) -> (Vec<usize>, Vec<usize>) {
        let any = |j: usize, c: usize| {
            self.steps
                .iter()
                .any(|(_, v)| v[j][c].is_finite() || v[j + 1][c].is_finite())
        };
        let ny = self.fixed[0].len();
        let nu = self.fixed[2].len();
        (
            (0..ny).filter(|&c| any(0, c)).collect(),
            (0..nu).filter(|&c| any(2, c)).collect(),
        )
    }

    /// Fills `b` (full fields: `l·ny` outputs, `m·nu` inputs) for the step
    /// at `t` with sample time `dt`: predicted step `k` gets the limits in
    /// force at `t + k dt`. Does not allocate.
    pub fn fill(&self, t: f64, dt: f64, b: &mut BoundSchedule) {
        let ny = self.fixed[0].len();
        let nu = self.fixed[2].len();
        for k in 0..b.y_min.len() / ny.max(1) {
            let v = self.at(t + k as f64 * dt);
            b.y_min[k * ny..(k + 1) * ny].copy_from_slice(&v[0]);
            b.y_max[k * ny..(k + 1) * ny].copy_from_slice(&v[1]);
        }
        for k in 0..b.u_min.len() / nu.max(1) {
            let v = self.at(t + k as f64 * dt);
            b.u_min[k * nu..(k + 1) * nu].copy_from_slice(&v[2]);
            b.u_max[k * nu..(k + 1) * nu].copy_from_slice(&v[3]);
        }
    }
}

/// A linear controller whose limits follow a [`BoundSteps`] schedule: each
/// step it passes the limits over the horizon, then controls.
pub struct Scheduled {
    inner: LinearMpc,
    steps: BoundSteps,
    schedule: BoundSchedule,
}

impl Scheduled {
    /// Wraps `inner` (horizon `l`, control horizon `m`), built with the
    /// channels of [`BoundSteps::channels`] in `Constraints::per_step`.
    pub fn new(inner: LinearMpc, m: usize, steps: BoundSteps) -> Self {
        let (l, nu, ny) = (inner.horizon(), inner.nu(), inner.ny());
        let mut schedule = BoundSchedule::unbounded(l, m, nu, ny);
        schedule.du_min.clear();
        schedule.du_max.clear();
        Scheduled {
            inner,
            steps,
            schedule,
        }
    }
}

impl Controller for Scheduled {
    fn nx(&self) -> usize {
        self.inner.nx()
    }
    fn nu(&self) -> usize {
        self.inner.nu()
    }
    fn ny(&self) -> usize {
        self.inner.ny()
    }
    fn horizon(&self) -> usize {
        self.inner.horizon()
    }
    fn dt(&self) -> f64 {
        self.inner.dt()
    }
    fn applied(&self) -> usize {
        self.inner.applied()
    }
    fn control(
        &mut self,
        t: f64,
        x: &[f64],
        reference: &[f64],
        disturbance: &[f64],
    ) -> recede::Result<ControlOutput<'_>> {
        self.steps.fill(t, self.inner.dt(), &mut self.schedule);
        self.inner.set_bounds(&self.schedule)?;
        self.inner.control(t, x, reference, disturbance)
    }
    fn reset(&mut self) {
        self.inner.reset();
    }
    fn last_qp(&self) -> Option<recede::linear::QpView<'_>> {
        self.inner.last_qp()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn piecewise_linear_interpolates_and_holds() {
        let r = PiecewiseLinear {
            t: vec![1.0, 3.0, 3.0, 4.0],
            v: vec![vec![0.0], vec![2.0], vec![5.0], vec![6.0]],
        };
        let at = |t: f64| {
            let mut v = [0.0];
            r.at(t, &mut v);
            v[0]
        };
        assert_eq!(at(0.0), 0.0);
        assert_eq!(at(2.0), 1.0);
        // A repeated time is a jump: the later value from t on.
        assert_eq!(at(3.0), 5.0);
        assert_eq!(at(3.5), 5.5);
        assert_eq!(at(9.0), 6.0);
    }
}

#[cfg(test)]
mod bound_tests {
    use super::*;

    #[test]
    fn a_bound_schedule_fills_each_predicted_step_from_its_time() {
        let inf = f64::INFINITY;
        let steps = BoundSteps {
            fixed: [vec![-inf], vec![inf], vec![-2.0], vec![2.0]],
            steps: vec![(1.0, [vec![0.5], vec![inf], vec![-2.0], vec![1.0]])],
        };
        assert_eq!(steps.channels(), (vec![0], vec![0]));
        let mut b = BoundSchedule::unbounded(4, 2, 1, 1);
        // Steps at t = 0.7, 0.9, 1.1, 1.3 with dt = 0.2 from t = 0.7.
        steps.fill(0.7, 0.2, &mut b);
        assert_eq!(b.y_min, vec![-inf, -inf, 0.5, 0.5]);
        assert_eq!(b.u_max, vec![2.0, 2.0]);
        steps.fill(1.0, 0.2, &mut b);
        assert_eq!(b.u_max, vec![1.0, 1.0]);
    }
}
