//! `[render]`: the scenario's image-rendering settings (docs/spec.md §14.2) — the photometry
//! (star flux from magnitude), the optics' PSF, the sky and the sensor. `simulate` ignores
//! them; `navcal render` (navcal-images) renders the scenario's sky with them. They live
//! here, beside the other scenario tables, so one scenario file drives both.
//!
//! Units: electrons (e⁻) inside the sensor, ADU in the file; `gain_adu_per_e` converts.

use serde::{Deserialize, Serialize};

/// The PSF shape.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PsfKind {
    /// A Gaussian of `psf_sigma_px` per axis.
    Gaussian,
    /// A uniform disc of radius `defocus_radius_px` (a defocused pupil image) blurred by the
    /// Gaussian of `psf_sigma_px`.
    Defocused,
}

/// `[render]`. Missing keys take the defaults (a 100 mm aperture behind the scenario's
/// focal length: magnitude 12 at an SNR of about 10 with the paper's camera).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderSection {
    /// Exposure time, s (centred on the image's attitude time).
    pub exposure_s: f64,
    /// Time between images, s: image k is at t = k · frame_interval_s, and the body rate is
    /// the attitude sequence's step per frame_interval_s.
    pub frame_interval_s: f64,
    /// Photon flux of a magnitude-0 star over the camera's band, photons / s / m².
    pub mag0_photons_per_s_m2: f64,
    /// Entrance pupil diameter, mm.
    pub aperture_mm: f64,
    /// Quantum efficiency times optical transmission, 0..1.
    pub qe: f64,
    pub psf: PsfKind,
    /// Gaussian σ of the PSF, px.
    pub psf_sigma_px: f64,
    /// Disc radius of the defocused PSF, px.
    pub defocus_radius_px: f64,
    /// Sky background surface brightness, magnitudes per square arcsecond.
    pub sky_mag_arcsec2: f64,
    /// Dark current, e⁻ / s / px.
    pub dark_e_per_s: f64,
    /// Read noise, e⁻ RMS.
    pub read_noise_e: f64,
    /// Draw photon (Poisson) noise; false renders the expected electrons.
    pub photon_noise: bool,
    /// ADU per electron.
    pub gain_adu_per_e: f64,
    /// Bias level, ADU.
    pub bias_adu: f64,
    /// Full-well capacity, e⁻ (a pixel holds no more).
    pub full_well_e: f64,
    /// ADC bits (1..=16): ADU are clipped to 0..2^bits − 1. Files hold 8-bit samples up to
    /// 8 bits, 16-bit samples above.
    pub bit_depth: u32,
    /// Fraction of pixels that are hot (the same pixels in every image).
    pub hot_pixel_fraction: f64,
    /// Extra dark current of a hot pixel, e⁻ / s.
    pub hot_pixel_e_per_s: f64,
    /// Mean number of cosmic-ray hits per image (Poisson).
    pub cosmic_rays_per_image: f64,
    /// Charge a cosmic ray leaves in each pixel of its track, e⁻.
    pub cosmic_ray_e: f64,
    /// Smear each star along its path during the exposure (body rate from the sequence).
    pub smear: bool,
}

impl Default for RenderSection {
    fn default() -> Self {
        Self {
            exposure_s: 0.5,
            frame_interval_s: 1.0,
            // About V = 0 over a broad visible band (400–900 nm).
            mag0_photons_per_s_m2: 1.0e10,
            aperture_mm: 100.0,
            qe: 0.6,
            psf: PsfKind::Gaussian,
            psf_sigma_px: 1.0,
            defocus_radius_px: 2.0,
            sky_mag_arcsec2: 22.0,
            dark_e_per_s: 1.0,
            read_noise_e: 10.0,
            photon_noise: true,
            gain_adu_per_e: 0.5,
            bias_adu: 100.0,
            full_well_e: 100_000.0,
            bit_depth: 16,
            hot_pixel_fraction: 0.0,
            hot_pixel_e_per_s: 20_000.0,
            cosmic_rays_per_image: 0.0,
            cosmic_ray_e: 3_000.0,
            smear: false,
        }
    }
}

impl RenderSection {
    /// Checks every value for sense: `Err((key, message))`.
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        let positive = [
            ("render.exposure_s", self.exposure_s),
            ("render.frame_interval_s", self.frame_interval_s),
            ("render.mag0_photons_per_s_m2", self.mag0_photons_per_s_m2),
            ("render.aperture_mm", self.aperture_mm),
            ("render.qe", self.qe),
            ("render.gain_adu_per_e", self.gain_adu_per_e),
            ("render.full_well_e", self.full_well_e),
        ];
        for (key, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err((key, format!("must be a finite number > 0, got {v}")));
            }
        }
        let non_negative = [
            ("render.defocus_radius_px", self.defocus_radius_px),
            ("render.dark_e_per_s", self.dark_e_per_s),
            ("render.read_noise_e", self.read_noise_e),
            ("render.bias_adu", self.bias_adu),
            ("render.hot_pixel_e_per_s", self.hot_pixel_e_per_s),
            ("render.cosmic_rays_per_image", self.cosmic_rays_per_image),
            ("render.cosmic_ray_e", self.cosmic_ray_e),
        ];
        for (key, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err((key, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if !self.sky_mag_arcsec2.is_finite() {
            return Err(("render.sky_mag_arcsec2", "must be finite".into()));
        }
        // Below 0.3 px the pixel-integrated Gaussian is still exact, but the defocused disc's
        // quadrature (spacing ≤ σ/2) would need too many points.
        if !(self.psf_sigma_px.is_finite() && self.psf_sigma_px >= 0.3) {
            return Err((
                "render.psf_sigma_px",
                format!("must be >= 0.3 px, got {}", self.psf_sigma_px),
            ));
        }
        if self.qe > 1.0 {
            return Err(("render.qe", format!("must be <= 1, got {}", self.qe)));
        }
        if !(1..=16).contains(&self.bit_depth) {
            return Err((
                "render.bit_depth",
                format!("must be 1..=16, got {}", self.bit_depth),
            ));
        }
        if !(0.0..=1.0).contains(&self.hot_pixel_fraction) {
            return Err(("render.hot_pixel_fraction", "must be in [0, 1]".into()));
        }
        Ok(())
    }
}
