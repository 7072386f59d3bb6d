//! Models: the nonlinear [`Dynamics`] trait, continuous and discrete LTI
//! models, zero-order-hold and Euler discretisation, numerical linearisation.
//!
//! Continuous (2.1-2.2): `xdot = f(x, u, v, t)`, `y = g(x, u, v, t)`.
//! Discrete (2.7-2.8): `x(k+1) = A x(k) + B u(k) + Bd v(k)`,
//! `y(k) = C x(k) + D u(k) + Dd v(k)`.

use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;

/// A continuous-time nonlinear model `xdot = f(t, x, u, v)`, `y = g(t, x, u, v)`.
///
/// `v` is a measured or predicted disturbance (e.g. wind); models without one
/// report `nv() == 0` and receive an empty slice.
pub trait Dynamics {
    /// Number of states.
    fn nx(&self) -> usize;
    /// Number of inputs.
    fn nu(&self) -> usize;
    /// Number of disturbance inputs (default 0).
    fn nv(&self) -> usize {
        0
    }
    /// Number of outputs (default: the full state).
    fn ny(&self) -> usize {
        self.nx()
    }
    /// The state derivative `f(t, x, u, v)`, written into `dx` (length nx).
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]);
    /// The output `g(t, x, u, v)`, written into `y` (length ny). Default: `y = x`.
    fn output(&self, _t: f64, x: &[f64], _u: &[f64], _v: &[f64], y: &mut [f64]) {
        y.copy_from_slice(&x[..y.len()]);
    }
}

impl<T: Dynamics + ?Sized> Dynamics for &T {
    fn nx(&self) -> usize {
        (**self).nx()
    }
    fn nu(&self) -> usize {
        (**self).nu()
    }
    fn nv(&self) -> usize {
        (**self).nv()
    }
    fn ny(&self) -> usize {
        (**self).ny()
    }
    fn rhs(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], dx: &mut [f64]) {
        (**self).rhs(t, x, u, v, dx)
    }
    fn output(&self, t: f64, x: &[f64], u: &[f64], v: &[f64], y: &mut [f64]) {
        (**self).output(t, x, u, v, y)
    }
}

/// A linear time-invariant model. Continuous when `dt` is `None`, discrete
/// with sample time `dt` otherwise.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearModel {
    /// State matrix A (nx x nx).
    pub a: DMatrix<f64>,
    /// Input matrix B (nx x nu).
    pub b: DMatrix<f64>,
    /// Disturbance matrix Bd (nx x nv).
    pub bd: DMatrix<f64>,
    /// Output matrix C (ny x nx).
    pub c: DMatrix<f64>,
    /// Feedthrough D (ny x nu).
    pub d: DMatrix<f64>,
    /// Disturbance feedthrough Dd (ny x nv).
    pub dd: DMatrix<f64>,
    /// Sample time in seconds for a discrete model, `None` for continuous.
    pub dt: Option<f64>,
}

impl LinearModel {
    /// Builds a model without disturbance inputs and checks its dimensions.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::model::LinearModel;
    /// let m = LinearModel::continuous(dmatrix![0.0, 1.0; 0.0, 0.0], dmatrix![0.0; 1.0],
    ///     dmatrix![1.0, 0.0], dmatrix![0.0]).unwrap();
    /// assert_eq!((m.nx(), m.nu(), m.ny()), (2, 1, 1));
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if the shapes disagree, [`MpcError::NonFinite`]
    /// for NaN or infinite entries.
    pub fn continuous(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
    ) -> Result<Self> {
        let nx = a.nrows();
        let ny = c.nrows();
        Self::new(
            a,
            b,
            DMatrix::zeros(nx, 0),
            c,
            d,
            DMatrix::zeros(ny, 0),
            None,
        )
    }

    /// Builds a discrete model without disturbance inputs with sample time `dt`.
    ///
    /// # Errors
    /// As [`LinearModel::continuous`], plus [`MpcError::Setting`] for `dt <= 0`.
    pub fn discrete(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        dt: f64,
    ) -> Result<Self> {
        let nx = a.nrows();
        let ny = c.nrows();
        Self::new(
            a,
            b,
            DMatrix::zeros(nx, 0),
            c,
            d,
            DMatrix::zeros(ny, 0),
            Some(dt),
        )
    }

    /// Builds a model with all six matrices.
    ///
    /// # Errors
    /// [`MpcError::Dimension`], [`MpcError::NonFinite`], or [`MpcError::Setting`]
    /// for a non-positive or non-finite `dt`.
    pub fn new(
        a: DMatrix<f64>,
        b: DMatrix<f64>,
        bd: DMatrix<f64>,
        c: DMatrix<f64>,
        d: DMatrix<f64>,
        dd: DMatrix<f64>,
        dt: Option<f64>,
    ) -> Result<Self> {
        let nx = a.nrows();
        let nu = b.ncols();
        let nv = bd.ncols();
        let ny = c.nrows();
        check::shape("A (state matrix)", &a, nx, nx)?;
        check::shape("B (input matrix)", &b, nx, nu)?;
        check::shape("Bd (disturbance matrix)", &bd, nx, nv)?;
        check::shape("C (output matrix)", &c, ny, nx)?;
        check::shape("D (feedthrough matrix)", &d, ny, nu)?;
        check::shape("Dd (disturbance feedthrough)", &dd, ny, nv)?;
        for (name, m) in [
            ("A (state matrix)", &a),
            ("B (input matrix)", &b),
            ("Bd (disturbance matrix)", &bd),
            ("C (output matrix)", &c),
            ("D (feedthrough matrix)", &d),
            ("Dd (disturbance feedthrough)", &dd),
        ] {
            check::finite_matrix(name, m)?;
        }
        if let Some(dt) = dt {
            if !(dt.is_finite() && dt > 0.0) {
                return Err(MpcError::setting(
                    "dt",
                    format!("sample time must be positive and finite, got {dt}"),
                ));
            }
        }
        Ok(LinearModel {
            a,
            b,
            bd,
            c,
            d,
            dd,
            dt,
        })
    }

    /// Number of states.
    pub fn nx(&self) -> usize {
        self.a.nrows()
    }
    /// Number of inputs.
    pub fn nu(&self) -> usize {
        self.b.ncols()
    }
    /// Number of disturbance inputs.
    pub fn nv(&self) -> usize {
        self.bd.ncols()
    }
    /// Number of outputs.
    pub fn ny(&self) -> usize {
        self.c.nrows()
    }
    /// True for a discrete model.
    pub fn is_discrete(&self) -> bool {
        self.dt.is_some()
    }

    /// Replaces the output equation (C, D); Dd becomes zero.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] or [`MpcError::NonFinite`].
    pub fn with_output(self, c: DMatrix<f64>, d: DMatrix<f64>) -> Result<Self> {
        let ny = c.nrows();
        let nv = self.nv();
        Self::new(
            self.a,
            self.b,
            self.bd,
            c,
            d,
            DMatrix::zeros(ny, nv),
            self.dt,
        )
    }

    /// Zero-order-hold discretisation (3.51-3.57) of a continuous model, from
    /// one matrix exponential of the augmented matrix `[[A, B, Bd], [0, 0, 0]]·dt`.
    /// Works for singular `A` (no inverse is formed). `C`, `D` are unchanged.
    ///
    /// ```
    /// use nalgebra::dmatrix;
    /// use recede::model::LinearModel;
    /// // Double integrator: A = [1 dt; 0 1], B = [dt^2/2; dt].
    /// let m = LinearModel::continuous(dmatrix![0.0, 1.0; 0.0, 0.0], dmatrix![0.0; 1.0],
    ///     dmatrix![1.0, 0.0], dmatrix![0.0]).unwrap();
    /// let d = m.zoh(0.1).unwrap();
    /// assert!((d.b[(0, 0)] - 0.005).abs() < 1e-14);
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] if the model is already discrete or `dt <= 0`.
    pub fn zoh(&self, dt: f64) -> Result<LinearModel> {
        self.require_continuous("zoh")?;
        let (nx, nu, nv) = (self.nx(), self.nu(), self.nv());
        let n = nx + nu + nv;
        let mut m = DMatrix::zeros(n, n);
        m.view_mut((0, 0), (nx, nx)).copy_from(&self.a);
        m.view_mut((0, nx), (nx, nu)).copy_from(&self.b);
        m.view_mut((0, nx + nu), (nx, nv)).copy_from(&self.bd);
        m *= dt;
        let e = m.exp();
        let a = e.view((0, 0), (nx, nx)).into_owned();
        let b = e.view((0, nx), (nx, nu)).into_owned();
        let bd = e.view((0, nx + nu), (nx, nv)).into_owned();
        Self::new(
            a,
            b,
            bd,
            self.c.clone(),
            self.d.clone(),
            self.dd.clone(),
            Some(dt),
        )
    }

    /// Forward-Euler discretisation (2.6): `A = I + dt Ac`, `B = dt Bc`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] if the model is already discrete or `dt <= 0`.
    pub fn euler(&self, dt: f64) -> Result<LinearModel> {
        self.require_continuous("euler")?;
        let a = DMatrix::identity(self.nx(), self.nx()) + &self.a * dt;
        Self::new(
            a,
            &self.b * dt,
            &self.bd * dt,
            self.c.clone(),
            self.d.clone(),
            self.dd.clone(),
            Some(dt),
        )
    }

    fn require_continuous(&self, what: &str) -> Result<()> {
        if self.dt.is_some() {
            return Err(MpcError::setting(
                "dt",
                format!("{what}: the model is already discrete"),
            ));
        }
        Ok(())
    }
}

/// Settings of [`linearize`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearizeSettings {
    /// Relative step of the central differences: the step for variable i is
    /// `rel_step * max(|z_i|, 1)`. Default `6e-6` (about the cube root of the
    /// machine epsilon, which balances truncation against round-off for
    /// central differences).
    pub rel_step: f64,
}

impl Default for LinearizeSettings {
    fn default() -> Self {
        LinearizeSettings { rel_step: 6e-6 }
    }
}

/// Numerical linearisation of `model` about `(t, x0, u0, v0)` by central
/// differences with steps scaled to each variable. Returns the continuous
/// model (`A = df/dx`, `B = df/du`, `Bd = df/dv`, `C = dg/dx`, ...); apply
/// [`LinearModel::zoh`] for the `dlinmod` step.
///
/// # Errors
/// [`MpcError::Dimension`] if `x0`, `u0`, `v0` do not match the model,
/// [`MpcError::NonFinite`] if they or the resulting Jacobians are not finite.
pub fn linearize<D: Dynamics + ?Sized>(
    model: &D,
    t: f64,
    x0: &[f64],
    u0: &[f64],
    v0: &[f64],
    settings: LinearizeSettings,
) -> Result<LinearModel> {
    let (nx, nu, nv, ny) = (model.nx(), model.nu(), model.nv(), model.ny());
    check::len("operating state x0", x0, nx)?;
    check::len("operating input u0", u0, nu)?;
    check::len("operating disturbance v0", v0, nv)?;
    check::finite("operating state x0", x0)?;
    check::finite("operating input u0", u0)?;
    check::finite("operating disturbance v0", v0)?;
    if !(settings.rel_step.is_finite() && settings.rel_step > 0.0) {
        return Err(MpcError::setting("rel_step", "must be positive"));
    }
    // Stack z = [x; u; v] and differentiate both f and g against each entry.
    let mut z: Vec<f64> = x0.iter().chain(u0).chain(v0).copied().collect();
    let nz = z.len();
    let mut jf = DMatrix::zeros(nx, nz);
    let mut jg = DMatrix::zeros(ny, nz);
    let (mut fp, mut fm) = (vec![0.0; nx], vec![0.0; nx]);
    let (mut gp, mut gm) = (vec![0.0; ny], vec![0.0; ny]);
    for i in 0..nz {
        let zi = z[i];
        let h = settings.rel_step * zi.abs().max(1.0);
        z[i] = zi + h;
        let hp = z[i] - zi; // the step actually taken, after rounding
        eval(model, t, &z, nx, nu, &mut fp, &mut gp);
        z[i] = zi - h;
        let hm = zi - z[i];
        eval(model, t, &z, nx, nu, &mut fm, &mut gm);
        z[i] = zi;
        let w = hp + hm;
        for r in 0..nx {
            jf[(r, i)] = (fp[r] - fm[r]) / w;
        }
        for r in 0..ny {
            jg[(r, i)] = (gp[r] - gm[r]) / w;
        }
    }
    let cols = |m: &DMatrix<f64>, s: usize, n: usize| m.columns(s, n).into_owned();
    LinearModel::new(
        cols(&jf, 0, nx),
        cols(&jf, nx, nu),
        cols(&jf, nx + nu, nv),
        cols(&jg, 0, nx),
        cols(&jg, nx, nu),
        cols(&jg, nx + nu, nv),
        None,
    )
}

fn eval<D: Dynamics + ?Sized>(
    model: &D,
    t: f64,
    z: &[f64],
    nx: usize,
    nu: usize,
    f: &mut [f64],
    g: &mut [f64],
) {
    let (x, rest) = z.split_at(nx);
    let (u, v) = rest.split_at(nu);
    model.rhs(t, x, u, v, f);
    model.output(t, x, u, v, g);
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::dmatrix;

    #[test]
    fn zoh_of_scalar_system_is_exact() {
        // xdot = -2x + u: A = e^{-2 dt}, B = (1 - e^{-2 dt})/2 (analytic).
        let m =
            LinearModel::continuous(dmatrix![-2.0], dmatrix![1.0], dmatrix![1.0], dmatrix![0.0])
                .unwrap();
        let d = m.zoh(0.3).unwrap();
        let e = (-0.6f64).exp();
        assert!((d.a[(0, 0)] - e).abs() < 1e-14);
        assert!((d.b[(0, 0)] - (1.0 - e) / 2.0).abs() < 1e-14);
    }

    #[test]
    fn dimension_errors_name_the_matrix() {
        let err = LinearModel::continuous(
            dmatrix![0.0, 1.0; 0.0, 0.0],
            dmatrix![0.0; 1.0; 2.0],
            dmatrix![1.0, 0.0],
            dmatrix![0.0],
        )
        .unwrap_err();
        assert!(err.to_string().contains("B (input matrix)"), "{err}");
    }

    #[test]
    fn nan_is_rejected() {
        let err = LinearModel::continuous(
            dmatrix![f64::NAN],
            dmatrix![1.0],
            dmatrix![1.0],
            dmatrix![0.0],
        )
        .unwrap_err();
        assert!(matches!(err, MpcError::NonFinite { .. }));
    }

    #[test]
    fn zoh_rejects_discrete_model() {
        let m = LinearModel::discrete(
            dmatrix![1.0],
            dmatrix![1.0],
            dmatrix![1.0],
            dmatrix![0.0],
            0.1,
        )
        .unwrap();
        assert!(m.zoh(0.1).is_err());
    }
}
