//! The chapter-4 experiments: registered, the documented keys, and values
//! that follow from the mathematics (not from stored numbers).
#![allow(clippy::unwrap_used)] // helpers outside #[test] fns: a panic is a test failure

use recede_thesis::experiments::{self, basis_ch4, basis_timing};
use serde_json::Value;

fn list(v: &serde_json::Map<String, Value>, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn chapter_4_ids_are_registered() {
    let ids = experiments::ids();
    for id in ["table-4.1", "table-4.2", "table-4.3-basis"] {
        assert!(ids.contains(&id), "{id} missing from {ids:?}");
    }
}

#[test]
fn cost_ratio_tables_have_three_ratios_per_family() {
    for (e, n) in [
        (basis_ch4::table_4_1().unwrap(), [15, 10, 5]),
        (basis_ch4::table_4_2().unwrap(), [30, 20, 10]),
    ] {
        let want_n: Vec<f64> = n.iter().map(|&v| v as f64).collect();
        assert_eq!(list(&e.values, "n"), want_n);
        let legendre = list(&e.values, "legendre");
        for key in ["legendre", "chebyshev", "laguerre", "hermite", "fourier"] {
            let ours = list(&e.values, key);
            let thesis = list(&e.thesis, key);
            assert_eq!((ours.len(), thesis.len()), (3, 3), "{key}");
            // A smaller basis never costs less: the ratios grow along the row.
            assert!(
                ours[0] > 1.0 && ours[0] < ours[1] && ours[1] < ours[2],
                "{key}: {ours:?}"
            );
            let big = list(&e.values, &format!("{key}_100000_draws"));
            let se = list(&e.values, &format!("{key}_std_error_500"));
            for j in 0..3 {
                // The 500-draw mean estimates the 100,000-draw one: within 5 standard errors.
                assert!((ours[j] - big[j]).abs() < 5.0 * se[j], "{key}[{j}]");
            }
            if key != "fourier" {
                // Same span, same draws: equal to round-off (1e-10).
                for j in 0..3 {
                    assert!((ours[j] - legendre[j]).abs() < 1e-10, "{key}[{j}]");
                }
            }
        }
    }
}

#[test]
fn basis_timing_compares_against_pulses() {
    let e = basis_timing::table_4_3_basis().unwrap();
    let n = list(&e.values, "n");
    assert_eq!(n[0], 40.0);
    let first = list(&e.values, "first_step_cost_ratio");
    let closed = e.values["closed_loop_cost_ratio"].as_array().unwrap();
    // Ratios are relative to the pulse run itself.
    assert_eq!((first[0], closed[0].as_f64()), (1.0, Some(1.0)));
    // A run that falls has no finite closed-loop cost (null = infinite) and
    // is marked failed; one that stays upright has a finite ratio.
    let upright = e.values["upright"].as_array().unwrap();
    let status = e.values["closed_loop_status"].as_array().unwrap();
    assert_eq!((upright.len(), status.len()), (n.len(), n.len()));
    for i in 0..n.len() {
        if upright[i].as_bool().unwrap() {
            assert!(
                closed[i].as_f64().is_some_and(f64::is_finite),
                "n = {}",
                n[i]
            );
            assert_eq!(status[i], "upright");
        } else {
            assert!(closed[i].is_null(), "n = {}: {:?}", n[i], closed[i]);
            assert_eq!(status[i], "failed: fell");
        }
    }
    // Nested polynomial spaces: the first-step optimum can only grow as n
    // shrinks, while the hard QP is feasible (no relaxation), 1e-9 round-off.
    let relax = list(&e.values, "max_relaxation_ft");
    for i in 1..n.len() {
        if relax[i] == 0.0 && relax[i - 1] == 0.0 {
            assert!(
                first[i] >= first[i - 1] * (1.0 - 1e-9),
                "n = {}: {first:?}",
                n[i]
            );
        }
    }
    // Regression: the time-shifted active set is a poor start for a basis
    // (61 iterations per step at n = 10); the previous working set needs a
    // few. Iteration counts are deterministic.
    let iters = list(&e.values, "mean_qp_iterations");
    assert!(iters.iter().all(|&i| i < 10.0), "{iters:?}");
    assert!(list(&e.values, "mean_solve_s")
        .iter()
        .all(|t| *t > 0.0 && t.is_finite()));
}
