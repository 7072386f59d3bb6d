//! Vector kernels of the dense dual active-set solver.
//!
//! Every kernel is generic over `F`: `true` uses fused multiply-adds
//! (`f64::mul_add`, one rounding), `false` a separate multiply and add. The
//! solver compiles its whole iteration twice through [`pulp::Arch::dispatch`]:
//! once for the baseline target with `F = false`, once with AVX2 + FMA (x86-64
//! v3; NEON on aarch64) and `F = true`, selected at run time from the CPU's
//! features (see `iterate.rs`). The kernels are `#[inline(always)]` so that
//! they are compiled inside the dispatched function with its target features;
//! a kernel that was not inlined would run with the baseline instruction set
//! (and with `F = true` call the software `fma`).
//!
//! Loops run over fixed-size chunks (8 or 4 lanes, independent accumulators)
//! which the compiler turns into vector instructions; Rust has no fast-math,
//! so a single accumulator would be one sequential chain.

/// `a b + c`, fused when `F`.
#[inline(always)]
pub(super) fn madd<const F: bool>(a: f64, b: f64, c: f64) -> f64 {
    if F {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// Sum of the 8 lanes of an accumulator, pairwise.
#[inline(always)]
fn hsum8(s: &[f64; 8]) -> f64 {
    ((s[0] + s[4]) + (s[2] + s[6])) + ((s[1] + s[5]) + (s[3] + s[7]))
}

/// `a . b` over the common length.
#[inline(always)]
pub(super) fn dot<const F: bool>(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut s = [0.0f64; 8];
    let ca = a.chunks_exact(8);
    let cb = b.chunks_exact(8);
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            s[k] = madd::<F>(x[k], y[k], s[k]);
        }
    }
    let mut t = hsum8(&s);
    for (x, y) in ra.iter().zip(rb) {
        t = madd::<F>(*x, *y, t);
    }
    t
}

/// The four dot products `c_j . v` (each `c_j` at least as long as `v`).
#[inline(always)]
pub(super) fn dot4<const F: bool>(c: [&[f64]; 4], v: &[f64]) -> [f64; 4] {
    let n = v.len();
    let (c0, c1, c2, c3) = (&c[0][..n], &c[1][..n], &c[2][..n], &c[3][..n]);
    let mut s = [[0.0f64; 8]; 4];
    let it = v
        .chunks_exact(8)
        .zip(c0.chunks_exact(8))
        .zip(c1.chunks_exact(8))
        .zip(c2.chunks_exact(8))
        .zip(c3.chunks_exact(8));
    for ((((x, a0), a1), a2), a3) in it {
        for k in 0..8 {
            s[0][k] = madd::<F>(a0[k], x[k], s[0][k]);
            s[1][k] = madd::<F>(a1[k], x[k], s[1][k]);
            s[2][k] = madd::<F>(a2[k], x[k], s[2][k]);
            s[3][k] = madd::<F>(a3[k], x[k], s[3][k]);
        }
    }
    let mut out = [hsum8(&s[0]), hsum8(&s[1]), hsum8(&s[2]), hsum8(&s[3])];
    for i in n - n % 8..n {
        out[0] = madd::<F>(c0[i], v[i], out[0]);
        out[1] = madd::<F>(c1[i], v[i], out[1]);
        out[2] = madd::<F>(c2[i], v[i], out[2]);
        out[3] = madd::<F>(c3[i], v[i], out[3]);
    }
    out
}

/// `out[j] = scale * (column j of m) . v` for the `out.len()` columns of the
/// column-major `m` with leading dimension `ld` (`v.len() <= ld`).
#[inline(always)]
pub(super) fn gemv_t<const F: bool>(m: &[f64], ld: usize, v: &[f64], scale: f64, out: &mut [f64]) {
    let k = out.len();
    let col = |j: usize| &m[j * ld..j * ld + v.len()];
    let mut j = 0;
    while j + 4 <= k {
        let r = dot4::<F>([col(j), col(j + 1), col(j + 2), col(j + 3)], v);
        out[j] = scale * r[0];
        out[j + 1] = scale * r[1];
        out[j + 2] = scale * r[2];
        out[j + 3] = scale * r[3];
        j += 4;
    }
    while j < k {
        out[j] = scale * dot::<F>(col(j), v);
        j += 1;
    }
}

/// `y += alpha x`.
#[inline(always)]
pub(super) fn axpy<const F: bool>(alpha: f64, x: &[f64], y: &mut [f64]) {
    let n = x.len().min(y.len());
    let (x, y) = (&x[..n], &mut y[..n]);
    let mut cy = y.chunks_exact_mut(8);
    let cx = x.chunks_exact(8);
    let rx = cx.remainder();
    for (a, b) in cx.zip(&mut cy) {
        for k in 0..8 {
            b[k] = madd::<F>(alpha, a[k], b[k]);
        }
    }
    for (b, a) in cy.into_remainder().iter_mut().zip(rx) {
        *b = madd::<F>(alpha, *a, *b);
    }
}

/// `y += sum_j coef[j] (column j of m)` over the `coef.len()` columns of the
/// column-major `m` with leading dimension `ld` (`y.len() <= ld`).
#[inline(always)]
pub(super) fn gemv_n<const F: bool>(m: &[f64], ld: usize, coef: &[f64], y: &mut [f64]) {
    let n = y.len();
    let k = coef.len();
    let col = |j: usize| &m[j * ld..j * ld + n];
    let mut j = 0;
    while j + 4 <= k {
        let (a0, a1, a2, a3) = (col(j), col(j + 1), col(j + 2), col(j + 3));
        let (b0, b1, b2, b3) = (coef[j], coef[j + 1], coef[j + 2], coef[j + 3]);
        for i in 0..n {
            let t = madd::<F>(b0, a0[i], y[i]);
            let t = madd::<F>(b1, a1[i], t);
            let t = madd::<F>(b2, a2[i], t);
            y[i] = madd::<F>(b3, a3[i], t);
        }
        j += 4;
    }
    while j < k {
        axpy::<F>(coef[j], col(j), y);
        j += 1;
    }
}

/// `y += sum_j coef[j] x_j` for four vectors `x_j` (each at least as long as `y`).
#[inline(always)]
pub(super) fn axpy4<const F: bool>(coef: [f64; 4], x: [&[f64]; 4], y: &mut [f64]) {
    let n = y.len();
    let (a0, a1, a2, a3) = (&x[0][..n], &x[1][..n], &x[2][..n], &x[3][..n]);
    let [b0, b1, b2, b3] = coef;
    for i in 0..n {
        let t = madd::<F>(b0, a0[i], y[i]);
        let t = madd::<F>(b1, a1[i], t);
        let t = madd::<F>(b2, a2[i], t);
        y[i] = madd::<F>(b3, a3[i], t);
    }
}

/// Applies the chain of rotations `(c_i, s_i)`, `i = 0..cs.len()/2`, to the
/// consecutive columns `first + i, first + i + 1` of the column-major `m`
/// (n rows), in order: column `first + i <- c x + s y`, column
/// `first + i + 1 <- c y - s x`. One pass over the rows carries the running
/// column in registers instead of loading and storing each pair.
#[inline(always)]
pub(super) fn rotate_chain<const F: bool>(m: &mut [f64], n: usize, first: usize, cs: &[f64]) {
    let steps = cs.len() / 2;
    if steps == 0 {
        return;
    }
    let block = &mut m[first * n..(first + steps + 1) * n];
    let mut r0 = 0;
    while r0 + 4 <= n {
        let mut a = [0.0f64; 4];
        a.copy_from_slice(&block[r0..r0 + 4]);
        for i in 0..steps {
            let (c, s) = (cs[2 * i], cs[2 * i + 1]);
            let o = (i + 1) * n + r0;
            let mut b = [0.0f64; 4];
            b.copy_from_slice(&block[o..o + 4]);
            let mut out = [0.0f64; 4];
            for k in 0..4 {
                out[k] = madd::<F>(c, a[k], s * b[k]);
                a[k] = madd::<F>(c, b[k], -(s * a[k]));
            }
            block[i * n + r0..i * n + r0 + 4].copy_from_slice(&out);
        }
        block[steps * n + r0..steps * n + r0 + 4].copy_from_slice(&a);
        r0 += 4;
    }
    for r in r0..n {
        let mut a = block[r];
        for i in 0..steps {
            let (c, s) = (cs[2 * i], cs[2 * i + 1]);
            let b = block[(i + 1) * n + r];
            block[i * n + r] = madd::<F>(c, a, s * b);
            a = madd::<F>(c, b, -(s * a));
        }
        block[steps * n + r] = a;
    }
}

/// `(c, s, h)` with `c a + s b = h = sqrt(a^2 + b^2)`, `-s a + c b = 0`.
/// The sum of squares is used directly (no `hypot`) unless it is not a
/// normal number (overflow, underflow or zero), where `hypot` rescales.
#[inline(always)]
pub(super) fn givens(a: f64, b: f64) -> (f64, f64, f64) {
    let h2 = a * a + b * b;
    let h = if h2.is_normal() {
        h2.sqrt()
    } else {
        a.hypot(b)
    };
    let inv = 1.0 / h;
    (a * inv, b * inv, h)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn data(n: usize, seed: f64) -> Vec<f64> {
        (0..n)
            .map(|i| ((i as f64 + 1.0) * seed).sin() + 0.1 * i as f64)
            .collect()
    }

    fn naive_dot(a: &[f64], b: &[f64]) -> f64 {
        a.iter().zip(b).map(|(x, y)| x * y).sum()
    }

    /// Every length (tails of 0..7 after the 8-lane chunks), both variants,
    /// against the plain sum; tolerance: a few ulps of the sum of |terms|.
    #[test]
    fn kernels_match_naive_loops() {
        for n in 0..27 {
            let (a, b) = (data(n, 0.7), data(n, 1.3));
            let tol = 1e-14 * (1.0 + naive_dot(&a, &a) + naive_dot(&b, &b));
            for (d, e) in [(dot::<false>(&a, &b), 0), (dot::<true>(&a, &b), 1)] {
                assert!((d - naive_dot(&a, &b)).abs() < tol, "n {n} variant {e}");
            }
            let cols: Vec<Vec<f64>> = (0..6).map(|j| data(n, 0.3 + j as f64)).collect();
            let m: Vec<f64> = cols.concat();
            let out = dot4::<true>([&cols[0], &cols[1], &cols[2], &cols[3]], &b);
            for j in 0..4 {
                assert!((out[j] - naive_dot(&cols[j], &b)).abs() < 4.0 * tol);
            }
            let coef = data(6, 2.1);
            let mut y = a.clone();
            gemv_n::<false>(&m, n, &coef, &mut y);
            for i in 0..n {
                let want = a[i] + (0..6).map(|j| coef[j] * cols[j][i]).sum::<f64>();
                assert!((y[i] - want).abs() < 1e-13 * (1.0 + want.abs()) * 10.0);
            }
        }
    }

    /// The fused chain equals the rotations applied one pair at a time.
    #[test]
    fn rotation_chain_equals_pairwise_rotations() {
        for n in [1usize, 4, 7, 9] {
            let cols = 5;
            let m0: Vec<f64> = (0..cols).flat_map(|j| data(n, 0.4 + j as f64)).collect();
            let mut cs = Vec::new();
            for i in 0..3 {
                let (c, s, _) = givens(1.0 + i as f64, 0.5 - i as f64);
                cs.extend([c, s]);
            }
            let mut fused = m0.clone();
            rotate_chain::<true>(&mut fused, n, 1, &cs);
            let mut pair = m0.clone();
            for i in 0..3 {
                let (c, s) = (cs[2 * i], cs[2 * i + 1]);
                for r in 0..n {
                    let (x, y) = (pair[(1 + i) * n + r], pair[(2 + i) * n + r]);
                    pair[(1 + i) * n + r] = c * x + s * y;
                    pair[(2 + i) * n + r] = c * y - s * x;
                }
            }
            for (f, p) in fused.iter().zip(&pair) {
                assert!((f - p).abs() < 1e-14 * 10.0, "n {n}");
            }
        }
    }

    /// `axpy4` equals four `axpy`s; `givens` zeroes the second entry, also
    /// where the sum of squares would overflow.
    #[test]
    fn axpy4_and_givens() {
        for n in [0usize, 1, 4, 7, 9] {
            let xs: Vec<Vec<f64>> = (0..4).map(|j| data(n, 0.4 + j as f64)).collect();
            let coef = [0.5, -1.5, 2.0, 0.25];
            let mut y = data(n, 2.7);
            let mut want = y.clone();
            axpy4::<true>(coef, [&xs[0], &xs[1], &xs[2], &xs[3]], &mut y);
            for j in 0..4 {
                axpy::<false>(coef[j], &xs[j], &mut want);
            }
            for (a, b) in y.iter().zip(&want) {
                // different rounding of four products of O(1) terms
                assert!((a - b).abs() < 1e-14 * 10.0, "n {n}");
            }
        }
        let (c, s, h) = givens(3e200, 4e200);
        assert!((h - 5e200).abs() < 1e186 && (c - 0.6).abs() < 1e-15 && (s - 0.8).abs() < 1e-15);
        let (c, s, h) = givens(3.0, 4.0);
        assert!((h - 5.0).abs() < 1e-15 && (c * 3.0 + s * 4.0 - 5.0).abs() < 1e-15);
    }
}
