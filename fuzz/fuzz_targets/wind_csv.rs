//! The wind-profile CSV parser (recede-plants): any text parses or gives a
//! typed error; a parsed profile has strictly increasing heights.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recede_plants::wind::WindProfile;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(w) = WindProfile::parse(text, Path::new("fuzz.csv")) {
        assert!(w.altitudes().windows(2).all(|p| p[0] < p[1]));
    }
});
