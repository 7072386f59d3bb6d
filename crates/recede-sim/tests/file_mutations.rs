//! Bounded, seeded property test of the scenario and drop-study parsers:
//! thousands of mutations of the shipped `scenarios/*.toml` (hostile
//! numbers, wrong types, deleted or repeated lines, stray bytes, cut
//! files, paths as names) must each parse and build, or give a typed
//! [`SimError`] that names the file; never panic. The open-ended versions
//! are `cargo fuzz run scenario` / `cargo fuzz run study` (README "Fuzzing").
//!
//! Building is what allocates, so every mutated file gets a `[limits]`
//! table smaller than the defaults (appended after mutating, so a mutation
//! cannot raise it): the test checks that the limits are obeyed, not how
//! fast a 5000-step horizon condenses in debug.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use recede_sim::parafoil::study::{Study, StudySpec};
use recede_sim::scenario::Scenario;
use recede_sim::SimError;
use std::path::{Path, PathBuf};

/// Values a careless user or an attacker might write.
const NUMBERS: &[&str] = &[
    "0",
    "-1",
    "1",
    "0.5",
    "-0.0",
    "nan",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e-300",
    "5e-324",
    "9223372036854775807",
    "-9223372036854775808",
    "4294967296",
    "2147483648",
    "1e9",
    "1e12",
    "100000",
];
const OTHERS: &[&str] = &[
    "\"../x\"",
    "\"/tmp/abs\"",
    "\"\"",
    "\"a/b\"",
    "[]",
    "{}",
    "[1e308]",
    "[nan, 1]",
    "true",
    "\"nmpc\"",
    "\"linear\"",
    "[[1.0]]",
];
const KEYS: &[&str] = &[
    "horizon",
    "dt",
    "substeps",
    "duration",
    "per_circle",
    "synthetic",
    "spacing",
    "look_ahead",
    "prediction_substeps",
    "control_horizon",
    "count",
    "max_iterations",
    "bogus",
];
const BYTES: &[&str] = &[
    "[", "]", "=", "\"", "{", "}", "\0", "é", "\\", "#", ".", "\r",
];

/// The byte ranges of number-like tokens after the `=` of a line.
fn numbers(line: &str) -> Vec<(usize, usize)> {
    let Some(eq) = line.find('=') else {
        return Vec::new();
    };
    let b = line.as_bytes();
    let mut out = Vec::new();
    let mut i = eq + 1;
    while i < b.len() {
        if b[i].is_ascii_digit() || (b[i] == b'-' && b.get(i + 1).is_some_and(u8::is_ascii_digit)) {
            let s = i;
            i += 1;
            while i < b.len() && (b[i].is_ascii_digit() || b"._eE+-".contains(&b[i])) {
                i += 1;
            }
            out.push((s, i));
        } else {
            i += 1;
        }
    }
    out
}

fn boundary(s: &str, mut k: usize) -> usize {
    while !s.is_char_boundary(k) {
        k -= 1;
    }
    k
}

fn mutate(rng: &mut StdRng, text: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..rng.random_range(1..=3) {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let i = rng.random_range(0..lines.len());
        let spans = numbers(&lines[i]);
        match rng.random_range(0..10) {
            0..=3 if !spans.is_empty() => {
                let (a, b) = spans[rng.random_range(0..spans.len())];
                let v = if rng.random_bool(0.7) {
                    NUMBERS[rng.random_range(0..NUMBERS.len())].to_string()
                } else {
                    // Scale the value by a power of ten.
                    let v: f64 = lines[i][a..b].parse().unwrap_or(1.0);
                    format!("{:e}", v * 10f64.powi(rng.random_range(-12..=12)))
                };
                lines[i].replace_range(a..b, &v);
            }
            4 if lines[i].contains('=') => {
                let eq = lines[i].find('=').unwrap();
                let v = OTHERS[rng.random_range(0..OTHERS.len())];
                lines[i] = format!("{} {v}", &lines[i][..=eq]);
            }
            5 => {
                lines.remove(i);
            }
            6 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            7 => {
                let k = KEYS[rng.random_range(0..KEYS.len())];
                let v = NUMBERS[rng.random_range(0..NUMBERS.len())];
                lines.insert(i, format!("{k} = {v}"));
            }
            8 => {
                let l = &lines[i];
                let at = boundary(l, rng.random_range(0..=l.len()));
                let b = BYTES[rng.random_range(0..BYTES.len())];
                lines[i].insert_str(at, b);
            }
            _ => {
                // Cut the file (at a line) or a line (at a character).
                if rng.random_bool(0.5) {
                    lines.truncate(i);
                } else {
                    let l = &lines[i];
                    let at = boundary(l, rng.random_range(0..=l.len()));
                    lines[i].truncate(at);
                }
            }
        }
    }
    lines.join("\n")
}

fn seeds(study: bool) -> Vec<(String, String)> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios");
    let mut out: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let name = p.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read_to_string(&p).unwrap())
        })
        .filter(|(_, t)| t.contains("[points]") == study)
        .collect();
    out.sort();
    assert!(!out.is_empty());
    out
}

/// Where errors name the mutated file (never read: the text is passed).
fn fake_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../scenarios")
        .join(format!("mutated-{name}"))
}

/// Appended after mutating: small limits, so a build stays cheap in debug.
const SCENARIO_LIMITS: &str = "\n[limits]\nmax_horizon = 120\nmax_steps = 5000\n\
    max_plant_steps = 200000\nmax_memory_mib = 8\nmax_prediction_steps = 200000\n\
    max_dimension = 20\nmax_reference_rows = 10000\n";
const STUDY_LIMITS: &str = "\n[limits]\nmax_drops = 400\nmax_steps = 5000\n\
    max_horizon = 20\nmax_samples = 2000\nmax_winds = 30\n";

fn check_error(e: &SimError, file: &str, text: &str) {
    let msg = e.to_string();
    match e {
        // The drop count of a study is known once its wind files are
        // listed, in `Study::with_limits`, which has no file name: the CLI
        // adds it (`PATH: expanding the study`).
        SimError::Experiment { reason, .. } => {
            assert!(reason.contains("limits."), "{msg}\nfor\n{text}");
        }
        // A wind file's error names the wind file.
        SimError::Plant(_) => assert!(msg.contains(".csv") || msg.contains(file), "{msg}"),
        SimError::Scenario { .. } | SimError::Io { .. } => {
            assert!(
                msg.contains(file),
                "the error does not name {file}: {msg}\nfor\n{text}"
            );
            assert!(!msg.contains(&format!("{file}:0:")), "line 0 in {msg}");
        }
        _ => panic!("untyped error {e:?} for\n{text}"),
    }
}

#[test]
fn mutated_scenarios_build_or_give_a_typed_error() {
    let seeds = seeds(false);
    let mut rng = StdRng::seed_from_u64(0x5CE_11A);
    let (mut built, mut refused) = (0, 0);
    for _ in 0..2000 {
        let (name, text) = &seeds[rng.random_range(0..seeds.len())];
        let mut t = mutate(&mut rng, text);
        // A mutation may have written a [limits] table of its own: it is a
        // duplicate table then, an error like any other.
        t.push_str(SCENARIO_LIMITS);
        let path = fake_path(name);
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        let r = std::panic::catch_unwind(|| {
            Scenario::parse(&t, &path).and_then(|sc| sc.build(&t, &path).map(|_| ()))
        })
        .unwrap_or_else(|_| panic!("panic on\n{t}"));
        match r {
            Ok(()) => built += 1,
            Err(e) => {
                check_error(&e, &file, &t);
                refused += 1;
            }
        }
    }
    eprintln!("{built} built, {refused} refused");
    assert!(built > 100 && refused > 500, "{built} {refused}");
}

#[test]
fn mutated_studies_expand_or_give_a_typed_error() {
    let seeds = seeds(true);
    let mut rng = StdRng::seed_from_u64(0x57_0D1);
    let (mut built, mut refused) = (0, 0);
    for _ in 0..1000 {
        let (name, text) = &seeds[rng.random_range(0..seeds.len())];
        let mut t = mutate(&mut rng, text);
        t.push_str(STUDY_LIMITS);
        let path = fake_path(name);
        let file = path.file_name().unwrap().to_string_lossy().into_owned();
        let base = path.parent().unwrap().to_path_buf();
        let r = std::panic::catch_unwind(|| {
            let spec = StudySpec::parse(&t, &path)?;
            let limits = recede_sim::parafoil::study::StudyLimits::parse(&t, &path)?;
            Study::with_limits(spec, &base, limits).map(|_| ())
        })
        .unwrap_or_else(|_| panic!("panic on\n{t}"));
        match r {
            Ok(()) => built += 1,
            Err(e) => {
                check_error(&e, &file, &t);
                refused += 1;
            }
        }
    }
    eprintln!("{built} expanded, {refused} refused");
    assert!(built > 50 && refused > 200, "{built} {refused}");
}
