//! The shared-design-row accumulator (docs/spec.md §4 "Internal step", §5).
//!
//! When every observation gives `K` residual rows that share one design row `m` (each row
//! `k` depends only on its own block of coefficients, through the same `m`: the internal
//! polynomial of eq. 15, where `tx` and `ty` use the same ten monomials), the `K·m × K·m`
//! normal matrix is block diagonal with `K` identical blocks `Σ w m mᵀ`. This accumulator
//! keeps that one block (upper triangle, packed), the `K` right-hand sides `Σ w m r_k`,
//! `Σ w r²` and the counts: for `m = 10, K = 2` that is 55 + 20 multiply-adds per
//! observation instead of the 210 + 20 of the general 20×20 fold, and one 10×10 Cholesky
//! instead of a 20×20 one.
//!
//! Conventions are those of [`NormalEquations`]: `r` is the residual row
//! `model − measurement`, the step solves `N Δ = −b`, parameters are ordered output-major
//! (all coefficients of output 0, then of output 1, ...), and
//! [`SharedBlockNormals::to_normal_equations`] gives exactly what the general path folds.

use serde::{Deserialize, Serialize};

use crate::diagnostics::Diagnostics;
use crate::error::{EstimationError, SingularNormals};
use crate::normal::{scaled_cholesky_solve, NormalEquations};
use crate::params::Parameter;

/// Σ w m mᵀ (one block), K right-hand sides, Σ w r² and counts.
///
/// In memory, row `a` of the block is stored from column `4⌊a/4⌋` to a padded width
/// `P = 4⌈m/4⌉`, so every row update is whole 4-wide vectors (the entries left of the
/// diagonal and right of `m` are scratch, never read); the serialised form is the packed
/// upper triangle.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(try_from = "SharedBlockState", into = "SharedBlockState")]
pub struct SharedBlockNormals {
    m: usize,
    k: usize,
    /// `m × P`, row-major, valid where column ≥ row.
    block: Vec<f64>,
    /// Σ w m r_k, `k × P`, output-major.
    rhs: Vec<f64>,
    rtr: f64,
    observations: u64,
    rows: u64,
    /// The CPU has AVX2 (checked once, at construction).
    wide: bool,
}

/// The serialised form: packed upper triangle, row-major ((0,0) (0,1) … (m−1,m−1)), and
/// `k·m` right-hand sides. Validated on load so a damaged checkpoint is an error, not a
/// panic at the next fold.
#[derive(Serialize, Deserialize)]
struct SharedBlockState {
    m: usize,
    k: usize,
    block: Vec<f64>,
    rhs: Vec<f64>,
    rtr: f64,
    observations: u64,
    rows: u64,
}

fn padded(m: usize) -> usize {
    m.div_ceil(4) * 4
}

fn wide_cpu() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

impl TryFrom<SharedBlockState> for SharedBlockNormals {
    type Error = String;

    fn try_from(s: SharedBlockState) -> Result<Self, String> {
        if s.block.len() != s.m * (s.m + 1) / 2 || s.rhs.len() != s.m * s.k {
            return Err(format!(
                "shared-block normals of m = {}, K = {} need {} block and {} rhs entries, found {} and {}",
                s.m,
                s.k,
                s.m * (s.m + 1) / 2,
                s.m * s.k,
                s.block.len(),
                s.rhs.len()
            ));
        }
        let mut out = SharedBlockNormals::new(s.m, s.k);
        let p = padded(s.m);
        let mut idx = 0;
        for a in 0..s.m {
            for b in a..s.m {
                out.block[a * p + b] = s.block[idx];
                idx += 1;
            }
        }
        for o in 0..s.k {
            out.rhs[o * p..o * p + s.m].copy_from_slice(&s.rhs[o * s.m..(o + 1) * s.m]);
        }
        out.rtr = s.rtr;
        out.observations = s.observations;
        out.rows = s.rows;
        Ok(out)
    }
}

impl From<SharedBlockNormals> for SharedBlockState {
    fn from(n: SharedBlockNormals) -> Self {
        let mut block = Vec::with_capacity(n.m * (n.m + 1) / 2);
        for a in 0..n.m {
            for b in a..n.m {
                block.push(n.get(a, b));
            }
        }
        let rhs = (0..n.k).flat_map(|o| n.rhs(o).to_vec()).collect();
        Self {
            m: n.m,
            k: n.k,
            block,
            rhs,
            rtr: n.rtr,
            observations: n.observations,
            rows: n.rows,
        }
    }
}

/// Equal when the meaningful entries are (the scratch entries of the padded rows are not
/// part of the state).
impl PartialEq for SharedBlockNormals {
    fn eq(&self, o: &Self) -> bool {
        self.m == o.m
            && self.k == o.k
            && self.rtr == o.rtr
            && self.observations == o.observations
            && self.rows == o.rows
            && (0..self.m).all(|a| (a..self.m).all(|b| self.get(a, b) == o.get(a, b)))
            && (0..self.k).all(|k| self.rhs(k) == o.rhs(k))
    }
}

/// The fold with sizes known at compile time: `M` design entries padded to `P`, block
/// `BP = M·P`, `K` outputs, `KP = K·P` (separate parameters because stable Rust cannot
/// compute them). Loops unroll, indices are constants (no bounds checks), and each row
/// update is whole 4-wide vectors.
#[inline(always)]
fn fold_padded<const M: usize, const P: usize, const BP: usize, const K: usize, const KP: usize>(
    block: &mut [f64; BP],
    rhs: &mut [f64; KP],
    rtr: &mut f64,
    design: &[f64; M],
    r: &[f64; K],
    w: f64,
) {
    let mut d = [0.0; P];
    d[..M].copy_from_slice(design);
    for a in 0..M {
        let wa = w * d[a];
        for b in (a / 4 * 4)..P {
            block[a * P + b] += wa * d[b];
        }
    }
    let mut s = 0.0;
    for k in 0..K {
        let wr = w * r[k];
        for b in 0..P {
            rhs[k * P + b] += wr * d[b];
        }
        s += r[k] * r[k];
    }
    *rtr += w * s;
}

macro_rules! kernels {
    ($portable:ident, $avx2:ident, $m:literal, $p:literal, $bp:literal, $k:literal, $kp:literal) => {
        #[inline(always)]
        fn $portable(
            block: &mut [f64; $bp],
            rhs: &mut [f64; $kp],
            rtr: &mut f64,
            d: &[f64; $m],
            r: &[f64; $k],
            w: f64,
        ) {
            fold_padded::<$m, $p, $bp, $k, $kp>(block, rhs, rtr, d, r, w)
        }

        /// The same code compiled for AVX2 (4-wide vectors). No FMA: the rounding is that
        /// of the portable kernel, so results do not depend on the CPU.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = "avx2")]
        fn $avx2(
            block: &mut [f64; $bp],
            rhs: &mut [f64; $kp],
            rtr: &mut f64,
            d: &[f64; $m],
            r: &[f64; $k],
            w: f64,
        ) {
            fold_padded::<$m, $p, $bp, $k, $kp>(block, rhs, rtr, d, r, w)
        }
    };
}

kernels!(fold_10_2, fold_10_2_avx2, 10, 12, 120, 2, 24);
kernels!(fold_10_1, fold_10_1_avx2, 10, 12, 120, 1, 12);

impl SharedBlockNormals {
    /// Accumulator for design rows of length `m` shared by `k` outputs.
    pub fn new(m: usize, k: usize) -> Self {
        let p = padded(m);
        Self {
            m,
            k,
            block: vec![0.0; m * p],
            rhs: vec![0.0; k * p],
            rtr: 0.0,
            observations: 0,
            rows: 0,
            wide: wide_cpu(),
        }
    }

    /// Length of the shared design row.
    pub fn design_len(&self) -> usize {
        self.m
    }

    /// Outputs (residual rows per observation).
    pub fn outputs(&self) -> usize {
        self.k
    }

    /// Parameters of the expanded problem, `K·m`.
    pub fn dim(&self) -> usize {
        self.m * self.k
    }

    pub fn observations(&self) -> u64 {
        self.observations
    }

    pub fn rows(&self) -> u64 {
        self.rows
    }

    /// Σ w r² over every output.
    pub fn rtr(&self) -> f64 {
        self.rtr
    }

    /// Σ w m r_k of output `k`.
    pub fn rhs(&self, k: usize) -> &[f64] {
        let p = padded(self.m);
        &self.rhs[k * p..k * p + self.m]
    }

    /// Entry (a, b) of the symmetric block Σ w m mᵀ.
    pub fn get(&self, a: usize, b: usize) -> f64 {
        let (a, b) = if a <= b { (a, b) } else { (b, a) };
        self.block[a * padded(self.m) + b]
    }

    /// Fold one observation: design row `design` (`m` entries), residuals `r` (`K`
    /// entries, one per output), weight `w`.
    ///
    /// # Panics
    /// If the lengths differ from `m` and `K` (a programming error, as an out-of-range
    /// index would be).
    #[inline]
    pub fn add(&mut self, design: &[f64], r: &[f64], w: f64) {
        assert!(
            design.len() == self.m && r.len() == self.k,
            "SharedBlockNormals::add: design row of {} and {} residuals for m = {}, K = {}",
            design.len(),
            r.len(),
            self.m,
            self.k
        );
        macro_rules! fixed {
            ($portable:ident, $avx2:ident, $m:literal, $bp:literal, $k:literal, $kp:literal) => {
                if let (Ok(b), Ok(h), Ok(d), Ok(rr)) = (
                    <&mut [f64; $bp]>::try_from(self.block.as_mut_slice()),
                    <&mut [f64; $kp]>::try_from(self.rhs.as_mut_slice()),
                    <&[f64; $m]>::try_from(design),
                    <&[f64; $k]>::try_from(r),
                ) {
                    #[cfg(target_arch = "x86_64")]
                    if self.wide {
                        // SAFETY: `wide` is set only when the CPU reports AVX2.
                        unsafe { $avx2(b, h, &mut self.rtr, d, rr, w) };
                    } else {
                        $portable(b, h, &mut self.rtr, d, rr, w);
                    }
                    #[cfg(not(target_arch = "x86_64"))]
                    $portable(b, h, &mut self.rtr, d, rr, w);
                    self.observations += 1;
                    self.rows += $k;
                    return;
                }
            };
        }
        match (self.m, self.k) {
            (10, 2) => fixed!(fold_10_2, fold_10_2_avx2, 10, 120, 2, 24),
            (10, 1) => fixed!(fold_10_1, fold_10_1_avx2, 10, 120, 1, 12),
            _ => {}
        }
        self.add_general(design, r, w);
    }

    fn add_general(&mut self, design: &[f64], r: &[f64], w: f64) {
        let m = self.m;
        let p = padded(m);
        for a in 0..m {
            let wa = w * design[a];
            let row = &mut self.block[a * p + a..a * p + m];
            for (dst, &db) in row.iter_mut().zip(&design[a..]) {
                *dst += wa * db;
            }
        }
        let mut s = 0.0;
        for (k, &rk) in r.iter().enumerate() {
            let wr = w * rk;
            for (dst, &da) in self.rhs[k * p..k * p + m].iter_mut().zip(design) {
                *dst += wr * da;
            }
            s += rk * rk;
        }
        self.rtr += w * s;
        self.observations += 1;
        self.rows += self.k as u64;
    }

    /// Add another accumulator over a disjoint batch.
    pub fn merge(&mut self, other: &SharedBlockNormals) -> Result<(), EstimationError> {
        if other.m != self.m || other.k != self.k {
            return Err(EstimationError::InvalidInput(format!(
                "cannot merge shared-block normals of (m = {}, K = {}) and (m = {}, K = {})",
                self.m, self.k, other.m, other.k
            )));
        }
        for (a, b) in self.block.iter_mut().zip(&other.block) {
            *a += b;
        }
        for (a, b) in self.rhs.iter_mut().zip(&other.rhs) {
            *a += b;
        }
        self.rtr += other.rtr;
        self.observations += other.observations;
        self.rows += other.rows;
        Ok(())
    }

    /// The symmetric block Σ w m mᵀ.
    pub fn block_matrix(&self) -> nalgebra::DMatrix<f64> {
        nalgebra::DMatrix::from_fn(self.m, self.m, |a, b| self.get(a, b))
    }

    /// The block-diagonal `K·m × K·m` normal equations the general path would fold.
    pub fn to_normal_equations(&self) -> NormalEquations {
        let (m, k) = (self.m, self.k);
        let n = m * k;
        let mut out = NormalEquations::new(n);
        for o in 0..k {
            for a in 0..m {
                for b in a..m {
                    out.ata[(o * m + a) * n + o * m + b] = self.get(a, b);
                }
                out.atb[o * m + a] = self.rhs(o)[a];
            }
        }
        out.rtr = self.rtr;
        out.observations = self.observations;
        out.rows = self.rows;
        out
    }

    /// The accumulator a linear problem would have folded at coefficients shifted by
    /// `delta` (`K·m`, output-major): `r' = r + m·δ_k`, so `b'_k = b_k + N δ_k` and
    /// `Σr'² = Σr² + Σ_k (2 δ_kᵀ b_k + δ_kᵀ N δ_k)`. This answers every later request of a
    /// linear problem without another pass. (`Σr'²` is computed by difference, so it
    /// carries the rounding of the larger of the terms.)
    pub fn shifted(&self, delta: &[f64]) -> Result<SharedBlockNormals, EstimationError> {
        let (m, k) = (self.m, self.k);
        if delta.len() != m * k {
            return Err(EstimationError::InvalidInput(format!(
                "shift has {} entries for {} coefficients",
                delta.len(),
                m * k
            )));
        }
        let mut out = self.clone();
        for o in 0..k {
            let d = &delta[o * m..(o + 1) * m];
            let mut quad = 0.0;
            let mut lin = 0.0;
            for a in 0..m {
                let nd: f64 = (0..m).map(|b| self.get(a, b) * d[b]).sum();
                out.rhs[o * padded(m) + a] += nd;
                quad += d[a] * nd;
                lin += d[a] * self.rhs(o)[a];
            }
            out.rtr += 2.0 * lin + quad;
        }
        Ok(out)
    }

    /// The Gauss-Newton step `Δ = −N⁻¹ b` of every output (concatenated, output-major), by
    /// one Cholesky of the Jacobi-scaled block (the factorisation and rank rule of
    /// [`NormalEquations::solve_rhs`]). `params` names the `K·m` parameters for the
    /// diagnostics of a singular block.
    pub fn step(&self, params: &[Parameter]) -> Result<Vec<f64>, EstimationError> {
        let (m, k) = (self.m, self.k);
        if m == 0 || k == 0 {
            return Ok(vec![]);
        }
        let x = scaled_cholesky_solve(m, |i, j| self.get(i, j), 0.0, k, |i, o| -self.rhs(o)[i]);
        x.ok_or_else(|| {
            EstimationError::Singular(Box::new(SingularNormals {
                diagnostics: Diagnostics::from_normals(&self.to_normal_equations(), params, None),
            }))
        })
    }
}
