//! The recorded-QP-sequence loader (mpc-qp-sequence/v1): the JSON as
//! `QpSequence::load` reads it, its check, and every problem it yields.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recede_sim::qpseq::QpSequence;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(seq) = serde_json::from_str::<QpSequence>(text) else {
        return;
    };
    if seq.check().is_ok() {
        for i in 0..seq.len() {
            let _ = seq.problem(i);
        }
    }
});
