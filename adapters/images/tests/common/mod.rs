//! Synthetic star images for the extraction tests: Gaussian stars integrated over each
//! pixel (the same `psf::pixel_fraction` the fit uses, so the model is exact), photon noise
//! of star and sky drawn as Poisson, read noise as Gaussian, all from a seeded ChaCha RNG.
//! Units are electrons with gain 1 (ADU = e⁻).

#![allow(dead_code)]

use navcal_images::extract::psf::pixel_fraction;
use navcal_images::Image;
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

#[derive(Debug, Clone, Copy)]
pub struct TrueStar {
    pub s: f64,
    pub l: f64,
    pub flux: f64,
}

pub struct Frame {
    pub width: usize,
    pub height: usize,
    pub sky: f64,
    pub read_noise: f64,
    pub sigma_px: f64,
    pub bias: f64,
}

impl Frame {
    /// The expected image (no noise): bias + sky + stars.
    pub fn expected(&self, stars: &[TrueStar]) -> Vec<f64> {
        let mut px = vec![self.sky; self.width * self.height];
        let r = (6.0 * self.sigma_px).ceil() as i64;
        for st in stars {
            let (cs, cl) = (st.s.round() as i64, st.l.round() as i64);
            for l in (cl - r).max(0)..=(cl + r).min(self.height as i64 - 1) {
                for s in (cs - r).max(0)..=(cs + r).min(self.width as i64 - 1) {
                    px[l as usize * self.width + s as usize] +=
                        st.flux * pixel_fraction(s as f64, l as f64, st.s, st.l, self.sigma_px);
                }
            }
        }
        px
    }

    /// A noisy realisation: Poisson(expected) + N(0, read²) + bias.
    pub fn render(&self, stars: &[TrueStar], rng: &mut ChaCha8Rng) -> Image {
        let read = Normal::new(0.0, self.read_noise.max(1e-12)).unwrap();
        let px: Vec<f32> = self
            .expected(stars)
            .into_iter()
            .map(|mu| {
                let photons = if mu > 0.0 {
                    Poisson::new(mu).unwrap().sample(rng)
                } else {
                    0.0
                };
                (photons + read.sample(rng) + self.bias) as f32
            })
            .collect();
        Image::new(self.width, self.height, px).unwrap()
    }

    /// The noiseless image (bias included).
    pub fn render_noiseless(&self, stars: &[TrueStar]) -> Image {
        let px = self
            .expected(stars)
            .into_iter()
            .map(|v| (v + self.bias) as f32)
            .collect();
        Image::new(self.width, self.height, px).unwrap()
    }
}

/// Stars on a grid of `spacing` px (margin `spacing/2`), each at a random sub-pixel phase.
pub fn grid_stars(
    frame: &Frame,
    spacing: usize,
    flux: impl Fn(&mut ChaCha8Rng) -> f64,
    rng: &mut ChaCha8Rng,
) -> Vec<TrueStar> {
    let mut out = Vec::new();
    let mut l = spacing / 2;
    while l + spacing / 2 <= frame.height {
        let mut s = spacing / 2;
        while s + spacing / 2 <= frame.width {
            let ds: f64 = rng.gen_range(-0.5..0.5);
            let dl: f64 = rng.gen_range(-0.5..0.5);
            let f = flux(rng);
            out.push(TrueStar {
                s: s as f64 + ds,
                l: l as f64 + dl,
                flux: f,
            });
            s += spacing;
        }
        l += spacing;
    }
    out
}
