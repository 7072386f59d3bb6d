//! Regression: the softened QP's solution buffer was sized for the hard
//! problem (n) instead of n + slacks, so the first infeasible step panicked
//! in `copy_from_slice` (found by the helicopter's basis runs).

use nalgebra::dmatrix;
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, SoftPenalty, Weights};
use recede::{Controller, LinearModel};

#[test]
fn soft_output_limits_survive_an_infeasible_hard_qp() {
    // x+ = x + u, y = x, |u| <= 0.1, y <= 0 from x = 5: infeasible for any U.
    let model = LinearModel::discrete(
        dmatrix![1.0],
        dmatrix![1.0],
        dmatrix![1.0],
        dmatrix![0.0],
        0.1,
    )
    .unwrap();
    let mut c = Constraints::input_limits(&[0.1]);
    c.y_max = vec![0.0];
    c.soft_outputs = Some(SoftPenalty::default());
    let settings = LinearMpcSettings {
        constraints: Some(c),
        ..LinearMpcSettings::new(5, Weights::diagonal(&[1.0], &[1.0]))
    };
    let mut mpc = LinearMpc::new(model, settings).unwrap();
    let out = mpc.control(0.0, &[5.0], &[0.0], &[]).unwrap();
    assert!(out.stats.status.is_solved(), "{:?}", out.stats);
    assert!(
        out.stats.relaxed > 0 && out.stats.max_relaxation > 4.0,
        "{:?}",
        out.stats
    );
    // The hard input limit still holds, and it pushes down as hard as it may.
    assert!((out.u[0] + 0.1).abs() < 1e-9, "{}", out.u[0]);
}
