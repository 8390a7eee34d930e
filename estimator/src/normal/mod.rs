//! The streaming normal-equation accumulator (docs/spec.md §5; the paper's "row-by-row
//! normalisation", eqs. 16-25).
//!
//! Each residual row `r` with Jacobian row `j` and weight `w` is folded into
//! `N += w jᵀj`, `b += w jᵀr`, `Σ w r²`, so the state is `n(n+1)/2 + n + 2` numbers however
//! many observations pass. Accumulators of disjoint batches add (`merge`), and the state is
//! serde so a long run can checkpoint and resume.
//!
//! Sign convention: the residual is `r = model − measurement` and the Gauss-Newton step
//! solves `N Δ = −b`.

mod diagnose;

use faer::{Mat, Side};
use serde::{Deserialize, Serialize};

use crate::diagnostics::Diagnostics;
use crate::error::{EstimationError, SingularNormals};
use crate::params::Parameter;

/// Dense symmetric normal equations of `n` parameters.
///
/// Only the upper triangle (row ≤ column) of `N` is updated while folding; `matrix()`
/// returns the symmetric whole.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "NormalState")]
pub struct NormalEquations {
    pub(crate) n: usize,
    /// Row-major n×n; upper triangle valid.
    pub(crate) ata: Vec<f64>,
    pub(crate) atb: Vec<f64>,
    pub(crate) rtr: f64,
    /// Observations folded (an observation may give several rows).
    pub(crate) observations: u64,
    /// Residual rows folded.
    pub(crate) rows: u64,
}

/// [`NormalEquations::add_row`] for `N` parameters (`NN = N²`, separate because stable Rust
/// cannot compute it from `N`): the loops unroll and every index is a constant.
#[inline(always)]
fn add_row_fixed<const N: usize, const NN: usize>(
    ata: &mut [f64; NN],
    atb: &mut [f64; N],
    j: &[f64; N],
    r: f64,
    w: f64,
) {
    for a in 0..N {
        let wja = w * j[a];
        for b in a..N {
            ata[a * N + b] += wja * j[b];
        }
        atb[a] += wja * r;
    }
}

/// The serialised form, validated on load so that a damaged checkpoint is an error rather
/// than a panic at the next fold.
#[derive(Deserialize)]
struct NormalState {
    n: usize,
    ata: Vec<f64>,
    atb: Vec<f64>,
    rtr: f64,
    observations: u64,
    rows: u64,
}

impl TryFrom<NormalState> for NormalEquations {
    type Error = String;

    fn try_from(s: NormalState) -> Result<Self, String> {
        if s.ata.len() != s.n * s.n || s.atb.len() != s.n {
            return Err(format!(
                "normal equations of n = {} need {} matrix entries and {} rhs entries, found {} and {}",
                s.n,
                s.n * s.n,
                s.n,
                s.ata.len(),
                s.atb.len()
            ));
        }
        Ok(Self {
            n: s.n,
            ata: s.ata,
            atb: s.atb,
            rtr: s.rtr,
            observations: s.observations,
            rows: s.rows,
        })
    }
}

impl NormalEquations {
    pub fn new(n: usize) -> Self {
        Self {
            n,
            ata: vec![0.0; n * n],
            atb: vec![0.0; n],
            rtr: 0.0,
            observations: 0,
            rows: 0,
        }
    }

    pub fn dim(&self) -> usize {
        self.n
    }

    pub fn observations(&self) -> u64 {
        self.observations
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Σ w r² of the folded rows (twice the least-squares cost).
    pub fn rtr(&self) -> f64 {
        self.rtr
    }

    /// Σ w jᵀ r.
    pub fn rhs(&self) -> &[f64] {
        &self.atb
    }

    /// Reduction of the cost `Σ w r²` that the linear model `r + JΔ` predicts for `step`:
    /// `−(2 bᵀΔ + ΔᵀNΔ)` (Levenberg–Marquardt's gain ratio, Gauss-Newton's stopping rule).
    pub fn predicted_reduction(&self, step: &[f64]) -> f64 {
        let dim = self.dim();
        let b = self.rhs();
        let mut quad = 0.0;
        let mut lin = 0.0;
        for a in 0..dim {
            lin += b[a] * step[a];
            let row: f64 = step
                .iter()
                .enumerate()
                .map(|(c, s)| self.get(a, c) * s)
                .sum();
            quad += step[a] * row;
        }
        -(2.0 * lin + quad)
    }

    /// Fold one residual row: `j` has `n` entries.
    #[inline]
    pub fn add_row(&mut self, j: &[f64], r: f64, w: f64) {
        debug_assert_eq!(j.len(), self.n);
        // Small problems (the external step has 3 parameters) are dominated by loop and
        // bounds-check overhead in the general fold; sizes known at compile time unroll.
        macro_rules! fixed {
            ($n:literal, $nn:literal) => {
                if let (Ok(ata), Ok(atb), Ok(j)) = (
                    <&mut [f64; $nn]>::try_from(self.ata.as_mut_slice()),
                    <&mut [f64; $n]>::try_from(self.atb.as_mut_slice()),
                    <&[f64; $n]>::try_from(j),
                ) {
                    add_row_fixed::<$n, $nn>(ata, atb, j, r, w);
                    self.rtr += w * r * r;
                    self.rows += 1;
                    return;
                }
            };
        }
        match self.n {
            1 => fixed!(1, 1),
            2 => fixed!(2, 4),
            3 => fixed!(3, 9),
            4 => fixed!(4, 16),
            5 => fixed!(5, 25),
            6 => fixed!(6, 36),
            _ => {}
        }
        let n = self.n;
        for a in 0..n {
            let wja = w * j[a];
            if wja == 0.0 {
                continue;
            }
            let row = &mut self.ata[a * n + a..a * n + n];
            for (dst, &jb) in row.iter_mut().zip(&j[a..]) {
                *dst += wja * jb;
            }
            self.atb[a] += wja * r;
        }
        self.rtr += w * r * r;
        self.rows += 1;
    }

    /// Count one observation (call once per observation, after its rows).
    #[inline]
    pub fn count_observation(&mut self) {
        self.observations += 1;
    }

    /// Add a symmetric block `n_add` (full, row-major, n×n), right-hand side and cost, as
    /// produced by an elimination step (Schur complement) or a specialised accumulator.
    pub fn add_dense(&mut self, n_add: &[f64], b_add: &[f64], rtr_add: f64) {
        let n = self.n;
        for a in 0..n {
            for b in a..n {
                self.ata[a * n + b] += n_add[a * n + b];
            }
            self.atb[a] += b_add[a];
        }
        self.rtr += rtr_add;
    }

    /// Add the counts of rows/observations folded elsewhere (used with `add_dense`).
    pub fn add_counts(&mut self, observations: u64, rows: u64) {
        self.observations += observations;
        self.rows += rows;
    }

    /// Add a prior `info · (x − x_prior)²` on parameter `i`: a diagonal term and its rhs.
    pub fn add_prior(&mut self, i: usize, info: f64, offset: f64) {
        self.ata[i * self.n + i] += info;
        self.atb[i] += info * offset;
        self.rtr += info * offset * offset;
    }

    /// Exponential forgetting (docs/spec.md §15 "Tracking"): every sum times `lambda`, the
    /// counts kept, so older rows weigh `lambda` per batch less than the next one's.
    pub fn forget(&mut self, lambda: f64) {
        self.ata.iter_mut().for_each(|v| *v *= lambda);
        self.atb.iter_mut().for_each(|v| *v *= lambda);
        self.rtr *= lambda;
    }

    /// Add another accumulator over a disjoint batch.
    pub fn merge(&mut self, other: &NormalEquations) -> Result<(), EstimationError> {
        if other.n != self.n {
            return Err(EstimationError::InvalidInput(format!(
                "cannot merge normal equations of {} and {} parameters",
                self.n, other.n
            )));
        }
        for (a, b) in self.ata.iter_mut().zip(&other.ata) {
            *a += b;
        }
        for (a, b) in self.atb.iter_mut().zip(&other.atb) {
            *a += b;
        }
        self.rtr += other.rtr;
        self.observations += other.observations;
        self.rows += other.rows;
        Ok(())
    }

    /// The symmetric normal matrix.
    pub fn matrix(&self) -> nalgebra::DMatrix<f64> {
        let n = self.n;
        nalgebra::DMatrix::from_fn(n, n, |a, b| {
            if a <= b {
                self.ata[a * n + b]
            } else {
                self.ata[b * n + a]
            }
        })
    }

    /// Entry (a, b) of the symmetric matrix.
    pub fn get(&self, a: usize, b: usize) -> f64 {
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.ata[a * self.n + b]
    }

    /// Jacobi scaling `1/sqrt(N_ii)` used for factorisation and the scaled condition number;
    /// a zero diagonal keeps scale 1 so it shows up as a zero eigenvalue.
    pub fn jacobi_scales(&self) -> Vec<f64> {
        jacobi_scales(self.n, |i| self.get(i, i))
    }

    /// Solve `N x = rhs` by Cholesky of the Jacobi-scaled matrix. `damping` multiplies the
    /// diagonal by `1 + damping` (Levenberg–Marquardt in Marquardt's scaled form; 0 for
    /// Gauss-Newton); a zero diagonal (a parameter with no effect at this iterate) gets
    /// `damping` added instead. A matrix that is not numerically positive definite, or whose scaled
    /// condition number exceeds `1e14`, is an error carrying diagnostics.
    pub fn solve_rhs(
        &self,
        rhs: &[f64],
        damping: f64,
        params: &[Parameter],
    ) -> Result<Vec<f64>, EstimationError> {
        let n = self.n;
        if rhs.len() != n {
            return Err(EstimationError::InvalidInput(format!(
                "right-hand side has {} entries for {} parameters",
                rhs.len(),
                n
            )));
        }
        if n == 0 {
            return Ok(vec![]);
        }
        scaled_cholesky_solve(n, |a, b| self.get(a, b), damping, 1, |i, _| rhs[i]).ok_or_else(
            || {
                EstimationError::Singular(Box::new(SingularNormals {
                    diagnostics: Diagnostics::from_normals(self, params, None),
                }))
            },
        )
    }

    /// The Gauss-Newton step `Δ = −N⁻¹ b` (optionally damped).
    pub fn step(&self, damping: f64, params: &[Parameter]) -> Result<Vec<f64>, EstimationError> {
        let neg: Vec<f64> = self.atb.iter().map(|v| -v).collect();
        self.solve_rhs(&neg, damping, params)
    }

    /// `N⁻¹` (the unscaled formal covariance of a unit-weight problem), by Cholesky.
    pub fn inverse(&self, params: &[Parameter]) -> Result<nalgebra::DMatrix<f64>, EstimationError> {
        let n = self.n;
        let mut inv = nalgebra::DMatrix::zeros(n, n);
        let mut e = vec![0.0; n];
        for k in 0..n {
            e.iter_mut().for_each(|v| *v = 0.0);
            e[k] = 1.0;
            let col = self.solve_rhs(&e, 0.0, params)?;
            for i in 0..n {
                inv[(i, k)] = col[i];
            }
        }
        Ok(inv)
    }
}

/// Jacobi scaling `1/sqrt(d_i)` of a symmetric matrix with diagonal `diag`; a zero (or
/// non-finite) diagonal keeps scale 1 so it shows up as a zero eigenvalue.
pub(crate) fn jacobi_scales(n: usize, diag: impl Fn(usize) -> f64) -> Vec<f64> {
    (0..n)
        .map(|i| {
            let d = diag(i);
            if d > 0.0 && d.is_finite() {
                1.0 / d.sqrt()
            } else {
                1.0
            }
        })
        .collect()
}

/// Solve `A X = B` for the symmetric `n × n` matrix `a(i, j)` and the `cols` right-hand
/// sides `b(i, col)`, by Cholesky of the Jacobi-scaled matrix; `X` column-major. The one
/// factorisation and rank rule of every accumulator ([`NormalEquations`] and
/// [`crate::block::SharedBlockNormals`]).
///
/// `damping` multiplies the scaled diagonal (1) by `1 + damping` (Marquardt); a zero
/// diagonal gets `damping` added instead, so a parameter the data do not see at this iterate
/// can still be stepped. `None` when the matrix is not finite, not numerically positive
/// definite, or (undamped) its scaled pivots spread by more than `1e14`, or the solution is
/// not finite.
pub(crate) fn scaled_cholesky_solve(
    n: usize,
    a: impl Fn(usize, usize) -> f64,
    damping: f64,
    cols: usize,
    b: impl Fn(usize, usize) -> f64,
) -> Option<Vec<f64>> {
    let s = jacobi_scales(n, |i| a(i, i));
    let m = Mat::from_fn(n, n, |i, j| {
        let v = a(i, j) * s[i] * s[j];
        if i == j && damping != 0.0 {
            if v > 0.0 {
                v * (1.0 + damping)
            } else {
                v + damping
            }
        } else {
            v
        }
    });
    if !(0..n).all(|i| (0..n).all(|k| m[(i, k)].is_finite())) {
        return None;
    }
    let llt = m.llt(Side::Lower).ok()?;
    // Cholesky succeeds on matrices that are positive definite only by rounding; check
    // the pivots' spread so a rank-deficient problem is an error, not a huge number.
    let l = llt.L();
    let mut dmin = f64::INFINITY;
    let mut dmax = 0.0f64;
    for i in 0..n {
        let d = l[(i, i)] * l[(i, i)];
        dmin = dmin.min(d);
        dmax = dmax.max(d);
    }
    if damping == 0.0 && (dmin <= 0.0 || dmax / dmin > 1e14) {
        return None;
    }
    let mut rhs = Mat::from_fn(n, cols, |i, c| b(i, c) * s[i]);
    use faer::linalg::solvers::Solve;
    llt.solve_in_place(rhs.as_mut());
    let mut x = vec![0.0; n * cols];
    for c in 0..cols {
        for i in 0..n {
            x[c * n + i] = rhs[(i, c)] * s[i];
        }
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}
