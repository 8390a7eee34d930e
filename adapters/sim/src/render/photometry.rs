//! Star and sky signal in electrons and a star's expected SNR (docs/spec.md §14.2):
//! a star of magnitude m gives N = F₀ · 10^(−0.4 m) · π(D/2)² · QE · T electrons, the sky of
//! μ mag/arcsec² gives F₀ · 10^(−0.4 μ) · Ω_px · π(D/2)² · QE · T per pixel (Ω_px the pixel's
//! solid angle in arcsec²), and the SNR of an optimal (PSF-weighted) measurement of the
//! star is N / √(N + 4π σ_psf² · (B + D·T + σ_r²)), 4π σ² being the noise-equivalent area
//! of a Gaussian PSF of per-axis variance σ².

use crate::render_section::RenderSection;

/// Collecting area, m².
fn area_m2(r: &RenderSection) -> f64 {
    let d = r.aperture_mm * 1e-3;
    std::f64::consts::PI * d * d / 4.0
}

/// Expected electrons of a star of magnitude `mag` in one exposure.
pub fn star_electrons(r: &RenderSection, mag: f64) -> f64 {
    r.mag0_photons_per_s_m2 * 10f64.powf(-0.4 * mag) * area_m2(r) * r.qe * r.exposure_s
}

/// Expected sky electrons per pixel in one exposure; `ifov_arcsec` is the pixel's side.
pub fn sky_electrons(r: &RenderSection, ifov_arcsec: f64) -> f64 {
    r.mag0_photons_per_s_m2
        * 10f64.powf(-0.4 * r.sky_mag_arcsec2)
        * ifov_arcsec
        * ifov_arcsec
        * area_m2(r)
        * r.qe
        * r.exposure_s
}

/// Expected SNR of a star of `electrons` with a PSF of per-axis variance `psf_variance`
/// (px²) over a background of `background_e` electrons per pixel (sky + dark).
pub fn expected_snr(
    r: &RenderSection,
    electrons: f64,
    psf_variance: f64,
    background_e: f64,
) -> f64 {
    let area = 4.0 * std::f64::consts::PI * psf_variance;
    let var = electrons + area * (background_e + r.read_noise_e * r.read_noise_e);
    if var > 0.0 {
        electrons / var.sqrt()
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn five_magnitudes_are_a_factor_100() {
        let r = RenderSection::default();
        assert_relative_eq!(
            star_electrons(&r, 5.0) / star_electrons(&r, 10.0),
            100.0,
            max_relative = 1e-12
        );
        // Defaults: 1e10 · 10^-4.8 · π·0.05² · 0.6 · 0.5 = 373.1 e⁻ at magnitude 12.
        assert_relative_eq!(star_electrons(&r, 12.0), 373.1, max_relative = 1e-3);
        // … an SNR of 9.23 with the default σ = 1 px, 10 e⁻ read noise, ~0.5 e⁻ background.
        let snr = expected_snr(&r, star_electrons(&r, 12.0), 1.0, 0.5);
        assert_relative_eq!(snr, 9.23, max_relative = 2e-3);
    }
}
