//! The pointing polynomial of docs/spec.md §3.3 (the paper's eq. 11) with `NT` terms per
//! axis: total degree 1..=5 (`NT` = 3, 6, 10, 15, 21), coefficients on the scaled centred
//! coordinates `u = (s − hx)/hx`, `v = (l − hy)/hy`, `(hx, hy) = ((W−1)/2, (H−1)/2)`, in the
//! term order of navcal-models' `camera::polynomial` (its `EXPONENTS`), so a coefficient
//! vector means the same on board and on the ground.

/// Exponents `(i, j)` of `u^i v^j` in term order, for the highest degree: the host's table
/// (navcal-models cannot be linked here; tests/tests/onboard.rs checks the two are equal).
pub const EXPONENTS: [(usize, usize); 21] = [
    (0, 0),
    (1, 0),
    (0, 1),
    (1, 1),
    (2, 0),
    (0, 2),
    (2, 1),
    (1, 2),
    (3, 0),
    (0, 3),
    (3, 1),
    (2, 2),
    (1, 3),
    (4, 0),
    (0, 4),
    (4, 1),
    (3, 2),
    (2, 3),
    (1, 4),
    (5, 0),
    (0, 5),
];

/// The total degree whose polynomial has `nt` terms per axis, if it is one of 1..=5.
pub const fn degree_of(nt: usize) -> Option<u32> {
    match nt {
        3 => Some(1),
        6 => Some(2),
        10 => Some(3),
        15 => Some(4),
        21 => Some(5),
        _ => None,
    }
}

#[inline(always)]
fn powers(u: f64) -> [f64; 6] {
    let u2 = u * u;
    let u3 = u2 * u;
    [1.0, u, u2, u3, u2 * u2, u3 * u2]
}

/// The detector's scaling: half sizes `(hx, hy)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scaling {
    pub hx: f64,
    pub hy: f64,
}

impl Scaling {
    /// For a `width × height` detector (both at least 2).
    pub fn new(width: u32, height: u32) -> Option<Self> {
        if width < 2 || height < 2 {
            return None;
        }
        Some(Self {
            hx: (f64::from(width) - 1.0) / 2.0,
            hy: (f64::from(height) - 1.0) / 2.0,
        })
    }

    /// The `NT` scaled monomials at pixel `(s, l)`.
    #[inline(always)]
    pub fn monomials<const NT: usize>(&self, s: f64, l: f64) -> [f64; NT] {
        let u = (s - self.hx) / self.hx;
        let v = (l - self.hy) / self.hy;
        let mut out = [0.0; NT];
        if let Ok(cubic) = <&mut [f64; 10]>::try_from(out.as_mut_slice()) {
            // The paper's cubic written out (the internal step's hot path); the same
            // products as the power table gives.
            let (uu, vv) = (u * u, v * v);
            *cubic = [1.0, u, v, u * v, uu, vv, uu * v, u * vv, uu * u, vv * v];
            return out;
        }
        let pu = powers(u);
        let pv = powers(v);
        for (o, &(i, j)) in out.iter_mut().zip(EXPONENTS.iter()) {
            let a = pu.get(i).copied().unwrap_or(f64::NAN);
            let b = pv.get(j).copied().unwrap_or(f64::NAN);
            *o = a * b;
        }
        out
    }
}

/// `Σ c_k m_k`, summed in term order (as the host).
#[inline(always)]
pub fn dot<const NT: usize>(c: &[f64; NT], m: &[f64; NT]) -> f64 {
    let mut t = 0.0;
    for (a, b) in c.iter().zip(m.iter()) {
        t += a * b;
    }
    t
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_cubic_has_the_papers_terms() {
        let sc = Scaling::new(1025, 1025).unwrap();
        let (u, v) = (0.25, -0.5);
        let m = sc.monomials::<10>(512.0 + 0.25 * 512.0, 512.0 - 0.5 * 512.0);
        let want = [
            1.0,
            u,
            v,
            u * v,
            u * u,
            v * v,
            u * u * v,
            u * v * v,
            u * u * u,
            v * v * v,
        ];
        for (a, b) in m.iter().zip(want.iter()) {
            assert!((a - b).abs() < 1e-15, "{a} vs {b}");
        }
        assert_eq!(degree_of(21), Some(5));
        assert_eq!(degree_of(11), None);
        assert!(Scaling::new(1, 10).is_none());
    }
}
