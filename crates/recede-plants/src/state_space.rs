//! A linear plant from its matrices: `xdot = A x + B u` (continuous) or
//! `x(k+1) = A x(k) + B u(k)` (discrete, sample time `dt`), `y = C x + D u`.
//!
//! [`StateSpace`] implements [`recede::Dynamics`] for a continuous model. A
//! simulator advances it exactly under a zero-order-held input with
//! [`ExactStep`] (the ZOH discretisation (3.51-3.57) at the simulation step),
//! not by a numerical integrator.

use crate::error::{PlantError, Result};
use nalgebra::{DMatrix, DVector};
use recede::{Dynamics, LinearModel};

/// Most rows or columns of a matrix of a state-space plant.
pub const MAX_DIM: usize = 2000;

/// A matrix from rows (`[[1, 2], [3, 4]]`): non-empty, rectangular, finite,
/// at most [`MAX_DIM`] rows and columns.
///
/// # Errors
/// [`PlantError::Matrix`] naming `name` and the row/column.
pub fn matrix_from_rows(name: &str, rows: &[Vec<f64>]) -> Result<DMatrix<f64>> {
    let bad = |reason: String| PlantError::Matrix {
        name: name.into(),
        reason,
    };
    let nr = rows.len();
    let nc = rows.first().map_or(0, Vec::len);
    if nr == 0 || nc == 0 {
        return Err(bad(
            "is empty; give rows, e.g. [[0.0, 1.0], [0.0, 0.0]]".into()
        ));
    }
    if nr > MAX_DIM || nc > MAX_DIM {
        return Err(bad(format!(
            "is {nr} x {nc}; at most {MAX_DIM} rows and columns"
        )));
    }
    for (i, r) in rows.iter().enumerate() {
        if r.len() != nc {
            return Err(bad(format!(
                "row {i} has {} entries, row 0 has {nc} (rows must have equal length)",
                r.len()
            )));
        }
        if let Some(j) = r.iter().position(|v| !v.is_finite()) {
            return Err(bad(format!("entry ({i}, {j}) = {} is not finite", r[j])));
        }
    }
    Ok(DMatrix::from_fn(nr, nc, |i, j| rows[i][j]))
}

/// The four matrices of a plant checked against each other: `A` nx x nx,
/// `B` nx x nu, `C` ny x nx (default identity), `D` ny x nu (default zero).
///
/// # Errors
/// [`PlantError::Matrix`] naming the matrix whose shape is wrong; an `Mpc`
/// error for a non-positive `dt`.
pub fn model_from_matrices(
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    c: Option<DMatrix<f64>>,
    d: Option<DMatrix<f64>>,
    dt: Option<f64>,
) -> Result<LinearModel> {
    let shape = |name: &str, m: &DMatrix<f64>, r: usize, c: usize, what: &str| {
        if m.shape() == (r, c) {
            Ok(())
        } else {
            Err(PlantError::Matrix {
                name: name.into(),
                reason: format!(
                    "is {} x {}, expected {r} x {c} ({what})",
                    m.nrows(),
                    m.ncols()
                ),
            })
        }
    };
    let nx = a.nrows();
    shape("a", &a, nx, nx, "square")?;
    if b.nrows() != nx {
        return Err(PlantError::Matrix {
            name: "b".into(),
            reason: format!("has {} rows, expected {nx} (the states of a)", b.nrows()),
        });
    }
    let nu = b.ncols();
    let c = c.unwrap_or_else(|| DMatrix::identity(nx, nx));
    if c.ncols() != nx {
        return Err(PlantError::Matrix {
            name: "c".into(),
            reason: format!("has {} columns, expected {nx} (the states of a)", c.ncols()),
        });
    }
    let ny = c.nrows();
    let d = d.unwrap_or_else(|| DMatrix::zeros(ny, nu));
    shape("d", &d, ny, nu, "outputs of c x inputs of b")?;
    Ok(match dt {
        None => LinearModel::continuous(a, b, c, d)?,
        Some(dt) => LinearModel::discrete(a, b, c, d, dt)?,
    })
}

/// A linear plant (continuous or discrete).
#[derive(Debug, Clone, PartialEq)]
pub struct StateSpace {
    model: LinearModel,
}

impl StateSpace {
    /// A plant from a model.
    pub fn new(model: LinearModel) -> Self {
        StateSpace { model }
    }

    /// The model.
    pub fn model(&self) -> &LinearModel {
        &self.model
    }
}

impl Dynamics for StateSpace {
    fn nx(&self) -> usize {
        self.model.nx()
    }
    fn nu(&self) -> usize {
        self.model.nu()
    }
    fn ny(&self) -> usize {
        self.model.ny()
    }
    /// `A x + B u` (for a discrete model this is the next state, not a
    /// derivative: nonlinear MPC and linearisation refuse discrete plants).
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        let m = &self.model;
        for (i, d) in dx.iter_mut().enumerate() {
            let mut s = 0.0;
            for (j, xj) in x.iter().enumerate() {
                s += m.a[(i, j)] * xj;
            }
            for (j, uj) in u.iter().enumerate() {
                s += m.b[(i, j)] * uj;
            }
            *d = s;
        }
    }
    fn output(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], y: &mut [f64]) {
        let m = &self.model;
        for (i, yi) in y.iter_mut().enumerate() {
            let mut s = 0.0;
            for (j, xj) in x.iter().enumerate() {
                s += m.c[(i, j)] * xj;
            }
            for (j, uj) in u.iter().enumerate() {
                s += m.d[(i, j)] * uj;
            }
            *yi = s;
        }
    }
}

/// Exact propagation of a linear plant over a fixed step `h` under a held
/// input: `x+ = Ad x + Bd u` with `(Ad, Bd)` the ZOH of a continuous model
/// at `h`, or the matrices of a discrete model whose sample time is `h`.
#[derive(Debug, Clone, PartialEq)]
pub struct ExactStep {
    ad: DMatrix<f64>,
    bd: DMatrix<f64>,
    h: f64,
    x: DVector<f64>,
    next: DVector<f64>,
    u: DVector<f64>,
}

impl ExactStep {
    /// The step of `model` over `h` seconds.
    ///
    /// # Errors
    /// [`PlantError::Setting`] if a discrete model's sample time differs
    /// from `h` (relative 1e-9), or `h` is not positive and finite; ZOH errors.
    pub fn new(model: &LinearModel, h: f64) -> Result<Self> {
        if !(h.is_finite() && h > 0.0) {
            return Err(PlantError::Setting {
                name: "dt".into(),
                reason: format!("the plant step must be positive and finite, got {h}"),
            });
        }
        let (ad, bd) = match model.dt {
            Some(dt) => {
                if (dt - h).abs() > 1e-9 * dt.max(h) {
                    return Err(PlantError::Setting {
                        name: "dt".into(),
                        reason: format!(
                            "the discrete plant has sample time {dt} s but is stepped every {h} s \
                             (make controller.dt equal to plant.dt, or give a continuous model)"
                        ),
                    });
                }
                (model.a.clone(), model.b.clone())
            }
            None => {
                let d = model.zoh(h)?;
                (d.a, d.b)
            }
        };
        let (nx, nu) = (model.nx(), model.nu());
        Ok(ExactStep {
            ad,
            bd,
            h,
            x: DVector::zeros(nx),
            next: DVector::zeros(nx),
            u: DVector::zeros(nu),
        })
    }

    /// The step (s).
    pub fn h(&self) -> f64 {
        self.h
    }

    /// Advances `x` by one step with `u` held; does not allocate.
    pub fn advance(&mut self, x: &mut [f64], u: &[f64]) {
        self.x.as_mut_slice().copy_from_slice(x);
        self.u.as_mut_slice().copy_from_slice(u);
        self.next.gemv(1.0, &self.ad, &self.x, 0.0);
        self.next.gemv(1.0, &self.bd, &self.u, 1.0);
        x.copy_from_slice(self.next.as_slice());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_are_checked_by_name() {
        let a = matrix_from_rows("a", &[vec![0.0, 1.0], vec![0.0, 0.0]]).unwrap();
        let b = matrix_from_rows("b", &[vec![0.0], vec![1.0]]).unwrap();
        assert!(matrix_from_rows("a", &[vec![0.0, 1.0], vec![0.0]])
            .unwrap_err()
            .to_string()
            .contains("row 1 has 1 entries"));
        assert!(matrix_from_rows("a", &[vec![f64::NAN]])
            .unwrap_err()
            .to_string()
            .contains("(0, 0)"));
        let bad_b = matrix_from_rows("b", &[vec![1.0]]).unwrap();
        let e = model_from_matrices(a.clone(), bad_b, None, None, None).unwrap_err();
        assert!(e.to_string().starts_with("matrix b:"), "{e}");
        let m = model_from_matrices(a, b, None, None, None).unwrap();
        assert_eq!((m.nx(), m.nu(), m.ny()), (2, 1, 2));
    }

    #[test]
    fn the_exact_step_of_a_double_integrator_is_the_analytic_one() {
        // x = [p, v], pdot = v, vdot = u: over h with u held,
        // p+ = p + h v + h^2/2 u, v+ = v + h u (exact).
        let m = LinearModel::continuous(
            nalgebra::dmatrix![0.0, 1.0; 0.0, 0.0],
            nalgebra::dmatrix![0.0; 1.0],
            DMatrix::identity(2, 2),
            DMatrix::zeros(2, 1),
        )
        .unwrap();
        let mut s = ExactStep::new(&m, 0.3).unwrap();
        let mut x = [1.0, -2.0];
        s.advance(&mut x, &[4.0]);
        // Tolerance: the matrix exponential is accurate to a few ulps.
        assert!((x[0] - (1.0 - 0.6 + 0.045 * 4.0)).abs() < 1e-14, "{x:?}");
        assert!((x[1] - (-2.0 + 1.2)).abs() < 1e-14, "{x:?}");
        let d = m.zoh(0.3).unwrap();
        assert!(ExactStep::new(&d, 0.1).is_err());
        assert!(ExactStep::new(&d, 0.3).is_ok());
    }
}
