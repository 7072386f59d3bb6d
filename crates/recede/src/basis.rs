//! Basis functions for the control history (Chapter 4, Appendix C, D.3).
//!
//! The stacked control history `U` (m·nu entries, time-major: entry
//! `i·nu + j` is input j at step i) is approximated as `U = Phi_b c` (4.27)
//! with an `m·nu x n` basis matrix and n coefficients. Per input j there are
//! `n_j` columns that only touch the rows of input j; `n_j = m` is the full
//! space (plain pulses). The families and their grids are those of D.3; see
//! [`raw_columns`] and [`orthonormal_columns`].
//!
//! [`BasisSpec`] is the plain-data description, [`Basis`] the built matrix.
//! [`cost_ratio`] and [`mean_cost_ratio`] reproduce the experiment of
//! Tables 4.1 and 4.2 (eq 4.37).

mod cost_ratio;
mod family;

pub use cost_ratio::{
    cost_ratio, cost_ratio_stats, cost_ratio_with, mean_cost_ratio, CostRatioExperiment, RatioStats,
};
pub use family::{grid, orthonormal_columns, raw_columns};

use crate::check;
use crate::error::{MpcError, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// A family of basis vectors for one input's control history.
///
/// Serialised in snake case: `"pulse"`, `"legendre"`, `"chebyshev"`,
/// `"laguerre"`, `"hermite"`, `"fourier"`, `{"move_blocking": [2, 3, 5]}`.
/// [`FromStr`] accepts the same names, case-insensitively, and
/// `"move_blocking:2,3,5"` for move blocking.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BasisKind {
    /// Unit pulses: the identity, one coefficient per step (needs `n = m`).
    Pulse,
    /// Legendre polynomials on `[-1, 1]` (C.1-C.3).
    Legendre,
    /// Chebyshev polynomials of the first kind on `[-1, 1]` (C.7-C.9).
    Chebyshev,
    /// Laguerre polynomials on `[1/(m-1), 50]` (C.13-C.15).
    Laguerre,
    /// Probabilists' Hermite polynomials on `[-25, 25]` (C.19-C.21).
    Hermite,
    /// Fourier columns `1, sin x, cos x, sin 2x, ...` on `[-pi, pi]`.
    Fourier,
    /// Move blocking: the control is held constant over consecutive blocks of
    /// the given lengths (summing to m); one coefficient per block.
    MoveBlocking(Vec<usize>),
}

impl BasisKind {
    /// True for the four orthogonal-polynomial families.
    ///
    /// ```
    /// use recede::basis::BasisKind;
    /// assert!(BasisKind::Hermite.is_polynomial());
    /// assert!(!BasisKind::Fourier.is_polynomial());
    /// ```
    pub fn is_polynomial(&self) -> bool {
        matches!(
            self,
            BasisKind::Legendre | BasisKind::Chebyshev | BasisKind::Laguerre | BasisKind::Hermite
        )
    }
}

impl fmt::Display for BasisKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let name = match self {
            BasisKind::Pulse => "pulse",
            BasisKind::Legendre => "legendre",
            BasisKind::Chebyshev => "chebyshev",
            BasisKind::Laguerre => "laguerre",
            BasisKind::Hermite => "hermite",
            BasisKind::Fourier => "fourier",
            BasisKind::MoveBlocking(blocks) => {
                let list: Vec<String> = blocks.iter().map(|b| b.to_string()).collect();
                return write!(f, "move_blocking:{}", list.join(","));
            }
        };
        f.write_str(name)
    }
}

impl FromStr for BasisKind {
    type Err = MpcError;

    fn from_str(s: &str) -> Result<Self> {
        let lower = s.trim().to_ascii_lowercase();
        let kind = match lower.as_str() {
            "pulse" => BasisKind::Pulse,
            "legendre" => BasisKind::Legendre,
            "chebyshev" => BasisKind::Chebyshev,
            "laguerre" => BasisKind::Laguerre,
            "hermite" => BasisKind::Hermite,
            "fourier" => BasisKind::Fourier,
            other => {
                let list = other
                    .strip_prefix("move_blocking:")
                    .or_else(|| other.strip_prefix("moveblocking:"))
                    .ok_or_else(|| {
                        MpcError::setting(
                            "basis kind",
                            format!(
                                "unknown basis {s:?}; expected pulse, legendre, chebyshev, laguerre, hermite, fourier or move_blocking:<len>,<len>,..."
                            ),
                        )
                    })?;
                let blocks = list
                    .split(',')
                    .map(|b| b.trim().parse::<usize>())
                    .collect::<std::result::Result<Vec<_>, _>>()
                    .map_err(|e| {
                        MpcError::setting(
                            "move_blocking",
                            format!("bad block length in {s:?}: {e}"),
                        )
                    })?;
                BasisKind::MoveBlocking(blocks)
            }
        };
        Ok(kind)
    }
}

/// How many basis vectors each input gets: one number for all inputs or one
/// per input. Serialised untagged (`5` or `[5, 3]`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum Counts {
    /// The same count for every input.
    Same(usize),
    /// One count per input.
    PerInput(Vec<usize>),
}

/// Description of a basis (plain data; build it with [`Basis::new`]).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct BasisSpec {
    /// The family.
    pub kind: BasisKind,
    /// Basis vectors per input (`n_j`, `1 <= n_j <= m`).
    pub counts: Counts,
    /// Orthonormalise each input's block (default `true`); see
    /// [`orthonormal_columns`]. `false` keeps the raw columns of D.3.
    #[serde(default = "default_true")]
    pub orthonormalize: bool,
}

fn default_true() -> bool {
    true
}

impl BasisSpec {
    /// A basis with `count` vectors of `kind` for every input, orthonormalised.
    ///
    /// ```
    /// use recede::basis::{BasisKind, BasisSpec};
    /// let spec = BasisSpec::new(BasisKind::Legendre, 5);
    /// assert!(spec.orthonormalize);
    /// spec.validate().unwrap();
    /// ```
    pub fn new(kind: BasisKind, count: usize) -> Self {
        BasisSpec {
            kind,
            counts: Counts::Same(count),
            orthonormalize: true,
        }
    }

    /// A basis with `counts[j]` vectors of `kind` for input j, orthonormalised.
    ///
    /// ```
    /// use recede::basis::{BasisKind, BasisSpec};
    /// let spec = BasisSpec::per_input(BasisKind::Chebyshev, vec![4, 2]);
    /// spec.validate().unwrap();
    /// ```
    pub fn per_input(kind: BasisKind, counts: Vec<usize>) -> Self {
        BasisSpec {
            kind,
            counts: Counts::PerInput(counts),
            orthonormalize: true,
        }
    }

    /// Plain pulses (the identity) over a control history of `m` steps.
    ///
    /// ```
    /// use recede::basis::{Basis, BasisSpec};
    /// let b = Basis::new(&BasisSpec::pulses(4), 4, 2).unwrap();
    /// // Columns input-major, rows time-major: a permutation of the pulses.
    /// assert!(b.is_permutation() && !b.is_identity());
    /// assert!(Basis::new(&BasisSpec::pulses(4), 4, 1).unwrap().is_identity());
    /// ```
    pub fn pulses(m: usize) -> Self {
        Self::new(BasisKind::Pulse, m)
    }

    /// Move blocking with the given block lengths (they must sum to m), the
    /// same blocks for every input.
    ///
    /// ```
    /// use recede::basis::{Basis, BasisSpec};
    /// let b = Basis::new(&BasisSpec::move_blocking(vec![1, 2, 3]), 6, 1).unwrap();
    /// assert_eq!(b.n(), 3);
    /// ```
    pub fn move_blocking(blocks: Vec<usize>) -> Self {
        let n = blocks.len();
        Self::new(BasisKind::MoveBlocking(blocks), n)
    }

    /// Returns this spec with the raw (not orthonormalised) columns of D.3.
    ///
    /// ```
    /// use recede::basis::{BasisKind, BasisSpec};
    /// assert!(!BasisSpec::new(BasisKind::Hermite, 5).raw().orthonormalize);
    /// ```
    pub fn raw(mut self) -> Self {
        self.orthonormalize = false;
        self
    }

    /// Checks what can be checked without `m` and `nu`: no zero counts, a
    /// non-empty per-input list, and for move blocking non-empty blocks of
    /// positive length with the count equal to the number of blocks.
    ///
    /// # Errors
    /// [`MpcError::Setting`] naming the field.
    pub fn validate(&self) -> Result<()> {
        let counts: &[usize] = match &self.counts {
            Counts::Same(c) => std::slice::from_ref(c),
            Counts::PerInput(v) if v.is_empty() => {
                return Err(MpcError::setting("counts", "the per-input list is empty"))
            }
            Counts::PerInput(v) => v,
        };
        if let Some(j) = counts.iter().position(|&c| c == 0) {
            return Err(MpcError::setting(
                "counts",
                format!("input {j} has zero basis vectors; every input needs at least one"),
            ));
        }
        if let BasisKind::MoveBlocking(blocks) = &self.kind {
            if blocks.is_empty() || blocks.contains(&0) {
                return Err(MpcError::setting(
                    "move_blocking",
                    format!("blocks must be non-empty with positive lengths, got {blocks:?}"),
                ));
            }
            if let Some(&c) = counts.iter().find(|&&c| c != blocks.len()) {
                return Err(MpcError::setting(
                    "counts",
                    format!(
                        "move blocking with {} blocks has {} coefficients per input, not {c}",
                        blocks.len(),
                        blocks.len()
                    ),
                ));
            }
        }
        Ok(())
    }

    fn counts_for(&self, nu: usize) -> Result<Vec<usize>> {
        match &self.counts {
            Counts::Same(c) => Ok(vec![*c; nu]),
            Counts::PerInput(v) if v.len() == nu => Ok(v.clone()),
            Counts::PerInput(v) => Err(MpcError::dim("basis counts (one per input)", nu, v.len())),
        }
    }
}

/// A built basis: the `m·nu x n` matrix `Phi_b` of (4.27), rows time-major.
///
/// Besides the matrix it keeps its pseudoinverse, so that a control history
/// can be projected onto the basis ([`Basis::project`], the least-squares
/// coefficients of 4.25) without allocating. Nonlinear MPC perturbs the
/// nominal history along the columns ([`Basis::add_column`], 7.29-7.31).
#[derive(Debug, Clone, PartialEq)]
pub struct Basis {
    matrix: DMatrix<f64>,
    /// `Phi_b^+` (n x m·nu): the transpose for orthonormal blocks.
    pinv: DMatrix<f64>,
    identity: bool,
    permutation: bool,
    m: usize,
    nu: usize,
    counts: Vec<usize>,
}

impl Basis {
    /// Builds the basis matrix for a control history of `m` steps and `nu`
    /// inputs. Input j's block (`m x n_j`, from [`orthonormal_columns`] or
    /// [`raw_columns`]) goes into rows `i·nu + j` and columns
    /// `n_0 + ... + n_(j-1) ..`. A count equal to `m` gives the identity
    /// block for every family, as D.3 does (the full space; Fourier columns
    /// could not give it, see [`orthonormal_columns`]).
    ///
    /// ```
    /// use recede::basis::{Basis, BasisKind, BasisSpec};
    /// let b = Basis::new(&BasisSpec::new(BasisKind::Legendre, 3), 10, 2).unwrap();
    /// assert_eq!((b.matrix().nrows(), b.n()), (20, 6));
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] for `m = 0`, `nu = 0`, a count of 0 or above m, a
    /// pulse basis with a count below m, move blocks that do not sum to m,
    /// dependent Fourier columns; [`MpcError::Dimension`] for a per-input
    /// list whose length is not `nu`.
    pub fn new(spec: &BasisSpec, m: usize, nu: usize) -> Result<Basis> {
        spec.validate()?;
        if nu == 0 {
            return Err(MpcError::setting("nu", "a basis needs at least one input"));
        }
        let counts = spec.counts_for(nu)?;
        let n: usize = counts.iter().sum();
        let mut matrix = DMatrix::zeros(m * nu, n);
        let mut col = 0;
        for (j, &nj) in counts.iter().enumerate() {
            let block = if nj == m && m > 0 {
                DMatrix::identity(m, m)
            } else if spec.orthonormalize {
                orthonormal_columns(&spec.kind, m, nj)?
            } else {
                raw_columns(&spec.kind, m, nj)?
            };
            for c in 0..nj {
                for i in 0..m {
                    matrix[(i * nu + j, col + c)] = block[(i, c)];
                }
            }
            col += nj;
        }
        let orthonormal = spec.orthonormalize || counts.iter().all(|&nj| nj == m);
        Basis::from_parts(matrix, m, nu, counts, orthonormal)
    }

    /// Assembles a basis from its matrix; `orthonormal` says the columns are
    /// known to be orthonormal (then `Phi_b^+ = Phi_b'`).
    pub(crate) fn from_parts(
        matrix: DMatrix<f64>,
        m: usize,
        nu: usize,
        counts: Vec<usize>,
        orthonormal: bool,
    ) -> Result<Basis> {
        let pinv = if orthonormal {
            matrix.transpose()
        } else {
            crate::linalg::pinv_of("pseudoinverse of the basis matrix", &matrix)?
        };
        let identity = crate::linalg::is_identity(&matrix);
        let unit = |v: &mut dyn Iterator<Item = f64>| {
            let mut ones = 0;
            for x in v {
                if x == 1.0 {
                    ones += 1;
                } else if x != 0.0 {
                    return false;
                }
            }
            ones == 1
        };
        let permutation = matrix.is_square()
            && matrix.column_iter().all(|c| unit(&mut c.iter().copied()))
            && matrix.row_iter().all(|r| unit(&mut r.iter().copied()));
        Ok(Basis {
            matrix,
            pinv,
            identity,
            permutation,
            m,
            nu,
            counts,
        })
    }

    /// The `m·nu x n` basis matrix.
    pub fn matrix(&self) -> &DMatrix<f64> {
        &self.matrix
    }
    /// Total number of coefficients n.
    pub fn n(&self) -> usize {
        self.matrix.ncols()
    }
    /// Length of the control history m (steps).
    pub fn m(&self) -> usize {
        self.m
    }
    /// Number of inputs.
    pub fn nu(&self) -> usize {
        self.nu
    }
    /// Coefficients per input.
    pub fn counts(&self) -> &[usize] {
        &self.counts
    }
    /// True when the matrix is the identity: from [`Basis::new`], every
    /// count equals m and there is one input.
    pub fn is_identity(&self) -> bool {
        self.identity
    }

    /// True when the matrix is a permutation of the identity: unit pulses in
    /// another order. From [`Basis::new`] that is every count equal to m
    /// (with several inputs the columns are input-major, the rows time-major).
    /// Such a basis spans everything with the same pulses, so a controller
    /// can decide `U` itself.
    pub fn is_permutation(&self) -> bool {
        self.permutation
    }

    /// The pseudoinverse `Phi_b^+` (n x m·nu); the transpose of
    /// [`Basis::matrix`] when the blocks are orthonormal.
    pub fn pseudo_inverse(&self) -> &DMatrix<f64> {
        &self.pinv
    }

    /// Column `h` of the basis matrix (m·nu entries, time-major): the
    /// direction of coefficient `h` in control-history space, `None` if
    /// `h >= n`.
    pub fn column(&self, h: usize) -> Option<&[f64]> {
        let rows = self.matrix.nrows();
        (h < self.n()).then(|| &self.matrix.as_slice()[h * rows..(h + 1) * rows])
    }

    /// Adds `scale` times column `h` to the control history `u` (length
    /// m·nu) without allocating: the perturbed history `Ubar + eps·Phi_b e_h`
    /// of nonlinear MPC (7.29-7.31).
    ///
    /// ```
    /// use recede::basis::{Basis, BasisKind, BasisSpec};
    /// let b = Basis::new(&BasisSpec::new(BasisKind::Legendre, 2), 4, 1).unwrap();
    /// let mut u = vec![0.0; 4];
    /// b.add_column(0, 2.0, &mut u).unwrap();
    /// // Column 0 is the constant 1/sqrt(4).
    /// assert!(u.iter().all(|&v| (v - 1.0).abs() < 1e-15));
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Setting`] if `h >= n`, [`MpcError::Dimension`] if `u` is
    /// not m·nu long.
    pub fn add_column(&self, h: usize, scale: f64, u: &mut [f64]) -> Result<()> {
        let rows = self.matrix.nrows();
        if u.len() != rows {
            return Err(MpcError::dim("control history U", rows, u.len()));
        }
        let n = self.n();
        let col = self.column(h).ok_or_else(|| {
            MpcError::setting(
                "basis column",
                format!("column {h} does not exist; the basis has n = {n} columns"),
            )
        })?;
        for (ui, &p) in u.iter_mut().zip(col) {
            *ui += scale * p;
        }
        Ok(())
    }

    /// Writes the least-squares coefficients `c = Phi_b^+ U` (4.25) of the
    /// control history `u` (length m·nu) into `coeffs` (length n) without
    /// allocating; `Phi_b c` is then the projection of `u` onto the basis
    /// (4.26). Used to warm-start a solver from a shifted history.
    ///
    /// ```
    /// use recede::basis::{Basis, BasisKind, BasisSpec};
    /// let b = Basis::new(&BasisSpec::new(BasisKind::Chebyshev, 2), 5, 1).unwrap();
    /// // A straight line lies in the span of degrees 0 and 1: projected exactly.
    /// let u = [1.0, 2.0, 3.0, 4.0, 5.0];
    /// let (mut c, mut back) = ([0.0; 2], [0.0; 5]);
    /// b.project(&u, &mut c).unwrap();
    /// b.expand(&c, &mut back).unwrap();
    /// assert!(u.iter().zip(&back).all(|(a, b)| (a - b).abs() < 1e-12));
    /// ```
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `u` is not m·nu or `coeffs` not n long.
    pub fn project(&self, u: &[f64], coeffs: &mut [f64]) -> Result<()> {
        check::len("control history U", u, self.matrix.nrows())?;
        if coeffs.len() != self.n() {
            return Err(MpcError::dim("basis coefficients", self.n(), coeffs.len()));
        }
        coeffs.fill(0.0);
        let n = self.n();
        let data = self.pinv.as_slice();
        for (j, &uj) in u.iter().enumerate() {
            let col = &data[j * n..(j + 1) * n];
            for (ci, &p) in coeffs.iter_mut().zip(col) {
                *ci += p * uj;
            }
        }
        Ok(())
    }

    /// Writes `U = Phi_b c` into `out` (length m·nu) without allocating.
    ///
    /// # Errors
    /// [`MpcError::Dimension`] if `coeffs` is not n long or `out` not m·nu.
    pub fn expand(&self, coeffs: &[f64], out: &mut [f64]) -> Result<()> {
        check::len("basis coefficients", coeffs, self.n())?;
        if out.len() != self.matrix.nrows() {
            return Err(MpcError::dim(
                "control history U",
                self.matrix.nrows(),
                out.len(),
            ));
        }
        if self.is_identity() {
            out.copy_from_slice(coeffs);
            return Ok(());
        }
        out.fill(0.0);
        let rows = self.matrix.nrows();
        let data = self.matrix.as_slice();
        let mut col = 0;
        for (j, &nj) in self.counts.iter().enumerate() {
            for &c in &coeffs[col..col + nj] {
                let column = &data[col * rows..(col + 1) * rows];
                for i in 0..self.m {
                    out[i * self.nu + j] += column[i * self.nu + j] * c;
                }
                col += 1;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
