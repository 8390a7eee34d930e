//! The intensity-weighted centroid (docs/spec.md §14.3): first moments of the
//! background-subtracted pixels in a square window about the brightest pixel. Negative
//! values are kept (clipping them at zero would pull the centroid toward the window
//! centre); the window's truncation of the PSF wings still does, which is the pixel-phase
//! bias docs/images.md measures.
//!
//! σ_s² = Σ (s_i − s̄)² var_i / F², var_i = noise_i² + max(v_i, 0)/gain: the first-order
//! propagation of independent pixel noise through the ratio of moments.

/// One window pixel: position, background-subtracted value, noise σ (sky + read).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowPixel {
    pub s: f64,
    pub l: f64,
    pub value: f64,
    pub noise: f64,
}

/// A weighted centroid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weighted {
    pub s: f64,
    pub l: f64,
    pub flux: f64,
    pub sigma_s: f64,
    pub sigma_l: f64,
    pub sigma_flux: f64,
    /// FWHM of a Gaussian with the window's second moments (pixel box removed), px.
    pub fwhm_px: f64,
}

/// The centroid of `pixels`; `None` when their sum is not positive (nothing to weigh) or
/// the centroid falls outside the window's pixels: background-subtracted values are negative
/// as often as positive on a noise fluctuation, and a sum near zero then throws the weighted
/// mean anywhere (seen: s = 534.6 on a 512-px image, σ_s 128 px, SNR 0.27), which is no
/// position of a star.
pub fn weighted_centroid(pixels: &[WindowPixel], gain: Option<f64>) -> Option<Weighted> {
    let flux: f64 = pixels.iter().map(|p| p.value).sum();
    if flux.is_nan() || flux <= 0.0 {
        return None;
    }
    let s = pixels.iter().map(|p| p.s * p.value).sum::<f64>() / flux;
    let l = pixels.iter().map(|p| p.l * p.value).sum::<f64>() / flux;
    let inside = |v: f64, of: fn(&WindowPixel) -> f64| {
        let lo = pixels.iter().map(of).fold(f64::INFINITY, f64::min);
        let hi = pixels.iter().map(of).fold(f64::NEG_INFINITY, f64::max);
        v >= lo - 0.5 && v <= hi + 0.5
    };
    if !(inside(s, |p| p.s) && inside(l, |p| p.l)) {
        return None;
    }
    let var = |p: &WindowPixel| {
        p.noise * p.noise
            + gain
                .filter(|g| *g > 0.0)
                .map_or(0.0, |g| p.value.max(0.0) / g)
    };
    let (mut vs, mut vl, mut vf, mut m2) = (0.0, 0.0, 0.0, 0.0);
    for p in pixels {
        let v = var(p);
        let (ds, dl) = (p.s - s, p.l - l);
        vs += ds * ds * v;
        vl += dl * dl * v;
        vf += v;
        m2 += (ds * ds + dl * dl) * p.value;
    }
    // Second moment per axis minus the 1/12 px² of the pixel box.
    let sigma2 = (m2 / flux / 2.0 - 1.0 / 12.0).max(0.0);
    Some(Weighted {
        s,
        l,
        flux,
        sigma_s: vs.sqrt() / flux,
        sigma_l: vl.sqrt() / flux,
        sigma_flux: vf.sqrt(),
        fwhm_px: 2.0 * (2.0 * std::f64::consts::LN_2).sqrt() * sigma2.sqrt(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::extract::psf::pixel_fraction;

    #[test]
    fn centred_star_is_exact_and_offsets_are_pulled_inward() {
        let window = |s0: f64| -> Vec<WindowPixel> {
            let mut v = Vec::new();
            for l in -3..=3 {
                for s in -3..=3 {
                    v.push(WindowPixel {
                        s: s as f64,
                        l: l as f64,
                        value: 1000.0 * pixel_fraction(s as f64, l as f64, s0, 0.0, 1.2),
                        noise: 1.0,
                    });
                }
            }
            v
        };
        let c = weighted_centroid(&window(0.0), None).unwrap();
        assert!(c.s.abs() < 1e-12 && c.l.abs() < 1e-12);
        // FWHM of σ = 1.2 is 2.826 px; the ±3 px window trims the wings a little.
        assert!((c.fwhm_px - 2.826).abs() < 0.15, "fwhm {}", c.fwhm_px);
        let c = weighted_centroid(&window(0.4), None).unwrap();
        assert!(
            c.s < 0.4 && c.s > 0.3,
            "truncation bias toward the centre: {}",
            c.s
        );
        assert!(weighted_centroid(&[], None).is_none());
    }

    #[test]
    fn a_sum_near_zero_that_throws_the_centroid_off_the_window_is_no_star() {
        // Noise of both signs summing to a small positive flux: the weighted mean lands far
        // outside the 7 × 7 window (the real case: s = 534.6 on a 512-px image).
        let mut v = Vec::new();
        for l in -3..=3 {
            for s in -3..=3 {
                let value = if s == 3 {
                    5.0
                } else if s == -3 {
                    -4.9
                } else {
                    0.0
                };
                v.push(WindowPixel {
                    s: 100.0 + s as f64,
                    l: 50.0 + l as f64,
                    value,
                    noise: 1.0,
                });
            }
        }
        assert!(weighted_centroid(&v, None).is_none());
        // The same window with a star in it is measured.
        v[24].value += 200.0;
        let c = weighted_centroid(&v, None).unwrap();
        assert!(
            (c.s - 100.0).abs() < 1.5 && (c.l - 50.0).abs() < 0.5,
            "{c:?}"
        );
    }
}
