//! Pendulum on a cart (Appendix A, thesis 3.5.4): open-loop poles against
//! Table 3.1, the dlqr limit of the MPC gain and the margins of its loop.
//!
//! The thesis values are printed to 3 decimals, so poles are compared to
//! 1e-3 (half a unit in the last printed place, plus the OCR's rounding).
#![allow(clippy::unwrap_used)] // test code: a failed unwrap is a failed test

use nalgebra::{dmatrix, DMatrix};
use recede::analysis::{closed_loop_poles, dlqr, margins, poles, FreqGrid, SisoDiscrete};
use recede::LinearModel;

/// The linearised pendulum (A.17) with the Table A.1 parameters, ZOH at 0.1 s.
fn pendulum(dt: f64) -> LinearModel {
    let (mc, m, l, g, b, h) = (1.0, 0.5, 4.0, 32.14, 1.0, 0.01);
    let den = 4.0 * mc + m;
    let ac = dmatrix![
        0.0, 1.0, 0.0, 0.0;
        0.0, -4.0 * b / den, -3.0 * m * g / den, 3.0 * h / (l * den);
        0.0, 0.0, 0.0, 1.0;
        0.0, 3.0 * b / (l * den), 3.0 * g * (mc + m) / (l * den), -3.0 * h * (mc + m) / (m * l * l * den)
    ];
    let bc = dmatrix![0.0; 4.0 / den; 0.0; -3.0 / (l * den)];
    LinearModel::continuous(ac, bc, DMatrix::identity(4, 4), DMatrix::zeros(4, 1))
        .expect("valid pendulum model")
        .zoh(dt)
        .expect("zoh")
}

#[test]
fn open_loop_poles_match_table_3_1() {
    let model = pendulum(0.1);
    let p = poles(&model.a).expect("poles");
    eprintln!("open-loop poles: {p:?}");
    let table = [0.742, 0.937, 1.000, 1.316];
    for (got, want) in p.iter().zip(table) {
        assert!(got.im.abs() < 1e-12, "{p:?}");
        assert!((got.re - want).abs() < 1e-3, "{got} vs {want}");
    }
}

#[test]
fn dlqr_gain_poles_and_margins() {
    let model = pendulum(0.1);
    let lqr = dlqr(&model.a, &model.b, &DMatrix::identity(4, 4), &dmatrix![1.0]).expect("dlqr");
    eprintln!("dlqr K = {:?}", lqr.k.as_slice());
    eprintln!("dlqr P residual = {:e}", lqr.residual);
    assert!(lqr.residual < 1e-10);
    let cl = closed_loop_poles(&model, &lqr.k).expect("closed-loop poles");
    eprintln!("dlqr closed-loop poles: {cl:?}");
    assert!(cl.iter().all(|z| z.norm() < 1.0));
    // The thesis MPC poles for l = m = 40 (Table 3.1): 0.735, 0.763,
    // 0.932 +- 0.030i. The MPC gain approaches dlqr as l grows (Fig 3-8),
    // so the dlqr poles are close; a loose check that they are the same
    // kind of poles (two real, one pair near 0.93).
    let thesis = [0.735, 0.763, 0.932, 0.932];
    for (z, t) in cl.iter().zip(thesis) {
        eprintln!("  |{z}| vs thesis {t}: diff {:.4}", (z.re - t).abs());
        assert!((z.re - t).abs() < 5e-3, "{z} vs {t}");
    }
    let loop_tf = SisoDiscrete::loop_transfer(&model, &lqr.k).expect("loop");
    let m = margins(&loop_tf, &FreqGrid::default()).expect("margins");
    eprintln!("dlqr loop margins: {m:#?}");
    assert!(m.closed_loop_stable);
    // Open-loop unstable: the reported gain margin is a reduction margin.
    assert!(m.gain_margin_db < 0.0, "{m:?}");
    assert!(m.phase_margin_deg > 0.0, "{m:?}");
}
