//! The `recede` command line: run scenarios, reproduce the thesis, benchmark.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

mod bench;
mod drop;
mod rt;
mod run;

/// recede: Model Predictive Control toolkit (Alaniz 2004, and beyond).
#[derive(Debug, Parser)]
#[command(name = "recede", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a scenario file: writes run.csv and SVG plots of states and inputs.
    Run {
        /// The scenario (TOML), e.g. scenarios/pendulum-linear.toml.
        scenario: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
        /// Write every QP of the run to this file (format mpc-qp-sequence/v1).
        #[arg(long, value_name = "FILE.json")]
        record_qp: Option<PathBuf>,
    },
    /// Check a scenario or drop study file without running it: every key,
    /// size and limit is validated, the plant and controller are built, and
    /// what would run is printed.
    Check {
        /// The scenario or study (TOML).
        file: PathBuf,
    },
    /// Reproduce the thesis experiments: writes DIR/index.html, DIR/results.json and the figures.
    Reproduce {
        /// Run only these experiment IDs (see `recede list`).
        #[arg(long, num_args = 1..)]
        only: Vec<String>,
        /// Output directory.
        #[arg(long, default_value = "out/report")]
        out: PathBuf,
    },
    /// Run a parafoil drop study (TOML, e.g. scenarios/parafoil-constant.toml):
    /// writes drops.csv, summary.csv and SVG plots, prints the summary.
    ///
    /// `--shard i/N` flies only the cases k with k mod N = i - 1 (the same
    /// seeds as the whole study) and writes DIR/shard-i-of-N.json;
    /// `recede drop merge DIR... --out OUT` combines all N shards into the
    /// whole study's outputs.
    #[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
    Drop {
        #[command(subcommand)]
        command: Option<DropCommand>,
        /// The study file.
        #[arg(required = true)]
        study: Option<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/drop")]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Fly only shard i of N (1-based, e.g. 3/8): write DIR/shard-i-of-N.json.
        #[arg(long, value_name = "i/N")]
        shard: Option<recede_sim::parafoil::shard::Shard>,
    },
    /// List the experiment IDs.
    List,
    /// Plant processes for the real-time loop.
    Plant {
        #[command(subcommand)]
        command: PlantCommand,
    },
    /// Run a scenario's controller in real time (fixed rate, deadlines)
    /// against a plant process (`--plant ADDR`) or an in-process plant.
    Rt {
        /// The scenario (TOML), e.g. scenarios/heli-q1.toml.
        scenario: PathBuf,
        /// Address of a `recede plant serve` process, e.g. 127.0.0.1:47001.
        #[arg(long)]
        plant: Option<String>,
        /// Duration (s); default: the scenario's.
        #[arg(long)]
        duration: Option<f64>,
        /// Loop rate (Hz), in (0, 10000]; default 1 / Ts.
        #[arg(long)]
        rate: Option<f64>,
        /// Fraction of the period the controller may compute, in (0, 1].
        #[arg(long, default_value_t = 0.9)]
        budget: f64,
        /// Stop with a fault after this many seconds without a measurement, in [0.001, 60].
        #[arg(long, default_value_t = 0.25)]
        link_timeout: f64,
        /// Give up connecting to the plant after this many seconds, in [0.001, 60].
        #[arg(long, default_value_t = 2.0)]
        connect_timeout: f64,
        /// Most cycles (duration x rate) a run may have; raise for longer runs.
        #[arg(long, default_value_t = recede_sim::realtime::DEFAULT_MAX_CYCLES)]
        max_cycles: u64,
        /// Write DIR/<name>-rt.json with the per-cycle records.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Shared key file of a keyed plant link (HMAC-SHA256; docs/plant-link.md).
        #[arg(long, value_name = "FILE")]
        key: Option<PathBuf>,
        /// Drop every n-th command datagram (fault injection; 0 = never).
        #[arg(long, default_value_t = 0)]
        drop_every: u32,
    },
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
    },
}

#[derive(Debug, Subcommand)]
enum DropCommand {
    /// Merge the shard files (shard-i-of-N.json) of one study into its
    /// outputs: drops.csv, summary.csv and plots, as the unsharded run.
    Merge {
        /// Shard files, or directories holding them.
        #[arg(required = true, num_args = 1..)]
        inputs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long, default_value = "out/drop")]
        out: PathBuf,
        /// Directory the study's wind files are relative to (default: the
        /// one recorded in the shards).
        #[arg(long)]
        base: Option<PathBuf>,
    },
}

#[derive(Debug, Subcommand)]
enum PlantCommand {
    /// Simulate a plant in wall-clock time behind the UDP plant link (docs/plant-link.md).
    Serve {
        /// The plant: "helicopter".
        kind: String,
        /// Local address to bind, e.g. 127.0.0.1:47001.
        #[arg(long, default_value = "127.0.0.1:47001")]
        bind: String,
        /// Physics and publishing rate (Hz), in (0, 20000].
        #[arg(long, default_value_t = 1000.0)]
        physics_hz: f64,
        /// Seconds without a command before the motors ramp to zero, in [0.001, 60].
        #[arg(long, default_value_t = 0.2)]
        link_timeout: f64,
        /// Exit after the first session ends and the motors are at zero.
        #[arg(long)]
        once: bool,
        /// Exit after this many seconds without any datagram, in (0, 1e6].
        #[arg(long)]
        idle_exit: Option<f64>,
        /// Shared key file: every datagram is authenticated (HMAC-SHA256; docs/plant-link.md).
        #[arg(long, value_name = "FILE")]
        key: Option<PathBuf>,
        /// Drop every n-th measurement datagram (fault injection; 0 = never).
        #[arg(long, default_value_t = 0)]
        drop_every: u32,
    },
}

#[derive(Debug, Subcommand)]
enum BenchCommand {
    /// Solve a recorded QP sequence on each backend, warm-started in order as in the closed loop.
    Qp {
        /// The sequence (mpc-qp-sequence/v1), e.g. from `recede run ... --record-qp`.
        #[arg(long, value_name = "FILE.json")]
        problems: PathBuf,
        /// Backend: all (every compiled-in backend), builtin, clarabel or osqp.
        #[arg(long, default_value = "all")]
        backend: String,
        /// Passes over the sequence; a QP's time is its median over the passes.
        #[arg(long, default_value_t = 20)]
        repeat: usize,
        /// Write the built-in result of every QP here: a JSON list of
        /// {"qp", "status", "x"}, with "x" null unless the QP was solved.
        #[arg(long, value_name = "OUT.json")]
        solutions: Option<PathBuf>,
        /// Also replay with the working set shifted as the controller does:
        /// row i of one QP is row i - ROWS of the next, bound j is bound
        /// j - BOUNDS (reported separately from the plain replay).
        #[arg(long, value_name = "ROWS[,BOUNDS]")]
        time_structure: Option<String>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
        /// Most solves (passes x QPs x backends) a run may do; raise for longer runs.
        #[arg(long, default_value_t = bench::DEFAULT_MAX_SOLVES)]
        max_solves: u64,
    },
}

fn main() -> std::process::ExitCode {
    match run_command(Cli::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {}", error_chain(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// The error and its causes, one per line; a cause whose text the message
/// above already contains (our error types print their source) is left out.
fn error_chain(e: &anyhow::Error) -> String {
    let mut out = e.to_string();
    let mut last = out.clone();
    for cause in e.chain().skip(1) {
        let c = cause.to_string();
        if !last.contains(&c) {
            out.push_str("\n  caused by: ");
            out.push_str(&c);
        }
        last = c;
    }
    out
}

fn run_command(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Run {
            scenario,
            out,
            record_qp,
        } => run::run(&scenario, &out, record_qp.as_deref()),
        Command::Check { file } => run::check(&file),
        Command::Bench {
            what:
                BenchCommand::Qp {
                    problems,
                    backend,
                    repeat,
                    solutions,
                    time_structure,
                    json,
                    max_solves,
                },
        } => bench::qp(
            &problems,
            &backend,
            repeat,
            solutions.as_deref(),
            time_structure.as_deref(),
            json,
            max_solves,
        ),
        Command::Reproduce { only, out } => reproduce(&only, &out),
        Command::Plant {
            command:
                PlantCommand::Serve {
                    kind,
                    bind,
                    physics_hz,
                    link_timeout,
                    once,
                    idle_exit,
                    key,
                    drop_every,
                },
        } => {
            let settings = recede_sim::link::server::ServeSettings {
                physics_hz,
                link_timeout,
                once,
                idle_exit,
                faults: recede_sim::link::FaultPlan {
                    drop_every,
                    ..Default::default()
                },
                ..Default::default()
            };
            rt::serve_plant(&kind, &bind, &settings, key.as_deref())
        }
        Command::Rt {
            scenario,
            plant,
            duration,
            rate,
            budget,
            link_timeout,
            connect_timeout,
            max_cycles,
            out,
            key,
            drop_every,
        } => rt::rt(
            &scenario,
            &rt::RtOptions {
                plant: plant.as_deref(),
                duration,
                rate,
                budget,
                link_timeout,
                connect_timeout,
                max_cycles,
                out: out.as_deref(),
                key: key.as_deref(),
                faults: recede_sim::link::FaultPlan {
                    drop_every,
                    ..Default::default()
                },
            },
        ),
        Command::Drop {
            command: Some(DropCommand::Merge { inputs, out, base }),
            ..
        } => drop::merge_shards(&inputs, &out, base.as_deref()),
        Command::Drop {
            command: None,
            study,
            out,
            threads,
            shard,
        } => {
            let study = study.context("a study file is required")?;
            match shard {
                Some(s) => drop::drop_shard(&study, &out, threads, s),
                None => drop::drop_study(&study, &out, threads),
            }
        }
        Command::List => {
            // `recede list | head` closes the pipe early: not an error, and
            // never a panic (println! would panic on the closed pipe).
            use std::io::Write as _;
            let mut out = std::io::stdout().lock();
            for e in recede_thesis::experiments::registry() {
                match writeln!(out, "{:14} {}", e.id, e.about) {
                    Ok(()) => {}
                    Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => return Ok(()),
                    Err(e) => return Err(e).context("writing to stdout"),
                }
            }
            Ok(())
        }
    }
}

/// Runs the selected thesis experiments (all when `only` is empty) in
/// registry order, printing `[k/n] id ... t s` for each and the total, and
/// writes the report of those that finished.
///
/// An experiment that fails (error or panic) is reported and the others
/// run on; Ctrl-C (SIGINT/SIGTERM) starts no further experiment (the one
/// running when the signal came is not kept: its simulations were cut
/// short). The finished ones are written, `results.json` records the
/// failed and not-run ones under `"run"`, and the command fails if any
/// experiment did not finish. `--out` is checked before anything runs.
fn reproduce(only: &[String], out: &std::path::Path) -> Result<()> {
    use std::io::Write as _;
    let all = recede_thesis::experiments::ids();
    if let Some(bad) = only.iter().find(|id| !all.contains(&id.as_str())) {
        return Err(recede_thesis::ThesisError::UnknownExperiment {
            id: bad.clone(),
            known: all.join(", "),
        }
        .into());
    }
    let selected: Vec<&str> = all
        .iter()
        .copied()
        .filter(|id| only.is_empty() || only.iter().any(|o| o == id))
        .collect();
    // A bad --out is found now, not after an hour of experiments.
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    recede_sim::atomic::AtomicFile::create(&out.join("index.html"))
        .with_context(|| format!("--out {} is not writable", out.display()))?;
    recede_sim::interrupt::install()?;
    let n = selected.len();
    let clock = std::time::Instant::now();
    let mut exps = Vec::with_capacity(n);
    let mut status = recede_thesis::report::RunStatus::default();
    for (k, id) in selected.iter().enumerate() {
        if recede_sim::interrupt::requested() {
            status
                .not_run
                .extend(selected[k..].iter().map(|s| s.to_string()));
            break;
        }
        eprint!("[{}/{n}] {id} ... ", k + 1);
        let _ = std::io::stderr().flush();
        let start = std::time::Instant::now();
        let outcome =
            std::panic::catch_unwind(|| recede_thesis::experiments::run(&[id.to_string()], |_| {}));
        let secs = start.elapsed().as_secs_f64();
        if recede_sim::interrupt::requested() {
            eprintln!("interrupted after {secs:.1} s");
            status
                .not_run
                .extend(selected[k..].iter().map(|s| s.to_string()));
            break;
        }
        match outcome {
            Ok(Ok(mut e)) => {
                eprintln!("{secs:.1} s");
                exps.append(&mut e);
            }
            Ok(Err(e)) => {
                let why = error_chain(&anyhow::Error::from(e));
                eprintln!("FAILED after {secs:.1} s: {why}");
                status.failed.push((id.to_string(), why));
            }
            Err(panic) => {
                let msg = panic
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| panic.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown payload".into());
                eprintln!("FAILED after {secs:.1} s: panicked: {msg}");
                status
                    .failed
                    .push((id.to_string(), format!("panicked: {msg}")));
            }
        }
    }
    eprintln!(
        "{} of {n} experiment(s) finished in {:.1} s",
        exps.len(),
        clock.elapsed().as_secs_f64()
    );
    let written = recede_thesis::report::write_run(out, &exps, &status)
        .with_context(|| format!("writing the report to {}", out.display()))?;
    for msg in &written.replaced {
        eprintln!("warning: {msg}");
    }
    println!(
        "wrote {} experiment(s) ({} in the report) to {}",
        exps.len(),
        written.experiments,
        out.join("index.html").display()
    );
    let failed: Vec<&str> = status.failed.iter().map(|(id, _)| id.as_str()).collect();
    match (failed.len(), status.not_run.len()) {
        (0, 0) => Ok(()),
        (_, 0) => anyhow::bail!(
            "{} of {n} experiment(s) failed: {} (results.json: run.failed)",
            failed.len(),
            failed.join(", ")
        ),
        (_, r) => anyhow::bail!(
            "interrupted: {r} of {n} experiment(s) not run{}; the report is partial (results.json: run.complete = false)",
            if failed.is_empty() {
                String::new()
            } else {
                format!(", failed: {}", failed.join(", "))
            }
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::error_chain;
    use anyhow::Context;

    #[test]
    fn causes_already_in_the_message_are_not_repeated() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = anyhow::Error::from(recede_sim::SimError::io("/tmp/x.toml", io));
        assert_eq!(error_chain(&e), "/tmp/x.toml: gone");
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "gone");
        let e = Err::<(), _>(recede_sim::SimError::io("/tmp/r", io))
            .context("writing the report")
            .unwrap_err();
        assert_eq!(
            error_chain(&e),
            "writing the report\n  caused by: /tmp/r: gone"
        );
    }
}
