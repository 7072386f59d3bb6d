//! Stiffly stable one-step methods: implicit Euler and the two-stage
//! Radau IIA collocation method, both solved by Newton's method with a
//! numerical Jacobian (beyond the thesis, for stiff plants such as an
//! exothermic CSTR).
//!
//! Both are implicit Runge-Kutta methods `(A, b, c)` that are *stiffly
//! accurate* (`b` is the last row of `A`), so the new state is the last stage
//! value. With the stage increments `Z_i = X_i - x`, the stage equations
//!
//! `Z_i = dt · sum_j a_ij f(t + c_j dt, x + Z_j)`, `i = 1..s`,
//!
//! are solved by Newton's method on `G(Z) = Z - dt (A ⊗ I) F(Z) = 0` with the
//! Jacobian `I - dt (A ⊗ I) diag(J_j)`, `J_j = df/dx (x + Z_j)` by forward
//! differences, re-evaluated at every iterate (full Newton: quadratic
//! convergence, robust on the strongly nonlinear Arrhenius terms). The
//! iteration count is capped; a step that does not converge is an error that
//! says where, never a silently inaccurate state.
//!
//! - [`ImplicitEuler`]: `s = 1`, `A = [1]`, order 1, L-stable.
//! - [`Radau2`]: `s = 2`, `c = (1/3, 1)`, `A = [[5/12, -1/12], [3/4, 1/4]]`,
//!   order 3 (`2s - 1`), L-stable (Hairer & Wanner, Solving ODEs II, IV.5).

use super::{
    check_step, AnyIntegrator, FirstOrderForm, Integrator, SecondOrder, SecondOrderIntegrator,
};
use crate::error::{MpcError, Result};
use crate::model::Dynamics;
use serde::{Deserialize, Serialize};

/// Newton settings of the implicit methods (plain data).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct NewtonSettings {
    /// Largest number of Newton iterations per step. Default 12.
    pub max_iterations: usize,
    /// Convergence: every component of the last Newton correction satisfies
    /// `|dZ_j| <= tolerance · (1 + |x_j|)`. Default 1e-12 (the corrections
    /// converge quadratically, so the stage error is then far below it).
    pub tolerance: f64,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        NewtonSettings {
            max_iterations: 12,
            tolerance: 1e-12,
        }
    }
}

impl NewtonSettings {
    /// Checks `max_iterations >= 1` and a positive finite `tolerance`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if self.max_iterations == 0 {
            return Err(MpcError::setting(
                "newton.max_iterations",
                "must be at least 1",
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(MpcError::setting(
                "newton.tolerance",
                format!("must be positive and finite, got {}", self.tolerance),
            ));
        }
        Ok(())
    }
}

/// A stiffly accurate implicit Runge-Kutta tableau with up to two stages.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Tableau {
    name: &'static str,
    stages: usize,
    a: [[f64; 2]; 2],
    c: [f64; 2],
    order: usize,
}

const IMPLICIT_EULER: Tableau = Tableau {
    name: "implicit Euler",
    stages: 1,
    a: [[1.0, 0.0], [0.0, 0.0]],
    c: [1.0, 0.0],
    order: 1,
};

const RADAU_IIA_2: Tableau = Tableau {
    name: "Radau IIA (2 stages)",
    stages: 2,
    a: [[5.0 / 12.0, -1.0 / 12.0], [3.0 / 4.0, 1.0 / 4.0]],
    c: [1.0 / 3.0, 1.0],
    order: 3,
};

/// The Newton workspace of a stiffly accurate implicit Runge-Kutta method.
#[derive(Debug, PartialEq)]
struct Stages {
    tab: Tableau,
    newton: NewtonSettings,
    nx: usize,
    /// Stage increments `Z` (s·nx).
    z: Vec<f64>,
    /// Stage derivatives `F(Z)` (s·nx).
    f: Vec<f64>,
    /// `df/dx` at each stage, column-major nx x nx per stage.
    jac: Vec<f64>,
    /// Newton matrix (n x n, row-major, n = s·nx), LU-factored in place.
    mat: Vec<f64>,
    piv: Vec<usize>,
    /// Residual, then the Newton correction (n).
    rhs: Vec<f64>,
    y: Vec<f64>,
    fy: Vec<f64>,
    /// Newton iterations of the last step.
    last_iterations: usize,
}

impl Stages {
    fn new(tab: Tableau, nx: usize, newton: NewtonSettings) -> Self {
        let n = tab.stages * nx;
        Stages {
            tab,
            newton,
            nx,
            z: vec![0.0; n],
            f: vec![0.0; n],
            jac: vec![0.0; tab.stages * nx * nx],
            mat: vec![0.0; n * n],
            piv: vec![0; n],
            rhs: vec![0.0; n],
            y: vec![0.0; nx],
            fy: vec![0.0; nx],
            last_iterations: 0,
        }
    }

    /// `F_i = f(t + c_i dt, x + Z_i)` for every stage.
    fn eval<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &[f64],
        u: &[f64],
        v: &[f64],
    ) {
        let nx = self.nx;
        for i in 0..self.tab.stages {
            for ((y, &xr), &z) in self
                .y
                .iter_mut()
                .zip(x.iter())
                .zip(&self.z[i * nx..(i + 1) * nx])
            {
                *y = xr + z;
            }
            model.rhs(
                t + self.tab.c[i] * dt,
                &self.y,
                u,
                v,
                &mut self.f[i * nx..(i + 1) * nx],
            );
        }
    }

    /// `df/dx` at every stage by forward differences, step
    /// `sqrt(eps)·max(1, |y_j|)` (about half the digits of `f`).
    fn jacobian<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &[f64],
        u: &[f64],
        v: &[f64],
    ) {
        let nx = self.nx;
        let sqrt_eps = f64::EPSILON.sqrt();
        for i in 0..self.tab.stages {
            let ti = t + self.tab.c[i] * dt;
            for ((y, &xr), &z) in self
                .y
                .iter_mut()
                .zip(x.iter())
                .zip(&self.z[i * nx..(i + 1) * nx])
            {
                *y = xr + z;
            }
            for j in 0..nx {
                let yj = self.y[j];
                let h = sqrt_eps * yj.abs().max(1.0);
                self.y[j] = yj + h;
                // The step actually taken, exactly representable.
                let h = self.y[j] - yj;
                model.rhs(ti, &self.y, u, v, &mut self.fy);
                self.y[j] = yj;
                let col = &mut self.jac[i * nx * nx + j * nx..i * nx * nx + (j + 1) * nx];
                for ((c, &fy), &f) in col
                    .iter_mut()
                    .zip(self.fy.iter())
                    .zip(&self.f[i * nx..(i + 1) * nx])
                {
                    *c = (fy - f) / h;
                }
            }
        }
    }

    /// One step: solves the stage equations and writes `x + Z_s` into `x`.
    fn step<D: Dynamics + ?Sized>(
        &mut self,
        model: &D,
        t: f64,
        dt: f64,
        x: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        check_step(self.nx, model, dt, x, u, v)?;
        let (nx, s) = (self.nx, self.tab.stages);
        let n = s * nx;
        self.z.fill(0.0);
        let mut last = f64::INFINITY;
        for it in 1..=self.newton.max_iterations {
            self.eval(model, t, dt, x, u, v);
            // Residual G(Z) = Z - dt (A ⊗ I) F, and the Newton matrix.
            for i in 0..s {
                for r in 0..nx {
                    let mut acc = 0.0;
                    for j in 0..s {
                        acc += self.tab.a[i][j] * self.f[j * nx + r];
                    }
                    self.rhs[i * nx + r] = self.z[i * nx + r] - dt * acc;
                }
            }
            if self.rhs.iter().any(|g| !g.is_finite()) {
                return Err(self.failure(t, dt, it, "the stage derivatives are not finite"));
            }
            self.jacobian(model, t, dt, x, u, v);
            for i in 0..s {
                for r in 0..nx {
                    let row = (i * nx + r) * n;
                    for j in 0..s {
                        let a = dt * self.tab.a[i][j];
                        for cidx in 0..nx {
                            let jv = self.jac[j * nx * nx + cidx * nx + r];
                            let id = if i == j && r == cidx { 1.0 } else { 0.0 };
                            self.mat[row + j * nx + cidx] = id - a * jv;
                        }
                    }
                }
            }
            if !lu_solve(&mut self.mat, &mut self.piv, &mut self.rhs, n) {
                return Err(self.failure(t, dt, it, "the Newton matrix is singular"));
            }
            let mut converged = true;
            let mut norm = 0.0f64;
            for i in 0..s {
                for (r, &xr) in x.iter().enumerate() {
                    let d = self.rhs[i * nx + r];
                    self.z[i * nx + r] -= d;
                    norm = norm.max(d.abs());
                    if d.abs() > self.newton.tolerance * (1.0 + xr.abs()) {
                        converged = false;
                    }
                }
            }
            if !norm.is_finite() {
                return Err(self.failure(t, dt, it, "the Newton correction is not finite"));
            }
            last = norm;
            if converged {
                self.last_iterations = it;
                for (xr, &z) in x.iter_mut().zip(&self.z[(s - 1) * nx..s * nx]) {
                    *xr += z;
                }
                return Ok(());
            }
        }
        self.last_iterations = self.newton.max_iterations;
        Err(self.failure(
            t,
            dt,
            self.newton.max_iterations,
            &format!("no convergence, last correction {last:.3e}"),
        ))
    }

    fn failure(&self, t: f64, dt: f64, iterations: usize, why: &str) -> MpcError {
        MpcError::numerical(
            self.tab.name,
            format!(
                "Newton iteration of the step from t = {t} (dt = {dt}) failed after \
                 {iterations} iteration(s): {why}; shorten the step (more substeps)"
            ),
        )
    }
}

/// Solves `A x = b` in place (`A` n x n row-major, overwritten by its LU
/// factors with partial pivoting; `b` overwritten by `x`). False if a pivot
/// is zero or not finite.
fn lu_solve(a: &mut [f64], piv: &mut [usize], b: &mut [f64], n: usize) -> bool {
    for k in 0..n {
        let mut p = k;
        let mut best = a[k * n + k].abs();
        for r in k + 1..n {
            let v = a[r * n + k].abs();
            if v > best {
                best = v;
                p = r;
            }
        }
        if !(best > 0.0 && best.is_finite()) {
            return false;
        }
        piv[k] = p;
        if p != k {
            for c in 0..n {
                a.swap(k * n + c, p * n + c);
            }
            b.swap(k, p);
        }
        let d = a[k * n + k];
        for r in k + 1..n {
            let l = a[r * n + k] / d;
            a[r * n + k] = l;
            for c in k + 1..n {
                a[r * n + c] -= l * a[k * n + c];
            }
            b[r] -= l * b[k];
        }
    }
    for k in (0..n).rev() {
        let mut acc = b[k];
        for c in k + 1..n {
            acc -= a[k * n + c] * b[c];
        }
        b[k] = acc / a[k * n + k];
    }
    true
}

macro_rules! implicit_method {
    ($(#[$doc:meta])* $name:ident, $tab:expr, $example:literal) => {
        $(#[$doc])*
        #[derive(Debug, PartialEq)]
        pub struct $name(Stages);

        impl Clone for $name {
            fn clone(&self) -> Self {
                $name(self.0.clone())
            }
            fn clone_from(&mut self, o: &Self) {
                self.0.clone_from(&o.0);
            }
        }

        impl $name {
            /// Allocates the workspace for `nx` states with the default
            /// [`NewtonSettings`].
            ///
            #[doc = $example]
            pub fn new(nx: usize) -> Self {
                $name(Stages::new($tab, nx, NewtonSettings::default()))
            }

            /// Allocates the workspace with the given Newton settings.
            ///
            /// # Errors
            /// [`MpcError::Setting`] for invalid settings.
            pub fn with_newton(nx: usize, newton: NewtonSettings) -> Result<Self> {
                newton.validate()?;
                Ok($name(Stages::new($tab, nx, newton)))
            }

            /// The Newton iterations of the last successful step.
            pub fn last_iterations(&self) -> usize {
                self.0.last_iterations
            }
        }

        impl Integrator for $name {
            fn nx(&self) -> usize {
                self.0.nx
            }
            fn order(&self) -> usize {
                self.0.tab.order
            }
            fn reset(&mut self) {}
            /// # Errors
            /// As [`Integrator::step`], and [`MpcError::Numerical`] (naming
            /// the method, `t` and `dt`) if Newton's method does not converge
            /// within [`NewtonSettings::max_iterations`], its matrix is
            /// singular or the derivatives are not finite.
            fn step<D: Dynamics + ?Sized>(
                &mut self,
                model: &D,
                t: f64,
                dt: f64,
                x: &mut [f64],
                u: &[f64],
                v: &[f64],
            ) -> Result<()> {
                self.0.step(model, t, dt, x, u, v)
            }
        }
    };
}

implicit_method!(
    /// Implicit (backward) Euler `x(k+1) = x(k) + dt f(t + dt, x(k+1))`:
    /// order 1, L-stable.
    ImplicitEuler,
    IMPLICIT_EULER,
    "```\nuse recede::integrate::{ImplicitEuler, Integrator};\nassert_eq!(ImplicitEuler::new(2).order(), 1);\n```"
);

implicit_method!(
    /// Two-stage Radau IIA collocation (`c = 1/3, 1`): order 3, L-stable,
    /// stiffly accurate.
    Radau2,
    RADAU_IIA_2,
    "```\nuse recede::integrate::{Integrator, Radau2};\nassert_eq!(Radau2::new(2).order(), 3);\n```"
);

/// A first-order method (meant for [`ImplicitEuler`] and [`Radau2`]) applied
/// to a [`SecondOrder`] model through its [`FirstOrderForm`] `x = [q; qdot]`.
#[derive(Debug, PartialEq)]
pub struct ImplicitSecondOrder {
    integ: AnyIntegrator,
    x: Vec<f64>,
}

impl ImplicitSecondOrder {
    /// Wraps `integ`, which must have been built for `2 nq` states.
    ///
    /// ```
    /// use recede::integrate::{ImplicitSecondOrder, IntegratorKind, SecondOrderIntegrator};
    /// let integ = ImplicitSecondOrder::new(IntegratorKind::Radau2.build(4), 2);
    /// assert_eq!((integ.nq(), integ.order()), (2, 3));
    /// ```
    pub fn new(integ: AnyIntegrator, nq: usize) -> Self {
        ImplicitSecondOrder {
            integ,
            x: vec![0.0; 2 * nq],
        }
    }
}

impl SecondOrderIntegrator for ImplicitSecondOrder {
    fn nq(&self) -> usize {
        self.x.len() / 2
    }
    fn order(&self) -> usize {
        self.integ.order()
    }
    fn reset(&mut self) {
        self.integ.reset();
    }
    fn step<S: SecondOrder + ?Sized>(
        &mut self,
        model: &S,
        t: f64,
        dt: f64,
        q: &mut [f64],
        qdot: &mut [f64],
        u: &[f64],
        v: &[f64],
    ) -> Result<()> {
        let nq = self.nq();
        if q.len() != nq || qdot.len() != nq {
            return Err(MpcError::dim(
                "positions and velocities (q, qdot)",
                format!("{nq} and {nq}"),
                format!("{} and {}", q.len(), qdot.len()),
            ));
        }
        self.x[..nq].copy_from_slice(q);
        self.x[nq..].copy_from_slice(qdot);
        self.integ
            .step(&FirstOrderForm(model), t, dt, &mut self.x, u, v)?;
        q.copy_from_slice(&self.x[..nq]);
        qdot.copy_from_slice(&self.x[nq..]);
        Ok(())
    }
}

clone_in_place!(Stages {
    tab,
    newton,
    nx,
    z,
    f,
    jac,
    mat,
    piv,
    rhs,
    y,
    fy,
    last_iterations
});
clone_in_place!(ImplicitSecondOrder { integ, x });
