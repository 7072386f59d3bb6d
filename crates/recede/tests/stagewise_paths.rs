//! `LinearMpc` on its two QP paths: the condensed one (dense dual active
//! set, or least squares without limits) and the stagewise one (Riccati
//! interior point, nothing condensed) give the same first control to 1e-7
//! over a closed loop on every test problem of the crate where both run:
//! unconstrained (with and without a move penalty), constrained (input,
//! move and output limits), soft output limits on an infeasible start,
//! move blocking with two controls applied and a disturbance preview, the
//! thesis pendulum (Appendix A, Ts = 0.1, |x| <= 6 ft) and the helicopter Q3
//! problem (Chapter 6, 40 Hz, |u| <= 1.25 N). The controls of the
//! condensed path drive the loop, so both controllers see the same states.
//!
//! The tolerance 1e-7 (relative to 1 + |u|) is the issue's; the condensed
//! active-set solution is exact to round-off, the interior point's to its
//! tolerance (1e-9 on the scaled residuals by default), which leaves
//! about two digits of margin on these problems.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{dmatrix, DMatrix, DVector};
use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, QpPath, SoftPenalty, Weights};
use recede::qp::stagewise::StageBounds;
use recede::{Controller, LinearModel, MpcError};

/// `recede_plants::pendulum::Pendulum::new(Default::default())
/// .linear_upright().zoh(0.1)` (column-major), as in benches/horizon.rs
/// (recede-plants depends on recede, so it cannot be a dev-dependency).
#[rustfmt::skip]
const PEND_A: [f64; 16] = [
    1.0, 0.0, 0.0, 0.0,
    0.09567721186711833, 0.9146626850019258, 0.000814619731474187, 0.016164380314996583,
    -0.052363756339160746, -1.0390463666479808, 1.0401496037016025, 0.8054666531555656,
    -0.0017454266971482625, -0.05220211253601077, 0.10133092045784185, 1.040024297750582,
];
#[rustfmt::skip]
const PEND_B: [f64; 4] = [
    0.0043227881328816884, 0.08533731499807432, -0.000814619731474187, -0.016164380314996583,
];
/// `recede_plants::helicopter::Helicopter::new(Default::default())
/// .hover_model(0.025)` (column-major), as in benches/horizon.rs.
#[rustfmt::skip]
const HELI_A: [f64; 36] = [
    0.9999842304900176, -0.0012610267444199197, 0.0, 0.0, 0.0, 0.0,
    0.024968329539664214, 0.9974621770011627, 0.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 1.0, 0.0, 0.0, 0.0,
    0.0, 0.0, 0.024949562901113134, 0.9959677474099212, 0.0, 0.0,
    0.0, 0.0, 0.0001040176886246191, 0.008315116938315673, 0.9994988872171126, -0.039321113069315614,
    0.0, 0.0, 8.424172032883795e-7, 0.00010008640834260665, 0.023592667841730922, 0.8893997706223683,
];
#[rustfmt::skip]
const HELI_B: [f64; 12] = [
    0.00020815753176758365, 0.016645553026431455, 3.178018413272608e-8, 5.054503219735332e-6, 0.001804006018407296, 0.14155600705052707,
    0.00020815753176758365, 0.016645553026431455, -3.178018413272608e-8, -5.054503219735332e-6, -0.001804006018407296, -0.14155600705052707,
];

fn full_state(a: &[f64], b: &[f64], nx: usize, nu: usize, dt: f64) -> LinearModel {
    LinearModel::discrete(
        DMatrix::from_column_slice(nx, nx, a),
        DMatrix::from_column_slice(nx, nu, b),
        DMatrix::identity(nx, nx),
        DMatrix::zeros(nx, nu),
        dt,
    )
    .unwrap()
}

/// The unstable two-state plant of tests/linear_alloc.rs.
fn two_state() -> LinearModel {
    LinearModel::discrete(
        dmatrix![1.1, 0.1; 0.0, 1.0],
        dmatrix![0.005; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap()
}

/// What a case feeds the controllers each step.
struct Case {
    name: &'static str,
    model: LinearModel,
    settings: LinearMpcSettings,
    x0: Vec<f64>,
    /// `(step, l) -> reference` (`ny` held or `l·ny`).
    reference: fn(usize, usize) -> Vec<f64>,
    /// Disturbance over the horizon at a step (empty: none).
    preview: fn(usize, usize) -> Vec<f64>,
    steps: usize,
}

fn zeros(_k: usize, _l: usize) -> Vec<f64> {
    Vec::new()
}

/// Both paths over a closed loop driven by the condensed controls; returns
/// the largest difference of the first controls relative to `1 + |u|`, and
/// whether any solve softened, hit a limit (|multiplier| > 0) or failed.
fn compare(case: &Case) -> f64 {
    let mut sc = case.settings.clone();
    sc.qp_path = QpPath::Condensed;
    let mut ss = case.settings.clone();
    ss.qp_path = QpPath::Stagewise;
    let mut dense = LinearMpc::new(case.model.clone(), sc).unwrap();
    let mut sw = LinearMpc::new(case.model.clone(), ss).unwrap();
    assert_eq!(dense.qp_path(), QpPath::Condensed);
    assert_eq!(sw.qp_path(), QpPath::Stagewise);
    assert!(sw.formulation().is_none() && sw.prediction().is_none() && sw.last_qp().is_none());
    let m = &case.model;
    let (nu, nv) = (m.nu(), m.nv());
    let l = case.settings.horizon;
    let applied = case.settings.applied;
    let mut x = DVector::from_column_slice(&case.x0);
    let mut worst = 0.0f64;
    for k in 0..case.steps {
        let r = (case.reference)(k, l);
        let v = (case.preview)(k, l);
        let (u_dense, s_dense) = {
            let o = dense.control(0.0, x.as_slice(), &r, &v).unwrap();
            (o.u.to_vec(), o.stats)
        };
        let o = sw.control(0.0, x.as_slice(), &r, &v).unwrap();
        assert!(
            s_dense.status.is_solved() && o.stats.status.is_solved(),
            "{} step {k}: condensed {s_dense:?}, stagewise {:?}",
            case.name,
            o.stats
        );
        for (ud, uo) in u_dense.iter().zip(o.u.iter()).take(nu) {
            let d = (ud - uo).abs() / (1.0 + ud.abs());
            worst = worst.max(d);
        }
        assert!(
            worst < 1e-7,
            "{} step {k}: first controls differ by {worst:e} (condensed {:?}, stagewise {:?})",
            case.name,
            &u_dense[..nu],
            &o.u[..nu]
        );
        // The condensed controls drive the model (the same states for both).
        for j in 0..applied {
            let u = DVector::from_column_slice(&u_dense[j * nu..(j + 1) * nu]);
            let mut xn = &m.a * &x + &m.b * u;
            if nv > 0 && !v.is_empty() {
                xn += &m.bd * DVector::from_column_slice(&v[j * nv..(j + 1) * nv]);
            }
            x = xn;
        }
    }
    println!("{}: worst relative difference {worst:e}", case.name);
    worst
}

#[test]
fn unconstrained_with_and_without_a_move_penalty() {
    for s in [None, Some(0.01)] {
        let mut w = Weights::diagonal(&[1.0, 0.1], &[0.1]);
        if let Some(s) = s {
            w = w.with_move_penalty(&[s]);
        }
        let mut settings = LinearMpcSettings::new(20, w);
        settings.control_horizon = 10;
        compare(&Case {
            name: "unconstrained",
            model: two_state(),
            settings,
            x0: vec![1.0, 0.0],
            reference: |_, _| vec![0.3, 0.0],
            preview: zeros,
            steps: 30,
        });
    }
}

#[test]
fn constrained_input_move_and_output_limits() {
    // The limits of tests/linear_alloc.rs with |y1| <= 0.7: from x = (0.4,
    // 0.5) full braking (moves of -1 down to u = -3) peaks at y1 = 0.674
    // (computed by hand), so the problem is feasible and the output, move
    // and input limits are all nearly or exactly active.
    let mut settings = LinearMpcSettings::new(
        20,
        Weights::diagonal(&[1.0, 0.1], &[0.1]).with_move_penalty(&[0.01]),
    );
    settings.control_horizon = 10;
    settings.constraints = Some(Constraints {
        u_min: vec![-3.0],
        u_max: vec![3.0],
        du_min: vec![-1.0],
        du_max: vec![1.0],
        y_min: vec![-0.7, f64::NEG_INFINITY],
        y_max: vec![0.7, f64::INFINITY],
        ..Default::default()
    });
    compare(&Case {
        name: "constrained",
        model: two_state(),
        settings,
        x0: vec![0.4, 0.5],
        reference: |_, _| vec![0.0, 0.0],
        preview: zeros,
        steps: 40,
    });
}

#[test]
fn soft_output_limits_from_an_infeasible_start() {
    // tests/soft_outputs_infeasible.rs: x+ = x + u, |u| <= 0.1, y <= 0 from
    // x = 5 is infeasible for any plan; both paths relax the output limit
    // with the same exact penalty.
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
    compare(&Case {
        name: "soft",
        model,
        settings,
        x0: vec![5.0],
        reference: |_, _| vec![0.0],
        preview: zeros,
        steps: 10,
    });
}

#[test]
fn move_blocking_two_applied_and_a_disturbance_preview() {
    // m < l, N = 2, input, move and output limits (one side each, soft), a
    // measured disturbance entering the state and the output.
    let mut model = LinearModel::discrete(
        dmatrix![1.05, 0.1; 0.2, 0.98],
        dmatrix![0.0; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap();
    model.bd = dmatrix![0.05; 0.0];
    model.dd = dmatrix![0.0; 0.1];
    let inf = f64::INFINITY;
    let mut s = LinearMpcSettings::new(
        30,
        Weights::diagonal(&[1.0, 0.5], &[0.1]).with_move_penalty(&[0.3]),
    );
    s.control_horizon = 20;
    s.applied = 2;
    s.constraints = Some(Constraints {
        u_min: vec![-2.0],
        u_max: vec![2.0],
        du_min: vec![-0.8],
        du_max: vec![0.8],
        y_min: vec![-0.5, -inf],
        y_max: vec![inf, 2.0],
        soft_outputs: Some(SoftPenalty::default()),
        ..Default::default()
    });
    compare(&Case {
        name: "move blocking",
        model,
        settings: s,
        x0: vec![0.4, -0.2],
        reference: |_, _| vec![0.2, 0.0],
        preview: |k, l| (0..l).map(|i| 0.3 * ((k + i) as f64 * 0.2).sin()).collect(),
        steps: 15,
    });
}

#[test]
fn thesis_pendulum_unconstrained_and_constrained() {
    // Q = I4, R = 1, l = m = 40, from 30 deg; the constrained run has
    // |x| <= 6 ft and the cart reaches the limit.
    for limit in [None, Some(6.0)] {
        let inf = f64::INFINITY;
        let mut s = LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0]));
        s.constraints = limit.map(|x: f64| Constraints {
            y_min: vec![-x, -inf, -inf, -inf],
            y_max: vec![x, inf, inf, inf],
            ..Default::default()
        });
        compare(&Case {
            name: "pendulum",
            model: full_state(&PEND_A, &PEND_B, 4, 1, 0.1),
            settings: s,
            x0: vec![0.0, 0.0, 30f64.to_radians(), 0.0],
            reference: |_, _| vec![0.0; 4],
            preview: zeros,
            steps: 40,
        });
    }
}

fn q3(k: usize, l: usize) -> Vec<f64> {
    // Pitch sinusoid 10 deg at 0.05 Hz, yaw ramp 3.4 deg/s, over the horizon.
    let mut r = vec![0.0; 6 * l];
    for i in 0..l {
        let t = (k + i) as f64 * 0.025;
        r[6 * i] = 10f64.to_radians() * (std::f64::consts::TAU * 0.05 * t).sin();
        r[6 * i + 2] = 3.4f64.to_radians() * t;
    }
    r
}

#[test]
fn helicopter_q3() {
    // Q = diag(100, 0, 50, 0, 0.1, 0), R = 0.25 I (6.1), |u| <= 1.25 N,
    // l = m = 40 (and 80, where the condensed path is still the default).
    for l in [40, 80] {
        let mut s = LinearMpcSettings::new(
            l,
            Weights::diagonal(&[100.0, 0.0, 50.0, 0.0, 0.1, 0.0], &[0.25, 0.25]),
        );
        s.constraints = Some(Constraints::input_limits(&[1.25, 1.25]));
        compare(&Case {
            name: "helicopter",
            model: full_state(&HELI_A, &HELI_B, 6, 2, 0.025),
            settings: s,
            x0: vec![0.0; 6],
            reference: q3,
            preview: zeros,
            steps: 60,
        });
    }
}

#[test]
fn gains_and_state_feedback_agree() {
    // The stagewise path computes K (3.64) and the gain of (3.62) by Riccati
    // solves of the unconstrained problem; the condensed one by SVD least
    // squares. Same matrices to 1e-9 relative (both exact up to round-off).
    let mut s = LinearMpcSettings::new(
        12,
        Weights::diagonal(&[1.0, 0.1], &[0.1]).with_move_penalty(&[0.01]),
    );
    s.control_horizon = 8;
    for (model, s) in [
        (two_state(), s),
        (
            full_state(&PEND_A, &PEND_B, 4, 1, 0.1),
            LinearMpcSettings::new(40, Weights::diagonal(&[1.0; 4], &[1.0])),
        ),
    ] {
        let mut a = s.clone();
        a.qp_path = QpPath::Condensed;
        let mut b = s;
        b.qp_path = QpPath::Stagewise;
        let a = LinearMpc::new(model.clone(), a).unwrap();
        let b = LinearMpc::new(model, b).unwrap();
        let (ka, kb) = (a.state_feedback(), b.state_feedback());
        assert!((&ka - &kb).amax() < 1e-9 * (1.0 + ka.amax()), "{ka} {kb}");
        let (ga, gb) = (a.gain().unwrap(), b.gain().unwrap());
        assert!((&ga - &gb).amax() < 1e-9 * (1.0 + ga.amax()), "{ga} {gb}");
        assert_eq!(a.k0().unwrap(), ga.rows(0, 1).into_owned());
    }
}

#[test]
fn auto_rule() {
    let heli = full_state(&HELI_A, &HELI_B, 6, 2, 0.025);
    let pend = full_state(&PEND_A, &PEND_B, 4, 1, 0.1);
    let w6 = Weights::diagonal(&[100.0, 0.0, 50.0, 0.0, 0.1, 0.0], &[0.25, 0.25]);
    let w4 = Weights::diagonal(&[1.0; 4], &[1.0]);
    let resolve = |m: &LinearModel, s: &LinearMpcSettings| QpPath::Auto.resolve(m, s);
    // Size: m·nu >= 320 (the helicopter from l = 160, the pendulum from 320).
    let mut s = LinearMpcSettings::new(80, w6.clone());
    assert_eq!(resolve(&heli, &s), QpPath::Condensed);
    s = LinearMpcSettings::new(160, w6.clone());
    assert_eq!(resolve(&heli, &s), QpPath::Stagewise);
    let mut blocked = LinearMpcSettings::new(640, w6.clone());
    blocked.control_horizon = 10;
    assert_eq!(resolve(&heli, &blocked), QpPath::Stagewise, "l >= 640");
    blocked.horizon = 320;
    assert_eq!(resolve(&heli, &blocked), QpPath::Condensed, "m·nu = 20");
    let mut p = LinearMpcSettings::new(160, w4.clone());
    assert_eq!(resolve(&pend, &p), QpPath::Condensed, "unconstrained");
    // Stability: constrained and rho^l > 1e12 (the pendulum's rho = 1.316:
    // rho^100 = 8e11, rho^110 = 1.4e13).
    p.constraints = Some(Constraints::input_limits(&[10.0]));
    assert_eq!(resolve(&pend, &p), QpPath::Stagewise);
    let rho = recede::analysis::spectral_radius(&pend.a).unwrap();
    assert!(rho.powi(100) < 1e12 && rho.powi(110) > 1e12, "rho = {rho}");
    p.horizon = 100;
    p.control_horizon = 100;
    assert_eq!(resolve(&pend, &p), QpPath::Condensed);
    p.horizon = 110;
    p.control_horizon = 110;
    assert_eq!(resolve(&pend, &p), QpPath::Stagewise);
    // What only the condensed path represents.
    let mut pre = p.clone();
    pre.prestabilize = Some(DMatrix::zeros(1, 4));
    assert_eq!(resolve(&pend, &pre), QpPath::Condensed);
    let mut basis = p.clone();
    basis.basis = Some(recede::basis::BasisSpec::new(
        recede::basis::BasisKind::Legendre,
        4,
    ));
    assert_eq!(resolve(&pend, &basis), QpPath::Condensed);
    let mut backend = p.clone();
    if let Some(c) = &mut backend.constraints {
        c.backend = recede::qp::Backend::Osqp;
    }
    assert_eq!(resolve(&pend, &backend), QpPath::Condensed);
    let mut singular = p.clone();
    singular.weights = Some(Weights::diagonal(&[1.0; 4], &[0.0]));
    assert_eq!(resolve(&pend, &singular), QpPath::Condensed, "R + S = 0");
    // A forced choice is kept; the stagewise path refuses what it cannot do.
    assert_eq!(QpPath::Stagewise.resolve(&pend, &s), QpPath::Stagewise);
    pre.qp_path = QpPath::Stagewise;
    let e = LinearMpc::new(pend.clone(), pre).unwrap_err();
    assert!(
        matches!(&e, MpcError::Setting { name, .. } if name == "qp_path"),
        "{e}"
    );
    basis.qp_path = QpPath::Stagewise;
    let e = LinearMpc::new(pend, basis).unwrap_err();
    assert!(
        matches!(&e, MpcError::Setting { name, .. } if name == "qp_path"),
        "{e}"
    );
}

#[test]
fn long_horizon_builds_no_condensed_matrices() {
    // l = 2000 for the helicopter: the condensed Theta alone would be 12000
    // x 4000 (384 MB); the stagewise path builds in O(l) and steps.
    let mut s = LinearMpcSettings::new(
        2000,
        Weights::diagonal(&[100.0, 0.0, 50.0, 0.0, 0.1, 0.0], &[0.25, 0.25]),
    );
    s.constraints = Some(Constraints::input_limits(&[1.25, 1.25]));
    let mut mpc = LinearMpc::new(full_state(&HELI_A, &HELI_B, 6, 2, 0.025), s).unwrap();
    assert_eq!(mpc.qp_path(), QpPath::Stagewise);
    let r = q3(0, 2000);
    let out = mpc
        .control(0.0, &[0.1, 0.0, 0.0, 0.0, 0.0, 0.0], &r, &[])
        .unwrap();
    assert!(out.stats.status.is_solved(), "{:?}", out.stats);
    assert!(out.u.iter().all(|u| u.abs() <= 1.25 + 1e-9));
}

#[test]
fn per_stage_bounds_on_the_stagewise_path() {
    // A tighter input limit on the first 5 stages only: the first control
    // obeys it, later ones may use the whole range; the condensed path
    // refuses per-stage bounds.
    let mut s = LinearMpcSettings::new(20, Weights::diagonal(&[1.0, 0.1], &[0.01]));
    s.constraints = Some(Constraints::input_limits(&[3.0]));
    s.qp_path = QpPath::Stagewise;
    let mut mpc = LinearMpc::new(two_state(), s.clone()).unwrap();
    let mut hi = vec![3.0; 20];
    hi[..5].fill(0.5);
    let lo: Vec<f64> = hi.iter().map(|v| -v).collect();
    mpc.set_stage_bounds(&StageBounds {
        u_min: lo,
        u_max: hi,
        ..Default::default()
    })
    .unwrap();
    let out = mpc.control(0.0, &[2.0, 0.0], &[0.0, 0.0], &[]).unwrap();
    assert!(out.stats.status.is_solved());
    let plan = out.plan;
    assert!(plan[..5].iter().all(|u| u.abs() <= 0.5 + 1e-8), "{plan:?}");
    assert!(plan[..5].iter().any(|u| u.abs() > 0.5 - 1e-6), "{plan:?}");
    assert!(plan[5..].iter().any(|u| u.abs() > 0.5 + 1e-3), "{plan:?}");
    s.qp_path = QpPath::Condensed;
    let mut dense = LinearMpc::new(two_state(), s).unwrap();
    assert!(dense.set_stage_bounds(&StageBounds::default()).is_err());
}

#[test]
fn per_step_bound_schedules_agree_on_both_paths() {
    // A moving upper limit on the position (a channel declared in
    // `per_step` without a static limit, so its rows are reserved) and a
    // tighter input limit on the first free controls, changed every step as
    // issue 19's obstacles do: both paths give the same first control to
    // 1e-7 over the closed loop, the limits bind (the plan would exceed
    // them otherwise), and `clear_bounds` returns to the static limits.
    use recede::linear::{BoundSchedule, PerStepChannels};
    let (l, m) = (30, 30);
    let cons = Constraints {
        u_min: vec![-3.0],
        u_max: vec![3.0],
        per_step: PerStepChannels {
            u: vec![0],
            du: vec![],
            y: vec![0],
        },
        ..Default::default()
    };
    let mut s = LinearMpcSettings::new(l, Weights::diagonal(&[1.0, 0.1], &[0.01]));
    s.control_horizon = m;
    s.constraints = Some(cons);
    // At the default interior-point tolerance (1e-9 on the scaled
    // residuals) one step of this loop, with the wall nearly degenerate
    // against the input limit, differed by 1.2e-7; 1e-10 leaves the margin
    // the other cases have.
    s.stagewise.tol = 1e-10;
    // Auto still picks by size and stability (the schedule no longer pins
    // the condensed path).
    let mut long = s.clone();
    long.horizon = 640;
    long.control_horizon = 4;
    assert_eq!(QpPath::Auto.resolve(&two_state(), &long), QpPath::Stagewise);
    let build = |path: QpPath| {
        let mut c = s.clone();
        c.qp_path = path;
        LinearMpc::new(two_state(), c).unwrap()
    };
    let (mut dense, mut sw) = (build(QpPath::Condensed), build(QpPath::Stagewise));
    let mut sched = BoundSchedule::unbounded(l, m, 1, 2);
    // Track x = 1 from x = 0 with a wall below it that recedes step by step.
    let r = [1.0, 0.0];
    let mut x = DVector::from_column_slice(&[0.0, 0.0]);
    let (mut worst, mut bound_active) = (0.0f64, false);
    for step in 0..25 {
        for k in 0..l {
            let wall = 0.3 + 0.03 * (step + k) as f64;
            sched.y_max[k * 2] = wall;
        }
        for i in 0..m {
            sched.u_max[i] = if i < 3 { 1.0 } else { 3.0 };
            sched.u_min[i] = -3.0;
        }
        dense.set_bounds(&sched).unwrap();
        sw.set_bounds(&sched).unwrap();
        let od = dense.control(0.0, x.as_slice(), &r, &[]).unwrap();
        let (ud, plan_d, sd) = (od.u[0], od.predicted.to_vec(), od.stats);
        let os = sw.control(0.0, x.as_slice(), &r, &[]).unwrap();
        assert!(
            sd.status.is_solved() && os.stats.status.is_solved(),
            "step {step}"
        );
        let d = (ud - os.u[0]).abs() / (1.0 + ud.abs());
        worst = worst.max(d);
        assert!(
            d < 1e-7,
            "step {step}: condensed {ud}, stagewise {}",
            os.u[0]
        );
        // The predicted positions obey the wall (to the solvers' tolerance).
        for k in 0..l {
            let wall = 0.3 + 0.03 * (step + k) as f64;
            assert!(plan_d[k * 2] <= wall + 1e-8, "step {step} k {k}");
            bound_active |= (plan_d[k * 2] - wall).abs() < 1e-6;
        }
        let u = DVector::from_column_slice(&[ud]);
        x = &two_state().a * &x + &two_state().b * u;
    }
    assert!(
        bound_active,
        "the wall never bound: the test checks nothing"
    );
    println!("bound schedules: worst relative difference {worst:e}");
    // Back to the static limits: the same control as a fresh controller.
    sw.clear_bounds();
    dense.clear_bounds();
    let a = sw.control(0.0, x.as_slice(), &r, &[]).unwrap().u[0];
    let b = dense.control(0.0, x.as_slice(), &r, &[]).unwrap().u[0];
    assert!((a - b).abs() / (1.0 + b.abs()) < 1e-7, "{a} {b}");
    // A finite limit on a channel without rows is a typed error on both.
    let mut bad = BoundSchedule::unbounded(l, m, 1, 2);
    bad.y_max[1] = 1.0; // output 1 is neither limited nor declared
    assert!(matches!(sw.set_bounds(&bad), Err(MpcError::Setting { .. })));
    assert!(matches!(
        dense.set_bounds(&bad),
        Err(MpcError::Setting { .. })
    ));
    // A rejected schedule leaves the limits in force: crossing limits
    // (lower above upper at one step) are a Bounds error, and the next step
    // gives the same control as before the attempt.
    let before = sw.control(0.0, x.as_slice(), &r, &[]).unwrap().u[0];
    let mut crossing = BoundSchedule::unbounded(l, m, 1, 2);
    crossing.u_min[5] = 2.0;
    crossing.u_max[5] = 1.0;
    assert!(matches!(
        sw.set_bounds(&crossing),
        Err(MpcError::Bounds { .. })
    ));
    let after = sw.control(0.0, x.as_slice(), &r, &[]).unwrap().u[0];
    assert!((after - before).abs() < 1e-9, "{before} {after}");
}
