//! The Cramér–Rao bound of a star's position measured on a detector (docs/images.md
//! "Centroid accuracy"): Fisher information of the pixel-integrated Gaussian under photon
//! (Poisson) noise of star and sky plus Gaussian read noise, for the parameters
//! s0, l0, F, b (and σ when the width is fitted too), summed over a stamp.
//!
//! Each pixel's count is taken as Gaussian with mean μ = b + F·E_s·E_l and variance
//! μ + r² (in electrons), and the information is `Σ ∂μ/∂θ_j ∂μ/∂θ_k / (μ + r²)`: the exact
//! Fisher information of a Poisson pixel when r = 0, and the usual approximation of the
//! Poisson–Gaussian pixel (it leaves out the ½·tr term a parameter-dependent variance
//! adds, which is smaller by the ratio 1/(2(μ + r²)) and negligible above a few electrons).

use nalgebra::DMatrix;

use super::psf::axis;

/// A star on a detector, in electrons.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundStar {
    /// Total flux, e⁻.
    pub flux: f64,
    /// Sky (plus dark) per pixel, e⁻.
    pub sky: f64,
    /// Read noise σ per pixel, e⁻.
    pub read_noise: f64,
    /// PSF σ, px.
    pub sigma_px: f64,
    /// Sub-pixel phase of the centre (0 = on a pixel centre), px.
    pub phase_s: f64,
    pub phase_l: f64,
    /// Half-size of the square stamp the information is summed over, px.
    pub half_window: usize,
}

/// The bound: standard deviations no unbiased estimator can beat.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionBound {
    pub sigma_s: f64,
    pub sigma_l: f64,
    pub sigma_flux: f64,
}

impl BoundStar {
    /// SNR of the flux by the CCD equation with the effective area 4πσ² of a Gaussian PSF:
    /// `F / sqrt(F + 4πσ²(sky + r²))`, the number docs/spec.md §14.3 states the targets in.
    pub fn snr(&self) -> f64 {
        let area = 4.0 * std::f64::consts::PI * self.sigma_px * self.sigma_px;
        self.flux / (self.flux + area * (self.sky + self.read_noise.powi(2))).sqrt()
    }

    /// The flux that gives `snr` for this PSF, sky and read noise.
    pub fn flux_for_snr(snr: f64, sigma_px: f64, sky: f64, read_noise: f64) -> f64 {
        let area = 4.0 * std::f64::consts::PI * sigma_px * sigma_px;
        let noise2 = area * (sky + read_noise * read_noise);
        // F² = snr²(F + noise2): the positive root.
        let q = snr * snr;
        (q + (q * q + 4.0 * q * noise2).sqrt()) / 2.0
    }

    /// The Cramér–Rao bound with the width known (`fit_width = false`: parameters s, l, F, b)
    /// or fitted as well (s, l, F, b, σ), as the PSF fit does.
    pub fn bound(&self, fit_width: bool) -> PositionBound {
        let n = if fit_width { 5 } else { 4 };
        let h = self.half_window as i64;
        let mut info = DMatrix::<f64>::zeros(n, n);
        let mut g = [0.0f64; 5];
        for l in -h..=h {
            let ty = axis(l as f64, self.phase_l, self.sigma_px);
            for s in -h..=h {
                let tx = axis(s as f64, self.phase_s, self.sigma_px);
                let mu = self.sky + self.flux * tx.e * ty.e;
                let var = mu + self.read_noise * self.read_noise;
                g[0] = self.flux * tx.d_centre * ty.e;
                g[1] = self.flux * tx.e * ty.d_centre;
                g[2] = tx.e * ty.e;
                g[3] = 1.0;
                g[4] = self.flux * (tx.d_sigma * ty.e + tx.e * ty.d_sigma);
                for a in 0..n {
                    for b in 0..n {
                        info[(a, b)] += g[a] * g[b] / var;
                    }
                }
            }
        }
        let cov = info
            .try_inverse()
            .unwrap_or_else(|| DMatrix::from_element(n, n, f64::INFINITY));
        PositionBound {
            sigma_s: cov[(0, 0)].sqrt(),
            sigma_l: cov[(1, 1)].sqrt(),
            sigma_flux: cov[(2, 2)].sqrt(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn background_limited_bound_approaches_the_closed_form() {
        // Faint star on a bright sky, well-sampled PSF: σ_s → sqrt(8π) σ² √B / F
        // (the classic background-limited result for a Gaussian PSF, King 1983), up to the
        // pixelation factor, which is within a few % at σ = 2 px.
        let star = BoundStar {
            flux: 2000.0,
            sky: 10_000.0,
            read_noise: 0.0,
            sigma_px: 2.0,
            phase_s: 0.0,
            phase_l: 0.0,
            half_window: 14,
        };
        let b = star.bound(false);
        let closed = (8.0 * std::f64::consts::PI).sqrt() * 4.0 * 100.0 / 2000.0;
        assert!(
            (b.sigma_s / closed - 1.0).abs() < 0.05,
            "bound {} vs closed form {closed}",
            b.sigma_s
        );
        // By symmetry a centred star's width is uncorrelated with its position.
        let bw = star.bound(true);
        assert!((bw.sigma_s / b.sigma_s - 1.0).abs() < 1e-9);
        assert!(
            (star.snr()
                - BoundStar {
                    flux: BoundStar::flux_for_snr(star.snr(), 2.0, 10_000.0, 0.0),
                    ..star
                }
                .snr())
            .abs()
                < 1e-9
        );
    }
}
