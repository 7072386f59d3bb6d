//! The plant end of the link: the nonlinear helicopter simulated in
//! wall-clock time, streaming measurements to the controller that opened
//! the session and applying its motor voltages.
//!
//! Robustness: commands are applied only if their sequence number is newer
//! than the last applied one (duplicates and reordered old datagrams are
//! counted and dropped); datagrams from other senders or that fail to
//! decode are counted and dropped. If no valid command arrives for
//! `link_timeout`, the plant flags a fault and ramps both motor voltages to
//! zero at `ramp_rate`; the arm then settles on the table. The server loop
//! polls a non-blocking socket once per physics tick, so it never blocks.

use super::{nanos_since, FaultPlan, Kind, Packet, Sender, FLAG_FAULT, FLAG_ON_STOP, MAX_DATAGRAM};
use crate::error::{Result, SimError};
use crate::helicopter::HelicopterPlant;
use crate::plant::Plant;
use crate::realtime::LinkStats;
use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// Settings of [`serve`].
#[derive(Debug, Clone, PartialEq)]
pub struct ServeSettings {
    /// Physics and publishing rate (Hz). Default 1000.
    pub physics_hz: f64,
    /// A session is faulted when no valid command arrived for this long (s). Default 0.2.
    pub link_timeout: f64,
    /// Voltage ramp rate towards zero after a fault or BYE (V/s). Default 5.
    pub ramp_rate: f64,
    /// Commands are clamped to `[-max_voltage, max_voltage]` (V). Default 5.
    pub max_voltage: f64,
    /// Exit after the first session has ended and the motors are at zero.
    pub once: bool,
    /// Exit when no datagram at all arrived for this long (s); `None`: never.
    pub idle_exit: Option<f64>,
    /// Faults injected into the measurements sent.
    pub faults: FaultPlan,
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
        }
    }
}

/// What a server run saw.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServeReport {
    /// Sessions opened (HELLOs).
    pub sessions: usize,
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
/// [`SimError::Link`] if the socket cannot be bound or configured.
pub fn serve(bind: &str, settings: &ServeSettings, stop: &AtomicBool) -> Result<ServeReport> {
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
/// [`SimError::Link`] if the socket cannot be made non-blocking, or a bad rate.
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
    sock.set_nonblocking(true)
        .map_err(|e| link_err(format!("set_nonblocking: {e}")))?;
    if !(settings.physics_hz.is_finite() && settings.physics_hz > 0.0) {
        return Err(link_err(format!(
            "physics rate must be positive, got {}",
            settings.physics_hz
        )));
    }
    let tick = 1.0 / settings.physics_hz;
    let mut plant = HelicopterPlant::at_rest();
    let heli = *plant.model();
    let mut volts = [0.0f64; 2];
    let mut u = [0.0f64; 2];
    let mut y = [0.0f64; 6];
    let mut rep = ServeReport::default();
    let mut session: Option<Session> = None;
    let mut sender = Sender::new(settings.faults);
    let mut seq: u32 = 0;
    let mut buf = [0u8; MAX_DATAGRAM + 1];
    let start = Instant::now();
    let mut t_plant = 0.0f64;
    let mut last_rx = 0.0f64;
    let mut last_step = 0.0f64;
    let mut k: u64 = 0;
    loop {
        if stop.load(Ordering::Relaxed) {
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
            let p = match Packet::decode(&buf[..len]) {
                Ok(p) => p,
                Err(_) => {
                    rep.link.malformed += 1;
                    continue;
                }
            };
            match p.kind {
                Kind::Hello => {
                    rep.sessions += 1;
                    rep.link.received += 1;
                    plant.set_state(&heli.rest_state());
                    t_plant = 0.0;
                    volts = [0.0; 2];
                    session = Some(Session {
                        peer: from,
                        last_cmd_seq: None,
                        last_cmd_at: now,
                        ending: false,
                        fault: false,
                    });
                }
                Kind::Command | Kind::Bye => {
                    let Some(s) = session.as_mut().filter(|s| s.peer == from) else {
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
            let mut p = Packet::new(Kind::Measurement, seq, nanos_since(start), &vals);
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
