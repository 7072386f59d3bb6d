//! Drop studies in shards: a deterministic slice of a study's cases, run
//! anywhere, and the merge of the slices into the whole study's outputs.
//!
//! Shard `i` of `N` (1-based, `--shard i/N`) flies the cases whose index
//! `k` (in [`Study::cases`] order) has `k mod N = i - 1`: a strided slice,
//! so every shard gets a share of every wind and sensor setting. A drop's
//! LIDAR seed depends on its case only (never on its shard or thread), so a
//! case flies the same in a shard as in the whole study.
//!
//! A shard writes one [`ShardOutput`] (`shard-i-of-N.json`, format
//! [`SHARD_FORMAT`]): the study spec, its limits and the directory its wind
//! files are relative to, and per case its index and outcome. Every float
//! is written as the shortest decimal that parses back to the same bits, so
//! [`merge`] rebuilds the records exactly; in case order, the summary
//! (groups in first-appearance order, sums in case order) and every output
//! file are those of the unsharded run of the same flights. Compute times
//! are wall-clock measurements: two runs of the same case agree in every
//! column but those.
//!
//! Tracks are kept only for the drops [`super::outputs::tracks_figure`]
//! can draw (the first [`super::outputs::TRACKS`] drop points), which keeps
//! a shard of a large study small.

use super::drop::DropResult;
use super::outputs::TRACKS;
use super::study::{Case, DropRecord, FailedDrop, Study, StudyLimits, StudyRun, StudySpec};
use crate::error::{Result, SimError};
use rayon::prelude::*;
use recede_plants::parafoil::Touchdown;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};

/// The format tag of a shard file.
pub const SHARD_FORMAT: &str = "recede-drop-shard/v1";

/// Shard `index` of `count` (1-based): the cases `k` with `k mod count = index - 1`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 1-based index, `1..=count`.
    pub index: usize,
    /// Number of shards, at least 1.
    pub count: usize,
}

fn shard_error(reason: String) -> SimError {
    SimError::Setting {
        name: "shard".into(),
        reason,
    }
}

impl Shard {
    /// The whole study as one shard.
    pub const WHOLE: Shard = Shard { index: 1, count: 1 };

    /// Shard `index` of `count`.
    ///
    /// # Errors
    /// [`SimError::Setting`] unless `1 <= index <= count`.
    pub fn new(index: usize, count: usize) -> Result<Shard> {
        if count == 0 || index == 0 || index > count {
            return Err(shard_error(format!(
                "shard {index}/{count}: need 1 <= i <= N (1-based, e.g. 1/4 .. 4/4)"
            )));
        }
        Ok(Shard { index, count })
    }

    /// Whether case `k` (0-based) belongs to this shard.
    pub fn contains(&self, k: usize) -> bool {
        k % self.count == self.index - 1
    }

    /// The case indices of this shard among `n` cases, ascending.
    pub fn case_indices(&self, n: usize) -> Vec<usize> {
        (self.index - 1..n).step_by(self.count).collect()
    }

    /// The file name of this shard's output: `shard-i-of-N.json`.
    pub fn file_name(&self) -> String {
        format!("shard-{}-of-{}.json", self.index, self.count)
    }
}

impl fmt::Display for Shard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

impl FromStr for Shard {
    type Err = SimError;

    /// Parses `i/N`.
    fn from_str(s: &str) -> Result<Shard> {
        let bad = || shard_error(format!("{s:?} is not i/N with integers 1 <= i <= N"));
        let (i, n) = s.split_once('/').ok_or_else(bad)?;
        let i = i.trim().parse::<usize>().map_err(|_| bad())?;
        let n = n.trim().parse::<usize>().map_err(|_| bad())?;
        Shard::new(i, n)
    }
}

/// An `f64` written as the shortest decimal string that parses back to the
/// same bits (`"NaN"`, `"inf"` and `"-inf"` included): JSON numbers are not
/// guaranteed to round-trip through every parser.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exact(pub f64);

impl Serialize for Exact {
    fn serialize<S: Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&format!("{:?}", self.0))
    }
}

impl<'de> Deserialize<'de> for Exact {
    fn deserialize<D: Deserializer<'de>>(d: D) -> std::result::Result<Exact, D::Error> {
        let s = String::deserialize(d)?;
        s.parse::<f64>()
            .map(Exact)
            .map_err(|_| serde::de::Error::custom(format!("{s:?} is not a float")))
    }
}

fn exact4(v: [f64; 4]) -> [Exact; 4] {
    v.map(Exact)
}

fn plain4(v: [Exact; 4]) -> [f64; 4] {
    v.map(|e| e.0)
}

/// What happened to one case of a shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum ShardOutcome {
    /// Flown to touchdown.
    Ok {
        /// `[t, north, east, heading]` at touchdown.
        touchdown: [Exact; 4],
        /// Guidance calls.
        solves: usize,
        /// Total guidance time (s).
        compute_total: Exact,
        /// Longest guidance call (s).
        compute_max: Exact,
        /// `[t, north, east, heading]` every Ts; empty for drops no figure draws.
        track: Vec<[Exact; 4]>,
    },
    /// The drop failed.
    Failed {
        /// The error, as text.
        error: String,
    },
    /// Not flown (a stop was requested).
    NotRun,
}

/// One case of a shard.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardDrop {
    /// Index of the case in the whole study's case list.
    pub case: usize,
    /// Its outcome.
    #[serde(flatten)]
    pub outcome: ShardOutcome,
}

/// The output of one shard (`shard-i-of-N.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ShardOutput {
    /// [`SHARD_FORMAT`].
    pub format: String,
    /// The study's name.
    pub study: String,
    /// The study spec (as parsed).
    pub spec: StudySpec,
    /// Its `[limits]`.
    pub limits: StudyLimits,
    /// The directory the spec's wind files are relative to.
    pub base: PathBuf,
    /// Number of cases of the whole study.
    pub cases: usize,
    /// Which shard this is.
    pub shard: Shard,
    /// The shard's cases, ascending.
    pub drops: Vec<ShardDrop>,
}

impl ShardOutput {
    /// Parses a shard file's text (`origin` names it in errors).
    ///
    /// # Errors
    /// [`SimError::Experiment`] for malformed JSON or another format.
    pub fn from_json(text: &str, origin: &str) -> Result<ShardOutput> {
        let out: ShardOutput = serde_json::from_str(text).map_err(|e| {
            merge_error(format!(
                "{origin}: not a drop-study shard ({SHARD_FORMAT}): {e}"
            ))
        })?;
        if out.format != SHARD_FORMAT {
            return Err(merge_error(format!(
                "{origin}: format {:?}, expected {SHARD_FORMAT:?}",
                out.format
            )));
        }
        Shard::new(out.shard.index, out.shard.count)
            .map_err(|e| merge_error(format!("{origin}: {e}")))?;
        Ok(out)
    }

    /// Reads a shard file.
    ///
    /// # Errors
    /// [`SimError::Io`], or as [`ShardOutput::from_json`].
    pub fn load(path: &Path) -> Result<ShardOutput> {
        let text = std::fs::read_to_string(path).map_err(|e| SimError::io(path, e))?;
        Self::from_json(&text, &path.display().to_string())
    }

    /// The shard as JSON text.
    ///
    /// # Errors
    /// [`SimError::Json`] (not expected: every field serialises).
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string(self)?)
    }

    /// Writes `dir/shard-i-of-N.json` atomically and returns its path.
    ///
    /// # Errors
    /// [`SimError::Io`].
    pub fn write(&self, dir: &Path) -> Result<PathBuf> {
        std::fs::create_dir_all(dir).map_err(|e| SimError::io(dir, e))?;
        let path = dir.join(self.shard.file_name());
        crate::atomic::write_atomic(&path, self.to_json()?.as_bytes())?;
        Ok(path)
    }

    /// Counts of `(flown, failed, not run)`.
    pub fn counts(&self) -> (usize, usize, usize) {
        let mut c = (0, 0, 0);
        for d in &self.drops {
            match d.outcome {
                ShardOutcome::Ok { .. } => c.0 += 1,
                ShardOutcome::Failed { .. } => c.1 += 1,
                ShardOutcome::NotRun => c.2 += 1,
            }
        }
        c
    }
}

fn merge_error(reason: String) -> SimError {
    SimError::Experiment {
        id: "drop merge".into(),
        reason,
    }
}

/// Flies the cases of `shard` in parallel (rayon) like [`Study::run_all`]:
/// a failed drop is kept with its error, and once `stop` is raised no
/// further drop starts. `limits` and `base` (the directory the wind files
/// are relative to; made absolute here) are recorded for [`merge`].
///
/// # Errors
/// [`SimError::Io`] if `base` cannot be made absolute.
pub fn run_shard(
    study: &Study,
    limits: StudyLimits,
    base: &Path,
    shard: Shard,
    progress: &(dyn Fn(usize) + Sync),
    stop: &AtomicBool,
) -> Result<ShardOutput> {
    // `Path::parent` of a bare file name is "", the current directory.
    let base = if base.as_os_str().is_empty() {
        Path::new(".")
    } else {
        base
    };
    let base = std::path::absolute(base).map_err(|e| SimError::io(base, e))?;
    let done = AtomicUsize::new(0);
    let drops = shard
        .case_indices(study.cases.len())
        .into_par_iter()
        .map(|k| {
            let c = &study.cases[k];
            if stop.load(Ordering::Relaxed) {
                return ShardDrop {
                    case: k,
                    outcome: ShardOutcome::NotRun,
                };
            }
            let outcome = match study.fly_case(c) {
                Ok(r) => outcome_of(&r.result, c.point < TRACKS),
                Err(e) => ShardOutcome::Failed {
                    error: e.to_string(),
                },
            };
            progress(done.fetch_add(1, Ordering::Relaxed) + 1);
            ShardDrop { case: k, outcome }
        })
        .collect();
    Ok(ShardOutput {
        format: SHARD_FORMAT.into(),
        study: study.name.clone(),
        spec: study.spec.clone(),
        limits,
        base,
        cases: study.cases.len(),
        shard,
        drops,
    })
}

/// The shard outcome of a flown drop (with its track if `keep_track`).
pub fn outcome_of(r: &DropResult, keep_track: bool) -> ShardOutcome {
    let td = &r.touchdown;
    ShardOutcome::Ok {
        touchdown: exact4([td.t, td.x, td.y, td.psi]),
        solves: r.solves,
        compute_total: Exact(r.compute_total),
        compute_max: Exact(r.compute_max),
        track: if keep_track {
            r.track.iter().map(|s| exact4(*s)).collect()
        } else {
            Vec::new()
        },
    }
}

/// Combines the outputs of all `N` shards of one study into the study and
/// its run, every list in case order: what [`Study::run_all`] of the whole
/// study gives for the same flights. The study is rebuilt from the spec in
/// the shards (its wind files relative to `base`, or to the shards' base
/// directory when `base` is `None`).
///
/// # Errors
/// [`SimError::Experiment`] naming the shard when the shards are of
/// different studies or shard counts, a shard is missing or given twice, or
/// a shard holds a case that is not its own; errors of [`Study::with_limits`].
pub fn merge(shards: &[ShardOutput], base: Option<&Path>) -> Result<(Study, StudyRun)> {
    let first = shards
        .first()
        .ok_or_else(|| merge_error("no shard files given".into()))?;
    let count = first.shard.count;
    let mut seen: Vec<Option<usize>> = vec![None; count];
    for (j, s) in shards.iter().enumerate() {
        let what = format!("shard {} (input {})", s.shard, j + 1);
        // Built in code rather than parsed: check the index here too.
        Shard::new(s.shard.index, s.shard.count)
            .map_err(|e| merge_error(format!("{what}: {e}")))?;
        if s.spec != first.spec || s.study != first.study || s.cases != first.cases {
            return Err(merge_error(format!(
                "{what} is of another study than shard {} ({:?}, {} cases vs {:?}, {} cases)",
                first.shard, s.study, s.cases, first.study, first.cases
            )));
        }
        if s.shard.count != count {
            return Err(merge_error(format!(
                "{what} is one of {} shards, shard {} one of {count}",
                s.shard.count, first.shard
            )));
        }
        let slot = seen
            .get_mut(s.shard.index - 1)
            .ok_or_else(|| merge_error(format!("{what}: index out of 1..={count}")))?;
        if let Some(prev) = slot.replace(j) {
            return Err(merge_error(format!(
                "shard {} is given twice (inputs {} and {})",
                s.shard,
                prev + 1,
                j + 1
            )));
        }
    }
    let missing: Vec<String> = seen
        .iter()
        .enumerate()
        .filter(|(_, s)| s.is_none())
        .map(|(i, _)| format!("{}/{count}", i + 1))
        .collect();
    if !missing.is_empty() {
        return Err(merge_error(format!(
            "missing shard(s) {} of {count}",
            missing.join(", ")
        )));
    }
    let mut outcomes: Vec<Option<&ShardOutcome>> = vec![None; first.cases];
    for s in shards {
        let expected = s.shard.case_indices(first.cases);
        let got: Vec<usize> = s.drops.iter().map(|d| d.case).collect();
        if got != expected {
            return Err(merge_error(format!(
                "shard {} holds {} cases, not its own {} (cases k with k mod {count} = {})",
                s.shard,
                got.len(),
                expected.len(),
                s.shard.index - 1
            )));
        }
        for d in &s.drops {
            outcomes[d.case] = Some(&d.outcome);
        }
    }
    let base = base.unwrap_or(&first.base);
    let study = Study::with_limits(first.spec.clone(), base, first.limits)?;
    if study.cases.len() != first.cases {
        return Err(merge_error(format!(
            "the study rebuilt from {} expands to {} cases, the shards to {} (changed wind files?)",
            base.display(),
            study.cases.len(),
            first.cases
        )));
    }
    let mut run = StudyRun::default();
    for (k, o) in outcomes.into_iter().enumerate() {
        let case: Case = study.cases[k];
        match o {
            Some(ShardOutcome::Ok {
                touchdown,
                solves,
                compute_total,
                compute_max,
                track,
            }) => {
                let [t, x, y, psi] = plain4(*touchdown);
                run.records.push(DropRecord {
                    case,
                    result: DropResult {
                        touchdown: Touchdown { t, x, y, psi },
                        track: track.iter().map(|s| plain4(*s)).collect(),
                        solves: *solves,
                        compute_total: compute_total.0,
                        compute_max: compute_max.0,
                    },
                });
            }
            Some(ShardOutcome::Failed { error }) => run.failed.push(FailedDrop {
                case,
                error: error.clone(),
            }),
            // Every index is some shard's (checked above); NotRun is the rest.
            Some(ShardOutcome::NotRun) | None => run.not_run.push(case),
        }
    }
    run.interrupted = !run.not_run.is_empty();
    Ok((study, run))
}

/// The shard files named by `inputs`: a file as given, a directory's
/// `shard-*-of-*.json` files in sorted order.
///
/// # Errors
/// [`SimError::Io`] for an unreadable directory; [`SimError::Experiment`]
/// if the inputs name no shard file.
pub fn shard_files(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut v: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| SimError::io(p, e))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.file_name().and_then(|n| n.to_str()).is_some_and(|n| {
                        n.starts_with("shard-") && n.contains("-of-") && n.ends_with(".json")
                    })
                })
                .collect();
            v.sort();
            files.extend(v);
        } else {
            files.push(p.clone());
        }
    }
    if files.is_empty() {
        return Err(merge_error(format!(
            "no shard-*-of-*.json file in {}",
            inputs
                .iter()
                .map(|p| p.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        )));
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_partition_the_cases() {
        for n in [0usize, 1, 7, 24] {
            for count in 1..6 {
                let mut all: Vec<usize> = (1..=count)
                    .flat_map(|i| {
                        Shard::new(i, count)
                            .map(|s| s.case_indices(n))
                            .unwrap_or_default()
                    })
                    .collect();
                all.sort_unstable();
                assert_eq!(all, (0..n).collect::<Vec<_>>(), "n = {n}, N = {count}");
            }
        }
    }

    #[test]
    fn shard_parsing_names_the_mistake() {
        assert_eq!(
            "2/4".parse::<Shard>().ok(),
            Some(Shard { index: 2, count: 4 })
        );
        for bad in ["0/4", "5/4", "1/0", "2", "a/b", "-1/3"] {
            let e = bad
                .parse::<Shard>()
                .err()
                .map(|e| e.to_string())
                .unwrap_or_default();
            assert!(e.contains("shard"), "{bad}: {e}");
        }
    }

    #[test]
    fn floats_round_trip_bit_for_bit() {
        for v in [0.1 + 0.2, -0.0, 1e-310, f64::MAX, f64::INFINITY, 1.0 / 3.0] {
            let s = serde_json::to_string(&Exact(v)).unwrap_or_default();
            let back: Exact = serde_json::from_str(&s).unwrap_or(Exact(f64::NAN));
            assert_eq!(back.0.to_bits(), v.to_bits(), "{s}");
        }
        let s = serde_json::to_string(&Exact(f64::NAN)).unwrap_or_default();
        let back: Exact = serde_json::from_str(&s).unwrap_or(Exact(0.0));
        assert!(back.0.is_nan());
    }
}
