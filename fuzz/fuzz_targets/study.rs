//! The drop-study parser and its expansion into cases: any TOML parses and
//! expands, or gives a typed error. Wind files are looked up under a
//! directory that does not exist, so no file of the machine is read.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recede_sim::parafoil::study::{Study, StudySpec};
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(spec) = StudySpec::parse(src, Path::new("fuzz.toml")) {
        let _ = Study::new(spec, Path::new("/nonexistent-recede-fuzz"));
    }
});
