//! The plant end of the link: the nonlinear helicopter simulated in
//! wall-clock time, streaming measurements to the controller that opened
//! the session and applying its motor voltages.
//!
//! Robustness: a session is bound to the controller that opened it: while
//! it runs, HELLO, COMMAND and BYE from any other address or port, or with
//! another session nonce, are counted and dropped, and a new session is
//! accepted only once the running one has ended (BYE) or timed out. On a
//! keyed link every datagram must carry a valid HMAC-SHA256 tag. Commands
//! are applied only if their sequence number is newer than the last applied
//! one (duplicates, replays and reordered old datagrams are counted and
//! dropped); datagrams that fail to decode are counted and dropped. A HELLO
//! reusing the nonce of one of the last [`RECENT_SESSIONS`] sessions (a
//! replay) is dropped. If no valid command arrives for
//! `link_timeout`, the plant flags a fault and ramps both motor voltages to
//! zero at `ramp_rate`; the arm then settles on the table. The server loop
//! polls a non-blocking socket once per physics tick, so it never blocks.

use super::{
    nanos_since, FaultPlan, Kind, LinkKey, Packet, Sender, FLAG_FAULT, FLAG_ON_STOP, MAX_DATAGRAM,
};
use crate::error::{Result, SimError};
use crate::helicopter::HelicopterPlant;
use crate::plant::Plant;
use crate::realtime::{check_range, LinkStats};
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Nonces of this many past sessions are remembered: a HELLO reusing one
/// is a replay and is dropped.
pub const RECENT_SESSIONS: usize = 64;
/// Largest physics rate (Hz).
pub const MAX_PHYSICS_HZ: f64 = 20_000.0;
/// Range of the link timeouts of both ends (s).
pub const LINK_TIMEOUT_RANGE: (f64, f64) = (1e-3, 60.0);
/// Largest `idle_exit` (s).
pub const MAX_IDLE_EXIT: f64 = 1e6;

/// Settings of [`serve`]. Ranges are checked by [`ServeSettings::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct ServeSettings {
    /// Physics and publishing rate (Hz), in (0, 20 000]. Default 1000.
    pub physics_hz: f64,
    /// A session is faulted when no valid command arrived for this long
    /// (s), in [0.001, 60]. Default 0.2.
    pub link_timeout: f64,
    /// Voltage ramp rate towards zero after a fault or BYE (V/s), in (0, 1000]. Default 5.
    pub ramp_rate: f64,
    /// Commands are clamped to `[-max_voltage, max_voltage]` (V), in (0, 100]. Default 5.
    pub max_voltage: f64,
    /// Exit after the first session has ended and the motors are at zero.
    pub once: bool,
    /// Exit when no datagram at all arrived for this long (s), in (0, 1e6];
    /// `None`: never.
    pub idle_exit: Option<f64>,
    /// Faults injected into the measurements sent.
    pub faults: FaultPlan,
    /// Shared key: every datagram is tagged and checked (HMAC-SHA256);
    /// `None`: an unkeyed link (loopback only, see docs/plant-link.md).
    pub key: Option<LinkKey>,
}

impl ServeSettings {
    /// Checks every setting is finite and in its range.
    ///
    /// # Errors
    /// [`SimError::Setting`] naming the first bad setting, its range and value.
    pub fn validate(&self) -> Result<()> {
        check_range(
            "physics_hz",
            self.physics_hz,
            0.0,
            false,
            MAX_PHYSICS_HZ,
            "Hz",
        )?;
        let (lo, hi) = LINK_TIMEOUT_RANGE;
        check_range("link_timeout", self.link_timeout, lo, true, hi, "s")?;
        check_range("ramp_rate", self.ramp_rate, 0.0, false, 1000.0, "V/s")?;
        check_range("max_voltage", self.max_voltage, 0.0, false, 100.0, "V")?;
        if let Some(i) = self.idle_exit {
            check_range("idle_exit", i, 0.0, false, MAX_IDLE_EXIT, "s")?;
        }
        Ok(())
    }
}

impl Default for ServeSettings {
    fn default() -> Self {
        ServeSettings {
            physics_hz: 1000.0,
            link_timeout: 0.2,
            ramp_rate: 5.0,
            max_voltage: 5.0,
            once: false,
            idle_exit: None,
            faults: FaultPlan::default(),
            key: None,
        }
    }
}

/// What a server run saw.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServeReport {
    /// Sessions opened (HELLOs accepted).
    pub sessions: usize,
    /// HELLOs dropped: from another address or with another nonce while a
    /// session ran, or replaying the nonce of a past session (also counted
    /// in `link.foreign`).
    pub rejected_hellos: u64,
    /// Sessions that ended by a link timeout (fault).
    pub link_faults: usize,
    /// Sessions that ended by BYE.
    pub byes: usize,
    /// Commands applied.
    pub commands_applied: u64,
    /// Link counters of the plant end.
    pub link: LinkStats,
    /// Motor voltages at exit.
    pub final_voltages: [f64; 2],
    /// Plant state at exit.
    pub final_state: Vec<f64>,
    /// Why the server stopped.
    pub exit: String,
}

struct Session {
    peer: SocketAddr,
    nonce: u64,
    last_cmd_seq: Option<u32>,
    last_cmd_at: f64,
    /// Ending (fault or BYE): ramping to zero, commands ignored.
    ending: bool,
    fault: bool,
}

/// Binds `bind` and serves the helicopter until `stop` is set, or per
/// `settings.once` / `settings.idle_exit`.
///
/// # Errors
/// [`SimError::Setting`] for a setting out of range (checked before the
/// socket is bound); [`SimError::Link`] if the socket cannot be bound or
/// configured.
pub fn serve(bind: &str, settings: &ServeSettings, stop: &AtomicBool) -> Result<ServeReport> {
    settings.validate()?;
    let link_err = |reason: String| SimError::Link {
        addr: bind.to_string(),
        reason,
    };
    let sock = UdpSocket::bind(bind).map_err(|e| link_err(format!("bind: {e}")))?;
    sock.set_nonblocking(true)
        .map_err(|e| link_err(format!("set_nonblocking: {e}")))?;
    serve_on(sock, settings, stop)
}

/// As [`serve`] on an already bound socket (tests bind port 0 and read the address).
///
/// # Errors
/// [`SimError::Setting`] for a setting out of range; [`SimError::Link`] if
/// the socket cannot be made non-blocking.
pub fn serve_on(
    sock: UdpSocket,
    settings: &ServeSettings,
    stop: &AtomicBool,
) -> Result<ServeReport> {
    let addr = sock
        .local_addr()
        .map(|a| a.to_string())
        .unwrap_or_else(|_| "?".into());
    let link_err = |reason: String| SimError::Link {
        addr: addr.clone(),
        reason,
    };
    settings.validate()?;
    sock.set_nonblocking(true)
        .map_err(|e| link_err(format!("set_nonblocking: {e}")))?;
    let key = settings.key.as_ref();
    let tick = 1.0 / settings.physics_hz;
    let mut plant = HelicopterPlant::at_rest();
    let heli = *plant.model();
    let mut volts = [0.0f64; 2];
    let mut u = [0.0f64; 2];
    let mut y = [0.0f64; 6];
    let mut rep = ServeReport::default();
    let mut session: Option<Session> = None;
    let mut sender = Sender::new(settings.faults, settings.key.clone());
    let mut recent = [0u64; RECENT_SESSIONS];
    let mut n_recent = 0usize;
    let mut seq: u32 = 0;
    let mut buf = [0u8; MAX_DATAGRAM + 1];
    let start = Instant::now();
    let mut t_plant = 0.0f64;
    let mut last_rx = 0.0f64;
    let mut last_step = 0.0f64;
    let mut k: u64 = 0;
    loop {
        if stop.load(Ordering::Relaxed) {
            // Motors off before the process goes (a driver must not leave
            // a voltage applied that nobody supervises any more).
            volts = [0.0; 2];
            rep.exit = "stop requested".into();
            break;
        }
        let now = start.elapsed().as_secs_f64();
        if let Some(idle) = settings.idle_exit {
            if now - last_rx > idle {
                rep.exit = format!("no datagram for {idle} s");
                break;
            }
        }
        // Drain the socket.
        loop {
            let (len, from) = match sock.recv_from(&mut buf) {
                Ok(v) => v,
                Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                // ICMP port-unreachable from a vanished client shows up as
                // ConnectionReset on some systems: not fatal.
                Err(_) => break,
            };
            last_rx = now;
            let p = match Packet::decode(&buf[..len], key) {
                Ok(p) => p,
                Err(SimError::LinkAuth { .. }) => {
                    rep.link.unauthenticated += 1;
                    continue;
                }
                Err(_) => {
                    rep.link.malformed += 1;
                    continue;
                }
            };
            match p.kind {
                Kind::Hello => {
                    if let Some(s) = session.as_ref().filter(|s| !s.ending) {
                        if s.peer == from && s.nonce == p.session {
                            // The controller resends HELLO until its first
                            // measurement: not a new session.
                            rep.link.stale_or_duplicate += 1;
                        } else {
                            rep.rejected_hellos += 1;
                            rep.link.foreign += 1;
                        }
                        continue;
                    }
                    if session.as_ref().is_some_and(|s| s.nonce == p.session)
                        || recent[..n_recent.min(RECENT_SESSIONS)].contains(&p.session)
                    {
                        // The nonce of the ending or of a past session: a replay.
                        rep.rejected_hellos += 1;
                        rep.link.foreign += 1;
                        continue;
                    }
                    recent[n_recent % RECENT_SESSIONS] = p.session;
                    n_recent = n_recent.wrapping_add(1);
                    rep.sessions += 1;
                    rep.link.received += 1;
                    plant.set_state(&heli.rest_state());
                    t_plant = 0.0;
                    volts = [0.0; 2];
                    session = Some(Session {
                        peer: from,
                        nonce: p.session,
                        last_cmd_seq: None,
                        last_cmd_at: now,
                        ending: false,
                        fault: false,
                    });
                }
                Kind::Command | Kind::Bye => {
                    let Some(s) = session
                        .as_mut()
                        .filter(|s| s.peer == from && s.nonce == p.session)
                    else {
                        rep.link.foreign += 1;
                        continue;
                    };
                    if let Some(last) = s.last_cmd_seq {
                        match super::newer(p.seq, last) {
                            Some(gap) => rep.link.lost += u64::from(gap),
                            None => {
                                rep.link.stale_or_duplicate += 1;
                                continue;
                            }
                        }
                    }
                    rep.link.received += 1;
                    s.last_cmd_seq = Some(p.seq);
                    s.last_cmd_at = now;
                    if p.kind == Kind::Bye {
                        if !s.ending {
                            rep.byes += 1;
                        }
                        s.ending = true;
                    } else if !s.ending {
                        if p.n != 2 {
                            rep.link.malformed += 1;
                            continue;
                        }
                        let m = settings.max_voltage;
                        volts = [p.values[0].clamp(-m, m), p.values[1].clamp(-m, m)];
                        rep.commands_applied += 1;
                    }
                }
                Kind::Measurement => rep.link.foreign += 1,
            }
        }
        // Link supervision and the ramp.
        let dt = now - last_step;
        let mut session_over = false;
        if let Some(s) = session.as_mut() {
            if !s.ending && now - s.last_cmd_at > settings.link_timeout {
                s.ending = true;
                s.fault = true;
                rep.link_faults += 1;
            }
            if s.ending {
                let dv = settings.ramp_rate * dt.max(0.0);
                for v in &mut volts {
                    *v = if v.abs() <= dv {
                        0.0
                    } else {
                        *v - dv * v.signum()
                    };
                }
                session_over = volts == [0.0, 0.0];
            }
        }
        // Physics in wall-clock time.
        if dt > 0.0 {
            for i in 0..2 {
                u[i] = heli.deviation(volts[i]);
            }
            // u has 2 entries and dt > 0 is finite: advance cannot fail.
            plant
                .advance(t_plant, dt, &u)
                .map_err(|e| link_err(format!("plant step: {e}")))?;
            t_plant += dt;
            last_step = now;
        }
        // Publish.
        if let Some(s) = &session {
            plant.measure(&mut y);
            let mut vals = [0.0; 9];
            vals[0] = t_plant;
            vals[1..7].copy_from_slice(&y);
            vals[7..9].copy_from_slice(&volts);
            seq = seq.wrapping_add(1);
            let mut p = Packet::new(Kind::Measurement, s.nonce, seq, nanos_since(start), &vals);
            p.ack = s.last_cmd_seq.unwrap_or(0);
            if s.fault {
                p.flags |= FLAG_FAULT;
            }
            if plant.state()[0] <= heli.params().pitch_stop {
                p.flags |= FLAG_ON_STOP;
            }
            sender.send(&sock, s.peer, &p);
            rep.link.sent += 1;
        }
        if session_over {
            session = None;
            if settings.once {
                rep.exit = "session ended and motors at zero".into();
                break;
            }
        }
        k += 1;
        let next = start + Duration::from_secs_f64(k as f64 * tick);
        let now_i = Instant::now();
        if next > now_i {
            std::thread::sleep(next - now_i);
        } else {
            // Behind schedule: re-align rather than burst.
            k = (start.elapsed().as_secs_f64() / tick).ceil() as u64;
        }
    }
    rep.final_voltages = volts;
    rep.final_state = plant.state().to_vec();
    Ok(rep)
}
