//! The cost-ratio experiment of Tables 4.1 and 4.2 (eq 4.35-4.37): how much
//! the optimal unconstrained cost grows when the control history is
//! restricted to a basis.

use super::{Basis, BasisKind, BasisSpec};
use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// The experiment of Tables 4.1 and 4.2 as plain data: `draws` tracking
/// errors `E ~ U[0, 1]^m` from a ChaCha8 generator seeded with `seed`, a
/// basis of `round(fraction·m)` vectors of `kind`, and the mean over the
/// draws of `J(Phi_b c*) / J(U*)` (see [`cost_ratio`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CostRatioExperiment {
    /// The basis family. Default Legendre.
    pub kind: BasisKind,
    /// Length of the control history m. Default 20.
    pub m: usize,
    /// Basis vectors as a fraction of m (n = round(fraction·m)). Default 0.5.
    pub fraction: f64,
    /// Number of random tracking errors. Default 500 (the thesis).
    pub draws: usize,
    /// Seed of the ChaCha8 generator. Default 0.
    pub seed: u64,
    /// Orthonormalise the basis (default `true`). With `false` the raw D.3
    /// columns go into a pseudoinverse with MATLAB's default tolerance
    /// `max(size(A))·eps·norm(A)`, which is what the thesis computed.
    pub orthonormalize: bool,
}

impl Default for CostRatioExperiment {
    fn default() -> Self {
        CostRatioExperiment {
            kind: BasisKind::Legendre,
            m: 20,
            fraction: 0.5,
            draws: 500,
            seed: 0,
            orthonormalize: true,
        }
    }
}

impl CostRatioExperiment {
    /// The number of basis vectors, `round(fraction·m)`.
    pub fn count(&self) -> usize {
        (self.fraction * self.m as f64).round() as usize
    }

    /// Checks `m >= 1`, `0 < fraction <= 1`, `draws >= 1` and
    /// `1 <= count() <= m`.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        if self.m == 0 {
            return Err(MpcError::setting("m", "must be at least 1"));
        }
        if !(self.fraction > 0.0 && self.fraction <= 1.0) {
            return Err(MpcError::setting(
                "fraction",
                format!("must lie in (0, 1], got {}", self.fraction),
            ));
        }
        if self.draws == 0 {
            return Err(MpcError::setting("draws", "must be at least 1"));
        }
        if self.count() == 0 {
            return Err(MpcError::setting(
                "fraction",
                format!("round({}·{}) = 0 basis vectors", self.fraction, self.m),
            ));
        }
        Ok(())
    }

    /// Runs the experiment and returns the mean ratio.
    ///
    /// ```
    /// use recede::basis::{BasisKind, CostRatioExperiment};
    /// let exp = CostRatioExperiment { kind: BasisKind::Chebyshev, draws: 50, ..Default::default() };
    /// let r = exp.run().unwrap();
    /// assert!(r > 1.0 && r < 1.5);
    /// ```
    ///
    /// # Errors
    /// As [`CostRatioExperiment::validate`] and [`Basis::new`].
    pub fn run(&self) -> Result<f64> {
        Ok(self.stats()?.mean)
    }

    /// Runs the experiment and returns the statistics of the ratio over the
    /// draws (mean, standard deviation, extremes).
    ///
    /// ```
    /// use recede::basis::{BasisKind, CostRatioExperiment};
    /// let s = CostRatioExperiment { kind: BasisKind::Legendre, draws: 200, ..Default::default() }
    ///     .stats()
    ///     .unwrap();
    /// assert!(s.min >= 1.0 && s.min <= s.mean && s.mean <= s.max);
    /// ```
    ///
    /// # Errors
    /// As [`CostRatioExperiment::run`].
    pub fn stats(&self) -> Result<RatioStats> {
        self.validate()?;
        let mut spec = BasisSpec::new(self.kind.clone(), self.count());
        spec.orthonormalize = self.orthonormalize;
        let ops = CostOperators::new(&spec, self.m)?;
        Ok(ops.stats(self.draws, self.seed))
    }
}

/// Statistics of the cost ratio over a set of random tracking errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RatioStats {
    /// Number of draws.
    pub draws: usize,
    /// Mean ratio (the entry of Tables 4.1 / 4.2).
    pub mean: f64,
    /// Sample standard deviation of one draw's ratio (0 for a single draw).
    pub std_dev: f64,
    /// Smallest ratio seen.
    pub min: f64,
    /// Largest ratio seen.
    pub max: f64,
}

impl RatioStats {
    /// Standard error of a mean over `draws` draws, `std_dev / sqrt(draws)`:
    /// how far a `draws`-draw mean typically is from the true mean.
    pub fn standard_error(&self, draws: usize) -> f64 {
        self.std_dev / (draws.max(1) as f64).sqrt()
    }
}

/// The statistics of `J(Phi_b c*) / J(U*)` (as in [`cost_ratio`]) over
/// `draws` tracking errors `E ~ U[0, 1]^m` (ChaCha8 seeded with `seed`) for
/// any single-input `m x n` basis matrix `phi`, e.g. a variant of a family
/// on another grid.
///
/// ```
/// use recede::basis::{cost_ratio_stats, orthonormal_columns, BasisKind};
/// let phi = orthonormal_columns(&BasisKind::Legendre, 20, 10).unwrap();
/// let s = cost_ratio_stats(&phi, 100, 0).unwrap();
/// assert!(s.mean > 1.1 && s.mean < 1.3);
/// ```
///
/// # Errors
/// [`MpcError::Setting`] for an empty matrix, zero draws or more columns than
/// rows; [`MpcError::NonFinite`] for NaN or infinite entries.
pub fn cost_ratio_stats(phi: &DMatrix<f64>, draws: usize, seed: u64) -> Result<RatioStats> {
    let (m, n) = phi.shape();
    if m == 0 || n == 0 || n > m {
        return Err(MpcError::setting(
            "basis matrix",
            format!("need 1 <= n <= m columns, got an {m} x {n} matrix"),
        ));
    }
    if draws == 0 {
        return Err(MpcError::setting("draws", "must be at least 1"));
    }
    check::finite_matrix("basis matrix", phi)?;
    Ok(CostOperators::from_matrix(phi)?.stats(draws, seed))
}

/// The ratio `J(Phi_b c*) / J(U*)` for one tracking error `e` (length m)
/// with the data of (4.37): `Theta` the m x m lower-triangular matrix of
/// ones, `Lambda = I`, `Q = R = I`, so `J(U) = ||Theta U - E||^2 + ||U||^2`.
/// `U* = [Theta; I]^+ [E; 0]` and `c* = [Theta Phi_b; Phi_b]^+ [E; 0]`
/// (4.33), both by an SVD pseudoinverse (H is never formed). The basis is
/// `n` vectors of `kind`, orthonormalised; see [`cost_ratio_with`] for raw
/// columns. `E = 0` gives 1.
///
/// ```
/// use recede::basis::{cost_ratio, BasisKind};
/// let e = vec![0.5; 10];
/// let r = cost_ratio(&BasisKind::Legendre, 10, 10, &e).unwrap();
/// assert!((r - 1.0).abs() < 1e-9);
/// ```
///
/// # Errors
/// [`MpcError::Dimension`] if `e` is not m long, [`MpcError::NonFinite`] for
/// NaN or infinite entries, and as [`Basis::new`].
pub fn cost_ratio(kind: &BasisKind, m: usize, n: usize, e: &[f64]) -> Result<f64> {
    cost_ratio_with(&BasisSpec::new(kind.clone(), n), m, e)
}

/// [`cost_ratio`] for any single-input [`BasisSpec`], e.g. raw columns
/// (`orthonormalize = false`), which go into the pseudoinverse with MATLAB's
/// default tolerance `max(size(A))·eps·norm(A)` as in the thesis.
///
/// ```
/// use recede::basis::{cost_ratio_with, BasisKind, BasisSpec};
/// let e: Vec<f64> = (0..20).map(|i| (i as f64 * 0.37).fract()).collect();
/// let spec = BasisSpec::new(BasisKind::Hermite, 10).raw();
/// assert!(cost_ratio_with(&spec, 20, &e).unwrap() >= 1.0);
/// ```
///
/// # Errors
/// As [`cost_ratio`].
pub fn cost_ratio_with(spec: &BasisSpec, m: usize, e: &[f64]) -> Result<f64> {
    let ops = CostOperators::new(spec, m)?;
    check::len("tracking error E", e, m)?;
    check::finite("tracking error E", e)?;
    let mut work = vec![0.0; m];
    Ok(ops.ratio(e, &mut work))
}

/// The mean of [`cost_ratio`] over `draws` tracking errors `E ~ U[0, 1]^m`
/// (ChaCha8 seeded with `seed`), with `n = round(frac·m)` orthonormalised
/// vectors of `kind`: one entry of Tables 4.1 / 4.2. For raw columns use
/// [`CostRatioExperiment`].
///
/// ```
/// use recede::basis::{mean_cost_ratio, BasisKind};
/// let r = mean_cost_ratio(&BasisKind::Fourier, 20, 0.75, 100, 0).unwrap();
/// assert!(r > 1.0 && r < 1.2);
/// ```
///
/// # Errors
/// As [`CostRatioExperiment::run`].
pub fn mean_cost_ratio(
    kind: &BasisKind,
    m: usize,
    frac: f64,
    draws: usize,
    seed: u64,
) -> Result<f64> {
    CostRatioExperiment {
        kind: kind.clone(),
        m,
        fraction: frac,
        draws,
        seed,
        orthonormalize: true,
    }
    .run()
}

/// The two optimal control histories as linear maps of E:
/// `U* = K_full E`, `Phi_b c* = K_basis E`.
pub(crate) struct CostOperators {
    k_full: DMatrix<f64>,
    k_basis: DMatrix<f64>,
}

impl CostOperators {
    fn new(spec: &BasisSpec, m: usize) -> Result<Self> {
        let basis = Basis::new(spec, m, 1)?;
        Self::from_matrix(basis.matrix())
    }

    /// From any single-input `m x n` basis matrix.
    pub(crate) fn from_matrix(phi: &DMatrix<f64>) -> Result<Self> {
        let m = phi.nrows();
        // Theta (4.37): lower-triangular ones.
        let theta = DMatrix::from_fn(m, m, |i, j| if j <= i { 1.0 } else { 0.0 });
        let mut full = DMatrix::zeros(2 * m, m);
        full.view_mut((0, 0), (m, m)).copy_from(&theta);
        full.view_mut((m, 0), (m, m)).fill_with_identity();
        let n = phi.ncols();
        let mut reduced = DMatrix::zeros(2 * m, n);
        reduced.view_mut((0, 0), (m, n)).copy_from(&(&theta * phi));
        reduced.view_mut((m, 0), (m, n)).copy_from(phi);
        let k_full = crate::linalg::pinv_of("cost-ratio least-squares matrix (full)", &full)?
            .columns(0, m)
            .into_owned();
        let k_basis = phi
            * crate::linalg::pinv_of("cost-ratio least-squares matrix (basis)", &reduced)?
                .columns(0, m);
        Ok(CostOperators { k_full, k_basis })
    }

    /// Statistics over `draws` seeded draws of `E ~ U[0, 1]^m` (Welford's
    /// running mean and variance).
    fn stats(&self, draws: usize, seed: u64) -> RatioStats {
        let m = self.k_full.nrows();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut e = vec![0.0; m];
        let mut work = vec![0.0; m];
        let (mut mean, mut m2) = (0.0, 0.0);
        let (mut min, mut max) = (f64::INFINITY, f64::NEG_INFINITY);
        for k in 0..draws {
            for ei in e.iter_mut() {
                *ei = rng.random::<f64>();
            }
            let r = self.ratio(&e, &mut work);
            let d = r - mean;
            mean += d / (k + 1) as f64;
            m2 += d * (r - mean);
            min = min.min(r);
            max = max.max(r);
        }
        let std_dev = if draws > 1 {
            (m2 / (draws - 1) as f64).sqrt()
        } else {
            0.0
        };
        RatioStats {
            draws,
            mean,
            std_dev,
            min,
            max,
        }
    }

    /// `J(K_basis E) / J(K_full E)`; `work` has length m.
    pub(crate) fn ratio(&self, e: &[f64], work: &mut [f64]) -> f64 {
        let jb = cost(&self.k_basis, e, work);
        let jf = cost(&self.k_full, e, work);
        if jf == 0.0 && jb == 0.0 {
            1.0
        } else {
            jb / jf
        }
    }
}

/// `J(U) = ||Theta U - E||^2 + ||U||^2` at `U = K E` (Theta U is a running sum).
fn cost(k: &DMatrix<f64>, e: &[f64], u: &mut [f64]) -> f64 {
    let m = e.len();
    u.fill(0.0);
    for (j, &ej) in e.iter().enumerate() {
        let col = &k.as_slice()[j * m..(j + 1) * m];
        for (ui, &kij) in u.iter_mut().zip(col) {
            *ui += kij * ej;
        }
    }
    let (mut running, mut j) = (0.0, 0.0);
    for (&ui, &ei) in u.iter().zip(e) {
        running += ui;
        j += (running - ei).powi(2) + ui * ui;
    }
    j
}
