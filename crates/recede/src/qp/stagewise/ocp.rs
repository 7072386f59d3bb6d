//! The optimal-control QP the interior-point method works on, one stage at
//! a time (`k = 0..=N`), stage variable `w_k = [u_k; x_k]`:
//!
//! ```text
//! minimise    sum_k 1/2 w_k' H_k w_k + h_k' w_k  +  sum_{soft i} (rho_i s_i + 1/2 q_i s_i^2)
//! subject to  x_{k+1} = BA_k w_k + b_k                      (k < N; BA = [B A])
//!             lg_k - s <= G_k w_k <= ug_k + s,  s >= 0      (s only on soft rows, else 0)
//! ```
//!
//! Stage sizes may vary (`nx_0 = 0`: a fixed initial state is folded into
//! `b_0`, the linear term and the row bounds; `nu_k = 0` on stages without
//! a decision).

/// One stage of an [`Ocp`]. Matrices are column-major `Vec<f64>`.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct OcpStage {
    /// Inputs of this stage.
    pub nu: usize,
    /// States of this stage.
    pub nx: usize,
    /// States of the next stage (0 on the last).
    pub nx1: usize,
    /// Rows.
    pub ng: usize,
    /// Cost Hessian (nw x nw), symmetric.
    pub hess: Vec<f64>,
    /// Cost linear term (nw).
    pub lin: Vec<f64>,
    /// `[B A]` (nx1 x nw).
    pub ba: Vec<f64>,
    /// Affine term of the dynamics (nx1).
    pub b: Vec<f64>,
    /// The rows as columns: `G'` (nw x ng). Fixed once the solver is built
    /// (the solver classifies the rows then).
    pub gt: Vec<f64>,
    /// Lower and upper sides of the rows (ng); infinite for none.
    pub lg: Vec<f64>,
    pub ug: Vec<f64>,
    /// Soft rows (may be relaxed when the solver's soft mode is on).
    pub soft: Vec<bool>,
    /// L1 and quadratic weights of the slack of each soft row.
    pub rho: Vec<f64>,
    pub wq: Vec<f64>,
}

impl OcpStage {
    /// A stage with zero data of the given sizes.
    pub fn zeros(nu: usize, nx: usize, nx1: usize, ng: usize) -> Self {
        let nw = nu + nx;
        OcpStage {
            nu,
            nx,
            nx1,
            ng,
            hess: vec![0.0; nw * nw],
            lin: vec![0.0; nw],
            ba: vec![0.0; nx1 * nw],
            b: vec![0.0; nx1],
            gt: vec![0.0; nw * ng],
            lg: vec![f64::NEG_INFINITY; ng],
            ug: vec![f64::INFINITY; ng],
            soft: vec![false; ng],
            rho: vec![0.0; ng],
            wq: vec![0.0; ng],
        }
    }

    /// `nu + nx`.
    pub fn nw(&self) -> usize {
        self.nu + self.nx
    }
}

/// A whole optimal-control QP: the stages in order.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Ocp {
    pub stages: Vec<OcpStage>,
}
