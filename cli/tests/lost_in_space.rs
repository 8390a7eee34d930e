//! `navcal identify` with no attitude (docs/spec.md §14.5) end to end through the binary:
//! star fields projected from the synthetic catalog (seeded) through a pinhole camera whose
//! file states a focal length 7 % long, with 0.5 px noise, hot pixels, a planet and missing
//! stars, written as a stars file; identified with no attitude against a database built by
//! `navcal lis-db build`. Checked: every image solved, the attitude column within arcseconds
//! of the truth, the field of view from the range, the star ids; and a corrupt database is an
//! error naming the file.

use std::collections::HashMap;

use nalgebra::{Matrix3, Rotation3, Vector3};
use navcal_catalogs::{Catalog, SyntheticCatalog};
use navcal_io::camera_file::CameraFile;
use navcal_models::frames::Attitude;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, UnitSphere};

mod common;
use common::{csv_rows, ok, run, s};

const CATALOG: &str = "synthetic:2016:112000:9";
const TRUE_FOCAL_MM: f64 = 33.6;
const STATED_FOCAL_MM: f64 = 36.0;
const PITCH_MM: f64 = 0.0069;

fn camera_toml(focal_mm: f64) -> String {
    format!(
        "[detector]\nwidth = 1024\nheight = 768\npixel_pitch_mm = {PITCH_MM}\n\
         [external]\npitch_deg = 0.0\nroll_deg = 0.0\nyaw_deg = 0.0\n\
         [internal]\nmodel = \"pinhole\"\nfocal_mm = {focal_mm}\nx0_px = 0.0\ny0_px = 0.0\n"
    )
}

#[test]
fn identifies_projected_fields_with_no_attitude_and_a_wrong_focal_length() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    let truth_cam = dir.join("truth.toml");
    std::fs::write(&truth_cam, camera_toml(TRUE_FOCAL_MM)).unwrap();
    let stated_cam = dir.join("camera.toml");
    std::fs::write(&stated_cam, camera_toml(STATED_FOCAL_MM)).unwrap();
    let cam = CameraFile::read(&truth_cam).unwrap();
    let model = cam.internal.as_ref();

    let catalog = SyntheticCatalog::new(2016, 112_000, 9.0).unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let noise = Normal::new(0.0, 0.5).unwrap();
    let mut stars =
        String::from("image,file,s,l,sigma_s,sigma_l,flux,snr,fwhm_px,peak,npix,flags\n");
    let mut truth: Vec<Matrix3<f64>> = Vec::new();
    let mut truth_ids: HashMap<(usize, String), u64> = HashMap::new();
    let images = 12;
    for image in 0..images {
        let axis: [f64; 3] = UnitSphere.sample(&mut rng);
        let a = Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::from(axis)),
            rng.gen_range(0.0..std::f64::consts::PI),
        )
        .into_inner();
        truth.push(a);
        let bore = a.transpose() * Vector3::z();
        let mut row = |sx: f64, lx: f64, mag: f64| {
            let flux = 10f64.powf(-0.4 * (mag - 20.0));
            stars.push_str(&format!(
                "{image},img{image}.tiff,{sx:.3},{lx:.3},0.5,0.5,{flux:.3},{:.1},2,100,9,\n",
                flux.sqrt()
            ));
            format!("{sx:.3}")
        };
        for st in catalog.cone(&bore, 8f64.to_radians(), 8.0, 2016.0) {
            if rng.gen::<f64>() < 0.1 {
                continue;
            }
            let Ok(p) = model.project(&(a * st.direction)) else {
                continue;
            };
            let (sx, lx) = (p.x + noise.sample(&mut rng), p.y + noise.sample(&mut rng));
            if !(0.0..1023.0).contains(&sx) || !(0.0..767.0).contains(&lx) {
                continue;
            }
            let m = st.mag + 0.2 * noise.sample(&mut rng);
            let key = row(sx, lx, m);
            truth_ids.insert((image, key), st.id);
        }
        // Three hot pixels and a planet.
        for k in 0..4 {
            let mag = if k == 0 {
                -2.0
            } else {
                rng.gen_range(2.0..8.0)
            };
            row(rng.gen_range(0.0..1023.0), rng.gen_range(0.0..767.0), mag);
        }
    }
    let stars_csv = dir.join("stars.csv");
    std::fs::write(&stars_csv, stars).unwrap();

    let db = dir.join("db.lis");
    ok(&[
        "lis-db",
        "build",
        "--catalog",
        CATALOG,
        "--fov-deg",
        "8..16",
        "--mag-limit",
        "7",
        "--out",
        s(&db),
    ]);
    let info = ok(&["lis-db", "info", s(&db)]);
    let info = String::from_utf8_lossy(&info.stdout);
    assert!(
        info.contains("format version: 1") && info.contains("fov_deg: 8..16"),
        "{info}"
    );
    // The star count is said once for the catalog read and once for the stars kept, each
    // with what it counts (a newcomer read two different "stars" numbers).
    assert_eq!(info.matches("stars read)").count(), 1, "{info}");
    assert!(
        info.contains("stars kept: ") && info.contains("(mag ≤ 7)"),
        "{info}"
    );

    let obs = dir.join("obs.csv");
    let o = ok(&[
        "identify",
        "--camera",
        s(&stated_cam),
        "--stars",
        s(&stars_csv),
        "--catalog",
        CATALOG,
        "--mag-limit",
        "8",
        "--lis-db",
        s(&db),
        "--out",
        s(&obs),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("solved 12 of 12"), "{err}");

    // The true horizontal field: 2 atan(512 px · pitch / f).
    let true_fov = 2.0 * (512.0 * PITCH_MM / TRUE_FOCAL_MM).atan().to_degrees();
    let report = csv_rows(&dir.join("obs.identify.csv"));
    assert_eq!(report.len(), images);
    for r in &report {
        assert_eq!(r["lis_status"], "solved", "{r:?}");
        let fov: f64 = r["fov_deg"].parse().unwrap();
        assert!((fov - true_fov).abs() < 0.01, "fov {fov} vs {true_fov}");
        let p: f64 = r["false_match_probability"].parse().unwrap();
        assert!(p <= 1e-9, "{p}");
        assert_eq!(r["status"], "identified");
    }
    // The attitude column holds the solved attitude; the star ids are the truth's.
    let rows = csv_rows(&obs);
    assert!(rows.len() > 12 * 20, "{} rows", rows.len());
    let mut worst_arcsec: f64 = 0.0;
    let mut wrong_ids = 0;
    for r in &rows {
        let image: usize = r["image"].parse().unwrap();
        let q: [f64; 4] = ["q0", "q1", "q2", "q3"].map(|k| r[k].parse().unwrap());
        let a = Attitude::new(q).matrix();
        let angle = Rotation3::from_matrix_unchecked(a * truth[image].transpose()).angle();
        worst_arcsec = worst_arcsec.max(angle.to_degrees() * 3600.0);
        let id: u64 = r["star_id"].parse().unwrap();
        let sx: f64 = r["s"].parse().unwrap();
        if truth_ids.get(&(image, format!("{sx:.3}"))) != Some(&id) {
            wrong_ids += 1;
        }
    }
    eprintln!(
        "worst attitude error {worst_arcsec:.1} arcsec, {wrong_ids} wrong ids of {}",
        rows.len()
    );
    assert_eq!(wrong_ids, 0);
    // A 12° field, ~30 stars at 0.5 px (≈ 4"): the roll dominates, tens of arcseconds.
    assert!(worst_arcsec < 60.0, "{worst_arcsec}");

    // A false-match threshold that is no probability would accept chance matches.
    let o = run(&[
        "identify",
        "--camera",
        s(&stated_cam),
        "--stars",
        s(&stars_csv),
        "--catalog",
        CATALOG,
        "--lis-db",
        s(&db),
        "--false-match-threshold",
        "2",
        "--out",
        s(&dir.join("never.csv")),
    ]);
    assert_eq!(o.status.code(), Some(1));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--false-match-threshold 2: must be a probability in (0, 1)"),
        "{err}"
    );
    assert!(!dir.join("never.csv").exists());

    // A corrupt database: a clear error naming the file, non-zero exit.
    let mut bytes = std::fs::read(&db).unwrap();
    let mid = bytes.len() / 3;
    bytes[mid] ^= 1;
    let bad = dir.join("corrupt.lis");
    std::fs::write(&bad, bytes).unwrap();
    let o = run(&[
        "identify",
        "--camera",
        s(&stated_cam),
        "--stars",
        s(&stars_csv),
        "--catalog",
        CATALOG,
        "--lis-db",
        s(&bad),
        "--out",
        s(&dir.join("never.csv")),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("corrupt.lis") && err.contains("checksum"),
        "{err}"
    );
    // No database and no range: says what is needed.
    let o = run(&[
        "identify",
        "--camera",
        s(&stated_cam),
        "--stars",
        s(&stars_csv),
        "--catalog",
        CATALOG,
        "--out",
        s(&dir.join("never.csv")),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("--lis-db") && err.contains("--fov-deg"),
        "{err}"
    );
}
