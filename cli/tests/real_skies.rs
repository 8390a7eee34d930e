//! Other people's skies through `navcal extract` (issue 21; docs/spec.md §14.1, §14.3): the
//! files star trackers and amateurs write — 8-bit JPEG, BMP, 8-bit PNG, colour PNG and JPEG —
//! are read, and dark 8-bit frames do not break the noise estimate.
//!
//! - Four real frames of a 27.6° camera (`adapters/images/tests/data/real/granasat/`, credit
//!   in the README there): with the default flags `extract` reads each, and its detections
//!   include nearly all the field stars astrometry.net matched on the same frame.
//! - A dark 8-bit frame (sky 1–2 DN, written here with an independent Gaussian PSF): the
//!   stars are found, no flood of false detections, every SNR finite.
//! - An image with more detections than a star field holds is reported and skipped.
//! - The same synthetic field as 16-bit grey PNG, 8-bit colour PNG and colour and grey JPEG
//!   at quality 75–95: the same stars, centroids within stated tolerances.

mod common;
use common::{run, s, stderr};

use std::path::{Path, PathBuf};

use image::{codecs::jpeg::JpegEncoder, ExtendedColorType, ImageEncoder};
use navcal_images::extract::{read_stars, StarRow};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const REAL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../adapters/images/tests/data/real/granasat"
);

/// A camera file of `w` × `h` pixels (the lens does not matter to `extract`).
fn camera(dir: &Path, w: usize, h: usize) -> PathBuf {
    let p = dir.join("camera.toml");
    std::fs::write(
        &p,
        format!(
            "[detector]\nwidth = {w}\nheight = {h}\npixel_pitch_mm = 0.00465\n\n[external]\npitch_deg = 0.0\nroll_deg = 0.0\nyaw_deg = 0.0\n\n[internal]\nmodel = \"pinhole\"\nfocal_mm = 12.4\nx0_px = 0.0\ny0_px = 0.0\n"
        ),
    )
    .unwrap();
    p
}

/// `navcal extract` of `images` with `flags`: its stars (exit 0 asserted) and stderr.
fn extract(dir: &Path, cam: &Path, images: &[PathBuf], flags: &[&str]) -> (Vec<StarRow>, String) {
    let out = dir.join("stars.csv");
    let mut args = vec!["extract", "--camera", s(cam), "--out", s(&out)];
    args.extend_from_slice(flags);
    args.extend(images.iter().map(|p| s(p)));
    let o = run(&args);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    (read_stars(&out).unwrap(), err)
}

/// astrometry.net's matched field stars of a frame: `(x_px, y_px)`, 0-based.
fn matched(name: &str) -> Vec<(f64, f64)> {
    let text = std::fs::read_to_string(Path::new(REAL).join(format!("{name}_stars.csv"))).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let c: Vec<f64> = l.split(',').take(2).map(|v| v.parse().unwrap()).collect();
            (c[0], c[1])
        })
        .collect()
}

fn nearest(stars: &[&StarRow], s0: f64, l0: f64) -> f64 {
    stars
        .iter()
        .map(|r| (r.star.s - s0).hypot(r.star.l - l0))
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn real_jpeg_bmp_and_png_frames_give_astrometry_nets_stars() {
    // The least share of astrometry.net's matched stars each frame must have detected
    // within 1.5 px, with the default flags (measured: 72.4 %, 89.0 %, 99.8 %, 76.4 %).
    // The misses of the first and last frame are their brightest, undersampled stars
    // (peaks of 255 beside neighbours of 40-110 DN): the default PSF σ of 1 px makes the
    // sharpness test reject them as hot pixels; measuring the PSF from the images is
    // issue 21's next item.
    let frames = [
        ("IMG_007985", "jpg", 0.70),
        ("cisne_02sec", "jpg", 0.85),
        ("test_image9", "bmp", 0.95),
        ("andromeda_05sec", "png", 0.74),
    ];
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path(), 1280, 960);
    let images: Vec<PathBuf> = frames
        .iter()
        .map(|(n, e, _)| Path::new(REAL).join(format!("{n}.{e}")))
        .collect();
    let (rows, err) = extract(dir.path(), &cam, &images, &[]);
    assert!(!err.contains("skipped"), "{err}");
    let (mut all, mut found, mut shares) = (0, 0, Vec::new());
    for (i, (name, ext, least)) in frames.iter().enumerate() {
        let stars: Vec<&StarRow> = rows.iter().filter(|r| r.image == i as u64).collect();
        assert!(stars
            .iter()
            .all(|r| r.star.snr.is_finite() && r.star.snr > 0.0));
        let truth = matched(name);
        let hit = truth
            .iter()
            .filter(|&&(x, y)| nearest(&stars, x, y) <= 1.5)
            .count();
        let share = hit as f64 / truth.len() as f64;
        eprintln!(
            "{name}.{ext}: {} detections, {hit} of astrometry.net's {} matched stars within 1.5 px ({:.1} %)",
            stars.len(),
            truth.len(),
            100.0 * share
        );
        shares.push((name, share, *least, stars.len(), truth.len()));
        (all, found) = (all + truth.len(), found + hit);
    }
    eprintln!("all frames: {found} of {all} matched stars detected");
    // 1100 of 1207 measured (91.1 %).
    assert!(found as f64 >= 0.88 * all as f64, "{found} of {all}");
    for (name, share, least, n, truth) in shares {
        assert!(share >= least, "{name}: {share}");
        // Not a flood: at most 10x the stars astrometry.net matched.
        assert!(n <= 10 * truth, "{name}: {n}");
    }
}

/// A Gaussian of σ `sigma` integrated over pixel (s, l), for a star at (s0, l0): the test's
/// own PSF, not the renderer's.
fn gauss_pixel(s: f64, l: f64, s0: f64, l0: f64, sigma: f64) -> f64 {
    let axis = |p: f64, c: f64| {
        let k = std::f64::consts::SQRT_2 * sigma;
        0.5 * (libm_erf((p + 0.5 - c) / k) - libm_erf((p - 0.5 - c) / k))
    };
    axis(s, s0) * axis(l, l0)
}

/// erf by Abramowitz & Stegun 7.1.26 (|error| < 1.5e-7): enough for a test's PSF.
fn libm_erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let y = 1.0
        - (((((1.061_405_429 * t - 1.453_152_027) * t) + 1.421_413_741) * t - 0.284_496_736) * t
            + 0.254_829_592)
            * t
            * (-x * x).exp();
    y.copysign(x)
}

/// A field of `w` × `h` float pixels: sky `sky` with Gaussian noise `noise` (seeded) and
/// the stars `(s, l, flux)` of PSF σ `sigma`.
fn field(
    w: usize,
    h: usize,
    sky: f64,
    noise: f64,
    stars: &[(f64, f64, f64)],
    sigma: f64,
    seed: u64,
) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n = Normal::new(0.0, noise).unwrap();
    let mut px = Vec::with_capacity(w * h);
    for l in 0..h {
        for s in 0..w {
            let mut v = sky + n.sample(&mut rng);
            for &(s0, l0, f) in stars {
                if (s as f64 - s0).abs() < 8.0 && (l as f64 - l0).abs() < 8.0 {
                    v += f * gauss_pixel(s as f64, l as f64, s0, l0, sigma);
                }
            }
            px.push(v);
        }
    }
    px
}

/// Stars on a grid with sub-pixel offsets, fluxes from `lo` to `hi`.
fn grid(w: usize, h: usize, step: usize, lo: f64, hi: f64) -> Vec<(f64, f64, f64)> {
    let mut out = Vec::new();
    let (nx, ny) = ((w - step) / step, (h - step) / step);
    for j in 0..ny {
        for i in 0..nx {
            let k = (j * nx + i) as f64;
            let n = (nx * ny) as f64;
            out.push((
                (step * (i + 1)) as f64 + 0.37 * ((k * 0.61) % 1.0) - 0.2,
                (step * (j + 1)) as f64 + 0.41 * ((k * 0.37) % 1.0) - 0.2,
                lo * (hi / lo).powf(k / (n - 1.0).max(1.0)),
            ));
        }
    }
    out
}

fn write_png(path: &Path, w: usize, h: usize, data: &[u8], colour: ExtendedColorType) {
    let f = std::fs::File::create(path).unwrap();
    image::codecs::png::PngEncoder::new(f)
        .write_image(data, w as u32, h as u32, colour)
        .unwrap();
}

fn write_jpeg(path: &Path, w: usize, h: usize, data: &[u8], colour: ExtendedColorType, q: u8) {
    let f = std::fs::File::create(path).unwrap();
    JpegEncoder::new_with_quality(f, q)
        .write_image(data, w as u32, h as u32, colour)
        .unwrap();
}

fn to_u8(v: f64) -> u8 {
    v.round().clamp(0.0, 255.0) as u8
}

#[test]
fn a_dark_8_bit_frame_gives_its_stars_and_finite_snrs() {
    let (w, h) = (320, 240);
    // Sky 1.4 DN, σ 0.35 DN before rounding: nearly every sky pixel is 1 or 2.
    // Peaks of 16–190 DN (flux / 2πσ²).
    let stars = grid(w, h, 40, 100.0, 1200.0);
    let px = field(w, h, 1.4, 0.35, &stars, 1.0, 21);
    let bytes: Vec<u8> = px.iter().map(|&v| to_u8(v)).collect();
    let sky: Vec<u8> = bytes.iter().copied().filter(|&b| b <= 3).collect();
    let ones_twos = sky.iter().filter(|&&b| b == 1 || b == 2).count();
    assert!(ones_twos as f64 > 0.9 * (w * h) as f64, "{ones_twos}");
    let dir = tempfile::tempdir().unwrap();
    let img = dir.path().join("dark.png");
    write_png(&img, w, h, &bytes, ExtendedColorType::L8);
    let cam = camera(dir.path(), w, h);
    let (rows, err) = extract(dir.path(), &cam, &[img], &[]);
    assert!(!err.contains("skipped"), "{err}");
    let all: Vec<&StarRow> = rows.iter().collect();
    let found = stars
        .iter()
        .filter(|&&(s0, l0, _)| nearest(&all, s0, l0) < 0.3)
        .count();
    let false_det = rows
        .iter()
        .filter(|r| {
            stars
                .iter()
                .all(|&(s0, l0, _)| (r.star.s - s0).hypot(r.star.l - l0) > 3.0)
        })
        .count();
    eprintln!(
        "dark frame: {found} of {} stars within 0.3 px, {false_det} false detections of {}",
        stars.len(),
        rows.len()
    );
    assert_eq!(found, stars.len());
    assert!(false_det <= 2, "{false_det}");
    assert!(rows.iter().all(|r| r.star.snr.is_finite()));
}

#[test]
fn an_implausible_number_of_detections_is_reported_and_the_image_skipped() {
    let (w, h) = (200, 200);
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path(), w, h);
    // A "star" every 8 px: 576 on 0.04 megapixels, 14 400 per megapixel.
    let crowd = grid(w, h, 8, 500.0, 500.0);
    let px = field(w, h, 20.0, 3.0, &crowd, 0.8, 3);
    let sparse = grid(w, h, 50, 500.0, 1200.0);
    let ok_px = field(w, h, 20.0, 3.0, &sparse, 1.0, 4);
    let (a, b) = (dir.path().join("a.png"), dir.path().join("b.png"));
    for (p, v) in [(&a, &ok_px), (&b, &px)] {
        let bytes: Vec<u8> = v.iter().map(|&x| to_u8(x)).collect();
        write_png(p, w, h, &bytes, ExtendedColorType::L8);
    }
    let (rows, err) = extract(dir.path(), &cam, &[a, b.clone()], &[]);
    eprintln!("{err}");
    assert!(
        err.contains("skipped image 1")
            && err.contains(s(&b))
            && err.contains("detections on 200 x 200 pixels")
            && err.contains("more than the 200"),
        "{err}"
    );
    assert!(rows.iter().all(|r| r.image == 0));
    assert_eq!(rows.len(), sparse.len());
}

/// Detections of `rows` matched to the grey reference `reference` (SNR ≥ `min_snr` there):
/// how many are found within 1 px, and the largest and RMS centroid difference.
fn compare(reference: &[StarRow], rows: &[StarRow], min_snr: f64) -> (usize, usize, f64, f64) {
    let all: Vec<&StarRow> = rows.iter().collect();
    let (mut n, mut found, mut worst, mut ss) = (0, 0, 0f64, 0f64);
    for r in reference.iter().filter(|r| r.star.snr >= min_snr) {
        n += 1;
        let d = nearest(&all, r.star.s, r.star.l);
        if d < 1.0 {
            found += 1;
            worst = worst.max(d);
            ss += d * d;
        }
    }
    (n, found, worst, (ss / found.max(1) as f64).sqrt())
}

#[test]
fn colour_png_and_jpeg_give_the_stars_of_the_grey_16_bit_file() {
    let (w, h) = (320, 256);
    let stars = grid(w, h, 32, 400.0, 6000.0);
    // In the 8-bit files the field is scaled by 1/4: sky 5 DN, σ 0.5 DN, the brightest
    // peak 6000/4/(2π·1.3²) ≈ 140 DN in grey, 212 in the green channel (no saturation).
    let px = field(w, h, 20.0, 2.0, &stars, 1.3, 77);
    let scale = 0.25;
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path(), w, h);
    // The reference: 16-bit grey, the field × 64 (no rounding loss; the encoder takes
    // native-endian samples).
    let grey16: Vec<u8> = px
        .iter()
        .flat_map(|&v| ((v * scale * 64.0).round().clamp(0.0, 65535.0) as u16).to_ne_bytes())
        .collect();
    let reference = dir.path().join("grey16.png");
    write_png(&reference, w, h, &grey16, ExtendedColorType::L16);
    // A debayered colour frame: the light split 0.3 / 0.5 / 0.2 over R, G, B.
    let rgb: Vec<u8> = px
        .iter()
        .flat_map(|&v| [0.3, 0.5, 0.2].map(|f| to_u8(v * scale * f * 3.0)))
        .collect();
    let grey8: Vec<u8> = px.iter().map(|&v| to_u8(v * scale)).collect();
    let colour_png = dir.path().join("colour.png");
    write_png(&colour_png, w, h, &rgb, ExtendedColorType::Rgb8);
    let mut files = vec![("16-bit grey PNG", reference), ("RGB PNG", colour_png)];
    for q in [75u8, 95] {
        let p = dir.path().join(format!("colour-q{q}.jpg"));
        write_jpeg(&p, w, h, &rgb, ExtendedColorType::Rgb8, q);
        files.push((
            if q == 75 {
                "RGB JPEG q75"
            } else {
                "RGB JPEG q95"
            },
            p,
        ));
        let p = dir.path().join(format!("grey-q{q}.jpg"));
        write_jpeg(&p, w, h, &grey8, ExtendedColorType::L8, q);
        files.push((
            if q == 75 {
                "grey JPEG q75"
            } else {
                "grey JPEG q95"
            },
            p,
        ));
    }
    let paths: Vec<PathBuf> = files.iter().map(|(_, p)| p.clone()).collect();
    let (rows, err) = extract(dir.path(), &cam, &paths, &["--psf-sigma-px", "1.3"]);
    assert!(!err.contains("skipped"), "{err}");
    let of = |i: usize| -> Vec<StarRow> {
        rows.iter()
            .filter(|r| r.image == i as u64)
            .cloned()
            .collect()
    };
    let grey = of(0);
    let truth_found = stars
        .iter()
        .filter(|&&(s0, l0, _)| nearest(&grey.iter().collect::<Vec<_>>(), s0, l0) < 0.3)
        .count();
    assert_eq!(truth_found, stars.len(), "the reference finds every star");
    let mut results = Vec::new();
    for (i, (name, _)) in files.iter().enumerate().skip(1) {
        let (n, found, worst, rms) = compare(&grey, &of(i), 20.0);
        eprintln!(
            "{name}: {found} of the reference's {n} stars of SNR >= 20, centroid difference RMS {rms:.3} px, worst {worst:.3} px"
        );
        results.push((*name, n, found, worst, rms));
    }
    for (name, n, found, worst, rms) in results {
        if name.contains("PNG") {
            // Rounding three channels adds 1/4 DN² of noise: the same stars, to 0.1 px.
            assert_eq!(found, n, "{name}");
            assert!(worst < 0.1 && rms < 0.05, "{name}: {worst} {rms}");
        } else {
            // JPEG's 8 × 8 quantisation moves faint stars by up to ~1 px and can lose one.
            assert!(found as f64 >= 0.95 * n as f64, "{name}: {found} of {n}");
            assert!(rms < JPEG_RMS_PX, "{name}: {worst} {rms}");
        }
    }
}

/// The largest RMS centroid difference of a JPEG (quality 75-95) from the 16-bit grey
/// file, px, for the stars of SNR >= 20.
const JPEG_RMS_PX: f64 = 0.3;
