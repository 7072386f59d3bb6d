//! Replaying recorded QP sequences on every backend (`recede bench qp`).
//!
//! The QPs of a [`QpSequence`] are solved in order, each warm-started from
//! the previous solution, as in the closed loop that recorded them. `repeat`
//! passes are made over the whole sequence, each with a freshly set-up
//! solver (set-up is not timed); a QP's time is its median over the passes.
//!
//! With a [`TimeShift`] a second, separately reported replay does what a
//! receding-horizon controller does between two steps: the working set of
//! QP k, moved one sample ahead in time (the constraint on row `i` becomes
//! the one on row `i - rows`, bound `j` becomes `j - bounds`; those that
//! leave the horizon are dropped), is handed to the solver before QP k+1
//! (the active-set half of the shifted warm start (3.43)). That hand-over is
//! timed with the solve, as it is part of the controller's step.

use crate::error::Result;
use crate::qpseq::QpSequence;
use recede::qp::{kkt_residuals, make_solver, Backend, ConstraintKind, ConstraintRef, QpStatus};
use serde::Serialize;
use std::time::Instant;

/// How the constraints of a recorded sequence move between consecutive QPs
/// (`recede bench qp --time-structure ROWS[,BOUNDS]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct TimeShift {
    /// Row `i` of QP k is row `i - rows` of QP k+1.
    pub rows: usize,
    /// Bound `j` of QP k is bound `j - bounds` of QP k+1.
    pub bounds: usize,
}

impl TimeShift {
    /// Maps one constraint one step ahead (`None`: it leaves the horizon).
    pub fn map(&self, c: &ConstraintRef) -> Option<ConstraintRef> {
        let shift = match c.kind {
            ConstraintKind::Row => self.rows,
            ConstraintKind::Bound => self.bounds,
        };
        c.index
            .checked_sub(shift)
            .map(|index| ConstraintRef { index, ..*c })
    }
}

impl std::str::FromStr for TimeShift {
    type Err = String;

    /// `"ROWS"` (bounds do not move) or `"ROWS,BOUNDS"`, non-negative integers.
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let parse = |t: &str| {
            t.trim().parse::<usize>().map_err(|_| {
                format!(
                    "time structure {s:?}: expected ROWS or ROWS,BOUNDS (non-negative integers)"
                )
            })
        };
        let mut it = s.split(',');
        let rows = parse(it.next().unwrap_or(""))?;
        let bounds = it.next().map(parse).transpose()?.unwrap_or(0);
        if it.next().is_some() {
            return Err(format!(
                "time structure {s:?}: at most two numbers, ROWS,BOUNDS"
            ));
        }
        Ok(TimeShift { rows, bounds })
    }
}

/// The result of one backend on a sequence.
#[derive(Debug, Clone, Serialize)]
pub struct BackendReport {
    /// Backend name.
    pub backend: String,
    /// Number of QPs.
    pub qps: usize,
    /// Median over the QPs of each QP's median solve time (us).
    pub median_us: f64,
    /// 99th percentile of the per-QP times (us).
    pub p99_us: f64,
    /// Largest per-QP time (us).
    pub max_us: f64,
    /// Mean of the per-QP times (us).
    pub mean_us: f64,
    /// Median iterations per QP.
    pub iterations_median: f64,
    /// Most iterations of any QP.
    pub iterations_max: usize,
    /// QPs not solved (any status other than solved), in the first pass.
    pub failures: usize,
    /// Largest relative KKT residual (stationarity, primal, dual,
    /// complementarity; [`recede::qp::kkt_residuals`]) over the solved QPs.
    pub kkt_max: f64,
    /// Largest |x - x_builtin| over all QPs and entries (`None` for the
    /// built-in solver itself, or when it did not run).
    pub max_diff_from_builtin: Option<f64>,
}

/// All backends' results, and the built-in solutions.
#[derive(Debug, Clone, Serialize)]
pub struct BenchReport {
    /// QP size: variables.
    pub n: usize,
    /// QP size: constraint rows.
    pub m: usize,
    /// Passes over the sequence.
    pub repeat: usize,
    /// One entry per backend, in the order asked.
    pub backends: Vec<BackendReport>,
    /// The time structure of the shifted replay, if one was asked for.
    pub time_shift: Option<TimeShift>,
    /// The shifted replay (`time_shift`), one entry per backend; empty without one.
    pub shifted: Vec<BackendReport>,
    /// The built-in solver's result of each QP (plain replay, first pass).
    #[serde(skip)]
    pub builtin_solutions: Vec<QpResult>,
}

/// One QP's result: its status and, only when solved, its solution.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct QpResult {
    /// Index of the QP in the sequence.
    pub qp: usize,
    /// The solver's status.
    pub status: QpStatus,
    /// The solution; `None` unless `status` is solved (an infeasible QP or
    /// the last iterate of a stopped solve is never presented as a solution).
    pub x: Option<Vec<f64>>,
}

/// Sorted-sample quantile by the nearest-rank rule (`q` in [0, 1]).
pub fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

fn sorted(mut v: Vec<f64>) -> Vec<f64> {
    v.sort_by(f64::total_cmp);
    v
}

/// One backend's raw results on a sequence.
struct Run {
    /// Per-QP median solve time over the passes (s).
    medians: Vec<f64>,
    /// Per-QP iterations (first pass).
    iterations: Vec<usize>,
    /// QPs not solved (first pass).
    failures: usize,
    /// Per-QP iterates (first pass).
    solutions: Vec<Vec<f64>>,
    /// Per-QP statuses (first pass).
    statuses: Vec<QpStatus>,
    /// Largest KKT residual over the solved QPs (first pass).
    kkt_max: f64,
}

/// Solves one sequence on one backend, `repeat` passes (with `shift`, the
/// working set is handed over shifted before each QP, timed with the solve).
fn run_backend(
    seq: &QpSequence,
    backend: Backend,
    repeat: usize,
    shift: Option<TimeShift>,
) -> Result<Run> {
    let n_qp = seq.len();
    let mut statuses = vec![QpStatus::Solved; n_qp];
    let mut active = Vec::with_capacity(seq.n() + seq.m());
    let mut moved = Vec::with_capacity(seq.n() + seq.m());
    let mut times = vec![Vec::with_capacity(repeat); n_qp];
    let mut iterations = vec![0; n_qp];
    let mut failures = 0;
    let mut solutions = Vec::with_capacity(n_qp);
    let mut kkt_max = 0.0f64;
    let first = seq
        .problem(0)
        .ok_or_else(|| recede::MpcError::setting("problems", "the sequence has no QPs"))?;
    let mut warm = vec![0.0; seq.n()];
    let (mut lb, mut ub) = (vec![0.0; seq.n()], vec![0.0; seq.n()]);
    let (mut bl, mut bu) = (vec![0.0; seq.m()], vec![0.0; seq.m()]);
    let fill = |dst: &mut [f64], src: &[Option<f64>], inf: f64| {
        for (d, s) in dst.iter_mut().zip(src) {
            *d = s.unwrap_or(inf);
        }
    };
    for pass in 0..repeat {
        let mut solver = make_solver(backend, &first)?;
        warm.fill(0.0);
        for (k, q) in seq.qps.iter().enumerate() {
            fill(&mut lb, &q.lb, f64::NEG_INFINITY);
            fill(&mut ub, &q.ub, f64::INFINITY);
            fill(&mut bl, &q.a_lower, f64::NEG_INFINITY);
            fill(&mut bu, &q.a_upper, f64::INFINITY);
            solver.update_linear(&q.f)?;
            solver.update_bounds(&lb, &ub, &bl, &bu)?;
            solver.warm_start(&warm);
            if k > 0 {
                if let Some(sh) = shift {
                    solver.active_set_into(&mut active);
                    moved.clear();
                    moved.extend(active.iter().filter_map(|c| sh.map(c)));
                }
            }
            let start = Instant::now();
            if k > 0 && shift.is_some() {
                solver.set_active_set(&moved);
            }
            let info = solver.solve();
            times[k].push(start.elapsed().as_secs_f64());
            let x = solver.solution();
            if info.status.is_solved() {
                warm.copy_from_slice(x);
            }
            if pass == 0 {
                iterations[k] = info.iterations;
                statuses[k] = info.status;
                if info.status.is_solved() {
                    if let Some(p) = seq.problem(k) {
                        kkt_max = kkt_max.max(kkt_residuals(&p, x, solver.multipliers()).max());
                    }
                } else {
                    failures += 1;
                }
                solutions.push(x.to_vec());
            }
        }
    }
    let medians = times
        .into_iter()
        .map(|t| quantile(&sorted(t), 0.5))
        .collect();
    Ok(Run {
        medians,
        iterations,
        failures,
        solutions,
        statuses,
        kkt_max,
    })
}

/// Benchmarks `backends` on `seq` with `repeat` passes. The built-in solver
/// is always run first (it is the reference of `max_diff_from_builtin`),
/// reported only if asked for. With `shift`, every backend is also replayed
/// with the shifted working set and reported in [`BenchReport::shifted`].
///
/// # Errors
/// [`crate::SimError::Mpc`] if a backend is not compiled in or rejects the problem.
pub fn bench_qp(
    seq: &QpSequence,
    backends: &[Backend],
    repeat: usize,
    shift: Option<TimeShift>,
) -> Result<BenchReport> {
    let repeat = repeat.max(1);
    let builtin = run_backend(seq, Backend::Builtin, repeat, None)?;
    let backends_report = |shift: Option<TimeShift>| -> Result<Vec<BackendReport>> {
        let mut reports = Vec::new();
        for &b in backends {
            let run = if b == Backend::Builtin && shift.is_none() {
                None
            } else {
                Some(run_backend(seq, b, repeat, shift)?)
            };
            let r = run.as_ref().unwrap_or(&builtin);
            let diff = run.as_ref().map(|r| {
                r.solutions
                    .iter()
                    .zip(&builtin.solutions)
                    .flat_map(|(x, y)| x.iter().zip(y).map(|(a, b)| (a - b).abs()))
                    .fold(0.0, f64::max)
            });
            reports.push(report(b, seq.len(), r, diff));
        }
        Ok(reports)
    };
    let plain = backends_report(None)?;
    let shifted = match shift {
        Some(_) => backends_report(shift)?,
        None => Vec::new(),
    };
    let builtin_solutions = builtin
        .statuses
        .iter()
        .zip(builtin.solutions)
        .enumerate()
        .map(|(qp, (&status, x))| QpResult {
            qp,
            status,
            x: status.is_solved().then_some(x),
        })
        .collect();
    Ok(BenchReport {
        n: seq.n(),
        m: seq.m(),
        repeat,
        backends: plain,
        time_shift: shift,
        shifted,
        builtin_solutions,
    })
}

/// The statistics of one run.
fn report(b: Backend, qps: usize, r: &Run, diff: Option<f64>) -> BackendReport {
    let ts = sorted(r.medians.clone());
    let it = sorted(r.iterations.iter().map(|&i| i as f64).collect());
    BackendReport {
        backend: b.name().into(),
        qps,
        median_us: quantile(&ts, 0.5) * 1e6,
        p99_us: quantile(&ts, 0.99) * 1e6,
        max_us: ts.last().copied().unwrap_or(f64::NAN) * 1e6,
        mean_us: ts.iter().sum::<f64>() / ts.len().max(1) as f64 * 1e6,
        iterations_median: quantile(&it, 0.5),
        iterations_max: r.iterations.iter().copied().max().unwrap_or(0),
        failures: r.failures,
        kkt_max: r.kkt_max,
        max_diff_from_builtin: diff,
    }
}

/// The backends compiled into this build.
pub fn available_backends() -> Vec<Backend> {
    [Backend::Builtin, Backend::Clarabel, Backend::Osqp]
        .into_iter()
        .filter(|b| b.is_available())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_shift_parses_and_maps() {
        let t: TimeShift = "2".parse().unwrap();
        assert_eq!(t, TimeShift { rows: 2, bounds: 0 });
        let t: TimeShift = " 1 , 3".parse().unwrap();
        assert_eq!(t, TimeShift { rows: 1, bounds: 3 });
        for bad in ["", "-1", "1,2,3", "x"] {
            assert!(bad.parse::<TimeShift>().is_err(), "{bad}");
        }
        let c = |kind, index| ConstraintRef {
            kind,
            index,
            side: recede::qp::Side::Upper,
        };
        assert_eq!(
            t.map(&c(ConstraintKind::Row, 4)),
            Some(c(ConstraintKind::Row, 3))
        );
        assert_eq!(t.map(&c(ConstraintKind::Row, 0)), None);
        assert_eq!(t.map(&c(ConstraintKind::Bound, 2)), None);
        assert_eq!(
            t.map(&c(ConstraintKind::Bound, 5)),
            Some(c(ConstraintKind::Bound, 2))
        );
    }

    #[test]
    fn nearest_rank_quantiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert_eq!(quantile(&[3.0], 0.5), 3.0);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
