//! Centroid accuracy against the Cramér–Rao bound (docs/images.md "Centroid accuracy").
//!
//! Settings: PSF σ = 1.0 px, sky 100 e⁻/px, read noise 5 e⁻, gain 1 e⁻/ADU, bias 500 ADU,
//! 256 × 256 frames with stars on a 32 px grid at uniform random sub-pixel phases (64 stars
//! a frame, 5 frames = 320 stars per SNR), SNR by the CCD equation with area 4πσ²
//! (`BoundStar::snr`). Extraction: defaults (threshold 5σ, min area 5, tile 64), the
//! detector gain given, PSF fit.

mod common;

use common::{grid_stars, Frame, TrueStar};
use navcal_images::extract::crb::BoundStar;
use navcal_images::extract::{
    extract, extract_with_background, Background, Centroider, ExtractOptions, Star,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const SIGMA: f64 = 1.0;
const SKY: f64 = 100.0;
const READ: f64 = 5.0;

fn frame() -> Frame {
    Frame {
        width: 256,
        height: 256,
        sky: SKY,
        read_noise: READ,
        sigma_px: SIGMA,
        bias: 500.0,
    }
}

/// Nearest extracted star within 1.5 px of each true star.
fn matched<'a>(truth: &[TrueStar], stars: &'a [Star]) -> Vec<(TrueStar, Option<&'a Star>)> {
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

struct Errors {
    rms: f64,
    bound_4: f64,
    bound_5: f64,
    mean_sigma: f64,
    n: usize,
}

fn run(snr: f64, centroider: Centroider, seed: u64) -> Errors {
    let f = frame();
    let flux = BoundStar::flux_for_snr(snr, SIGMA, SKY, READ);
    let opts = ExtractOptions {
        centroider,
        gain: Some(1.0),
        ..ExtractOptions::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let (mut se, mut b4, mut b5, mut sig, mut n) = (0.0, 0.0, 0.0, 0.0, 0usize);
    for _ in 0..5 {
        let truth = grid_stars(&f, 32, |_| flux, &mut rng);
        let img = f.render(&truth, &mut rng);
        let ex = extract(&img, &opts).unwrap();
        for (t, s) in matched(&truth, &ex.stars) {
            let s =
                s.unwrap_or_else(|| panic!("star at ({}, {}) not found at SNR {snr}", t.s, t.l));
            se += (s.s - t.s).powi(2) + (s.l - t.l).powi(2);
            let star = BoundStar {
                flux,
                sky: SKY,
                read_noise: READ,
                sigma_px: SIGMA,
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
    let per_axis = |v: f64| (v / (2 * n) as f64).sqrt();
    Errors {
        rms: per_axis(se),
        bound_4: per_axis(b4),
        bound_5: per_axis(b5),
        mean_sigma: per_axis(sig),
        n,
    }
}

#[test]
fn psf_fit_error_is_within_1_15_of_the_cramer_rao_bound() {
    for (snr, seed) in [(20.0, 11), (100.0, 12)] {
        let psf = run(snr, Centroider::Psf, seed);
        let wc = run(snr, Centroider::Weighted, seed);
        eprintln!(
            "SNR {snr}: {} stars; PSF fit RMS {:.5} px/axis, bound (s,l,F,b) {:.5}, bound with width \
             {:.5}, ratio {:.3}; reported σ {:.5}; weighted centroid RMS {:.5} ({:.2}x the bound)",
            psf.n,
            psf.rms,
            psf.bound_4,
            psf.bound_5,
            psf.rms / psf.bound_4,
            psf.mean_sigma,
            wc.rms,
            wc.rms / wc.bound_4
        );
        assert!(psf.n >= 300);
        assert!(
            psf.rms <= 1.15 * psf.bound_4,
            "SNR {snr}: PSF fit RMS {} vs bound {}",
            psf.rms,
            psf.bound_4
        );
        // The reported σ is the fit's covariance: it must describe the actual scatter.
        assert!(
            (psf.mean_sigma / psf.rms - 1.0).abs() < 0.15,
            "SNR {snr}: reported σ {} vs RMS {}",
            psf.mean_sigma,
            psf.rms
        );
        // The weighted centroid is no better than the bound, and worse than the fit.
        assert!(wc.rms > psf.rms, "weighted {} vs fit {}", wc.rms, psf.rms);
    }
}

#[test]
fn weighted_centroid_pixel_phase_bias() {
    // Noiseless star, flat known background: the weighted centroid's error is its bias.
    let f = Frame {
        width: 32,
        height: 32,
        ..frame()
    };
    let bg = Background::flat(32, 32, (f.sky + f.bias) as f32, 10.0);
    let flux = 20_000.0;
    let mut biases = Vec::new();
    for phase in [0.0, 0.1, 0.2, 0.3, 0.4] {
        let truth = [TrueStar {
            s: 16.0 + phase,
            l: 16.0,
            flux,
        }];
        let img = f.render_noiseless(&truth);
        let get = |c| {
            let o = ExtractOptions {
                centroider: c,
                ..ExtractOptions::default()
            };
            let ex = extract_with_background(&img, &bg, &o).unwrap();
            assert_eq!(ex.stars.len(), 1);
            ex.stars[0].clone()
        };
        let w = get(Centroider::Weighted);
        let p = get(Centroider::Psf);
        biases.push((phase, w.s - truth[0].s));
        assert!(
            (p.s - truth[0].s).abs() < 1e-5,
            "PSF fit at phase {phase}: {}",
            p.s
        );
        assert!((w.l - 16.0).abs() < 1e-9);
    }
    eprintln!("weighted centroid bias (phase, bias px): {biases:?}");
    // Centred: no bias by symmetry. Off-centre the ±3σ window trims the far wing, pulling
    // the centroid toward the window centre: negative, largest near phase 0.3–0.4, and
    // small beside the noise at any practical SNR (< 0.01 px for σ = 1 px).
    assert!(biases[0].1.abs() < 1e-9);
    for &(phase, b) in &biases[1..] {
        assert!(b < 0.0 && b > -0.01, "phase {phase}: bias {b}");
    }
}
