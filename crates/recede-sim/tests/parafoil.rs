//! Parafoil drops under the SPEC 9 controller.
#![allow(clippy::unwrap_used)]

use recede_plants::lidar::LidarSettings;
use recede_plants::parafoil::Parafoil;
use recede_plants::wind::WindProfile;
use recede_sim::parafoil::{fly, DropSettings, DropStart, NmpcGuidance, NmpcGuidanceSettings};

fn parafoil() -> Parafoil {
    Parafoil::new(Default::default()).unwrap()
}

#[test]
fn smoke_tail_wind() {
    let p = parafoil();
    for (w, start) in [
        (
            0.0,
            DropStart {
                north: -1000.0,
                east: 0.0,
                altitude: 1000.0,
                heading: 0.0,
            },
        ),
        (
            10.0,
            DropStart {
                north: -3000.0,
                east: 0.0,
                altitude: 1000.0,
                heading: 0.0,
            },
        ),
        (
            20.0,
            DropStart {
                north: -3000.0,
                east: 0.0,
                altitude: 1000.0,
                heading: 0.0,
            },
        ),
    ] {
        let mut g = NmpcGuidance::new(&p, 200.0, NmpcGuidanceSettings::default()).unwrap();
        let wind = WindProfile::constant(w, 0.0);
        let clock = std::time::Instant::now();
        let r = fly(
            &p,
            &wind,
            start,
            LidarSettings::perfect(200.0),
            0,
            &mut g,
            DropSettings::default(),
        )
        .unwrap();
        eprintln!(
            "wind {w}: miss {:.1} ft at t {:.1}, {} solves, mean {:.0} us, wall {:.2} s",
            r.miss(),
            r.touchdown.t,
            r.solves,
            r.compute_total / r.solves as f64 * 1e6,
            clock.elapsed().as_secs_f64()
        );
    }
}
