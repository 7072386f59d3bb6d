//! The constrained nonlinear QP is factorised from the QR of `M`, never from
//! the formed `H = M'M`: the unstable pendulum at l = 80 (cond H ~ 1e15,
//! numerically indefinite when formed) is solved, and its solution satisfies
//! the QP's KKT conditions and agrees with Clarabel.

use super::*;
use crate::qp::{
    kkt_residuals, ClarabelSettings, ClarabelSolver, DenseSettings, DenseSolver, QpProblem,
    QpSolver,
};
use nalgebra::{DMatrix, DVector};

/// The linearised pendulum (A.17) with the Table A.1 parameters, written out
/// independently of recede-plants: continuous, outputs all four states.
fn pendulum() -> LinearModel {
    let (big_m, m, l, g, b, h) = (1.0, 0.5, 4.0, 32.14, 1.0, 0.01);
    let den = 4.0 * big_m + m;
    #[rustfmt::skip]
    let a = DMatrix::from_row_slice(4, 4, &[
        0.0, 1.0, 0.0, 0.0,
        0.0, -4.0 * b / den, -3.0 * m * g / den, 3.0 * h / (l * den),
        0.0, 0.0, 0.0, 1.0,
        0.0, 3.0 * b / (l * den), 3.0 * g * (big_m + m) / (l * den),
        -3.0 * h * (big_m + m) / (m * l * l * den),
    ]);
    let bm = DMatrix::from_column_slice(4, 1, &[0.0, 4.0 / den, 0.0, -3.0 / (l * den)]);
    LinearModel::continuous(a, bm, DMatrix::identity(4, 4), DMatrix::zeros(4, 1)).unwrap()
}

/// The QP the stage solved in the last step, as plain data.
fn last_problem(mpc: &NonlinearMpc<Lti>) -> QpProblem {
    let stage = mpc.qp_stage().unwrap();
    let (h, a) = stage.matrices();
    QpProblem {
        h: h.clone(),
        f: stage.f.clone(),
        a: a.clone(),
        bl: stage.bl.clone(),
        bu: stage.bu.clone(),
        lb: stage.lb.clone(),
        ub: stage.ub.clone(),
    }
}

#[test]
fn constrained_pendulum_at_l_80_is_solved_through_the_least_squares_factor() {
    let (l, m) = (80, 80);
    let limits = Constraints {
        // |x| <= 6 ft (the cart track of Figs 3-13..3-15).
        y_min: vec![
            -6.0,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
            f64::NEG_INFINITY,
        ],
        y_max: vec![6.0, f64::INFINITY, f64::INFINITY, f64::INFINITY],
        ..Default::default()
    };
    let settings = NonlinearMpcSettings {
        dt: 0.1,
        horizon: l,
        control_horizon: m,
        weights: Some(Weights::diagonal(&[1.0; 4], &[1.0])),
        integrator: IntegratorKind::Rk4,
        substeps: 4,
        constraints: Some(limits),
        ..Default::default()
    };
    let mut mpc = NonlinearMpc::new(Lti(pendulum()), settings).unwrap();
    let mut x = [0.0, 0.0, 30f64.to_radians(), 0.0];
    let zoh = pendulum().zoh(0.1).unwrap();
    let mut checked_cholesky = false;
    let mut cond_m = f64::NAN;
    let mut active = 0;
    for step in 0..15 {
        let out = mpc.control(0.1 * step as f64, &x, &[0.0; 4], &[]).unwrap();
        assert!(out.stats.status.is_solved(), "step {step}: {:?}", out.stats);
        let u = out.u[0];
        if !checked_cholesky {
            // The formed H of this step is not positive definite in floating
            // point: its Cholesky factorisation (the path this replaced)
            // fails, and the dense solver can set up from it only with a
            // diagonal shift (the regularised set-up of issue 14).
            let h = mpc.formulation().h.clone();
            let p = QpProblem::unconstrained(h.clone(), DVector::zeros(h.nrows()));
            let from_h = DenseSolver::new(&p, DenseSettings::default());
            assert!(
                from_h.as_ref().map_or(true, |s| s.hessian_shift() > 0.0),
                "the formed H factorised without a shift; if so, this test proves nothing"
            );
            cond_m = crate::linalg::condition_number(&mpc.formulation().m);
            assert!(cond_m > 1e7, "cond(M) = {cond_m:e}");
            checked_cholesky = true;
        }
        // KKT of the QP actually solved, with the built-in multipliers. The
        // residuals are relative to |Hx|, |f| ~ 1e8 here. A backward-stable
        // active-set solution through a factor of condition cond(M) (~5e7)
        // in n variables has a relative stationarity residual bounded by
        // about n eps cond(M) (~4e-7 here). Measured: up to 2.5e-8 with the
        // Householder-updated factor of issue 14, below 1e-9 with the Givens
        // updates before it (a loss of accuracy noted on issue 14).
        let p = last_problem(&mpc);
        let tol = (p.n() as f64 * f64::EPSILON * cond_m).max(1e-9);
        let stage = mpc.qp_stage().unwrap();
        let (xs, ys) = (stage.solver().solution(), stage.solver().multipliers());
        let kkt = kkt_residuals(&p, xs, ys);
        assert!(kkt.max() < tol, "step {step}: {kkt:?} (tolerance {tol:e})");
        active += ys.iter().filter(|&&y| y != 0.0).count();
        if step % 5 == 0 {
            // Clarabel (interior point, tolerance 1e-10) on the same QP: the
            // objective agrees to its tolerance relative to |f|·|x|.
            let mut c = ClarabelSolver::new(
                &p,
                ClarabelSettings {
                    tol: 1e-10,
                    ..Default::default()
                },
            )
            .unwrap();
            let info = c.solve();
            assert!(info.status.is_solved(), "Clarabel: {info:?}");
            let obj = |z: &[f64]| {
                let z = DVector::from_column_slice(z);
                0.5 * (z.transpose() * &p.h * &z)[0] + p.f.dot(&z)
            };
            let (ob, oc) = (obj(xs), obj(c.solution()));
            let scale = p.f.amax() * DVector::from_column_slice(xs).amax() + 1.0;
            assert!((ob - oc).abs() < 1e-8 * scale, "step {step}: {ob} vs {oc}");
            // The built-in optimum is no worse than Clarabel's (it is exact
            // up to round-off; Clarabel stops at its tolerance).
            assert!(ob <= oc + 1e-10 * scale, "step {step}: {ob} vs {oc}");
        }
        let xv = &zoh.a * DVector::from_column_slice(&x) + &zoh.b * u;
        x.copy_from_slice(xv.as_slice());
    }
    assert!(active > 0, "some limit should be active in 15 steps");
}
