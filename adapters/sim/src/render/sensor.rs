//! The sensor (docs/spec.md §14.2): from the expected star electrons of each pixel to the
//! stored ADU. Per pixel: background (sky + dark current, plus a hot pixel's extra dark
//! current), photon noise (Poisson of the expected electrons), cosmic-ray charge, the full
//! well, then ADU = bias + gain · e⁻ + read noise (Gaussian, e⁻ · gain), rounded and clipped
//! to 0..2^bits − 1.
//!
//! Hot pixels are a property of the detector: the same pixels in every image, drawn once
//! from the scenario seed. Cosmic rays are per image: a Poisson number of straight tracks of
//! 1 to 5 pixels at a uniform angle, each pixel of a track holding `cosmic_ray_e`.

use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

use crate::render_section::RenderSection;

/// One defect pixel: index (l · width + s) and the charge it adds, e⁻.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Defect {
    pub s: usize,
    pub l: usize,
    pub electrons: f64,
}

/// The detector's noise and electronics for one scenario.
#[derive(Clone, Debug)]
pub struct Sensor {
    r: RenderSection,
    width: usize,
    height: usize,
    /// Sky + dark current per pixel per exposure, e⁻.
    background_e: f64,
    hot: Vec<Defect>,
}

impl Sensor {
    /// The sensor of a `width` x `height` detector with `sky_e` sky electrons per pixel;
    /// the hot pixels are drawn from `hot_rng`.
    pub fn new(
        r: &RenderSection,
        width: usize,
        height: usize,
        sky_e: f64,
        hot_rng: &mut ChaCha8Rng,
    ) -> Self {
        let n = width * height;
        let k = ((r.hot_pixel_fraction * n as f64).round() as usize).min(n);
        let mut idx = rand::seq::index::sample(hot_rng, n, k).into_vec();
        idx.sort_unstable();
        let e = r.hot_pixel_e_per_s * r.exposure_s;
        let hot = idx
            .into_iter()
            .map(|i| Defect {
                s: i % width,
                l: i / width,
                electrons: e,
            })
            .collect();
        Self {
            r: *r,
            width,
            height,
            background_e: sky_e + r.dark_e_per_s * r.exposure_s,
            hot,
        }
    }

    /// Sky + dark electrons per pixel per exposure.
    pub fn background_e(&self) -> f64 {
        self.background_e
    }

    pub fn hot_pixels(&self) -> &[Defect] {
        &self.hot
    }

    /// The largest ADU the ADC gives.
    pub fn max_adu(&self) -> f64 {
        ((1u32 << self.r.bit_depth) - 1) as f64
    }

    /// Whether a pixel of `electrons` expected (background included) saturates: the full
    /// well, or the ADC's top, whichever comes first.
    pub fn saturates(&self, electrons: f64) -> bool {
        electrons >= self.r.full_well_e
            || self.r.bias_adu + self.r.gain_adu_per_e * electrons >= self.max_adu()
    }

    /// Cosmic-ray tracks of one image.
    pub fn cosmic_rays(&self, rng: &mut ChaCha8Rng) -> Vec<Defect> {
        let mut out = Vec::new();
        if self.r.cosmic_rays_per_image <= 0.0 {
            return out;
        }
        let count = Poisson::new(self.r.cosmic_rays_per_image)
            .map(|p| p.sample(rng) as usize)
            .unwrap_or(0);
        for _ in 0..count {
            let x: f64 = rng.gen_range(0.0..self.width as f64);
            let y: f64 = rng.gen_range(0.0..self.height as f64);
            let angle: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
            let len: usize = rng.gen_range(1..=5);
            let (dx, dy) = (angle.cos(), angle.sin());
            let mut last = None;
            for step in 0..len * 2 {
                let t = step as f64 * 0.5;
                let (s, l) = ((x + t * dx).floor(), (y + t * dy).floor());
                if s < 0.0 || l < 0.0 || s >= self.width as f64 || l >= self.height as f64 {
                    break;
                }
                let p = (s as usize, l as usize);
                if last != Some(p) {
                    out.push(Defect {
                        s: p.0,
                        l: p.1,
                        electrons: self.r.cosmic_ray_e,
                    });
                    last = Some(p);
                }
            }
        }
        out
    }

    /// Reads out one exposure: `star_e` (the expected star electrons of each pixel,
    /// row-major) becomes ADU in place. `cosmic` is the image's cosmic-ray charge; `noise`
    /// draws the photon and read noise.
    pub fn read_out(&self, star_e: &mut [f32], cosmic: &[Defect], noise: &mut ChaCha8Rng) {
        let r = &self.r;
        // Hot-pixel dark current is shot noise like any other; cosmic-ray charge is
        // deposited as it is. Both are sparse: look them up by pixel index.
        let mut hot = vec![0.0f64; if self.hot.is_empty() { 0 } else { star_e.len() }];
        for d in &self.hot {
            hot[d.l * self.width + d.s] += d.electrons;
        }
        let mut ray = vec![0.0f64; if cosmic.is_empty() { 0 } else { star_e.len() }];
        for d in cosmic {
            ray[d.l * self.width + d.s] += d.electrons;
        }
        let read = Normal::new(0.0, r.read_noise_e).expect("read noise validated >= 0");
        let max = self.max_adu();
        for (i, v) in star_e.iter_mut().enumerate() {
            let expected = *v as f64 + self.background_e + hot.get(i).copied().unwrap_or(0.0);
            let collected = if r.photon_noise && expected > 0.0 {
                Poisson::new(expected).map_or(expected, |p| p.sample(noise))
            } else {
                expected
            };
            let e = (collected + ray.get(i).copied().unwrap_or(0.0)).min(r.full_well_e);
            let rn = if r.read_noise_e > 0.0 {
                read.sample(noise)
            } else {
                0.0
            };
            let adu = r.bias_adu + r.gain_adu_per_e * (e + rn);
            *v = adu.round().clamp(0.0, max) as f32;
        }
    }
}
