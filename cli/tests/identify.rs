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

/// `identify --attitude` pairs attitude rows with images by the `file` column (issue 21): a
/// stars file numbering its images in another order than the attitude file still gets each
/// image its own attitude (no wrong identification), and a row naming no image is an error
/// naming both files.
#[test]
fn attitude_rows_pair_with_images_by_file_name() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let scenario = dir.join("scenario.toml");
    std::fs::write(
        &scenario,
        "seed = 8\nimages = 40\n[camera.detector]\nwidth = 512\nheight = 512\npixel_pitch_mm = 0.063\n\
         [catalog]\ncount = 400000\n[check]\nimages = 5\n",
    )
    .unwrap();
    let sim = dir.join("sim");
    ok(&["simulate", s(&scenario), "--out", s(&sim)]);
    let rows = csv_rows(&sim.join("obs.csv"));
    let ids: Vec<u64> = {
        let mut v: Vec<u64> = rows.iter().map(|r| r["image"].parse().unwrap()).collect();
        v.dedup();
        v
    };
    // The stars file numbers the images backwards; the names stay each image's own.
    let renumber: HashMap<u64, usize> = ids
        .iter()
        .enumerate()
        .map(|(k, &i)| (i, ids.len() - 1 - k))
        .collect();
    let mut stars =
        String::from("image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags\n");
    let mut att = String::from("image,file,q0,q1,q2,q3\n");
    let mut truth_id = HashMap::new();
    let mut last = None;
    for r in &rows {
        let image: u64 = r["image"].parse().unwrap();
        let mag: f64 = r["mag"].parse().unwrap();
        stars.push_str(&format!(
            "{},img{image}.fits,{},{},0.3,0.3,{},50,2,100,9,\n",
            renumber[&image],
            r["s"],
            r["l"],
            10f64.powf(-0.4 * (mag - 20.0))
        ));
        if last != Some(image) {
            att.push_str(&format!(
                "{image},img{image}.fits,{},{},{},{}\n",
                r["q0"], r["q1"], r["q2"], r["q3"]
            ));
            last = Some(image);
        }
        truth_id.insert(
            (image.to_string(), r["s"].clone(), r["l"].clone()),
            r["star_id"].clone(),
        );
    }
    let (stars_path, att_path) = (dir.join("STARS.csv"), dir.join("attitude.csv"));
    std::fs::write(&stars_path, &stars).unwrap();
    std::fs::write(&att_path, &att).unwrap();
    let obs = dir.join("identified.csv");
    let args = |att: &Path| -> Vec<String> {
        [
            "identify",
            "--camera",
            s(&sim.join("camera.toml")),
            "--stars",
            s(&stars_path),
            "--attitude",
            s(att),
            "--catalog",
            "synthetic:2016:400000:12",
            "--out",
            s(&obs),
        ]
        .map(String::from)
        .to_vec()
    };
    let a = args(&att_path);
    ok(&a.iter().map(String::as_str).collect::<Vec<_>>());
    let got = csv_rows(&obs);
    let wrong = got
        .iter()
        .filter(|r| {
            truth_id.get(&(r["image"].clone(), r["s"].clone(), r["l"].clone()))
                != Some(&r["star_id"])
        })
        .count();
    assert_eq!(wrong, 0, "{wrong} of {} identifications wrong", got.len());
    assert!(
        got.len() as f64 >= 0.99 * rows.len() as f64,
        "{} of {}",
        got.len(),
        rows.len()
    );

    // A row naming an image the stars file does not have.
    let renamed = att.replacen(&format!("img{}.fits", ids[3]), "elsewhere.fits", 1);
    let bad = dir.join("attitude_renamed.csv");
    std::fs::write(&bad, renamed).unwrap();
    std::fs::remove_file(&obs).unwrap();
    let a = args(&bad);
    let err = common::fails_with(
        &a.iter().map(String::as_str).collect::<Vec<_>>(),
        &[
            &format!("img{}.fits", ids[3]),
            "attitude_renamed.csv",
            "STARS.csv",
        ],
    );
    assert!(!obs.exists(), "an error left {}: {err}", obs.display());
}
