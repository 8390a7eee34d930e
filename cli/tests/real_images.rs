//! The two real night-sky images of `adapters/images/tests/data/real/` (esa/tetra3 test data,
//! credit in the README there) through the binary, from the pixels to a calibration:
//! `extract` → `identify` against Hipparcos with each image's 0.1°-off prior corrected on its
//! own → `calibrate` of the internal model with a free attitude per image (docs/images.md,
//! "Real images"). There is no truth, so the test checks what can be checked without one:
//! the bright stars are identified, the two images alone give the same field of view, and the
//! residual after calibration is a few arcseconds.
//!
//! Hipparcos comes from `eval "$(bash scripts/fetch-test-catalogs.sh)"` (`NAVCAL_HIP2_FILE`);
//! like the other real-catalog tests these are `#[ignore]`d and `bash scripts/test.sh` runs
//! them with `--ignored`, when a missing catalog fails them.
//!
//! Why these flags: the stars are sharp (fitted FWHM ≈ 1.5 px, σ ≈ 0.65 px), so the matched
//! filter and the sharpness test use σ = 0.7 px (the default 1 px flags most stars suspect);
//! the nominal 35 mm focal length is 0.9 % short, 5.5 px at the corners, so the match
//! tolerance is 6 px instead of 3 (with the calibrated 35.3 mm, 3 px finds the same stars).
//! Only the internal model is free: with no ADCS and one attitude per image free, the
//! mounting is the same rotation as the attitudes (held at 0), and so is the principal point
//! to first order (held at the detector centre for the pinhole and strict models).

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use std::sync::OnceLock;

mod common;
use common::{csv_rows, num, ok, s};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../adapters/images/tests/data/real"
);
const IMAGES: [&str; 2] = ["Alt40_Azi-135.tiff", "Alt60_Azi-135.tiff"];
/// The detector's size, pixels (the camera file's).
const WIDTH_PX: f64 = 1024.0;
const HEIGHT_PX: f64 = 768.0;

fn data(name: &str) -> PathBuf {
    Path::new(DATA).join(name)
}

fn hip2_file() -> PathBuf {
    match std::env::var_os("NAVCAL_HIP2_FILE") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => panic!(
            "NAVCAL_HIP2_FILE is not set: run eval \"$(bash scripts/fetch-test-catalogs.sh)\" \
             first (bash scripts/test.sh does)"
        ),
    }
}

/// The front half, run once for all the tests: stars, and identifications down to
/// magnitude 8 (the calibration's input) and 7 (the bright stars).
struct FrontHalf {
    _dir: tempfile::TempDir,
    dir: PathBuf,
    stars: PathBuf,
    ident8: PathBuf,
    ident7: PathBuf,
}

fn identify(dir: &Path, stars: &Path, mag: &str) -> PathBuf {
    let out = dir.join(format!("ident-{mag}.csv"));
    let hip = hip2_file();
    ok(&[
        "identify",
        "--camera",
        s(&data("camera.toml")),
        "--stars",
        s(stars),
        "--attitude",
        s(&data("attitude.csv")),
        "--catalog",
        s(&hip),
        "--mag-limit",
        mag,
        "--prior",
        "per-image",
        "--tolerance-px",
        "6",
        "--out",
        s(&out),
    ]);
    out
}

fn front_half() -> &'static FrontHalf {
    static FH: OnceLock<FrontHalf> = OnceLock::new();
    FH.get_or_init(|| {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path().to_path_buf();
        let stars = dir.join("stars.csv");
        let images: Vec<PathBuf> = IMAGES.iter().map(|n| data(n)).collect();
        let camera = data("camera.toml");
        let mut args = vec![
            "extract",
            "--camera",
            s(&camera),
            "--out",
            s(&stars),
            "--psf-sigma-px",
            "0.7",
            "--saturation",
            "65535",
        ];
        args.extend(images.iter().map(|p| s(p)));
        ok(&args);
        let ident8 = identify(&dir, &stars, "8");
        let ident7 = identify(&dir, &stars, "7");
        FrontHalf {
            _dir: tmp,
            dir,
            stars,
            ident8,
            ident7,
        }
    })
}

/// The identification report (`OBS_STEM.identify.csv`) of an observation file, by image.
fn report(ident: &Path) -> Vec<HashMap<String, String>> {
    let stem = ident.file_stem().unwrap().to_string_lossy();
    let rows = csv_rows(&ident.with_file_name(format!("{stem}.identify.csv")));
    assert_eq!(rows.len(), 2, "one report row per image");
    rows
}

#[test]
#[ignore = "needs the real catalogs (NAVCAL_HIP2_FILE, NAVCAL_GAIA_FILE): bash scripts/test.sh runs it"]
fn real_images_bright_stars_identified() {
    let fh = front_half();
    // Every catalog star to magnitude 7 that falls on the detector is found and identified:
    // 15 in the 40° image, 19 in the 60° one (measured).
    for r in report(&fh.ident7) {
        let (matched, missed) = (num(&r, "matched"), num(&r, "unmatched_predictions"));
        println!(
            "mag 7, image {}: {matched} matched, {missed} predicted but not found",
            r["image"]
        );
        assert_eq!(r["status"], "identified");
        assert!(
            matched >= 12.0,
            "image {}: {matched} stars to mag 7",
            r["image"]
        );
        assert!(matched >= 0.95 * (matched + missed), "image {}", r["image"]);
    }
    // To magnitude 8: 49 of 60 and 52 of 55 (the 40° image looks through more air).
    for r in report(&fh.ident8) {
        let (matched, missed) = (num(&r, "matched"), num(&r, "unmatched_predictions"));
        println!(
            "mag 8, image {}: {matched} matched, {missed} predicted but not found",
            r["image"]
        );
        assert!(
            matched >= 40.0,
            "image {}: {matched} stars to mag 8",
            r["image"]
        );
        assert!(matched >= 0.75 * (matched + missed), "image {}", r["image"]);
    }
    // And the bright detections are stars of the catalog: of those with SNR ≥ 10, 24 of 24
    // and 33 of 35 are identified (the two left are a blend the fit gave up on and a star
    // fainter than magnitude 8).
    let stars = csv_rows(&fh.stars);
    let ident = csv_rows(&fh.ident8);
    for image in ["0", "1"] {
        let bright: Vec<_> = stars
            .iter()
            .filter(|r| r["image"] == image && num(r, "snr") >= 10.0)
            .collect();
        let found = bright
            .iter()
            .filter(|b| {
                ident.iter().any(|i| {
                    i["image"] == image
                        && (num(i, "s") - num(b, "s")).abs() < 1e-6
                        && (num(i, "l") - num(b, "l")).abs() < 1e-6
                })
            })
            .count();
        println!(
            "image {image}: {found} of {} detections with SNR >= 10 identified",
            bright.len()
        );
        assert!(
            bright.len() >= 20,
            "image {image}: {} bright detections",
            bright.len()
        );
        assert!(
            found as f64 >= 0.9 * bright.len() as f64,
            "image {image}: {found} of {}",
            bright.len()
        );
    }
}

/// `navcal calibrate` of the internal model with one free attitude per image: the JSON and
/// the residual RMS per axis in arcseconds (the stderr line; the JSON holds the whitened one).
fn calibrate(obs: &Path, model: &str, out: &Path) -> (serde_json::Value, f64) {
    let camera = data("camera.toml");
    let mut args = vec![
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(obs),
        "--out",
        s(out),
        "--model",
        model,
        "--scheme",
        "internal-only",
        // A loose prior: the priors are ≈ 0.1° = 360″ off.
        "--attitude-sigma-arcsec",
        "3600",
    ];
    if model != "polynomial" {
        args.extend(["--fix", "x0,y0"]);
    }
    let o = ok(&args);
    let err = String::from_utf8_lossy(&o.stderr);
    let line = err
        .lines()
        .find(|l| l.contains("residual rms per axis"))
        .unwrap_or_else(|| panic!("no residual line in {err}"));
    let arcsec: f64 = line
        .split(" px = ")
        .nth(1)
        .and_then(|t| t.split(' ').next())
        .and_then(|t| t.parse().ok())
        .unwrap_or_else(|| panic!("no arcsec in {line}"));
    let json = serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    (json, arcsec)
}

/// The field of view across the 1024 columns, degrees, that a calibration implies: the
/// angle between the lines of sight (`navcal los`, the model's own mapping, distortion
/// included) of the outer edges of the centre row.
fn fov_deg(calib: &Path) -> f64 {
    let pixels = calib.with_extension("pixels.csv");
    let (right, row) = (WIDTH_PX - 0.5, 0.5 * (HEIGHT_PX - 1.0));
    std::fs::write(&pixels, format!("s,l\n-0.5,{row}\n{right},{row}\n")).unwrap();
    let o = ok(&["los", "--calib", s(calib), "--pixels", s(&pixels)]);
    let text = String::from_utf8(o.stdout).unwrap();
    let los: Vec<[f64; 3]> = text
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').skip(2).map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect();
    assert_eq!(los.len(), 2, "{text}");
    let dot: f64 = (0..3).map(|i| los[0][i] * los[1][i]).sum();
    dot.clamp(-1.0, 1.0).acos().to_degrees()
}

/// The rows of one image.
fn one_image(obs: &Path, image: &str, out: &Path) {
    let text = std::fs::read_to_string(obs).unwrap();
    let mut lines = text.lines();
    let mut kept = vec![lines.next().unwrap()];
    kept.extend(lines.filter(|l| l.split(',').next() == Some(image)));
    std::fs::write(out, kept.join("\n") + "\n").unwrap();
}

#[test]
#[ignore = "needs the real catalogs (NAVCAL_HIP2_FILE, NAVCAL_GAIA_FILE): bash scripts/test.sh runs it"]
fn real_images_agree_on_field_of_view() {
    let fh = front_half();
    for model in ["pinhole", "strict", "polynomial"] {
        let fov: Vec<f64> = ["0", "1"]
            .iter()
            .map(|image| {
                let obs = fh.dir.join(format!("image{image}.csv"));
                one_image(&fh.ident8, image, &obs);
                let out = fh.dir.join(format!("fov-{model}-{image}.json"));
                calibrate(&obs, model, &out);
                fov_deg(&out)
            })
            .collect();
        let diff_arcsec = (fov[0] - fov[1]).abs() * 3600.0;
        println!(
            "{model}: field of view {:.4}° (40° image), {:.4}° (60° image), differ by {diff_arcsec:.1}″",
            fov[0], fov[1]
        );
        // 11.4° nominally (35 mm); the images say 11.42°.
        for f in &fov {
            assert!((11.35..11.5).contains(f), "{model}: {f}°");
        }
        // 20″ of 41 000″ (5e-4): half a pixel at the detector's edges. Measured 4.5″ (pinhole),
        // 4.4″ (strict), 12″ (polynomial, 10 coefficients an axis from ~50 stars);
        // differential refraction alone differs by ~10″ vertically between the images.
        assert!(diff_arcsec < 20.0, "{model}: {diff_arcsec}″");
    }
}

#[test]
#[ignore = "needs the real catalogs (NAVCAL_HIP2_FILE, NAVCAL_GAIA_FILE): bash scripts/test.sh runs it"]
fn real_images_residual_rms_after_calibration() {
    let fh = front_half();
    let mut rms = HashMap::new();
    for model in ["pinhole", "strict", "polynomial"] {
        let out = fh.dir.join(format!("calib-{model}.json"));
        let (calib, arcsec) = calibrate(&fh.ident8, model, &out);
        assert_eq!(calib["input"]["images"].as_u64(), Some(2));
        assert_eq!(calib["verdict"]["status"], "converged", "{model}");
        println!(
            "{model}: {} stars, residual RMS per axis {arcsec:.2}″, field of view {:.4}°",
            calib["input"]["rows"],
            fov_deg(&out)
        );
        rms.insert(model, arcsec);
    }
    // Measured: pinhole 4.98″, strict 3.79″, polynomial 3.59″ (the pixel is 40.3″).
    assert!(rms["pinhole"] < 6.0, "{rms:?}");
    assert!(rms["strict"] < 4.5, "{rms:?}");
    assert!(rms["polynomial"] < 4.5, "{rms:?}");
    // The lens has radial distortion (k1 ≈ 4.6e-9 px⁻², 6 σ): the pinhole cannot follow it.
    assert!(rms["strict"] < 0.9 * rms["pinhole"], "{rms:?}");
}
