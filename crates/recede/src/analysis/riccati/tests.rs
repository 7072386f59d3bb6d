//! Tests of the Riccati solvers: scalar closed forms, a textbook CARE, the
//! MATLAB dare documentation example, unstabilisable systems, weights, and
//! residual and stability properties on random stabilisable systems.

use super::*;
use nalgebra::{dmatrix, Complex};
use proptest::prelude::*;
use proptest::test_runner::RngSeed;

/// Stabilising root of the scalar DARE
/// `b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0`.
fn scalar_dare(a: f64, b: f64, q: f64, r: f64) -> f64 {
    let lin = r - a * a * r - q * b * b;
    (-lin + (lin * lin + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b)
}

#[test]
fn scalar_dare_matches_closed_form() {
    for &(a, b, q, r) in &[
        (2.0, 1.0, 1.0, 1.0),
        (0.5, 2.0, 3.0, 0.1),
        (-1.7, 0.3, 0.2, 5.0),
        (1.0, 1.0, 1.0, 1.0),
        (0.9, 1.0, 0.0, 1.0),
    ] {
        let lqr = dlqr(&dmatrix![a], &dmatrix![b], &dmatrix![q], &dmatrix![r]).unwrap();
        let p = scalar_dare(a, b, q, r);
        assert!(
            (lqr.p[(0, 0)] - p).abs() <= 1e-12 * p.max(1.0),
            "{a} {b} {q} {r}"
        );
        let k = b * p * a / (r + b * b * p);
        assert!((lqr.k[(0, 0)] - k).abs() <= 1e-12 * k.abs().max(1.0));
    }
}

#[test]
fn scalar_care_matches_closed_form() {
    // 2 a p - b^2 p^2 / r + q = 0  =>  p = r (a + sqrt(a^2 + b^2 q / r)) / b^2.
    for &(a, b, q, r) in &[
        (1.0, 1.0, 1.0, 1.0),
        (-2.0, 0.5, 3.0, 0.2),
        (0.3, 2.0, 0.0, 1.0),
    ] {
        let lqr = lqr(&dmatrix![a], &dmatrix![b], &dmatrix![q], &dmatrix![r]).unwrap();
        let p = r * (a + (a * a + b * b * q / r).sqrt()) / (b * b);
        assert!(
            (lqr.p[(0, 0)] - p).abs() <= 1e-12 * p.max(1.0),
            "{a} {b} {q} {r}"
        );
        assert!((lqr.k[(0, 0)] - b * p / r).abs() <= 1e-12 * p.max(1.0));
    }
}

#[test]
fn continuous_double_integrator_textbook_solution() {
    // Q = I, R = 1: P = [sqrt3 1; 1 sqrt3], K = [1 sqrt3].
    let s3 = 3f64.sqrt();
    let lqr = lqr(
        &dmatrix![0.0, 1.0; 0.0, 0.0],
        &dmatrix![0.0; 1.0],
        &DMatrix::identity(2, 2),
        &dmatrix![1.0],
    )
    .unwrap();
    assert!(
        (&lqr.p - dmatrix![s3, 1.0; 1.0, s3]).amax() < 1e-12,
        "{}",
        lqr.p
    );
    assert!((&lqr.k - dmatrix![1.0, s3]).amax() < 1e-12, "{}", lqr.k);
    assert!(lqr.residual < 1e-14);
}

#[test]
fn matches_matlab_dare_documentation_example() {
    // MathWorks `dare` reference page: X, G and eig(A - B G) to 4 decimals.
    let a = dmatrix![-0.9, -0.3; 0.7, 0.1];
    let b = dmatrix![1.0; 1.0];
    let lqr = dlqr(&a, &b, &dmatrix![1.0, 0.0; 0.0, 3.0], &dmatrix![0.1]).unwrap();
    assert!(
        (&lqr.p - dmatrix![4.7687, 0.9438; 0.9438, 3.2369]).amax() < 6e-5,
        "{}",
        lqr.p
    );
    assert!(
        (&lqr.k - dmatrix![-0.2216, -0.1297]).amax() < 6e-5,
        "{}",
        lqr.k
    );
    let cl = super::super::poles(&(&a - &b * &lqr.k)).unwrap();
    assert!((cl[0].re + 0.4460).abs() < 6e-5 && (cl[1].re + 0.0027).abs() < 6e-5);
}

#[test]
fn unstabilisable_systems_are_numerical_errors() {
    // The unstable mode 2 (resp. +1) is not reachable from the input.
    let b = dmatrix![0.0; 1.0];
    let (q, r) = (DMatrix::identity(2, 2), dmatrix![1.0]);
    let e = dlqr(&dmatrix![2.0, 0.0; 0.0, 0.5], &b, &q, &r).unwrap_err();
    assert!(matches!(e, MpcError::Numerical { .. }), "{e}");
    let e = lqr(&dmatrix![1.0, 0.0; 0.0, -1.0], &b, &q, &r).unwrap_err();
    assert!(matches!(e, MpcError::Numerical { .. }), "{e}");
}

#[test]
fn weights_are_validated() {
    let (a, b) = (dmatrix![1.0], dmatrix![1.0]);
    let e = dlqr(&a, &b, &dmatrix![-1.0], &dmatrix![1.0]).unwrap_err();
    assert!(matches!(e, MpcError::Weight { .. }), "{e}");
    let e = lqr(&a, &b, &dmatrix![1.0], &dmatrix![0.0]).unwrap_err();
    assert!(matches!(e, MpcError::Weight { .. }), "{e}");
    let e = dlqr(&a, &dmatrix![1.0, 1.0], &dmatrix![1.0], &dmatrix![1.0]).unwrap_err();
    assert!(matches!(e, MpcError::Dimension { .. }), "{e}");
}

fn mat(n: usize, m: usize, v: &[f64]) -> DMatrix<f64> {
    DMatrix::from_column_slice(n, m, v)
}

/// Random `(A, B, Q, R)`: A with entries in [-2, 2] (often unstable),
/// B random (controllable with probability one), `Q = M M' + 0.1 I`,
/// `R = N N' + 0.1 I`.
fn system() -> impl Strategy<Value = (DMatrix<f64>, DMatrix<f64>, DMatrix<f64>, DMatrix<f64>)> {
    (1usize..=6, 1usize..=3).prop_flat_map(|(n, m)| {
        (
            prop::collection::vec(-2.0..2.0f64, n * n),
            prop::collection::vec(-1.0..1.0f64, n * m),
            prop::collection::vec(-1.0..1.0f64, n * n),
            prop::collection::vec(-1.0..1.0f64, m * m),
        )
            .prop_map(move |(a, b, qm, rm)| {
                let qm = mat(n, n, &qm);
                let rm = mat(m, m, &rm);
                (
                    mat(n, n, &a),
                    mat(n, m, &b),
                    &qm * qm.transpose() + DMatrix::identity(n, n) * 0.1,
                    &rm * rm.transpose() + DMatrix::identity(m, m) * 0.1,
                )
            })
    })
}

/// PBH distance of the modes `lambda` of `A` selected by `unstable` from
/// being uncontrollable: the smallest of `sigma_min([A - lambda I, B])`.
fn pbh_distance(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    unstable: impl Fn(Complex<f64>) -> bool,
) -> f64 {
    let (n, m) = (a.nrows(), b.ncols());
    super::super::poles(a)
        .unwrap()
        .into_iter()
        .filter(|&l| unstable(l))
        .map(|l| {
            let mut h = DMatrix::<Complex<f64>>::zeros(n, n + m);
            for i in 0..n {
                for j in 0..n {
                    h[(i, j)] = Complex::new(a[(i, j)], 0.0)
                        - if i == j { l } else { Complex::new(0.0, 0.0) };
                }
                for j in 0..m {
                    h[(i, n + j)] = Complex::new(b[(i, j)], 0.0);
                }
            }
            h.singular_values().min()
        })
        .fold(f64::INFINITY, f64::min)
}

proptest! {
    #![proptest_config(ProptestConfig {
        cases: 128,
        rng_seed: RngSeed::Fixed(2004),
        failure_persistence: None,
        ..ProptestConfig::default()
    })]

    #[test]
    fn dare_residual_is_tiny_on_random_stabilisable_systems((a, b, q, r) in system()) {
        // Well-posed problems only: every mode outside the unit disc at
        // least 0.05 (in the PBH sense) from uncontrollable. Nearer
        // misses give P ~ 1e8 and residuals limited by conditioning.
        prop_assume!(pbh_distance(&a, &b, |l| l.norm() >= 1.0) > 0.05);
        let lqr = dlqr(&a, &b, &q, &r).unwrap();
        prop_assert!(lqr.residual < 1e-10, "residual {}", lqr.residual);
        prop_assert!(dare_residual(&a, &b, &q, &r, &lqr.p).unwrap() < 1e-10);
        let rho = super::super::spectral_radius(&(&a - &b * &lqr.k)).unwrap();
        prop_assert!(rho < 1.0);
    }

    #[test]
    fn care_residual_is_tiny_on_random_stabilisable_systems((a, b, q, r) in system()) {
        prop_assume!(pbh_distance(&a, &b, |l| l.re >= 0.0) > 0.05);
        let lqr = lqr(&a, &b, &q, &r).unwrap();
        prop_assert!(lqr.residual < 1e-10, "residual {}", lqr.residual);
    }
}
