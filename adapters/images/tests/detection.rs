//! Detection completeness and false detections (docs/spec.md §14.3 targets).
//!
//! Settings: 10 frames of 512 × 512, PSF σ = 1.0 px, sky 100 e⁻/px, read noise 5 e⁻,
//! gain 1, bias 500; 196 stars a frame on a 36 px grid at random phases, SNR uniform in
//! [10, 12] (the hardest stars the target covers); 40 hot pixels a frame (single pixels
//! 30–3000 e⁻ above the sky) and 8 cosmic-ray tracks (2–8 px long, any direction,
//! 200–5000 e⁻ a pixel), placed anywhere. Extraction with the defaults (threshold 5σ,
//! min area 5, PSF fit, tile 64). A star is found when a detection lies within 1.5 px;
//! a detection is false when no star lies within 3 px.

mod common;

use common::{grid_stars, Frame, TrueStar};
use navcal_images::extract::crb::BoundStar;
use navcal_images::extract::{extract, ExtractOptions, Flags};
use navcal_images::Image;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn add_defects(img: &mut Image, rng: &mut ChaCha8Rng) {
    let (w, h) = (img.width(), img.height());
    for _ in 0..40 {
        let (s, l) = (rng.gen_range(0..w), rng.gen_range(0..h));
        let v = img.get(s, l).unwrap() + rng.gen_range(30.0..3000.0);
        img.set(s, l, v);
    }
    for _ in 0..8 {
        let (mut s, mut l) = (rng.gen_range(0.0..w as f64), rng.gen_range(0.0..h as f64));
        let angle: f64 = rng.gen_range(0.0..std::f64::consts::TAU);
        let len = rng.gen_range(2..=8);
        let amp = rng.gen_range(200.0..5000.0);
        for _ in 0..len {
            let (si, li) = (s.round() as i64, l.round() as i64);
            if si >= 0 && li >= 0 && (si as usize) < w && (li as usize) < h {
                let v = img.get(si as usize, li as usize).unwrap() + amp;
                img.set(si as usize, li as usize, v);
            }
            s += angle.cos();
            l += angle.sin();
        }
    }
}

#[test]
fn completeness_at_snr_10_and_false_detections_with_hot_pixels_and_cosmic_rays() {
    let f = Frame {
        width: 512,
        height: 512,
        sky: 100.0,
        read_noise: 5.0,
        sigma_px: 1.0,
        bias: 500.0,
    };
    let opts = ExtractOptions {
        gain: Some(1.0),
        ..ExtractOptions::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    let (mut stars, mut found, mut false_det, mut suspect, mut rejected, mut cleaned) =
        (0, 0, 0, 0, 0, 0);
    for _ in 0..10 {
        let truth: Vec<TrueStar> = grid_stars(
            &f,
            36,
            |r| BoundStar::flux_for_snr(r.gen_range(10.0..12.0), 1.0, 100.0, 5.0),
            &mut rng,
        );
        let mut img = f.render(&truth, &mut rng);
        add_defects(&mut img, &mut rng);
        let ex = extract(&img, &opts).unwrap();
        rejected += ex.stats.too_sharp;
        cleaned += ex.stats.defect_pixels;
        for t in &truth {
            stars += 1;
            if ex.stars.iter().any(|s| (s.s - t.s).hypot(s.l - t.l) < 1.5) {
                found += 1;
            }
        }
        for s in &ex.stars {
            if s.flags.contains(Flags::SUSPECT) {
                suspect += 1;
            }
            if !truth.iter().any(|t| (s.s - t.s).hypot(s.l - t.l) < 3.0) {
                false_det += 1;
                eprintln!("false detection: {s:?}");
            }
        }
    }
    let completeness = found as f64 / stars as f64;
    eprintln!(
        "{found}/{stars} stars found ({:.2} %), {false_det} false detections in 10 frames, \
         {cleaned} defect pixels cleaned, {rejected} too-sharp candidates rejected after, \
         {suspect} stars flagged suspect",
        100.0 * completeness
    );
    assert!(completeness >= 0.99, "completeness {completeness}");
    assert!(false_det <= 1, "{false_det} false detections in 10 frames");
    // 400 hot pixels and 80 tracks went in; the hot pixels more than 5σ (56 e⁻) above the
    // sky, 99 % of them, must have been found.
    assert!(cleaned >= 390, "only {cleaned} defect pixels cleaned");
}

#[test]
fn a_close_pair_is_deblended_and_flagged() {
    let f = Frame {
        width: 64,
        height: 64,
        sky: 100.0,
        read_noise: 5.0,
        sigma_px: 1.0,
        bias: 500.0,
    };
    let truth = [
        TrueStar {
            s: 30.2,
            l: 31.6,
            flux: 20_000.0,
        },
        TrueStar {
            s: 34.4,
            l: 32.1,
            flux: 8_000.0,
        },
    ];
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let img = f.render(&truth, &mut rng);
    let ex = extract(
        &img,
        &ExtractOptions {
            gain: Some(1.0),
            ..ExtractOptions::default()
        },
    )
    .unwrap();
    assert_eq!(ex.stars.len(), 2, "{:?}", ex.stars);
    for (t, s) in truth.iter().zip(&ex.stars) {
        assert!(s.flags.contains(Flags::BLENDED), "{s:?}");
        // The window of each leaves out the pixels nearer its twin; what is left of the
        // twin's wing still pulls it, by a few hundredths of a pixel at 4.2 px separation.
        assert!((s.s - t.s).hypot(s.l - t.l) < 0.15, "{s:?} vs {t:?}");
    }
}
