//! Small dense kernels on column-major slices (`x[r + c * ld]`), written for
//! the per-stage blocks of the Riccati recursion (a few to a few tens of
//! rows): no allocation, contiguous inner loops.

/// Calls `$imp` (an `#[inline(always)]` kernel whose first argument is the
/// size that sets its loop lengths) with the size as a constant for sizes
/// 1 to 16, so that the compiler unrolls the short loops of each copy (the
/// blocks of an MPC stage are a few rows; generic loops of 2 to 8 entries
/// spend more instructions on loop control than on arithmetic), and with
/// the size at run time beyond.
macro_rules! by_size {
    ($n:expr, $imp:ident($($a:expr),* $(,)?)) => {
        match $n {
            1 => $imp(1, $($a),*),
            2 => $imp(2, $($a),*),
            3 => $imp(3, $($a),*),
            4 => $imp(4, $($a),*),
            5 => $imp(5, $($a),*),
            6 => $imp(6, $($a),*),
            7 => $imp(7, $($a),*),
            8 => $imp(8, $($a),*),
            9 => $imp(9, $($a),*),
            10 => $imp(10, $($a),*),
            11 => $imp(11, $($a),*),
            12 => $imp(12, $($a),*),
            13 => $imp(13, $($a),*),
            14 => $imp(14, $($a),*),
            15 => $imp(15, $($a),*),
            16 => $imp(16, $($a),*),
            n => $imp(n, $($a),*),
        }
    };
}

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

/// `dst = src` over `dst.len()` entries (short copies unrolled instead of
/// a call to `memcpy`).
#[inline(always)]
pub(crate) fn copy(dst: &mut [f64], src: &[f64]) {
    by_size!(dst.len(), copy_impl(dst, src))
}

#[inline(always)]
fn copy_impl(n: usize, dst: &mut [f64], src: &[f64]) {
    dst[..n].copy_from_slice(&src[..n]);
}

/// `y = beta y + A x`, `A` (rows x cols) column-major.
pub(crate) fn gemv_n(a: &[f64], rows: usize, cols: usize, x: &[f64], beta: f64, y: &mut [f64]) {
    by_size!(rows, gemv_n_impl(a, cols, x, beta, y))
}

#[inline(always)]
fn gemv_n_impl(rows: usize, a: &[f64], cols: usize, x: &[f64], beta: f64, y: &mut [f64]) {
    let y = &mut y[..rows];
    if beta == 0.0 {
        y.fill(0.0);
    } else if beta != 1.0 {
        y.iter_mut().for_each(|v| *v *= beta);
    }
    if rows == 0 {
        return;
    }
    // No test for zero entries of x: a data-dependent branch per column
    // costs more than the few multiplications it saves on these sizes.
    for (col, &xc) in a.chunks_exact(rows).zip(&x[..cols]) {
        axpy(xc, col, y);
    }
}

/// `y -= A x` for the `rows x cols` block of `a` at row `off` (leading
/// dimension `ld`): column by column, `y += (-x_c) A[:, c]`.
pub(crate) fn gemv_n_sub_ld(
    a: &[f64],
    ld: usize,
    off: usize,
    rows: usize,
    cols: usize,
    x: &[f64],
    y: &mut [f64],
) {
    by_size!(rows, gemv_n_sub_ld_impl(a, ld, off, cols, x, y))
}

#[inline(always)]
fn gemv_n_sub_ld_impl(
    rows: usize,
    a: &[f64],
    ld: usize,
    off: usize,
    cols: usize,
    x: &[f64],
    y: &mut [f64],
) {
    let y = &mut y[..rows];
    for (c, &xc) in x[..cols].iter().enumerate() {
        let s = c * ld + off;
        axpy(-xc, &a[s..s + rows], y);
    }
}

/// `y_c = -(v_c + A[:, c]' x)` for the `rows x cols` block of `a` at row
/// `off` (leading dimension `ld`), `x` of `rows` entries.
pub(crate) fn neg_gemv_t_add_ld(
    a: &[f64],
    ld: usize,
    off: usize,
    rows: usize,
    v: &[f64],
    x: &[f64],
    y: &mut [f64],
) {
    by_size!(rows, neg_gemv_t_add_ld_impl(a, ld, off, v, x, y))
}

#[inline(always)]
fn neg_gemv_t_add_ld_impl(
    rows: usize,
    a: &[f64],
    ld: usize,
    off: usize,
    v: &[f64],
    x: &[f64],
    y: &mut [f64],
) {
    let x = &x[..rows];
    for (c, (yc, &vc)) in y.iter_mut().zip(v).enumerate() {
        let s = c * ld + off;
        *yc = -(vc + dot(&a[s..s + rows], x));
    }
}

/// `y = beta y + A' x`, `A` (rows x cols) column-major.
pub(crate) fn gemv_t(a: &[f64], rows: usize, cols: usize, x: &[f64], beta: f64, y: &mut [f64]) {
    by_size!(rows, gemv_t_impl(a, cols, x, beta, y))
}

#[inline(always)]
fn gemv_t_impl(rows: usize, a: &[f64], cols: usize, x: &[f64], beta: f64, y: &mut [f64]) {
    let y = &mut y[..cols];
    if rows == 0 {
        if beta == 0.0 {
            y.fill(0.0);
        } else {
            y.iter_mut().for_each(|v| *v *= beta);
        }
        return;
    }
    let x = &x[..rows];
    for (yc, col) in y.iter_mut().zip(a.chunks_exact(rows)) {
        let d = dot(col, x);
        *yc = if beta == 0.0 { d } else { beta * *yc + d };
    }
}

/// Column `c` of the `n x n` lower block of `fac` at `(off, off)` (leading
/// dimension `ld`), from the diagonal down: `n - c` entries.
#[inline(always)]
fn lcol(fac: &[f64], ld: usize, off: usize, n: usize, c: usize) -> &[f64] {
    let s = off + c + (off + c) * ld;
    &fac[s..s + (n - c)]
}

/// `tt = L' BA` with `L` the lower triangle of the `n x n` block of `fac`
/// starting at `(off, off)` (leading dimension `ld`) and `BA` (n x nw):
/// `tt[c, i] = sum_{r >= c} L[r, c] BA[r, i]` (`tt` is n x nw).
pub(crate) fn lt_times(
    fac: &[f64],
    ld: usize,
    off: usize,
    n: usize,
    ba: &[f64],
    nw: usize,
    tt: &mut [f64],
) {
    by_size!(n, lt_times_impl(fac, ld, off, ba, nw, tt))
}

#[inline(always)]
fn lt_times_impl(
    n: usize,
    fac: &[f64],
    ld: usize,
    off: usize,
    ba: &[f64],
    nw: usize,
    tt: &mut [f64],
) {
    if n == 0 {
        return;
    }
    // Row by row of L' (column c of L): `tt[c, :] = L[c.., c]' BA[c.., :]`,
    // the column of L loaded once for all columns of BA.
    for c in 0..n {
        let l = lcol(fac, ld, off, n, c);
        for (tcol, bcol) in tt[..n * nw]
            .chunks_exact_mut(n)
            .zip(ba[..n * nw].chunks_exact(n))
        {
            tcol[c] = dot(l, &bcol[c..]);
        }
    }
}

/// `M += tt' tt` on the lower triangle (`tt` is n x nw, `M` nw x nw).
pub(crate) fn syrk_lower_add(tt: &[f64], n: usize, nw: usize, m: &mut [f64]) {
    by_size!(n, syrk_lower_add_impl(tt, nw, m))
}

#[inline(always)]
fn syrk_lower_add_impl(n: usize, tt: &[f64], nw: usize, m: &mut [f64]) {
    if n == 0 {
        return;
    }
    let tt = &tt[..n * nw];
    for (j, (mcol, tj)) in m[..nw * nw]
        .chunks_exact_mut(nw)
        .zip(tt.chunks_exact(n))
        .enumerate()
    {
        for (mij, ti) in mcol[j..].iter_mut().zip(tt[j * n..].chunks_exact(n)) {
            *mij += dot(ti, tj);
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
///
/// An input pivot that comes out at or below zero but within the
/// elimination's round-off of its original diagonal (`|d| <= 4 eps n
/// M_jj`: the cancellation of a barrier weight of 1e16 and more lost every
/// digit of it) is set to that round-off bound, the size of the pivot the
/// digits could have held, instead of failing the factorisation of a
/// nearly converged iterate; the step it gives is checked by the residuals
/// like any other. A pivot clearly below zero is [`Chol::NotPositive`].
pub(crate) fn chol_lower(m: &mut [f64], n: usize, nu: usize) -> Chol {
    by_size!(n, chol_lower_impl(m, nu))
}

#[inline(always)]
fn chol_lower_impl(n: usize, m: &mut [f64], nu: usize) -> Chol {
    if n == 0 {
        return Chol::Ok;
    }
    let m = &mut m[..n * n];
    for j in 0..n {
        // Column j (rows j..n) and the columns right of it.
        let (left, right) = m.split_at_mut((j + 1) * n);
        let colj = &mut left[j * n + j..];
        let mut d = colj[0];
        if d.is_nan() || d <= 0.0 {
            if j >= nu {
                colj.fill(0.0);
                continue;
            }
            // The original diagonal: the pivot plus what the columns left
            // of it took away (row j of L).
            let taken: f64 = (0..j).map(|k| left[k * n + j] * left[k * n + j]).sum();
            match round_off_pivot(d, d + taken, n) {
                Some(v) => d = v,
                None => return Chol::NotPositive,
            }
        }
        let colj = &mut left[j * n + j..];
        let p = d.sqrt();
        colj[0] = p;
        let inv = 1.0 / p;
        let below = &mut colj[1..];
        below.iter_mut().for_each(|v| *v *= inv);
        let below = &*below;
        // Trailing update, column by column (lower part only): column
        // c = j + 1 + i gets `M[c.., c] -= L[c, j] L[c.., j]`.
        for (i, col) in right.chunks_exact_mut(n).enumerate() {
            let lcj = below[i];
            for (d, s) in col[j + 1 + i..].iter_mut().zip(&below[i..]) {
                *d -= lcj * s;
            }
        }
    }
    Chol::Ok
}

/// The pivot to use for an input pivot `d <= 0` of an `n x n`
/// factorisation whose original diagonal was `orig` (see [`chol_lower`]):
/// the round-off bound `4 eps n orig` when `d` is within it, else `None`.
#[inline]
pub(crate) fn round_off_pivot(d: f64, orig: f64, n: usize) -> Option<f64> {
    let bound = 4.0 * f64::EPSILON * n as f64 * orig;
    (bound > 0.0 && bound.is_finite() && d >= -bound).then_some(bound)
}

/// Solves `L v = b` in place for the leading `k x k` block of the lower
/// factor `l` (leading dimension `ld`).
pub(crate) fn trsv_lower(l: &[f64], ld: usize, k: usize, v: &mut [f64]) {
    by_size!(k, trsv_lower_impl(l, ld, v))
}

#[inline(always)]
fn trsv_lower_impl(k: usize, l: &[f64], ld: usize, v: &mut [f64]) {
    let v = &mut v[..k];
    for j in 0..k {
        let col = &l[j * ld + j..j * ld + k];
        let vj = v[j] / col[0];
        v[j] = vj;
        for (vr, lr) in v[j + 1..].iter_mut().zip(&col[1..]) {
            *vr -= lr * vj;
        }
    }
}

/// Solves `L' v = b` in place for the leading `k x k` block of `l`.
pub(crate) fn trsv_lower_t(l: &[f64], ld: usize, k: usize, v: &mut [f64]) {
    by_size!(k, trsv_lower_t_impl(l, ld, v))
}

#[inline(always)]
fn trsv_lower_t_impl(k: usize, l: &[f64], ld: usize, v: &mut [f64]) {
    let v = &mut v[..k];
    for j in (0..k).rev() {
        let col = &l[j * ld + j..j * ld + k];
        let s = dot(&col[1..], &v[j + 1..]);
        v[j] = (v[j] - s) / col[0];
    }
}

/// `y = L' x` for the `n x n` lower block of `fac` at `(off, off)`.
pub(crate) fn lt_vec(fac: &[f64], ld: usize, off: usize, n: usize, x: &[f64], y: &mut [f64]) {
    by_size!(n, lt_vec_impl(fac, ld, off, x, y))
}

#[inline(always)]
fn lt_vec_impl(n: usize, fac: &[f64], ld: usize, off: usize, x: &[f64], y: &mut [f64]) {
    let x = &x[..n];
    for (c, yc) in y[..n].iter_mut().enumerate() {
        *yc = dot(lcol(fac, ld, off, n, c), &x[c..]);
    }
}

/// `y += L x` for the `n x n` lower block of `fac` at `(off, off)`.
pub(crate) fn l_vec_add(fac: &[f64], ld: usize, off: usize, n: usize, x: &[f64], y: &mut [f64]) {
    by_size!(n, l_vec_add_impl(fac, ld, off, x, y))
}

#[inline(always)]
fn l_vec_add_impl(n: usize, fac: &[f64], ld: usize, off: usize, x: &[f64], y: &mut [f64]) {
    let y = &mut y[..n];
    for (c, &xc) in x[..n].iter().enumerate() {
        axpy(xc, lcol(fac, ld, off, n, c), &mut y[c..]);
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
