//! Tests of the basis module.

use super::*;
use proptest::prelude::*;

const POLYS: [BasisKind; 4] = [
    BasisKind::Legendre,
    BasisKind::Chebyshev,
    BasisKind::Laguerre,
    BasisKind::Hermite,
];

fn gram_error(q: &DMatrix<f64>) -> f64 {
    (q.transpose() * q - DMatrix::identity(q.ncols(), q.ncols())).amax()
}

#[test]
fn every_family_is_orthonormal_after_orthonormalisation() {
    // Q'Q = I to 1e-12: two passes of Gram-Schmidt (or Householder) leave
    // O(n eps) ~ 1e-14 departures at n <= 40; 1e-12 is round-off with margin.
    // Move blocks are exact 0/1 columns scaled by 1/sqrt(len): 1e-15.
    let mut kinds: Vec<BasisKind> = POLYS.to_vec();
    kinds.push(BasisKind::Fourier);
    for kind in &kinds {
        for (m, n) in [(20, 5), (20, 15), (40, 30), (40, 39), (7, 6)] {
            if *kind == BasisKind::Fourier && n + 1 >= m {
                continue; // dependent on the closed grid, tested below
            }
            let q = orthonormal_columns(kind, m, n).unwrap();
            assert!(
                gram_error(&q) < 1e-12,
                "{kind} m={m} n={n}: {}",
                gram_error(&q)
            );
        }
    }
    let q = orthonormal_columns(&BasisKind::MoveBlocking(vec![3, 1, 4, 2]), 10, 4).unwrap();
    assert!(gram_error(&q) < 1e-15);
    let b = Basis::new(&BasisSpec::new(BasisKind::Hermite, 30), 40, 2).unwrap();
    assert!(gram_error(b.matrix()) < 1e-12);
}

#[test]
fn recurrences_match_closed_forms() {
    // Closed forms of degrees 2-4 printed in Appendix C: C.4-C.6 (Legendre),
    // C.10-C.12 (Chebyshev), C.16-C.18 (Laguerre), C.22-C.24 (Hermite),
    // evaluated on each family's D.3 grid. Tolerance 1e-12 relative to
    // max(|value|, 1): the recurrence and the closed form round differently
    // (values reach 25^4 ~ 4e5 for Hermite, 50^4/24 ~ 3e5 for Laguerre).
    type Closed = fn(f64) -> f64;
    let cases: [(BasisKind, usize, Closed); 12] = [
        (BasisKind::Legendre, 2, |x| (3.0 * x * x - 1.0) / 2.0),
        (BasisKind::Legendre, 3, |x| {
            (5.0 * x.powi(3) - 3.0 * x) / 2.0
        }),
        (BasisKind::Legendre, 4, |x| {
            (35.0 * x.powi(4) - 30.0 * x * x + 3.0) / 8.0
        }),
        (BasisKind::Chebyshev, 2, |x| 2.0 * x * x - 1.0),
        (BasisKind::Chebyshev, 3, |x| 4.0 * x.powi(3) - 3.0 * x),
        (BasisKind::Chebyshev, 4, |x| {
            8.0 * x.powi(4) - 8.0 * x * x + 1.0
        }),
        (BasisKind::Laguerre, 2, |x| (x * x - 4.0 * x + 2.0) / 2.0),
        (BasisKind::Laguerre, 3, |x| {
            (-x.powi(3) + 9.0 * x * x - 18.0 * x + 6.0) / 6.0
        }),
        (BasisKind::Laguerre, 4, |x| {
            (x.powi(4) - 16.0 * x.powi(3) + 72.0 * x * x - 96.0 * x + 24.0) / 24.0
        }),
        (BasisKind::Hermite, 2, |x| x * x - 1.0),
        (BasisKind::Hermite, 3, |x| x.powi(3) - 3.0 * x),
        (BasisKind::Hermite, 4, |x| x.powi(4) - 6.0 * x * x + 3.0),
    ];
    for (kind, degree, closed) in cases {
        let m = 21;
        let raw = raw_columns(&kind, m, 5).unwrap();
        let x = grid(&kind, m).unwrap();
        for (i, &xi) in x.iter().enumerate() {
            let want = closed(xi);
            let got = raw[(i, degree)];
            assert!(
                (got - want).abs() <= 1e-12 * want.abs().max(1.0),
                "{kind} degree {degree} at x = {xi}: {got} vs {want}"
            );
        }
    }
    // Fourier: 1, sin x, cos x, sin 2x, cos 2x.
    let f = raw_columns(&BasisKind::Fourier, 9, 5).unwrap();
    let x = grid(&BasisKind::Fourier, 9).unwrap();
    for (i, &xi) in x.iter().enumerate() {
        let want = [1.0, xi.sin(), xi.cos(), (2.0 * xi).sin(), (2.0 * xi).cos()];
        for (k, w) in want.iter().enumerate() {
            assert!((f[(i, k)] - w).abs() < 1e-15);
        }
    }
}

#[test]
fn grids_follow_d3() {
    let l = grid(&BasisKind::Laguerre, 20).unwrap();
    assert_eq!((l[0], l[19]), (1.0 / 19.0, 50.0));
    let h = grid(&BasisKind::Hermite, 40).unwrap();
    assert_eq!((h[0], h[39]), (-25.0, 25.0));
    let f = grid(&BasisKind::Fourier, 5).unwrap();
    assert_eq!((f[0], f[4]), (-std::f64::consts::PI, std::f64::consts::PI));
}

#[test]
fn orthonormalisation_is_the_qr_of_the_raw_columns() {
    // Where Householder QR of the raw block is accurate (Legendre, Chebyshev
    // at moderate n), the Arnoldi Q agrees with it (positive diag(R)), to
    // 1e-10: the raw block's condition number (~1e3 at n = 10) times eps.
    for kind in [BasisKind::Legendre, BasisKind::Chebyshev] {
        let raw = raw_columns(&kind, 20, 10).unwrap();
        let qr = raw.qr();
        let (mut q, r) = (qr.q(), qr.r());
        for k in 0..10 {
            if r[(k, k)] < 0.0 {
                q.column_mut(k).neg_mut();
            }
        }
        let arnoldi = orthonormal_columns(&kind, 20, 10).unwrap();
        assert!((q - arnoldi).amax() < 1e-10, "{kind}");
    }
}

#[test]
fn polynomial_families_span_the_same_space() {
    // Equal projectors Q Q' to 1e-10: each Q is orthonormal to 1e-12, and
    // the projector of a 30-dimensional subspace sums 30 such terms.
    for (m, n) in [(20, 5), (20, 15), (40, 30)] {
        let p = orthonormal_columns(&BasisKind::Legendre, m, n).unwrap();
        let proj = &p * p.transpose();
        for kind in &POLYS[1..] {
            let q = orthonormal_columns(kind, m, n).unwrap();
            let other = &q * q.transpose();
            assert!((&proj - other).amax() < 1e-10, "{kind} m={m} n={n}");
        }
    }
}

#[test]
fn full_count_spans_everything() {
    // With n = m every polynomial family spans R^m: projection = I, to 1e-9
    // (m = 40 Arnoldi steps; the last columns are the least accurate).
    for kind in &POLYS {
        for m in [5, 20, 40] {
            let q = orthonormal_columns(kind, m, m).unwrap();
            let proj = &q * q.transpose();
            assert!(
                (proj - DMatrix::identity(m, m)).amax() < 1e-9,
                "{kind} m={m}"
            );
        }
    }
    // Basis::new gives the identity for a full count of any family (D.3).
    let mut kinds: Vec<BasisKind> = POLYS.to_vec();
    kinds.extend([
        BasisKind::Fourier,
        BasisKind::Pulse,
        BasisKind::MoveBlocking(vec![1; 6]),
    ]);
    for kind in kinds {
        let b = Basis::new(&BasisSpec::new(kind.clone(), 6), 6, 1).unwrap();
        assert!(b.is_identity(), "{kind}");
        assert_eq!(b.matrix(), &DMatrix::<f64>::identity(6, 6));
    }
}

#[test]
fn fourier_columns_alias_on_the_closed_grid() {
    // Regression: both ends of [-pi, pi] are in the grid, so m Fourier
    // columns have rank m - 1 (and m - 1 columns rank m - 2 for odd m).
    let raw = raw_columns(&BasisKind::Fourier, 10, 10).unwrap();
    assert_eq!(raw.rank(1e-9), 9);
    assert!(orthonormal_columns(&BasisKind::Fourier, 10, 10).is_err());
    assert!(orthonormal_columns(&BasisKind::Fourier, 11, 10).is_err());
    assert!(orthonormal_columns(&BasisKind::Fourier, 10, 9).is_ok());
}

#[test]
fn rows_are_time_major_for_two_inputs() {
    let spec = BasisSpec::per_input(BasisKind::Chebyshev, vec![2, 3]);
    let b = Basis::new(&spec, 5, 2).unwrap();
    let phi = b.matrix();
    assert_eq!(phi.shape(), (10, 5));
    let q0 = orthonormal_columns(&BasisKind::Chebyshev, 5, 2).unwrap();
    let q1 = orthonormal_columns(&BasisKind::Chebyshev, 5, 3).unwrap();
    for i in 0..5 {
        for c in 0..2 {
            assert_eq!(phi[(2 * i, c)], q0[(i, c)]);
            assert_eq!(phi[(2 * i + 1, c)], 0.0);
        }
        for c in 0..3 {
            assert_eq!(phi[(2 * i + 1, 2 + c)], q1[(i, c)]);
            assert_eq!(phi[(2 * i, 2 + c)], 0.0);
        }
    }
    // expand agrees with the matrix product.
    let c = [1.0, -2.0, 0.5, 3.0, -1.0];
    let mut u = [0.0; 10];
    b.expand(&c, &mut u).unwrap();
    let want = phi * nalgebra::DVector::from_column_slice(&c);
    for (a, w) in u.iter().zip(want.iter()) {
        assert!((a - w).abs() < 1e-14);
    }
    assert!(b.expand(&c[..4], &mut u).is_err());
}

#[test]
fn bad_counts_are_clear_errors() {
    let err = Basis::new(&BasisSpec::new(BasisKind::Pulse, 4), 5, 1).unwrap_err();
    assert!(err.to_string().contains("pulse"), "{err}");
    let err = Basis::new(&BasisSpec::new(BasisKind::Legendre, 6), 5, 1).unwrap_err();
    assert!(err.to_string().contains("n <= m"), "{err}");
    assert!(Basis::new(&BasisSpec::new(BasisKind::Legendre, 0), 5, 1).is_err());
    assert!(Basis::new(&BasisSpec::new(BasisKind::Legendre, 2), 0, 1).is_err());
    assert!(Basis::new(&BasisSpec::new(BasisKind::Legendre, 2), 5, 0).is_err());
    let err = Basis::new(&BasisSpec::move_blocking(vec![2, 2]), 5, 1).unwrap_err();
    assert!(err.to_string().contains("sum to 4"), "{err}");
    let mut spec = BasisSpec::move_blocking(vec![2, 3]);
    spec.counts = Counts::Same(3);
    assert!(spec.validate().is_err());
    let err = Basis::new(&BasisSpec::per_input(BasisKind::Legendre, vec![2]), 5, 2).unwrap_err();
    assert!(matches!(err, MpcError::Dimension { .. }));
}

#[test]
fn kinds_parse_and_serialise_in_lowercase() {
    for (s, kind) in [
        ("pulse", BasisKind::Pulse),
        ("Legendre", BasisKind::Legendre),
        ("chebyshev", BasisKind::Chebyshev),
        ("laguerre", BasisKind::Laguerre),
        ("hermite", BasisKind::Hermite),
        ("fourier", BasisKind::Fourier),
        (
            "move_blocking:2,3,5",
            BasisKind::MoveBlocking(vec![2, 3, 5]),
        ),
    ] {
        let parsed: BasisKind = s.parse().unwrap();
        assert_eq!(parsed, kind);
        assert_eq!(kind.to_string().parse::<BasisKind>().unwrap(), kind);
    }
    assert!("bessel".parse::<BasisKind>().is_err());
    assert!("move_blocking:2,x".parse::<BasisKind>().is_err());
    assert_eq!(
        serde_json::to_string(&BasisKind::Hermite).unwrap(),
        "\"hermite\""
    );
    let spec: BasisSpec =
        serde_json::from_str(r#"{"kind": {"move_blocking": [2, 3]}, "counts": 2}"#).unwrap();
    assert_eq!(spec, BasisSpec::move_blocking(vec![2, 3]));
    let spec: BasisSpec = serde_json::from_str(r#"{"kind": "fourier", "counts": [4, 2]}"#).unwrap();
    assert!(spec.orthonormalize);
    assert_eq!(spec.counts, Counts::PerInput(vec![4, 2]));
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::default() })]
    /// Any blocks, any coefficients, one or two inputs, raw or orthonormal:
    /// U = Phi_b c is constant on each block of each input, with the value
    /// c_b (times 1/sqrt(len) when orthonormalised). 1e-12: one product
    /// and a square root per entry, values up to 15.
    #[test]
    fn move_blocking_expands_to_piecewise_constant(
        blocks in proptest::collection::vec(1usize..5, 1..6),
        coeffs in proptest::collection::vec(-10.0f64..10.0, 6),
        nu in 1usize..3,
        orthonormalize in proptest::bool::ANY,
    ) {
        let m: usize = blocks.iter().sum();
        let mut spec = BasisSpec::move_blocking(blocks.clone());
        spec.orthonormalize = orthonormalize;
        let b = Basis::new(&spec, m, nu).unwrap();
        let n = blocks.len() * nu;
        let c: Vec<f64> = (0..n).map(|k| coeffs[k % coeffs.len()] + k as f64).collect();
        let mut u = vec![0.0; m * nu];
        b.expand(&c, &mut u).unwrap();
        for j in 0..nu {
            let mut step = 0;
            for (blk, &len) in blocks.iter().enumerate() {
                let scale = if orthonormalize { 1.0 / (len as f64).sqrt() } else { 1.0 };
                let want = c[j * blocks.len() + blk] * scale;
                for i in step..step + len {
                    prop_assert!((u[i * nu + j] - want).abs() < 1e-12);
                }
                step += len;
            }
        }
    }
}

#[test]
fn full_span_bases_give_cost_ratio_one() {
    // Basis::new turns a full count into the identity (D.3), which makes the
    // ratio trivially 1. Here the bases are genuinely different matrices that
    // span R^m: the orthonormal polynomial blocks with n = m, raw Legendre and
    // Chebyshev with n = m (condition numbers below 1e8 at m = 12), and
    // Fourier with n = m - 1 plus a unit pulse at the aliased end point
    // (the closed grid makes m Fourier columns rank m - 1). The ratio is 1
    // to 1e-9 (two SVD solves of the same least-squares problem).
    let e: Vec<f64> = (0..12).map(|i| ((i * 7) % 5) as f64 / 5.0 + 0.1).collect();
    let m = 12;
    let mut work = vec![0.0; m];
    let mut mats: Vec<(String, DMatrix<f64>)> = Vec::new();
    for kind in &POLYS {
        mats.push((
            format!("{kind} orthonormal"),
            orthonormal_columns(kind, m, m).unwrap(),
        ));
    }
    for kind in [BasisKind::Legendre, BasisKind::Chebyshev] {
        mats.push((format!("{kind} raw"), raw_columns(&kind, m, m).unwrap()));
    }
    let mut f = DMatrix::zeros(m, m);
    f.columns_mut(0, m - 1)
        .copy_from(&orthonormal_columns(&BasisKind::Fourier, m, m - 1).unwrap());
    f[(m - 1, m - 1)] = 1.0;
    mats.push(("fourier + end pulse".into(), f));
    for (name, phi) in mats {
        assert!(
            (&phi - DMatrix::identity(m, m)).amax() > 0.1,
            "{name} is the identity"
        );
        let ops = cost_ratio::CostOperators::from_matrix(&phi).unwrap();
        let r = ops.ratio(&e, &mut work);
        assert!((r - 1.0).abs() < 1e-9, "{name}: {r}");
    }
}

#[test]
fn project_expand_and_columns_agree_with_the_matrix() {
    // Two inputs, orthonormal and raw: project is the least-squares fit
    // (Phi_b^+ U, checked against an SVD solve to 1e-10), expand(project(U))
    // is the orthogonal projection (idempotent to 1e-12), add_column adds the
    // matrix column exactly.
    let u: Vec<f64> = (0..16).map(|i| ((i * 5) % 7) as f64 - 3.0).collect();
    for spec in [
        BasisSpec::per_input(BasisKind::Legendre, vec![3, 5]),
        BasisSpec::per_input(BasisKind::Chebyshev, vec![4, 2]).raw(),
        BasisSpec::move_blocking(vec![2, 2, 4]),
    ] {
        let b = Basis::new(&spec, 8, 2).unwrap();
        let phi = b.matrix();
        let mut c = vec![0.0; b.n()];
        b.project(&u, &mut c).unwrap();
        let want = phi
            .clone()
            .svd(true, true)
            .solve(&nalgebra::DVector::from_column_slice(&u), 1e-12)
            .unwrap();
        for (a, w) in c.iter().zip(want.iter()) {
            assert!((a - w).abs() < 1e-10, "{spec:?}: {a} vs {w}");
        }
        let mut p = vec![0.0; 16];
        b.expand(&c, &mut p).unwrap();
        let mut c2 = vec![0.0; b.n()];
        let mut p2 = vec![0.0; 16];
        b.project(&p, &mut c2).unwrap();
        b.expand(&c2, &mut p2).unwrap();
        assert!(p.iter().zip(&p2).all(|(x, y)| (x - y).abs() < 1e-12));
        let mut v = u.clone();
        b.add_column(1, 2.5, &mut v).unwrap();
        for i in 0..16 {
            assert_eq!(v[i], u[i] + 2.5 * phi[(i, 1)]);
        }
        assert_eq!(b.column(1).unwrap(), phi.column(1).as_slice());
        assert!(b.column(b.n()).is_none());
        assert!(b.add_column(b.n(), 1.0, &mut v).is_err());
        assert!(b.project(&u[..15], &mut c).is_err());
    }
}

#[test]
fn full_count_gives_cost_ratio_one() {
    // Through the public API a full count is the identity (D.3), so this is
    // the plumbing check (1e-9: two SVD solves); see
    // full_span_bases_give_cost_ratio_one for genuinely different bases.
    let e: Vec<f64> = (0..12).map(|i| ((i * 7) % 5) as f64 / 5.0).collect();
    let mut kinds: Vec<BasisKind> = POLYS.to_vec();
    kinds.extend([BasisKind::Fourier, BasisKind::Pulse]);
    for kind in kinds {
        for orthonormalize in [true, false] {
            let mut spec = BasisSpec::new(kind.clone(), 12);
            spec.orthonormalize = orthonormalize;
            let r = cost_ratio_with(&spec, 12, &e).unwrap();
            assert!((r - 1.0).abs() < 1e-9, "{kind}: {r}");
        }
    }
    let r = cost_ratio(&BasisKind::MoveBlocking(vec![1; 12]), 12, 12, &e).unwrap();
    assert!((r - 1.0).abs() < 1e-9);
    // And a reduced basis costs more, never less.
    assert!(cost_ratio(&BasisKind::Legendre, 12, 4, &e).unwrap() > 1.0);
}

#[test]
fn polynomial_families_give_equal_cost_ratios() {
    // Same span and same draws: the ratios differ by round-off only (1e-10).
    for (m, frac) in [(20, 0.75), (20, 0.25), (40, 0.5)] {
        let r0 = mean_cost_ratio(&BasisKind::Legendre, m, frac, 200, 3).unwrap();
        for kind in &POLYS[1..] {
            let r = mean_cost_ratio(kind, m, frac, 200, 3).unwrap();
            assert!(
                (r - r0).abs() < 1e-10,
                "{kind} m={m} frac={frac}: {r} vs {r0}"
            );
        }
    }
}

#[test]
fn cost_ratio_rejects_bad_input() {
    assert!(cost_ratio(&BasisKind::Legendre, 5, 2, &[1.0; 4]).is_err());
    assert!(cost_ratio(&BasisKind::Legendre, 5, 2, &[1.0, 1.0, f64::NAN, 1.0, 1.0]).is_err());
    assert!(mean_cost_ratio(&BasisKind::Legendre, 20, 0.0, 10, 0).is_err());
    assert!(mean_cost_ratio(&BasisKind::Legendre, 20, 0.5, 0, 0).is_err());
}

/// Tables 4.1 and 4.2: `cargo test -p recede --release cost_ratio_table -- --ignored --nocapture`.
#[test]
#[ignore]
fn cost_ratio_table() {
    let mut kinds: Vec<BasisKind> = POLYS.to_vec();
    kinds.push(BasisKind::Fourier);
    for draws in [500, 100_000] {
        for orthonormalize in [true, false] {
            println!("draws {draws}, seed 0, orthonormalize {orthonormalize}");
            for m in [20, 40] {
                for kind in &kinds {
                    let row: Vec<String> = [0.75, 0.5, 0.25]
                        .iter()
                        .map(|&fraction| {
                            let exp = CostRatioExperiment {
                                kind: kind.clone(),
                                m,
                                fraction,
                                draws,
                                seed: 0,
                                orthonormalize,
                            };
                            format!("{:.4}", exp.run().unwrap())
                        })
                        .collect();
                    println!("  m={m:2} {:10} {}", kind.to_string(), row.join("  "));
                }
            }
        }
    }
}

#[test]
fn raw_hermite_loses_rank_under_matlab_tolerance() {
    // Raw Hermite on [-25, 25], m = 20, n = 15: norm([Theta Phi; Phi]) is
    // about 2e20, so MATLAB's pinv tolerance (about 1.7e6) keeps 8 of the 15
    // singular values and the ratio rises from 1.085 to about 1.37. The
    // thesis reports 1.086, so it cannot have used raw columns this way.
    let raw = CostRatioExperiment {
        kind: BasisKind::Hermite,
        fraction: 0.75,
        orthonormalize: false,
        draws: 100,
        ..Default::default()
    };
    let ortho = CostRatioExperiment {
        orthonormalize: true,
        ..raw.clone()
    };
    let (r, o) = (raw.run().unwrap(), ortho.run().unwrap());
    assert!(r > 1.3 && o < 1.1, "raw {r}, orthonormal {o}");
    // Legendre is well conditioned: raw and orthonormal agree.
    let leg = CostRatioExperiment {
        kind: BasisKind::Legendre,
        ..raw.clone()
    };
    let leg_o = CostRatioExperiment {
        kind: BasisKind::Legendre,
        ..ortho
    };
    assert!((leg.run().unwrap() - leg_o.run().unwrap()).abs() < 1e-9);
}

#[test]
fn ratio_statistics_match_a_direct_loop() {
    // The same ChaCha8 draws fed one by one through cost_ratio: mean and
    // two-pass sample standard deviation agree with the running (Welford)
    // statistics to 1e-12 (different summation order only).
    use rand::{Rng, SeedableRng};
    let (m, n, draws, seed) = (10, 4, 60, 9);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let ratios: Vec<f64> = (0..draws)
        .map(|_| {
            let e: Vec<f64> = (0..m).map(|_| rng.random::<f64>()).collect();
            cost_ratio(&BasisKind::Chebyshev, m, n, &e).unwrap()
        })
        .collect();
    let mean = ratios.iter().sum::<f64>() / draws as f64;
    let sd = (ratios.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (draws - 1) as f64).sqrt();
    let exp = CostRatioExperiment {
        kind: BasisKind::Chebyshev,
        m,
        fraction: 0.4,
        draws,
        seed,
        orthonormalize: true,
    };
    let s = exp.stats().unwrap();
    assert!((s.mean - mean).abs() < 1e-12 && (s.std_dev - sd).abs() < 1e-12);
    assert_eq!(s.min, ratios.iter().copied().fold(f64::INFINITY, f64::min));
    assert!((s.standard_error(4) - sd / 2.0).abs() < 1e-12);
    let phi = orthonormal_columns(&BasisKind::Chebyshev, m, n).unwrap();
    let direct = cost_ratio_stats(&phi, draws, seed).unwrap();
    assert!((direct.mean - mean).abs() < 1e-12);
    assert!(cost_ratio_stats(&DMatrix::zeros(3, 4), 10, 0).is_err());
    assert!(cost_ratio_stats(&phi, 0, 0).is_err());
}

#[test]
fn full_counts_with_two_inputs_expand_like_the_matrix() {
    // Regression: a full count for every input was treated as the identity,
    // so expand copied the coefficients; with two inputs the matrix is a
    // permutation (columns input-major, rows time-major). expand must equal
    // the matrix product exactly (one nonzero per row).
    let b = Basis::new(&BasisSpec::pulses(3), 3, 2).unwrap();
    assert!(b.is_permutation() && !b.is_identity());
    let c = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0];
    let mut u = [0.0; 6];
    b.expand(&c, &mut u).unwrap();
    // u(i) = [input 0 coefficient i, input 1 coefficient i].
    assert_eq!(u, [1.0, 4.0, 2.0, 5.0, 3.0, 6.0]);
    let want = b.matrix() * nalgebra::DVector::from_column_slice(&c);
    assert_eq!(u.as_slice(), want.as_slice());
    let legendre = Basis::new(&BasisSpec::new(BasisKind::Legendre, 3), 3, 1).unwrap();
    assert!(legendre.is_identity() && legendre.is_permutation());
    let partial = Basis::new(&BasisSpec::new(BasisKind::Legendre, 2), 3, 1).unwrap();
    assert!(!partial.is_identity() && !partial.is_permutation());
}
