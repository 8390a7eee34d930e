//! The two real night-sky images of `adapters/images/tests/data/real/` (esa/tetra3 test data)
//! solved lost in space (docs/spec.md §14.5): no attitude, a camera file whose focal length is
//! 32 mm instead of the lens's ~35.3 mm, and a Hipparcos database built by `navcal lis-db
//! build` for fields of 8–16°. The field of view must come out at the lens's 11.4°, and each
//! image's attitude within 0.02° of the one the prior-based identification finds (the
//! telemetry attitude corrected per image, docs/spec.md §14.4, with the nominal 35 mm camera
//! and the flags of cli/tests/real_images.rs).
//!
//! Hipparcos comes from `eval "$(bash scripts/fetch-test-catalogs.sh)"` (`NAVCAL_HIP2_FILE`);
//! `#[ignore]`d like the other real-catalog tests, run by scripts/test.sh's `--ignored` pass.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Rotation3, Vector3};
use navcal_models::frames::Attitude;

mod common;
use common::{csv_rows, num, ok, s};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../adapters/images/tests/data/real"
);
const IMAGES: [&str; 2] = ["Alt40_Azi-135.tiff", "Alt60_Azi-135.tiff"];

fn hip2_file() -> PathBuf {
    match std::env::var_os("NAVCAL_HIP2_FILE") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => panic!(
            "NAVCAL_HIP2_FILE is not set: run eval \"$(bash scripts/fetch-test-catalogs.sh)\" \
             first (bash scripts/test.sh does)"
        ),
    }
}

#[test]
#[ignore = "needs the real catalogs (NAVCAL_HIP2_FILE): bash scripts/test.sh runs it"]
fn real_images_solved_lost_in_space() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let data = Path::new(DATA);
    let hip = hip2_file();
    let stars = dir.join("stars.csv");
    let mut args = vec![
        "extract".to_string(),
        "--camera".into(),
        s(&data.join("camera.toml")).into(),
        "--out".into(),
        s(&stars).into(),
        "--psf-sigma-px".into(),
        "0.7".into(),
        "--saturation".into(),
        "65535".into(),
    ];
    args.extend(IMAGES.iter().map(|n| s(&data.join(n)).to_string()));
    ok(&args.iter().map(String::as_str).collect::<Vec<_>>());

    // The prior-based identification (the reference).
    let prior = dir.join("prior.csv");
    ok(&[
        "identify",
        "--camera",
        s(&data.join("camera.toml")),
        "--stars",
        s(&stars),
        "--attitude",
        s(&data.join("attitude.csv")),
        "--catalog",
        s(&hip),
        "--mag-limit",
        "8",
        "--prior",
        "per-image",
        "--tolerance-px",
        "6",
        "--out",
        s(&prior),
    ]);

    // Lost in space with a wrong focal length.
    let text = std::fs::read_to_string(data.join("camera.toml")).unwrap();
    let wrong = dir.join("camera-32mm.toml");
    std::fs::write(&wrong, text.replace("focal_mm = 35.0", "focal_mm = 32.0")).unwrap();
    let db = dir.join("hip.lis");
    ok(&[
        "lis-db",
        "build",
        "--catalog",
        s(&hip),
        "--fov-deg",
        "8..16",
        "--mag-limit",
        "7",
        "--out",
        s(&db),
    ]);
    let lis = dir.join("lis.csv");
    let o = ok(&[
        "identify",
        "--camera",
        s(&wrong),
        "--stars",
        s(&stars),
        "--catalog",
        s(&hip),
        "--mag-limit",
        "8",
        "--tolerance-px",
        "6",
        "--lis-db",
        s(&db),
        "--out",
        s(&lis),
    ]);
    eprintln!("{}", String::from_utf8_lossy(&o.stderr));

    let telemetry: HashMap<String, [f64; 4]> = csv_rows(&data.join("attitude.csv"))
        .iter()
        .map(|r| {
            (
                r["image"].clone(),
                ["q0", "q1", "q2", "q3"].map(|k| num(r, k)),
            )
        })
        .collect();
    let prior_report: HashMap<String, HashMap<String, String>> = csv_rows(&identify_report(&prior))
        .into_iter()
        .map(|r| (r["image"].clone(), r))
        .collect();
    let report = csv_rows(&identify_report(&lis));
    assert_eq!(report.len(), 2);
    const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);
    for r in &report {
        assert_eq!(r["lis_status"], "solved", "{r:?}");
        assert_eq!(r["status"], "identified", "{r:?}");
        let fov = num(r, "fov_deg");
        let p = num(r, "false_match_probability");
        // The prior's correction ε (ADCS = camera axes here): A = exp([ε]×) A_telemetry.
        let pr = &prior_report[&r["image"]];
        let e = Vector3::new(
            num(pr, "correction_x_arcsec"),
            num(pr, "correction_y_arcsec"),
            num(pr, "correction_z_arcsec"),
        ) * ARCSEC;
        let a_prior =
            Rotation3::new(e).into_inner() * Attitude::new(telemetry[&r["image"]]).matrix();
        let a_lis = Attitude::new(["q0", "q1", "q2", "q3"].map(|k| num(r, k))).matrix();
        let diff = Rotation3::from_matrix_unchecked(a_lis * a_prior.transpose()).angle();
        println!(
            "image {}: fov {fov:.4} deg, false-match probability {p:.1e}, {} matched, solve {} ms, \
             attitude {:.2}\" from the prior-based one",
            r["image"],
            r["matched"],
            r["solve_ms"],
            diff.to_degrees() * 3600.0
        );
        assert!((fov - 11.4).abs() < 0.05, "fov {fov}");
        assert!(p <= 1e-9, "{p}");
        assert!(diff.to_degrees() < 0.02, "{} deg", diff.to_degrees());
        assert!(num(r, "matched") >= 40.0, "{r:?}");
    }
}

/// The identification report `identify` writes beside `obs` by default: its stem and
/// `.identify.csv`.
fn identify_report(obs: &Path) -> std::path::PathBuf {
    let stem = obs.file_stem().unwrap().to_string_lossy();
    obs.with_file_name(format!("{stem}.identify.csv"))
}
