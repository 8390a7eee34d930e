//! `navcal import tetra3` on REAL cedar-solve output: the solutions cedar-solve 0.5.1 gave for
//! the two night-sky frames of adapters/images/tests/data/real/ (ESA / Gustav Pettersson,
//! CC BY-SA 3.0 IGO), made by tests/data/tetra3/real/make.py (see its README.md).
//!
//! Everything asserted is a property of tetra3's own numbers, not of navcal's pipeline: the
//! imported rows give tetra3's matched pixels and stars back, the imported attitude gives
//! tetra3's RA/Dec/Roll back, and a pinhole of tetra3's own FOV through the imported attitude
//! puts each matched pixel on its catalog star to within a few times tetra3's own RMSE.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use navcal_interop::sample::angle;
use navcal_models::frames::{star_vector, Attitude, Detector};
use serde_json::Value;

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);
const FRAMES: [&str; 2] = ["Alt40_Azi-135", "Alt60_Azi-135"];

/// The camera of the real frames (adapters/images/tests/data/real/camera.toml).
fn detector() -> Detector {
    Detector {
        width: 1024,
        height: 768,
        pixel_pitch_mm: 0.0069,
    }
}

fn solution_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/tetra3/real")
        .join(format!("{name}.json"))
}

fn num(sol: &Value, key: &str) -> f64 {
    sol[key]
        .as_f64()
        .unwrap_or_else(|| panic!("`{key}` is not a number"))
}

/// Angle in (−180°, 180°] between two angles in degrees.
fn wrap_deg(a: f64) -> f64 {
    let r = a.rem_euclid(360.0);
    if r > 180.0 {
        r - 360.0
    } else {
        r
    }
}

#[test]
fn real_cedar_solve_solutions_import_to_tetra3s_own_pixels_stars_and_pointing() {
    let det = detector();
    let (w, h) = (det.width as f64, det.height as f64);
    let mut fovs = Vec::new();
    for (k, name) in FRAMES.iter().enumerate() {
        let path = solution_path(name);
        let sol: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let rows = navcal_interop::tetra3::read_solutions(&path, k as u64, &det).unwrap();
        let cents = sol["matched_centroids"].as_array().unwrap();
        let stars = sol["matched_stars"].as_array().unwrap();
        let ids = sol["matched_catID"].as_array().unwrap();
        let matches = sol["Matches"].as_u64().unwrap() as usize;
        assert_eq!(rows.len(), matches, "{name}: one row per matched star");
        assert_eq!(rows.len(), cents.len());

        // (a) Every row is tetra3's matched pixel, (y, x) with the top-left pixel centre at
        // (0.5, 0.5) → navcal's s = x − 0.5, l = y − 0.5, and its matched star and HIP number.
        let mut worst_px: f64 = 0.0;
        for (i, row) in rows.iter().enumerate() {
            let y = cents[i][0].as_f64().unwrap();
            let x = cents[i][1].as_f64().unwrap();
            worst_px = worst_px.max((row.s - (x - 0.5)).abs().max((row.l - (y - 0.5)).abs()));
            assert_eq!(row.image, k as u64);
            assert_eq!(row.ra_deg, stars[i][0].as_f64().unwrap());
            assert_eq!(row.dec_deg, stars[i][1].as_f64().unwrap());
            assert_eq!(row.mag, stars[i][2].as_f64());
            assert_eq!(row.star_id, ids[i].as_u64(), "{name}: matched_catID[{i}]");
            assert!(row.star_id.is_some(), "{name}: HIP number of match {i}");
            assert_eq!(row.q, rows[0].q, "{name}: one attitude per image");
        }
        assert!(
            worst_px <= 1e-9,
            "{name}: rows against matched_centroids: {worst_px:e} px"
        );

        // (b) The imported attitude (inertial → navcal camera x, y, z = tetra3's j, k, i,
        // docs/interop.md) has tetra3's boresight, the image centre, at its RA/Dec, and
        // tetra3's roll: celestial north's angle from image up (towards y = 0), positive
        // counter-clockwise (towards decreasing x), as the image is displayed.
        let m = Attitude::new(rows[0].q).matrix();
        let cam_x: Vector3<f64> = m.row(0).transpose();
        let cam_y: Vector3<f64> = m.row(1).transpose();
        let bore: Vector3<f64> = m.row(2).transpose();
        let (ra, dec, roll) = (num(&sol, "RA"), num(&sol, "Dec"), num(&sol, "Roll"));
        let bore_err = angle(&bore, &star_vector(ra.to_radians(), dec.to_radians())) / ARCSEC;
        // North at the boresight, in pixels: the camera's x points to decreasing s (left),
        // its y to decreasing l (up), so a step north moves the image by (ds, dl) ∝ (−n·x, −n·y).
        let north = Vector3::z();
        let t = north - bore * north.dot(&bore);
        let (ds, dl) = (-t.dot(&cam_x), -t.dot(&cam_y));
        let roll_img = (-ds).atan2(-dl).to_degrees();
        let roll_err = wrap_deg(roll_img - roll).abs() * 3600.0;
        println!(
            "{name}: {} matches; boresight vs tetra3 RA/Dec {bore_err:.2e}″, roll {roll_img:.6}° vs \
             tetra3 {roll:.6}° ({roll_err:.2e}″), pixels within {worst_px:.1e} px",
            rows.len()
        );
        assert!(
            bore_err <= 1.0,
            "{name}: boresight {bore_err}″ from tetra3's RA/Dec"
        );
        assert!(
            roll_err <= 1.0,
            "{name}: roll {roll_err}″ from tetra3's Roll"
        );

        // (c) A pinhole of tetra3's horizontal FOV across the width, principal point at the
        // image centre (x = w/2, y = h/2: s = (w − 1)/2, l = (h − 1)/2), through the imported
        // attitude, puts each matched pixel on its catalog star. tetra3's RMSE also removes
        // its fitted radial distortion, which the pinhole ignores, hence the factor 3.
        let fov = num(&sol, "FOV");
        let rmse = num(&sol, "RMSE");
        let f_px = (w / 2.0) / (fov.to_radians() / 2.0).tan();
        let mut sum2 = 0.0;
        let mut worst: f64 = 0.0;
        for row in &rows {
            let (x, y) = (row.s + 0.5, row.l + 0.5);
            // tetra3's camera vector (i, j, k) = (1, (w/2 − x)/f, (h/2 − y)/f) is navcal's (z, x, y).
            let u = Vector3::new((w / 2.0 - x) / f_px, (h / 2.0 - y) / f_px, 1.0).normalize();
            let los = m.transpose() * u;
            let star = star_vector(row.ra_deg.to_radians(), row.dec_deg.to_radians());
            let a = angle(&los, &star) / ARCSEC;
            sum2 += a * a;
            worst = worst.max(a);
        }
        let rms = (sum2 / rows.len() as f64).sqrt();
        println!(
            "{name}: FOV {fov:.6}° (f = {f_px:.2} px = {:.3} mm), distortion {}, pinhole residual \
             RMS {rms:.3}″ max {worst:.3}″ vs tetra3 RMSE {rmse:.3}″ (ratio {:.2})",
            f_px * det.pixel_pitch_mm,
            sol["distortion"],
            rms / rmse
        );
        assert!(
            rms <= 3.0 * rmse,
            "{name}: pinhole RMS {rms}″ against 3 × tetra3's RMSE {rmse}″"
        );
        fovs.push(fov);
    }
    // (d) Both frames, one camera: tetra3's FOVs agree to 0.05 %.
    let rel = (fovs[0] - fovs[1]).abs() / (0.5 * (fovs[0] + fovs[1]));
    println!(
        "FOV {:.6}° vs {:.6}°: {:.4} % apart",
        fovs[0],
        fovs[1],
        rel * 100.0
    );
    assert!(rel <= 5e-4, "FOVs {fovs:?} differ by {:.4} %", rel * 100.0);
}
