//! The square roots of the stage weights and the limits of the merit
//! function (parts of [`NonlinearMpc`]'s workspace).

use super::*;

/// The square roots of the stage weights as the block-diagonal
/// `Sq = blockdiag(Sq, ..., Sq, Sq_last)` (`l·ny x l·ny`) that `M = [Sq G; ...]`
/// and `b = [Sq E; ...]` need every linearisation.
///
/// The dense products with `Sq` (a `gemv` of 100 x 80 and 20 `gemm`s of
/// views for the swing-up) were a sixth of a control step's instructions.
/// The square roots are usually diagonal: then `Sq x` is an elementwise
/// product with the diagonal; otherwise the non-zero entries of each block
/// are applied. Skipping the zero products changes no sum (beyond the sign
/// of a zero).
pub(crate) struct StageRoots {
    ny: usize,
    /// The diagonal of `Sq` (l·ny), when every block is diagonal.
    diag: Option<Vec<f64>>,
    /// The non-zero entries `(row, col, value)` of the stage block and of
    /// the last one, row by row.
    stage: Vec<(usize, usize, f64)>,
    last: Vec<(usize, usize, f64)>,
}

impl StageRoots {
    pub(crate) fn new(sq: &DMatrix<f64>, sq_last: &DMatrix<f64>, l: usize) -> Self {
        let entries = |a: &DMatrix<f64>| -> Vec<(usize, usize, f64)> {
            (0..a.nrows())
                .flat_map(|r| (0..a.ncols()).map(move |c| (r, c)))
                .filter(|&(r, c)| a[(r, c)] != 0.0)
                .map(|(r, c)| (r, c, a[(r, c)]))
                .collect()
        };
        let (stage, last) = (entries(sq), entries(sq_last));
        let diagonal = stage.iter().chain(&last).all(|&(r, c, _)| r == c);
        let diag = diagonal.then(|| {
            (0..l)
                .flat_map(|i| {
                    let s = if i + 1 == l { sq_last } else { sq };
                    (0..s.nrows()).map(move |r| s[(r, r)])
                })
                .collect()
        });
        StageRoots {
            ny: sq.nrows(),
            diag,
            stage,
            last,
        }
    }

    /// `y = Sq x` (`x`, `y` of l·ny entries).
    pub(crate) fn apply(&self, x: &[f64], y: &mut [f64]) {
        if let Some(d) = &self.diag {
            for ((yi, xi), di) in y.iter_mut().zip(x).zip(d) {
                *yi = di * xi;
            }
            return;
        }
        let ny = self.ny.max(1);
        let n = x.len() / ny;
        for (i, (xi, yi)) in x.chunks_exact(ny).zip(y.chunks_exact_mut(ny)).enumerate() {
            let entries = if i + 1 == n { &self.last } else { &self.stage };
            yi.fill(0.0);
            for &(r, c, a) in entries {
                yi[r] += a * xi[c];
            }
        }
    }
}

/// Input, move and output limits expanded to full vectors (infinite: none).
pub(crate) struct Limits {
    pub(crate) u_min: Vec<f64>,
    pub(crate) u_max: Vec<f64>,
    pub(crate) du_min: Vec<f64>,
    pub(crate) du_max: Vec<f64>,
    pub(crate) y_min: Vec<f64>,
    pub(crate) y_max: Vec<f64>,
}

impl Limits {
    pub(crate) fn new(c: &crate::linear::Constraints, nu: usize, ny: usize) -> Self {
        let pad = |v: &[f64], n: usize, fill: f64| {
            if v.len() == n {
                v.to_vec()
            } else {
                vec![fill; n]
            }
        };
        let inf = f64::INFINITY;
        Limits {
            u_min: pad(&c.u_min, nu, -inf),
            u_max: pad(&c.u_max, nu, inf),
            du_min: pad(&c.du_min, nu, -inf),
            du_max: pad(&c.du_max, nu, inf),
            y_min: pad(&c.y_min, ny, -inf),
            y_max: pad(&c.y_max, ny, inf),
        }
    }

    /// Total (L1) violation of the limits by the plan `u` (m·nu) after
    /// `u_prev` and the prediction `y` (l·ny).
    pub(crate) fn violation(&self, u: &[f64], u_prev: &[f64], y: &[f64]) -> f64 {
        let over = |x: f64, lo: f64, hi: f64| (lo - x).max(0.0) + (x - hi).max(0.0);
        let nu = u_prev.len();
        let ny = self.y_min.len();
        let mut v = 0.0;
        for (i, ui) in u.chunks_exact(nu).enumerate() {
            for j in 0..nu {
                v += over(ui[j], self.u_min[j], self.u_max[j]);
                let before = if i == 0 {
                    u_prev[j]
                } else {
                    u[(i - 1) * nu + j]
                };
                v += over(ui[j] - before, self.du_min[j], self.du_max[j]);
            }
        }
        for yi in y.chunks_exact(ny.max(1)) {
            for ((&y, &lo), &hi) in yi.iter().zip(&self.y_min).zip(&self.y_max) {
                v += over(y, lo, hi);
            }
        }
        v
    }
}
