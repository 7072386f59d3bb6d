// Index loops mirror the rows of the QP written out by hand in this test.
#![allow(clippy::needless_range_loop)]
//! Limits that change over the horizon (`BoundSchedule`) and the reference
//! preview setting of `LinearMpc`.
//!
//! The QPs with per-step limits are checked against Clarabel on a problem
//! whose constraints this file builds itself: the predicted outputs come
//! from simulating the model step by step (not from the library's
//! condensed matrices), the limits from the schedule. Only the cost (`H`,
//! `f`) is the controller's, which other tests check against analytic gains.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{dmatrix, DMatrix, DVector};
use recede::linear::{
    BoundSchedule, Constraints, LinearMpc, LinearMpcSettings, PerStepChannels, SoftPenalty, Weights,
};
use recede::qp::Backend;
use recede::{Controller, LinearModel, MpcError};

const L: usize = 20;
const M: usize = 10;

/// An unstable two-state plant (discrete, Ts = 0.1) with both states measured.
fn model() -> LinearModel {
    LinearModel::discrete(
        dmatrix![1.1, 0.1; 0.0, 1.0],
        dmatrix![0.005; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap()
}

fn controller(backend: Backend, soft: bool) -> LinearMpc {
    let mut s = LinearMpcSettings::new(
        L,
        Weights::diagonal(&[1.0, 0.1], &[0.05]).with_move_penalty(&[0.01]),
    );
    s.control_horizon = M;
    s.constraints = Some(Constraints {
        u_min: vec![-4.0],
        u_max: vec![4.0],
        per_step: PerStepChannels {
            u: vec![],
            du: vec![0],
            y: vec![0],
        },
        soft_outputs: soft.then(SoftPenalty::default),
        backend,
        ..Default::default()
    });
    LinearMpc::new(model(), s).unwrap()
}

/// `Y = [y(0); ...; y(l-1)]` from `x` under the plan `u` (m values, the
/// last held), by stepping the model.
fn simulate(x0: &[f64], u: &[f64]) -> Vec<f64> {
    let md = model();
    let mut x = DVector::from_column_slice(x0);
    let mut y = Vec::with_capacity(L * 2);
    for k in 0..L {
        let yk = &md.c * &x;
        y.extend_from_slice(yk.as_slice());
        let uk = u[k.min(M - 1)];
        x = &md.a * &x + &md.b * DVector::from_element(1, uk);
    }
    y
}

/// A schedule for the step at time index `t`: output 0 must stay below a
/// ramp that moves towards the present (an obstacle ahead), the input's
/// upper limit tightens along the horizon and the move limit widens.
fn schedule(t: usize, b: &mut BoundSchedule) {
    for k in 0..L {
        let ahead = k as f64 - (12.0 - 0.3 * t as f64);
        b.y_max[2 * k] = if ahead >= 0.0 {
            0.9 - 0.05 * ahead
        } else {
            f64::INFINITY
        };
        b.y_min[2 * k] = -2.0;
    }
    for k in 0..M {
        // A full field replaces the static limit: u_min restates it.
        b.u_min[k] = -4.0;
        b.u_max[k] = 1.2 - 0.05 * k as f64;
        b.du_min[k] = -0.6 - 0.05 * k as f64;
        b.du_max[k] = 0.6 + 0.05 * k as f64;
    }
}

#[cfg(feature = "clarabel")]
/// Solves the step's QP with Clarabel: the controller's cost, the
/// constraints built here from the simulated model and the schedule.
fn clarabel_plan(
    mpc: &LinearMpc,
    x: &[f64],
    u_prev: f64,
    b: &BoundSchedule,
) -> (Vec<f64>, f64, f64) {
    use recede::qp::{ClarabelSettings, ClarabelSolver, QpProblem, QpSolver};
    let qp = mpc.last_qp().unwrap();
    let free = simulate(x, &[0.0; M]);
    let mut g = DMatrix::zeros(2 * L, M);
    for j in 0..M {
        let mut e = [0.0; M];
        e[j] = 1.0;
        let y = simulate(&[0.0, 0.0], &e);
        for i in 0..2 * L {
            g[(i, j)] = y[i];
        }
    }
    let mut rows: Vec<(Vec<f64>, f64, f64)> = Vec::new();
    for i in 0..2 * L {
        let (lo, hi) = (b.y_min[i], b.y_max[i]);
        if !(lo.is_finite() || hi.is_finite()) {
            continue;
        }
        let gi: Vec<f64> = g.row(i).iter().copied().collect();
        if gi.iter().all(|&v| v == 0.0) {
            // y(0): fixed by the state, no decision (checked feasible here).
            assert!(free[i] >= lo && free[i] <= hi, "y({i}) = {}", free[i]);
            continue;
        }
        rows.push((gi, lo - free[i], hi - free[i]));
    }
    for k in 0..M {
        let mut d = vec![0.0; M];
        d[k] = 1.0;
        let prev = if k == 0 { u_prev } else { 0.0 };
        if k > 0 {
            d[k - 1] = -1.0;
        }
        rows.push((d, b.du_min[k] + prev, b.du_max[k] + prev));
    }
    let mut a = DMatrix::zeros(rows.len(), M);
    for (r, (gi, _, _)) in rows.iter().enumerate() {
        for j in 0..M {
            a[(r, j)] = gi[j];
        }
    }
    let problem = QpProblem {
        h: qp.h.clone(),
        f: DVector::from_column_slice(qp.f),
        a,
        bl: DVector::from_iterator(rows.len(), rows.iter().map(|r| r.1)),
        bu: DVector::from_iterator(rows.len(), rows.iter().map(|r| r.2)),
        lb: DVector::from_column_slice(&b.u_min),
        ub: DVector::from_column_slice(&b.u_max),
    };
    let settings = ClarabelSettings {
        tol: 1e-10,
        ..ClarabelSettings::default()
    };
    let mut s = ClarabelSolver::new(&problem, settings).unwrap();
    let info = s.solve();
    assert!(info.status.is_solved(), "clarabel: {:?}", info.status);
    let z = DVector::from_column_slice(s.solution());
    let obj = |z: &DVector<f64>| 0.5 * z.dot(&(&problem.h * z)) + problem.f.dot(z);
    let scale = problem.h.amax();
    (z.as_slice().to_vec(), obj(&z), scale)
}

#[cfg(feature = "clarabel")]
#[test]
fn per_step_limits_agree_with_clarabel_over_a_closed_loop() {
    for backend in [Backend::Builtin, Backend::Clarabel] {
        let mut mpc = controller(backend, false);
        let md = model();
        let mut x = DVector::from_column_slice(&[0.0, 0.0]);
        let mut b = BoundSchedule::unbounded(L, M, 1, 2);
        let r = [1.5, 0.0];
        let mut u_prev = 0.0;
        let (mut y_active, mut u_active, mut du_active) = (0, 0, 0);
        for t in 0..30 {
            schedule(t, &mut b);
            mpc.set_bounds(&b).unwrap();
            let out = mpc.control(t as f64 * 0.1, x.as_slice(), &r, &[]).unwrap();
            assert!(
                out.stats.status.is_solved(),
                "step {t}: {:?}",
                out.stats.status
            );
            let plan = out.plan[..M].to_vec();
            let u0 = out.u[0];
            let predicted = out.predicted.to_vec();
            // The prediction is the simulated model under the plan.
            let y_sim = simulate(x.as_slice(), &plan);
            for i in 0..2 * L {
                assert!((predicted[i] - y_sim[i]).abs() < 1e-9, "step {t}, Y[{i}]");
            }
            // Every per-step limit holds (1e-7: solver tolerance).
            for k in 0..L {
                assert!(y_sim[2 * k] <= b.y_max[2 * k] + 1e-7, "step {t}, y({k})");
                y_active += usize::from(y_sim[2 * k] > b.y_max[2 * k] - 1e-6);
            }
            for k in 0..M {
                let du = plan[k] - if k == 0 { u_prev } else { plan[k - 1] };
                assert!(plan[k] <= b.u_max[k] + 1e-7, "step {t}, u({k})");
                assert!(du <= b.du_max[k] + 1e-7 && du >= b.du_min[k] - 1e-7);
                u_active += usize::from(plan[k] > b.u_max[k] - 1e-6);
                du_active += usize::from(du.abs() > b.du_max[k] - 1e-6);
            }
            // Same QP, independent constraints and solver. Tolerance: the
            // built-in active-set solver is exact to round-off and the
            // reference Clarabel runs at 1e-10, so on this well-conditioned
            // H the minimisers agree to 1e-6 and the objectives to 1e-8 of
            // the scale of H. The controller's own Clarabel backend stops at
            // Clarabel's default gap 1e-8: seen 8e-6 on the plan, so 1e-4
            // and 1e-6 for it.
            let (zc, jc, scale) = clarabel_plan(&mpc, x.as_slice(), u_prev, &b);
            let d = plan
                .iter()
                .zip(&zc)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            let (tol_z, tol_j) = match backend {
                Backend::Builtin => (1e-6, 1e-8),
                _ => (1e-4, 1e-6),
            };
            assert!(d < tol_z, "{backend:?} step {t}: plans differ by {d}");
            let qp = mpc.last_qp().unwrap();
            let zp = DVector::from_column_slice(&plan);
            let jp = 0.5 * zp.dot(&(qp.h * &zp)) + DVector::from_column_slice(qp.f).dot(&zp);
            assert!(
                (jp - jc).abs() < tol_j * scale.max(1.0),
                "{backend:?} step {t}: {jp} vs {jc}"
            );
            x = &md.a * &x + &md.b * DVector::from_element(1, u0);
            u_prev = u0;
        }
        // The comparison covers steps where each kind of limit was active.
        assert!(
            y_active > 0 && u_active > 0 && du_active > 0,
            "{backend:?}: active y {y_active}, u {u_active}, du {du_active}"
        );
    }
}

#[test]
fn an_unreachable_per_step_limit_is_relaxed_by_the_soft_outputs() {
    // From y0 = 0, |du| <= 0.6 and |u| <= 3 cannot bring y(1) to 0.5 (it
    // is 0 + 0.005 u(0) at most 0.015): the hard QP is infeasible, the
    // softened one relaxes only the unreachable rows.
    let mut mpc = controller(Backend::Builtin, true);
    let mut b = BoundSchedule::unbounded(L, M, 1, 2);
    schedule(0, &mut b);
    b.y_min[2] = 0.5;
    mpc.set_bounds(&b).unwrap();
    let out = mpc.control(0.0, &[0.0, 0.0], &[0.0, 0.0], &[]).unwrap();
    assert!(out.stats.status.is_solved(), "{:?}", out.stats.status);
    assert!(out.stats.relaxed >= 1, "relaxed {}", out.stats.relaxed);
    // The relaxation of y(1) is at least 0.5 - 0.015 (what is unreachable).
    assert!(out.stats.max_relaxation >= 0.5 - 0.015 - 1e-9);
    // The input limits stay hard.
    for k in 0..M {
        assert!(out.plan[k] <= b.u_max[k] + 1e-7);
    }
    // Without soft outputs the same schedule is reported, not hidden.
    let mut hard = controller(Backend::Builtin, false);
    hard.set_bounds(&b).unwrap();
    let out = hard.control(0.0, &[0.0, 0.0], &[0.0, 0.0], &[]).unwrap();
    assert!(!out.stats.status.is_solved());
}

#[test]
fn clearing_or_emptying_a_schedule_restores_the_static_limits() {
    let mut a = controller(Backend::Builtin, false);
    let mut b = controller(Backend::Builtin, false);
    let mut s = BoundSchedule::unbounded(L, M, 1, 2);
    schedule(0, &mut s);
    a.set_bounds(&s).unwrap();
    let tight = a.control(0.0, &[0.0, 0.0], &[1.5, 0.0], &[]).unwrap().plan[..M].to_vec();
    a.clear_bounds();
    let pa = a.control(0.0, &[0.0, 0.0], &[1.5, 0.0], &[]).unwrap().plan[..M].to_vec();
    b.set_bounds(&BoundSchedule::default()).unwrap();
    let pb = b.control(0.0, &[0.0, 0.0], &[1.5, 0.0], &[]).unwrap().plan[..M].to_vec();
    assert_ne!(tight, pa);
    for k in 0..M {
        // Same QP from the same (cold) state: the same solution to round-off.
        assert!((pa[k] - pb[k]).abs() < 1e-9);
        assert!(pa[k] <= 4.0 + 1e-9);
    }
}

#[test]
fn invalid_schedules_are_typed_errors_and_keep_the_previous_limits() {
    let mut mpc = controller(Backend::Builtin, false);
    let good = {
        let mut b = BoundSchedule::unbounded(L, M, 1, 2);
        schedule(0, &mut b);
        b
    };
    mpc.set_bounds(&good).unwrap();
    let mut short = good.clone();
    short.y_max.pop();
    assert!(matches!(
        mpc.set_bounds(&short),
        Err(MpcError::Dimension { .. })
    ));
    let mut nan = good.clone();
    nan.u_max[3] = f64::NAN;
    assert!(matches!(
        mpc.set_bounds(&nan),
        Err(MpcError::NonFinite { .. })
    ));
    let mut crossed = good.clone();
    crossed.du_min[2] = 1.0;
    crossed.du_max[2] = 0.5;
    assert!(matches!(
        mpc.set_bounds(&crossed),
        Err(MpcError::Bounds { .. })
    ));
    // Output 1 is neither statically limited nor in per_step: no rows.
    let mut unreserved = good.clone();
    unreserved.y_max[3] = 1.0;
    let e = mpc.set_bounds(&unreserved).unwrap_err();
    assert!(matches!(e, MpcError::Setting { .. }), "{e}");
    assert!(e.to_string().contains("per_step"), "{e}");
    // The previous (good) schedule still acts: u(k) <= 1.2 - 0.05 k.
    let out = mpc.control(0.0, &[0.0, 0.0], &[10.0, 0.0], &[]).unwrap();
    for k in 0..M {
        assert!(out.plan[k] <= good.u_max[k] + 1e-7);
    }
    // A controller without limits has no QP to bound.
    let mut s = LinearMpcSettings::new(L, Weights::diagonal(&[1.0, 0.1], &[0.05]));
    s.control_horizon = M;
    let mut free = LinearMpc::new(model(), s).unwrap();
    assert!(matches!(
        free.set_bounds(&good),
        Err(MpcError::Setting { .. })
    ));
    // An out-of-range channel in per_step is a setting error at construction.
    let mut s = LinearMpcSettings::new(L, Weights::diagonal(&[1.0, 0.1], &[0.05]));
    s.constraints = Some(Constraints {
        per_step: PerStepChannels::outputs(&[2]),
        ..Default::default()
    });
    assert!(matches!(
        LinearMpc::new(model(), s),
        Err(MpcError::Setting { .. })
    ));
}

fn preview_controller(preview: bool) -> LinearMpc {
    let mut s = LinearMpcSettings::new(L, Weights::diagonal(&[1.0, 0.0], &[0.05]));
    s.control_horizon = M;
    s.preview = preview;
    LinearMpc::new(model(), s).unwrap()
}

#[test]
fn preview_off_holds_the_present_reference_and_on_anticipates() {
    // A step of output 0 from 0 to 1 at predicted step 8.
    let mut stacked = vec![0.0; 2 * L];
    for k in 8..L {
        stacked[2 * k] = 1.0;
    }
    let x = [0.0, 0.0];
    let mut off = preview_controller(false);
    let mut held = preview_controller(true);
    let p_off = off.control(0.0, &x, &stacked, &[]).unwrap().plan.to_vec();
    // Present value 0 held: the same plan as the reference 0 given as ny values.
    let p_held = held
        .control(0.0, &x, &[0.0, 0.0], &[])
        .unwrap()
        .plan
        .to_vec();
    assert_eq!(p_off, p_held);
    assert!(
        p_off.iter().all(|&u| u.abs() < 1e-12),
        "at rest on its reference"
    );
    // Preview on: the controller moves before the step (the unconstrained
    // optimum of a cost that weights y(8..) against 1 has u(0) > 0).
    let mut on = preview_controller(true);
    let u0 = on.control(0.0, &x, &stacked, &[]).unwrap().u[0];
    assert!(u0 > 1e-3, "u(0) = {u0}");
}
