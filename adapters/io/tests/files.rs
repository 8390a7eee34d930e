//! File formats of docs/spec.md §8–§9: observation CSV, camera TOML, calibration JSON and the
//! line-of-sight query. Every format round-trips exactly; every bad input gives its error
//! at the right line and column.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use approx::assert_relative_eq;
use nalgebra::Vector3;
use navcal_estimator::{
    Diagnostics, EstimationError, IterationRecord, ObservationSource, SolveSummary, Termination,
};
use navcal_io::calib_file::{
    Calibration, CalibrationOptions, ExternalAngles, FlaggedRow, FormalEntry, FormalUncertainty,
    InputInfo, StageReport, CALIBRATION_FORMAT, CALIBRATION_VERSION,
};
use navcal_io::camera_file::{exact_degrees, CameraFile};
use navcal_io::observations::csv::{read_all, ObservationFile};
use navcal_io::observations::row::ObsRow;
use navcal_io::observations::writer::write_observations;
use navcal_io::pixels::{read_pixels, run_los, Frame, LosError};
use navcal_io::{FileError, FileErrorKind};
use navcal_models::aberration::{aberration_angle, SPEED_OF_LIGHT_KMS};
use navcal_models::frames::{paper_detector, star_vector, Attitude, Detector, Mounting};
use navcal_models::{CameraModel, Observation, Pinhole, PointingPolynomial, StrictCamera};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const ARCSEC: f64 = std::f64::consts::PI / 180.0 / 3600.0;

fn det() -> Detector {
    paper_detector()
}

fn tmp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

fn random_q(rng: &mut ChaCha8Rng) -> [f64; 4] {
    let q: [f64; 4] = std::array::from_fn(|_| rng.gen_range(-1.0..1.0));
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

/// `images` images of 1..=6 stars each, full-precision random values.
fn random_rows(seed: u64, images: u64, velocity: bool) -> Vec<ObsRow> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut rows = Vec::new();
    for image in 0..images {
        let q = random_q(&mut rng);
        let vel = velocity.then(|| std::array::from_fn(|_| rng.gen_range(-40.0..40.0)));
        for _ in 0..rng.gen_range(1..=6) {
            rows.push(ObsRow {
                image: image * 3 + 7,
                q,
                s: rng.gen_range(0.0..511.0),
                l: rng.gen_range(0.0..511.0),
                ra_deg: rng.gen_range(0.0..360.0),
                dec_deg: rng.gen_range(-90.0..90.0),
                velocity_kms: vel,
                star_id: Some(rng.gen_range(0..2_500_000)),
                mag: Some(rng.gen_range(-1.0..12.0)),
                centroid_sigma_px: None,
                t: None,
                temp_c: None,
            });
        }
    }
    rows
}

fn write_text(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

const HEADER: &str = "image,q0,q1,q2,q3,s,l,ra_deg,dec_deg";
const Q: &str = "0.5,0.5,0.5,0.5";

/// A valid three-row file with `bad` replacing line `at` (2-based data lines).
fn csv_with(bad: &str, at: usize) -> String {
    let mut lines = [
        HEADER.to_string(),
        format!("1,{Q},100.5,200.25,10.0,20.0"),
        format!("1,{Q},300,400,11.0,-21.5"),
        format!("2,{Q},12,13,12.0,22.0"),
    ];
    lines[at - 1] = bad.to_string();
    lines.join("\n") + "\n"
}

/// The error of scanning `text` as an observation file.
fn scan_error(text: &str) -> FileError {
    let dir = tmp();
    let p = write_text(dir.path(), "obs.csv", text);
    match ObservationFile::open(&p, det()) {
        Err(e) => e,
        Ok(mut f) => f.scan().expect_err("the file should be rejected"),
    }
}

fn assert_at(e: &FileError, line: u64, column: Option<(usize, &str)>) {
    assert_eq!(e.line, Some(line), "{e}");
    match column {
        Some((c, name)) => {
            assert_eq!(e.column, Some(c), "{e}");
            assert_eq!(e.column_name.as_deref(), Some(name), "{e}");
        }
        None => assert_eq!(e.column, None, "{e}"),
    }
}

// ---------------------------------------------------------------------------------------
// Observation CSV: round trips and streaming.

#[test]
fn observation_csv_round_trip_is_bit_exact() {
    let dir = tmp();
    for velocity in [false, true] {
        let rows = random_rows(11 + velocity as u64, 300, velocity);
        let p = dir.path().join(format!("obs{velocity}.csv"));
        write_observations(&p, &rows).unwrap();
        let file = ObservationFile::open(&p, det()).unwrap();
        assert_eq!(file.has_velocity(), velocity);
        let back = file.read_rows().unwrap();
        assert_eq!(back.len(), rows.len());
        for (a, b) in rows.iter().zip(&back) {
            // PartialEq on f64 would accept -0.0 == 0.0; compare the bits.
            let bits = |r: &ObsRow| {
                let mut v: Vec<u64> = r.q.iter().map(|x| x.to_bits()).collect();
                v.extend([r.s, r.l, r.ra_deg, r.dec_deg].map(f64::to_bits));
                v.extend(r.velocity_kms.unwrap_or([0.0; 3]).map(f64::to_bits));
                v.extend(r.mag.map(f64::to_bits));
                v
            };
            assert_eq!(bits(a), bits(b));
            assert_eq!(
                (a.image, a.star_id, a.velocity_kms.is_some()),
                (b.image, b.star_id, b.velocity_kms.is_some())
            );
        }
        // Observations: attitude normalised, star from (aberrated) ra/dec, line numbers.
        let obs = file.read_all().unwrap();
        let expected: Vec<Observation> = rows
            .iter()
            .enumerate()
            .map(|(i, r)| r.to_observation(i as u64 + 2))
            .collect();
        assert_eq!(obs, expected);
        assert_eq!(obs[0].line, 2);
    }
}

#[test]
fn streaming_passes_equal_read_all_and_scan_counts_images() {
    let dir = tmp();
    let rows = random_rows(5, 500, true);
    let p = dir.path().join("obs.csv");
    write_observations(&p, &rows).unwrap();
    let all = read_all(&p, det()).unwrap();
    let mut file = ObservationFile::open(&p, det())
        .unwrap()
        .with_chunk_rows(97);
    let stats = file.scan().unwrap();
    assert_eq!(stats.rows, rows.len() as u64);
    assert_eq!(stats.images, 500);
    assert!(stats.has_velocity);
    assert_eq!(stats.ignored_columns, vec!["star_id", "mag"]);
    let mut per_image = std::collections::BTreeMap::<u64, u64>::new();
    for r in &rows {
        *per_image.entry(r.image).or_default() += 1;
    }
    assert_eq!(stats.min_rows_per_image, *per_image.values().min().unwrap());
    assert_eq!(stats.max_rows_per_image, *per_image.values().max().unwrap());
    assert_relative_eq!(
        stats.mean_rows_per_image,
        rows.len() as f64 / 500.0,
        epsilon = 1e-12
    );
    for _ in 0..2 {
        let mut seen = Vec::new();
        let mut chunks = 0;
        file.pass(&mut |chunk| {
            assert!(!chunk.is_empty() && chunk.len() <= 97);
            chunks += 1;
            seen.extend_from_slice(chunk);
            Ok(())
        })
        .unwrap();
        assert_eq!(chunks, rows.len().div_ceil(97));
        assert_eq!(seen, all);
    }
    // An error from the visitor comes back unchanged.
    let r = file.pass(&mut |_| Err(EstimationError::InvalidInput("stop".into())));
    assert!(matches!(r, Err(EstimationError::InvalidInput(m)) if m == "stop"));
}

#[test]
fn image_limit_keeps_the_first_images() {
    let dir = tmp();
    let rows = random_rows(8, 20, false);
    let p = dir.path().join("obs.csv");
    write_observations(&p, &rows).unwrap();
    let mut file = ObservationFile::open(&p, det())
        .unwrap()
        .with_image_limit(Some(5));
    let stats = file.scan().unwrap();
    let first5: Vec<&ObsRow> = rows.iter().filter(|r| r.image < 7 + 5 * 3).collect();
    assert_eq!(stats.images, 5);
    assert_eq!(stats.rows, first5.len() as u64);
    assert_eq!(file.read_all().unwrap().len(), first5.len());
}

#[test]
fn columns_are_found_by_name_and_extra_columns_are_carried() {
    let dir = tmp();
    let text = "t,dec_deg,ra_deg,l,s,q3,q2,q1,q0,image,star_id,comment\r\n\
                0.5,-30,45,10,20,0,0,0,1,42,17,first\r\n\
                \r\n\
                0.6,60,90,11,21,0,0,0,1,42,x,second\r\n";
    let p = write_text(dir.path(), "obs.csv", text);
    let mut file = ObservationFile::open(&p, det()).unwrap();
    let stats = file.scan().unwrap();
    assert_eq!((stats.rows, stats.images), (2, 1));
    assert_eq!(stats.ignored_columns, vec!["t", "star_id", "comment"]);
    let obs = file.read_all().unwrap();
    assert_eq!(
        (obs[0].s, obs[0].l, obs[0].image, obs[0].line),
        (20.0, 10.0, 42, 2)
    );
    // The blank line 3 is skipped but counted.
    assert_eq!(obs[1].line, 4);
    let v = star_vector(45f64.to_radians(), (-30f64).to_radians());
    assert_eq!(obs[0].star, v);
    assert_eq!(obs[0].attitude.q, [1.0, 0.0, 0.0, 0.0]);
    let rows = file.read_rows().unwrap();
    assert_eq!((rows[0].star_id, rows[1].star_id), (Some(17), None));
}

#[test]
fn velocity_columns_correct_for_aberration() {
    let dir = tmp();
    // Star on the x axis, velocity 29.8 km/s along y: 20.5" towards +y.
    let text = "image,q0,q1,q2,q3,s,l,ra_deg,dec_deg,vx_kms,vy_kms,vz_kms\n\
                0,1,0,0,0,10,10,0,0,0,29.8,0\n";
    let p = write_text(dir.path(), "obs.csv", text);
    let obs = read_all(&p, det()).unwrap();
    let v = Vector3::new(1.0, 0.0, 0.0);
    let shift = v.angle(&obs[0].star) / ARCSEC;
    assert_relative_eq!(
        shift,
        (29.8 / SPEED_OF_LIGHT_KMS).atan() / ARCSEC,
        epsilon = 1e-6
    );
    assert!((shift - 20.503).abs() < 1e-3, "{shift}");
    assert!(obs[0].star.y > 0.0);
    assert_relative_eq!(
        aberration_angle(&v, &Vector3::new(0.0, 29.8, 0.0)) / ARCSEC,
        shift,
        epsilon = 1e-6
    );
}

#[test]
fn small_quaternion_deviations_are_normalised() {
    let text = csv_with("1,1.0005,0,0,0,100.5,200.25,10.0,20.0", 2)
        .replace(&format!("1,{Q},300"), "1,1.0005,0,0,0,300")
        .replace(&format!("2,{Q}"), "2,0.9995,0,0,0");
    let dir = tmp();
    let p = write_text(dir.path(), "obs.csv", &text);
    let obs = read_all(&p, det()).unwrap();
    for o in &obs {
        assert_eq!(o.attitude.q, [1.0, 0.0, 0.0, 0.0]);
    }
}

// ---------------------------------------------------------------------------------------
// Observation CSV: bad input.

#[test]
fn missing_columns_are_named() {
    let e = scan_error("image,q0,q1,q2,q3,s,ra_deg\n1,1,0,0,0,5,6\n");
    assert!(
        matches!(&e.kind, FileErrorKind::MissingColumns(c) if c == &["l", "dec_deg"]),
        "{e}"
    );
    assert_at(&e, 1, None);
    assert!(
        e.to_string()
            .contains("missing required columns `l`, `dec_deg`"),
        "{e}"
    );
    let e = scan_error(&format!("{HEADER},vx_kms\n"));
    assert!(
        matches!(&e.kind, FileErrorKind::MissingColumns(c) if c == &["vy_kms", "vz_kms"]),
        "{e}"
    );
    let e = scan_error(&format!("{HEADER},s\n"));
    assert!(
        matches!(&e.kind, FileErrorKind::DuplicateColumn(c) if c == "s"),
        "{e}"
    );
    assert_at(&e, 1, Some((10, "s")));
    let e = scan_error("");
    assert!(matches!(e.kind, FileErrorKind::Empty), "{e}");
    let e = scan_error(&format!("{HEADER}\n"));
    assert!(matches!(e.kind, FileErrorKind::NoRows), "{e}");
}

#[test]
fn wrong_field_counts_name_the_line() {
    let e = scan_error(&csv_with(&format!("1,{Q},300,400,11.0,-21.5,99"), 3));
    assert!(
        matches!(
            e.kind,
            FileErrorKind::FieldCount {
                expected: 9,
                got: 10
            }
        ),
        "{e}"
    );
    assert_at(&e, 3, None);
    let e = scan_error(&csv_with(&format!("2,{Q},12,13,12.0"), 4));
    assert!(
        matches!(
            e.kind,
            FileErrorKind::FieldCount {
                expected: 9,
                got: 8
            }
        ),
        "{e}"
    );
    assert_at(&e, 4, None);
}

#[test]
fn non_numbers_nan_and_inf_name_line_and_column() {
    let e = scan_error(&csv_with(&format!("1,{Q},abc,400,11.0,-21.5"), 3));
    assert!(
        matches!(&e.kind, FileErrorKind::NotANumber(t) if t == "abc"),
        "{e}"
    );
    assert_at(&e, 3, Some((6, "s")));
    assert_eq!(e.path.file_name().unwrap(), "obs.csv");
    assert!(
        e.to_string()
            .ends_with(r#"obs.csv:3:6 (column `s`): not a number: "abc""#),
        "{e}"
    );

    let e = scan_error(&csv_with(&format!("1,{Q},300,NaN,11.0,-21.5"), 3));
    assert!(
        matches!(&e.kind, FileErrorKind::NotFinite(t) if t == "NaN"),
        "{e}"
    );
    assert_at(&e, 3, Some((7, "l")));

    let e = scan_error(&csv_with(&format!("2,{Q},12,13,inf,22.0"), 4));
    assert!(matches!(&e.kind, FileErrorKind::NotFinite(_)), "{e}");
    assert_at(&e, 4, Some((8, "ra_deg")));

    let e = scan_error(&csv_with(&format!("2,{Q},12,13,12.0,"), 4));
    assert!(
        matches!(&e.kind, FileErrorKind::NotANumber(t) if t.is_empty()),
        "{e}"
    );
    assert_at(&e, 4, Some((9, "dec_deg")));

    let e = scan_error(&csv_with(&format!("2.5,{Q},12,13,12.0,22"), 4));
    assert!(matches!(&e.kind, FileErrorKind::NotAnInteger(_)), "{e}");
    assert_at(&e, 4, Some((1, "image")));
}

#[test]
fn physical_checks_name_line_and_column() {
    let e = scan_error(&csv_with("1,1.1,0,0,0,100.5,200.25,10.0,20.0", 2));
    assert!(
        matches!(e.kind, FileErrorKind::QuaternionNorm { norm } if (norm - 1.1).abs() < 1e-12),
        "{e}"
    );
    assert_at(&e, 2, Some((2, "q0")));

    let e = scan_error(&csv_with(&format!("2,{Q},511.501,13,12.0,22.0"), 4));
    assert!(matches!(e.kind, FileErrorKind::OffDetector { .. }), "{e}");
    assert_at(&e, 4, Some((6, "s")));
    let e = scan_error(&csv_with(&format!("2,{Q},12,-0.501,12.0,22.0"), 4));
    assert_at(&e, 4, Some((7, "l")));
    // The outer pixel edges are on the detector (docs/spec.md §2).
    let dir = tmp();
    for (s, l) in [(511.5, -0.5), (-0.5, 511.5), (511.3, -0.2)] {
        let p = write_text(
            dir.path(),
            "ok.csv",
            &csv_with(&format!("2,{Q},{s},{l},12.0,22.0"), 4),
        );
        assert!(read_all(&p, det()).is_ok(), "({s}, {l})");
    }

    let e = scan_error(&csv_with(&format!("2,{Q},12,13,12.0,90.5"), 4));
    assert!(matches!(e.kind, FileErrorKind::Declination(_)), "{e}");
    assert_at(&e, 4, Some((9, "dec_deg")));
}

/// The lines of one pass, in the order the pass delivers them.
fn pass_lines(f: &ObservationFile) -> Vec<u64> {
    let mut lines = Vec::new();
    f.try_for_each_chunk(|e| e, &mut |c| {
        lines.extend(c.iter().map(|o| o.line));
        Ok(())
    })
    .unwrap();
    lines
}

#[test]
fn image_rows_may_reappear_but_must_share_the_attitude() {
    let text = csv_with(&format!("1,{Q},12,13,12.0,22.0"), 4)
        .replace(&format!("1,{Q},300"), &format!("2,{Q},300"));
    // Lines: 2 image 1, 3 image 2, 4 image 1 again: accepted, and where it reappears is kept.
    let dir = tmp();
    let p = write_text(dir.path(), "again.csv", &text);
    let mut f = ObservationFile::open(&p, det()).unwrap();
    let stats = f.scan().unwrap();
    assert_eq!((stats.rows, stats.images), (3, 2));
    assert_eq!((stats.min_rows_per_image, stats.max_rows_per_image), (1, 2));
    let again = stats.first_reappearance.expect("image 1 reappears");
    assert_eq!((again.image, again.line), (1, 4));
    assert_eq!(pass_lines(&f), [2, 3, 4]);
    // Grouping by image needs the scratch file; without one, an error at the row.
    let e = f
        .group_by_image()
        .expect_err("nothing to sort without a spill");
    assert!(
        matches!(e.kind, FileErrorKind::NonContiguousImage { image: 1 }),
        "{e}"
    );
    assert_at(&e, 4, Some((1, "image")));
    assert!(e.to_string().contains("sort -t, -k1,1n -s"), "{e}");
    f.scan_and_spill(Some(dir.path())).unwrap();
    f.group_by_image().unwrap();
    assert_eq!(pass_lines(&f), [2, 4, 3]);
    // A contiguous file needs nothing.
    let p = write_text(
        dir.path(),
        "sorted.csv",
        &csv_with(&format!("2,{Q},12,13,12.0,22.0"), 4),
    );
    let mut f = ObservationFile::open(&p, det()).unwrap();
    assert_eq!(f.scan().unwrap().first_reappearance, None);
    f.group_by_image().unwrap();
    assert_eq!(pass_lines(&f), [2, 3, 4]);

    // A reappearing row is still compared with its image's first row.
    let e = scan_error(&text.replace(
        &format!("1,{Q},12,13"),
        "1,0.5,0.5,0.5000001,0.4999999,12,13",
    ));
    assert!(
        matches!(
            e.kind,
            FileErrorKind::AttitudeMismatch {
                image: 1,
                first_line: 2,
                ..
            }
        ),
        "{e}"
    );
    assert_at(&e, 4, Some((2, "q0")));

    let e = scan_error(&csv_with(
        "1,0.5,0.5,0.5000001,0.4999999,300,400,11.0,-21.5",
        3,
    ));
    assert!(
        matches!(
            e.kind,
            FileErrorKind::AttitudeMismatch {
                image: 1,
                first_line: 2,
                ..
            }
        ),
        "{e}"
    );
    assert_at(&e, 3, Some((2, "q0")));

    // The same attitude written as −q is accepted.
    let dir = tmp();
    let p = write_text(
        dir.path(),
        "ok.csv",
        &csv_with("1,-0.5,-0.5,-0.5,-0.5,300,400,11.0,-21.5", 3),
    );
    assert_eq!(read_all(&p, det()).unwrap().len(), 3);
}

#[test]
fn source_errors_and_changed_files_are_reported() {
    let dir = tmp();
    let p = write_text(
        dir.path(),
        "obs.csv",
        &csv_with(&format!("2,{Q},12,13,12.0,22.0"), 4),
    );
    let mut file = ObservationFile::open(&p, det()).unwrap();
    file.scan().unwrap();
    // Corrupt the file after the scan: the pass fails with the file error inside.
    std::fs::write(&p, csv_with(&format!("2,{Q},12,x,12.0,22.0"), 4)).unwrap();
    let err = file.pass(&mut |_| Ok(())).unwrap_err();
    let EstimationError::Source(inner) = err else {
        panic!("expected a source error, got {err:?}")
    };
    let fe = inner.downcast_ref::<FileError>().expect("a FileError");
    assert_at(fe, 4, Some((7, "l")));
    // A file that lost a row since the scan.
    let full = csv_with(&format!("2,{Q},12,13,12.0,22.0"), 4);
    let shorter: Vec<&str> = full.lines().take(3).collect();
    std::fs::write(&p, shorter.join("\n")).unwrap();
    let err = file.pass(&mut |_| Ok(())).unwrap_err();
    let EstimationError::Source(inner) = err else {
        panic!()
    };
    assert!(matches!(
        inner.downcast_ref::<FileError>().unwrap().kind,
        FileErrorKind::Changed(_)
    ));
    // A missing file.
    let e = ObservationFile::open(dir.path().join("nope.csv"), det()).unwrap_err();
    assert!(matches!(e.kind, FileErrorKind::Io(_)), "{e}");
    assert!(e.to_string().contains("nope.csv"), "{e}");
}

// ---------------------------------------------------------------------------------------
// Camera TOML.

const SPEC_CAMERA: &str = r#"[detector]
width = 512
height = 512
pixel_pitch_mm = 0.021

[external]            # initial (ground) mounting angles
pitch_deg = 30.0
roll_deg = 20.0
yaw_deg = 15.0

[internal]            # initial (ground) internal model
model = "pinhole"     # or "strict" (adds phi_deg, omega_deg, kappa_deg, scale, k1, p1, p2)
focal_mm = 2100.0
x0_px = 0.0
y0_px = 0.0
"#;

fn strict_toml() -> String {
    SPEC_CAMERA.replace(
        "model = \"pinhole\"",
        "model = \"strict\"\nphi_deg = 9e-4\nomega_deg = -6e-4\nkappa_deg = 1e-3\nscale = 1\nk1 = 6e-8\np1 = 5e-7\np2 = 6e-7",
    )
}

fn camera_error(text: &str) -> FileError {
    CameraFile::parse(text, "camera.toml").expect_err("the camera file should be rejected")
}

fn line_of(text: &str, needle: &str) -> u64 {
    text.lines().position(|l| l.contains(needle)).unwrap() as u64 + 1
}

#[test]
fn spec_camera_file_parses() {
    let c = CameraFile::parse(SPEC_CAMERA, "camera.toml").unwrap();
    assert_eq!(c.detector, det());
    assert_eq!(c.mounting, Mounting::from_degrees(30.0, 20.0, 15.0));
    assert_eq!(c.internal.kind(), "pinhole");
    assert_eq!(
        c.internal.values(),
        Pinhole::new(det(), 2100.0, 0.0, 0.0).values()
    );
    let s = CameraFile::parse(&strict_toml(), "camera.toml").unwrap();
    assert_eq!(s.internal.kind(), "strict");
    let json = serde_json::to_value(&*s.internal).unwrap();
    let expected = StrictCamera {
        phi_deg: 9e-4,
        omega_deg: -6e-4,
        kappa_deg: 1e-3,
        k1: 6e-8,
        p1: 5e-7,
        p2: 6e-7,
        ..StrictCamera::new(det(), 2100.0, 0.0, 0.0)
    };
    assert_eq!(
        json,
        serde_json::to_value(&expected as &dyn CameraModel).unwrap()
    );
}

#[test]
fn camera_file_round_trip_is_exact() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let dir = tmp();
    for k in 0..20 {
        let detector = Detector {
            width: rng.gen_range(16..4096),
            height: rng.gen_range(16..4096),
            pixel_pitch_mm: rng.gen_range(0.001..0.05),
        };
        let internal: Box<dyn CameraModel> = if k % 2 == 0 {
            Box::new(Pinhole::new(
                detector,
                rng.gen_range(10.0..3000.0),
                rng.gen_range(-5.0..5.0),
                rng.gen_range(-5.0..5.0),
            ))
        } else {
            Box::new(StrictCamera {
                detector,
                focal_mm: rng.gen_range(10.0..3000.0),
                x0_px: rng.gen_range(-5.0..5.0),
                y0_px: rng.gen_range(-5.0..5.0),
                phi_deg: rng.gen_range(-1e-2..1e-2),
                omega_deg: rng.gen_range(-1e-2..1e-2),
                kappa_deg: rng.gen_range(-1e-2..1e-2),
                scale: rng.gen_range(0.99..1.01),
                k1: rng.gen_range(-1e-7..1e-7),
                p1: rng.gen_range(-1e-6..1e-6),
                p2: rng.gen_range(-1e-6..1e-6),
            })
        };
        let cam = CameraFile {
            detector,
            mounting: Mounting::new(
                rng.gen_range(-3.0..3.0),
                rng.gen_range(-1.5..1.5),
                rng.gen_range(-3.0..3.0),
            ),
            internal,
            readout: Default::default(),
            dependence: Default::default(),
        };
        let p = dir.path().join("camera.toml");
        cam.write(&p).unwrap();
        let back = CameraFile::read(&p).unwrap();
        assert_eq!(back.detector, cam.detector);
        // Degrees ↔ radians is exact where a double maps back (see exact_degrees), else 1 ulp.
        for (a, b) in back.mounting.as_array().iter().zip(cam.mounting.as_array()) {
            assert!(
                *a == b || *a == b.next_up() || *a == b.next_down(),
                "{a} vs {b}"
            );
        }
        assert_eq!(back.internal.kind(), cam.internal.kind());
        let bits = |m: &dyn CameraModel| m.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&*back.internal), bits(&*cam.internal));
        assert_eq!(
            back.to_toml_string().unwrap(),
            cam.to_toml_string().unwrap()
        );
    }
    // A polynomial has no camera-file form.
    let poly = CameraFile {
        detector: det(),
        mounting: Mounting::default(),
        internal: Box::new(PointingPolynomial::new(det(), 3).unwrap()),
        readout: Default::default(),
        dependence: Default::default(),
    };
    assert!(poly.to_toml_string().is_err());
}

#[test]
fn exact_degrees_round_trips_radians() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut exact = 0;
    for _ in 0..10_000 {
        // Where the degree grid is coarser than the radian grid (whenever the exponents
        // of d and r differ by 6) some radians have no exact preimage and 1 ulp is the
        // best a file in degrees can do; measured: 9075 of 10000 exact on [-7, 7].
        let r: f64 = rng.gen_range(-7.0..7.0);
        let d = exact_degrees(r);
        assert!((d - r.to_degrees()).abs() <= 4.0 * r.to_degrees().abs() * f64::EPSILON);
        let back = d.to_radians();
        assert!(
            back == r || back == r.next_up() || back == r.next_down(),
            "{r}"
        );
        exact += (back == r) as u32;
    }
    assert!(exact >= 8_500, "{exact} of 10000 exact");
    // The paper's angles are exact.
    for deg in [30.004, 20.005, 14.997, 30.028841, 19.997071, 14.987725] {
        let r = f64::to_radians(deg);
        assert_eq!(exact_degrees(r).to_radians(), r);
    }
    // An angle a person typed comes back as typed, not as `to_degrees` gives it
    // (30f64.to_radians().to_degrees() is 29.999999999999996).
    assert_ne!(30f64.to_radians().to_degrees(), 30.0);
    for deg in [
        30.0f64, 20.0, 15.0, -45.0, 0.1, 30.004, 20.005, -14.997, 89.9, 1e-3,
    ] {
        assert_eq!(exact_degrees(deg.to_radians()), deg);
    }
}

#[test]
fn misspelled_toml_key_is_rejected_at_its_position() {
    let text = SPEC_CAMERA.replace("focal_mm = 2100.0", "focal_mmm = 2100.0");
    let e = camera_error(&text);
    assert!(matches!(e.kind, FileErrorKind::Syntax(_)), "{e}");
    assert!(e.to_string().contains("unknown field `focal_mmm`"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "focal_mmm")), "{e}");
    assert_eq!(e.column, Some(1), "{e}");
    assert!(
        e.to_string()
            .starts_with(&format!("camera.toml:{}:1: ", line_of(&text, "focal_mmm"))),
        "{e}"
    );

    let text = SPEC_CAMERA.replace("[external] ", "[externl] ");
    let e = camera_error(&text);
    assert!(e.to_string().contains("externl"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "[externl]")), "{e}");
}

#[test]
fn missing_toml_keys_are_named() {
    let text = SPEC_CAMERA.replace("y0_px = 0.0\n", "");
    let e = camera_error(&text);
    assert!(e.to_string().contains("needs key `y0_px`"), "{e}");
    assert_eq!(e.line, Some(line_of(&text, "[internal]")), "{e}");

    let text = strict_toml().replace("p2 = 6e-7", "");
    let e = camera_error(&text);
    assert!(e.to_string().contains("needs key `p2`"), "{e}");

    let text = SPEC_CAMERA.replace("height = 512\n", "");
    let e = camera_error(&text);
    assert!(e.to_string().contains("missing field `height`"), "{e}");
    assert!(e.line.is_some(), "{e}");

    // A strict-only key in a pinhole table.
    let text = SPEC_CAMERA.replace("y0_px = 0.0", "y0_px = 0.0\nk1 = 1e-8");
    let e = camera_error(&text);
    assert!(
        e.to_string()
            .contains("`k1` is not a parameter of model \"pinhole\""),
        "{e}"
    );
    assert_eq!(
        (e.line, e.column),
        (Some(line_of(&text, "k1 =")), Some(6)),
        "{e}"
    );
}

#[test]
fn bad_toml_syntax_and_values_are_located() {
    let text = SPEC_CAMERA.replace("width = 512", "width = ");
    let e = camera_error(&text);
    assert!(matches!(e.kind, FileErrorKind::Syntax(_)), "{e}");
    assert_eq!(e.line, Some(2), "{e}");

    let text = SPEC_CAMERA.replace("focal_mm = 2100.0", "focal_mm = -2100.0");
    let e = camera_error(&text);
    assert!(e.to_string().contains("`focal_mm` must be > 0"), "{e}");
    assert_eq!(
        (e.line, e.column),
        (Some(line_of(&text, "focal_mm")), Some(12)),
        "{e}"
    );

    let text = SPEC_CAMERA.replace("x0_px = 0.0", "x0_px = nan");
    let e = camera_error(&text);
    assert!(
        e.to_string().contains("`x0_px` must be a finite number"),
        "{e}"
    );
    assert_eq!(e.line, Some(line_of(&text, "x0_px")), "{e}");

    let e = camera_error(&SPEC_CAMERA.replace("width = 512", "width = 0"));
    assert!(
        e.to_string()
            .contains("`width` must be a pixel count from 1 to 65536"),
        "{e}"
    );
    assert_eq!((e.line, e.column), (Some(2), Some(9)), "{e}");

    let e = camera_error(&SPEC_CAMERA.replace("pixel_pitch_mm = 0.021", "pixel_pitch_mm = 0"));
    assert!(e.to_string().contains("pixel_pitch_mm"), "{e}");

    let e = camera_error(&strict_toml().replace("scale = 1", "scale = 0"));
    assert!(e.to_string().contains("`scale` must be > 0"), "{e}");

    let e = camera_error(&SPEC_CAMERA.replace("\"pinhole\"", "\"fisheye\""));
    assert!(
        e.to_string().contains("unknown internal model \"fisheye\""),
        "{e}"
    );

    let e = CameraFile::read("/nonexistent/camera.toml").unwrap_err();
    assert!(matches!(e.kind, FileErrorKind::Io(_)), "{e}");
}

// ---------------------------------------------------------------------------------------
// Calibration JSON.

/// A solve summary; `nonfinite` puts ∞, −∞ and NaN in its diagnostics.
fn summary(nonfinite: bool) -> SolveSummary {
    let (inf, nan) = if nonfinite {
        (f64::INFINITY, f64::NAN)
    } else {
        (1.5e7, 0.25)
    };
    SolveSummary {
        solver: "gauss-newton".into(),
        termination: Termination::Converged {
            reason: "step below tolerance".into(),
        },
        iterations: 3,
        passes: 4,
        x: vec![0.1, -0.2, 1.0 / 3.0],
        free: vec!["pitch".into(), "roll".into(), "yaw".into()],
        initial_cost: 12.5,
        final_cost: 0.25,
        rms: 0.1,
        observations: 5000,
        rows: 10000,
        history: vec![IterationRecord {
            iteration: 0,
            cost: 12.5,
            step: 1e-3,
            damping: 0.0,
        }],
        diagnostics: Some(Diagnostics {
            parameters: vec!["pitch".into(), "roll".into()],
            condition_number: inf,
            scaled_condition_number: inf,
            scaled_eigenvalues: vec![0.0, nan],
            variance_factor: 1.0,
            covariance: vec![1e-10, -inf, 0.0, 1e-10],
            std_dev: vec![1e-5, 1e-5],
            correlation: vec![1.0, 0.5, 0.5, 1.0],
            top_correlations: vec![],
            null_space: None,
            null_fix: vec![],
        }),
        flagged: vec![(17, 0.0)],
        excluded: vec![],
    }
}

fn calibration(internal: Box<dyn CameraModel>) -> Calibration {
    Calibration {
        format: CALIBRATION_FORMAT.into(),
        version: CALIBRATION_VERSION,
        external: ExternalAngles::from_mounting(&Mounting::from_degrees(
            30.028841, 19.997071, 14.987725,
        )),
        model: internal.kind().into(),
        internal,
        scheme: "stepwise".into(),
        solver: serde_json::json!({"solver": "gauss-newton", "max_iterations": 20}),
        options: CalibrationOptions {
            centroid_sigma_px: Some(0.3),
            centroid_sigma_from_file: false,
            attitude_sigma_arcsec: None,
            robust: "huber".into(),
            robust_k: 5.0,
        },
        input: InputInfo {
            obs_file: "obs.csv".into(),
            rows: 5000,
            images: 1000,
            ..Default::default()
        },
        stages: vec![
            StageReport::new("external", summary(true)),
            StageReport::new("internal", summary(false)),
        ],
        flagged: vec![FlaggedRow {
            line: 17,
            weight: 0.0,
            reason: None,
        }],
        formal: Some(FormalUncertainty {
            parameters: vec![FormalEntry {
                name: "pitch".into(),
                unit: "deg".into(),
                std_dev: 1e-5,
                internal_unit: Some("rad".into()),
                internal_std_dev: Some(1e-5f64.to_radians()),
                field: Some("pitch_deg".into()),
                field_unit: Some("deg".into()),
                field_std_dev: Some(1e-5),
            }],
        }),
        verdict: None,
        screening: None,
        dependence: None,
        created_by: Calibration::creator(),
    }
}

fn polynomial() -> PointingPolynomial {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut p = PointingPolynomial::new(det(), 3).unwrap();
    let v: Vec<f64> = (0..p.values().len())
        .map(|_| rng.gen_range(-1e-3..1e-3))
        .collect();
    p.set_values(&v).unwrap();
    p
}

#[test]
fn calibration_json_round_trip_is_bit_exact_for_every_model() {
    let dir = tmp();
    let models: Vec<Box<dyn CameraModel>> = vec![
        Box::new(Pinhole::new(det(), 2095.123456789, -3.0000001, 2.0)),
        Box::new(StrictCamera::paper_truth()),
        Box::new(polynomial()),
    ];
    for model in models {
        let calib = calibration(model);
        let p = dir.path().join("calib.json");
        calib.write(&p).unwrap();
        let text = std::fs::read_to_string(&p).unwrap();
        // Valid JSON that outside tools read without knowing navcal.
        let v: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(v["format"], "navcal-calibration");
        assert_eq!(
            v["external"]["pitch_deg"].as_f64().unwrap(),
            calib.external.pitch_deg
        );
        assert_eq!(v["internal"]["model"], calib.internal.kind());
        assert_eq!(
            v["stages"][0]["summary"]["diagnostics"]["condition_number"],
            "Infinity"
        );
        assert_eq!(
            v["stages"][0]["summary"]["diagnostics"]["scaled_eigenvalues"][1],
            "NaN"
        );

        let back = Calibration::read(&p).unwrap();
        assert_eq!(back.internal.kind(), calib.internal.kind());
        assert_eq!(back.internal.detector(), calib.internal.detector());
        let bits = |m: &dyn CameraModel| m.values().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&*back.internal), bits(&*calib.internal));
        assert_eq!(back.external, calib.external);
        assert_eq!(
            back.mounting(),
            Mounting::from_degrees(30.028841, 19.997071, 14.987725)
        );
        assert_eq!(back.solver, calib.solver);
        assert_eq!(back.options, calib.options);
        assert_eq!(back.input, calib.input);
        assert_eq!(back.flagged, calib.flagged);
        assert_eq!(back.formal, calib.formal);
        let d0 = back.stages[0].summary.diagnostics.as_ref().unwrap();
        assert_eq!(d0.condition_number, f64::INFINITY);
        assert!(d0.scaled_eigenvalues[1].is_nan());
        assert_eq!(d0.covariance[1], f64::NEG_INFINITY);
        // NaN != NaN, so compare whole summaries on the finite stage.
        assert_eq!(back.stages[1], calib.stages[1]);
        // Everything serialises to the same text again.
        assert_eq!(
            back.to_json_string().unwrap(),
            calib.to_json_string().unwrap()
        );
    }
}

#[test]
fn calibration_line_of_sight_inverts_the_camera() {
    // A star projected by the model reads back, pixel → inertial, as the same direction.
    let cam = StrictCamera::paper_truth();
    let calib = calibration(Box::new(cam.clone()));
    let m = calib.mounting();
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    for _ in 0..50 {
        let att = Attitude::new(random_q(&mut rng));
        let p = cam
            .project(&Vector3::new(
                rng.gen_range(-2e-3..2e-3),
                rng.gen_range(-2e-3..2e-3),
                1.0,
            ))
            .unwrap();
        let u_cam = cam.line_of_sight(p.x, p.y);
        let v = att.matrix().transpose() * m.matrix().transpose() * u_cam;
        let w = calib.line_of_sight_inertial(p.x, p.y, &att);
        assert!((w - v).norm() < 1e-15, "{}", (w - v).norm());
        assert_relative_eq!(w.norm(), 1.0, epsilon = 1e-15);
        // Back through the forward model: u = M A v lands on the pixel.
        let back = cam.project(&(m.matrix() * att.matrix() * w)).unwrap();
        assert!((back - p).norm() < 1e-6, "{}", (back - p).norm());
        assert!(
            (calib.line_of_sight_adcs(p.x, p.y) - m.matrix().transpose() * u_cam).norm() < 1e-15
        );
    }
}

#[test]
fn bad_calibration_json_is_located() {
    let calib = calibration(Box::new(Pinhole::new(det(), 2100.0, 0.0, 0.0)));
    let text = calib.to_json_string().unwrap();
    // Syntax error: drop a comma.
    let line = line_of(&text, "\"scheme\"");
    let broken = text.replacen("\"stepwise\",", "\"stepwise\"", 1);
    let e = Calibration::parse(&broken, "calib.json").unwrap_err();
    assert!(matches!(e.kind, FileErrorKind::Syntax(_)), "{e}");
    assert_eq!(e.line, Some(line + 1), "{e}");
    assert!(e.column.is_some(), "{e}");
    // Missing field.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v.as_object_mut().unwrap().remove("scheme");
    let e =
        Calibration::parse(&serde_json::to_string_pretty(&v).unwrap(), "calib.json").unwrap_err();
    assert!(e.to_string().contains("missing field `scheme`"), "{e}");
    assert!(e.to_string().starts_with("calib.json:"), "{e}");
    // Unknown model kind.
    let bad = text.replacen("\"model\": \"pinhole\"", "\"model\": \"fisheye\"", 1);
    let e = Calibration::parse(&bad, "calib.json").unwrap_err();
    assert!(e.to_string().contains("fisheye"), "{e}");
    // A non-finite mounting angle is named by its field, in words.
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["external"]["roll_deg"] = serde_json::Value::String("NaN".into());
    let e =
        Calibration::parse(&serde_json::to_string_pretty(&v).unwrap(), "calib.json").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("external.roll_deg is NaN"), "{msg}");
    assert!(!msg.contains("ExternalAngles {"), "{msg}");
    // Not a navcal calibration.
    let bad = text.replacen("\"navcal-calibration\"", "\"something-else\"", 1);
    let e = Calibration::parse(&bad, "calib.json").unwrap_err();
    assert!(e.to_string().contains("not a navcal calibration"), "{e}");
    let bad = text.replacen("\"version\": 1", "\"version\": 99", 1);
    assert!(Calibration::parse(&bad, "calib.json").is_err());
}

// ---------------------------------------------------------------------------------------
// Line-of-sight query.

fn parse_los(out: &str) -> Vec<(String, String, Vector3<f64>)> {
    let mut lines = out.lines();
    assert_eq!(lines.next(), Some("s,l,x,y,z"));
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            assert_eq!(f.len(), 5);
            for x in &f[2..] {
                let mantissa = x.split('e').next().unwrap();
                let digits = mantissa.chars().filter(|c| c.is_ascii_digit()).count();
                assert!(digits >= 15, "{x} has {digits} significant digits");
            }
            let v = |i: usize| f[i].parse::<f64>().unwrap();
            (
                f[0].to_string(),
                f[1].to_string(),
                Vector3::new(v(2), v(3), v(4)),
            )
        })
        .collect()
}

#[test]
fn los_query_in_both_frames() {
    let dir = tmp();
    let calib = calibration(Box::new(StrictCamera::paper_truth()));
    let mut pixels = String::from("s,l\n");
    for (s, l) in [
        ("0", "0"),
        ("255.5", "255.5"),
        ("511", "0.25"),
        (" 1e2 ", "3.000"),
    ] {
        writeln!(pixels, "{s},{l}").unwrap();
    }
    let p = write_text(dir.path(), "pixels.csv", &pixels);
    let mut out = Vec::new();
    assert_eq!(run_los(&calib, &p, Frame::Adcs, &mut out).unwrap(), 4);
    let rows = parse_los(&String::from_utf8(out).unwrap());
    assert_eq!(rows[3].0, "1e2");
    assert_eq!(rows[3].1, "3.000");
    for (s, l, u) in &rows {
        let expected = calib.line_of_sight_adcs(s.parse().unwrap(), l.parse().unwrap());
        // 17 significant digits: the printed value is the double itself.
        assert_eq!(*u, expected);
        assert_relative_eq!(u.norm(), 1.0, epsilon = 1e-15);
    }

    // Inertial: needs the quaternion columns.
    let e = run_los(&calib, &p, Frame::Inertial, &mut Vec::new()).unwrap_err();
    let LosError::Input(fe) = e else { panic!() };
    assert!(
        fe.to_string().contains("inertial frame needs the attitude"),
        "{fe}"
    );
    assert_eq!(fe.line, Some(1));

    let q = [0.1, 0.7, -0.5, 0.3];
    let n = q.iter().map(|v: &f64| v * v).sum::<f64>().sqrt();
    let q = q.map(|v| v / n);
    let text = format!(
        "s,l,q0,q1,q2,q3\n10,20,{},{},{},{}\n",
        q[0], q[1], q[2], q[3]
    );
    let p2 = write_text(dir.path(), "pixels_q.csv", &text);
    let mut out = Vec::new();
    run_los(&calib, &p2, Frame::Inertial, &mut out).unwrap();
    let rows = parse_los(&String::from_utf8(out).unwrap());
    let att = Attitude::new(q);
    assert_eq!(rows[0].2, calib.line_of_sight_inertial(10.0, 20.0, &att));
    assert!((att.matrix() * rows[0].2 - calib.line_of_sight_adcs(10.0, 20.0)).norm() < 1e-15);
    // The ADCS frame ignores the quaternions.
    let mut out = Vec::new();
    run_los(&calib, &p2, Frame::Adcs, &mut out).unwrap();
    assert_eq!(
        parse_los(&String::from_utf8(out).unwrap())[0].2,
        calib.line_of_sight_adcs(10.0, 20.0)
    );
    assert_eq!(
        read_pixels(&calib, &p2, Frame::Inertial).unwrap()[0].q,
        Some(q)
    );
}

#[test]
fn los_query_bad_input_is_located() {
    let dir = tmp();
    let calib = calibration(Box::new(Pinhole::new(det(), 2100.0, 0.0, 0.0)));
    type Case<'a> = (&'a str, u64, Option<(usize, &'a str)>);
    let cases: [Case; 5] = [
        ("s,l\n1,2\n3,x\n", 3, Some((2, "l"))),
        ("s,l\n1,2\n3,4,5\n", 3, None),
        ("s,l\n1,2\n600,4\n", 3, Some((1, "s"))),
        ("s,l,q0,q1,q2,q3\n1,2,1.1,0,0,0\n", 2, Some((3, "q0"))),
        ("s,l,q0,q1,q2,q3\n1,2,1,0,0,inf\n", 2, Some((6, "q3"))),
    ];
    for (text, line, col) in cases {
        let p = write_text(dir.path(), "pixels.csv", text);
        let frame = if text.contains("q0") {
            Frame::Inertial
        } else {
            Frame::Adcs
        };
        let e = read_pixels(&calib, &p, frame).unwrap_err();
        assert_at(&e, line, col);
    }
    let p = write_text(dir.path(), "pixels.csv", "x,y\n1,2\n");
    let e = read_pixels(&calib, &p, Frame::Adcs).unwrap_err();
    // The pixels header, not the observation file's (a different file, docs/spec.md §8.5).
    assert!(
        matches!(&e.kind, FileErrorKind::Invalid(m)
            if m.contains("missing column(s) `s`, `l`") && m.contains("pixels file is `s,l`")),
        "{e}"
    );
}

#[test]
fn frame_names_parse() {
    assert_eq!("adcs".parse::<Frame>(), Ok(Frame::Adcs));
    assert_eq!("inertial".parse::<Frame>(), Ok(Frame::Inertial));
    assert!("body".parse::<Frame>().is_err());
}
