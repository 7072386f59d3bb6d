//! The plant-link datagram decoder, unkeyed and keyed: any bytes decode or
//! give a typed error; a decoded datagram has at most 32 finite values.
#![no_main]

use libfuzzer_sys::fuzz_target;
use recede_sim::link::{LinkKey, Packet, MAX_VALUES};
use std::sync::OnceLock;

static KEY: OnceLock<LinkKey> = OnceLock::new();

fuzz_target!(|data: &[u8]| {
    let key = KEY.get_or_init(|| {
        LinkKey::from_bytes(b"fuzzing key, thirty-two bytes..!").expect("a 32-byte key is valid")
    });
    for k in [None, Some(key)] {
        if let Ok(p) = Packet::decode(data, k) {
            assert!(p.n <= MAX_VALUES);
            assert!(p.values().iter().all(|v| v.is_finite()));
        }
    }
});
