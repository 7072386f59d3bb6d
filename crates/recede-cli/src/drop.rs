//! `recede drop`: a parafoil drop study with a progress bar.
//!
//! A failed drop is a `failed` row of drops.csv with its error and the study
//! goes on; Ctrl-C (or SIGTERM) starts no further drop, writes the finished
//! ones and lists the others as `not_run`.

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use recede_sim::parafoil::outputs::{summary_text, write_run_outputs};
use recede_sim::parafoil::study::{Study, StudySpec};
use std::path::Path;
use std::time::Instant;

pub fn drop_study(path: &Path, out: &Path, threads: Option<usize>) -> Result<()> {
    let (spec, limits) = StudySpec::load_with_limits(path)?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    let study = Study::with_limits(spec, base, limits)
        .with_context(|| format!("{}: expanding the study", path.display()))?;
    let n = study.cases.len();
    // The output directory is usable before hours of drops are flown.
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    recede_sim::interrupt::install()?;
    eprintln!(
        "{}: {} drops ({} winds), writing to {}",
        study.name,
        n,
        study.winds.len(),
        out.display()
    );
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} drops, eta {eta}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    let clock = Instant::now();
    let stop = recede_sim::interrupt::flag();
    let run = || study.run_all(&|_| bar.inc(1), stop);
    let result = match threads {
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .context("building the thread pool")?
            .install(run),
        None => run(),
    };
    bar.finish();
    let wall = clock.elapsed().as_secs_f64();
    let rows = write_run_outputs(out, &study, &result)
        .with_context(|| format!("writing the study outputs to {}", out.display()))?;
    print!("{}", summary_text(&rows));
    println!(
        "{} of {} drops flown in {wall:.1} s; wrote drops.csv, summary.csv, tracks.svg, touchdown.svg, miss_vs_wind.svg to {}",
        result.records.len(),
        n,
        out.display()
    );
    for f in result.failed.iter().take(5) {
        eprintln!(
            "failed: drop point {} in wind {:?}, L = {} ft: {}",
            f.case.point, study.winds[f.case.wind].label, f.case.lidar.look_ahead, f.error
        );
    }
    if result.failed.len() > 5 {
        eprintln!("... and {} more failed drop(s)", result.failed.len() - 5);
    }
    match (result.failed.len(), result.not_run.len()) {
        (0, 0) => Ok(()),
        (f, 0) => bail!("{f} of {n} drop(s) failed: rows with status `failed` in drops.csv"),
        (f, r) => bail!(
            "interrupted: {r} of {n} drop(s) not flown, {f} failed; drops.csv is partial (status `not_run`)"
        ),
    }
}
