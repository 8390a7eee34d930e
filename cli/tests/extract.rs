//! `navcal extract` through the real binary (docs/spec.md §14.3): a PNG with known stars
//! gives their rows in STARS.csv and exit 0; a bad file is exit 1 naming it; in a directory
//! a bad image is reported and skipped while the others are extracted.

mod common;
use common::{run, stderr};

use std::path::Path;

use navcal_images::extract::read_stars;

const W: usize = 96;
const H: usize = 80;
/// Stars (s, l, flux in ADU): σ = 1.2 px, sky 1000 ADU, noise σ 8 ADU.
const STARS: [(f64, f64, f64); 3] = [
    (20.3, 15.7, 30_000.0),
    (70.62, 40.1, 12_000.0),
    (40.0, 62.45, 6_000.0),
];

fn camera(dir: &Path) -> String {
    let p = dir.join("camera.toml");
    std::fs::write(
        &p,
        format!(
            "[detector]\nwidth = {W}\nheight = {H}\npixel_pitch_mm = 0.0055\n\n[external]\npitch_deg = 0.0\nroll_deg = 0.0\nyaw_deg = 0.0\n\n[internal]\nmodel = \"pinhole\"\nfocal_mm = 50.0\nx0_px = 0.0\ny0_px = 0.0\n"
        ),
    )
    .unwrap();
    p.to_str().unwrap().to_string()
}

/// A 16-bit PNG of the three stars with seeded Gaussian noise.
fn star_image(path: &Path, seed: u64) {
    common::star_png(path, W, H, &STARS, seed);
}

#[test]
fn a_png_with_known_stars_gives_their_rows() {
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path());
    let img = dir.path().join("a.png");
    star_image(&img, 1);
    let out = dir.path().join("stars.csv");
    let o = run(&[
        "extract",
        "--camera",
        &cam,
        "--out",
        out.to_str().unwrap(),
        "--psf-sigma-px",
        "1.2",
        img.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    // No --gain: the σ columns lack the stars' photon noise, and the summary says so.
    assert!(
        stderr(&o).contains("no --gain: sigma_s, sigma_l exclude the stars' photon noise"),
        "{}",
        stderr(&o)
    );
    let with_gain = run(&[
        "extract",
        "--camera",
        &cam,
        "--out",
        dir.path().join("g.csv").to_str().unwrap(),
        "--gain",
        "1",
        img.to_str().unwrap(),
    ]);
    assert!(with_gain.status.success(), "{}", stderr(&with_gain));
    assert!(
        !stderr(&with_gain).contains("no --gain"),
        "{}",
        stderr(&with_gain)
    );
    let rows = read_stars(&out).unwrap();
    assert_eq!(rows.len(), 3, "{rows:?}");
    // Brightest first, each within 0.05 px (the fit's σ here is ~0.005-0.02 px).
    for (r, (s0, l0, f)) in rows.iter().zip(STARS) {
        assert_eq!(r.image, 0);
        assert!(r.file.ends_with("a.png"));
        let d = (r.star.s - s0).hypot(r.star.l - l0);
        assert!(d < 0.05, "{r:?} vs ({s0}, {l0})");
        assert!(
            (r.star.flux / f - 1.0).abs() < 0.03,
            "flux {} vs {f}",
            r.star.flux
        );
        assert!(
            (r.star.fwhm_px / (2.3548 * 1.2) - 1.0).abs() < 0.05,
            "{r:?}"
        );
        assert!(r.star.sigma_s > 0.0 && r.star.sigma_s < 0.05);
        assert!(r.star.flags.is_empty(), "{r:?}");
    }
}

#[test]
fn a_bad_file_is_exit_1_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path());
    let bad = dir.path().join("broken.fits");
    std::fs::write(&bad, b"SIMPLE  =                    T").unwrap();
    let out = dir.path().join("stars.csv");
    let o = run(&[
        "extract",
        "--camera",
        &cam,
        "--out",
        out.to_str().unwrap(),
        bad.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("broken.fits") && err.contains("truncated"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "no stars file from a run that read nothing");
}

#[test]
fn a_bad_image_in_a_directory_is_reported_and_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let cam = camera(dir.path());
    let images = dir.path().join("images");
    std::fs::create_dir(&images).unwrap();
    star_image(&images.join("img_000.png"), 1);
    std::fs::write(images.join("img_001.png"), b"\x89PNG\r\n\x1a\n").unwrap();
    star_image(&images.join("img_002.png"), 2);
    std::fs::write(images.join("notes.txt"), b"not an image").unwrap();
    let out = dir.path().join("stars.csv");
    let o = run(&[
        "extract",
        "--camera",
        &cam,
        "--out",
        out.to_str().unwrap(),
        images.to_str().unwrap(),
    ]);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(
        err.contains("skipped image 1") && err.contains("img_001.png"),
        "{err}"
    );
    let rows = read_stars(&out).unwrap();
    let images: Vec<u64> = rows.iter().map(|r| r.image).collect();
    assert_eq!(images, vec![0, 0, 0, 2, 2, 2], "{rows:?}");
}
