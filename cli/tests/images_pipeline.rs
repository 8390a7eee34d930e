//! The images pipeline through the binary (docs/spec.md §14.6): `navcal run` with an
//! `[images]` section (render → extract → identify → calibrate → evaluate, every intermediate
//! file in the output directory), and `navcal calibrate --images … --attitude … --catalog …`,
//! whose intermediate files must be exactly what `navcal extract` and `navcal identify` write
//! (one driver for both).

use std::path::Path;
use std::process::{Command, Output};

fn ok(args: &[&str], dir: &Path) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args(args)
        .current_dir(dir)
        .output()
        .expect("navcal runs");
    assert!(
        o.status.success(),
        "navcal {args:?} failed: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

const RUN: &str = r#"
name = "images"
curve = false
[scenario]
seed = 11
images = 20
[images]
format = "png"
[images.extract]
gain = 2.0
[calibration]
model = { kind = "polynomial", degree = 3 }
centroid_sigma_px = 0.3
centroid_sigma_from_file = true
attitude_sigma_arcsec = 3.0
[calibration.solver]
kind = "gauss_newton"
max_iterations = 50
step_tolerance = 1e-9
"#;

#[test]
fn run_with_images_writes_every_step_and_calibrates() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("run.toml"), RUN).unwrap();
    let o = ok(&["run", "run.toml", "--out", "out", "--quiet"], dir.path());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("out/stars.csv") && err.contains("out/obs.csv"),
        "{err}"
    );
    let out = dir.path().join("out");
    for f in [
        "images/image_00000.png",
        "images/image_00019.png",
        "images/attitude.csv",
        "images/camera.toml",
        "stars.csv",
        "obs.csv",
        "identify.csv",
        "front_half.json",
        "results.json",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let s = json(&out.join("front_half.json"));
    let (det, idd) = (
        s["detections"].as_u64().unwrap(),
        s["identified"].as_u64().unwrap(),
    );
    eprintln!("front half: {det} detections, {idd} identified, {s}");
    assert_eq!(s["images"], 20);
    assert_eq!(s["images_skipped"], 0);
    // Every rendered star above the threshold is a catalog star: nearly all are identified.
    assert!(
        det >= 60 && idd as f64 >= 0.95 * det as f64,
        "{det} / {idd}"
    );
    let r = json(&out.join("results.json"));
    let rms = r["map"]["rms_arcsec"].as_f64().unwrap();
    let m = r["mounting_deg"].as_array().unwrap();
    let t = r["true_mounting_deg"].as_array().unwrap();
    let worst = (0..3)
        .map(|k| (m[k].as_f64().unwrap() - t[k].as_f64().unwrap()).abs() * 3600.0)
        .fold(0.0, f64::max);
    eprintln!("focal-plane RMS {rms:.3}\", mounting within {worst:.2}\"");
    // 20 images of ~5 stars, centroids of ~0.1 px: the map is well below the 2″ pixel.
    assert!(rms < 2.0, "focal-plane RMS {rms}\"");
    assert!(worst < 60.0, "mounting {worst}\" off");
}

#[test]
fn calibrate_from_images_writes_what_extract_and_identify_write() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let config =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../adapters/images/configs/render-small.toml");
    ok(&["render", config.to_str().unwrap(), "--out", "r"], d);
    ok(
        &[
            "calibrate",
            "--camera",
            "r/camera.toml",
            "--images",
            "r/",
            "--attitude",
            "r/attitude.csv",
            "--catalog",
            "synthetic",
            "--out",
            "calib.json",
            "--model",
            "pinhole",
            "--scheme",
            "external-only",
            "--quiet",
        ],
        d,
    );
    ok(
        &[
            "extract",
            "--camera",
            "r/camera.toml",
            "--out",
            "stars.csv",
            "r/",
        ],
        d,
    );
    ok(
        &[
            "identify",
            "--camera",
            "r/camera.toml",
            "--stars",
            "stars.csv",
            "--attitude",
            "r/attitude.csv",
            "--catalog",
            "synthetic",
            "--out",
            "obs.csv",
            "--report",
            "report.csv",
        ],
        d,
    );
    let read = |f: &str| std::fs::read_to_string(d.join(f)).unwrap();
    assert_eq!(read("calib.stars.csv"), read("stars.csv"));
    assert_eq!(read("calib.obs.csv"), read("obs.csv"));
    assert_eq!(read("calib.identify.csv"), read("report.csv"));
    // And the calibration is the one from that observation file.
    ok(
        &[
            "calibrate",
            "--camera",
            "r/camera.toml",
            "--obs",
            "obs.csv",
            "--out",
            "calib2.json",
            "--model",
            "pinhole",
            "--scheme",
            "external-only",
        ],
        d,
    );
    let (a, b) = (json(&d.join("calib.json")), json(&d.join("calib2.json")));
    for k in ["pitch_deg", "roll_deg", "yaw_deg"] {
        let (x, y) = (
            a["external"][k].as_f64().unwrap(),
            b["external"][k].as_f64().unwrap(),
        );
        assert!((x - y).abs() < 1e-12, "{k}: {x} vs {y}");
    }
}

#[test]
fn calibrate_images_needs_attitude_and_catalog() {
    let dir = tempfile::tempdir().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_navcal"))
        .args([
            "calibrate",
            "--camera",
            "c.toml",
            "--images",
            "imgs/",
            "--out",
            "calib.json",
        ])
        .current_dir(dir.path())
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--attitude") && err.contains("--catalog"),
        "{err}"
    );
}
