#![allow(clippy::unwrap_used)] // helpers outside #[test] fns unwrap too
//! Nonlinear MPC of the Seborg CSTR (issue 18) against an independent
//! optimiser: from the stable low steady state to the unstable middle one
//! with the coolant temperature in [250, 350] K, at most 5 K per step,
//! Ts = 0.05 min, l = m = 40, RK4 with 10 substeps. The reference numbers
//! are printed by `tests/reference/cstr_mpc.py` (scipy SLSQP with an exact
//! tangent-linear gradient written independently of recede, cross-checked by
//! trust-constr; closed loop with the plant by LSODA).

use recede::integrate::{Integrator, IntegratorKind, Rk4};
use recede::linear::{Constraints, Weights};
use recede::nonlinear::{
    InitialControl, IterationStatus, Iterations, NonlinearMpc, NonlinearMpcSettings, Parallelism,
    Sensitivity,
};
use recede::Controller;
use recede_plants::cstr::{Cstr, CstrParams};

/// The low and middle steady states at Tc = 300 K (fsolve, in the script).
const LOW: [f64; 2] = [0.8772529460809678, 324.47544343159893];
const MID: [f64; 2] = [0.4999182859586561, 350.0055286902127];
/// The first-step optimum (SLSQP; trust-constr from the SLSQP plan agrees to
/// 2.6e-8, and from the constant plan 300 K to 1.5e-10 relative).
const REF_COST: f64 = 3767.6043306990396;
/// The closed-loop peak temperature under the SLSQP controller (K).
const REF_PEAK: f64 = 350.9387266320153;
/// Closed-loop samples of the script.
const NCL: usize = 60;

fn settings(max_iterations: usize) -> NonlinearMpcSettings {
    let mut w = Weights::diagonal(&[0.0, 1.0], &[0.0]);
    w.s = Some(nalgebra::DMatrix::from_element(1, 1, 0.1));
    NonlinearMpcSettings {
        dt: 0.05,
        horizon: 40,
        control_horizon: 40,
        weights: Some(w),
        integrator: IntegratorKind::Rk4,
        substeps: 10,
        constraints: Some(Constraints {
            u_min: vec![250.0],
            u_max: vec![350.0],
            du_min: vec![-5.0],
            du_max: vec![5.0],
            ..Default::default()
        }),
        // Central differences at 1e-4 of the input scale (half the range,
        // 50 K: eps = 5 mK), so that the Gauss-Newton fixed point is the
        // optimum of the discretised problem to well below 1e-6.
        sensitivity: Sensitivity::Central,
        perturbation: 1e-4,
        initial_control: InitialControl::Hold(vec![300.0]),
        iterations: Iterations {
            max_iterations,
            step_tolerance: 1e-9,
            ..Iterations::default()
        },
        parallel: Parallelism::Sequential,
        ..Default::default()
    }
}

fn mpc(max_iterations: usize) -> NonlinearMpc<Cstr> {
    NonlinearMpc::new(
        Cstr::new(CstrParams::default()).unwrap(),
        settings(max_iterations),
    )
    .unwrap()
}

/// The cost the controller minimises at `plan` from `x0` with `u(k-1) = up`.
fn cost_of(x0: &[f64], up: f64, plan: &[f64]) -> f64 {
    let mut c = mpc(1);
    c.set_plan(plan).unwrap();
    c.set_previous_control(&[up]).unwrap();
    c.control(0.0, x0, &MID, &[]).unwrap();
    c.nominal_cost()
}

#[test]
fn first_step_converged_plan_costs_the_reference_optimum() {
    let mut c = mpc(50);
    // The relative perturbation: 1e-4 of the 50 K scale.
    assert_eq!(c.input_scale(), &[50.0]);
    assert!(c.perturbations().iter().all(|&e| (e - 5e-3).abs() < 1e-15));
    let out = c.control(0.0, &LOW, &MID, &[]).unwrap();
    let plan = out.plan.to_vec();
    let solved = out.stats.status.is_solved();
    let status = c.status();
    let IterationStatus::Converged { iterations, .. } = status else {
        panic!("not converged: {status:?}");
    };
    println!(
        "first step: {status:?}, cost {}",
        cost_of(&LOW, 300.0, &plan)
    );
    assert!(solved);
    // The plan respects the limits (the QP's, to its tolerance 1e-9).
    let mut prev = 300.0;
    for &u in &plan {
        assert!((250.0 - 1e-9..=350.0 + 1e-9).contains(&u), "{u}");
        assert!((u - prev).abs() <= 5.0 + 1e-9, "move {}", u - prev);
        prev = u;
    }
    // Tolerance 1e-6 relative (the issue's): the reference optimum is
    // itself certain to ~3e-8 (two optimisers, two starts), the central
    // differences at 5 mK move the fixed point by O(eps^2).
    let j = cost_of(&LOW, 300.0, &plan);
    assert!(
        (j - REF_COST).abs() <= 1e-6 * REF_COST,
        "cost {j} vs reference {REF_COST} after {iterations} linearisations"
    );
}

#[test]
fn trim_of_the_low_steady_state_is_300_k() {
    // No limits, so the trim starts from zero; the CSTR is affine in Tc, so
    // Gauss-Newton lands on the equilibrium input. LOW is an equilibrium at
    // Tc = 300 K to fsolve's 1e-13, which bounds the trim error by about
    // 1e-13 · |df/dT| / cooling ~ 1e-11 K; checked at 1e-6 K.
    let s = NonlinearMpcSettings {
        constraints: None,
        initial_control: InitialControl::Trim,
        iterations: Iterations::default(),
        ..settings(1)
    };
    let mut c = NonlinearMpc::new(Cstr::new(CstrParams::default()).unwrap(), s).unwrap();
    // Regulating at LOW: the trimmed nominal is already the optimum, so the
    // step is zero to the difference-quotient noise and the plan is 300 K.
    let out = c.control(0.0, &LOW, &LOW, &[]).unwrap();
    assert!(
        out.plan.iter().all(|&u| (u - 300.0).abs() < 1e-6),
        "{:?}",
        out.plan
    );
    // The nominal stayed at LOW: the prediction of an equilibrium.
    assert!(c
        .nominal_outputs()
        .chunks(2)
        .all(|y| (y[1] - LOW[1]).abs() < 1e-8));
}

#[test]
fn closed_loop_peak_is_within_5_k_of_the_reference_controller() {
    let plant = Cstr::new(CstrParams::default()).unwrap();
    let mut c = mpc(20);
    let mut x = LOW.to_vec();
    let mut rk = Rk4::new(2);
    let mut peak = x[1];
    let mut iterations = Vec::new();
    for k in 0..NCL {
        let out = c.control(k as f64 * 0.05, &x, &MID, &[]).unwrap();
        let u = out.u[0];
        iterations.push(c.status().iterations());
        // The plant: RK4 at Ts/200 (error ~ (|lambda| h)^4 ~ 1e-12 K per
        // sample against LSODA at rtol 1e-11 in the script).
        for s in 0..200 {
            rk.step(
                &plant,
                k as f64 * 0.05 + s as f64 * 2.5e-4,
                2.5e-4,
                &mut x,
                &[u],
                &[],
            )
            .unwrap();
        }
        peak = peak.max(x[1]);
    }
    println!("closed loop: peak {peak} K (reference {REF_PEAK}), final {x:?}, linearisations {iterations:?}");
    assert!(
        peak < REF_PEAK + 5.0,
        "peak {peak} K vs reference {REF_PEAK} K"
    );
    // And it gets there: within 1 K of the middle steady state at the end.
    assert!((x[1] - MID[1]).abs() < 1.0, "final {x:?}");
}
