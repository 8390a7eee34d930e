//! Fixed-size dense linear algebra of the core: the streaming normal-equation accumulator
//! (docs/spec.md §5, `N += w jᵀj`, `b += w jᵀr`, upper triangle) and the one factorisation
//! and rank rule of the host's estimator (`normal::scaled_cholesky_solve`): Cholesky of the
//! Jacobi-scaled matrix, a failure when it is not numerically positive definite or its
//! scaled pivots spread by more than 1e14. Out-of-range reads give NaN and writes are
//! dropped, which the finiteness checks then report: no index can panic.

/// Pivot spread beyond which a matrix counts as singular (the host's rule).
pub const MAX_PIVOT_RATIO: f64 = 1e14;

/// A square matrix, row-major.
pub type Square<const N: usize> = [[f64; N]; N];

#[inline(always)]
pub fn at<const N: usize>(m: &Square<N>, i: usize, j: usize) -> f64 {
    m.get(i).and_then(|r| r.get(j)).copied().unwrap_or(f64::NAN)
}

#[inline(always)]
fn put<const N: usize>(m: &mut Square<N>, i: usize, j: usize, v: f64) {
    if let Some(x) = m.get_mut(i).and_then(|r| r.get_mut(j)) {
        *x = v;
    }
}

#[inline(always)]
fn vat<const N: usize>(v: &[f64; N], i: usize) -> f64 {
    v.get(i).copied().unwrap_or(f64::NAN)
}

/// Entry (i, j) of the symmetric matrix whose upper triangle `m` holds.
#[inline(always)]
pub fn sym<const N: usize>(m: &Square<N>, i: usize, j: usize) -> f64 {
    if i <= j {
        at(m, i, j)
    } else {
        at(m, j, i)
    }
}

/// Normal equations over `N` parameters: `N` (upper triangle), `b = Σ w jᵀr`, `Σ w r²` and
/// the counts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normals<const N: usize> {
    pub ata: Square<N>,
    pub atb: [f64; N],
    pub rtr: f64,
    pub rows: u64,
    pub observations: u64,
}

impl<const N: usize> Normals<N> {
    pub const ZERO: Self = Self {
        ata: [[0.0; N]; N],
        atb: [0.0; N],
        rtr: 0.0,
        rows: 0,
        observations: 0,
    };

    /// Fold one residual row `r` with Jacobian row `j` and weight `w`.
    #[inline(always)]
    pub fn add_row(&mut self, j: &[f64; N], r: f64, w: f64) {
        for (a, ((row, ja), ba)) in self
            .ata
            .iter_mut()
            .zip(j.iter())
            .zip(self.atb.iter_mut())
            .enumerate()
        {
            let wja = w * ja;
            for (dst, jb) in row.iter_mut().zip(j.iter()).skip(a) {
                *dst += wja * jb;
            }
            *ba += wja * r;
        }
        self.rtr += w * r * r;
        self.rows = self.rows.saturating_add(1);
    }

    /// Subtract a group's Schur complement: `N −= dn` (upper triangle), `b −= db`, `rᵀr −= dr`.
    pub fn subtract(&mut self, dn: &Square<N>, db: &[f64; N], dr: f64) {
        for (a, (row, drow)) in self.ata.iter_mut().zip(dn.iter()).enumerate() {
            for (dst, v) in row.iter_mut().zip(drow.iter()).skip(a) {
                *dst += -v;
            }
        }
        for (dst, v) in self.atb.iter_mut().zip(db.iter()) {
            *dst += -v;
        }
        self.rtr += -dr;
    }
}

/// What a solve says about the matrix: the spread of its scaled pivots and its numerical
/// rank (pivots above `max · 1e-14`).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Conditioning {
    pub pivot_ratio: f64,
    pub rank: u32,
}

/// The lower Cholesky factor of the symmetric `a(i, j)`, or `None` when a pivot is not
/// positive and finite.
fn cholesky<const N: usize>(a: impl Fn(usize, usize) -> f64) -> Option<Square<N>> {
    let mut l = [[0.0; N]; N];
    for j in 0..N {
        let mut d = a(j, j);
        for k in 0..j {
            let v = at(&l, j, k);
            d -= v * v;
        }
        if !(d > 0.0 && d.is_finite()) {
            return None;
        }
        let ljj = libm::sqrt(d);
        put(&mut l, j, j, ljj);
        for i in (j + 1)..N {
            let mut s = a(i, j);
            for k in 0..j {
                s -= at(&l, i, k) * at(&l, j, k);
            }
            put(&mut l, i, j, s / ljj);
        }
    }
    Some(l)
}

/// `L Lᵀ x = b` for a lower factor `l`.
fn substitute<const N: usize>(l: &Square<N>, b: &[f64; N]) -> [f64; N] {
    let mut y = [0.0; N];
    for i in 0..N {
        let mut s = vat(b, i);
        for k in 0..i {
            s -= at(l, i, k) * vat(&y, k);
        }
        if let Some(slot) = y.get_mut(i) {
            *slot = s / at(l, i, i);
        }
    }
    let mut x = [0.0; N];
    for i in (0..N).rev() {
        let mut s = vat(&y, i);
        for k in (i + 1)..N {
            s -= at(l, k, i) * vat(&x, k);
        }
        if let Some(slot) = x.get_mut(i) {
            *slot = s / at(l, i, i);
        }
    }
    x
}

/// Solve `A x = rhs` for the symmetric `A` whose upper triangle `m` holds, by Cholesky of
/// the Jacobi-scaled matrix (a zero or non-finite diagonal keeps scale 1). `None` when `A`
/// is not finite, not numerically positive definite, its scaled pivots spread by more than
/// [`MAX_PIVOT_RATIO`], or the solution is not finite.
pub fn scaled_solve<const N: usize>(
    m: &Square<N>,
    rhs: &[f64; N],
) -> Option<([f64; N], Conditioning)> {
    let mut s = [1.0; N];
    for (i, si) in s.iter_mut().enumerate() {
        let d = at(m, i, i);
        if d > 0.0 && d.is_finite() {
            *si = 1.0 / libm::sqrt(d);
        }
    }
    let scaled = |i: usize, j: usize| sym(m, i, j) * vat(&s, i) * vat(&s, j);
    for i in 0..N {
        for j in 0..N {
            if !scaled(i, j).is_finite() {
                return None;
            }
        }
    }
    let l = cholesky::<N>(scaled)?;
    let mut dmin = f64::INFINITY;
    let mut dmax = 0.0f64;
    for i in 0..N {
        let d = at(&l, i, i) * at(&l, i, i);
        dmin = dmin.min(d);
        dmax = dmax.max(d);
    }
    if N > 0 && (dmin <= 0.0 || dmax / dmin > MAX_PIVOT_RATIO) {
        return None;
    }
    let mut rank = 0u32;
    for i in 0..N {
        let d = at(&l, i, i) * at(&l, i, i);
        if d > dmax * 1e-14 {
            rank = rank.saturating_add(1);
        }
    }
    let mut b = [0.0; N];
    for ((bi, ri), si) in b.iter_mut().zip(rhs.iter()).zip(s.iter()) {
        *bi = ri * si;
    }
    let mut x = substitute(&l, &b);
    for (xi, si) in x.iter_mut().zip(s.iter()) {
        *xi *= si;
    }
    if !x.iter().all(|v| v.is_finite()) {
        return None;
    }
    let pivot_ratio = if N == 0 { 1.0 } else { dmax / dmin };
    Some((x, Conditioning { pivot_ratio, rank }))
}

/// The solver of one small unscaled symmetric positive definite block (an image's 3×3
/// attitude block): its Cholesky factor, `None` when it is not positive definite.
pub struct Spd<const N: usize>(Square<N>);

impl<const N: usize> Spd<N> {
    pub fn new(m: &Square<N>) -> Option<Self> {
        cholesky::<N>(|i, j| at(m, i, j)).map(Self)
    }

    /// `A⁻¹ b`.
    pub fn solve(&self, b: &[f64; N]) -> [f64; N] {
        substitute(&self.0, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_scaled_solve_inverts_a_well_conditioned_matrix_and_refuses_a_singular_one() {
        let m = [[4.0, 1.0, 0.5], [0.0, 3.0, 0.2], [0.0, 0.0, 2.0]];
        let rhs = [1.0, 2.0, 3.0];
        let (x, c) = scaled_solve(&m, &rhs).unwrap();
        for (i, r) in rhs.iter().enumerate() {
            let ax: f64 = x.iter().enumerate().map(|(j, xj)| sym(&m, i, j) * xj).sum();
            assert!((ax - r).abs() < 1e-14, "{i}: {ax}");
        }
        assert_eq!(c.rank, 3);
        assert!(c.pivot_ratio >= 1.0 && c.pivot_ratio < 10.0);
        let singular = [[1.0, 1.0], [0.0, 1.0]];
        assert!(scaled_solve(&singular, &[1.0, 1.0]).is_none());
        let nan = [[f64::NAN, 0.0], [0.0, 1.0]];
        assert!(scaled_solve(&nan, &[1.0, 1.0]).is_none());
    }

    #[test]
    fn rows_fold_into_the_upper_triangle() {
        let mut n = Normals::<2>::ZERO;
        n.add_row(&[1.0, 2.0], 3.0, 0.5);
        assert_eq!(n.ata, [[0.5, 1.0], [0.0, 2.0]]);
        assert_eq!(n.atb, [1.5, 3.0]);
        assert_eq!((n.rtr, n.rows), (4.5, 1));
    }
}
