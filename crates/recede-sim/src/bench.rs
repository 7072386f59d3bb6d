//! Replaying recorded QP sequences on every backend (`recede bench qp`).
//!
//! The QPs of a [`QpSequence`] are solved in order, each warm-started from
//! the previous solution, as in the closed loop that recorded them. `repeat`
//! passes are made over the whole sequence, each with a freshly set-up
//! solver (set-up is not timed); a QP's time is its median over the passes.

use crate::error::Result;
use crate::qpseq::QpSequence;
use recede::qp::{kkt_residuals, make_solver, Backend};
use serde::Serialize;
use std::time::Instant;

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
    /// The built-in solver's solution of each QP (empty if it did not run).
    #[serde(skip)]
    pub builtin_solutions: Vec<Vec<f64>>,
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
    /// Per-QP solutions (first pass).
    solutions: Vec<Vec<f64>>,
    /// Largest KKT residual over the solved QPs (first pass).
    kkt_max: f64,
}

/// Solves one sequence on one backend, `repeat` passes.
fn run_backend(seq: &QpSequence, backend: Backend, repeat: usize) -> Result<Run> {
    let n_qp = seq.len();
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
            let start = Instant::now();
            let info = solver.solve();
            times[k].push(start.elapsed().as_secs_f64());
            let x = solver.solution();
            if info.status.is_solved() {
                warm.copy_from_slice(x);
            }
            if pass == 0 {
                iterations[k] = info.iterations;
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
        kkt_max,
    })
}

/// Benchmarks `backends` on `seq` with `repeat` passes. The built-in solver
/// is always run first (it is the reference of `max_diff_from_builtin`),
/// reported only if asked for.
///
/// # Errors
/// [`crate::SimError::Mpc`] if a backend is not compiled in or rejects the problem.
pub fn bench_qp(seq: &QpSequence, backends: &[Backend], repeat: usize) -> Result<BenchReport> {
    let repeat = repeat.max(1);
    let mut reports = Vec::new();
    let builtin = run_backend(seq, Backend::Builtin, repeat)?;
    for &b in backends {
        let (times, iters, failures, kkt_max, diff) = if b == Backend::Builtin {
            (
                builtin.medians.clone(),
                builtin.iterations.clone(),
                builtin.failures,
                builtin.kkt_max,
                None,
            )
        } else {
            let Run {
                medians: t,
                iterations: i,
                failures: f,
                solutions: s,
                kkt_max: kk,
            } = run_backend(seq, b, repeat)?;
            let d = s
                .iter()
                .zip(&builtin.solutions)
                .flat_map(|(x, y)| x.iter().zip(y).map(|(a, b)| (a - b).abs()))
                .fold(0.0, f64::max);
            (t, i, f, kk, Some(d))
        };
        let ts = sorted(times);
        let it = sorted(iters.iter().map(|&i| i as f64).collect());
        reports.push(BackendReport {
            backend: b.name().into(),
            qps: seq.len(),
            median_us: quantile(&ts, 0.5) * 1e6,
            p99_us: quantile(&ts, 0.99) * 1e6,
            max_us: ts.last().copied().unwrap_or(f64::NAN) * 1e6,
            mean_us: ts.iter().sum::<f64>() / ts.len().max(1) as f64 * 1e6,
            iterations_median: quantile(&it, 0.5),
            iterations_max: iters.iter().copied().max().unwrap_or(0),
            failures,
            kkt_max,
            max_diff_from_builtin: diff,
        });
    }
    Ok(BenchReport {
        n: seq.n(),
        m: seq.m(),
        repeat,
        backends: reports,
        builtin_solutions: builtin.solutions,
    })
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
    fn nearest_rank_quantiles() {
        let v: Vec<f64> = (1..=100).map(f64::from).collect();
        assert_eq!(quantile(&v, 0.5), 50.0);
        assert_eq!(quantile(&v, 0.99), 99.0);
        assert_eq!(quantile(&v, 1.0), 100.0);
        assert_eq!(quantile(&[3.0], 0.5), 3.0);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
