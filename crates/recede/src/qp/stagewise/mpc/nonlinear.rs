//! Per-step output maps for a linearisation along a trajectory (nonlinear
//! MPC): `C_k`, `D_k` of one stage replaced after construction, the stage's
//! cost Hessian, linear-term map and output rows rebuilt from them.

use super::*;

impl StagewiseSolver {
    /// Replaces the output map `y_k = C_k x_k + D_k u_k + e_k` of stage `k`
    /// (`k < l`), e.g. the output Jacobians of a nonlinear model along its
    /// nominal trajectory, and rebuilds the stage's cost Hessian exactly as
    /// construction does from `weights` (which must be the problem's).
    /// Which output limits have rows is fixed at construction: at stage 0 a
    /// limit whose row of `D_0` was zero then stays without a row. Does not
    /// allocate.
    ///
    /// # Errors
    /// [`MpcError::Setting`] for `k` out of range, [`MpcError::Dimension`],
    /// [`MpcError::NonFinite`].
    pub fn set_output_map(
        &mut self,
        k: usize,
        c: &DMatrix<f64>,
        d: &DMatrix<f64>,
        weights: &Weights,
    ) -> Result<()> {
        let (l, m, nx, nu, ny) = (self.l, self.m, self.nx, self.nu, self.ny);
        if k >= l {
            return Err(MpcError::setting(
                "stage",
                format!("stage {k} out of range 0..{l}"),
            ));
        }
        check::shape("C_k", c, ny, nx)?;
        check::finite_matrix("C_k", c)?;
        check::shape("D_k", d, ny, nu)?;
        check::finite_matrix("D_k", d)?;
        check::shape("Q (output weight)", &weights.q, ny, ny)?;
        check::shape("R (input weight)", &weights.r, nu, nu)?;
        let st = &mut self.ipm.ocp.stages[k];
        let (nuk, nwk) = (st.nu, st.nw());
        // Output map Yw (ny x nw, column-major), as at construction.
        let yw = &mut self.yw[k];
        yw.fill(0.0);
        let mut put = |r: usize, col: usize, v: f64| yw[col * ny + r] = v;
        for r in 0..ny {
            if k == 0 {
                for j in 0..nu {
                    put(r, j, d[(r, j)]);
                }
            } else {
                for j in 0..nx {
                    put(r, nuk + j, c[(r, j)]);
                }
                let dcol = if k < m { 0 } else { nuk + nx };
                for j in 0..nu {
                    put(r, dcol + j, d[(r, j)]);
                }
            }
        }
        if k == 0 {
            self.c0.copy_from(c);
        }
        let qk = if k + 1 == l {
            weights.q_terminal.as_ref().unwrap_or(&weights.q)
        } else {
            &weights.q
        };
        check::shape("Q_k (output weight)", qk, ny, ny)?;
        // yq = Yw' Q (nw x ny), hess = yq Yw.
        let yw = &self.yw[k];
        let yq = &mut self.yq[k];
        for j in 0..ny {
            for a in 0..nwk {
                let mut v = 0.0;
                for r in 0..ny {
                    v += yw[a * ny + r] * qk[(r, j)];
                }
                yq[j * nwk + a] = v;
            }
        }
        for b in 0..nwk {
            for a in 0..nwk {
                let mut v = 0.0;
                for j in 0..ny {
                    v += yq[j * nwk + a] * yw[b * ny + j];
                }
                st.hess[b * nwk + a] = v;
            }
        }
        if k < m {
            let f = if weights.scale_held_control && l > m && k + 1 == m {
                (l - m + 1) as f64
            } else {
                1.0
            };
            for b in 0..nu {
                for a in 0..nu {
                    st.hess[b * nwk + a] += f * weights.r[(a, b)];
                }
            }
            if let Some(s) = &weights.s {
                check::shape("S (move weight)", s, nu, nu)?;
                for b in 0..nu {
                    for a in 0..nu {
                        let v = s[(a, b)];
                        st.hess[b * nwk + a] += v;
                        if k > 0 {
                            let po = nuk + nx;
                            st.hess[(po + b) * nwk + po + a] += v;
                            st.hess[(po + b) * nwk + a] -= v;
                            st.hess[b * nwk + po + a] -= v;
                        }
                    }
                }
            }
        }
        // The output rows follow the new map.
        let rows = &self.rows[k];
        let first = rows.u.len() + rows.du.len();
        for (i, &j) in rows.y.iter().enumerate() {
            let r = first + i;
            for col in 0..nwk {
                st.gt[r * nwk + col] = yw[col * ny + j];
            }
        }
        // The rows' cached shapes (single nonzero, maxima) follow them.
        self.ipm.refresh_rows(k);
        Ok(())
    }
}
