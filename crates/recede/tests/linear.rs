//! Linear MPC: discretisation, condensing and the unconstrained solution,
//! against independent derivations.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use recede::linear::{LinearMpc, LinearMpcSettings, Prediction, Weights};
use recede::{Controller, LinearModel, MpcError};

/// A.17 written out independently of recede-plants (Table A.1 values).
fn pendulum_continuous() -> LinearModel {
    let (big_m, m, l, g, b, h) = (1.0, 0.5, 4.0, 32.14, 1.0, 0.01);
    let den = 4.0 * big_m + m;
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.0, 1.0, 0.0, 0.0,
        0.0, -4.0 * b / den, -3.0 * m * g / den, 3.0 * h / (l * den),
        0.0, 0.0, 0.0, 1.0,
        0.0, 3.0 * b / (l * den), 3.0 * g * (big_m + m) / (l * den), -3.0 * h * (big_m + m) / (m * l * l * den),
    ]);
    let bm = DMatrix::from_column_slice(4, 1, &[0.0, 4.0 / den, 0.0, -3.0 / (l * den)]);
    LinearModel::continuous(a, bm, DMatrix::identity(4, 4), DMatrix::zeros(4, 1)).unwrap()
}

#[test]
fn zoh_matches_the_series_of_appendix_d1() {
    // D.1 lines 35-45: B = Ts expm(A Ts) sum_{N=0}^{100} (-A Ts)^N / (N+1)! B.
    for ts in [0.05, 0.1, 0.25, 0.5] {
        let c = pendulum_continuous();
        let d = c.zoh(ts).unwrap();
        let mut term = DMatrix::<f64>::identity(4, 4);
        let mut sum = term.clone();
        let mat = -&c.a * ts;
        for n in 1..=100 {
            term = &term * &mat / (n as f64 + 1.0);
            sum += &term;
        }
        let b_series = (&d.a * sum * &c.b) * ts;
        // The series converges to round-off; both are O(1e-1): 1e-13 absolute.
        assert!((&b_series - &d.b).amax() < 1e-13, "Ts = {ts}");
    }
}

#[test]
fn euler_approaches_zoh_as_ts_shrinks() {
    // A_euler - A_zoh = -Ac^2 Ts^2 / 2 + O(Ts^3): the error ratio under halving is ~4.
    let c = pendulum_continuous();
    let err = |ts: f64| (c.euler(ts).unwrap().a - c.zoh(ts).unwrap().a).amax();
    let (e1, e2) = (err(0.01), err(0.005));
    let ratio = e1 / e2;
    assert!((ratio - 4.0).abs() < 0.1, "ratio {ratio}");
}

fn random_model(nx: usize, nu: usize, ny: usize, nv: usize, vals: &[f64]) -> LinearModel {
    let mut it = vals.iter().cycle().copied();
    let mut next =
        |r: usize, c: usize, scale: f64| DMatrix::from_fn(r, c, |_, _| scale * it.next().unwrap());
    LinearModel::new(
        next(nx, nx, 0.7),
        next(nx, nu, 1.0),
        next(nx, nv, 1.0),
        next(ny, nx, 1.0),
        next(ny, nu, 1.0),
        next(ny, nv, 1.0),
        Some(0.1),
    )
    .unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, rng_seed: proptest::test_runner::RngSeed::Fixed(7), ..ProptestConfig::default() })]
    /// `Psi x + Theta Lambda U + Phi V` equals stepping the model, for m < l and m = l,
    /// for stable and unstable A (entries up to 0.7 in magnitude give spectral radii above 1).
    #[test]
    fn condensed_prediction_equals_simulation(
        nx in 1usize..5, nu in 1usize..3, ny in 1usize..4, nv in 0usize..2,
        l in 1usize..12, mfrac in 0.0f64..1.0,
        vals in proptest::collection::vec(-1.0f64..1.0, 64),
    ) {
        let m = ((mfrac * l as f64).floor() as usize).clamp(1, l);
        let model = random_model(nx, nu, ny, nv, &vals);
        let p = Prediction::new(&model, l, m).unwrap();
        let x0 = DVector::from_fn(nx, |i, _| vals[(i * 7) % 64]);
        let u = DVector::from_fn(m * nu, |i, _| vals[(i * 3 + 1) % 64]);
        let v = DVector::from_fn(l * nv, |i, _| vals[(i * 5 + 2) % 64]);
        let y = &p.psi * &x0 + &p.theta_lambda * &u + &p.phi * &v;
        let mut x = x0.clone();
        let scale = 1.0 + y.amax();
        for k in 0..l {
            let uk = u.rows(k.min(m - 1) * nu, nu).into_owned();
            let vk = v.rows(k * nv, nv).into_owned();
            let yk = &model.c * &x + &model.d * &uk + &model.dd * &vk;
            // Round-off grows with the powers of A: 1e-10 relative to the largest output.
            prop_assert!((yk - y.rows(k * ny, ny)).amax() < 1e-10 * scale);
            x = &model.a * &x + &model.b * &uk + &model.bd * &vk;
        }
    }
}

#[test]
fn unconstrained_solution_is_the_least_squares_optimum() {
    // Compare U = K E with the normal-equation solution (H^-1 F, well conditioned here).
    let model = pendulum_continuous().zoh(0.1).unwrap();
    let w = Weights::diagonal(&[1.0, 2.0, 3.0, 4.0], &[0.5]).with_move_penalty(&[0.3]);
    let mut settings = LinearMpcSettings::new(8, w);
    settings.control_horizon = 5;
    let mut mpc = LinearMpc::new(model, settings).unwrap();
    mpc.set_previous_control(&[0.7]).unwrap();
    let x = [0.3, -0.1, 0.2, 0.05];
    let yref = [1.0, 0.0, 0.0, 0.0];
    let out = mpc.control(0.0, &x, &yref, &[]).unwrap();
    let u_mpc = DVector::from_column_slice(out.plan);
    let f = mpc.formulation().unwrap();
    let p = mpc.prediction().unwrap();
    let e = DVector::from_fn(32, |i, _| yref[i % 4]) - &p.psi * DVector::from_column_slice(&x);
    let b =
        &f.be * &e + &f.bx * DVector::from_column_slice(&x) + &f.bu * DVector::from_element(1, 0.7);
    let rhs = f.m.transpose() * b;
    let u_ne = f.h.clone().cholesky().unwrap().solve(&rhs);
    // cond(H) is modest (< 1e4) for l = 8: the two solutions agree to 1e-9.
    assert!((u_mpc - u_ne).amax() < 1e-9);
}

#[test]
fn bad_inputs_give_typed_errors() {
    let model = pendulum_continuous().zoh(0.1).unwrap();
    let bad_q = Weights::diagonal(&[1.0, 1.0, 1.0], &[1.0]);
    let e = LinearMpc::new(model.clone(), LinearMpcSettings::new(10, bad_q)).unwrap_err();
    assert!(matches!(e, MpcError::Dimension { .. }), "{e}");
    let neg_r = Weights::diagonal(&[1.0; 4], &[-1.0]);
    let e = LinearMpc::new(model.clone(), LinearMpcSettings::new(10, neg_r)).unwrap_err();
    assert!(matches!(e, MpcError::Weight { .. }), "{e}");
    let mut s = LinearMpcSettings::new(10, Weights::diagonal(&[1.0; 4], &[1.0]));
    s.control_horizon = 11;
    assert!(matches!(
        LinearMpc::new(model.clone(), s).unwrap_err(),
        MpcError::Setting { .. }
    ));
    let mut mpc = LinearMpc::new(
        model,
        LinearMpcSettings::new(10, Weights::diagonal(&[1.0; 4], &[1.0])),
    )
    .unwrap();
    assert!(matches!(
        mpc.control(0.0, &[0.0; 3], &[0.0; 4], &[]).unwrap_err(),
        MpcError::Dimension { .. }
    ));
    assert!(matches!(
        mpc.control(0.0, &[f64::NAN, 0.0, 0.0, 0.0], &[0.0; 4], &[])
            .unwrap_err(),
        MpcError::NonFinite { .. }
    ));
    assert!(matches!(
        mpc.control(0.0, &[0.0; 4], &[0.0; 5], &[]).unwrap_err(),
        MpcError::Dimension { .. }
    ));
}

#[test]
fn prestabilised_predictions_give_the_same_control_when_m_equals_l() {
    // u = -K x + c is an exact reparametrisation when m = l: the optimal u(k) agrees.
    let model = pendulum_continuous().zoh(0.1).unwrap();
    let w = Weights::diagonal(&[1.0; 4], &[1.0]);
    let mut plain = LinearMpc::new(model.clone(), LinearMpcSettings::new(20, w.clone())).unwrap();
    let k = plain.state_feedback();
    let mut s = LinearMpcSettings::new(20, w);
    s.prestabilize = Some(k.clone() * 0.8);
    let mut pre = LinearMpc::new(model, s).unwrap();
    let x = [0.5, 0.0, 0.3, 0.0];
    let u1 = plain.control(0.0, &x, &[0.0; 4], &[]).unwrap().u[0];
    let u2 = pre.control(0.0, &x, &[0.0; 4], &[]).unwrap().u[0];
    assert!((u1 - u2).abs() < 1e-8 * (1.0 + u1.abs()), "{u1} vs {u2}");
    assert!((pre.state_feedback() - k).amax() < 1e-8);
}

/// Issue 11: at Ts = 10 s (far beyond the pendulum's time constant of about
/// 0.4 s) the condensed prediction matrices overflow (|A^40| ~ 1e400); the
/// SVD of the pseudoinverse used to loop forever on them. `LinearMpc::new`
/// must return promptly: an error that names the cause here.
#[test]
fn pendulum_at_ts_10_returns_an_error_instead_of_hanging() {
    for ts in [10.0, 20.0, 40.0, 100.0] {
        let model = pendulum_continuous().zoh(ts).unwrap();
        let settings = LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0]));
        match LinearMpc::new(model, settings) {
            Err(e) => {
                let msg = e.to_string();
                assert!(matches!(e, MpcError::Numerical { .. }), "Ts = {ts}: {msg}");
                assert!(msg.contains("sample time"), "Ts = {ts}: {msg}");
            }
            Ok(_) => panic!("Ts = {ts}: expected an overflow error"),
        }
    }
    // Below the overflow the matrices are finite but span hundreds of
    // decades: the iteration-capped SVD returns (a gain or an error), it
    // never loops.
    for ts in [1.0, 2.0, 3.0, 5.0, 7.0] {
        let model = pendulum_continuous().zoh(ts).unwrap();
        let settings = LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0]));
        match LinearMpc::new(model, settings) {
            Ok(_) | Err(MpcError::Numerical { .. }) => {}
            Err(e) => panic!("Ts = {ts}: unexpected error {e}"),
        }
    }
}
