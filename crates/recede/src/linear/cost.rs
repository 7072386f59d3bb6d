//! The quadratic cost (3.15-3.30, B.1.1) in a general parametrisation of the
//! decision variable.
//!
//! The thesis decides `U` directly. recede decides a vector `z` with
//!
//! ```text
//! Y = Psi x + G z + Phi V          (G = Theta Lambda for plain MPC)
//! U = Ux x + Gu z                  (Gu = I, Ux = 0 for plain MPC)
//! ```
//!
//! which also covers a basis (`U = Phi_b c`: `G = Theta Lambda Phi_b`,
//! `Gu = Phi_b`) and pre-stabilised predictions (`u = -K x + c`). The cost
//!
//! ```text
//! J = ||Y - Yref||_Q^2 + ||U||_R^2 + ||Gamma U - T u(k-1)||_S^2
//! ```
//!
//! is the squared norm of the residual `M z - b` with
//! `M = [Sq G; Sr Gu; Ss Gamma Gu]` and
//! `b = [Sq E; -Sr Ux x; Ss (T u(k-1) - Gamma Ux x)]`, `E = Yref - Psi x - Phi V`
//! (3.20). The QP form is `1/2 z' H z + f' z` with `H = M'M` and `f = -M'b`
//! (half of 3.26, same minimiser).

use crate::check;
use crate::error::Result;
use nalgebra::DMatrix;

/// Re-exported from [`crate::linalg`], where they live (kept for downstream code).
pub use crate::linalg::{block_diag, condition_number, pinv, sqrt_psd};

pub use crate::weights::Weights;

/// The least-squares form of the cost for a given parametrisation.
#[derive(Debug, Clone, PartialEq)]
pub struct Formulation {
    /// `G`: outputs per decision variable, `l·ny x nz`.
    pub g: DMatrix<f64>,
    /// `Gu`: controls per decision variable, `m·nu x nz`.
    pub gu: DMatrix<f64>,
    /// `Ux`: controls per state (non-zero only when pre-stabilised), `m·nu x nx`.
    pub ux: DMatrix<f64>,
    /// `M = [Sq G; Sr Gu; Ss Gamma Gu]`.
    pub m: DMatrix<f64>,
    /// `b = be E + bx x + bu u(k-1)`: the part in `E`.
    pub be: DMatrix<f64>,
    /// The part of `b` in `x`.
    pub bx: DMatrix<f64>,
    /// The part of `b` in `u(k-1)`.
    pub bu: DMatrix<f64>,
    /// `H = M'M`.
    pub h: DMatrix<f64>,
}

impl Formulation {
    /// Builds the formulation from `G`, `Gu`, `Ux` and the weights over a
    /// horizon of `l` steps (`ny` outputs) and `m` controls (`nu` inputs).
    ///
    /// # Errors
    /// [`MpcError::Dimension`](crate::MpcError::Dimension) if the matrices disagree, or weight errors from
    /// [`Weights::validate`].
    pub fn new(
        g: DMatrix<f64>,
        gu: DMatrix<f64>,
        ux: DMatrix<f64>,
        weights: &Weights,
        l: usize,
        m: usize,
    ) -> Result<Self> {
        let nz = g.ncols();
        let ny = g.nrows() / l.max(1);
        let nu = gu.nrows() / m.max(1);
        let nx = ux.ncols();
        check::shape("G (output sensitivity)", &g, l * ny, nz)?;
        check::shape("Gu (control parametrisation)", &gu, m * nu, nz)?;
        check::shape("Ux (state-to-control map)", &ux, m * nu, nx)?;
        weights.validate(ny, nu)?;
        let sq_last = weights.q_terminal.as_ref().map(sqrt_psd).transpose()?;
        let sq = block_diag(&sqrt_psd(&weights.q)?, l, sq_last.as_ref());
        let sr_stage = sqrt_psd(&weights.r)?;
        let mut sr = block_diag(&sr_stage, m, None);
        if weights.scale_held_control && l > m {
            let f = ((l - m + 1) as f64).sqrt();
            let k = (m - 1) * nu;
            let mut v = sr.view_mut((k, k), (nu, nu));
            v *= f;
        }
        let nr_s = if weights.s.is_some() { m * nu } else { 0 };
        let rows = l * ny + m * nu + nr_s;
        let mut mm = DMatrix::zeros(rows, nz);
        let mut be = DMatrix::zeros(rows, l * ny);
        let mut bx = DMatrix::zeros(rows, nx);
        let mut bu = DMatrix::zeros(rows, nu);
        mm.view_mut((0, 0), (l * ny, nz)).copy_from(&(&sq * &g));
        be.view_mut((0, 0), (l * ny, l * ny)).copy_from(&sq);
        mm.view_mut((l * ny, 0), (m * nu, nz))
            .copy_from(&(&sr * &gu));
        bx.view_mut((l * ny, 0), (m * nu, nx))
            .copy_from(&(-(&sr * &ux)));
        if let Some(s) = &weights.s {
            let ss = block_diag(&sqrt_psd(s)?, m, None);
            let gamma = super::condense::difference_matrix(nu, m);
            let r0 = l * ny + m * nu;
            mm.view_mut((r0, 0), (m * nu, nz))
                .copy_from(&(&ss * &gamma * &gu));
            bx.view_mut((r0, 0), (m * nu, nx))
                .copy_from(&(-(&ss * &gamma * &ux)));
            // Ss T: the first block column of Ss.
            bu.view_mut((r0, 0), (m * nu, nu))
                .copy_from(&ss.columns(0, nu));
        }
        let h = mm.transpose() * &mm;
        Ok(Formulation {
            g,
            gu,
            ux,
            m: mm,
            be,
            bx,
            bu,
            h,
        })
    }

    /// Number of decision variables.
    pub fn nz(&self) -> usize {
        self.g.ncols()
    }

    /// True when `U = z` (no basis, no pre-stabilisation).
    pub fn is_plain(&self) -> bool {
        self.ux.iter().all(|&v| v == 0.0) && crate::linalg::is_identity(&self.gu)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn negative_weight_is_an_error() {
        let w = Weights::diagonal(&[1.0, -1.0], &[1.0]);
        let err = w.validate(2, 1).unwrap_err();
        assert!(err.to_string().contains("Q (output weight)"), "{err}");
    }
}
