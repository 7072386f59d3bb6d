//! The stage operations of the Riccati recursion for the common stage
//! shapes, with every size a compile-time constant (issue 15).
//!
//! The generic kernels (`super::kernels`) fix one loop length at a time and
//! spent about 11 000 instructions per stage and iteration at
//! `nu = 2, nx = 6` (callgrind, helicopter Q3, l = 640), most of it loop
//! control, bounds checks and short sequential folds. Here a middle stage
//! (`nx_{k+1} = nx_k`) of a listed shape `(NU, NX)` works on arrays
//! `[[f64; R]; C]` (column-major, `C` columns of `R` entries): the compiler
//! unrolls every loop, drops every bounds check and, in the passes compiled
//! for AVX2 + FMA (`F = true`, see [`super::dispatch`]), vectorises the
//! column operations and fuses each multiply-add.
//!
//! Same operations as the generic stage functions of `newton.rs`, in
//! slightly different summation orders (results agree to round-off, not bit
//! for bit). Every function returns `None` when a buffer does not have the
//! shape's size, and the caller then runs the generic code: by construction
//! of `Work` that does not happen, and no shape is assumed without a check.
//!
//! The flat buffers are viewed as arrays of columns with `bytemuck` (a
//! checked cast: `[f64; R]` has the alignment of `f64`).
//!
//! No crate does this: `nalgebra`'s fixed-size matrices would need the
//! sizes in the types of `Work` (which holds any shape), and `faer` targets
//! larger blocks, with a dispatch overhead per call that exceeds the work of
//! an 8 x 8 block.

use super::*;

/// `a b + c`, fused when `F` (the target has hardware FMA).
#[inline(always)]
fn madd<const F: bool>(a: f64, b: f64, c: f64) -> f64 {
    if F {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

#[inline(always)]
fn arr<const N: usize>(v: &[f64]) -> Option<&[f64; N]> {
    v.try_into().ok()
}

#[inline(always)]
fn arr_mut<const N: usize>(v: &mut [f64]) -> Option<&mut [f64; N]> {
    v.try_into().ok()
}

/// `v` as the `R x C` column-major matrix it holds (`None` unless it has
/// exactly `R C` entries; so for [`arr`]).
#[inline(always)]
fn mat<const R: usize, const C: usize>(v: &[f64]) -> Option<&[[f64; R]; C]> {
    bytemuck::try_cast_slice::<f64, [f64; R]>(v)
        .ok()?
        .try_into()
        .ok()
}

#[inline(always)]
fn mat_mut<const R: usize, const C: usize>(v: &mut [f64]) -> Option<&mut [[f64; R]; C]> {
    bytemuck::try_cast_slice_mut::<f64, [f64; R]>(v)
        .ok()?
        .try_into()
        .ok()
}

/// `y += A x`, column by column (vectorises over the rows).
#[inline(always)]
fn gemv_n<const R: usize, const C: usize, const F: bool>(
    a: &[[f64; R]; C],
    x: &[f64; C],
    y: &mut [f64; R],
) {
    for c in 0..C {
        let xc = x[c];
        for r in 0..R {
            y[r] = madd::<F>(a[c][r], xc, y[r]);
        }
    }
}

/// In-place Cholesky factorisation of the lower triangle, with the pivot
/// rules of `kernels::chol_lower` (a non-positive pivot among the first `nu`
/// is an error unless within round-off, a later one gives a zero column). The strict upper triangle
/// is scratch: whole columns are scaled and updated (inner loops of constant
/// length, which the compiler unrolls and vectorises), and the lower
/// triangle only ever reads the lower triangle.
#[inline(always)]
fn chol<const N: usize, const F: bool>(m: &mut [[f64; N]; N], nu: usize) -> Chol {
    for j in 0..N {
        let mut d = m[j][j];
        if d.is_nan() || d <= 0.0 {
            if j >= nu {
                m[j] = [0.0; N];
                continue;
            }
            // Row j of L is m[k][j], k < j (see kernels::chol_lower).
            let taken: f64 = (0..j).map(|k| m[k][j] * m[k][j]).sum();
            match kernels::round_off_pivot(d, d + taken, N) {
                Some(v) => d = v,
                None => return Chol::NotPositive,
            }
        }
        let p = d.sqrt();
        let inv = 1.0 / p;
        for v in m[j].iter_mut() {
            *v *= inv;
        }
        m[j][j] = p;
        let colj = m[j];
        for c in j + 1..N {
            let l = colj[c];
            for r in 0..N {
                m[c][r] = madd::<F>(-l, colj[r], m[c][r]);
            }
        }
    }
    Chol::Ok
}

/// `v[..NU] = L_uu^{-1} v[..NU]` with `L_uu` the leading block of `l`.
#[inline(always)]
fn trsv_lower<const NU: usize, const NW: usize, const F: bool>(
    l: &[[f64; NW]; NW],
    v: &mut [f64; NW],
) {
    for j in 0..NU {
        let vj = v[j] / l[j][j];
        v[j] = vj;
        for r in j + 1..NU {
            v[r] = madd::<F>(-l[j][r], vj, v[r]);
        }
    }
}

/// `v[..NU] = L_uu^{-T} v[..NU]`.
#[inline(always)]
fn trsv_lower_t<const NU: usize, const NW: usize, const F: bool>(
    l: &[[f64; NW]; NW],
    v: &mut [f64; NW],
) {
    for j in (0..NU).rev() {
        let mut s = 0.0;
        for r in j + 1..NU {
            s = madd::<F>(l[j][r], v[r], s);
        }
        v[j] = (v[j] - s) / l[j][j];
    }
}

/// `BA'` (`NX` columns of `NW`) from `BA` (`NW` columns of `NX`).
#[inline(always)]
pub(super) fn transpose<const NU: usize, const NX: usize, const NW: usize, const F: bool>(
    st: &OcpStage,
    wk: &mut Work,
) -> Option<()> {
    let ba = mat::<NX, NW>(&st.ba)?;
    let bat = mat_mut::<NW, NX>(&mut wk.bat)?;
    for (i, col) in ba.iter().enumerate() {
        for (r, v) in col.iter().enumerate() {
            bat[r][i] = *v;
        }
    }
    Some(())
}

/// The factorisation of a middle stage (see `newton::factor_stage`), the
/// barrier weights already in `wk.rows[..].z` and `BA'` in `wk.bat`:
/// `fac = chol(H + G' Z G + (L' BA)' (L' BA))` with `L` the state block of
/// the next stage's `fac`; writes this stage's `pxx = L_k L_k'`. `Some(false)` for
/// a non-positive input pivot. The strict upper triangle of `fac` is
/// scratch (see [`chol`]).
#[inline(always)]
pub(super) fn factor<const NU: usize, const NX: usize, const NW: usize, const F: bool>(
    st: &OcpStage,
    wk: &mut Work,
    next: &Work,
) -> Option<bool> {
    let hess = mat::<NW, NW>(&st.hess)?;
    let bat = mat::<NW, NX>(&wk.bat)?;
    // The next stage's factor, its state block `L` at (NU, NU): a next
    // stage with another number of inputs takes the generic code.
    let nfac = mat::<NW, NW>(&next.fac)?;
    if st.gt.len() < st.ng * NW || wk.rows.len() < st.ng || wk.grow.len() < st.ng {
        return None;
    }
    let fac = mat_mut::<NW, NW>(&mut wk.fac)?;
    *fac = *hess;
    for (i, (row, gr)) in wk.rows[..st.ng].iter().zip(&wk.grow).enumerate() {
        let z = row.z;
        if z == 0.0 {
            continue;
        }
        if gr.idx < NW {
            fac[gr.idx][gr.idx] = madd::<F>(z * gr.val, gr.val, fac[gr.idx][gr.idx]);
            continue;
        }
        let g = arr::<NW>(st.gt.get(i * NW..(i + 1) * NW)?)?;
        for b in 0..NW {
            let zb = z * g[b];
            for r in 0..NW {
                fac[b][r] = madd::<F>(zb, g[r], fac[b][r]);
            }
        }
    }
    // The rows of L' BA as columns: ttt[c] = sum_r L[r, c] BA[r, :]'.
    let mut ttt = [[0.0f64; NW]; NX];
    for (c, t) in ttt.iter_mut().enumerate() {
        for r in c..NX {
            let l = nfac[NU + c][NU + r];
            for i in 0..NW {
                t[i] = madd::<F>(l, bat[r][i], t[i]);
            }
        }
    }
    // fac += (L' BA)' (L' BA), whole columns.
    for j in 0..NW {
        for t in &ttt {
            let s = t[j];
            for r in 0..NW {
                fac[j][r] = madd::<F>(t[r], s, fac[j][r]);
            }
        }
    }
    if let Chol::NotPositive = chol::<NW, F>(fac, NU) {
        return Some(false);
    }
    // P_k = L L' from the state block L of this factor (its strict upper
    // triangle is scratch, so L is masked).
    let mut l = [[0.0f64; NX]; NX];
    for (c, lc) in l.iter_mut().enumerate() {
        for (r, v) in lc.iter_mut().enumerate() {
            if r >= c {
                *v = fac[NU + c][NU + r];
            }
        }
    }
    let pxx = mat_mut::<NX, NX>(&mut wk.pxx)?;
    *pxx = [[0.0; NX]; NX];
    for (j, pj) in pxx.iter_mut().enumerate() {
        for lc in &l[..=j] {
            let s = lc[j];
            for r in 0..NX {
                pj[r] = madd::<F>(lc[r], s, pj[r]);
            }
        }
    }
    Some(true)
}

/// The backward solve step of a middle stage (see
/// `newton::backward_stage`), the linear terms `ell` already formed:
/// `v_u = Luu^{-1} m_u`, `p_k = m_x - Lxu v_u`, `m = ell + BA' pin`,
/// `pin = P_{k+1} rdyn + p_{k+1}`.
#[inline(always)]
pub(super) fn backward<const NU: usize, const NX: usize, const NW: usize, const F: bool>(
    _st: &OcpStage,
    wk: &mut Work,
    next: &Work,
) -> Option<()> {
    let bat = mat::<NW, NX>(&wk.bat)?;
    let pn = mat::<NX, NX>(&next.pxx)?;
    let fac = mat::<NW, NW>(&wk.fac)?;
    let rdyn = arr::<NX>(&wk.rdyn)?;
    let mut pin = *arr::<NX>(&next.p)?;
    gemv_n::<NX, NX, F>(pn, rdyn, &mut pin);
    let mut m = *arr::<NW>(&wk.ell)?;
    gemv_n::<NW, NX, F>(bat, &pin, &mut m);
    trsv_lower::<NU, NW, F>(fac, &mut m);
    let mut p = [0.0f64; NX];
    p.copy_from_slice(&m[NU..]);
    for c in 0..NU {
        let v = m[c];
        for r in 0..NX {
            p[r] = madd::<F>(-fac[c][NU + r], v, p[r]);
        }
    }
    *arr_mut::<NX>(&mut wk.pin)? = pin;
    *arr_mut::<NX>(&mut wk.p)? = p;
    arr_mut::<NU>(&mut wk.vu)?.copy_from_slice(&m[..NU]);
    *arr_mut::<NW>(&mut wk.dw)? = m;
    Some(())
}

/// The forward step of a middle stage (see `RiccatiIpm::forward`): `u =
/// -Luu'^{-1} (Lxu' x + v_u)`, `x_{k+1} = BA w + rdyn` into the next
/// stage's `dw` (after its `next_nu` inputs), `pin = P_{k+1} x_{k+1} +
/// p_{k+1}`.
#[inline(always)]
pub(super) fn forward<const NU: usize, const NX: usize, const NW: usize, const F: bool>(
    st: &OcpStage,
    wk: &mut Work,
    next: &mut Work,
    next_nu: usize,
) -> Option<()> {
    let ba = mat::<NX, NW>(&st.ba)?;
    let fac = mat::<NW, NW>(&wk.fac)?;
    let vu = arr::<NU>(&wk.vu)?;
    let mut dw = *arr::<NW>(&wk.dw)?;
    for c in 0..NU {
        let mut s = vu[c];
        for r in 0..NX {
            s = madd::<F>(fac[c][NU + r], dw[NU + r], s);
        }
        dw[c] = -s;
    }
    trsv_lower_t::<NU, NW, F>(fac, &mut dw);
    let mut x1 = *arr::<NX>(&wk.rdyn)?;
    gemv_n::<NX, NW, F>(ba, &dw, &mut x1);
    let mut pin = *arr::<NX>(&next.p)?;
    gemv_n::<NX, NX, F>(mat::<NX, NX>(&next.pxx)?, &x1, &mut pin);
    *arr_mut::<NX>(next.dw.get_mut(next_nu..)?)? = x1;
    *arr_mut::<NX>(&mut wk.pin)? = pin;
    *arr_mut::<NW>(&mut wk.dw)? = dw;
    Some(())
}

/// `r0 = lin + H w`; returns `w'(H w + h) + w'h` (twice the stage's
/// objective) and the largest `|r0|, |lin|`.
#[inline(always)]
pub(super) fn cost_residual<const NU: usize, const NX: usize, const NW: usize, const F: bool>(
    st: &OcpStage,
    wk: &mut Work,
) -> Option<(f64, f64)> {
    let hess = mat::<NW, NW>(&st.hess)?;
    let lin = arr::<NW>(&st.lin)?;
    let w = arr::<NW>(&wk.w)?;
    let mut r0 = *lin;
    gemv_n::<NW, NW, F>(hess, w, &mut r0);
    let (mut obj, mut scale) = (0.0f64, 0.0f64);
    for j in 0..NW {
        obj = madd::<F>(w[j], r0[j] + lin[j], obj);
        scale = scale.max(r0[j].abs()).max(lin[j].abs());
    }
    *arr_mut::<NW>(&mut wk.r0)? = r0;
    Some((obj, scale))
}

/// The dynamics part of a middle stage's residuals: `rdyn = BA w + b` and
/// the stationarity `r0 + BA' pi - [0; pi_prev]` (`prev` the previous
/// stage's `pi`, empty at stage 0); returns its largest entry and the
/// largest term (dual scale).
#[inline(always)]
pub(super) fn dynamics_residual<
    const NU: usize,
    const NX: usize,
    const NW: usize,
    const F: bool,
>(
    st: &OcpStage,
    wk: &mut Work,
    prev: &[f64],
) -> Option<(f64, f64)> {
    let ba = mat::<NX, NW>(&st.ba)?;
    let bat = mat::<NW, NX>(&wk.bat)?;
    let pi = arr::<NX>(&wk.pi)?;
    let w = arr::<NW>(&wk.w)?;
    let r0 = arr::<NW>(&wk.r0)?;
    let mut bt = [0.0f64; NW];
    gemv_n::<NW, NX, F>(bat, pi, &mut bt);
    let (mut m, mut scale) = (0.0f64, 0.0f64);
    for j in 0..NW {
        scale = scale.max(bt[j].abs());
        let mut v = r0[j] + bt[j];
        if j >= NU {
            if let Some(&t) = prev.get(j - NU) {
                scale = scale.max(t.abs());
                v -= t;
            }
        }
        m = m.max(v.abs());
    }
    let mut rdyn = *arr::<NX>(&st.b)?;
    gemv_n::<NX, NW, F>(ba, w, &mut rdyn);
    *arr_mut::<NX>(&mut wk.rdyn)? = rdyn;
    Some((m, scale))
}

#[cfg(test)]
mod tests {
    //! Each fixed-shape operation against the generic stage function of
    //! `newton.rs` (the kernels of `super::kernels`, themselves checked
    //! against nalgebra) on random data: the same results to round-off.
    use super::super::newton::{backward_stage, factor_stage, forward_stage, stage_weights};
    use super::*;

    /// A deterministic pseudo-random number in [-1, 1).
    fn rnd(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    }

    /// A stage `(nu, nx -> nx)` with an SPD Hessian, random dynamics, one
    /// single-nonzero row and one dense row, and its workspace with random
    /// duals and vectors.
    fn stage(nu: usize, nx: usize, seed: &mut u64) -> (OcpStage, Work) {
        let nw = nu + nx;
        let mut st = OcpStage::zeros(nu, nx, nx, 2);
        let a: Vec<f64> = (0..nw * nw).map(|_| rnd(seed)).collect();
        for i in 0..nw {
            for j in 0..nw {
                let mut v: f64 = (0..nw).map(|k| a[i + k * nw] * a[j + k * nw]).sum();
                if i == j {
                    v += 1.0;
                }
                st.hess[i + j * nw] = v;
            }
        }
        st.ba.iter_mut().for_each(|v| *v = rnd(seed));
        st.b.iter_mut().for_each(|v| *v = rnd(seed));
        st.lin.iter_mut().for_each(|v| *v = rnd(seed));
        st.gt[1] = 1.0; // row 0: u_1 (or x_0 when nu = 1)
        for j in 0..nw {
            st.gt[nw + j] = rnd(seed);
        }
        st.lg = vec![-1.0, -2.0];
        st.ug = vec![1.0, 2.0];
        let mut wk = Work::new(&st);
        for row in wk.rows.iter_mut() {
            row.ll = 1.0 + rnd(seed).abs();
            row.lu = 1.0 + rnd(seed).abs();
            row.tl = 0.1 + rnd(seed).abs();
            row.tu = 0.1 + rnd(seed).abs();
        }
        for v in [&mut wk.ell, &mut wk.dw, &mut wk.w, &mut wk.r0] {
            v.iter_mut().for_each(|x| *x = rnd(seed));
        }
        for v in [&mut wk.rdyn, &mut wk.pi] {
            v.iter_mut().for_each(|x| *x = rnd(seed));
        }
        (st, wk)
    }

    /// The next stage, factorised by the generic code (its `pxx`, `p` and
    /// `fac` set).
    fn next_stage(nu: usize, nx: usize, seed: &mut u64) -> (OcpStage, Work) {
        let (mut st, mut wk) = stage(nu, nx, seed);
        st.nx1 = 0;
        st.ba.clear();
        st.b.clear();
        wk = Work {
            bat: Vec::new(),
            pi: Vec::new(),
            pin: Vec::new(),
            rdyn: Vec::new(),
            ..wk
        };
        stage_weights(&st, &mut wk, false);
        let mut tt = Vec::new();
        assert!(factor_stage(&st, None, &mut wk, None, &mut tt).is_ok());
        wk.p.iter_mut().for_each(|x| *x = rnd(seed));
        (st, wk)
    }

    fn close(a: &[f64], b: &[f64], what: &str) {
        assert_eq!(a.len(), b.len());
        let scale = b.iter().fold(1.0f64, |m, v| m.max(v.abs()));
        for (i, (x, y)) in a.iter().zip(b).enumerate() {
            // 1e-12 relative: the same operations in other summation
            // orders (and fused or not) on O(1)..O(10) data.
            assert!((x - y).abs() <= 1e-12 * scale, "{what}[{i}]: {x} vs {y}");
        }
    }

    fn lower(m: &[f64], n: usize) -> Vec<f64> {
        (0..n)
            .flat_map(|c| (c..n).map(move |r| (r, c)))
            .map(|(r, c)| m[r + c * n])
            .collect()
    }

    fn check<const NU: usize, const NX: usize, const NW: usize, const F: bool>(seed: u64) {
        let mut seed = seed;
        let (nst, next) = next_stage(NU, NX, &mut seed);
        let (st, wk0) = stage(NU, NX, &mut seed);
        // Factorisation.
        let (mut fixed, mut generic) = (wk0.clone(), wk0.clone());
        stage_weights(&st, &mut fixed, false);
        stage_weights(&st, &mut generic, false);
        assert_eq!(transpose::<NU, NX, NW, F>(&st, &mut fixed), Some(()));
        assert_eq!(factor::<NU, NX, NW, F>(&st, &mut fixed, &next), Some(true));
        let mut tt = vec![0.0; NX * NW];
        assert!(factor_stage(&st, Some(&nst), &mut generic, Some(&next), &mut tt).is_ok());
        close(&lower(&fixed.fac, NW), &lower(&generic.fac, NW), "fac");
        close(&fixed.pxx, &generic.pxx, "pxx");
        // Backward solve step.
        assert_eq!(backward::<NU, NX, NW, F>(&st, &mut fixed, &next), Some(()));
        backward_stage(&st, Some(&nst), &mut generic, Some(&next));
        for (a, b, what) in [
            (&fixed.vu, &generic.vu, "vu"),
            (&fixed.p, &generic.p, "p"),
            (&fixed.pin, &generic.pin, "pin"),
        ] {
            close(a, b, what);
        }
        // Forward step (from the same state step).
        let dx: Vec<f64> = (0..NX).map(|_| rnd(&mut seed)).collect();
        fixed.dw[NU..].copy_from_slice(&dx);
        generic.dw[NU..].copy_from_slice(&dx);
        let (mut nf, mut ng) = (next.clone(), next.clone());
        assert_eq!(
            forward::<NU, NX, NW, F>(&st, &mut fixed, &mut nf, NU),
            Some(())
        );
        forward_stage(&st, Some(&nst), &mut generic, Some(&mut ng));
        close(&fixed.dw, &generic.dw, "dw");
        close(&fixed.pin, &generic.pin, "pin (forward)");
        close(&nf.dw, &ng.dw, "next dw");
        // Residual parts against the plain definitions.
        let mut f2 = wk0.clone();
        assert_eq!(transpose::<NU, NX, NW, F>(&st, &mut f2), Some(()));
        let (obj, _) = cost_residual::<NU, NX, NW, F>(&st, &mut f2).unwrap_or_default();
        let mut r0 = st.lin.clone();
        kernels::gemv_n(&st.hess, NW, NW, &wk0.w, 1.0, &mut r0);
        close(&f2.r0, &r0, "r0");
        let want: f64 = (0..NW).map(|j| wk0.w[j] * (r0[j] + st.lin[j])).sum();
        close(&[obj], &[want], "objective");
        let prev: Vec<f64> = (0..NX).map(|_| rnd(&mut seed)).collect();
        let (m, _) = dynamics_residual::<NU, NX, NW, F>(&st, &mut f2, &prev).unwrap_or_default();
        let mut stat = r0.clone();
        kernels::gemv_t(&st.ba, NX, NW, &wk0.pi, 1.0, &mut stat);
        for j in 0..NX {
            stat[NU + j] -= prev[j];
        }
        let want = stat.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        close(&[m], &[want], "stationarity");
        let mut rdyn = st.b.clone();
        kernels::gemv_n(&st.ba, NX, NW, &wk0.w, 1.0, &mut rdyn);
        close(&f2.rdyn, &rdyn, "rdyn");
    }

    #[test]
    fn fixed_shapes_match_the_generic_stage_code() {
        for seed in 1..6 {
            check::<2, 6, 8, false>(seed);
            check::<2, 6, 8, true>(seed);
            check::<2, 8, 10, true>(seed);
            check::<1, 4, 5, false>(seed);
            check::<1, 4, 5, true>(seed);
            check::<1, 5, 6, true>(seed);
        }
    }

    #[test]
    fn a_buffer_of_another_size_falls_back() {
        let mut seed = 7;
        let (_, next) = next_stage(2, 6, &mut seed);
        let (st, mut wk) = stage(2, 6, &mut seed);
        // A (1, 4) view of a (2, 6) stage: the sizes do not match.
        assert_eq!(factor::<1, 4, 6, false>(&st, &mut wk, &next), None);
        assert_eq!(backward::<2, 8, 10, true>(&st, &mut wk, &next), None);
    }
}
