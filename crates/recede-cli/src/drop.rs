//! `recede drop`: a parafoil drop study with a progress bar.
//!
//! A failed drop is a `failed` row of drops.csv with its error and the study
//! goes on; Ctrl-C (or SIGTERM) starts no further drop, writes the finished
//! ones and lists the others as `not_run`.
//!
//! `--shard i/N` flies a strided slice of the cases and writes
//! `shard-i-of-N.json`; `recede drop merge` combines the N shard files into
//! the outputs of the whole study (`recede_sim::parafoil::shard`).

use anyhow::{bail, Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use recede_sim::parafoil::outputs::{summary_text, write_run_outputs};
use recede_sim::parafoil::shard::{merge, run_shard, shard_files, Shard, ShardOutput};
use recede_sim::parafoil::study::{Study, StudyRun, StudySpec};
use std::path::{Path, PathBuf};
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
    let bar = progress_bar(n)?;
    let clock = Instant::now();
    let stop = recede_sim::interrupt::flag();
    let run = || study.run_all(&|_| bar.inc(1), stop);
    let result = in_pool(threads, run)?;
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
    report(&study, &result, n)
}

fn progress_bar(n: usize) -> Result<ProgressBar> {
    let bar = ProgressBar::new(n as u64);
    bar.set_style(
        ProgressStyle::with_template("{elapsed_precise} [{bar:40}] {pos}/{len} drops, eta {eta}")
            .context("progress bar template")?
            .progress_chars("=> "),
    );
    Ok(bar)
}

fn in_pool<T: Send>(threads: Option<usize>, f: impl FnOnce() -> T + Send) -> Result<T> {
    Ok(match threads {
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .context("building the thread pool")?
            .install(f),
        None => f(),
    })
}

/// Lists the first failed drops and turns failures and interrupts into the exit status.
fn report(study: &Study, result: &StudyRun, n: usize) -> Result<()> {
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

/// `recede drop FILE --shard i/N`: flies shard i of N and writes `out/shard-i-of-N.json`.
pub fn drop_shard(path: &Path, out: &Path, threads: Option<usize>, shard: Shard) -> Result<()> {
    let (spec, limits) = StudySpec::load_with_limits(path)?;
    let base = path.parent().unwrap_or_else(|| Path::new("."));
    let base = if base.as_os_str().is_empty() {
        Path::new(".")
    } else {
        base
    };
    let study = Study::with_limits(spec, base, limits)?;
    let n = shard.case_indices(study.cases.len()).len();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    recede_sim::interrupt::install()?;
    eprintln!(
        "{}: shard {shard}, {n} of {} drops, writing {}",
        study.name,
        study.cases.len(),
        out.join(shard.file_name()).display()
    );
    let bar = progress_bar(n)?;
    let clock = Instant::now();
    let stop = recede_sim::interrupt::flag();
    let output = in_pool(threads, || {
        run_shard(&study, limits, base, shard, &|_| bar.inc(1), stop)
    })??;
    bar.finish();
    let wall = clock.elapsed().as_secs_f64();
    let file = output
        .write(out)
        .with_context(|| format!("writing the shard to {}", out.display()))?;
    let (ok, failed, not_run) = output.counts();
    println!(
        "shard {shard}: {ok} of {n} drops flown in {wall:.1} s ({failed} failed, {not_run} not run); wrote {}",
        file.display()
    );
    match (failed, not_run) {
        (0, 0) => Ok(()),
        (f, 0) => {
            bail!("{f} of {n} drop(s) of shard {shard} failed (status `failed` in the shard file)")
        }
        (f, r) => bail!("interrupted: {r} of {n} drop(s) of shard {shard} not flown, {f} failed"),
    }
}

/// `recede drop merge DIR...`: the outputs of the whole study from its shard files.
pub fn merge_shards(inputs: &[PathBuf], out: &Path, base: Option<&Path>) -> Result<()> {
    let files = shard_files(inputs)?;
    let shards = files
        .iter()
        .map(|f| ShardOutput::load(f))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let (study, result) = merge(&shards, base)?;
    let rows = write_run_outputs(out, &study, &result)
        .with_context(|| format!("writing the study outputs to {}", out.display()))?;
    print!("{}", summary_text(&rows));
    println!(
        "merged {} shard file(s): {} of {} drops flown; wrote drops.csv, summary.csv, tracks.svg, touchdown.svg, miss_vs_wind.svg to {}",
        files.len(),
        result.records.len(),
        study.cases.len(),
        out.display()
    );
    report(&study, &result, study.cases.len())
}
