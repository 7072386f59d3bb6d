//! The scenario parser and builder: any TOML parses and builds, or gives a
//! typed error (sizes are range-checked before anything is allocated).
#![no_main]

use libfuzzer_sys::fuzz_target;
use recede_sim::scenario::Scenario;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(src) = std::str::from_utf8(data) else {
        return;
    };
    let path = Path::new("fuzz.toml");
    if let Ok(sc) = Scenario::parse(src, path) {
        let _ = sc.build(src, path);
    }
});
