//! Bounded, seeded property test of the wind-profile parser: thousands of
//! mutations of the shipped profiles (and of a tiny one) must each parse or
//! give a typed `PlantError::WindFile` naming the file; never panic. The
//! open-ended version is `cargo fuzz run wind_csv` (fuzz/README.md).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use recede_plants::wind::WindProfile;
use recede_plants::PlantError;
use std::path::Path;

/// Tokens a careless user or an attacker might put in a cell.
const CELLS: &[&str] = &[
    "",
    "nan",
    "NaN",
    "inf",
    "-inf",
    "1e308",
    "-1e308",
    "1e309",
    "0",
    "-0",
    "1e-320",
    "9223372036854775807",
    "18446744073709551616",
    "0x10",
    "1,2",
    "\"1\"",
    " 1 ",
    "1.5.5",
    "\u{feff}1",
    "é",
    "#",
    "\0",
];

fn mutate(rng: &mut ChaCha8Rng, text: &str) -> String {
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    for _ in 0..rng.random_range(1..=4) {
        if lines.is_empty() {
            lines.push(String::new());
        }
        let i = rng.random_range(0..lines.len());
        match rng.random_range(0..9) {
            0 => {
                lines.remove(i);
            }
            1 => {
                let l = lines[i].clone();
                lines.insert(i, l);
            }
            2 => {
                let j = rng.random_range(0..lines.len());
                lines.swap(i, j);
            }
            3 => {
                // Replace one cell by a hostile token.
                let mut cells: Vec<String> = lines[i].split(',').map(str::to_string).collect();
                let c = rng.random_range(0..cells.len());
                cells[c] = CELLS[rng.random_range(0..CELLS.len())].to_string();
                lines[i] = cells.join(",");
            }
            4 => {
                // Drop or add a cell.
                let mut cells: Vec<String> = lines[i].split(',').map(str::to_string).collect();
                if rng.random_bool(0.5) && cells.len() > 1 {
                    cells.pop();
                } else {
                    cells.push("7".into());
                }
                lines[i] = cells.join(",");
            }
            5 => {
                // Truncate the line at a char boundary.
                let l = &lines[i];
                let cut = rng.random_range(0..=l.len());
                let cut = (0..=cut)
                    .rev()
                    .find(|&k| l.is_char_boundary(k))
                    .unwrap_or(0);
                lines[i] = l[..cut].to_string();
            }
            6 => {
                // Random printable bytes.
                let n = rng.random_range(0..20);
                lines[i] = (0..n)
                    .map(|_| char::from(rng.random_range(b' '..=b'~')))
                    .collect();
            }
            7 => lines.truncate(i),
            _ => lines[i] = lines[i].replace(',', ";"),
        }
    }
    let mut s = lines.join(if rng.random_bool(0.1) { "\r\n" } else { "\n" });
    if rng.random_bool(0.5) {
        s.push('\n');
    }
    s
}

#[test]
fn mutated_wind_files_parse_or_give_a_typed_error() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/winds");
    let mut seeds: Vec<(String, String)> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "csv"))
        .take(3)
        .map(|p| {
            (
                p.display().to_string(),
                std::fs::read_to_string(&p).unwrap(),
            )
        })
        .collect();
    seeds.sort();
    seeds.push((
        "tiny.csv".into(),
        "# tiny\nz_agl_ft,w_north_ftps,w_east_ftps\n0,1,2\n100,3,4\n200,5,6\n".into(),
    ));
    assert!(
        seeds.len() >= 2,
        "shipped wind files not found in {}",
        dir.display()
    );
    let mut rng = ChaCha8Rng::seed_from_u64(0x5EED_0011);
    let (mut ok, mut errors) = (0usize, 0usize);
    // 4 seeds x 1500 mutations: a few seconds in the test profile.
    for (name, text) in &seeds {
        for _ in 0..1500 {
            let m = mutate(&mut rng, text);
            let file = Path::new("mutant.csv");
            let r = std::panic::catch_unwind(|| WindProfile::parse(&m, file));
            let r = r.unwrap_or_else(|_| panic!("panic on a mutation of {name}:\n{m}"));
            match r {
                Ok(w) => {
                    assert!(!w.altitudes().is_empty());
                    assert!(w.altitudes().windows(2).all(|p| p[0] < p[1]));
                    assert!(w.north().iter().chain(w.east()).all(|v| v.is_finite()));
                    ok += 1;
                }
                Err(e @ PlantError::WindFile { .. }) => {
                    assert!(e.to_string().starts_with("mutant.csv:"), "{e}");
                    errors += 1;
                }
                Err(e) => panic!("untyped error {e:?} on a mutation of {name}"),
            }
        }
    }
    eprintln!("{ok} parsed, {errors} typed errors");
    assert!(
        errors > 1000 && ok > 100,
        "{ok} parsed, {errors} errors: mutations too weak or too strong"
    );
}
