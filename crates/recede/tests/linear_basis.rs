//! Linear MPC with a basis of the control history (4.27, 4.33, 4.34),
//! against the plain controller and against independent least-squares and
//! QP solutions.
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a panic is a test failure

use nalgebra::{DMatrix, DVector};
use recede::basis::{Basis, BasisKind, BasisSpec};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, Prediction, Weights};
use recede::qp::Backend;
use recede::{Controller, LinearModel, MpcError};

/// A.17 written out independently of recede-plants (Table A.1 values), ZOH at `ts`.
fn pendulum(ts: f64) -> LinearModel {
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
    LinearModel::continuous(a, bm, DMatrix::identity(4, 4), DMatrix::zeros(4, 1))
        .unwrap()
        .zoh(ts)
        .unwrap()
}

/// A two-input, two-output stable model (for per-input counts and move blocking).
fn two_input() -> LinearModel {
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(3, 3, &[
        0.9, 0.1, 0.0,
        0.0, 0.8, 0.2,
        0.1, 0.0, 0.95,
    ]);
    let b = DMatrix::from_row_slice(3, 2, &[0.1, 0.0, 0.0, 0.2, 0.05, 0.1]);
    let c = DMatrix::from_row_slice(2, 3, &[1.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
    LinearModel::discrete(a, b, c, DMatrix::zeros(2, 2), 0.1).unwrap()
}

fn settings(l: usize, m: usize, q: &[f64], r: &[f64]) -> LinearMpcSettings {
    let mut s = LinearMpcSettings::new(l, Weights::diagonal(q, r));
    s.control_horizon = m;
    s
}

/// Runs `steps` closed-loop steps on the linear model itself and returns every plan.
fn closed_loop(
    mpc: &mut LinearMpc,
    model: &LinearModel,
    x0: &[f64],
    steps: usize,
) -> Vec<Vec<f64>> {
    let mut x = DVector::from_column_slice(x0);
    let yref = vec![0.0; model.ny()];
    let mut plans = Vec::new();
    for _ in 0..steps {
        let out = mpc.control(0.0, x.as_slice(), &yref, &[]).unwrap();
        plans.push(out.plan.to_vec());
        let u = DVector::from_column_slice(&out.u[..model.nu()]);
        x = &model.a * &x + &model.b * u;
    }
    plans
}

fn max_diff(a: &[Vec<f64>], b: &[Vec<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .flat_map(|(p, q)| p.iter().zip(q).map(|(x, y)| (x - y).abs()))
        .fold(0.0, f64::max)
}

#[test]
fn pulse_basis_is_exactly_the_plain_controller() {
    // Pulses (and any family with a full count, which D.3 turns into the
    // identity) leave the decision variable U itself: the same arithmetic,
    // so the same U to 1e-12 (in fact bit for bit), unconstrained and
    // constrained, for m = l and m < l, over a closed-loop run.
    let model = pendulum(0.1);
    let x0 = [0.0, 0.0, 0.5, 0.0];
    for (l, m) in [(40, 40), (30, 12)] {
        for constrained in [false, true] {
            let mut base = settings(l, m, &[1.0; 4], &[1.0]);
            if constrained {
                base.constraints = Some(Constraints {
                    u_min: vec![-8.0],
                    u_max: vec![8.0],
                    y_min: vec![
                        -3.0,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                        f64::NEG_INFINITY,
                    ],
                    y_max: vec![3.0, f64::INFINITY, f64::INFINITY, f64::INFINITY],
                    ..Default::default()
                });
            }
            let mut plain = LinearMpc::new(model.clone(), base.clone()).unwrap();
            let want = closed_loop(&mut plain, &model, &x0, 25);
            for spec in [
                BasisSpec::pulses(m),
                BasisSpec::new(BasisKind::Legendre, m),
                BasisSpec::new(BasisKind::Fourier, m),
                BasisSpec::move_blocking(vec![1; m]),
            ] {
                let mut s = base.clone();
                s.basis = Some(spec.clone());
                let mut mpc = LinearMpc::new(model.clone(), s).unwrap();
                assert!(mpc.basis().is_none(), "{spec:?} should be the identity");
                let got = closed_loop(&mut mpc, &model, &x0, 25);
                let d = max_diff(&got, &want);
                assert!(
                    d <= 1e-12,
                    "{} l={l} m={m} constrained={constrained}: {d}",
                    spec.kind
                );
            }
        }
    }
    // Two inputs: the full-count matrix is a permutation, still the plain controller.
    let model = two_input();
    let mut base = settings(15, 10, &[1.0, 1.0], &[0.1, 0.1]);
    base.constraints = Some(Constraints::input_limits(&[0.5, 0.5]));
    let mut plain = LinearMpc::new(model.clone(), base.clone()).unwrap();
    let want = closed_loop(&mut plain, &model, &[1.0, -0.5, 0.8], 15);
    base.basis = Some(BasisSpec::pulses(10));
    let mut mpc = LinearMpc::new(model.clone(), base).unwrap();
    assert!(mpc.basis().is_none());
    let d = max_diff(&closed_loop(&mut mpc, &model, &[1.0, -0.5, 0.8], 15), &want);
    assert!(d <= 1e-12, "two inputs: {d}");
}

#[test]
fn unconstrained_coefficients_are_the_least_squares_solution_4_33() {
    // Independent value: c* from a Householder QR of [Sq Theta Lambda Phi_b; Sr Phi_b]
    // (the controller uses an SVD pseudoinverse). The stacked matrix is well
    // conditioned (orthonormal Phi_b, R = I), so the two agree to 1e-9.
    let model = pendulum(0.1);
    let (l, m, n) = (30, 20, 6);
    let q = [1.0, 2.0, 10.0, 0.5];
    let mut s = settings(l, m, &q, &[0.3]);
    s.basis = Some(BasisSpec::new(BasisKind::Legendre, n));
    let mut mpc = LinearMpc::new(model.clone(), s).unwrap();
    let x = [0.4, -0.2, 0.3, 0.1];
    let yref = [1.0, 0.0, 0.0, 0.0];
    let plan = DVector::from_column_slice(mpc.control(0.0, &x, &yref, &[]).unwrap().plan);

    let p = Prediction::new(&model, l, m).unwrap();
    let phi = Basis::new(&BasisSpec::new(BasisKind::Legendre, n), m, 1)
        .unwrap()
        .matrix()
        .clone();
    let sq = DMatrix::from_fn(
        4 * l,
        4 * l,
        |i, j| if i == j { q[i % 4].sqrt() } else { 0.0 },
    );
    let e = DVector::from_fn(4 * l, |i, _| yref[i % 4]) - &p.psi * DVector::from_column_slice(&x);
    let mut a = DMatrix::zeros(4 * l + m, n);
    a.view_mut((0, 0), (4 * l, n))
        .copy_from(&(&sq * &p.theta_lambda * &phi));
    a.view_mut((4 * l, 0), (m, n))
        .copy_from(&(&phi * 0.3f64.sqrt()));
    let mut rhs = DVector::zeros(4 * l + m);
    rhs.rows_mut(0, 4 * l).copy_from(&(&sq * &e));
    let qr = a.qr();
    let c = qr
        .r()
        .solve_upper_triangular(&(qr.q().transpose() * rhs))
        .unwrap();
    let u = &phi * c;
    assert!((&plan - &u).amax() < 1e-9, "{}", (&plan - &u).amax());
    // And the plan lies in the basis: U = Phi_b Phi_b' U.
    assert!((&phi * (phi.transpose() * &plan) - &plan).amax() < 1e-12);
}

#[test]
fn per_input_counts_and_blocking_stay_in_their_bases() {
    // Two inputs: input 0 with 3 Chebyshev vectors, input 1 with 5. Every
    // plan must be Phi_b c for some c: the residual of projecting the plan
    // onto the basis is round-off (1e-12), while the plain plan is not in it.
    let model = two_input();
    let (l, m) = (15, 10);
    let x0 = [1.0, -0.5, 0.8];
    for spec in [
        BasisSpec::per_input(BasisKind::Chebyshev, vec![3, 5]),
        BasisSpec::move_blocking(vec![1, 2, 3, 4]),
    ] {
        let mut s = settings(l, m, &[1.0, 1.0], &[0.1, 0.1]);
        s.basis = Some(spec.clone());
        let mut mpc = LinearMpc::new(model.clone(), s).unwrap();
        let basis = mpc.basis().unwrap().clone();
        let phi = basis.matrix();
        let plans = closed_loop(&mut mpc, &model, &x0, 10);
        let mut c = vec![0.0; basis.n()];
        let mut back = vec![0.0; m * 2];
        for plan in &plans {
            basis.project(plan, &mut c).unwrap();
            basis.expand(&c, &mut back).unwrap();
            let res = plan
                .iter()
                .zip(&back)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(res < 1e-12, "{}: residual {res}", spec.kind);
        }
        let mut plain =
            LinearMpc::new(model.clone(), settings(l, m, &[1.0, 1.0], &[0.1, 0.1])).unwrap();
        let p = DVector::from_column_slice(plain.control(0.0, &x0, &[0.0, 0.0], &[]).unwrap().plan);
        let proj = phi * (basis.pseudo_inverse() * &p);
        assert!(
            (proj - p).amax() > 1e-3,
            "{}: the test needs a plan outside the basis",
            spec.kind
        );
    }
}

/// The pendulum (l = m = 40, Ts = 0.1) with a Legendre basis of `n`
/// coefficients, |u| <= `umax` lbf and |x| <= `xmax` ft (either may be infinite).
fn constrained_basis(n: usize, umax: f64, xmax: f64, backend: Backend) -> LinearMpc {
    let mut s = settings(40, 40, &[1.0; 4], &[1.0]);
    s.basis = Some(BasisSpec::new(BasisKind::Legendre, n));
    let inf = f64::INFINITY;
    s.constraints = Some(Constraints {
        u_min: vec![-umax],
        u_max: vec![umax],
        y_min: vec![-xmax, -inf, -inf, -inf],
        y_max: vec![xmax, inf, inf, inf],
        backend,
        ..Default::default()
    });
    LinearMpc::new(pendulum(0.1), s).unwrap()
}

fn peak(v: impl Iterator<Item = f64>) -> f64 {
    v.fold(0.0, |a, x| a.max(x.abs()))
}

#[test]
fn input_and_output_limits_hold_at_every_step_through_the_basis() {
    // With a basis, U = Phi_b c: a bound on c is not a bound on u. The limits
    // must hold for every u(k+i) of the expanded plan and every predicted x,
    // up to the solver's feasibility tolerance (1e-8 in lbf and ft). From
    // theta = 0.5 rad the unconstrained basis plan peaks at about 66 lbf and
    // 9.4 ft, so both limits below are active.
    let x = [0.0, 0.0, 0.5, 0.0];
    let inf = f64::INFINITY;
    let mut s = settings(40, 40, &[1.0; 4], &[1.0]);
    s.basis = Some(BasisSpec::new(BasisKind::Legendre, 10));
    let mut free = LinearMpc::new(pendulum(0.1), s).unwrap();
    let f = free.control(0.0, &x, &[0.0; 4], &[]).unwrap();
    assert!(
        peak(f.plan.iter().copied()) > 50.0 && peak(f.predicted.iter().step_by(4).copied()) > 8.0
    );

    // Input limit alone (always feasible).
    let mut mpc = constrained_basis(10, 40.0, inf, Backend::Builtin);
    let out = mpc.control(0.0, &x, &[0.0; 4], &[]).unwrap();
    assert!(out.stats.status.is_solved(), "{:?}", out.stats.status);
    let umax = peak(out.plan.iter().copied());
    assert!(umax <= 40.0 + 1e-8 && umax > 40.0 - 1e-6, "u peak {umax}");

    // Output limit alone.
    let mut mpc = constrained_basis(10, inf, 6.0, Backend::Builtin);
    let out = mpc.control(0.0, &x, &[0.0; 4], &[]).unwrap();
    assert!(out.stats.status.is_solved(), "{:?}", out.stats.status);
    let xmax = peak(out.predicted.iter().step_by(4).copied());
    assert!(xmax <= 6.0 + 1e-8 && xmax > 6.0 - 1e-6, "x peak {xmax}");
}

#[cfg(feature = "clarabel")]
#[test]
fn constrained_coefficients_agree_with_an_interior_point_solver_4_34() {
    // The same QP (4.34) solved by the built-in dual active-set solver and by
    // Clarabel, an independent interior-point solver (relative gap 1e-8). The
    // optimal costs J = ||Y||^2 + ||U||^2 agree to 1e-6 relative (the QP
    // objective 1/2 z'Hz + f'z is J less a constant ||E||^2-like term, so the
    // solver's gap is larger relative to J than 1e-8); the plans,
    // whose error is about sqrt(gap / lambda_min(H)), to 1e-4 of their peak.
    let model = pendulum(0.1);
    let x0 = [0.0, 0.0, 0.5, 0.0];
    let mut a = constrained_basis(12, 80.0, 6.0, Backend::Builtin);
    let mut b = constrained_basis(12, 80.0, 6.0, Backend::Clarabel);
    let mut x = DVector::from_column_slice(&x0);
    let mut skipped = 0;
    for step in 0..30 {
        let oa = a.control(0.0, x.as_slice(), &[0.0; 4], &[]).unwrap();
        let (pa, ya, sa) = (oa.plan.to_vec(), oa.predicted.to_vec(), oa.stats.status);
        let ob = b.control(0.0, x.as_slice(), &[0.0; 4], &[]).unwrap();
        assert!(sa.is_solved(), "step {step}: builtin {sa:?}");
        x = &model.a * &x + &model.b * DVector::from_element(1, pa[0]);
        if !ob.stats.status.is_solved() {
            // Clarabel occasionally stops with a numerical error on these
            // ill-conditioned H; such steps are not a comparison.
            skipped += 1;
            continue;
        }
        let d = pa
            .iter()
            .zip(ob.plan)
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        let scale = peak(pa.iter().copied()).max(1.0);
        assert!(
            d < 1e-4 * scale,
            "step {step}: builtin vs clarabel {d} (peak {scale})"
        );
        let cost = |y: &[f64], u: &[f64]| y.iter().chain(u).map(|v| v * v).sum::<f64>();
        let jb = cost(ob.predicted, ob.plan);
        let ja = cost(&ya, &pa);
        assert!(
            (ja - jb).abs() < 1e-6 * ja,
            "step {step}: cost {ja} vs {jb}"
        );
    }
    // Seen: 12 of the 30 steps end in NumericalError (clarabel backend, not
    // the basis); at least 10 compared steps keep the test meaningful.
    assert!(
        30 - skipped >= 10,
        "clarabel solved only {} of 30 steps",
        30 - skipped
    );
}

#[test]
fn infinite_limits_with_a_basis_give_the_unconstrained_coefficients() {
    // A QP with only infinite limits is the least-squares problem (4.33):
    // QP (Cholesky of H = M'M) and SVD agree to 1e-8 (cond(H) ~ 1e6 here).
    let model = pendulum(0.1);
    let mut s = settings(40, 40, &[1.0; 4], &[1.0]);
    s.basis = Some(BasisSpec::new(BasisKind::Chebyshev, 15));
    let mut free = LinearMpc::new(model.clone(), s.clone()).unwrap();
    s.constraints = Some(Constraints {
        u_min: vec![f64::NEG_INFINITY],
        u_max: vec![f64::INFINITY],
        ..Default::default()
    });
    let mut qp = LinearMpc::new(model.clone(), s).unwrap();
    let x0 = [0.5, 0.0, 0.3, 0.0];
    let d = max_diff(
        &closed_loop(&mut free, &model, &x0, 10),
        &closed_loop(&mut qp, &model, &x0, 10),
    );
    assert!(d < 1e-8, "{d}");
}

#[test]
fn a_smaller_basis_never_lowers_the_optimal_cost() {
    // Nested spaces (polynomial degrees < n): the optimal open-loop cost
    // J = ||Y||_Q^2 + ||U||_R^2 can only grow as n shrinks (1e-9 relative round-off).
    let model = pendulum(0.1);
    let x = [0.0, 0.0, 0.5, 0.0];
    let mut last = 0.0;
    for n in [40, 30, 20, 10, 5, 2] {
        let mut s = settings(40, 40, &[1.0; 4], &[1.0]);
        s.basis = Some(BasisSpec::new(BasisKind::Legendre, n));
        let mut mpc = LinearMpc::new(model.clone(), s).unwrap();
        let out = mpc.control(0.0, &x, &[0.0; 4], &[]).unwrap();
        let j: f64 = out.predicted.iter().map(|y| y * y).sum::<f64>()
            + out.plan.iter().map(|u| u * u).sum::<f64>();
        assert!(j >= last * (1.0 - 1e-9), "n = {n}: {j} < {last}");
        last = j;
    }
}

#[test]
fn bad_bases_are_named_errors() {
    let model = pendulum(0.1);
    let mut s = settings(20, 10, &[1.0; 4], &[1.0]);
    s.basis = Some(BasisSpec::new(BasisKind::Legendre, 11));
    match LinearMpc::new(model.clone(), s.clone()).unwrap_err() {
        MpcError::Setting { name, reason } => {
            assert_eq!(name, "basis.count");
            assert!(reason.contains("n <= m"), "{reason}");
        }
        e => panic!("unexpected {e}"),
    }
    s.basis = Some(BasisSpec::per_input(BasisKind::Legendre, vec![3, 3]));
    assert!(matches!(
        LinearMpc::new(model.clone(), s.clone()).unwrap_err(),
        MpcError::Dimension { .. }
    ));
    s.basis = Some(BasisSpec::move_blocking(vec![5, 4]));
    let e = LinearMpc::new(model, s).unwrap_err();
    assert!(e.to_string().contains("basis.move_blocking"), "{e}");
}

#[test]
fn soft_fallback_copies_the_augmented_solution() {
    // Regression: the softened QP's solution (hard variables and slacks) was
    // copied into a buffer of the hard size and panicked. From theta = 0.5 rad
    // with |u| <= 20 lbf and |x| <= 6 ft the hard QP is infeasible (checked);
    // the soft fallback must return a solved plan that honours the hard input
    // limit (1e-8) and reports the relaxation, with and without a basis.
    let inf = f64::INFINITY;
    for basis in [None, Some(BasisSpec::new(BasisKind::Legendre, 10))] {
        let mut s = settings(40, 40, &[1.0; 4], &[1.0]);
        s.basis = basis.clone();
        let mut limits = Constraints {
            u_min: vec![-20.0],
            u_max: vec![20.0],
            y_min: vec![-6.0, -inf, -inf, -inf],
            y_max: vec![6.0, inf, inf, inf],
            ..Default::default()
        };
        s.constraints = Some(limits.clone());
        let x = [0.0, 0.0, 0.5, 0.0];
        let mut hard = LinearMpc::new(pendulum(0.1), s.clone()).unwrap();
        let status = hard.control(0.0, &x, &[0.0; 4], &[]).unwrap().stats.status;
        assert_eq!(status, recede::qp::QpStatus::Infeasible, "basis {basis:?}");
        limits.soft_outputs = Some(recede::linear::SoftPenalty::default());
        s.constraints = Some(limits);
        let mut soft = LinearMpc::new(pendulum(0.1), s).unwrap();
        let out = soft.control(0.0, &x, &[0.0; 4], &[]).unwrap();
        assert!(out.stats.status.is_solved(), "{:?}", out.stats.status);
        assert!(
            out.stats.relaxed > 0 && out.stats.max_relaxation > 1e-3,
            "{:?}",
            out.stats
        );
        assert!(peak(out.plan.iter().copied()) <= 20.0 + 1e-8);
        // The relaxation is what the prediction exceeds the limit by (1e-6 ft).
        let over = peak(out.predicted.iter().step_by(4).copied()) - 6.0;
        assert!(
            (over - out.stats.max_relaxation).abs() < 1e-6,
            "{over} vs {}",
            out.stats.max_relaxation
        );
    }
}
