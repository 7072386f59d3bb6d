//! Constrained linear MPC of the pendulum in closed loop: infinite bounds,
//! position limits, the soft fallback, warm start and recorded QP sequences.
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use recede::linear::LinearMpc;
use recede::qp::{make_solver, Backend, DenseSettings, DenseSolver, QpSolver};
use recede::Controller;
use recede_sim::bench::bench_qp;
use recede_sim::qpseq::{QpRecorder, QpSequence};
use recede_sim::sim::{simulate_observed, Constant, SimResult};
use recede_thesis::experiments::common::{pendulum_model, pendulum_mpc, run_pendulum, DEG};
use recede_thesis::experiments::constrained::{constrained_pendulum_mpc, position_limits};

/// Runs `mpc` on the linear ZOH model itself (prediction = plant), so limits
/// the QP imposes must hold exactly at the samples.
fn run_on_model(
    mpc: &mut LinearMpc,
    x0: [f64; 4],
    steps: usize,
) -> (Vec<[f64; 4]>, Vec<recede::SolveStats>) {
    let m = pendulum_model(0.1).unwrap();
    let mut x = x0;
    let r = vec![0.0; 4 * mpc.horizon()];
    let (mut xs, mut stats) = (vec![x], vec![]);
    for k in 0..steps {
        let out = mpc.control(k as f64 * 0.1, &x, &r, &[]).unwrap();
        let u = out.u[0];
        stats.push(out.stats);
        let mut next = [0.0; 4];
        for (i, n) in next.iter_mut().enumerate() {
            *n = (0..4).map(|j| m.a[(i, j)] * x[j]).sum::<f64>() + m.b[i] * u;
        }
        x = next;
        xs.push(x);
    }
    (xs, stats)
}

#[test]
fn infinite_bounds_give_the_unconstrained_control() {
    let mut free = pendulum_mpc(0.1, 40).unwrap();
    let mut inf = constrained_pendulum_mpc(
        40,
        40,
        Some(position_limits(f64::INFINITY, false, Backend::Builtin)),
        false,
    )
    .unwrap();
    let a = run_pendulum(&mut free, 30.0 / DEG, 10.0).unwrap();
    let b = run_pendulum(&mut inf, 30.0 / DEG, 10.0).unwrap();
    let d =
        a.u.iter()
            .zip(&b.u)
            .map(|(x, y)| (x[0] - y[0]).abs())
            .fold(0.0, f64::max);
    // The QP with no active constraint is the normal equations H U = -F solved
    // by Cholesky, the unconstrained law is the SVD least-squares solution;
    // with cond(H) ~ 1e6 and |u| ~ 70 lbf they agree to ~1e-16 * 1e6 * 70.
    assert!(d < 1e-6, "largest difference in u: {d} lbf");
    assert_eq!(b.failures, 0);
}

#[test]
fn position_limit_holds_on_the_prediction_model() {
    let mut mpc = constrained_pendulum_mpc(
        40,
        40,
        Some(position_limits(6.0, false, Backend::Builtin)),
        false,
    )
    .unwrap();
    let (xs, stats) = run_on_model(&mut mpc, [0.0, 0.0, 30.0 / DEG, 0.0], 100);
    let worst = xs.iter().map(|x| x[0].abs()).fold(0.0, f64::max);
    // Prediction = plant, so every sample obeys the limit up to the QP's
    // feasibility tolerance (1e-9 relative in the built-in solver).
    assert!(worst <= 6.0 + 1e-7, "peak |x| = {worst}");
    // The limit is active: the unconstrained run peaks at 11.6 ft.
    assert!(worst > 5.99, "peak |x| = {worst}: the limit never bound");
    assert!(stats.iter().all(|s| s.status.is_solved()));
    // The pendulum is still stabilised.
    let last = xs.last().unwrap();
    assert!(last[2].abs() < 1e-2 && last[0].abs() < 0.5, "{last:?}");
}

#[test]
fn soft_fallback_keeps_the_loop_running_from_outside_the_limits() {
    // Start at x = 8 ft with |x| <= 6 and |u| <= 10 lbf: no admissible force
    // brings x(k+1) inside, so the hard QP is infeasible at the first steps.
    let x0 = [8.0, 0.0, 0.0, 0.0];
    let limited = |soft: bool| {
        let mut c = position_limits(6.0, soft, Backend::Builtin);
        c.u_min = vec![-10.0];
        c.u_max = vec![10.0];
        Some(c)
    };
    let mut hard = constrained_pendulum_mpc(40, 40, limited(false), false).unwrap();
    let (_, hs) = run_on_model(&mut hard, x0, 5);
    assert_eq!(
        hs[0].status,
        recede::qp::QpStatus::Infeasible,
        "the start must be infeasible"
    );

    let mut soft = constrained_pendulum_mpc(40, 40, limited(true), false).unwrap();
    let (xs, stats) = run_on_model(&mut soft, x0, 100);
    assert!(stats[0].status.is_solved(), "{:?}", stats[0]);
    assert!(
        stats[0].relaxed > 0 && stats[0].max_relaxation > 0.0,
        "{:?}",
        stats[0]
    );
    // The relaxation is about the excess of the start over the limit (2 ft;
    // the cart first moves outwards to tilt the pendulum), and it vanishes as
    // the cart is brought back inside.
    assert!(stats[0].max_relaxation < 3.0, "{:?}", stats[0]);
    assert!(stats.iter().all(|s| s.status.is_solved()));
    let back = stats
        .iter()
        .position(|s| s.relaxed == 0)
        .expect("never became feasible");
    eprintln!(
        "relaxed for {back} steps, first relaxation {:.3} ft",
        stats[0].max_relaxation
    );
    assert!(back < 90, "still relaxed after {back} steps");
    let later = stats[back..].iter().filter(|s| s.relaxed > 0).count();
    let worst = xs[back + 1..]
        .iter()
        .map(|x| x[0].abs() - 6.0)
        .fold(f64::NEG_INFINITY, f64::max);
    eprintln!("after that: {later} relaxed step(s), worst excess {worst:.3e} ft");
    // Without a terminal constraint recursive feasibility is not guaranteed,
    // so a later step may need a (small) relaxation again; the cart ends
    // inside and the pendulum is balanced. The cart may end on the limit:
    // 1e-9 ft is the QP's primal feasibility tolerance (the dense solver of
    // issue 14 ends this run at 6 + 1e-15 ft, main's before it below 6).
    let last = xs.last().unwrap();
    assert!(
        last[0].abs() <= 6.0 + 1e-9 && last[2].abs() < 1e-2,
        "{last:?}"
    );
}

fn recorded_sequence(l: usize, limit: f64, prestabilize: bool) -> (QpSequence, SimResult) {
    recorded_sequence_u(l, limit, f64::INFINITY, prestabilize)
}

fn recorded_sequence_u(
    l: usize,
    limit: f64,
    u_limit: f64,
    prestabilize: bool,
) -> (QpSequence, SimResult) {
    let mut c = position_limits(limit, true, Backend::Builtin);
    c.u_min = vec![-u_limit];
    c.u_max = vec![u_limit];
    let mut mpc = constrained_pendulum_mpc(l, l, Some(c), prestabilize).unwrap();
    let mut plant =
        recede_thesis::experiments::common::pendulum_plant(&[0.0, 0.0, 30.0 / DEG, 0.0], 0.1)
            .unwrap();
    let mut rec = QpRecorder::default();
    let res = simulate_observed(
        &mut plant,
        &mut mpc,
        &Constant(vec![0.0; 4]),
        10.0,
        &mut |_, c| rec.push(&c.last_qp().unwrap()),
    )
    .unwrap();
    (rec.finish().unwrap(), res)
}

#[test]
fn warm_start_lowers_the_iteration_count_on_the_closed_loop_sequence() {
    // The controller warm-starts each QP from the previous active set shifted
    // one sample in time; `res.iterations` are its counts. The same recorded
    // QPs are replayed cold (from the unconstrained minimiser) and from the
    // unshifted previous active set (all a solver can do without knowing the
    // time structure), for the limits of Figs 3-13..3-15 whose runs stay
    // feasible. Measured (iterations over 101 QPs, shifted / unshifted / cold):
    // |x| <= 6: 132 / 154 / 118; 8: 35 / 96 / 70; 10: 9 / 34 / 20. At 6 ft
    // the first five QPs change their active set almost completely from step
    // to step and a cold start is cheaper there; over the set the shifted
    // warm start wins, and it always beats the unshifted one.
    let (mut total_shifted, mut total_cold) = (0, 0);
    for limit in [6.0, 8.0, 10.0, 12.0] {
        let (seq, res) = recorded_sequence(40, limit, false);
        assert_eq!(seq.len(), res.t.len(), "one QP per control step");
        assert_eq!(
            res.max_relaxation, 0.0,
            "the {limit} ft run must stay feasible"
        );
        let it_shifted: usize = res.iterations.iter().sum();
        let first = seq.problem(0).unwrap();
        let mut plain = DenseSolver::new(&first, DenseSettings::default()).unwrap();
        let cold_settings = DenseSettings {
            warm_start: false,
            ..Default::default()
        };
        let mut cold = DenseSolver::new(&first, cold_settings).unwrap();
        let (mut it_plain, mut it_cold, mut dmax) = (0, 0, 0.0f64);
        for k in 0..seq.len() {
            let p = seq.problem(k).unwrap();
            for s in [&mut plain as &mut dyn QpSolver, &mut cold] {
                s.update_linear(p.f.as_slice()).unwrap();
                s.update_bounds(
                    p.lb.as_slice(),
                    p.ub.as_slice(),
                    p.bl.as_slice(),
                    p.bu.as_slice(),
                )
                .unwrap();
            }
            let (iw, ic) = (plain.solve(), cold.solve());
            assert!(
                iw.status.is_solved() && ic.status.is_solved(),
                "{limit} ft, QP {k}"
            );
            it_plain += iw.iterations;
            it_cold += ic.iterations;
            let d = plain
                .solution()
                .iter()
                .zip(cold.solution())
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            dmax = dmax.max(d);
        }
        eprintln!(
            "|x| <= {limit}: iterations shifted {it_shifted}, unshifted {it_plain}, cold {it_cold}"
        );
        assert!(
            it_shifted <= it_plain,
            "{limit} ft: shifted {it_shifted} vs unshifted {it_plain}"
        );
        // Same QPs, same optimum (unique: H > 0); tolerance from cond(H) ~ 1e6.
        assert!(
            dmax < 1e-6,
            "{limit} ft: warm and cold solutions differ by {dmax}"
        );
        total_shifted += it_shifted;
        total_cold += it_cold;
    }
    assert!(
        total_shifted < total_cold,
        "shifted {total_shifted} vs cold {total_cold}"
    );
}

#[test]
fn recorded_sequences_round_trip_and_replay_on_every_backend() {
    let (seq, _) = recorded_sequence(10, 6.0, true);
    let dir = std::env::temp_dir().join("recede-constrained-test");
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("seq.json");
    seq.save(&path).unwrap();
    let back = QpSequence::load(&path).unwrap();
    assert_eq!(back.len(), seq.len());
    assert_eq!(back.problem(3).unwrap().f, seq.problem(3).unwrap().f);
    let backends: Vec<Backend> = [Backend::Builtin, Backend::Clarabel, Backend::Osqp]
        .into_iter()
        .filter(|b| b.is_available())
        .collect();
    let report = bench_qp(&back, &backends, 2, None).unwrap();
    assert_eq!(report.builtin_solutions.len(), seq.len());
    for b in &report.backends {
        assert_eq!(b.failures, 0, "{}", b.backend);
        assert!(
            b.median_us > 0.0 && b.median_us <= b.p99_us && b.p99_us <= b.max_us,
            "{b:?}"
        );
        if let Some(d) = b.max_diff_from_builtin {
            // Peers stop at their own tolerances: an objective accurate to
            // tol |J| moves x by up to sqrt(2 tol |J| / lambda_min(H)); with
            // Clarabel's 1e-8, |J| ~ 1e5 and lambda_min ~ 1 that is ~0.05.
            // OSQP's ADMM (default eps 1e-3) is looser still.
            let tol = if b.backend == "osqp" { 0.5 } else { 0.1 };
            assert!(d < tol, "{}: differs from built-in by {d}", b.backend);
        }
    }
    // The built-in solution of the first QP satisfies its own QP's KKT conditions.
    let p = back.problem(0).unwrap();
    let mut s = make_solver(Backend::Builtin, &p).unwrap();
    s.solve();
    let kkt = recede::qp::kkt_residuals(&p, s.solution(), s.multipliers());
    assert!(kkt.max() < 1e-8, "{kkt:?}");
}

#[test]
fn plain_long_horizon_is_solved_through_the_least_squares_factor() {
    // l = m = 80, plain predictions: cond(H) ~ 3e15, so the formed H is not
    // positive definite in floating point, but M (cond ~ 5e7) is fine.
    let mut mpc = constrained_pendulum_mpc(
        80,
        80,
        Some(position_limits(6.0, false, Backend::Builtin)),
        false,
    )
    .unwrap();
    let h = mpc.formulation().unwrap().h.clone();
    let p = recede::qp::QpProblem::unconstrained(h.clone(), nalgebra::DVector::zeros(h.nrows()));
    // Its Cholesky fails: the dense solver sets up from it only with a
    // diagonal shift (the regularised set-up of issue 14), or not at all.
    let from_h = DenseSolver::new(&p, DenseSettings::default());
    assert!(
        from_h.as_ref().map_or(true, |s| s.hessian_shift() > 0.0),
        "the formed H factorised without a shift; if so, this test proves nothing"
    );
    let (xs, stats) = run_on_model(&mut mpc, [0.0, 0.0, 30.0 / DEG, 0.0], 60);
    assert!(stats.iter().all(|s| s.status.is_solved()), "{stats:?}");
    let worst = xs.iter().map(|x| x[0].abs()).fold(0.0, f64::max);
    // Prediction = plant: the limit holds to the solver's feasibility
    // tolerance, here scaled by |G| ~ 1e9 of the long-horizon rows.
    assert!(worst <= 6.0 + 1e-5, "peak |x| = {worst}");
    let last = xs.last().unwrap();
    assert!(last[2].abs() < 0.05, "{last:?}");
}
