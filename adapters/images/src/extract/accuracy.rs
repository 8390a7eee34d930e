//! Centroid accuracy on synthetic frames (docs/images.md "Centroid accuracy"): Gaussian
//! stars integrated over each pixel (the same `psf::pixel_fraction` the fit uses, so the
//! model is exact), photon noise of star and sky drawn as Poisson, read noise as Gaussian,
//! all from a seeded ChaCha RNG, in electrons with gain 1 (ADU = e⁻); and the measurement of
//! a centroider's RMS error at one SNR against the Cramér–Rao bound ([`crb`](super::crb)),
//! through the full extraction (background maps estimated, not given). The tests assert on
//! it and `experiment images` plots it.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Poisson};

use super::crb::BoundStar;
use super::psf::pixel_fraction;
use super::{extract, Centroider, ExtractOptions, Star};
use crate::raster::Image;

/// A star of a synthetic frame: true centre (px) and flux (e⁻).
#[derive(Debug, Clone, Copy)]
pub struct TrueStar {
    pub s: f64,
    pub l: f64,
    pub flux: f64,
}

/// A synthetic frame: size, sky (e⁻/px), read noise (e⁻), PSF σ (px), bias.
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

/// Nearest extracted star within 1.5 px of each true star.
pub fn matched<'a>(truth: &[TrueStar], stars: &'a [Star]) -> Vec<(TrueStar, Option<&'a Star>)> {
    truth
        .iter()
        .map(|t| {
            let best = stars
                .iter()
                .map(|s| (s, (s.s - t.s).hypot(s.l - t.l)))
                .filter(|(_, d)| *d < 1.5)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(s, _)| s);
            (*t, best)
        })
        .collect()
}

/// The settings of a measurement: the frame, the grid spacing and the frames per SNR.
#[derive(Debug, Clone, Copy)]
pub struct AccuracySettings {
    pub sigma_px: f64,
    pub sky: f64,
    pub read_noise: f64,
    pub size: usize,
    pub spacing: usize,
    pub frames: usize,
    /// The gain told to the extraction (`extract --gain`), e⁻/ADU; `None` measures what an
    /// extraction without one reports.
    pub gain: Option<f64>,
}

impl Default for AccuracySettings {
    /// docs/images.md's: σ = 1 px, sky 100 e⁻/px, read noise 5 e⁻, 256 × 256 frames with a
    /// star every 32 px (64 a frame), 5 frames (320 stars) per SNR.
    fn default() -> Self {
        Self {
            sigma_px: 1.0,
            sky: 100.0,
            read_noise: 5.0,
            size: 256,
            spacing: 32,
            frames: 5,
            gain: Some(1.0),
        }
    }
}

/// What one SNR gave: per-axis RMS error, the bound without and with the width fitted
/// (RMS over the stars' phases), the mean reported σ, the stars found and missed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Accuracy {
    pub snr: f64,
    pub rms: f64,
    pub bound_4: f64,
    pub bound_5: f64,
    pub mean_sigma: f64,
    pub n: usize,
    pub missed: usize,
}

/// Measures `centroider` at `snr` (stars at random sub-pixel phases, seeded by `seed`),
/// with the detector gain of `set` given to the extraction.
pub fn measure(snr: f64, centroider: Centroider, seed: u64, set: &AccuracySettings) -> Accuracy {
    let f = Frame {
        width: set.size,
        height: set.size,
        sky: set.sky,
        read_noise: set.read_noise,
        sigma_px: set.sigma_px,
        bias: 500.0,
    };
    let flux = BoundStar::flux_for_snr(snr, set.sigma_px, set.sky, set.read_noise);
    let opts = ExtractOptions {
        centroider,
        gain: set.gain,
        psf_sigma_px: set.sigma_px,
        ..ExtractOptions::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut se, mut b4, mut b5, mut sig, mut n, mut missed) = (0.0, 0.0, 0.0, 0.0, 0, 0);
    for _ in 0..set.frames {
        let truth = grid_stars(&f, set.spacing, |_| flux, &mut rng);
        let img = f.render(&truth, &mut rng);
        let ex = extract(&img, &opts).expect("valid options");
        for (t, s) in matched(&truth, &ex.stars) {
            let Some(s) = s else {
                missed += 1;
                continue;
            };
            se += (s.s - t.s).powi(2) + (s.l - t.l).powi(2);
            let star = BoundStar {
                flux,
                sky: set.sky,
                read_noise: set.read_noise,
                sigma_px: set.sigma_px,
                phase_s: t.s - t.s.round(),
                phase_l: t.l - t.l.round(),
                half_window: 8,
            };
            let (p4, p5) = (star.bound(false), star.bound(true));
            b4 += p4.sigma_s.powi(2) + p4.sigma_l.powi(2);
            b5 += p5.sigma_s.powi(2) + p5.sigma_l.powi(2);
            sig += s.sigma_s.powi(2) + s.sigma_l.powi(2);
            n += 1;
        }
    }
    let per_axis = |v: f64| (v / (2 * n.max(1)) as f64).sqrt();
    Accuracy {
        snr,
        rms: per_axis(se),
        bound_4: per_axis(b4),
        bound_5: per_axis(b5),
        mean_sigma: per_axis(sig),
        n,
        missed,
    }
}
