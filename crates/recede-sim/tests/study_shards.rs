//! Drop studies in shards: the merged shards give the whole study's outputs.
//!
//! Two checks. (1) Shards flown separately (different thread counts) agree
//! with the unsharded run in every deterministic column: miss statistics,
//! touchdowns, solve counts, statuses (the compute times are wall-clock
//! measurements and differ between any two runs). (2) The merge itself is
//! exact: the unsharded run's flights, cut into shard files (through JSON
//! text) and merged, write byte-identical drops.csv, summary.csv and
//! figures.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::parafoil::outputs::{write_run_outputs, TRACKS};
use recede_sim::parafoil::shard::{
    merge, outcome_of, run_shard, Shard, ShardDrop, ShardOutcome, ShardOutput, SHARD_FORMAT,
};
use recede_sim::parafoil::study::{Study, StudyLimits, StudySpec, SummaryRow};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

/// 2 radii x 2 points x 2 winds x (LIDAR off + on with noise) x 2 seeds = 32 drops,
/// with a noisy sensor so that the seeds matter.
const STUDY: &str = r#"
kind = "study"
name = "shards"
seeds = [3, 4]
[points]
radii = [1.0, 0.5]
per_circle = 2
altitude = 400.0
[winds]
constant_speeds = [5.0, 15.0]
[lidar]
look_ahead = [200.0]
enabled = [false, true]
noise_std = [2.0]
"#;

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("recede-shards-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn study(dir: &Path) -> (Study, StudyLimits) {
    let path = dir.join("shards.toml");
    std::fs::write(&path, STUDY).unwrap();
    let (spec, limits) = StudySpec::load_with_limits(&path).unwrap();
    (Study::with_limits(spec, dir, limits).unwrap(), limits)
}

fn pool(threads: usize) -> rayon::ThreadPool {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap()
}

/// The summary without the wall-clock columns.
fn deterministic(rows: &[SummaryRow]) -> Vec<SummaryRow> {
    rows.iter()
        .map(|r| SummaryRow {
            mean_compute: 0.0,
            max_compute: 0.0,
            ..r.clone()
        })
        .collect()
}

/// drops.csv without the compute-time columns.
fn drops_without_times(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("drops.csv")).unwrap();
    let h = r.headers().unwrap().clone();
    let keep: Vec<usize> = (0..h.len())
        .filter(|&i| !h[i].starts_with("compute_"))
        .collect();
    assert_eq!(keep.len(), h.len() - 3);
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            keep.iter().map(|&i| rec[i].to_string()).collect()
        })
        .collect()
}

#[test]
fn shards_flown_separately_merge_to_the_unsharded_study() {
    let dir = tmp("separate");
    let (study, limits) = study(&dir);
    assert_eq!(study.cases.len(), 32);
    let never = AtomicBool::new(false);
    let whole = pool(2).install(|| study.run_all(&|_| {}, &never));
    assert!(whole.is_complete());
    // Four shards, each on its own pool, through their JSON text.
    let shards: Vec<ShardOutput> = (1..=4)
        .map(|i| {
            let s = Shard::new(i, 4).unwrap();
            let out = pool(1 + i % 2)
                .install(|| run_shard(&study, limits, &dir, s, &|_| {}, &never))
                .unwrap();
            assert_eq!(out.format, SHARD_FORMAT);
            assert_eq!(out.drops.len(), 8);
            ShardOutput::from_json(&out.to_json().unwrap(), "test").unwrap()
        })
        .collect();
    // Shard order does not matter.
    let reversed: Vec<ShardOutput> = shards.iter().rev().cloned().collect();
    let (merged_study, merged) = merge(&reversed, None).unwrap();
    assert!(merged.is_complete());
    assert_eq!(merged_study.cases, study.cases);
    // Same seeds: every flight identical to the unsharded one (a different
    // seed would move the noisy-LIDAR touchdowns by feet).
    for (a, b) in merged.records.iter().zip(&whole.records) {
        assert_eq!(a.case, b.case);
        assert_eq!(a.result.touchdown, b.result.touchdown, "{:?}", a.case);
        assert_eq!(a.result.solves, b.result.solves);
    }
    let (d1, d2) = (dir.join("whole"), dir.join("merged"));
    let rows_whole = write_run_outputs(&d1, &study, &whole).unwrap();
    let rows_merged = write_run_outputs(&d2, &merged_study, &merged).unwrap();
    assert_eq!(deterministic(&rows_merged), deterministic(&rows_whole));
    assert_eq!(drops_without_times(&d2), drops_without_times(&d1));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_merge_reproduces_the_unsharded_outputs_byte_for_byte() {
    let dir = tmp("exact");
    let (study, limits) = study(&dir);
    let never = AtomicBool::new(false);
    let whole = pool(2).install(|| study.run_all(&|_| {}, &never));
    assert!(whole.is_complete());
    // run_all returns records in case order: record k is case k.
    let count = 3;
    let mut shards: Vec<ShardOutput> = (1..=count)
        .map(|i| ShardOutput {
            format: SHARD_FORMAT.into(),
            study: study.name.clone(),
            spec: study.spec.clone(),
            limits,
            base: dir.clone(),
            cases: study.cases.len(),
            shard: Shard::new(i, count).unwrap(),
            drops: Vec::new(),
        })
        .collect();
    for (k, r) in whole.records.iter().enumerate() {
        assert_eq!(r.case, study.cases[k]);
        shards[k % count].drops.push(ShardDrop {
            case: k,
            outcome: outcome_of(&r.result, r.case.point < TRACKS),
        });
    }
    let files: Vec<PathBuf> = shards.iter().map(|s| s.write(&dir).unwrap()).collect();
    let loaded: Vec<ShardOutput> = files
        .iter()
        .map(|f| ShardOutput::load(f).unwrap())
        .collect();
    assert_eq!(loaded, shards, "the JSON round trip is exact");
    let (merged_study, merged) = merge(&loaded, Some(&dir)).unwrap();
    let (d1, d2) = (dir.join("whole"), dir.join("merged"));
    let rows_whole = write_run_outputs(&d1, &study, &whole).unwrap();
    let rows_merged = write_run_outputs(&d2, &merged_study, &merged).unwrap();
    assert_eq!(
        rows_merged, rows_whole,
        "summary rows, compute times included"
    );
    for f in [
        "drops.csv",
        "summary.csv",
        "tracks.svg",
        "touchdown.svg",
        "miss_vs_wind.svg",
    ] {
        let (a, b) = (
            std::fs::read(d1.join(f)).unwrap(),
            std::fs::read(d2.join(f)).unwrap(),
        );
        assert!(a == b, "{f} differs");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_set_of_shards_is_refused_with_the_reason() {
    let dir = tmp("bad");
    let (mut study, limits) = study(&dir);
    study.cases.truncate(4);
    let never = AtomicBool::new(false);
    let mk = |i, n| {
        run_shard(
            &study,
            limits,
            &dir,
            Shard::new(i, n).unwrap(),
            &|_| {},
            &never,
        )
    };
    let (a, b, c) = (mk(1, 3).unwrap(), mk(2, 3).unwrap(), mk(3, 3).unwrap());
    let err = |v: &[ShardOutput]| merge(v, None).err().map(|e| e.to_string()).unwrap();
    assert!(err(&[a.clone(), c.clone()]).contains("missing shard(s) 2/3 of 3"));
    assert!(err(&[a.clone(), a.clone(), b.clone()]).contains("shard 1/3 is given twice"));
    let other = mk(1, 2).unwrap();
    assert!(err(&[a.clone(), other]).contains("one of 2 shards"));
    let mut wrong = b.clone();
    wrong.drops.pop();
    assert!(err(&[a.clone(), wrong, c.clone()]).contains("not its own"));
    // Truncated cases: the rebuilt study has 32, the shards say 4.
    assert!(err(&[a, b, c]).contains("expands to 32 cases"));
    assert!(merge(&[], None).is_err());
    let e = ShardOutput::from_json("{\"format\": 1}", "x.json")
        .err()
        .unwrap();
    assert!(
        e.to_string().contains("x.json: not a drop-study shard"),
        "{e}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_failed_drop_stays_failed_through_the_merge() {
    let dir = tmp("failed");
    let (mut study, limits) = study(&dir);
    study.cases[1].lidar.noise_std = -1.0;
    study.cases[1].lidar.enabled = true;
    let never = AtomicBool::new(false);
    let s = run_shard(
        &study,
        limits,
        &dir,
        Shard::new(2, 30).unwrap(),
        &|_| {},
        &never,
    )
    .unwrap();
    assert_eq!(s.counts(), (1, 1, 0));
    assert!(
        matches!(&s.drops[0].outcome, ShardOutcome::Failed { error } if error.contains("noise"))
    );
    let _ = std::fs::remove_dir_all(&dir);
}
