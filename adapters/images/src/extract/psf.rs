//! The pixel-integrated circular Gaussian PSF (docs/images.md "Centroid accuracy"): the
//! fraction of a star's flux that falls on pixel (s, l), which covers
//! [s − ½, s + ½] × [l − ½, l + ½], and its derivatives. Separable, so one axis is
//! computed at a time: `E(s; s0, σ) = Φ((s + ½ − s0)/σ) − Φ((s − ½ − s0)/σ)`.
//!
//! Written once here for the PSF fit, the Cramér–Rao bound and the synthetic images of the
//! tests.

use std::f64::consts::{PI, SQRT_2};

/// One axis of the pixel-integrated Gaussian and its derivatives at one pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisTerm {
    /// Fraction of the flux in this pixel's strip.
    pub e: f64,
    /// ∂e/∂s0.
    pub d_centre: f64,
    /// ∂e/∂σ.
    pub d_sigma: f64,
}

/// The axis term of pixel `p` for a Gaussian centred at `c` of standard deviation `sigma`.
#[inline]
pub fn axis(p: f64, c: f64, sigma: f64) -> AxisTerm {
    let a = p - 0.5 - c;
    let b = p + 0.5 - c;
    let k = 1.0 / (SQRT_2 * sigma);
    let e = 0.5 * (libm::erf(b * k) - libm::erf(a * k));
    let g = |u: f64| (-(u * u) / (2.0 * sigma * sigma)).exp() / ((2.0 * PI).sqrt() * sigma);
    let (ga, gb) = (g(a), g(b));
    AxisTerm {
        e,
        d_centre: ga - gb,
        d_sigma: -(b * gb - a * ga) / sigma,
    }
}

/// Fraction of the flux of a Gaussian star at (s0, l0) on pixel (s, l).
#[inline]
pub fn pixel_fraction(s: f64, l: f64, s0: f64, l0: f64, sigma: f64) -> f64 {
    axis(s, s0, sigma).e * axis(l, l0, sigma).e
}

/// Value at the centre pixel of a star centred on it divided into the mean of its two
/// neighbours along one axis: how sharp the sharpest placement of this PSF is (the
/// hot-pixel and cosmic-ray test of the detection compares with it).
pub fn neighbour_ratio(sigma: f64) -> f64 {
    axis(1.0, 0.0, sigma).e / axis(0.0, 0.0, sigma).e
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn fractions_sum_to_one_and_derivatives_match_differences() {
        let sigma = 1.3;
        let total: f64 = (-10..=10).map(|p| axis(p as f64, 0.27, sigma).e).sum();
        assert_relative_eq!(total, 1.0, epsilon = 1e-12);
        let h = 1e-6;
        for p in -3..=3 {
            let p = p as f64;
            let t = axis(p, 0.27, sigma);
            let dc = (axis(p, 0.27 + h, sigma).e - axis(p, 0.27 - h, sigma).e) / (2.0 * h);
            let ds = (axis(p, 0.27, sigma + h).e - axis(p, 0.27, sigma - h).e) / (2.0 * h);
            assert_relative_eq!(t.d_centre, dc, epsilon = 1e-8);
            assert_relative_eq!(t.d_sigma, ds, epsilon = 1e-8);
        }
    }
}
