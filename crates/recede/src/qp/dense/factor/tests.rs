//! Tests of the range-space factorisation against independent values.

use super::*;
use nalgebra::DMatrix;

fn spd(n: usize) -> Vec<f64> {
    let mut h = vec![0.0; n * n];
    for i in 0..n {
        for k in 0..n {
            h[k * n + i] = 1.0 / (1.0 + (i as f64 - k as f64).abs());
        }
        h[i * n + i] += n as f64;
    }
    h
}

/// Rows of a constraint matrix (m x n, by rows).
fn rows(n: usize, m: usize) -> Vec<f64> {
    (0..m * n).map(|t| ((t as f64) * 0.37).sin()).collect()
}

/// `a_k` of constraint k (bound or row) as a vector.
fn normal(n: usize, at: &[f64], k: usize) -> Vec<f64> {
    if k < n {
        (0..n).map(|i| if i == k { 1.0 } else { 0.0 }).collect()
    } else {
        at[(k - n) * n..(k - n + 1) * n].to_vec()
    }
}

/// `K = A' H^{-1} A` by columns and `L^{-1}`, `L^{-T}` products against
/// nalgebra's inverse of H (independent code); tolerance: round-off of
/// O(n) sums on O(1) data with cond H ~ 2.
#[test]
fn gram_columns_and_inverse_products() {
    let (n, m) = (7, 5);
    let h = spd(n);
    let at = rows(n, m);
    let mut f = Factor::new(n, m);
    f.factorize(&h).expect("spd");
    f.set_rows(&at);
    let hm = DMatrix::from_column_slice(n, n, &h);
    let hinv = hm.clone().try_inverse().expect("invertible");
    for k in 0..n + m {
        f.ensure_col::<true>(k);
        let ak = nalgebra::DVector::from_vec(normal(n, &at, k));
        let g = &hinv * &ak;
        for c in 0..n + m {
            let ac = nalgebra::DVector::from_vec(normal(n, &at, c));
            let want = ac.dot(&g);
            assert!((f.kcol(k)[c] - want).abs() < 1e-13, "K[{c},{k}]");
        }
    }
    // L^{-T} L^{-1} v = H^{-1} v
    let v: Vec<f64> = (0..n).map(|i| (i as f64 * 1.3).cos()).collect();
    let (mut y, mut x) = (vec![0.0; n], vec![0.0; n]);
    f.linv_mul::<true>(&v, &mut y);
    f.linv_t_mul::<false>(&y, &mut x);
    let want = &hinv * nalgebra::DVector::from_column_slice(&v);
    for i in 0..n {
        assert!((x[i] - want[i]).abs() < 1e-13, "{i}");
    }
}

/// `R'R = N_W' H^{-1} N_W` (the Gram matrix of the working set, formed
/// independently from nalgebra's inverse) after appends and removals at
/// every position, with `R` upper triangular.
#[test]
fn r_is_the_gram_factor_after_appends_and_drops() {
    let (n, m) = (6, 4);
    let h = spd(n);
    let at = rows(n, m);
    let hinv = DMatrix::from_column_slice(n, n, &h)
        .try_inverse()
        .expect("invertible");
    for remove in [0usize, 1, 3] {
        let mut f = Factor::new(n, m);
        f.factorize(&h).expect("spd");
        f.set_rows(&at);
        let mut active: Vec<usize> = Vec::new();
        for &k in &[6usize, 1, 8, 3] {
            f.ensure_col::<false>(k);
            let q = f.q;
            let mut d: Vec<f64> = active.iter().map(|&w| f.kcol(k)[w]).collect();
            d.resize(n, 0.0);
            f.solve_rt_k::<false>(&mut d);
            let d2 = f.kcol(k)[k] - dot(&d[..q], &d[..q]);
            f.append(&d, d2);
            active.push(k);
        }
        f.drop_k::<true>(remove);
        active.remove(remove);
        let q = f.q;
        assert_eq!(q, 3);
        let nw = DMatrix::from_fn(n, q, |i, l| normal(n, &at, active[l])[i]);
        let gram = nw.transpose() * &hinv * &nw;
        for a in 0..q {
            for b in 0..q {
                let rtr: f64 = (0..q).map(|i| f.rij(i, a) * f.rij(i, b)).sum();
                // round-off of a few O(q) updates on O(1) data
                assert!(
                    (rtr - gram[(a, b)]).abs() < 1e-13,
                    "remove {remove} ({a},{b})"
                );
            }
            for i in a + 1..q {
                assert!(f.rij(i, a).abs() < 1e-15);
            }
        }
    }
}

#[test]
fn indefinite_is_rejected() {
    let h = vec![1.0, 2.0, 2.0, 1.0];
    let mut f = Factor::new(2, 0);
    let e = f.factorize(&h).expect_err("indefinite");
    assert_eq!(e.index, 1);
}
