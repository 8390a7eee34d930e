//! Round trips and refusals of the exchange formats: navcal → SPICE → navcal and navcal →
//! WCS → navcal preserve every pixel's line of sight (stated tolerances below), the OpenCV
//! fit meets 0.05 px where the model allows and states the residual where it does not, the
//! astrometry.net and tetra3 readers agree with independent copies of what they read, and
//! bad input names the keyword it lacks.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use navcal_interop::error::InteropError;
use navcal_interop::import::{import, ImportRequest, Source};
use navcal_interop::sample::{angle, check_grid};
use navcal_interop::spice::{self, SpiceNames};
use navcal_interop::wcs::{fit as sip, TanSip};
use navcal_interop::{imported, opencv, wcs};
use navcal_io::calib_file::Calibration;
use navcal_models::camera::{fit_polynomial, PointingPolynomial, StrictCamera};
use navcal_models::frames::{Attitude, Detector, Mounting};
use navcal_models::CameraModel;

/// The paper's true camera and mounting (docs/spec.md §7).
fn paper() -> Calibration {
    imported::calibration(
        &Mounting::from_degrees(30.004, 20.005, 14.997),
        Box::new(StrictCamera::paper_truth()),
        "paper truth",
    )
}

/// The wide-field camera of docs/experiments/wide-field.toml (27° × 20°).
fn wide_camera() -> StrictCamera {
    StrictCamera {
        detector: Detector {
            width: 1280,
            height: 960,
            pixel_pitch_mm: 0.00465,
        },
        focal_mm: 12.4,
        x0_px: 6.5,
        y0_px: -4.0,
        phi_deg: 0.01,
        omega_deg: -0.008,
        kappa_deg: 0.05,
        scale: 1.0,
        k1: -1.5e-8,
        p1: 2e-7,
        p2: -1e-7,
    }
}

fn wide() -> Calibration {
    imported::calibration(
        &Mounting::from_degrees(10.0, -5.0, 30.0),
        Box::new(wide_camera()),
        "wide-field truth",
    )
}

fn poly_of(c: &Calibration, degree: u32) -> Calibration {
    let p = fit_polynomial(c.internal.as_ref(), degree, 8).unwrap();
    imported::calibration(&c.mounting(), Box::new(p), "polynomial")
}

/// Largest angle (px of the model's focal length) between two calibrations' ADCS lines of
/// sight over the check grid.
fn max_los_px(a: &Calibration, b: &Calibration) -> f64 {
    let f = a.internal.focal_px();
    check_grid(a.internal.detector())
        .iter()
        .map(|&(s, l)| angle(&a.line_of_sight_adcs(s, l), &b.line_of_sight_adcs(s, l)) * f)
        .fold(0.0, f64::max)
}

fn attitude() -> Attitude {
    Attitude::new([0.7, 0.2, -0.3, 0.5])
}

#[test]
fn spice_round_trip_gives_the_model_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    for c in [paper(), wide(), poly_of(&paper(), 3), poly_of(&wide(), 5)] {
        let names = SpiceNames::default();
        let k = spice::kernels(&c, &names, "test").unwrap();
        let files = spice::write(dir.path(), &k, &names).unwrap();
        let back = spice::read(&files, None, None).unwrap();
        assert_eq!(back.internal.kind(), c.internal.kind());
        assert_eq!(
            back.internal.values(),
            c.internal.values(),
            "every parameter bit for bit"
        );
        assert_eq!(back.spacecraft_frame, "NAVCAL_SPACECRAFT");
        let m = (back.mounting.matrix() - c.mounting().matrix()).abs().max();
        assert!(m < 1e-15, "mounting matrix through the FK: {m:e}");
        let back = imported::calibration(&back.mounting, back.internal, "back");
        let px = max_los_px(&c, &back);
        assert!(px < 1e-9, "LOS after navcal → SPICE → navcal: {px:e} px");
    }
}

#[test]
fn spice_angles_spec_reads_as_spice_defines_it() {
    // The FK's comment gives the mounting as ANGLES (−yaw, roll, −pitch) about (3, 1, 2); a
    // kernel written that way must read back to the same mounting as the MATRIX form.
    let c = paper();
    let names = SpiceNames::default();
    let k = spice::kernels(&c, &names, "test").unwrap();
    let [p, r, y] = c.mounting().degrees();
    let start = k.fk.find("TKFRAME_-999100_SPEC").unwrap();
    let fk = format!(
        "{}TKFRAME_-999100_SPEC = 'ANGLES'\nTKFRAME_-999100_ANGLES = ( {} {} {} )\nTKFRAME_-999100_AXES = ( 3 1 2 )\nTKFRAME_-999100_UNITS = 'DEGREES'\n\\begintext\n",
        &k.fk[..start], -y, r, -p
    );
    let dir = tempfile::tempdir().unwrap();
    let (f, i) = (dir.path().join("a.tf"), dir.path().join("a.ti"));
    std::fs::write(&f, fk).unwrap();
    std::fs::write(&i, &k.ik).unwrap();
    let back = spice::read(&[f, i], None, None).unwrap();
    let d = (back.mounting.matrix() - c.mounting().matrix()).abs().max();
    assert!(d < 1e-12, "ANGLES form: {d:e}");
}

#[test]
fn a_kernel_without_the_needed_keywords_is_refused_by_name() {
    let c = paper();
    let names = SpiceNames::default();
    let k = spice::kernels(&c, &names, "test").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (f, i) = (dir.path().join("a.tf"), dir.path().join("a.ti"));
    std::fs::write(&f, &k.fk).unwrap();
    let ik: String =
        k.ik.lines()
            .filter(|l| !l.contains("PIXEL_LINES"))
            .map(|l| format!("{l}\n"))
            .collect();
    std::fs::write(&i, ik).unwrap();
    let e = spice::read(&[f.clone(), i.clone()], None, None)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("missing keyword `INS-999100_PIXEL_LINES`"),
        "{e}"
    );
    // Without the FK the camera frame has no id.
    let e = spice::read(&[i], None, None).unwrap_err().to_string();
    assert!(e.contains("missing keyword `FRAME_NAVCAL_CAMERA`"), "{e}");
    // A mission IK without navcal's keywords starts from a pinhole; without a focal length it cannot.
    let std_only: String =
        k.ik.lines()
            .filter(|l| !l.contains("_NAVCAL_") && !l.contains("FOCAL_LENGTH"))
            .map(|l| format!("{l}\n"))
            .collect();
    let j = dir.path().join("b.ti");
    std::fs::write(&j, std_only).unwrap();
    let e = spice::read(&[f, j], None, None).unwrap_err().to_string();
    assert!(
        e.contains("missing keyword `INS-999100_FOCAL_LENGTH`"),
        "{e}"
    );
}

#[test]
fn sip_orders_and_the_wcs_round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let q = attitude();
    // (calibration, the SIP order it needs at 0.01 px)
    let cases = [
        (paper(), 3),
        (wide(), 3),
        (poly_of(&paper(), 3), 3),
        (poly_of(&wide(), 5), 3),
    ];
    for (c, want_order) in cases {
        let (w, rep) = sip::fit(&c, &q, sip::SipOptions::default()).unwrap();
        eprintln!(
            "SIP {} {}x{}: {rep:?}",
            c.internal.kind(),
            c.internal.detector().width,
            c.internal.detector().height
        );
        assert!(rep.max_px <= 0.01 && rep.inverse_max_px <= 0.01, "{rep:?}");
        assert_eq!(
            rep.order,
            want_order,
            "{} on {:?}: {rep:?}",
            c.internal.kind(),
            c.internal.detector()
        );
        let path = dir.path().join("x.wcs");
        w.write(&path, &["test".into()]).unwrap();
        let back = TanSip::read(&path).unwrap();
        assert_eq!(back, w, "the header reads back to the same WCS");
        // navcal → WCS → navcal, with the attitude and mounting known.
        let (calib, irep) = wcs::import::calibration(
            &back,
            *c.internal.detector(),
            &q,
            &c.mounting(),
            None,
            0.02,
            "x.wcs",
        )
        .unwrap();
        let px = max_los_px(&c, &calib);
        eprintln!("round trip {}: {px:.2e} px ({irep:?})", c.internal.kind());
        assert!(
            px <= 0.01,
            "LOS after navcal → WCS → navcal: {px} px ({irep:?})"
        );
    }
}

#[test]
fn wcs_refusals_name_the_keyword() {
    let c = paper();
    let (w, _) = sip::fit(&c, &attitude(), sip::SipOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let good = dir.path().join("g.wcs");
    w.write(&good, &[]).unwrap();
    let text = String::from_utf8(std::fs::read(&good).unwrap()).unwrap();
    let swap = |from: &str, to: &str| {
        let p = dir.path().join("b.wcs");
        let i = text.find(from).unwrap();
        let mut t = text.clone();
        t.replace_range(i..i + 80, &format!("{to:<80}"));
        std::fs::write(&p, t).unwrap();
        TanSip::read(&p).unwrap_err().to_string()
    };
    let e = swap("CRPIX1", "COMMENT no reference pixel");
    assert!(e.contains("missing keyword `CRPIX1`"), "{e}");
    let e = swap("CTYPE1", "CTYPE1  = 'RA---SIN'");
    assert!(e.contains("RA---SIN") && e.contains("TAN"), "{e}");
    let e = swap("A_ORDER", "COMMENT gone");
    assert!(e.contains("missing keyword `A_ORDER`"), "{e}");
    // A model no SIP order up to 7 holds to 1e-7 px is refused with the residual.
    let e = sip::fit(
        &c,
        &attitude(),
        sip::SipOptions {
            order: Some(2),
            max_error_px: 1e-7,
        },
    )
    .unwrap_err();
    assert!(
        matches!(e, InteropError::NotRepresentable { max_px, .. } if max_px > 1e-7),
        "{e}"
    );
}

#[test]
fn opencv_fits_the_strict_models_and_refuses_what_it_cannot_hold() {
    for c in [paper(), wide()] {
        let (cam, rep) = opencv::fit(c.internal.as_ref(), 0.05, false).unwrap();
        eprintln!(
            "OpenCV {:?}: {rep:?} γ = {:.3e} deg",
            c.internal.detector(),
            cam.rotation_rad.to_degrees()
        );
        assert!(
            rep.max_px <= 0.05 && rep.undistort_max_px <= 0.05,
            "{rep:?}"
        );
        // navcal's tangents are OpenCV's normalised coordinates.
        let (s, l) = (100.0, 200.0);
        let t = c.internal.tangents(s, l);
        let (ux, uy) = cam.undistort(s, l);
        let (x, y) = cam.to_tangents(ux, uy);
        assert!((x - t.x).hypot(y - t.y) * c.internal.focal_px() <= 0.05);
    }
    // A polynomial with an x² term in tx (no lens does that) has no OpenCV form.
    let det = *paper().internal.detector();
    let mut p = PointingPolynomial::new(det, 2).unwrap();
    p.ax[1] = 2.56e-3;
    p.ay[2] = 2.56e-3;
    p.ax[4] = 2e-6; // x²: 0.2 px at the edge
    let e = opencv::fit(&p, 0.05, false).unwrap_err();
    match &e {
        InteropError::NotRepresentable { max_px, .. } => assert!(*max_px > 0.05, "{e}"),
        other => panic!("{other}"),
    }
    assert!(e.to_string().contains("--allow-residual"), "{e}");
    let (_, rep) = opencv::fit(&p, 0.05, true).unwrap();
    assert!(rep.max_px > 0.05);
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/astrometry_net")
        .join(name)
}

#[test]
fn corr_rows_match_the_star_table_and_the_wcs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("obs.csv");
    let req = ImportRequest {
        inputs: vec![data("test01.corr")],
        out: out.clone(),
        ..Default::default()
    };
    let rep = import(Source::Corr, &req).unwrap();
    assert_eq!(rep.rows, Some(120));
    let obs = std::fs::read_to_string(&out).unwrap();
    let table = std::fs::read_to_string(data("test01_stars.csv")).unwrap();
    let head: Vec<&str> = obs.lines().next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let wcs = TanSip::read(&data("test01.wcs")).unwrap();
    let t_all = |line: &str| -> Vec<f64> {
        line.split(',')
            .map(|v| v.parse().unwrap_or(f64::NAN))
            .collect()
    };
    for (o, t_line) in obs.lines().skip(1).zip(table.lines().skip(1)) {
        let o: Vec<f64> = o.split(',').map(|v| v.parse().unwrap()).collect();
        let t = t_all(t_line);
        // star_tables are 0-based to 3 decimals, catalog RA/Dec to 6.
        assert!(
            (o[col("s")] - t[0]).abs() < 6e-4 && (o[col("l")] - t[1]).abs() < 6e-4,
            "{o:?} {t:?}"
        );
        assert!((o[col("ra_deg")] - t[2]).abs() < 1e-6 && (o[col("dec_deg")] - t[3]).abs() < 1e-6);
        // The WCS puts the catalog star where astrometry.net's own residual says (the
        // table's resid_px; 77.6"/px, the README's pixel scale).
        let resid = t[10];
        let v = navcal_models::frames::star_vector(
            o[col("ra_deg")].to_radians(),
            o[col("dec_deg")].to_radians(),
        );
        let sep_px =
            angle(&wcs.pixel_to_world(o[col("s")], o[col("l")]), &v).to_degrees() * 3600.0 / 77.6;
        assert!(
            (sep_px - resid).abs() <= 0.02 + 0.05 * resid,
            "{sep_px} px against {resid} at {o:?}"
        );
    }
}

#[test]
fn a_real_astrometry_net_wcs_imports_as_a_polynomial() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("calib.json");
    let req = ImportRequest {
        inputs: vec![data("test01.wcs")],
        out: out.clone(),
        pixel_pitch_mm: Some(0.00465),
        max_error_px: Some(0.05),
        ..Default::default()
    };
    let rep = import(Source::Wcs, &req).unwrap();
    let w = rep.wcs.unwrap();
    assert!(w.max_px <= 0.05, "{w:?}");
    let calib = Calibration::read(&out).unwrap();
    assert_eq!(calib.internal.kind(), "polynomial");
    // Its focal length is the one the README infers from the pixel scale (~12.4 mm).
    let f_mm = calib.internal.focal_px() * 0.00465;
    assert!((f_mm - 12.4).abs() < 0.2, "{f_mm} mm");
    // Without a pixel pitch it cannot be a navcal camera.
    let bad = ImportRequest {
        pixel_pitch_mm: None,
        ..req.clone()
    };
    let e = import(Source::Wcs, &bad).unwrap_err().to_string();
    assert!(e.contains("pixel pitch"), "{e}");

    // With a camera file's mounting and no attitude, the attitude is the body attitude the
    // WCS implies through that mounting: the same internal model as without a mounting
    // (a newcomer got a degree-5 polynomial of a field rotated twice), and every pixel's
    // line of sight the same.
    let cam = dir.path().join("camera.toml");
    std::fs::write(
        &cam,
        "[detector]\nwidth = 1280\nheight = 960\npixel_pitch_mm = 0.00465\n\n[external]\npitch_deg = 30.0\nroll_deg = 20.0\nyaw_deg = 15.0\n\n[internal]\nmodel = \"pinhole\"\nfocal_mm = 12.4\nx0_px = 0.0\ny0_px = 0.0\n",
    )
    .unwrap();
    let mounted_out = dir.path().join("mounted.json");
    let mounted_req = ImportRequest {
        camera: Some(cam),
        out: mounted_out.clone(),
        pixel_pitch_mm: None,
        ..req
    };
    let mounted_rep = import(Source::Wcs, &mounted_req).unwrap();
    let mounted = Calibration::read(&mounted_out).unwrap();
    let plain_q = Attitude::new(rep.attitudes[0]);
    let body_q = Attitude::new(mounted_rep.attitudes[0]);
    for (s, l) in [(0.0, 0.0), (639.5, 479.5), (1279.0, 959.0), (100.0, 900.0)] {
        let a = calib.line_of_sight_inertial(s, l, &plain_q);
        let b = mounted.line_of_sight_inertial(s, l, &body_q);
        let angle = a.cross(&b).norm().atan2(a.dot(&b)) * 206_264.8;
        assert!(angle < 0.05, "({s}, {l}): {angle}″ apart");
    }
    assert_eq!(
        mounted.internal.parameters().len(),
        calib.internal.parameters().len()
    );
}

#[test]
fn tetra3_solutions_give_the_attitude_and_pixels_back() {
    // A tetra3 solution written from a known pinhole camera (its own conventions: (y, x) with
    // the top-left pixel centre at (0.5, 0.5); RA/Dec/Roll of its boresight).
    let det = Detector {
        width: 1024,
        height: 768,
        pixel_pitch_mm: 0.0069,
    };
    let cam = navcal_models::camera::Pinhole::new(det, 35.0, 0.0, 0.0);
    let (ra, dec, roll) = (40.0f64, -20.0f64, 33.0f64);
    let (a, d, r) = (ra.to_radians(), dec.to_radians(), roll.to_radians());
    let i = navcal_models::frames::star_vector(a, d);
    let e = Vector3::new(-a.sin(), a.cos(), 0.0);
    let n = Vector3::new(-d.sin() * a.cos(), -d.sin() * a.sin(), d.cos());
    let j = r.cos() * e + r.sin() * n;
    let k = -r.sin() * e + r.cos() * n;
    let pix = [(100.25, 80.5), (900.0, 700.75), (511.5, 383.5)];
    let mut cents = Vec::new();
    let mut stars = Vec::new();
    for &(s, l) in &pix {
        let u = cam.line_of_sight(s, l);
        let w = u.x * j + u.y * k + u.z * i;
        let (sra, sdec) = navcal_models::frames::ra_dec(&w);
        cents.push(serde_json::json!([l + 0.5, s + 0.5]));
        stars.push(serde_json::json!([
            sra.to_degrees(),
            sdec.to_degrees(),
            5.0
        ]));
    }
    let sol = serde_json::json!({"RA": ra, "Dec": dec, "Roll": roll, "FOV": 11.4, "matched_centroids": cents, "matched_stars": stars, "matched_catID": [1, 2, 3]});
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("sol.json");
    std::fs::write(&p, serde_json::to_string(&[&sol, &sol]).unwrap()).unwrap();
    let rows = navcal_interop::tetra3::read_solutions(&p, 0, &det).unwrap();
    assert_eq!(rows.len(), 6);
    assert_eq!(rows[3].image, 1);
    for (row, &(s, l)) in rows.iter().zip(&pix) {
        assert!((row.s - s).abs() < 1e-12 && (row.l - l).abs() < 1e-12);
        // The row's attitude and the pinhole give the star's direction back.
        let u = cam.line_of_sight(row.s, row.l);
        let w = Attitude::new(row.q).matrix().transpose() * u;
        let v =
            navcal_models::frames::star_vector(row.ra_deg.to_radians(), row.dec_deg.to_radians());
        assert!(angle(&w, &v) < 1e-12, "{}", angle(&w, &v));
        assert!(row.star_id.is_some());
    }
    // cedar-solve's rotation_matrix (rows i, j, k) gives the same attitude.
    let mut ced = sol.clone();
    ced["rotation_matrix"] = serde_json::json!([[i.x, i.y, i.z], [j.x, j.y, j.z], [k.x, k.y, k.z]]);
    ced["Roll"] = serde_json::json!(0.0);
    std::fs::write(&p, serde_json::to_string(&ced).unwrap()).unwrap();
    let again = navcal_interop::tetra3::read_solutions(&p, 0, &det).unwrap();
    let d = Attitude::new(again[0].q).angle_to(&Attitude::new(rows[0].q));
    assert!(d < 1e-12, "rotation_matrix against RA/Dec/Roll: {d:e} rad");
    // A failed solve, and a solution without matches, are refused by name.
    std::fs::write(&p, r#"{"RA": null, "Dec": null, "Roll": null}"#).unwrap();
    let e = navcal_interop::tetra3::read_solutions(&p, 0, &det)
        .unwrap_err()
        .to_string();
    assert!(e.contains("did not solve"), "{e}");
    std::fs::write(&p, r#"{"RA": 1.0, "Dec": 2.0, "Roll": 3.0}"#).unwrap();
    let e = navcal_interop::tetra3::read_solutions(&p, 0, &det)
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing keyword `matched_centroids`"), "{e}");
}
