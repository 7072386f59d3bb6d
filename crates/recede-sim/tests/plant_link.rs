//! The plant link on loopback: server and real-time controller in one
//! process, with injected datagram faults, with the link killed, with an
//! intruder, with shared keys, and with a stop request.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::helicopter::{ch6_mpc, Ch6Settings, Run};
use recede_sim::link::client::{ClientSettings, UdpPlant};
use recede_sim::link::server::{serve_on, ServeReport, ServeSettings};
use recede_sim::link::{FaultPlan, Kind, LinkKey, Packet, MAX_DATAGRAM};
use recede_sim::realtime::{run_realtime, run_realtime_until, PlantIo, RtSettings};
use std::net::UdpSocket;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

fn start_server(settings: ServeSettings) -> (String, Arc<AtomicBool>, JoinHandle<ServeReport>) {
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap().to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let s2 = Arc::clone(&stop);
    let h = std::thread::spawn(move || serve_on(sock, &settings, &s2).unwrap());
    (addr, stop, h)
}

fn q1_reference(t: f64, r: &mut [f64]) {
    Run::Q1.reference(t, r)
}

#[test]
fn controller_keeps_control_through_dropped_reordered_and_duplicated_datagrams() {
    let (addr, stop, server) = start_server(ServeSettings {
        faults: FaultPlan {
            drop_every: 7,
            duplicate_every: 11,
            swap_every: 5,
        },
        ..Default::default()
    });
    let mut plant = UdpPlant::connect(
        &addr,
        ClientSettings {
            faults: FaultPlan {
                drop_every: 4,
                duplicate_every: 9,
                swap_every: 6,
            },
            ..Default::default()
        },
    )
    .unwrap();
    // Garbage from a stranger must be counted, not crash the server.
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    stranger.send_to(b"not a datagram of ours", &addr).unwrap();
    let mpc = ch6_mpc(&Ch6Settings::default()).unwrap();
    let settings = RtSettings {
        duration: 3.0,
        ..Default::default()
    };
    let rep = run_realtime(&mut plant, Box::new(mpc), &q1_reference, &settings).unwrap();
    // Let the server take the BYE before it is stopped.
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let srv = server.join().unwrap();
    assert!(rep.fault.is_none(), "{:?}", rep.fault);
    assert_eq!(rep.cycles + rep.overruns, 120, "{}", rep.summary());
    // The client saw the server's drops (gaps) and its swaps/duplicates.
    assert!(
        rep.link.lost > 0 && rep.link.stale_or_duplicate > 0,
        "{}",
        rep.summary()
    );
    // The server saw the client's.
    assert!(
        srv.link.lost > 0 && srv.link.stale_or_duplicate > 0,
        "{srv:?}"
    );
    assert_eq!(srv.link.malformed, 1, "{srv:?}");
    assert_eq!(
        srv.link_faults, 0,
        "a 1-in-4 command loss is not a quiet link"
    );
    // Keeps control: from the table (-25 deg) to near the 0 deg reference in 3 s.
    let theta_end = rep.y.last().unwrap()[0].to_degrees();
    assert!(
        theta_end > -8.0,
        "theta at the end {theta_end} deg; {}",
        rep.summary()
    );
    assert_eq!(srv.byes, 1);
}

#[test]
fn killing_the_plant_stops_the_controller_with_a_fault() {
    let (addr, stop, server) = start_server(ServeSettings::default());
    let mut plant = UdpPlant::connect(&addr, ClientSettings::default()).unwrap();
    let killer = {
        let stop = Arc::clone(&stop);
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(800));
            stop.store(true, Ordering::Relaxed);
        })
    };
    let mpc = ch6_mpc(&Ch6Settings::default()).unwrap();
    let settings = RtSettings {
        duration: 10.0,
        link_timeout: 0.25,
        ..Default::default()
    };
    let t0 = Instant::now();
    let rep = run_realtime(&mut plant, Box::new(mpc), &q1_reference, &settings).unwrap();
    let took = t0.elapsed().as_secs_f64();
    killer.join().unwrap();
    let srv = server.join().unwrap();
    assert_eq!(srv.exit, "stop requested");
    let fault = rep.fault.as_deref().unwrap_or("");
    assert!(fault.contains("no measurement"), "{}", rep.summary());
    // 0.8 s of flight + the 0.25 s timeout, with room for a loaded machine.
    assert!(took < 3.0, "took {took} s");
}

#[test]
fn a_vanished_controller_makes_the_plant_ramp_the_motors_to_zero_and_stop() {
    let (addr, _stop, server) = start_server(ServeSettings {
        once: true,
        link_timeout: 0.2,
        ramp_rate: 5.0,
        idle_exit: Some(10.0),
        ..Default::default()
    });
    let t0 = Instant::now();
    {
        let mut plant = UdpPlant::connect(&addr, ClientSettings::default()).unwrap();
        let mut y = [0.0; 6];
        for _ in 0..20 {
            plant.read(&mut y).unwrap();
            plant.write(&[1.0, 1.0]).unwrap(); // 2.5 V per motor
            std::thread::sleep(Duration::from_millis(25));
        }
        // Dropped without BYE: the controller process "crashed".
    }
    let srv = server.join().unwrap();
    let took = t0.elapsed().as_secs_f64();
    assert_eq!(srv.link_faults, 1, "{srv:?}");
    assert_eq!(srv.byes, 0);
    assert_eq!(srv.final_voltages, [0.0, 0.0]);
    assert_eq!(srv.exit, "session ended and motors at zero");
    // 0.5 s of commands, 0.2 s timeout, 2.5 V at 5 V/s = 0.5 s ramp.
    assert!(took < 4.0, "took {took} s");
}

#[test]
fn no_plant_is_an_error_not_a_hang() {
    // A bound socket that never answers.
    let silent = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = silent.local_addr().unwrap().to_string();
    let t0 = Instant::now();
    let err = UdpPlant::connect(
        &addr,
        ClientSettings {
            connect_timeout: 0.3,
            ..Default::default()
        },
    )
    .unwrap_err();
    assert!(err.to_string().contains("no measurement"), "{err}");
    assert!(t0.elapsed().as_secs_f64() < 2.0);
}

/// Reads every datagram queued on `s` within `for_s` seconds; returns how many.
fn count_incoming(s: &UdpSocket, for_s: f64) -> usize {
    s.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
    let mut buf = [0u8; 2048];
    let mut n = 0;
    let t0 = Instant::now();
    while t0.elapsed().as_secs_f64() < for_s {
        if s.recv_from(&mut buf).is_ok() {
            n += 1;
        }
    }
    n
}

fn datagram(kind: Kind, session: u64, seq: u32, values: &[f64], key: Option<&LinkKey>) -> Vec<u8> {
    let mut buf = [0u8; MAX_DATAGRAM];
    let n = Packet::new(kind, session, seq, 0, values).encode(&mut buf, key);
    buf[..n].to_vec()
}

#[test]
fn an_intruder_cannot_take_over_a_running_session() {
    let (addr, stop, server) = start_server(ServeSettings::default());
    let mut plant = UdpPlant::connect(&addr, ClientSettings::default()).unwrap();
    let nonce = plant.session();
    let intruder = std::thread::spawn({
        let addr = addr.clone();
        move || {
            std::thread::sleep(Duration::from_millis(500));
            let s = UdpSocket::bind("127.0.0.1:0").unwrap();
            // A well-formed HELLO of its own session, then COMMAND and BYE
            // carrying the real session's nonce (as if it had sniffed it).
            s.send_to(&datagram(Kind::Hello, 0x1234, 1, &[], None), &addr)
                .unwrap();
            s.send_to(
                &datagram(Kind::Command, nonce, 1_000, &[5.0, -5.0], None),
                &addr,
            )
            .unwrap();
            s.send_to(&datagram(Kind::Bye, nonce, 1_001, &[], None), &addr)
                .unwrap();
            count_incoming(&s, 0.5)
        }
    });
    let mpc = ch6_mpc(&Ch6Settings::default()).unwrap();
    let settings = RtSettings {
        duration: 2.0,
        ..Default::default()
    };
    let rep = run_realtime(&mut plant, Box::new(mpc), &q1_reference, &settings).unwrap();
    let streamed_to_intruder = intruder.join().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let srv = server.join().unwrap();
    assert_eq!(streamed_to_intruder, 0, "the plant answered the intruder");
    assert!(rep.fault.is_none(), "{}", rep.summary());
    assert_eq!(rep.cycles + rep.overruns, 80, "{}", rep.summary());
    assert_eq!(srv.sessions, 1, "{srv:?}");
    assert_eq!(srv.rejected_hellos, 1, "{srv:?}");
    assert!(srv.link.foreign >= 3, "HELLO, COMMAND, BYE: {srv:?}");
    assert_eq!(srv.byes, 1, "only the controller's own BYE: {srv:?}");
    assert_eq!(srv.link_faults, 0, "{srv:?}");
}

#[test]
fn a_session_is_bound_to_its_nonce_and_a_new_one_starts_only_after_it_ends() {
    // A long link timeout: the session must not time out while the test reads.
    let (addr, stop, server) = start_server(ServeSettings {
        link_timeout: 5.0,
        ..Default::default()
    });
    let a = UdpSocket::bind("127.0.0.1:0").unwrap();
    let b = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (n1, n2) = (0xA1, 0xB2);
    a.send_to(&datagram(Kind::Hello, n1, 1, &[], None), &addr)
        .unwrap();
    assert!(count_incoming(&a, 0.1) > 0, "session 1 streams to a");
    // Same address, another nonce: neither a command nor a new session.
    a.send_to(&datagram(Kind::Command, n2, 2, &[1.0, 1.0], None), &addr)
        .unwrap();
    a.send_to(&datagram(Kind::Hello, n2, 3, &[], None), &addr)
        .unwrap();
    // Another address during the session.
    b.send_to(&datagram(Kind::Hello, n2, 1, &[], None), &addr)
        .unwrap();
    assert_eq!(count_incoming(&b, 0.1), 0);
    // The session's own command and BYE.
    a.send_to(&datagram(Kind::Command, n1, 4, &[1.0, 1.0], None), &addr)
        .unwrap();
    a.send_to(&datagram(Kind::Bye, n1, 5, &[], None), &addr)
        .unwrap();
    // 1 V ramps to 0 at 5 V/s in 0.2 s; then b may open session 2 ...
    std::thread::sleep(Duration::from_millis(400));
    b.send_to(&datagram(Kind::Hello, n2, 2, &[], None), &addr)
        .unwrap();
    assert!(count_incoming(&b, 0.1) > 0, "session 2 streams to b");
    // Session 2 ends at once (its motors are at 0 V) ...
    b.send_to(&datagram(Kind::Bye, n2, 3, &[], None), &addr)
        .unwrap();
    std::thread::sleep(Duration::from_millis(50));
    // ... and a replay of session 1's HELLO is dropped: nothing streams
    // (after a's queue of session-1 measurements is drained).
    count_incoming(&a, 0.05);
    a.send_to(&datagram(Kind::Hello, n1, 1, &[], None), &addr)
        .unwrap();
    assert_eq!(count_incoming(&a, 0.1), 0);
    stop.store(true, Ordering::Relaxed);
    let srv = server.join().unwrap();
    assert_eq!(srv.sessions, 2, "{srv:?}");
    assert_eq!(srv.commands_applied, 1, "{srv:?}");
    assert_eq!(srv.byes, 2, "{srv:?}");
    assert_eq!(srv.rejected_hellos, 3, "{srv:?}");
    assert_eq!(srv.link.foreign, 4, "{srv:?}");
    assert_eq!(srv.link_faults, 0, "{srv:?}");
}

fn key(text: &str) -> LinkKey {
    LinkKey::from_bytes(text.as_bytes()).unwrap()
}

#[test]
fn a_keyed_link_runs_with_the_right_key() {
    let k = key("the rig's shared key, 32 bytes..");
    let (addr, stop, server) = start_server(ServeSettings {
        key: Some(k.clone()),
        ..Default::default()
    });
    let mut plant = UdpPlant::connect(
        &addr,
        ClientSettings {
            key: Some(k.clone()),
            ..Default::default()
        },
    )
    .unwrap();
    // An unkeyed HELLO and a HELLO tagged with another key are dropped.
    let s = UdpSocket::bind("127.0.0.1:0").unwrap();
    s.send_to(&datagram(Kind::Hello, 7, 1, &[], None), &addr)
        .unwrap();
    let other = key("not the rig's key, but 32 bytes.");
    s.send_to(&datagram(Kind::Hello, 8, 2, &[], Some(&other)), &addr)
        .unwrap();
    let mpc = ch6_mpc(&Ch6Settings::default()).unwrap();
    let settings = RtSettings {
        duration: 1.5,
        ..Default::default()
    };
    let rep = run_realtime(&mut plant, Box::new(mpc), &q1_reference, &settings).unwrap();
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let srv = server.join().unwrap();
    assert!(rep.fault.is_none(), "{}", rep.summary());
    assert_eq!(rep.link.unauthenticated, 0, "{}", rep.summary());
    assert_eq!(srv.sessions, 1, "{srv:?}");
    assert_eq!(srv.link.unauthenticated, 2, "{srv:?}");
    assert_eq!(srv.byes, 1);
    assert!(srv.commands_applied > 50, "{srv:?}");
}

#[test]
fn a_wrong_key_is_dropped_and_no_session_starts() {
    let (addr, stop, server) = start_server(ServeSettings {
        key: Some(key("the rig's shared key, 32 bytes..")),
        ..Default::default()
    });
    let err = UdpPlant::connect(
        &addr,
        ClientSettings {
            key: Some(key("a guessed key of 32 bytes length")),
            connect_timeout: 0.5,
            ..Default::default()
        },
    )
    .unwrap_err();
    // Unkeyed controller against the keyed plant.
    let err2 = UdpPlant::connect(
        &addr,
        ClientSettings {
            connect_timeout: 0.3,
            ..Default::default()
        },
    )
    .unwrap_err();
    stop.store(true, Ordering::Relaxed);
    let srv = server.join().unwrap();
    assert!(err.to_string().contains("no measurement"), "{err}");
    assert!(err2.to_string().contains("no measurement"), "{err2}");
    assert_eq!(srv.sessions, 0, "{srv:?}");
    // HELLO is resent every 100 ms: >= 5 tries in 0.5 s, >= 3 in 0.3 s.
    assert!(srv.link.unauthenticated >= 8, "{srv:?}");
    assert_eq!(srv.link.sent, 0, "nothing streamed: {srv:?}");
}

#[test]
fn a_stop_request_ends_the_run_with_bye_and_partial_records() {
    let (addr, stop, server) = start_server(ServeSettings::default());
    let mut plant = UdpPlant::connect(&addr, ClientSettings::default()).unwrap();
    let ctrl_c = Arc::new(AtomicBool::new(false));
    let presser = {
        let c = Arc::clone(&ctrl_c);
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(600));
            c.store(true, Ordering::Relaxed);
        })
    };
    let mpc = ch6_mpc(&Ch6Settings::default()).unwrap();
    let settings = RtSettings {
        duration: 20.0,
        ..Default::default()
    };
    let t0 = Instant::now();
    let rep =
        run_realtime_until(&mut plant, Box::new(mpc), &q1_reference, &settings, &ctrl_c).unwrap();
    let took = t0.elapsed().as_secs_f64();
    presser.join().unwrap();
    std::thread::sleep(Duration::from_millis(100));
    stop.store(true, Ordering::Relaxed);
    let srv = server.join().unwrap();
    assert!(rep.interrupted && rep.fault.is_none(), "{}", rep.summary());
    assert!(rep.cycles > 0 && rep.cycles < 800, "{}", rep.summary());
    assert_eq!(rep.t.len(), rep.jitter.len());
    assert_eq!(srv.byes, 1, "BYE sent on the stop request: {srv:?}");
    assert_eq!(srv.link_faults, 0, "{srv:?}");
    assert!(took < 10.0, "took {took} s");
}
