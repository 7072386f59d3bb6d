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

fn thesis_mpc(model: &recede::LinearModel, l: usize) -> LinearMpc {
    LinearMpc::new(
        model.clone(),
        LinearMpcSettings::new(l, Weights::diagonal(&[1.0; 4], &[1.0])),
    )
    .unwrap()
}

#[test]
fn margins_match_table_3_1() {
    use recede::analysis::{margins, FreqGrid, SisoDiscrete};
    let model = Pendulum::new(Default::default())
        .unwrap()
        .linear_upright()
        .unwrap()
        .zoh(0.1)
        .unwrap();
    let k = thesis_mpc(&model, 40).state_feedback();
    let l = SisoDiscrete::loop_transfer(&model, &k).unwrap();
    let m = margins(&l, &FreqGrid::default()).unwrap();
    // The thesis prints one decimal (-5.6 dB, 43.4 deg): 0.1 covers its rounding.
    assert!((m.gain_margin_db - (-5.6)).abs() < 0.1, "{m:?}");
    assert!((m.phase_margin_deg - 43.4).abs() < 0.1, "{m:?}");
}

#[test]
fn k0_psi_converges_to_the_dlqr_gain() {
    use nalgebra::{dmatrix, DMatrix};
    let model = Pendulum::new(Default::default())
        .unwrap()
        .linear_upright()
        .unwrap()
        .zoh(0.1)
        .unwrap();
    let lqr = recede::analysis::dlqr(&model.a, &model.b, &DMatrix::identity(4, 4), &dmatrix![1.0])
        .unwrap();
    let rel = |l: usize| (thesis_mpc(&model, l).state_feedback() - &lqr.k).norm() / lqr.k.norm();
    let d: Vec<f64> = [20, 40, 60, 80, 100].iter().map(|&l| rel(l)).collect();
    // The finite-horizon gain (no terminal weight) tends to the infinite-horizon
    // one geometrically, at the rate of the closed-loop spectral radius squared
    // per step (0.93^2 per sample); monotone decrease and 1e-5 at l = 100
    // (measured 1.0e-6) with margin for round-off in the SVD at cond(M) ~ 1e12.
    for w in d.windows(2) {
        assert!(w[1] < w[0], "{d:?}");
    }
    assert!(d[4] < 1e-5, "{d:?}");
}
