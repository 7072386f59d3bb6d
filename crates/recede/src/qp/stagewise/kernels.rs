//! Small dense kernels on column-major slices (`x[r + c * ld]`), written for
//! the per-stage blocks of the Riccati recursion (a few to a few tens of
//! rows): no allocation, contiguous inner loops.

/// Dot product of two equally long slices.
#[inline]
pub(crate) fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four accumulators: independent chains the compiler can vectorise.
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    if n < 8 {
        return a.iter().zip(b).fold(0.0, |s, (x, y)| s + x * y);
    }
    let mut s = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        s[0] += x[0] * y[0];
        s[1] += x[1] * y[1];
        s[2] += x[2] * y[2];
        s[3] += x[3] * y[3];
    }
    let t = (s[0] + s[1]) + (s[2] + s[3]);
    ra.iter().zip(rb).fold(t, |s, (x, y)| s + x * y)
}

/// `y += alpha * x`.
#[inline]
pub(crate) fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    for (yi, xi) in y.iter_mut().zip(x) {
        *yi += alpha * xi;
    }
}

/// `y = beta y + A x`, `A` (rows x cols) column-major.
#[inline]
pub(crate) fn gemv_n(a: &[f64], rows: usize, cols: usize, x: &[f64], beta: f64, y: &mut [f64]) {
    let y = &mut y[..rows];
    if beta == 0.0 {
        y.fill(0.0);
    } else if beta != 1.0 {
        y.iter_mut().for_each(|v| *v *= beta);
    }
    for (c, &xc) in x.iter().enumerate().take(cols) {
        if xc != 0.0 {
            axpy(xc, &a[c * rows..(c + 1) * rows], y);
        }
    }
}

/// `y = beta y + A' x`, `A` (rows x cols) column-major.
#[inline]
pub(crate) fn gemv_t(a: &[f64], rows: usize, cols: usize, x: &[f64], beta: f64, y: &mut [f64]) {
    for c in 0..cols {
        let d = dot(&a[c * rows..(c + 1) * rows], &x[..rows]);
        y[c] = if beta == 0.0 { d } else { beta * y[c] + d };
    }
}

/// `tt = L' BA` with `L` the lower triangle of the `n x n` block of `fac`
/// starting at `(off, off)` (leading dimension `ld`) and `BA` (n x nw):
/// `tt[c, i] = sum_{r >= c} L[r, c] BA[r, i]` (`tt` is n x nw).
#[inline]
pub(crate) fn lt_times(
    fac: &[f64],
    ld: usize,
    off: usize,
    n: usize,
    ba: &[f64],
    nw: usize,
    tt: &mut [f64],
) {
    for i in 0..nw {
        let bcol = &ba[i * n..(i + 1) * n];
        for c in 0..n {
            let lcol = &fac[off + c + (off + c) * ld..off + n + (off + c) * ld];
            tt[c + i * n] = dot(lcol, &bcol[c..]);
        }
    }
}

/// `M += tt' tt` on the lower triangle (`tt` is n x nw, `M` nw x nw).
#[inline]
pub(crate) fn syrk_lower_add(tt: &[f64], n: usize, nw: usize, m: &mut [f64]) {
    for j in 0..nw {
        let tj = &tt[j * n..(j + 1) * n];
        for i in j..nw {
            m[i + j * nw] += dot(&tt[i * n..(i + 1) * n], tj);
        }
    }
}

/// Outcome of [`chol_lower`].
pub(crate) enum Chol {
    Ok,
    /// A non-positive pivot among the first `nu` (input) columns.
    NotPositive,
}

/// In-place Cholesky factorisation of the lower triangle of `m` (n x n).
/// The first `nu` pivots must be positive; a later pivot that is not (a
/// direction of the cost-to-go with no curvature, e.g. an unweighted
/// integrator, or round-off below zero) gives a zero column, so that `L L'`
/// is the positive semi-definite matrix (as HPIPM's factorisation does). The
/// pivots are tested against zero, not against the diagonal: near the end of
/// an interior-point solve a barrier weight of 1e15 on a combination of
/// inputs leaves a pivot of the size of `R` after elimination, which is
/// correct and must be kept.
pub(crate) fn chol_lower(m: &mut [f64], n: usize, nu: usize) -> Chol {
    for j in 0..n {
        let d = m[j + j * n];
        if d.is_nan() || d <= 0.0 {
            if j < nu {
                return Chol::NotPositive;
            }
            for r in j..n {
                m[r + j * n] = 0.0;
            }
            continue;
        }
        let p = d.sqrt();
        m[j + j * n] = p;
        let inv = 1.0 / p;
        for r in j + 1..n {
            m[r + j * n] *= inv;
        }
        // Trailing update, column by column (lower part only).
        for c in j + 1..n {
            let lcj = m[c + j * n];
            if lcj == 0.0 {
                continue;
            }
            let (head, tail) = m.split_at_mut(c * n);
            let src = &head[j * n + c..j * n + n];
            let dst = &mut tail[c..n];
            axpy(-lcj, src, dst);
        }
    }
    Chol::Ok
}

/// Solves `L v = b` in place for the leading `k x k` block of the lower
/// factor `l` (leading dimension `ld`).
#[inline]
pub(crate) fn trsv_lower(l: &[f64], ld: usize, k: usize, v: &mut [f64]) {
    for j in 0..k {
        let vj = v[j] / l[j + j * ld];
        v[j] = vj;
        for r in j + 1..k {
            v[r] -= l[r + j * ld] * vj;
        }
    }
}

/// Solves `L' v = b` in place for the leading `k x k` block of `l`.
#[inline]
pub(crate) fn trsv_lower_t(l: &[f64], ld: usize, k: usize, v: &mut [f64]) {
    for j in (0..k).rev() {
        let s = dot(&l[j + 1 + j * ld..k + j * ld], &v[j + 1..k]);
        v[j] = (v[j] - s) / l[j + j * ld];
    }
}

/// `y = L' x` for the `n x n` lower block of `fac` at `(off, off)`.
#[inline]
pub(crate) fn lt_vec(fac: &[f64], ld: usize, off: usize, n: usize, x: &[f64], y: &mut [f64]) {
    for c in 0..n {
        let col = &fac[off + c + (off + c) * ld..off + n + (off + c) * ld];
        y[c] = dot(col, &x[c..n]);
    }
}

/// `y += L x` for the `n x n` lower block of `fac` at `(off, off)`.
#[inline]
pub(crate) fn l_vec_add(fac: &[f64], ld: usize, off: usize, n: usize, x: &[f64], y: &mut [f64]) {
    for c in 0..n {
        let xc = x[c];
        if xc != 0.0 {
            let col = &fac[off + c + (off + c) * ld..off + n + (off + c) * ld];
            axpy(xc, col, &mut y[c..n]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::DMatrix;

    #[test]
    fn cholesky_and_solves_match_nalgebra() {
        let a = DMatrix::from_fn(5, 5, |i, j| {
            ((i * 7 + j * 3) % 5) as f64 - 2.0 + 0.1 * j as f64
        });
        let m = &a * a.transpose() + DMatrix::identity(5, 5);
        let mut f = m.as_slice().to_vec();
        assert!(matches!(chol_lower(&mut f, 5, 5), Chol::Ok));
        let l = DMatrix::from_fn(5, 5, |i, j| if i >= j { f[i + j * 5] } else { 0.0 });
        assert!((&l * l.transpose() - &m).amax() < 1e-12);
        let b = [1.0, -2.0, 0.5, 3.0, 0.0];
        let mut v = b.to_vec();
        trsv_lower(&f, 5, 5, &mut v);
        trsv_lower_t(&f, 5, 5, &mut v);
        let x = m
            .clone()
            .cholesky()
            .map(|c| c.solve(&nalgebra::DVector::from_column_slice(&b)));
        let x = x.unwrap_or_else(|| unreachable!("SPD by construction"));
        for i in 0..5 {
            assert!((x[i] - v[i]).abs() < 1e-12);
        }
    }

    #[test]
    fn semidefinite_tail_gives_a_zero_column() {
        // [[2, 0], [0, 0]]: input pivot 2, state pivot 0.
        let mut f = vec![2.0, 0.0, 0.0, 0.0];
        assert!(matches!(chol_lower(&mut f, 2, 1), Chol::Ok));
        assert_eq!(f[3], 0.0);
        let mut g = vec![0.0, 0.0, 0.0, 1.0];
        assert!(matches!(chol_lower(&mut g, 2, 1), Chol::NotPositive));
    }
}
