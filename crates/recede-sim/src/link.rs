//! The plant link: the stand-in for the rig's data-acquisition board. A
//! plant process ([`server`]) simulates the helicopter in wall-clock time and
//! streams measurements; the real-time controller ([`client`]) sends motor
//! voltages. Datagrams over UDP; the wire format (version 2) is documented in
//! `docs/plant-link.md` and implemented by [`Packet::encode`] / [`Packet::decode`].
//!
//! ```text
//! offset size  field
//!  0      4    magic "RCDL"
//!  4      1    version (2)
//!  5      1    kind: 1 HELLO, 2 COMMAND, 3 MEASUREMENT, 4 BYE
//!  6      2    flags (u16): bit 0 FAULT, bit 1 ON_STOP, bit 2 AUTH
//!  8      4    seq (u32): per sender, +1 per datagram
//! 12      4    ack (u32): MEASUREMENT: seq of the last COMMAND applied
//! 16      8    timestamp (u64): sender's monotonic clock, ns since it started
//! 24      8    session (u64): nonce chosen by the controller at HELLO
//! 32      2    n (u16): number of f64 values
//! 34      2    reserved (0)
//! 36     8n    values (f64)
//! 36+8n  32    AUTH only: HMAC-SHA256 tag over bytes 0 .. 36+8n
//! ```
//! All fields little-endian.

use crate::error::{Result, SimError};

pub mod auth;
pub mod client;
pub mod server;

pub use auth::LinkKey;
use auth::TAG_LEN;

/// The four bytes every datagram starts with.
pub const MAGIC: [u8; 4] = *b"RCDL";
/// The protocol version this build speaks (2: session nonce and optional
/// authentication tag; version 1 had neither).
pub const VERSION: u8 = 2;
/// Bytes before the values.
pub const HEADER_LEN: usize = 36;
/// Most values a datagram may carry.
pub const MAX_VALUES: usize = 32;
/// Largest datagram of this protocol (bytes), tag included.
pub const MAX_DATAGRAM: usize = HEADER_LEN + 8 * MAX_VALUES + TAG_LEN;
/// Flag: the plant lost the link and is ramping the motors to zero.
pub const FLAG_FAULT: u16 = 1;
/// Flag: the arm rests on the table stop.
pub const FLAG_ON_STOP: u16 = 2;
/// Flag: a 32-byte HMAC-SHA256 tag follows the values (the link is keyed).
pub const FLAG_AUTH: u16 = 4;
const KNOWN_FLAGS: u16 = FLAG_FAULT | FLAG_ON_STOP | FLAG_AUTH;

/// What a datagram is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// Controller -> plant: start a session (the plant resets to rest).
    Hello = 1,
    /// Controller -> plant: motor voltages `[v1, v2]` (V).
    Command = 2,
    /// Plant -> controller: `[t_plant, theta, thetadot, psi, psidot, phi, phidot, v1, v2]`.
    Measurement = 3,
    /// Controller -> plant: end the session (the plant ramps the motors to zero).
    Bye = 4,
}

impl Kind {
    fn from_u8(b: u8) -> Option<Kind> {
        match b {
            1 => Some(Kind::Hello),
            2 => Some(Kind::Command),
            3 => Some(Kind::Measurement),
            4 => Some(Kind::Bye),
            _ => None,
        }
    }
}

/// One datagram. `values` is a fixed array so that encoding and decoding
/// do not allocate; `n` of them are used.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Packet {
    /// The kind.
    pub kind: Kind,
    /// Flags (`FLAG_FAULT`, `FLAG_ON_STOP`; `FLAG_AUTH` is set by
    /// [`Packet::encode`] from the key, not by the caller).
    pub flags: u16,
    /// Sender's sequence number.
    pub seq: u32,
    /// Acknowledged command sequence number (measurements).
    pub ack: u32,
    /// Sender's clock (ns since it started).
    pub timestamp_ns: u64,
    /// The session nonce (chosen by the controller in its HELLO).
    pub session: u64,
    /// Number of values used.
    pub n: usize,
    /// The values (the first `n`).
    pub values: [f64; MAX_VALUES],
}

impl Packet {
    /// A packet of `kind` in `session` carrying `values` (at most
    /// [`MAX_VALUES`]; extra ones are dropped).
    pub fn new(kind: Kind, session: u64, seq: u32, timestamp_ns: u64, values: &[f64]) -> Packet {
        let n = values.len().min(MAX_VALUES);
        let mut v = [0.0; MAX_VALUES];
        v[..n].copy_from_slice(&values[..n]);
        Packet {
            kind,
            flags: 0,
            seq,
            ack: 0,
            timestamp_ns,
            session,
            n,
            values: v,
        }
    }

    /// The used values.
    pub fn values(&self) -> &[f64] {
        &self.values[..self.n]
    }

    /// Writes the datagram into `buf`, with the authentication tag of `key`
    /// if there is one (and `FLAG_AUTH` set); returns its length.
    pub fn encode(&self, buf: &mut [u8; MAX_DATAGRAM], key: Option<&LinkKey>) -> usize {
        let flags = if key.is_some() {
            self.flags | FLAG_AUTH
        } else {
            self.flags & !FLAG_AUTH
        };
        buf[0..4].copy_from_slice(&MAGIC);
        buf[4] = VERSION;
        buf[5] = self.kind as u8;
        buf[6..8].copy_from_slice(&flags.to_le_bytes());
        buf[8..12].copy_from_slice(&self.seq.to_le_bytes());
        buf[12..16].copy_from_slice(&self.ack.to_le_bytes());
        buf[16..24].copy_from_slice(&self.timestamp_ns.to_le_bytes());
        buf[24..32].copy_from_slice(&self.session.to_le_bytes());
        // n <= MAX_VALUES = 32 fits in u16.
        let n = self.n.min(MAX_VALUES);
        buf[32..34].copy_from_slice(&(n as u16).to_le_bytes());
        buf[34..36].copy_from_slice(&[0, 0]);
        for (i, v) in self.values[..n].iter().enumerate() {
            let o = HEADER_LEN + 8 * i;
            buf[o..o + 8].copy_from_slice(&v.to_le_bytes());
        }
        let body = HEADER_LEN + 8 * n;
        match key {
            Some(k) => {
                let tag = k.tag(&buf[..body]);
                buf[body..body + TAG_LEN].copy_from_slice(&tag);
                body + TAG_LEN
            }
            None => body,
        }
    }

    /// Parses a datagram and, on a keyed link (`key` given), checks its tag.
    ///
    /// # Errors
    /// [`SimError::Datagram`] for a short or long datagram, a wrong magic or
    /// version, an unknown kind or flag, a length that disagrees with `n`,
    /// or a non-finite value; [`SimError::LinkAuth`] for a datagram without
    /// a tag on a keyed link, with a tag on an unkeyed one, or with a wrong
    /// tag (checked in constant time before any value is read).
    pub fn decode(data: &[u8], key: Option<&LinkKey>) -> Result<Packet> {
        let bad = |reason: String| SimError::Datagram { reason };
        let auth = |reason: &str| SimError::LinkAuth {
            reason: reason.to_string(),
        };
        if data.len() < HEADER_LEN {
            return Err(bad(format!(
                "{} bytes, shorter than the {HEADER_LEN}-byte header",
                data.len()
            )));
        }
        if data[0..4] != MAGIC {
            return Err(bad(format!("bad magic {:02x?}", &data[0..4])));
        }
        if data[4] != VERSION {
            return Err(bad(format!(
                "version {} (this build speaks {VERSION})",
                data[4]
            )));
        }
        let kind =
            Kind::from_u8(data[5]).ok_or_else(|| bad(format!("unknown kind {}", data[5])))?;
        let u16_at = |o: usize| u16::from_le_bytes([data[o], data[o + 1]]);
        let u32_at =
            |o: usize| u32::from_le_bytes([data[o], data[o + 1], data[o + 2], data[o + 3]]);
        let u64_at = |o: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&data[o..o + 8]);
            u64::from_le_bytes(b)
        };
        let flags = u16_at(6);
        if flags & !KNOWN_FLAGS != 0 {
            return Err(bad(format!("unknown flags {flags:#06x}")));
        }
        let n = usize::from(u16_at(32));
        if n > MAX_VALUES {
            return Err(bad(format!("{n} values, more than {MAX_VALUES}")));
        }
        let tagged = flags & FLAG_AUTH != 0;
        let body = HEADER_LEN + 8 * n;
        let want = body + if tagged { TAG_LEN } else { 0 };
        if data.len() != want {
            return Err(bad(format!(
                "{} bytes, but the header announces {n} values{} ({want} bytes)",
                data.len(),
                if tagged { " and a tag" } else { "" }
            )));
        }
        match (key, tagged) {
            (Some(k), true) => {
                if !k.verify(&data[..body], &data[body..]) {
                    return Err(auth("wrong authentication tag (another key, or altered)"));
                }
            }
            (Some(_), false) => {
                return Err(auth("no authentication tag, but this end has a key"));
            }
            (None, true) => {
                return Err(auth(
                    "authentication tag, but this end has no key (--key FILE)",
                ));
            }
            (None, false) => {}
        }
        let mut values = [0.0; MAX_VALUES];
        for (i, v) in values.iter_mut().take(n).enumerate() {
            let o = HEADER_LEN + 8 * i;
            *v = f64::from_bits(u64_at(o));
            if !v.is_finite() {
                return Err(bad(format!("value {i} is not finite")));
            }
        }
        Ok(Packet {
            kind,
            flags: flags & !FLAG_AUTH,
            seq: u32_at(8),
            ack: u32_at(12),
            timestamp_ns: u64_at(16),
            session: u64_at(24),
            n,
            values,
        })
    }
}

/// Deterministic fault injection on the sending side of a link end (tests
/// and demonstrations): counting the datagrams this end sends from 1,
/// every `drop_every`-th is not sent, every `duplicate_every`-th is sent
/// twice, and every `swap_every`-th is held back and sent after the next
/// one (a reordering). 0 disables a fault.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FaultPlan {
    /// Drop every n-th datagram.
    pub drop_every: u32,
    /// Send every n-th datagram twice.
    pub duplicate_every: u32,
    /// Swap every n-th datagram with the next.
    pub swap_every: u32,
}

/// A UDP sender applying a [`FaultPlan`] and, on a keyed link, the
/// authentication tag; allocation-free.
#[derive(Debug)]
pub(crate) struct Sender {
    plan: FaultPlan,
    key: Option<LinkKey>,
    count: u32,
    held: Option<([u8; MAX_DATAGRAM], usize)>,
    buf: [u8; MAX_DATAGRAM],
    /// Datagrams the OS refused to send.
    pub(crate) send_errors: u64,
}

impl Sender {
    pub(crate) fn new(plan: FaultPlan, key: Option<LinkKey>) -> Self {
        Sender {
            plan,
            key,
            count: 0,
            held: None,
            buf: [0; MAX_DATAGRAM],
            send_errors: 0,
        }
    }

    fn raw(&mut self, sock: &std::net::UdpSocket, to: std::net::SocketAddr, data: &[u8]) {
        if sock.send_to(data, to).is_err() {
            self.send_errors += 1;
        }
    }

    /// Encodes and sends `p` to `to` without the fault plan (HELLO, BYE).
    pub(crate) fn send_direct(
        &mut self,
        sock: &std::net::UdpSocket,
        to: std::net::SocketAddr,
        p: &Packet,
    ) {
        let len = p.encode(&mut self.buf, self.key.as_ref());
        let data = self.buf;
        self.raw(sock, to, &data[..len]);
    }

    /// Encodes and sends `p` to `to`, applying the fault plan.
    pub(crate) fn send(
        &mut self,
        sock: &std::net::UdpSocket,
        to: std::net::SocketAddr,
        p: &Packet,
    ) {
        self.count = self.count.wrapping_add(1);
        let c = self.count;
        let hit = |every: u32| every > 0 && c % every == 0;
        let len = p.encode(&mut self.buf, self.key.as_ref());
        if hit(self.plan.drop_every) {
            return;
        }
        if hit(self.plan.swap_every) && self.held.is_none() {
            self.held = Some((self.buf, len));
            return;
        }
        let data = self.buf;
        self.raw(sock, to, &data[..len]);
        if hit(self.plan.duplicate_every) {
            self.raw(sock, to, &data[..len]);
        }
        if let Some((h, hl)) = self.held.take() {
            self.raw(sock, to, &h[..hl]);
        }
    }
}

/// Sequence-number arithmetic with wrap-around (RFC 1982 style): `Some(gap)`
/// if `seq` is newer than `last` (gap = datagrams missed in between), `None`
/// if it is the same or older (stale or duplicate). "Newer" means ahead by
/// less than 2^31, so the u32 counter may wrap (after ~49 days at 1 kHz).
pub(crate) fn newer(seq: u32, last: u32) -> Option<u32> {
    let d = seq.wrapping_sub(last);
    (d != 0 && d < 1 << 31).then(|| d - 1)
}

/// Monotonic nanoseconds since `start`, saturating.
pub(crate) fn nanos_since(start: std::time::Instant) -> u64 {
    u64::try_from(start.elapsed().as_nanos()).unwrap_or(u64::MAX)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sequence_numbers_wrap_around() {
        assert_eq!(newer(5, 4), Some(0));
        assert_eq!(newer(9, 4), Some(4));
        assert_eq!(newer(4, 4), None);
        assert_eq!(newer(3, 4), None);
        // Across the wrap: 0 follows u32::MAX, 2 is two datagrams later.
        assert_eq!(newer(0, u32::MAX), Some(0));
        assert_eq!(newer(2, u32::MAX), Some(2));
        assert_eq!(newer(u32::MAX, 1), None);
    }

    #[test]
    fn round_trip() {
        let mut p = Packet::new(
            Kind::Measurement,
            0xDEAD_BEEF_0123_4567,
            7,
            123_456_789,
            &[1.0, -2.5, 3.25],
        );
        p.flags = FLAG_FAULT | FLAG_ON_STOP;
        p.ack = 5;
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = p.encode(&mut buf, None);
        assert_eq!(n, HEADER_LEN + 24);
        assert_eq!(&buf[0..4], b"RCDL");
        assert_eq!(buf[4], 2); // version
        assert_eq!(buf[8], 7); // little-endian seq
        assert_eq!(buf[24], 0x67); // little-endian session nonce
        let q = Packet::decode(&buf[..n], None).unwrap();
        assert_eq!(p, q);
    }

    #[test]
    fn malformed_datagrams_are_errors_not_panics() {
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = Packet::new(Kind::Command, 9, 1, 0, &[0.5, 0.5]).encode(&mut buf, None);
        let cases: Vec<(Vec<u8>, &str)> = vec![
            (vec![], "shorter"),
            (buf[..n - 1].to_vec(), "announces"),
            (
                {
                    let mut b = buf[..n].to_vec();
                    b[0] = b'X';
                    b
                },
                "magic",
            ),
            (
                {
                    let mut b = buf[..n].to_vec();
                    b[4] = 9;
                    b
                },
                "version",
            ),
            (
                {
                    let mut b = buf[..n].to_vec();
                    b[5] = 77;
                    b
                },
                "kind",
            ),
            (
                {
                    let mut b = buf[..n].to_vec();
                    b[32] = 200;
                    b
                },
                "more than",
            ),
            (
                {
                    let mut b = buf[..n].to_vec();
                    b[36..44].copy_from_slice(&f64::NAN.to_le_bytes());
                    b
                },
                "finite",
            ),
        ];
        for (data, want) in cases {
            let err = Packet::decode(&data, None).unwrap_err().to_string();
            assert!(err.contains(want), "{err} should mention {want}");
        }
        // A version-1 datagram (the previous format) is refused by version.
        let mut v1 = buf[..n].to_vec();
        v1[4] = 1;
        let err = Packet::decode(&v1, None).unwrap_err().to_string();
        assert!(err.contains("version 1"), "{err}");
        // Unknown flag bits.
        let mut f = buf[..n].to_vec();
        f[7] = 0x80;
        let err = Packet::decode(&f, None).unwrap_err().to_string();
        assert!(err.contains("flags"), "{err}");
    }

    #[test]
    fn keyed_datagrams_carry_a_tag_that_only_the_key_accepts() {
        let key = LinkKey::from_bytes(b"a shared key of the rig, 32 byte").unwrap();
        let other = LinkKey::from_bytes(b"another key, not the rig's one!!").unwrap();
        let p = Packet::new(Kind::Command, 42, 3, 99, &[1.5, -0.5]);
        let mut buf = [0u8; MAX_DATAGRAM];
        let n = p.encode(&mut buf, Some(&key));
        assert_eq!(n, HEADER_LEN + 16 + auth::TAG_LEN);
        assert_eq!(buf[6] & FLAG_AUTH as u8, FLAG_AUTH as u8);
        assert_eq!(Packet::decode(&buf[..n], Some(&key)).unwrap(), p);
        let is_auth = |r: Result<Packet>| matches!(r, Err(SimError::LinkAuth { .. }));
        assert!(
            is_auth(Packet::decode(&buf[..n], Some(&other))),
            "wrong key"
        );
        assert!(is_auth(Packet::decode(&buf[..n], None)), "unkeyed end");
        // Every single-bit change of the authenticated bytes is detected.
        for byte in 8..n {
            let mut b = buf;
            b[byte] ^= 0x10;
            let r = Packet::decode(&b[..n], Some(&key));
            assert!(r.is_err(), "flip in byte {byte} accepted");
        }
        // An unkeyed datagram on a keyed end.
        let m = p.encode(&mut buf, None);
        assert!(is_auth(Packet::decode(&buf[..m], Some(&key))));
    }
}
