//! `navcal identify` end to end through the binary (docs/spec.md §14.4): a simulation's stars
//! written as a stars file and an attitude file, the camera file's mounting 0.5° off,
//! identified against the same synthetic catalog; the observation file it writes is accepted
//! by `navcal calibrate`, which calibrates to the accuracy the simulation's own star list
//! gives.

use std::collections::HashMap;
use std::path::Path;

use navcal_io::camera_file::CameraFile;
use navcal_models::frames::exp_so3;
use navcal_models::Mounting;

mod common;
use common::{csv_rows, ok, s};

fn focal_plane_rms(calib: &Path, sim: &Path) -> f64 {
    let o = ok(&[
        "evaluate",
        "--calib",
        s(calib),
        "--truth",
        s(&sim.join("truth.json")),
        "--check",
        s(&sim.join("check.csv")),
        "--json",
    ]);
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    v["map"]["rms_arcsec"].as_f64().unwrap()
}

#[test]
fn identify_writes_observations_calibrate_accepts() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    // A 0.88° field (63 µm pixels) on a 400 000-star catalog: ~7 stars an image, quick to
    // build.
    let scenario = dir.join("scenario.toml");
    std::fs::write(
        &scenario,
        "seed = 5\nimages = 200\n[camera.detector]\nwidth = 512\nheight = 512\npixel_pitch_mm = 0.063\n\
         [catalog]\ncount = 400000\n[check]\nimages = 30\n",
    )
    .unwrap();
    let sim = dir.join("sim");
    ok(&["simulate", s(&scenario), "--out", s(&sim)]);

    // The stars and attitude files from the simulation's rows.
    let rows = csv_rows(&sim.join("obs.csv"));
    let mut stars =
        String::from("image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags\n");
    let mut att = String::from("image,file,q0,q1,q2,q3\n");
    let mut last = None;
    let mut images = 0;
    let mut truth_id = HashMap::new();
    for r in &rows {
        let image = &r["image"];
        let mag: f64 = r["mag"].parse().unwrap();
        let flux = 10f64.powf(-0.4 * (mag - 20.0));
        stars.push_str(&format!(
            "{image},img{image}.fits,{},{},0.3,0.3,{flux},{},2,100,9,\n",
            r["s"],
            r["l"],
            20.0 * 10f64.powf(-0.2 * (mag - 12.0))
        ));
        if last.as_ref() != Some(image) {
            att.push_str(&format!(
                "{image},img{image}.fits,{},{},{},{}\n",
                r["q0"], r["q1"], r["q2"], r["q3"]
            ));
            last = Some(image.clone());
            images += 1;
        }
        truth_id.insert(
            (image.clone(), r["s"].clone(), r["l"].clone()),
            r["star_id"].clone(),
        );
    }
    std::fs::write(dir.join("STARS.csv"), stars).unwrap();
    std::fs::write(dir.join("attitude.csv"), att).unwrap();

    // The ground camera with its mounting 0.5° off.
    let mut cam = CameraFile::read(sim.join("camera.toml")).unwrap();
    let axis = nalgebra::Vector3::new(0.3, 1.0, -0.4).normalize();
    cam.mounting =
        Mounting::from_matrix(&(exp_so3(&(axis * 0.5f64.to_radians())) * cam.mounting.matrix()))
            .unwrap();
    let cam_off = dir.join("camera_off.toml");
    cam.write(&cam_off).unwrap();

    let obs = dir.join("identified.csv");
    let o = ok(&[
        "identify",
        "--camera",
        s(&cam_off),
        "--stars",
        s(&dir.join("STARS.csv")),
        "--attitude",
        s(&dir.join("attitude.csv")),
        "--catalog",
        "synthetic:2016:400000:12",
        "--out",
        s(&obs),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("common correction"), "{err}");

    // Every written row names the star that made it.
    let got = csv_rows(&obs);
    let mut wrong = 0;
    for r in &got {
        let key = (r["image"].clone(), r["s"].clone(), r["l"].clone());
        if truth_id.get(&key) != Some(&r["star_id"]) {
            wrong += 1;
        }
        assert_eq!(r["sigma_s"], "0.3");
    }
    let report = csv_rows(&dir.join("identified.identify.csv"));
    assert_eq!(report.len(), images);
    eprintln!(
        "identified {} of {} rows, {wrong} wrong; {err}",
        got.len(),
        rows.len()
    );
    assert!(
        got.len() as f64 >= 0.995 * rows.len() as f64,
        "{} of {}",
        got.len(),
        rows.len()
    );
    assert_eq!(wrong, 0);

    // calibrate accepts it and gets what the simulation's own star list gives.
    let c_id = dir.join("calib_identified.json");
    let c_sim = dir.join("calib_sim.json");
    ok(&[
        "calibrate",
        "--camera",
        s(&cam_off),
        "--obs",
        s(&obs),
        "--out",
        s(&c_id),
    ]);
    ok(&[
        "calibrate",
        "--camera",
        s(&cam_off),
        "--obs",
        s(&sim.join("obs.csv")),
        "--out",
        s(&c_sim),
    ]);
    let (rms_id, rms_sim) = (focal_plane_rms(&c_id, &sim), focal_plane_rms(&c_sim, &sim));
    eprintln!(
        "focal-plane RMS: from identify {rms_id:.4}\", from the simulation's list {rms_sim:.4}\""
    );
    assert!(rms_id <= 1.05 * rms_sim + 0.01, "{rms_id} vs {rms_sim}");
}
