//! A solve of the stagewise solver does not allocate: the step-data setters
//! and `solve` (hard, infeasible-then-soft, move blocking) under a counting
//! global allocator.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test
#![allow(unsafe_code)] // the counting GlobalAlloc impl is unsafe by definition

use nalgebra::{dmatrix, DMatrix};
use recede::linear::{SoftPenalty, Weights};
use recede::qp::stagewise::{
    RiccatiSettings, StageBounds, StagewiseProblem, StagewiseSolver, PROBE_FROM_HORIZON,
};
use recede::qp::QpStatus;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;

#[global_allocator]
static GLOBAL: counting_alloc::Counting = counting_alloc::Counting;

#[test]
fn setters_and_solves_do_not_allocate() {
    // the counter is per thread; l = 130 has the feasibility probe of a
    // softened solve (PROBE_FROM_HORIZON = 128), l = 30 has none; partial
    // condensing (blocks of 4; `set_dynamics` changes a block's matrices,
    // which are condensed again) allocates nothing either
    for l in [30, 130] {
        for cond_block in [1, 4] {
            solves_do_not_allocate(l, cond_block);
        }
    }
}

fn solves_do_not_allocate(l: usize, cond_block: usize) {
    let a = dmatrix![1.0, 0.1; 0.0, 1.0];
    let b = dmatrix![0.005; 0.1];
    let mut p = StagewiseProblem::lti(
        a.clone(),
        b.clone(),
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        l,
        Weights::diagonal(&[1.0, 0.1], &[0.1]).with_move_penalty(&[0.5]),
    );
    p.control_horizon = 10;
    let bounds = StageBounds {
        u_min: vec![-1.0],
        u_max: vec![1.0],
        du_min: vec![-0.5],
        du_max: vec![0.5],
        y_min: vec![-1.0, f64::NEG_INFINITY],
        y_max: vec![1.0, f64::INFINITY],
    };
    p.bounds = bounds.clone();
    p.soft_outputs = Some(SoftPenalty::default());
    let settings = RiccatiSettings {
        cond_block,
        ..Default::default()
    };
    let mut s = StagewiseSolver::new(&p, settings).unwrap();
    let reference = vec![0.3; 2 * l];
    let a2 = &a * 1.01;
    let before = counting_alloc::this_thread();
    let mut statuses = [QpStatus::NumericalError; 3];
    let (mut softened, mut probed) = (false, false);
    for (i, x0) in [[0.5, 0.0], [2.0, 0.0], [0.2, -0.3]].iter().enumerate() {
        s.set_initial(x0, &[0.1]).unwrap();
        s.set_reference(&reference).unwrap();
        s.set_bounds(&bounds).unwrap();
        s.set_dynamics(3, &a2, &b).unwrap();
        s.shift_warm_start(1);
        let info = s.solve();
        statuses[i] = info.status;
        softened |= info.softened;
        probed |= info.probe_infeasible;
    }
    let after = counting_alloc::this_thread();
    assert_eq!(after - before, 0, "allocations during set/solve");
    assert!(statuses.iter().all(|s| s.is_solved()), "{statuses:?}");
    assert!(softened, "x0 = [2, 0] needs the soft limits");
    assert_eq!(probed, l >= PROBE_FROM_HORIZON, "l = {l}: the probe");
}

#[test]
fn linear_mpc_steps_on_the_stagewise_path_do_not_allocate() {
    // LinearMpc with QpPath::Stagewise: soft output limits (an infeasible
    // start), move limits, m < l, two applied controls, a disturbance
    // preview, and the unconstrained path; counted around `control` (the
    // counter is per thread, so the other test in this binary does not
    // disturb it).
    use recede::linear::{Constraints, LinearMpc, LinearMpcSettings, QpPath};
    use recede::{Controller, LinearModel};
    let mut model = LinearModel::discrete(
        dmatrix![1.1, 0.1; 0.0, 1.0],
        dmatrix![0.005; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap();
    model.bd = dmatrix![0.0; 0.05];
    model.dd = dmatrix![0.0; 0.0];
    for constrained in [true, false] {
        let mut s = LinearMpcSettings::new(
            20,
            Weights::diagonal(&[1.0, 0.1], &[0.1]).with_move_penalty(&[0.01]),
        );
        s.control_horizon = 10;
        s.applied = 2;
        s.qp_path = QpPath::Stagewise;
        s.constraints = constrained.then(|| Constraints {
            u_min: vec![-3.0],
            u_max: vec![3.0],
            du_min: vec![-1.0],
            du_max: vec![1.0],
            y_min: vec![-1.0, f64::NEG_INFINITY],
            y_max: vec![1.0, f64::INFINITY],
            soft_outputs: Some(SoftPenalty::default()),
            ..Default::default()
        });
        let mut mpc = LinearMpc::new(model.clone(), s).unwrap();
        let r = vec![0.0; 2 * 20];
        let v = vec![0.2; 20];
        let mut softened = 0;
        let before = counting_alloc::this_thread();
        for (k, x) in [[1.5, 0.0], [0.5, 0.2], [0.1, -0.1], [0.0, 0.0]]
            .iter()
            .enumerate()
        {
            let preview: &[f64] = if k % 2 == 0 { &v } else { &[] };
            let out = mpc.control(0.0, x, &r, preview).unwrap();
            assert!(out.stats.status.is_solved(), "{:?}", out.stats);
            softened += out.stats.relaxed;
        }
        let after = counting_alloc::this_thread();
        assert_eq!(
            after - before,
            0,
            "allocations in control (constrained {constrained})"
        );
        assert_eq!(softened > 0, constrained, "x = [1.5, 0] violates |y1| <= 1");
    }
}

#[test]
fn bound_schedules_on_the_stagewise_path_do_not_allocate() {
    // LinearMpc::set_bounds with a full schedule (a declared per-step
    // output channel without a static limit, the input limits changed per
    // step), then `control`, and `clear_bounds`: counted together.
    use recede::linear::{BoundSchedule, Constraints, LinearMpc, LinearMpcSettings};
    use recede::linear::{PerStepChannels, QpPath};
    use recede::{Controller, LinearModel};
    let model = LinearModel::discrete(
        dmatrix![1.1, 0.1; 0.0, 1.0],
        dmatrix![0.005; 0.1],
        DMatrix::identity(2, 2),
        DMatrix::zeros(2, 1),
        0.1,
    )
    .unwrap();
    let mut s = LinearMpcSettings::new(20, Weights::diagonal(&[1.0, 0.1], &[0.1]));
    s.qp_path = QpPath::Stagewise;
    s.constraints = Some(Constraints {
        u_min: vec![-3.0],
        u_max: vec![3.0],
        per_step: PerStepChannels::outputs(&[0]),
        ..Default::default()
    });
    let mut mpc = LinearMpc::new(model, s).unwrap();
    let mut b = BoundSchedule::unbounded(20, 20, 1, 2);
    let r = [1.0, 0.0];
    let before = counting_alloc::this_thread();
    for step in 0..4 {
        for k in 0..20 {
            b.y_max[2 * k] = 0.5 + 0.05 * (step + k) as f64;
        }
        b.u_max.fill(2.0 + step as f64 * 0.1);
        mpc.set_bounds(&b).unwrap();
        let out = mpc.control(0.0, &[0.0, 0.0], &r, &[]).unwrap();
        assert!(out.stats.status.is_solved(), "{:?}", out.stats);
    }
    mpc.clear_bounds();
    let after = counting_alloc::this_thread();
    assert_eq!(after - before, 0, "allocations with bound schedules");
}
