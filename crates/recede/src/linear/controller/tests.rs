use super::*;
use crate::basis::{orthonormal_columns, BasisKind};
use crate::linear::Constraints;
use crate::Controller;

fn double_integrator() -> LinearModel {
    let a = nalgebra::dmatrix![1.0, 0.1; 0.0, 1.0];
    let b = nalgebra::dmatrix![0.005; 0.1];
    LinearModel::discrete(a, b, DMatrix::identity(2, 2), DMatrix::zeros(2, 1), 0.1)
        .unwrap_or_else(|_| unreachable!())
}

/// A full-span basis that is not the identity: the orthonormal Legendre
/// block with n = m (which `Basis::new` would replace by pulses).
fn full_legendre(m: usize) -> Basis {
    let q = orthonormal_columns(&BasisKind::Legendre, m, m).unwrap_or_else(|_| unreachable!());
    assert!((&q - DMatrix::identity(m, m)).amax() > 0.1);
    Basis::from_parts(q, m, 1, vec![m], true).unwrap_or_else(|_| unreachable!())
}

#[test]
fn a_full_span_basis_gives_the_plain_optimum() {
    // U = Q c with Q orthogonal is a change of variables: the optimal U is
    // the same. Different round-off (another SVD, the QP in c), so 1e-9
    // relative to the plan's size rather than bit-equality.
    let (l, m) = (20, 12);
    for constrained in [false, true] {
        let mut s = LinearMpcSettings::new(l, Weights::diagonal(&[1.0, 0.5], &[0.2]));
        s.control_horizon = m;
        if constrained {
            s.constraints = Some(Constraints {
                u_min: vec![-0.5],
                u_max: vec![0.5],
                y_min: vec![-0.1, f64::NEG_INFINITY],
                ..Default::default()
            });
        }
        let mut plain = LinearMpc::new(double_integrator(), s.clone()).unwrap();
        let mut based = LinearMpc::build(double_integrator(), s, Some(full_legendre(m))).unwrap();
        assert!(based.basis().is_some());
        let mut x = [1.0, 0.0];
        let mut active = false;
        for step in 0..15 {
            let a = plain
                .control(0.0, &x, &[0.0, 0.0], &[])
                .unwrap()
                .plan
                .to_vec();
            let b = based
                .control(0.0, &x, &[0.0, 0.0], &[])
                .unwrap()
                .plan
                .to_vec();
            let scale = 1.0 + a.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            let d = a
                .iter()
                .zip(&b)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(
                d < 1e-9 * scale,
                "constrained={constrained} step {step}: {d}"
            );
            if constrained {
                assert!(a.iter().all(|u| u.abs() <= 0.5 + 1e-9));
                active |= a.iter().any(|u| u.abs() > 0.5 - 1e-9);
            }
            x = [x[0] + 0.1 * x[1] + 0.005 * a[0], x[1] + 0.1 * a[0]];
        }
        assert_eq!(
            active, constrained,
            "the input limit should bind in the constrained run"
        );
    }
}

#[test]
fn a_basis_of_the_wrong_size_is_a_dimension_error() {
    let s = LinearMpcSettings::new(10, Weights::diagonal(&[1.0, 1.0], &[1.0]));
    let e = LinearMpc::build(double_integrator(), s, Some(full_legendre(8))).unwrap_err();
    assert!(matches!(e, MpcError::Dimension { .. }), "{e}");
}
