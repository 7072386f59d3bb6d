//! Table 3.1 of the thesis: open- and closed-loop poles of the linear MPC
//! pendulum at Ts = 0.1 s, Q = I4, R = 1, l = m = 40.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede::linear::{LinearMpc, LinearMpcSettings, Weights};
use recede_plants::pendulum::Pendulum;

fn sorted_eigs(a: &nalgebra::DMatrix<f64>) -> Vec<(f64, f64)> {
    let mut e: Vec<(f64, f64)> = a
        .complex_eigenvalues()
        .iter()
        .map(|c| (c.re, c.im))
        .collect();
    e.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
    e
}

#[test]
fn poles_match_table_3_1() {
    let p = Pendulum::new(Default::default()).unwrap();
    let model = p.linear_upright().unwrap().zoh(0.1).unwrap();
    let open = sorted_eigs(&model.a);
    for (l, want) in [0.742, 0.937, 1.000, 1.316].iter().enumerate() {
        // The table prints three decimals: 1e-3 covers its rounding.
        assert!((open[l].0 - want).abs() < 1e-3, "{open:?}");
        assert!(open[l].1.abs() < 1e-12);
    }
    let mpc = LinearMpc::new(
        model.clone(),
        LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0])),
    )
    .unwrap();
    let k = mpc.state_feedback();
    let closed = sorted_eigs(&(&model.a - &model.b * &k));
    let want = [(0.735, 0.0), (0.763, 0.0), (0.932, -0.030), (0.932, 0.030)];
    for (got, want) in closed.iter().zip(want) {
        assert!(
            (got.0 - want.0).abs() < 1e-3 && (got.1 - want.1).abs() < 1e-3,
            "{closed:?}"
        );
    }
}
