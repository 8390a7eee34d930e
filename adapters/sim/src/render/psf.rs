//! The point-spread function integrated over each pixel's area (docs/spec.md §14.2): pixel
//! (s, l) covers [s − ½, s + ½] × [l − ½, l + ½], so a Gaussian star at (x, y) puts the
//! fraction (Φ((s + ½ − x)/σ) − Φ((s − ½ − x)/σ)) · (same in l) of its light in it — exact
//! for any σ, with no sampling. The defocused PSF is a uniform disc convolved with that
//! Gaussian, done as a sum of Gaussians over a symmetric square grid of points in the disc
//! (spacing ≤ σ/2, so the grid does not show); the symmetry keeps the centroid exact.

use crate::render_section::{PsfKind, RenderSection};

/// A PSF as a set of equally weighted Gaussian components (offsets from the star, px).
#[derive(Clone, Debug, PartialEq)]
pub struct Psf {
    sigma: f64,
    offsets: Vec<(f64, f64)>,
}

/// Φ(z), the standard normal distribution function, from erfc so the tails keep their
/// relative accuracy.
fn phi(z: f64) -> f64 {
    0.5 * libm::erfc(-z / std::f64::consts::SQRT_2)
}

impl Psf {
    pub fn gaussian(sigma: f64) -> Self {
        Self {
            sigma,
            offsets: vec![(0.0, 0.0)],
        }
    }

    /// A uniform disc of `radius` px blurred by a Gaussian of `sigma` px.
    pub fn defocused(sigma: f64, radius: f64) -> Self {
        if radius <= 0.0 {
            return Self::gaussian(sigma);
        }
        let h = (sigma.min(1.0) / 2.0).min(radius);
        let n = (radius / h).ceil() as i64;
        let h = radius / n as f64;
        let mut offsets = Vec::new();
        for j in -n..=n {
            for i in -n..=n {
                let (dx, dy) = (i as f64 * h, j as f64 * h);
                if dx * dx + dy * dy <= radius * radius + 1e-12 {
                    offsets.push((dx, dy));
                }
            }
        }
        Self { sigma, offsets }
    }

    pub fn from_section(r: &RenderSection) -> Self {
        match r.psf {
            PsfKind::Gaussian => Self::gaussian(r.psf_sigma_px),
            PsfKind::Defocused => Self::defocused(r.psf_sigma_px, r.defocus_radius_px),
        }
    }

    /// Variance per axis, px² (σ² plus the disc's R²/4).
    pub fn variance(&self) -> f64 {
        let n = self.offsets.len() as f64;
        self.sigma * self.sigma + self.offsets.iter().map(|o| o.0 * o.0).sum::<f64>() / n
    }

    /// Half-width of the box that holds all but ~1e-9 of the light, px.
    pub fn reach(&self) -> f64 {
        let r = self
            .offsets
            .iter()
            .map(|o| o.0.abs().max(o.1.abs()))
            .fold(0.0, f64::max);
        r + 6.1 * self.sigma
    }

    /// Adds `electrons` of a star at (x, y) to `pixels` (`width` x `height`, row-major),
    /// clipped to the detector. Returns the light that fell on the detector and the largest
    /// value the star alone put in one pixel.
    pub fn deposit(
        &self,
        pixels: &mut [f32],
        width: usize,
        height: usize,
        x: f64,
        y: f64,
        electrons: f64,
    ) -> (f64, f64) {
        let reach = self.reach();
        let s0 = ((x - reach).floor().max(0.0)) as usize;
        let l0 = ((y - reach).floor().max(0.0)) as usize;
        let s1 = ((x + reach).ceil().min(width as f64 - 1.0)).max(-1.0);
        let l1 = ((y + reach).ceil().min(height as f64 - 1.0)).max(-1.0);
        if s1 < s0 as f64 || l1 < l0 as f64 || x + reach < 0.0 || y + reach < 0.0 {
            return (0.0, 0.0);
        }
        let (s1, l1) = (s1 as usize, l1 as usize);
        let (nw, nh) = (s1 - s0 + 1, l1 - l0 + 1);
        let mut stamp = vec![0.0f64; nw * nh];
        let w = electrons / self.offsets.len() as f64;
        let mut fx = vec![0.0; nw];
        let mut fy = vec![0.0; nh];
        for &(dx, dy) in &self.offsets {
            fractions(x + dx, self.sigma, s0, &mut fx);
            fractions(y + dy, self.sigma, l0, &mut fy);
            for (j, &b) in fy.iter().enumerate() {
                let row = &mut stamp[j * nw..(j + 1) * nw];
                let wb = w * b;
                for (v, &a) in row.iter_mut().zip(&fx) {
                    *v += wb * a;
                }
            }
        }
        let (mut total, mut peak) = (0.0, 0.0f64);
        for j in 0..nh {
            let dst = &mut pixels[(l0 + j) * width + s0..(l0 + j) * width + s0 + nw];
            for (d, &v) in dst.iter_mut().zip(&stamp[j * nw..(j + 1) * nw]) {
                *d += v as f32;
                total += v;
                peak = peak.max(v);
            }
        }
        (total, peak)
    }
}

/// `out[i]` = fraction of a unit Gaussian at `x` falling in pixel `first + i`.
fn fractions(x: f64, sigma: f64, first: usize, out: &mut [f64]) {
    let mut lo = phi((first as f64 - 0.5 - x) / sigma);
    for (i, o) in out.iter_mut().enumerate() {
        let hi = phi((first as f64 + i as f64 + 0.5 - x) / sigma);
        *o = hi - lo;
        lo = hi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_relative_eq;

    #[test]
    fn pixel_fractions_sum_to_one_and_centre_on_the_star() {
        for psf in [Psf::gaussian(0.7), Psf::defocused(1.0, 2.5)] {
            let (w, h) = (40, 30);
            let mut px = vec![0.0f32; w * h];
            let (x, y) = (17.3, 12.8);
            let (total, _) = psf.deposit(&mut px, w, h, x, y, 1.0e6);
            assert_relative_eq!(total, 1.0e6, max_relative = 1e-7);
            let (mut ms, mut ml) = (0.0, 0.0);
            for (i, &v) in px.iter().enumerate() {
                ms += (i % w) as f64 * v as f64;
                ml += (i / w) as f64 * v as f64;
            }
            assert!((ms / total - x).abs() < 1e-3, "{}", ms / total);
            assert!((ml / total - y).abs() < 1e-3, "{}", ml / total);
        }
        // The disc's variance: σ² + R²/4 within the grid's quadrature error.
        assert_relative_eq!(
            Psf::defocused(1.0, 2.0).variance(),
            1.0 + 1.0,
            max_relative = 0.02
        );
    }

    #[test]
    fn a_star_off_the_detector_deposits_its_visible_part_only() {
        let psf = Psf::gaussian(1.0);
        let mut px = vec![0.0f32; 20 * 30];
        // Centred on the left border pixel's edge: half the light is off the detector.
        let (total, _) = psf.deposit(&mut px, 20, 30, -0.5, 15.0, 1000.0);
        assert_relative_eq!(total, 500.0, max_relative = 1e-6);
        let (none, _) = psf.deposit(&mut px, 20, 30, -50.0, 15.0, 1000.0);
        assert_eq!(none, 0.0);
    }
}
