//! Integrating disturbance models for offset-free MPC, augmented into the
//! estimation model.
//!
//! A constant unmeasured disturbance `d` (nd entries) is modelled as a
//! random walk `d(k+1) = d(k) + w_d(k)` that enters the plant as
//!
//! ```text
//! x(k+1) = A x(k) + B u(k) + Bd d(k),      y(k) = C x(k) + D u(k) + Cd d(k),
//! ```
//!
//! so the estimator runs on the augmented state `[x; d]`:
//! `[A, Bd; 0, I]`, `[B; 0]`, `[C, Cd]`. Output disturbances (`Bd = 0`,
//! `Cd = I`) are the default of MATLAB's MPC Toolbox; input disturbances
//! (`Bd = B`, `Cd = D`) model an input offset, a mis-set actuator gain or a
//! constant load. The augmented system must be detectable
//! ([`super::check_disturbance_detectable`]); an output disturbance on an
//! output that the plant integrates (the cart position of the pendulum, say)
//! is not, and is refused with the reason.

use super::detect::check_disturbance_detectable;
use super::noise::{covariance, Noise};
use crate::check;
use crate::error::{MpcError, Result};
use crate::model::LinearModel;
use nalgebra::DMatrix;
use std::str::FromStr;

/// How unmeasured constant disturbances enter the plant.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum DisturbanceModel {
    /// No disturbance states (the estimator is the plain one; not offset-free).
    None,
    /// One integrating disturbance per output, `y = C x + D u + d`
    /// (`Bd = 0`, `Cd = I`, nd = ny). The default, as in MATLAB's MPC Toolbox.
    #[default]
    Output,
    /// One integrating disturbance per input, `u + d` enters the plant
    /// (`Bd = B`, `Cd = D`, nd = nu).
    Input,
    /// General maps `Bd` (nx x nd) and `Cd` (ny x nd).
    Custom {
        /// `Bd`: the disturbance into the state equation.
        state: DMatrix<f64>,
        /// `Cd`: the disturbance into the output equation.
        output: DMatrix<f64>,
    },
}

impl FromStr for DisturbanceModel {
    type Err = MpcError;

    /// `"none"`, `"output"` or `"input"` (case-insensitive).
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "none" => Ok(DisturbanceModel::None),
            "output" => Ok(DisturbanceModel::Output),
            "input" => Ok(DisturbanceModel::Input),
            _ => Err(MpcError::setting(
                "disturbance",
                format!("unknown disturbance model {s:?}; expected none, output or input"),
            )),
        }
    }
}

impl DisturbanceModel {
    /// The maps `(Bd, Cd)` for `model`.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] / [`MpcError::NonFinite`] for custom maps that
    /// do not fit the model.
    pub fn maps(&self, model: &LinearModel) -> Result<(DMatrix<f64>, DMatrix<f64>)> {
        let (nx, ny) = (model.nx(), model.ny());
        Ok(match self {
            DisturbanceModel::None => (DMatrix::zeros(nx, 0), DMatrix::zeros(ny, 0)),
            DisturbanceModel::Output => (DMatrix::zeros(nx, ny), DMatrix::identity(ny, ny)),
            DisturbanceModel::Input => (model.b.clone(), model.d.clone()),
            DisturbanceModel::Custom { state, output } => {
                let nd = state.ncols();
                check::shape("Bd (disturbance to state)", state, nx, nd)?;
                check::shape("Cd (disturbance to outputs)", output, ny, nd)?;
                check::finite_matrix("Bd (disturbance to state)", state)?;
                check::finite_matrix("Cd (disturbance to outputs)", output)?;
                (state.clone(), output.clone())
            }
        })
    }

    /// The estimation model augmented with the disturbance states, after
    /// checking that it is detectable.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::estimate::DisturbanceModel;
    /// use recede::LinearModel;
    /// // A plant with an integrator, position measured.
    /// let m = LinearModel::discrete(dmatrix![1.0, 0.1; 0.0, 0.8], dmatrix![0.0; 0.1],
    ///     dmatrix![1.0, 0.0], dmatrix![0.0], 0.1).unwrap();
    /// let aug = DisturbanceModel::Input.augment(&m).unwrap();
    /// assert_eq!((aug.model.nx(), aug.nd()), (3, 1));
    /// // An output disturbance on the integrated output is not detectable.
    /// assert!(DisturbanceModel::Output.augment(&m).is_err());
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] for a continuous model; the errors of
    /// [`DisturbanceModel::maps`]; [`MpcError::NotDetectable`] with the
    /// reason if the augmented system is not detectable.
    pub fn augment(&self, model: &LinearModel) -> Result<AugmentedModel> {
        if model.dt.is_none() {
            return Err(MpcError::setting(
                "dt",
                "disturbance model: the model must be discrete (apply zoh first)",
            ));
        }
        let (bd, cd) = self.maps(model)?;
        let what = match self {
            DisturbanceModel::None => "the plant model",
            DisturbanceModel::Output => "the plant augmented with output disturbances",
            DisturbanceModel::Input => "the plant augmented with input disturbances",
            DisturbanceModel::Custom { .. } => "the plant augmented with the disturbance model",
        };
        check_disturbance_detectable(what, &model.a, &model.c, &bd, &cd)?;
        let (nx, nu, nv, ny, nd) = (model.nx(), model.nu(), model.nv(), model.ny(), bd.ncols());
        let n = nx + nd;
        let mut a = DMatrix::identity(n, n);
        a.view_mut((0, 0), (nx, nx)).copy_from(&model.a);
        a.view_mut((0, nx), (nx, nd)).copy_from(&bd);
        let mut b = DMatrix::zeros(n, nu);
        b.view_mut((0, 0), (nx, nu)).copy_from(&model.b);
        let mut bv = DMatrix::zeros(n, nv);
        bv.view_mut((0, 0), (nx, nv)).copy_from(&model.bd);
        let mut c = DMatrix::zeros(ny, n);
        c.view_mut((0, 0), (ny, nx)).copy_from(&model.c);
        c.view_mut((0, nx), (ny, nd)).copy_from(&cd);
        let augmented = LinearModel::new(a, b, bv, c, model.d.clone(), model.dd.clone(), model.dt)?;
        Ok(AugmentedModel {
            model: augmented,
            nx,
            state_map: bd,
            output_map: cd,
        })
    }
}

/// A plant model augmented with integrating disturbances (state `[x; d]`).
#[derive(Debug, Clone, PartialEq)]
pub struct AugmentedModel {
    /// The augmented discrete model (`nx + nd` states).
    pub model: LinearModel,
    /// States of the plant model (the first `nx` of the augmented state).
    pub nx: usize,
    /// `Bd` (nx x nd).
    pub state_map: DMatrix<f64>,
    /// `Cd` (ny x nd).
    pub output_map: DMatrix<f64>,
}

impl AugmentedModel {
    /// Number of disturbance states.
    pub fn nd(&self) -> usize {
        self.state_map.ncols()
    }

    /// The noise of the augmented model: `G_a = diag(G, I)`,
    /// `Qn_a = diag(Qn, Qd)` with `Qd` (nd x nd) the covariance of the
    /// disturbance's random-walk increments. A larger `Qd` estimates the
    /// disturbance faster and noisier; with a zero `Qd` the steady-state
    /// filter has no stabilising solution (the disturbance modes at 1 are
    /// not excited).
    ///
    /// # Errors
    /// The errors of [`Noise::validate`] for the plant's `plant` noise
    /// (against the plant's nx), and for `Qd` ("Qd (disturbance noise
    /// covariance)": [`MpcError::Dimension`], [`MpcError::NonFinite`],
    /// [`MpcError::Covariance`]).
    pub fn noise(&self, plant: &Noise, qd: &DMatrix<f64>) -> Result<Noise> {
        let (nx, nd, ny) = (self.nx, self.nd(), self.model.ny());
        plant.validate(nx, ny)?;
        covariance("Qd (disturbance noise covariance)", qd, nd, false)?;
        let g = plant
            .input
            .clone()
            .unwrap_or_else(|| DMatrix::identity(nx, nx));
        let nw = g.ncols();
        let mut ga = DMatrix::zeros(nx + nd, nw + nd);
        ga.view_mut((0, 0), (nx, nw)).copy_from(&g);
        ga.view_mut((nx, nw), (nd, nd))
            .copy_from(&DMatrix::identity(nd, nd));
        let mut qa = DMatrix::zeros(nw + nd, nw + nd);
        qa.view_mut((0, 0), (nw, nw)).copy_from(&plant.process);
        qa.view_mut((nw, nw), (nd, nd)).copy_from(qd);
        Ok(Noise {
            process: qa,
            measurement: plant.measurement.clone(),
            input: Some(ga),
        })
    }

    /// The plant part `x` of an augmented state.
    pub fn plant_state<'a>(&self, xa: &'a [f64]) -> &'a [f64] {
        &xa[..self.nx.min(xa.len())]
    }

    /// The disturbance part `d` of an augmented state.
    pub fn disturbance<'a>(&self, xa: &'a [f64]) -> &'a [f64] {
        &xa[self.nx.min(xa.len())..]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    fn plant() -> LinearModel {
        LinearModel::discrete(
            dmatrix![0.9, 0.1; 0.0, 0.7],
            dmatrix![0.0; 0.2],
            dmatrix![1.0, 0.0; 0.0, 1.0],
            DMatrix::zeros(2, 1),
            0.1,
        )
        .unwrap()
    }

    #[test]
    fn augmented_matrices_have_the_block_structure() {
        let m = plant();
        let aug = DisturbanceModel::Input.augment(&m).unwrap();
        assert_eq!(
            aug.model.a,
            dmatrix![0.9, 0.1, 0.0; 0.0, 0.7, 0.2; 0.0, 0.0, 1.0]
        );
        assert_eq!(aug.model.c, dmatrix![1.0, 0.0, 0.0; 0.0, 1.0, 0.0]);
        let aug = DisturbanceModel::Output.augment(&m).unwrap();
        assert_eq!(
            aug.model.c,
            dmatrix![1.0, 0.0, 1.0, 0.0; 0.0, 1.0, 0.0, 1.0]
        );
        assert_eq!(aug.nd(), 2);
        let xa = [1.0, 2.0, 3.0, 4.0];
        assert_eq!(
            (aug.plant_state(&xa), aug.disturbance(&xa)),
            (&xa[..2], &xa[2..])
        );
        let n = aug
            .noise(
                &Noise::diagonal(&[1.0, 2.0], &[0.1, 0.1]),
                &dmatrix![0.5, 0.0; 0.0, 0.25],
            )
            .unwrap();
        let w = n.state_covariance(4, 2).unwrap();
        assert_eq!(
            w,
            DMatrix::from_diagonal(&nalgebra::dvector![1.0, 2.0, 0.5, 0.25])
        );
    }

    #[test]
    fn bad_disturbance_covariance_is_a_typed_error() {
        let aug = DisturbanceModel::Input.augment(&plant()).unwrap();
        let plant_noise = Noise::diagonal(&[1.0, 2.0], &[0.1, 0.1]);
        let e = aug.noise(&plant_noise, &dmatrix![-1.0]).unwrap_err();
        assert!(
            matches!(e, MpcError::Covariance { .. }) && e.to_string().contains("Qd"),
            "{e}"
        );
        let e = aug.noise(&plant_noise, &dmatrix![1.0, 0.0]).unwrap_err();
        assert!(matches!(e, MpcError::Dimension { .. }), "{e}");
    }

    #[test]
    fn names_parse() {
        assert_eq!(
            "Input".parse::<DisturbanceModel>().unwrap(),
            DisturbanceModel::Input
        );
        assert!("integral".parse::<DisturbanceModel>().is_err());
    }
}
