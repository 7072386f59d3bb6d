//! The `recede` command line: run scenarios, reproduce the thesis, benchmark.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use std::path::PathBuf;

mod bench;
mod drop;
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
    Drop {
        /// The study file.
        study: PathBuf,
        /// Output directory.
        #[arg(long, default_value = "out/drop")]
        out: PathBuf,
        /// Worker threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// List the experiment IDs.
    List,
    /// Benchmarks.
    Bench {
        #[command(subcommand)]
        what: BenchCommand,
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
        /// Write the built-in solution of every QP here (JSON list of lists).
        #[arg(long, value_name = "OUT.json")]
        solutions: Option<PathBuf>,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            scenario,
            out,
            record_qp,
        } => run::run(&scenario, &out, record_qp.as_deref()),
        Command::Bench {
            what:
                BenchCommand::Qp {
                    problems,
                    backend,
                    repeat,
                    solutions,
                    json,
                },
        } => bench::qp(&problems, &backend, repeat, solutions.as_deref(), json),
        Command::Reproduce { only, out } => {
            let exps = recede_sim::experiments::run(&only, |id| eprintln!("running {id} ..."))?;
            recede_sim::report::write_report(&out, &exps)
                .with_context(|| format!("writing the report to {}", out.display()))?;
            println!(
                "wrote {} experiment(s) to {}",
                exps.len(),
                out.join("index.html").display()
            );
            Ok(())
        }
        Command::Drop {
            study,
            out,
            threads,
        } => drop::drop_study(&study, &out, threads),
        Command::List => {
            for e in recede_sim::experiments::registry() {
                println!("{:14} {}", e.id, e.about);
            }
            Ok(())
        }
    }
}
