//! `recede bench qp`: replay a recorded QP sequence on every backend.

use anyhow::{bail, Context, Result};
use recede::qp::Backend;
use recede_sim::bench::{available_backends, bench_qp, BackendReport, TimeShift};
use recede_sim::qpseq::QpSequence;
use std::path::Path;

/// Default of `--max-solves`: passes x QPs x backends of one run.
pub const DEFAULT_MAX_SOLVES: u64 = 10_000_000;

pub fn qp(
    problems: &Path,
    backend: &str,
    repeat: usize,
    solutions: Option<&Path>,
    time_structure: Option<&str>,
    json: bool,
    max_solves: u64,
) -> Result<()> {
    let shift: Option<TimeShift> = time_structure
        .map(|t| t.parse().map_err(anyhow::Error::msg))
        .transpose()
        .context("--time-structure")?;
    if repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let backends: Vec<Backend> = if backend.trim().eq_ignore_ascii_case("all") {
        available_backends()
    } else {
        let b: Backend = backend.parse().context("--backend")?;
        if !b.is_available() {
            bail!("--backend {b}: not compiled in (build recede-cli with `--features {b}`)");
        }
        vec![b]
    };
    let seq = QpSequence::load(problems)?;
    // The built-in solver always runs once more as the reference, and a
    // shifted replay runs every backend again.
    let runs = (backends.len() as u64 + 1) * if shift.is_some() { 2 } else { 1 };
    let solves = recede_sim::scenario::limits::product(&[repeat as u64, seq.len() as u64, runs]);
    if solves.map_or(true, |s| s > u128::from(max_solves)) {
        bail!(
            "--repeat {repeat} over {} QPs on {runs} replay(s) is {} solves, more than --max-solves {max_solves} (raise it if you mean it)",
            seq.len(),
            solves.map_or("more than 2^128".into(), |s| s.to_string())
        );
    }
    let report = bench_qp(&seq, &backends, repeat, shift)
        .with_context(|| format!("{}: replaying the QPs", problems.display()))?;
    if let Some(path) = solutions {
        let text = serde_json::to_string(&report.builtin_solutions)?;
        recede_sim::atomic::write_atomic(path, text.as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
    }
    if json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "{}: {} QPs, n = {}, m = {}, {} pass(es); times in microseconds (per-QP median over passes)",
        problems.display(),
        seq.len(),
        report.n,
        report.m,
        report.repeat
    );
    table(&report.backends);
    if let Some(t) = report.time_shift {
        println!(
            "shifted replay (--time-structure {},{}: the working set moved one step ahead before each QP, timed with the solve)",
            t.rows, t.bounds
        );
        table(&report.shifted);
    }
    Ok(())
}

fn table(backends: &[BackendReport]) {
    println!(
        "{:10} {:>10} {:>10} {:>10} {:>8} {:>8} {:>6} {:>10} {:>12}",
        "backend", "median", "p99", "max", "it-med", "it-max", "fail", "KKT", "max|dx|"
    );
    for b in backends {
        println!(
            "{:10} {:>10.3} {:>10.3} {:>10.3} {:>8} {:>8} {:>6} {:>10.1e} {:>12}",
            b.backend,
            b.median_us,
            b.p99_us,
            b.max_us,
            b.iterations_median,
            b.iterations_max,
            b.failures,
            b.kkt_max,
            b.max_diff_from_builtin
                .map_or("-".to_string(), |d| format!("{d:.2e}"))
        );
    }
}
