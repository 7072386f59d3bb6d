//! The CSTR as an adaptive-step plant: agreement with the tight adaptive
//! reference and a handful of internal steps per sample where fixed RK4
//! needs a hundred.

use recede::integrate::{solve_reference, ReferenceSettings};
use recede_plants::cstr::{Cstr, CstrParams};
use recede_sim::plant::{AdaptivePlant, Plant};

#[test]
fn adaptive_cstr_plant_matches_the_reference_with_few_steps() {
    let cstr = Cstr::new(CstrParams::default()).unwrap();
    let low = cstr.steady_states(300.0, 250.0, 600.0).unwrap()[0];
    let x0 = [low.concentration, low.temperature];
    // A coolant step to 305 K: the reactor ignites (runs away to the high
    // steady state), the hard case for a fixed step.
    let tc = [305.0];
    let ts = 0.05;
    let n = 60;
    let mut plant = AdaptivePlant::new(cstr, &x0, 1e-8, 1e-10, 10_000).unwrap();
    let t_out: Vec<f64> = (1..=n).map(|k| k as f64 * ts).collect();
    let reference = solve_reference(
        &cstr,
        0.0,
        &x0,
        &tc,
        &[],
        &t_out,
        ReferenceSettings::default(),
    )
    .unwrap();
    let (mut worst, mut most, mut most_ignited) = (0.0f64, 0, 0);
    for (k, want) in reference.iter().enumerate() {
        plant.advance(k as f64 * ts, ts, &tc).unwrap();
        let (acc, rej) = plant.last_steps();
        if plant.state()[1] < 360.0 {
            most = most.max(acc + rej);
        } else {
            most_ignited = most_ignited.max(acc + rej);
        }
        for (a, b) in plant.state().iter().zip(want) {
            worst = worst.max((a - b).abs() / b.abs().max(1.0));
        }
    }
    // rtol 1e-8 per step over 60 samples, through the runaway: measured
    // 1.0e-7 relative at worst; bound 1e-6.
    assert!(worst < 1e-6, "relative deviation {worst}");
    // Below 360 K (the operating range of the MPC tests, k(T) <= 3/min):
    // measured at most 3 internal steps (including rejections) per 0.05 min
    // sample, against the 100 fixed RK4 substeps of the issue; bound 5.
    assert!(most <= 5, "{most} internal steps in one sample");
    // During the runaway to 469 K, k(T) reaches 500/min and the explicit
    // method is stability-limited (|h lambda| < 3.3): measured 99 steps in
    // the worst sample. Bound 150 (a regression guard, not a virtue).
    assert!(
        most_ignited <= 150,
        "{most_ignited} internal steps while ignited"
    );
    // It did ignite: well above the low state.
    assert!(plant.state()[1] > 360.0, "{:?}", plant.state());
}
