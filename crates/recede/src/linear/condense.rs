//! Condensed predictions (3.6-3.14): `Y = Psi x(k) + Theta Lambda U + Phi V`.
//!
//! `Y(k) = [y(k); ...; y(k+l-1)]` starts at the current output (3.10), so
//! the first block row of `Theta` is `D` and `Psi`'s first block is `C`.

use crate::error::{MpcError, Result};
use crate::model::LinearModel;
use nalgebra::DMatrix;

/// The condensed prediction matrices of a discrete model over `l` steps with
/// `m <= l` free controls (the last one held).
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// Prediction horizon l (steps).
    pub horizon: usize,
    /// Control horizon m (free control vectors).
    pub control_horizon: usize,
    /// `Psi = [C; CA; ...; CA^(l-1)]` (3.7), `l·ny x nx`.
    pub psi: DMatrix<f64>,
    /// `Theta`: block lower-triangular Toeplitz, `D` on the diagonal and
    /// `C A^(i-1) B` on the i-th sub-diagonal (3.9), `l·ny x l·nu`.
    pub theta: DMatrix<f64>,
    /// `Phi`: as `Theta` with `Bd`, `Dd` (3.8), `l·ny x l·nv`.
    pub phi: DMatrix<f64>,
    /// `Lambda`: identity on the first m blocks, then `[0 ... 0 I]` rows that
    /// hold the last control (3.13), `l·nu x m·nu`.
    pub lambda: DMatrix<f64>,
    /// The product `Theta Lambda`, `l·ny x m·nu`.
    pub theta_lambda: DMatrix<f64>,
}

impl Prediction {
    /// Builds the prediction matrices of a discrete `model`.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::{LinearModel, linear::Prediction};
    /// let m = LinearModel::discrete(dmatrix![1.0], dmatrix![1.0], dmatrix![1.0], dmatrix![0.0], 1.0).unwrap();
    /// let p = Prediction::new(&m, 3, 2).unwrap();
    /// // y(k+2) = x + u(k) + u(k+1): row 2 of Theta Lambda is [1, 1].
    /// assert_eq!(p.theta_lambda.row(2).iter().copied().collect::<Vec<_>>(), vec![1.0, 1.0]);
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] if the model is continuous, `l == 0`, `m == 0` or `m > l`;
    /// [`MpcError::Numerical`] if the prediction overflows (`A^l` beyond the
    /// double range: a sample time far beyond the plant's time constants).
    pub fn new(model: &LinearModel, horizon: usize, control_horizon: usize) -> Result<Self> {
        if model.dt.is_none() {
            return Err(MpcError::setting(
                "model",
                "the prediction needs a discrete model: discretise it first (LinearModel::zoh)",
            ));
        }
        check_horizons(horizon, control_horizon)?;
        let (psi, theta) = stack(&model.a, &model.b, &model.c, &model.d, horizon);
        let (_, phi) = stack(&model.a, &model.bd, &model.c, &model.dd, horizon);
        check_overflow(
            &model.a,
            model.dt,
            horizon,
            &[("Psi", &psi), ("Theta", &theta), ("Phi", &phi)],
        )?;
        let lambda = hold_matrix(model.nu(), horizon, control_horizon);
        let theta_lambda = &theta * &lambda;
        Ok(Prediction {
            horizon,
            control_horizon,
            psi,
            theta,
            phi,
            lambda,
            theta_lambda,
        })
    }
}

/// Checks that the condensed matrices of the model with state matrix `a`
/// over `l` steps are finite. An unstable `A` with spectral radius `rho`
/// grows like `rho^l`; at a sample time far beyond the plant's time constants
/// (the pendulum at Ts = 10 s: rho ~ 2e12, l = 40) that overflows, and every
/// later factorisation would work on infinities.
///
/// # Errors
/// [`MpcError::Numerical`] naming the matrix, the model (`nx`, `Ts`), its
/// spectral radius and the likely cause.
pub(crate) fn check_overflow(
    a: &DMatrix<f64>,
    dt: Option<f64>,
    l: usize,
    matrices: &[(&str, &DMatrix<f64>)],
) -> Result<()> {
    for (name, m) in matrices {
        if let Some(k) = m.iter().position(|v| !v.is_finite()) {
            let (i, j) = (k % m.nrows(), k / m.nrows());
            let ts = dt.map_or_else(|| "?".to_string(), |t| format!("{t}"));
            let rho = crate::analysis::spectral_radius(a)
                .map_or_else(|_| "unknown".to_string(), |r| format!("{r:e}"));
            return Err(MpcError::numerical(
                format!(
                    "prediction matrix {name} of the discrete model (nx = {}, Ts = {ts} s)",
                    a.nrows()
                ),
                format!(
                    "entry ({i}, {j}) overflows over l = {l} steps (spectral radius of A is {rho}, \
                     so A^l leaves the double range): the sample time is likely far beyond the \
                     plant's time constants; shorten the sample time or the horizon, or \
                     pre-stabilise the predictions"
                ),
            ));
        }
    }
    Ok(())
}

/// Re-exported from the controllers' shared part, where it lives.
pub use crate::mpc_common::check_horizons;

/// `Psi` and `Theta` for the system `(a, b, c, d)` over `l` steps: the
/// free response `[c; ca; ...; c a^(l-1)]` and the block Toeplitz matrix of the
/// Markov parameters `d, cb, cab, ...`.
pub fn stack(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DMatrix<f64>,
    d: &DMatrix<f64>,
    l: usize,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (ny, nx, nu) = (c.nrows(), a.nrows(), b.ncols());
    let mut psi = DMatrix::zeros(l * ny, nx);
    let mut theta = DMatrix::zeros(l * ny, l * nu);
    // markov[k] = h_k: h_0 = D, h_k = C A^(k-1) B.
    let mut markov = Vec::with_capacity(l);
    markov.push(d.clone());
    let mut ca = c.clone(); // C A^i
    for i in 0..l {
        psi.view_mut((i * ny, 0), (ny, nx)).copy_from(&ca);
        if i + 1 < l {
            markov.push(&ca * b);
        }
        ca = &ca * a;
    }
    for i in 0..l {
        for j in 0..=i {
            theta
                .view_mut((i * ny, j * nu), (ny, nu))
                .copy_from(&markov[i - j]);
        }
    }
    (psi, theta)
}

/// `Lambda` (3.13): `l·nu x m·nu`, identity on the first m blocks, then
/// `[0 ... 0 I]` block rows holding the last control.
pub fn hold_matrix(nu: usize, l: usize, m: usize) -> DMatrix<f64> {
    let mut lambda = DMatrix::zeros(l * nu, m * nu);
    for i in 0..l {
        let j = i.min(m - 1);
        for r in 0..nu {
            lambda[(i * nu + r, j * nu + r)] = 1.0;
        }
    }
    lambda
}

/// The block first-difference matrix `Gamma` (B.1.1): `I` on the diagonal, `-I`
/// below, `m·nu x m·nu`; with `T = [I; 0; ...]`, `Gamma U - T u(k-1)` are the
/// control moves.
pub fn difference_matrix(nu: usize, m: usize) -> DMatrix<f64> {
    let mut g = DMatrix::identity(m * nu, m * nu);
    for i in 1..m {
        for r in 0..nu {
            g[(i * nu + r, (i - 1) * nu + r)] = -1.0;
        }
    }
    g
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn lambda_holds_last_control() {
        let lam = hold_matrix(2, 4, 2);
        assert_eq!(lam.shape(), (8, 4));
        // Step 3 input 1 is control block 1 (the last), input 1.
        assert_eq!(lam[(7, 3)], 1.0);
        assert_eq!(lam[(5, 3)], 1.0);
        assert_eq!(lam.sum(), 8.0);
    }

    #[test]
    fn rejects_bad_horizons() {
        let m = LinearModel::discrete(
            dmatrix![1.0],
            dmatrix![1.0],
            dmatrix![1.0],
            dmatrix![0.0],
            1.0,
        )
        .unwrap();
        assert!(Prediction::new(&m, 0, 0).is_err());
        assert!(Prediction::new(&m, 3, 4).is_err());
        let c = LinearModel::continuous(dmatrix![1.0], dmatrix![1.0], dmatrix![1.0], dmatrix![0.0])
            .unwrap();
        assert!(Prediction::new(&c, 3, 3).is_err());
    }
}
