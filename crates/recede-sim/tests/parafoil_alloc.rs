//! A control step of the docs/models.md §3 parafoil controller (above the look-ahead,
//! where the horizon is fixed) and a LIDAR measurement do not allocate: a
//! counting global allocator around `Guidance::command` and `Lidar::measure`.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use recede_plants::lidar::{Lidar, LidarSettings};
use recede_plants::parafoil::Parafoil;
use recede_plants::wind::WindProfile;
use recede_sim::parafoil::{Guidance, NmpcGuidance, NmpcGuidanceSettings};

#[path = "../../recede/tests/support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn control_steps_and_measurements_do_not_allocate() {
    let p = Parafoil::new(Default::default()).unwrap();
    let truth = WindProfile::new(
        vec![0.0, 500.0, 1000.0],
        vec![2.0, 8.0, 12.0],
        vec![-1.0, 3.0, 0.0],
    )
    .unwrap();
    for lidar_settings in [
        LidarSettings::perfect(200.0),
        LidarSettings {
            bias_std: 1.0,
            noise_std: 2.0,
            ..LidarSettings::perfect(300.0)
        },
        LidarSettings::off(100.0),
    ] {
        let mut lidar = Lidar::new(lidar_settings, 3).unwrap();
        let mut g = NmpcGuidance::new(
            &p,
            lidar_settings.look_ahead,
            NmpcGuidanceSettings::default(),
        )
        .unwrap();
        let mut u = [0.0; 2];
        let mut x = Parafoil::initial_state(-2500.0, 400.0, 1000.0, 0.2);
        // A first step builds the nominal plan.
        let preview = lidar.measure(&truth, 1000.0);
        g.command(0.0, &x, truth.at(1000.0), preview, &mut u)
            .unwrap();
        let before = counting_alloc::this_thread();
        for k in 1..20 {
            let altitude = 1000.0 - 10.04 * k as f64;
            x[2] = -altitude;
            x[3] += 0.05;
            let preview = lidar.measure(&truth, altitude);
            g.command(k as f64, &x, truth.at(altitude), preview, &mut u)
                .unwrap();
            assert!(u.iter().all(|v| v.is_finite() && v.abs() <= 1.0));
        }
        let after = counting_alloc::this_thread();
        assert_eq!(
            after - before,
            0,
            "{lidar_settings:?}: {} allocation(s)",
            after - before
        );
    }
}
