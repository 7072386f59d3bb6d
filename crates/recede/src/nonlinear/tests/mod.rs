//! Tests of nonlinear MPC: shared fixtures; agreement with linear MPC on a
//! linear model, central differences, Gauss-Newton iterations, angles,
//! previews, threads and conditioning in the submodules.

mod agreement;
mod conditioning;
mod inputs;
mod iterations;
mod shooting;
mod stagewise;

use super::*;
use crate::basis::{BasisKind, BasisSpec};
use crate::integrate::IntegratorKind;
use crate::linear::{Constraints, LinearMpc, LinearMpcSettings, Weights};
use crate::model::LinearModel;
use crate::{Controller, Dynamics, MpcError};
use nalgebra::dmatrix;

/// `xdot = A x + B u + Bd v`, `y = C x + D u` (a continuous LTI model as
/// nonlinear dynamics).
struct Lti(LinearModel);

impl Dynamics for Lti {
    fn nx(&self) -> usize {
        self.0.nx()
    }
    fn nu(&self) -> usize {
        self.0.nu()
    }
    fn nv(&self) -> usize {
        self.0.nv()
    }
    fn ny(&self) -> usize {
        self.0.ny()
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        let m = &self.0;
        for (i, dxi) in dx.iter_mut().enumerate() {
            *dxi = (0..m.nx()).map(|j| m.a[(i, j)] * x[j]).sum::<f64>()
                + (0..m.nu()).map(|j| m.b[(i, j)] * u[j]).sum::<f64>()
                + (0..m.nv()).map(|j| m.bd[(i, j)] * v[j]).sum::<f64>();
        }
    }
    fn output(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], y: &mut [f64]) {
        let m = &self.0;
        for (i, yi) in y.iter_mut().enumerate() {
            *yi = (0..m.nx()).map(|j| m.c[(i, j)] * x[j]).sum::<f64>()
                + (0..m.nu()).map(|j| m.d[(i, j)] * u[j]).sum::<f64>();
        }
    }
}

/// An unstable three-state, two-input plant (eigenvalues about 1.1, -0.6
/// and -2.5), outputs the first two states and the first input.
fn lti() -> LinearModel {
    LinearModel::continuous(
        dmatrix![0.2, 1.0, 0.0; 1.0, -0.5, 0.3; 0.0, 0.4, -2.0],
        dmatrix![0.0, 1.0; 1.0, 0.0; 0.5, -1.0],
        dmatrix![1.0, 0.0, 0.0; 0.0, 1.0, 0.0; 0.0, 0.0, 0.0],
        dmatrix![0.0, 0.0; 0.0, 0.0; 1.0, 0.0],
    )
    .unwrap()
}

const TS: f64 = 0.1;

fn weights() -> Weights {
    Weights::diagonal(&[1.0, 2.0, 0.1], &[0.5, 1.0])
}

/// The nonlinear controller of the continuous model, predicting with RK4 at
/// Ts/20. RK4's global error on this model (largest |eigenvalue| 2.5, step
/// 0.005) is about (2.5·0.005)^4 / 120 ≈ 2e-10 relative per unit time, so
/// its predictions equal the ZOH model's to about 1e-10.
fn nonlinear(l: usize, m: usize, weights: Weights) -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: TS,
        horizon: l,
        control_horizon: m,
        weights: Some(weights),
        integrator: IntegratorKind::Rk4,
        substeps: 20,
        ..Default::default()
    }
}

fn linear(l: usize, m: usize, weights: Weights) -> LinearMpc {
    let settings = LinearMpcSettings {
        horizon: l,
        control_horizon: m,
        weights: Some(weights),
        ..Default::default()
    };
    LinearMpc::new(lti().zoh(TS).unwrap(), settings).unwrap()
}

fn max_abs(a: &[f64]) -> f64 {
    a.iter().fold(0.0f64, |m, v| m.max(v.abs()))
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
}

/// A damped pendulum `th'' = -sin th - 0.1 th' + u`, state and output
/// `[th, th']` (periodic in th).
struct Swing;

impl Dynamics for Swing {
    fn nx(&self) -> usize {
        2
    }
    fn nu(&self) -> usize {
        1
    }
    fn rhs(&self, _t: f64, x: &[f64], u: &[f64], _v: &[f64], dx: &mut [f64]) {
        dx[0] = x[1];
        dx[1] = -x[0].sin() - 0.1 * x[1] + u[0];
    }
}

fn swing_settings() -> NonlinearMpcSettings {
    NonlinearMpcSettings {
        dt: 0.2,
        horizon: 15,
        control_horizon: 15,
        weights: Some(Weights::diagonal(&[10.0, 1.0], &[0.1])),
        integrator: IntegratorKind::Rk4,
        angle_outputs: vec![0],
        ..Default::default()
    }
}
