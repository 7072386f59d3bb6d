//! `recede run`: one scenario, CSV and plots.

use anyhow::{bail, Context, Result};
use recede_sim::atomic::{check_file_name, out_path, write_atomic};
use recede_sim::output::{write_run_csv_with, EstimateLog};
use recede_sim::parafoil::study::{Study, StudySpec};
use recede_sim::plot::time_series_figure;
use recede_sim::qpseq::QpRecorder;
use recede_sim::scenario::Scenario;
use recede_sim::scenario::{detect, doc::Doc, read_file, FileKind};
use recede_sim::sim::{simulate_observed, SimResult};
use std::path::Path;

pub fn run(path: &Path, out: &Path, record_qp: Option<&Path>) -> Result<()> {
    let (sc, src) = Scenario::load(path)?;
    // Output names are checked before anything runs: the scenario's name is
    // a file stem inside --out, never a path.
    check_file_name(sc.name())
        .and_then(|()| out_path(out, &format!("{}.partial-states.svg", sc.name())))
        .with_context(|| {
            format!(
                "{}: the scenario's `name` is the stem of the output files",
                path.display()
            )
        })?;
    let mut b = sc.build(&src, path)?;
    recede_sim::interrupt::install()?;
    let mut recorder = QpRecorder::default();
    // With an [estimator]: the estimate each control step used.
    let tap = b.estimates.clone();
    let mut log = tap.as_ref().map(|t| EstimateLog::new(t.names().to_vec()));
    let mut latest = Vec::new();
    let res = simulate_observed(
        b.plant.as_mut(),
        b.controller.as_mut(),
        b.reference.as_ref(),
        b.duration,
        &mut |t, c| {
            if let (Some(tap), Some(log)) = (&tap, &mut log) {
                tap.read(&mut latest);
                log.push(t, &latest);
            }
            match (record_qp, c.last_qp()) {
                (Some(_), Some(qp)) => recorder.push(&qp),
                _ => Ok(()),
            }
        },
    )
    .with_context(|| format!("{}: the run failed", path.display()))?;
    // An interrupted run is written as <name>.partial.*: it is never taken
    // for a complete one.
    let stem = if res.interrupted {
        format!("{}.partial", sc.name())
    } else {
        sc.name().to_string()
    };
    if let Some(file) = record_qp.filter(|_| !res.interrupted) {
        let n = recorder.len();
        let seq = recorder.finish().with_context(|| {
            format!(
                "--record-qp: the controller of {} solved no QP (it is unconstrained; add [controller.constraints])",
                path.display()
            )
        })?;
        seq.save(file)?;
        println!(
            "recorded {n} QP(s) of {} variables and {} rows to {}",
            seq.n(),
            seq.m(),
            file.display()
        );
    }
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let csv = out_path(out, &format!("{stem}.csv"))?;
    write_run_csv_with(&csv, &res, &b.columns, log.as_ref())?;
    let states = b
        .state_names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            let mut lines = vec![(n.clone(), SimResult::column(&res.x, i))];
            // The state estimate in the same panel, when every sample has one.
            if let Some(log) = log.as_ref().filter(|l| l.rows.len() == res.t.len()) {
                if i < tap.as_ref().map_or(0, |t| t.nx()) {
                    let est = log.rows.iter().map(|(_, v)| v[i]).collect();
                    lines.push((format!("{n} (estimate)"), est));
                }
            }
            (n.clone(), n.clone(), lines)
        })
        .collect();
    let note = if res.interrupted {
        format!(
            " (interrupted at t = {} s)",
            res.t.last().copied().unwrap_or(0.0)
        )
    } else {
        String::new()
    };
    let fig = time_series_figure(
        format!("{}-states", sc.name()),
        format!("{}: states{note}", sc.name()),
        &res.t,
        states,
    );
    let svg = out_path(out, &format!("{stem}-states.svg"))?;
    write_atomic(&svg, fig.to_svg_string(&svg)?.as_bytes())?;
    let inputs = b
        .input_names
        .iter()
        .enumerate()
        .map(|(i, n)| {
            (
                n.clone(),
                n.clone(),
                vec![(n.clone(), SimResult::column(&res.u, i))],
            )
        })
        .collect();
    let fig = time_series_figure(
        format!("{}-inputs", sc.name()),
        format!("{}: inputs{note}", sc.name()),
        &res.t,
        inputs,
    );
    let svg = out_path(out, &format!("{stem}-inputs.svg"))?;
    write_atomic(&svg, fig.to_svg_string(&svg)?.as_bytes())?;
    let st = res.solve_times();
    let mean = st.iter().sum::<f64>() / st.len().max(1) as f64;
    let max = st.iter().copied().fold(0.0, f64::max);
    println!(
        "{}: {} samples, solve time mean {:.1} us, max {:.1} us, {} QP failure(s); wrote {}",
        sc.name(),
        res.t.len(),
        mean * 1e6,
        max * 1e6,
        res.failures,
        out.display()
    );
    if res.interrupted {
        bail!(
            "interrupted: the {} sample(s) simulated are in {} (partial{})",
            res.t.len(),
            csv.display(),
            if record_qp.is_some() {
                "; the QP record was not written"
            } else {
                ""
            }
        );
    }
    Ok(())
}

/// `recede check FILE`: validates a scenario or a drop study (building
/// everything but running nothing) and prints what it would run.
pub fn check(path: &Path) -> Result<()> {
    let src = read_file(path)?;
    let doc = Doc::parse(&src, path)?;
    let lines = match detect(&doc)? {
        FileKind::Scenario => {
            let sc = Scenario::parse(&src, path)?;
            sc.build(&src, path)?.summary
        }
        FileKind::Study => {
            let (spec, limits) = StudySpec::load_with_limits(path)?;
            let base = path.parent().unwrap_or_else(|| Path::new("."));
            let study = Study::with_limits(spec.clone(), base, limits)
                .with_context(|| format!("{}: expanding the study", path.display()))?;
            spec.summary(&study)
        }
    };
    println!("{}: ok", path.display());
    for (what, value) in lines {
        println!("  {what:18} {value}");
    }
    Ok(())
}
