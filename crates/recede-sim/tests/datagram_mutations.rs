//! Bounded, seeded property test of the plant-link datagram decoder:
//! thousands of mutated datagrams, unkeyed and keyed, must each decode or
//! give a typed error (`Datagram` or `LinkAuth`), never panic; on a keyed
//! link no mutation of the authenticated bytes may pass. The open-ended
//! version is `cargo fuzz run link_datagram` (fuzz/README.md).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use recede_sim::link::{Kind, LinkKey, Packet, HEADER_LEN, MAX_DATAGRAM};
use recede_sim::SimError;

fn valid(rng: &mut StdRng, key: Option<&LinkKey>) -> Vec<u8> {
    let kind = [Kind::Hello, Kind::Command, Kind::Measurement, Kind::Bye][rng.random_range(0..4)];
    let n = match kind {
        Kind::Command => 2,
        Kind::Measurement => 9,
        _ => 0,
    };
    let values: Vec<f64> = (0..n).map(|_| rng.random_range(-10.0..10.0)).collect();
    let mut p = Packet::new(kind, rng.random(), rng.random(), rng.random(), &values);
    p.flags = rng.random_range(0..4);
    p.ack = rng.random();
    let mut buf = [0u8; MAX_DATAGRAM];
    let len = p.encode(&mut buf, key);
    buf[..len].to_vec()
}

const SPECIAL: &[u8] = &[0, 1, 2, 3, 4, 5, 0x7f, 0x80, 0xff, b'R', 32, 33];

fn mutate(rng: &mut StdRng, d: &mut Vec<u8>) {
    for _ in 0..rng.random_range(1..=3) {
        match rng.random_range(0..7) {
            0 if !d.is_empty() => {
                let i = rng.random_range(0..d.len());
                d[i] ^= 1 << rng.random_range(0..8);
            }
            1 if !d.is_empty() => {
                let i = rng.random_range(0..d.len());
                d[i] = SPECIAL[rng.random_range(0..SPECIAL.len())];
            }
            2 => d.truncate(rng.random_range(0..=d.len())),
            3 => {
                let extra = rng.random_range(1..64);
                d.extend((0..extra).map(|_| rng.random::<u8>()));
            }
            4 if d.len() >= HEADER_LEN => {
                // A hostile value count, or a NaN/inf value.
                let n: u16 = [0, 1, 2, 9, 31, 32, 33, 255, u16::MAX][rng.random_range(0..9)];
                d[32..34].copy_from_slice(&n.to_le_bytes());
            }
            5 if d.len() >= HEADER_LEN + 8 => {
                let v =
                    [f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX][rng.random_range(0..4)];
                d[HEADER_LEN..HEADER_LEN + 8].copy_from_slice(&v.to_le_bytes());
            }
            _ => {
                let n = rng.random_range(0..400);
                *d = (0..n).map(|_| rng.random::<u8>()).collect();
            }
        }
    }
}

#[test]
fn mutated_datagrams_decode_or_give_a_typed_error() {
    let key = LinkKey::from_bytes(b"property-test key, 32 bytes long").unwrap();
    let mut rng = StdRng::seed_from_u64(0xD47A_6A11);
    let (mut ok, mut malformed, mut unauth, mut forged) = (0, 0, 0, 0);
    // 3 x 2000 cases: well under a second.
    for round in 0..6000 {
        let keyed = round % 3 != 0;
        let k = keyed.then_some(&key);
        let original = valid(&mut rng, k);
        let mut d = original.clone();
        mutate(&mut rng, &mut d);
        let r = std::panic::catch_unwind(|| Packet::decode(&d, k))
            .unwrap_or_else(|_| panic!("panic decoding {d:02x?}"));
        match r {
            Ok(p) => {
                assert!(p.n <= 32 && p.values().iter().all(|v| v.is_finite()));
                if keyed && d != original {
                    // The tag covers every byte but itself: only an
                    // unchanged datagram may pass.
                    forged += 1;
                }
                ok += 1;
            }
            Err(SimError::Datagram { .. }) => malformed += 1,
            Err(SimError::LinkAuth { .. }) => unauth += 1,
            Err(e) => panic!("untyped error {e:?}"),
        }
    }
    eprintln!("{ok} decoded, {malformed} malformed, {unauth} unauthenticated, {forged} forged");
    assert_eq!(forged, 0, "a mutated keyed datagram passed authentication");
    assert!(
        malformed > 1000 && unauth > 500 && ok > 50,
        "{ok} {malformed} {unauth}"
    );
}
