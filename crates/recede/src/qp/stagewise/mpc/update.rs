//! Per-step updates of the stagewise solver - dynamics, affine terms, initial state, reference, bounds and warm starts.

use super::*;

impl StagewiseSolver {
    pub(super) fn write_dynamics(&mut self, k: usize) {
        let (nx, nu, m) = (self.nx, self.nu, self.m);
        let st = &mut self.ipm.ocp.stages[k];
        let (nuk, nwk, nx1) = (st.nu, st.nw(), st.nx1);
        st.ba.fill(0.0);
        let (a, b) = (&self.a[k], &self.b[k]);
        let mut set = |r: usize, c: usize, v: f64| st.ba[r + c * nx1] = v;
        // u columns (or p columns when held) get B; x columns get A.
        let ucol = if k < m { 0 } else { nwk - nu };
        for c in 0..nu {
            for r in 0..nx {
                set(r, ucol + c, b[(r, c)]);
            }
            if self.aug {
                set(nx + c, ucol + c, 1.0);
            }
        }
        if k > 0 {
            for c in 0..nx {
                for r in 0..nx {
                    set(r, nuk + c, a[(r, c)]);
                }
            }
        }
        self.write_affine(k);
    }

    pub(super) fn write_affine(&mut self, k: usize) {
        let nx = self.nx;
        let st = &mut self.ipm.ocp.stages[k];
        st.b.fill(0.0);
        st.b[..nx].copy_from_slice(&self.affine[k * nx..(k + 1) * nx]);
        if k == 0 {
            let a = &self.a[0];
            for r in 0..nx {
                let mut v = 0.0;
                for c in 0..nx {
                    v += a[(r, c)] * self.x0[c];
                }
                st.b[r] += v;
            }
        }
    }

    /// Replaces `A_k`, `B_k` of the transition `k -> k+1` (`k < l-1`), e.g.
    /// from a linearisation along a trajectory. Does not allocate.
    ///
    /// # Errors
    /// [`MpcError::Setting`] for `k` out of range, [`MpcError::Dimension`],
    /// [`MpcError::NonFinite`].
    pub fn set_dynamics(&mut self, k: usize, a: &DMatrix<f64>, b: &DMatrix<f64>) -> Result<()> {
        if k + 1 >= self.l {
            return Err(MpcError::setting(
                "stage",
                format!("transition {k} out of range 0..{}", self.l - 1),
            ));
        }
        check::shape("A_k", a, self.nx, self.nx)?;
        check::finite_matrix("A_k", a)?;
        check::shape("B_k", b, self.nx, self.nu)?;
        check::finite_matrix("B_k", b)?;
        self.a[k].copy_from(a);
        self.b[k].copy_from(b);
        self.write_dynamics(k);
        Ok(())
    }

    /// Sets the state offsets `c_k` of the dynamics, `(l-1)·nx` entries
    /// stage-major (empty: zero).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_affine(&mut self, c: &[f64]) -> Result<()> {
        if c.is_empty() {
            self.affine.fill(0.0);
        } else {
            check::len("state offsets c_k", c, self.affine.len())?;
            check::finite("state offsets c_k", c)?;
            self.affine.copy_from_slice(c);
        }
        for k in 0..self.l.saturating_sub(1) {
            self.write_affine(k);
        }
        Ok(())
    }

    /// Sets the output offsets `e_k`, `l·ny` entries (empty: zero).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_output_offset(&mut self, e: &[f64]) -> Result<()> {
        if e.is_empty() {
            self.offset.fill(0.0);
        } else {
            check::len("output offsets e_k", e, self.offset.len())?;
            check::finite("output offsets e_k", e)?;
            self.offset.copy_from_slice(e);
        }
        Ok(())
    }

    /// Sets the initial state `x_0` and the previous input `u_{-1}`.
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_initial(&mut self, x0: &[f64], u_prev: &[f64]) -> Result<()> {
        check::len("state x", x0, self.nx)?;
        check::finite("state x", x0)?;
        check::len("previous control u(k-1)", u_prev, self.nu)?;
        check::finite("previous control u(k-1)", u_prev)?;
        self.x0.copy_from_slice(x0);
        self.u_prev.copy_from_slice(u_prev);
        if self.l > 1 {
            self.write_affine(0);
        }
        Ok(())
    }

    /// Sets the reference: `ny` entries (held) or `l·ny` (one per stage).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn set_reference(&mut self, r: &[f64]) -> Result<()> {
        let ny = self.ny;
        if r.len() == ny {
            for k in 0..self.l {
                self.reference[k * ny..(k + 1) * ny].copy_from_slice(r);
            }
        } else if r.len() == self.l * ny {
            self.reference.copy_from_slice(r);
        } else {
            return Err(MpcError::dim(
                "reference",
                format!("{ny} (held) or {} (l·ny)", self.l * ny),
                r.len(),
            ));
        }
        check::finite("reference", r)?;
        Ok(())
    }

    /// Sets the limits. A finite limit on a component that had none at
    /// construction is an error (its rows do not exist).
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`] (NaN),
    /// [`MpcError::Bounds`], [`MpcError::Setting`] (name `bounds`).
    pub fn set_bounds(&mut self, b: &StageBounds) -> Result<()> {
        let (l, m, nu, ny) = (self.l, self.m, self.nu, self.ny);
        let ninf = f64::NEG_INFINITY;
        let inf = f64::INFINITY;
        expand_into("u_min", &b.u_min, nu, m, ninf, &mut self.u_lo)?;
        expand_into("u_max", &b.u_max, nu, m, inf, &mut self.u_hi)?;
        expand_into("du_min", &b.du_min, nu, m, ninf, &mut self.du_lo)?;
        expand_into("du_max", &b.du_max, nu, m, inf, &mut self.du_hi)?;
        expand_into("y_min", &b.y_min, ny, l, ninf, &mut self.y_lo)?;
        expand_into("y_max", &b.y_max, ny, l, inf, &mut self.y_hi)?;
        crossing("u bounds", &self.u_lo, &self.u_hi)?;
        crossing("du bounds", &self.du_lo, &self.du_hi)?;
        crossing("y bounds", &self.y_lo, &self.y_hi)?;
        for (what, lo, hi, n, has) in [
            ("u", &self.u_lo, &self.u_hi, nu, &self.bounded_u),
            ("du", &self.du_lo, &self.du_hi, nu, &self.bounded_du),
            ("y", &self.y_lo, &self.y_hi, ny, &self.bounded_y),
        ] {
            for (i, (a, b)) in lo.iter().zip(hi.iter()).enumerate() {
                if (a.is_finite() || b.is_finite()) && !has[i % n] {
                    return Err(MpcError::setting(
                        "bounds",
                        format!(
                            "{what} component {} at stage {} is bounded but had no limit when the solver was built",
                            i % n,
                            i / n
                        ),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Supplies the input plan (`m·nu`) the next solve starts from; the
    /// states follow by simulation. For an unstable plant over a long
    /// horizon the simulated states grow without bound: prefer the default,
    /// the previous solution shifted by [`StagewiseSolver::shift_warm_start`].
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`].
    pub fn warm_start(&mut self, u: &[f64]) -> Result<()> {
        check::len("warm start (m·nu inputs)", u, self.warm.len())?;
        check::finite("warm start (m·nu inputs)", u)?;
        self.warm.copy_from_slice(u);
        self.explicit_warm = true;
        Ok(())
    }

    /// Forgets the previous solution: the next solve starts cold (zero
    /// inputs and states) unless [`StagewiseSolver::warm_start`] supplies a
    /// plan.
    pub fn cold_start(&mut self) {
        self.last_ok = false;
    }

    /// Shifts the previous solution (inputs and states, stage by stage) by
    /// `n` stages, holding the last stage, as the start of the next solve:
    /// the shifted warm start of 3.43 on the whole primal, so the dynamics
    /// hold except at the new initial state and the end. After a solve that
    /// did not succeed the next one starts cold (zero inputs and states).
    pub fn shift_warm_start(&mut self, n: usize) {
        if !self.last_ok {
            return;
        }
        let (l, nx, nu, aug) = (self.l, self.nx, self.nu, self.aug);
        let np = if aug { nu } else { 0 };
        for k in 0..l {
            let j = (k + n).min(l - 1);
            if j == k {
                continue;
            }
            let (nuk, nuj) = (self.ipm.ocp.stages[k].nu, self.ipm.ocp.stages[j].nu);
            let (dst, src) = self.ipm.w_pair(k, j);
            if nuk > 0 {
                // u_k from u_j, or from the held input p_j (j >= m).
                let from = if nuj > 0 { 0 } else { nx };
                if nuj > 0 || aug {
                    dst[..nu].copy_from_slice(&src[from..from + nu]);
                }
            }
            if k > 0 {
                dst[nuk..nuk + nx + np].copy_from_slice(&src[nuj..nuj + nx + np]);
            }
        }
    }
}
