//! The controller end of the link: a [`PlantIo`] that sends motor voltages
//! and keeps the newest measurement.
//!
//! The controller works in thrust deviations `u` (N); the link carries
//! motor voltages `v = volts_per_newton (trim + u)` (5.5). Each connection
//! is a session with a random 64-bit nonce carried by every datagram.
//! Measurements are accepted only from the plant's address, with the
//! session's nonce (and, on a keyed link, a valid tag), and only if their
//! sequence number is newer than the last accepted one; gaps count as lost,
//! older or repeated ones as stale/duplicate.

use super::server::LINK_TIMEOUT_RANGE;
use super::{nanos_since, FaultPlan, Kind, LinkKey, Packet, Sender, FLAG_FAULT, MAX_DATAGRAM};
use crate::error::{Result, SimError};
use crate::realtime::{check_range, Freshness, LinkStats, PlantIo};
use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Settings of [`UdpPlant::connect`]. Ranges are checked by
/// [`ClientSettings::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct ClientSettings {
    /// How long to wait for the first measurement after HELLO (s), in
    /// [0.001, 60]. Default 2.
    pub connect_timeout: f64,
    /// Voltage per newton (5.5), in (0, 100]. Default 2.
    pub volts_per_newton: f64,
    /// Hover thrust per motor added to the deviations (N), finite, |trim| <= 100. Default 0.25.
    pub trim: f64,
    /// Faults injected into the commands sent.
    pub faults: FaultPlan,
    /// Shared key (the plant's): every datagram is tagged and checked.
    pub key: Option<LinkKey>,
}

impl ClientSettings {
    /// Checks every setting is finite and in its range.
    ///
    /// # Errors
    /// [`SimError::Setting`] naming the first bad setting.
    pub fn validate(&self) -> Result<()> {
        let (lo, hi) = LINK_TIMEOUT_RANGE;
        check_range("connect_timeout", self.connect_timeout, lo, true, hi, "s")?;
        check_range(
            "volts_per_newton",
            self.volts_per_newton,
            0.0,
            false,
            100.0,
            "V/N",
        )?;
        if !(self.trim.is_finite() && self.trim.abs() <= 100.0) {
            return Err(SimError::Setting {
                name: "trim".into(),
                reason: format!("must be finite with |trim| <= 100 N, got {}", self.trim),
            });
        }
        Ok(())
    }
}

impl Default for ClientSettings {
    fn default() -> Self {
        ClientSettings {
            connect_timeout: 2.0,
            volts_per_newton: 2.0,
            trim: 0.25,
            faults: FaultPlan::default(),
            key: None,
        }
    }
}

/// The plant behind a UDP link.
#[derive(Debug)]
pub struct UdpPlant {
    sock: UdpSocket,
    peer: SocketAddr,
    settings: ClientSettings,
    sender: Sender,
    key: Option<LinkKey>,
    nonce: u64,
    start: Instant,
    seq: u32,
    last_meas_seq: Option<u32>,
    y: [f64; 6],
    plant_time: f64,
    plant_fault: bool,
    stats: LinkStats,
    buf: [u8; MAX_DATAGRAM + 1],
}

impl UdpPlant {
    /// Binds an ephemeral local port, sends HELLO with a fresh session
    /// nonce to `addr` and waits for the first measurement of that session
    /// (resending HELLO every 100 ms). Gives up early when the process-wide
    /// stop flag ([`crate::interrupt`]) is raised.
    ///
    /// # Errors
    /// [`SimError::Setting`] for a setting out of range; [`SimError::Link`]
    /// if the address does not resolve, the socket fails, no measurement
    /// arrives within `connect_timeout`, or a stop was requested.
    pub fn connect(addr: &str, settings: ClientSettings) -> Result<UdpPlant> {
        Self::connect_until(addr, settings, crate::interrupt::flag())
    }

    /// As [`UdpPlant::connect`], giving up when `stop` is set.
    ///
    /// # Errors
    /// As [`UdpPlant::connect`].
    pub fn connect_until(
        addr: &str,
        settings: ClientSettings,
        stop: &AtomicBool,
    ) -> Result<UdpPlant> {
        settings.validate()?;
        let err = |reason: String| SimError::Link {
            addr: addr.to_string(),
            reason,
        };
        let peer = addr
            .to_socket_addrs()
            .map_err(|e| err(format!("cannot resolve: {e}")))?
            .next()
            .ok_or_else(|| err("resolves to no address".into()))?;
        let local = if peer.is_ipv4() {
            "0.0.0.0:0"
        } else {
            "[::]:0"
        };
        let sock = UdpSocket::bind(local).map_err(|e| err(format!("bind: {e}")))?;
        sock.set_nonblocking(true)
            .map_err(|e| err(format!("set_nonblocking: {e}")))?;
        // A random non-zero nonce per session (ThreadRng: ChaCha seeded from
        // the OS), so that datagrams of an earlier session, or another
        // controller's, never pass for this one's.
        let nonce = loop {
            let n: u64 = rand::random();
            if n != 0 {
                break n;
            }
        };
        let mut c = UdpPlant {
            sock,
            peer,
            sender: Sender::new(settings.faults, settings.key.clone()),
            key: settings.key.clone(),
            nonce,
            settings,
            start: Instant::now(),
            seq: 0,
            last_meas_seq: None,
            y: [0.0; 6],
            plant_time: 0.0,
            plant_fault: false,
            stats: LinkStats::default(),
            buf: [0; MAX_DATAGRAM + 1],
        };
        let deadline =
            Instant::now() + Duration::from_secs_f64(c.settings.connect_timeout.max(0.0));
        while Instant::now() < deadline {
            if stop.load(Ordering::Relaxed) {
                return Err(err("stop requested while connecting".into()));
            }
            c.send_raw(Kind::Hello, &[]);
            let wait_until = Instant::now() + Duration::from_millis(100);
            while Instant::now() < wait_until {
                if c.drain() > 0 {
                    return Ok(c);
                }
                std::thread::sleep(Duration::from_millis(1));
            }
        }
        let hint = if c.stats.unauthenticated > 0 {
            format!(
                "; {} datagram(s) failed authentication: do both ends use the same --key?",
                c.stats.unauthenticated
            )
        } else if c.key.is_some() {
            "; a keyed plant drops a HELLO under another key without answering: do the --key files match?".to_string()
        } else {
            "; a keyed plant (--key) drops unkeyed HELLOs".to_string()
        };
        Err(err(format!(
            "no measurement within {} s of HELLO (is `recede plant serve` running, and not serving another controller?{hint})",
            c.settings.connect_timeout
        )))
    }

    /// Plant time of the newest measurement (s since the session started).
    pub fn plant_time(&self) -> f64 {
        self.plant_time
    }

    /// The session nonce of this connection.
    pub fn session(&self) -> u64 {
        self.nonce
    }

    /// Whether the plant flagged a link fault in its newest measurement.
    pub fn plant_fault(&self) -> bool {
        self.plant_fault
    }

    fn send_raw(&mut self, kind: Kind, values: &[f64]) {
        self.seq = self.seq.wrapping_add(1);
        let p = Packet::new(kind, self.nonce, self.seq, nanos_since(self.start), values);
        // HELLO and BYE bypass the fault plan (they are not part of the stream under test).
        if kind == Kind::Command {
            self.sender.send(&self.sock, self.peer, &p);
        } else {
            self.sender.send_direct(&self.sock, self.peer, &p);
        }
        self.stats.sent += 1;
    }

    /// Reads every queued datagram; returns how many measurements were accepted.
    fn drain(&mut self) -> usize {
        let mut accepted = 0;
        loop {
            let (len, from) = match self.sock.recv_from(&mut self.buf) {
                Ok(v) => v,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // WouldBlock (nothing queued), or an ICMP error reported by
                // the OS (e.g. connection refused): nothing to read now.
                Err(_) => break,
            };
            if from != self.peer {
                self.stats.foreign += 1;
                continue;
            }
            let p = match Packet::decode(&self.buf[..len], self.key.as_ref()) {
                Ok(p) if p.session != self.nonce => {
                    // Another session's datagram (an earlier one, or a replay).
                    self.stats.foreign += 1;
                    continue;
                }
                Ok(p) if p.kind == Kind::Measurement && p.n == 9 => p,
                Err(SimError::LinkAuth { .. }) => {
                    self.stats.unauthenticated += 1;
                    continue;
                }
                _ => {
                    self.stats.malformed += 1;
                    continue;
                }
            };
            if let Some(last) = self.last_meas_seq {
                match super::newer(p.seq, last) {
                    Some(gap) => self.stats.lost += u64::from(gap),
                    None => {
                        self.stats.stale_or_duplicate += 1;
                        continue;
                    }
                }
            }
            self.last_meas_seq = Some(p.seq);
            self.stats.received += 1;
            self.plant_time = p.values[0];
            self.y.copy_from_slice(&p.values[1..7]);
            self.plant_fault = p.flags & FLAG_FAULT != 0;
            accepted += 1;
        }
        accepted
    }
}

impl PlantIo for UdpPlant {
    fn ny(&self) -> usize {
        6
    }
    fn nu(&self) -> usize {
        2
    }
    fn read(&mut self, y: &mut [f64]) -> Result<Freshness> {
        let fresh = self.drain() > 0;
        y.copy_from_slice(&self.y);
        Ok(if fresh {
            Freshness::Fresh
        } else {
            Freshness::Stale
        })
    }
    fn write(&mut self, u: &[f64]) -> Result<()> {
        let s = &self.settings;
        let v = [
            s.volts_per_newton * (s.trim + u[0]),
            s.volts_per_newton * (s.trim + u[1]),
        ];
        self.send_raw(Kind::Command, &v);
        Ok(())
    }
    fn finish(&mut self) {
        self.send_raw(Kind::Bye, &[]);
    }
    fn link_stats(&self) -> LinkStats {
        self.stats
    }
}
