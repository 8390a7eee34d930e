//! Centroid accuracy against the Cramér–Rao bound (docs/images.md "Centroid accuracy").
//!
//! Settings: PSF σ = 1.0 px, sky 100 e⁻/px, read noise 5 e⁻, gain 1 e⁻/ADU, bias 500 ADU,
//! 256 × 256 frames with stars on a 32 px grid at uniform random sub-pixel phases (64 stars
//! a frame, 5 frames = 320 stars per SNR), SNR by the CCD equation with area 4πσ²
//! (`BoundStar::snr`). Extraction: defaults (threshold 5σ, min area 5, tile 64), the
//! detector gain given, PSF fit.

mod common;

use common::{Frame, TrueStar};
use navcal_images::extract::accuracy::{measure, Accuracy, AccuracySettings};
use navcal_images::extract::{extract_with_background, Background, Centroider, ExtractOptions};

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

fn run(snr: f64, centroider: Centroider, seed: u64) -> Accuracy {
    let a = measure(snr, centroider, seed, &AccuracySettings::default());
    assert_eq!(a.missed, 0, "stars not found at SNR {snr}");
    a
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

/// Without a gain the PSF fit's σ has no photon noise of the star in it: measured against the
/// actual scatter on the same frames as with the gain (issue 27; measured 1.001 / 0.857 at
/// SNR 20, 1.009 / 0.594 at 100, 0.974 / 0.504 at 300, the figures `navcal extract`'s note
/// quotes).
#[test]
fn reported_sigma_without_a_gain_against_the_scatter() {
    for (snr, seed, without) in [(20.0, 11, 0.857), (100.0, 12, 0.594), (300.0, 13, 0.504)] {
        let mut ratios = Vec::new();
        for gain in [Some(1.0), None] {
            let set = AccuracySettings {
                gain,
                ..AccuracySettings::default()
            };
            let a = measure(snr, Centroider::Psf, seed, &set);
            ratios.push(a.mean_sigma / a.rms);
        }
        eprintln!(
            "SNR {snr}: reported σ / RMS scatter {:.3} with the gain, {:.3} without",
            ratios[0], ratios[1]
        );
        assert!((ratios[0] - 1.0).abs() < 0.1, "SNR {snr}: {ratios:?}");
        assert!((ratios[1] - without).abs() < 0.01, "SNR {snr}: {ratios:?}");
    }
}
