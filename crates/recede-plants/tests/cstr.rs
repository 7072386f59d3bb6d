#![allow(clippy::excessive_precision)] // scipy's printout, kept digit for digit
//! The Seborg CSTR: steady states against scipy's fsolve on the full
//! two-state balance (script: tests/reference/cstr_steady_states.py), the
//! analytic Jacobian against differences, parameter checks.

use recede::Dynamics;
use recede_plants::cstr::{Cstr, CstrParams};

/// (CA, T, stable) of one steady state.
type SteadyState = (f64, f64, bool);

/// (Tc, [(CA, T, stable)]) printed by cstr_steady_states.py (fsolve with the
/// analytic Jacobian, xtol 1e-13, residuals <= 4e-13).
const FSOLVE: &[(f64, &[SteadyState])] = &[
    (
        300.0,
        &[
            (8.772529460809678e-01, 3.244754434315989e+02, true),
            (4.999182859586578e-01, 3.500055286902126e+02, false),
            (2.087613796145558e-01, 3.697049134225605e+02, false),
        ],
    ),
    (
        290.0,
        &[(9.519412326460580e-01, 3.126562088872762e+02, true)],
    ),
    (
        310.0,
        &[(9.914137566775862e-02, 3.838875929859433e+02, true)],
    ),
];

#[test]
fn steady_states_match_fsolve() {
    let c = Cstr::new(CstrParams::default()).unwrap();
    for &(tc, want) in FSOLVE {
        let got = c.steady_states(tc, 250.0, 600.0).unwrap();
        assert_eq!(got.len(), want.len(), "Tc = {tc}: {got:?}");
        for (g, &(ca, t, stable)) in got.iter().zip(want) {
            // Both solvers converge to the root in double precision; the
            // root's conditioning (|dg/dT| ~ 0.05..1 per K against residuals
            // of 1e-13) allows 1e-11 relative. Checked at 1e-10.
            assert!(
                (g.temperature - t).abs() <= 1e-10 * t,
                "Tc = {tc}: T {} vs {t}",
                g.temperature
            );
            assert!(
                (g.concentration - ca).abs() <= 1e-10,
                "Tc = {tc}: CA {} vs {ca}",
                g.concentration
            );
            assert_eq!(g.stable, stable, "Tc = {tc}, T = {t}");
            // And the state is an equilibrium of the model itself.
            let mut dx = [0.0; 2];
            c.rhs(0.0, &[g.concentration, g.temperature], &[tc], &[], &mut dx);
            assert!(dx[0].abs() < 1e-12 && dx[1].abs() < 1e-9, "{dx:?}");
        }
    }
}

#[test]
fn jacobian_matches_central_differences() {
    let c = Cstr::new(CstrParams::default()).unwrap();
    for x in [[0.5, 350.0], [0.9, 320.0], [0.1, 390.0]] {
        let j = c.jacobian(&x);
        for col in 0..2 {
            let h = 1e-6 * x[col].abs().max(1.0);
            let (mut xp, mut xm) = (x, x);
            xp[col] += h;
            xm[col] -= h;
            let (mut fp, mut fm) = ([0.0; 2], [0.0; 2]);
            c.rhs(0.0, &xp, &[300.0], &[], &mut fp);
            c.rhs(0.0, &xm, &[300.0], &[], &mut fm);
            for row in 0..2 {
                let fd = (fp[row] - fm[row]) / (2.0 * h);
                // Central differences: O(h^2) truncation, ~1e-9 round-off.
                assert!(
                    (fd - j[row][col]).abs() <= 1e-6 * (1.0 + j[row][col].abs()),
                    "x = {x:?}: J[{row}][{col}] = {} vs {fd}",
                    j[row][col]
                );
            }
        }
    }
}

#[test]
fn bad_parameters_and_ranges_are_errors() {
    let bad = CstrParams {
        volume: -1.0,
        ..Default::default()
    };
    let e = Cstr::new(bad).unwrap_err().to_string();
    assert!(e.contains("volume"), "{e}");
    let c = Cstr::new(CstrParams::default()).unwrap();
    assert!(c.steady_states(300.0, 400.0, 300.0).is_err());
    assert!(c.steady_states(f64::NAN, 250.0, 600.0).is_err());
}
