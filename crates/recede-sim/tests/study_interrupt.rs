//! A drop study that meets a failing drop and a stop request: the failed
//! drop is a row with its error, the others fly on, the drops not flown are
//! listed, and every output file is complete.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::parafoil::outputs::write_run_outputs;
use recede_sim::parafoil::study::{Study, StudySpec};
use std::collections::HashMap;
use std::path::Path;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

fn small_study() -> Study {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/parafoil-constant.toml");
    let (spec, _) = StudySpec::load(&path).unwrap();
    let mut study = Study::new(spec, path.parent().unwrap()).unwrap();
    study.cases.truncate(6);
    study
}

fn statuses(dir: &Path) -> (HashMap<String, usize>, Vec<String>) {
    let mut r = csv::Reader::from_path(dir.join("drops.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let st = h.iter().position(|c| c == "status").unwrap();
    let er = h.iter().position(|c| c == "error").unwrap();
    let mut count = HashMap::new();
    let mut errors = Vec::new();
    for rec in r.records() {
        let rec = rec.unwrap();
        *count.entry(rec[st].to_string()).or_insert(0) += 1;
        if !rec[er].is_empty() {
            errors.push(rec[er].to_string());
        }
    }
    (count, errors)
}

#[test]
fn a_failed_drop_is_a_row_and_the_study_goes_on() {
    let mut study = small_study();
    // Case 2 gets an impossible sensor (negative noise level): its drop fails.
    study.cases[2].lidar.enabled = true;
    study.cases[2].lidar.noise_std = -1.0;
    let never = AtomicBool::new(false);
    let run = study.run_all(&|_| {}, &never);
    assert_eq!(run.records.len(), 5);
    assert_eq!(run.failed.len(), 1);
    assert!(run.not_run.is_empty() && !run.interrupted && !run.is_complete());
    assert_eq!(run.failed[0].case, study.cases[2]);
    // The first-error API still reports it.
    assert!(study.run(&|_| {}).is_err());
    let dir = std::env::temp_dir().join(format!("recede-study-fail-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let rows = write_run_outputs(&dir, &study, &run).unwrap();
    assert_eq!(rows.iter().map(|r| r.drops).sum::<usize>(), 5);
    let (count, errors) = statuses(&dir);
    assert_eq!(count.get("ok"), Some(&5));
    assert_eq!(count.get("failed"), Some(&1));
    assert_eq!(errors.len(), 1);
    assert!(errors[0].contains("noise"), "{}", errors[0]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_stop_request_starts_no_further_drop_and_lists_the_rest() {
    let study = small_study();
    let stop = AtomicBool::new(false);
    let flown = AtomicUsize::new(0);
    // Raise the stop after the second finished drop (as a Ctrl-C would).
    let progress = |_| {
        if flown.fetch_add(1, Ordering::SeqCst) + 1 >= 2 {
            stop.store(true, Ordering::SeqCst);
        }
    };
    let run = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap()
        .install(|| study.run_all(&progress, &stop));
    assert!(run.interrupted);
    assert_eq!(run.records.len(), 2, "one thread: exactly two drops flown");
    assert_eq!(run.not_run.len(), 4);
    let dir = std::env::temp_dir().join(format!("recede-study-stop-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    write_run_outputs(&dir, &study, &run).unwrap();
    let (count, _) = statuses(&dir);
    assert_eq!(count.get("ok"), Some(&2));
    assert_eq!(count.get("not_run"), Some(&4));
    // Only the five outputs: no temporary file is left behind.
    let mut names: Vec<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    assert_eq!(
        names,
        [
            "drops.csv",
            "miss_vs_wind.svg",
            "summary.csv",
            "touchdown.svg",
            "tracks.svg"
        ]
    );
    let _ = std::fs::remove_dir_all(&dir);
}
