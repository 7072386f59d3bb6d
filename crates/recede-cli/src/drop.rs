//! `recede drop`: a parafoil drop study with a progress bar.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use recede_sim::parafoil::outputs::{summary_text, write_outputs};
use recede_sim::parafoil::study::{Study, StudySpec};
use std::path::Path;
use std::time::Instant;

pub fn drop_study(path: &Path, out: &Path, threads: Option<usize>) -> Result<()> {
    let (spec, limits) = StudySpec::load_with_limits(path)?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    let study = Study::with_limits(spec, base, limits)?;
    let n = study.cases.len();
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
    let run = || study.run(&|_| bar.inc(1));
    let records = match threads {
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .context("building the thread pool")?
            .install(run),
        None => run(),
    }?;
    bar.finish();
    let wall = clock.elapsed().as_secs_f64();
    let rows = write_outputs(out, &study, &records)
        .with_context(|| format!("writing the study outputs to {}", out.display()))?;
    print!("{}", summary_text(&rows));
    println!(
        "{} drops in {wall:.1} s; wrote drops.csv, summary.csv, tracks.svg, touchdown.svg, miss_vs_wind.svg to {}",
        n,
        out.display()
    );
    Ok(())
}
