//! The plant link on loopback: server and real-time controller in one
//! process, with injected datagram faults, and with the link killed.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede_sim::helicopter::{ch6_mpc, Ch6Settings, Run};
use recede_sim::link::client::{ClientSettings, UdpPlant};
use recede_sim::link::server::{serve_on, ServeReport, ServeSettings};
use recede_sim::link::FaultPlan;
use recede_sim::realtime::{run_realtime, PlantIo, RtSettings};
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
