//! Simulation (docs/spec.md §7), scenario file and evaluation metrics (docs/spec.md §6).

use std::sync::OnceLock;

use approx::assert_relative_eq;
use std::collections::HashMap;

use nalgebra::Vector3;
use navcal_catalogs::{Catalog, SyntheticCatalog};
use navcal_io::observations::csv::read_all;
use navcal_io::observations::writer::write_observations;
use navcal_models::frames::{exp_so3, paper_detector};
use navcal_models::{Attitude, CameraModel, Mounting, Pinhole, StrictCamera};
use navcal_sim::evaluate::{
    accuracy_image_counts, angle_between, check_star_errors, check_stars, focal_plane_map,
    nominal_ifov_rad, write_accuracy_csv, AccuracyPoint, ARCSEC_PER_RAD,
};
use navcal_sim::scenario::{GroundInternal, Scenario, ScenarioError};
use navcal_sim::simulate::{
    obs_rows, sequence_attitudes, simulate, to_observations, SimRow, Simulation, Truth,
};

const ARCSEC: f64 = 1.0 / ARCSEC_PER_RAD;

fn catalog() -> &'static SyntheticCatalog {
    static CAT: OnceLock<SyntheticCatalog> = OnceLock::new();
    CAT.get_or_init(|| {
        let t = std::time::Instant::now();
        let c = Scenario::paper().catalog.build().unwrap();
        eprintln!("catalog of {} stars built in {:.2?}", c.len(), t.elapsed());
        c
    })
}

/// The paper's setup, as simulated once for several tests.
fn paper() -> &'static Simulation {
    static SIM: OnceLock<Simulation> = OnceLock::new();
    SIM.get_or_init(|| {
        let cat = catalog();
        let t = std::time::Instant::now();
        let sim = simulate(&Scenario::paper(), cat).unwrap();
        eprintln!(
            "paper simulation (1000 + 100 images) in {:.2?}",
            t.elapsed()
        );
        sim
    })
}

fn noise_free(images: usize) -> Scenario {
    let mut s = Scenario::paper();
    s.images = images;
    s.noise.centroid_sigma_px = 0.0;
    s.noise.attitude_sigma_arcsec = 0.0;
    s
}

/// True centroid of a row: its apparent star through the true mounting, the TRUE attitude
/// and the true strict model.
fn true_centroid(truth: &Truth, a_true: &Attitude, row: &SimRow) -> (f64, f64) {
    let u = truth.true_mounting().matrix() * a_true.matrix() * row.apparent_direction();
    let p = truth.true_camera.project(&u).unwrap();
    (p.x, p.y)
}

fn std_dev(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, var.sqrt())
}

// ---------------------------------------------------------------------------------------
// Scenario file.

#[test]
fn defaults_are_the_papers_setup() {
    let s = Scenario::paper();
    assert_eq!(s.true_camera(), StrictCamera::paper_truth());
    assert_eq!(
        s.true_mounting(),
        Mounting::from_degrees(30.004, 20.005, 14.997)
    );
    let g = s.ground_camera();
    assert_eq!(g.mounting(), Mounting::from_degrees(30.0, 20.0, 15.0));
    assert_eq!(
        g.internal,
        GroundInternal::Pinhole {
            focal_mm: 2100.0,
            x0_px: 0.0,
            y0_px: 0.0
        }
    );
    assert_eq!((s.images, s.check.images), (1000, 100));
    assert_eq!(s.noise.centroid_sigma_px, 0.3);
    assert_eq!(s.noise.attitude_sigma_arcsec, 3.0);
    assert_eq!((s.catalog.count, s.catalog.mag_limit), (2_500_000, 12.0));
    // An empty file is the paper's setup.
    assert_eq!(Scenario::from_toml_str("", "empty").unwrap(), s);
    // Paper IFOV: 21 µm / 2100 mm = 1e-5 rad = 2.0626".
    assert_relative_eq!(g.ifov_rad() * ARCSEC_PER_RAD, 2.062_648, epsilon = 1e-6);
    assert_relative_eq!(
        nominal_ifov_rad(0.021, 2100.0) * ARCSEC_PER_RAD,
        2.0626,
        epsilon = 1e-4
    );
}

#[test]
fn scenario_toml_round_trips_and_rejects_bad_input() {
    let mut s = Scenario::paper();
    s.seed = 77;
    s.images = 12;
    s.velocity_kms = Some([10.0, -20.0, 5.5]);
    s.wrong_star_fraction = 0.05;
    s.ground.internal = GroundInternal::Strict {
        focal_mm: 2101.0,
        x0_px: 0.5,
        y0_px: -0.5,
        phi_deg: 0.0,
        omega_deg: 0.0,
        kappa_deg: 0.0,
        scale: 1.0,
        k1: 0.0,
        p1: 0.0,
        p2: 0.0,
    };
    let text = s.to_toml_string();
    assert_eq!(Scenario::from_toml_str(&text, "rt").unwrap(), s);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("scenario.toml");
    s.write(&path).unwrap();
    assert_eq!(Scenario::read(&path).unwrap(), s);

    // Partial tables keep the other defaults.
    let p = Scenario::from_toml_str("images = 5\n[noise]\ncentroid_sigma_px = 0.1\n", "p").unwrap();
    assert_eq!(p.images, 5);
    assert_eq!(p.noise.centroid_sigma_px, 0.1);
    assert_eq!(p.noise.attitude_sigma_arcsec, 3.0);

    for (bad, needle) in [
        ("imagez = 3", "imagez"),
        ("[noise]\ncentroid_sigma = 0.3", "centroid_sigma"),
        ("[camera.truth]\nfocal = 2095", "focal"),
        (
            "[ground.internal]\nmodel = \"pinhole\"\nfocal_mm = 2100\nx0_px = 0\ny0_px = 0\nk1 = 0",
            "k1",
        ),
        ("[ground.internal]\nmodel = \"fisheye\"", "fisheye"),
        ("[camera.mounting]\npitch_deg = 30.0", "roll_deg"),
        ("seed = -1", "seed"),
    ] {
        let err = Scenario::from_toml_str(bad, "bad.toml")
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("bad.toml") && err.contains(needle),
            "{bad:?}: {err}"
        );
    }
    for (bad, key) in [
        ("[noise]\ncentroid_sigma_px = -1", "noise.centroid_sigma_px"),
        ("wrong_star_fraction = 1.5", "wrong_star_fraction"),
        (
            "[attitude]\naxis_from_boresight_deg = 0",
            "attitude.axis_from_boresight_deg",
        ),
        ("velocity_kms = [400.0, 0.0, 0.0]", "velocity_kms"),
        ("[camera.truth]\nfocal_mm = -1.0", "camera.truth.focal_mm"),
        ("[camera.truth]\nscale = 0.0", "camera.truth.scale"),
        ("[catalog]\nmag_limit = nan", "catalog.mag_limit"),
    ] {
        match Scenario::from_toml_str(bad, "bad.toml") {
            // Reported at the file: `scenario `bad.toml`: invalid `KEY`: …`.
            Err(ScenarioError::Parse { path, message }) => {
                assert_eq!(path, "bad.toml");
                assert!(
                    message.starts_with(&format!("invalid `{key}`")),
                    "{bad}: {message}"
                );
            }
            other => panic!("{bad}: expected invalid {key}, got {other:?}"),
        }
    }
    let err = Scenario::read(&dir.path().join("missing.toml"))
        .unwrap_err()
        .to_string();
    assert!(err.contains("missing.toml"), "{err}");
}

// ---------------------------------------------------------------------------------------
// Simulation.

#[test]
fn same_seed_same_rows_different_seed_different_rows() {
    let mut s = Scenario::paper();
    s.images = 60;
    s.check.images = 10;
    let a = simulate(&s, catalog()).unwrap();
    let b = simulate(&s, catalog()).unwrap();
    assert_eq!(a.calibration, b.calibration);
    assert_eq!(a.check, b.check);
    assert_eq!(a.truth, b.truth);

    let mut s2 = s;
    s2.seed += 1;
    let c = simulate(&s2, catalog()).unwrap();
    assert_ne!(
        a.truth.attitude_errors_arcsec,
        c.truth.attitude_errors_arcsec
    );
    assert_ne!(a.check, c.check);
    // Same attitude sequence and stars, different noise: every common star's centroid
    // moves (noise decides which border stars stay, so the row sets differ slightly).
    let by_star: HashMap<(u64, u64), (f64, f64)> = c
        .calibration
        .iter()
        .map(|r| ((r.image, r.star_id), (r.s, r.l)))
        .collect();
    let mut common = 0;
    for r in &a.calibration {
        if let Some(&(s, l)) = by_star.get(&(r.image, r.star_id)) {
            assert!(s != r.s && l != r.l);
            assert!((s - r.s).abs() < 3.0 && (l - r.l).abs() < 3.0);
            common += 1;
        }
    }
    assert!(common as f64 > 0.9 * a.calibration.len() as f64, "{common}");

    // The first images of a longer run are the images of a shorter one, and the check set
    // does not depend on the number of calibration images.
    let mut longer = s;
    longer.images = 90;
    let d = simulate(&longer, catalog()).unwrap();
    assert_eq!(&d.calibration[..a.calibration.len()], &a.calibration[..]);
    assert_eq!(d.calibration[a.calibration.len()].image, 60);
    assert_eq!(d.check, a.check);
}

#[test]
fn paper_setup_has_about_five_stars_per_image_on_the_detector() {
    let sim = paper();
    let st = sim.truth.calibration_stats;
    // 2.5 M stars / 41 253 deg² = 60.6 per deg² over a 0.2935° × 0.2935° field → 5.2.
    eprintln!(
        "paper setup: calibration {st:?}, check {:?}",
        sim.truth.check_stats
    );
    assert_eq!(st.images, 1000);
    assert!((4.8..=5.7).contains(&st.mean_per_image), "{st:?}");
    assert!(st.max_per_image < 25, "{st:?}");
    let ck = sim.truth.check_stats;
    assert_eq!(ck.images, 100);
    assert!((4.0..=6.5).contains(&ck.mean_per_image), "{ck:?}");

    let d = paper_detector();
    for r in sim.calibration.iter().chain(&sim.check) {
        assert!(d.contains(r.s, r.l), "{r:?}");
        let n: f64 = r.q.iter().map(|v| v * v).sum();
        assert!((n - 1.0).abs() < 1e-12);
        assert!(r.mag <= 12.0);
        assert!(r.velocity_kms.is_none());
    }
    // Rows of an image are contiguous and images come in order.
    for w in sim.calibration.windows(2) {
        assert!(w[1].image >= w[0].image);
        if w[1].image == w[0].image {
            assert_eq!(w[1].q, w[0].q);
        }
    }
}

#[test]
fn boresight_moves_a_fifth_of_a_degree_per_image_and_stars_sweep_the_detector() {
    let s = Scenario::paper();
    let m = s.true_mounting().matrix();
    let att = sequence_attitudes(&s);
    let bore: Vec<Vector3<f64>> = att
        .iter()
        .map(|a| (m * a).transpose() * Vector3::z())
        .collect();
    // First image looks at the configured RA/Dec.
    let (ra, dec) = navcal_models::frames::ra_dec(&bore[0]);
    assert_relative_eq!(ra.to_degrees(), 60.0, epsilon = 1e-9);
    assert_relative_eq!(dec.to_degrees(), 20.0, epsilon = 1e-9);
    for w in bore.windows(2) {
        // Chord angle on a 70° cone: 2 asin(sin70° sin(θ/2)) ≈ 0.2°.
        assert_relative_eq!(
            angle_between(&w[0], &w[1]).to_degrees(),
            0.2,
            epsilon = 1e-5
        );
    }
    // Over the sequence the centroids fill every cell of a 4 × 4 split of the detector.
    let mut cells = [0usize; 16];
    for r in &paper().calibration {
        let i = ((r.s / 128.0) as usize).min(3) + 4 * ((r.l / 128.0) as usize).min(3);
        cells[i] += 1;
    }
    let n = paper().calibration.len() as f64;
    for c in cells {
        assert!((c as f64) > 0.6 * n / 16.0, "{cells:?}");
    }
}

#[test]
fn noise_free_simulation_reprojects_exactly_with_the_true_attitude() {
    let sim = simulate(&noise_free(300), catalog()).unwrap();
    let t = &sim.truth;
    assert!(sim.calibration.len() > 1000);
    let mut worst: f64 = 0.0;
    for r in &sim.calibration {
        let a = t.true_attitude(r.image).unwrap();
        // Noise-free: reported = true.
        assert_eq!(r.q, t.calibration_attitudes[r.image as usize]);
        let (s, l) = true_centroid(t, &a, r);
        worst = worst.max((s - r.s).abs()).max((l - r.l).abs());
    }
    eprintln!("noise-free reprojection: worst {worst:.2e} px");
    assert!(worst < 1e-9, "{worst}");
    // Check rows likewise reproject with their own (true) attitudes.
    for r in &sim.check {
        let a = Attitude::new(t.check_attitudes[r.image as usize]);
        let (s, l) = true_centroid(t, &a, r);
        assert!((s - r.s).abs() < 1e-9 && (l - r.l).abs() < 1e-9);
    }
}

#[test]
fn centroid_noise_is_three_tenths_of_a_pixel_per_axis() {
    let sim = paper();
    let t = &sim.truth;
    let mut ds = Vec::new();
    let mut dl = Vec::new();
    for r in &sim.calibration {
        let (s, l) = true_centroid(t, &t.true_attitude(r.image).unwrap(), r);
        ds.push(r.s - s);
        dl.push(r.l - l);
    }
    let (ms, ss) = std_dev(&ds);
    let (ml, sl) = std_dev(&dl);
    let n = ds.len() as f64;
    eprintln!("centroid noise over {n} stars: s {ms:.4} ± {ss:.4}, l {ml:.4} ± {sl:.4} px");
    // ~5000 samples: the std of the sample std is 1 %, of the mean 0.3/√n ≈ 0.004 px.
    for sd in [ss, sl] {
        assert!((sd - 0.3).abs() < 0.015, "{sd}");
    }
    for m in [ms, ml] {
        assert!(m.abs() < 4.0 * 0.3 / n.sqrt(), "{m}");
    }
    // Independence of the two axes.
    let corr = ds.iter().zip(&dl).map(|(a, b)| a * b).sum::<f64>() / (n * ss * sl);
    assert!(corr.abs() < 4.0 / n.sqrt(), "{corr}");
}

#[test]
fn attitude_noise_is_three_arcsec_per_axis_one_draw_per_image() {
    let mut s = Scenario::paper();
    s.images = 2000;
    s.check.images = 0;
    let sim = simulate(&s, catalog()).unwrap();
    let t = &sim.truth;
    let mut eps = [Vec::new(), Vec::new(), Vec::new()];
    let mut reported = vec![None; s.images];
    for r in &sim.calibration {
        reported[r.image as usize] = Some(r.q);
    }
    let mut checked = 0;
    for (k, q) in reported.iter().enumerate() {
        let Some(q) = q else { continue };
        // A_reported A_trueᵀ = exp(−[ε]×).
        let a_rep = Attitude::new(*q).matrix();
        let a_true = t.true_attitude(k as u64).unwrap().matrix();
        // For a rotation of angle θ, (R − Rᵀ)/2 = (sin θ/θ)[φ]×; at θ ~ 1e-5 rad the
        // vee of the antisymmetric part is φ to 1e-11 relative, and, unlike the angle from
        // the trace, keeps full precision.
        let r = a_rep * a_true.transpose();
        let w = 0.5 * (r - r.transpose());
        let e = -Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]) / ARCSEC;
        let recorded = Vector3::from(t.attitude_errors_arcsec[k]);
        assert!((e - recorded).norm() < 1e-7, "{e} vs {recorded}");
        checked += 1;
    }
    assert!(checked > 1900, "{checked} images with stars");
    // The recorded errors of all 2000 images: N(0, 3") per axis.
    for e in &t.attitude_errors_arcsec {
        for (axis, v) in e.iter().enumerate() {
            eps[axis].push(*v);
        }
    }
    for (axis, v) in eps.iter().enumerate() {
        let (m, sd) = std_dev(v);
        eprintln!("attitude noise axis {axis}: {m:.3} ± {sd:.3} arcsec");
        assert!((sd - 3.0).abs() < 0.3, "axis {axis}: {sd}");
        assert!(
            m.abs() < 4.0 * 3.0 / (v.len() as f64).sqrt(),
            "axis {axis}: {m}"
        );
    }
}

#[test]
fn aberrated_files_carry_velocity_and_reproject_with_the_apparent_direction() {
    let mut s = noise_free(100);
    s.velocity_kms = Some([25.0, -12.0, 8.0]);
    let sim = simulate(&s, catalog()).unwrap();
    let t = &sim.truth;
    let speed =
        (25.0f64 * 25.0 + 144.0 + 64.0).sqrt() / navcal_models::aberration::SPEED_OF_LIGHT_KMS;
    let mut max_shift: f64 = 0.0;
    for r in &sim.calibration {
        assert_eq!(r.velocity_kms, Some([25.0, -12.0, 8.0]));
        let (s_, l_) = true_centroid(t, &t.true_attitude(r.image).unwrap(), r);
        assert!((s_ - r.s).abs() < 1e-9 && (l_ - r.l).abs() < 1e-9);
        let shift = angle_between(&r.catalog_direction(), &r.apparent_direction());
        assert!(shift <= speed * (1.0 + 1e-9));
        max_shift = max_shift.max(shift);
    }
    // ~19" of aberration: rendering with the unaberrated catalog would be off by ~9 px.
    assert!(max_shift > 0.5 * speed, "{}", max_shift / ARCSEC);

    // Written and read back through the observation file: identical observations.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("obs.csv");
    write_observations(&path, &obs_rows(&sim.calibration)).unwrap();
    let back = read_all(&path, paper_detector()).unwrap();
    assert_eq!(back, to_observations(&sim.calibration));
}

#[test]
fn misidentified_stars_are_recorded_with_their_file_lines() {
    let mut s = noise_free(400);
    s.wrong_star_fraction = 0.1;
    s.check.images = 5;
    let sim = simulate(&s, catalog()).unwrap();
    let clean = simulate(&noise_free(400), catalog()).unwrap();
    let t = &sim.truth;
    let n = sim.calibration.len();
    let bad = &t.misidentified;
    let frac = bad.len() as f64 / n as f64;
    eprintln!("misidentified {} of {n} ({frac:.3})", bad.len());
    // Binomial(n ≈ 2000, 0.1): σ ≈ 0.007.
    assert!((frac - 0.1).abs() < 0.03, "{frac}");
    // Same centroids as without misidentification; only the named star changes.
    assert_eq!(n, clean.calibration.len());
    let mut is_bad = vec![false; n];
    for m in bad {
        is_bad[m.row] = true;
        assert_eq!(m.line, m.row as u64 + 2);
        let r = &sim.calibration[m.row];
        let c = &clean.calibration[m.row];
        assert_eq!(r.image, m.image);
        assert_eq!(c.star_id, m.true_star_id);
        assert_eq!(r.star_id, m.reported_star_id);
        assert_ne!(m.true_star_id, m.reported_star_id);
        assert_eq!((r.s, r.l), (c.s, c.l));
        let sep = angle_between(&r.catalog_direction(), &c.catalog_direction());
        assert!(sep > 0.0 && sep <= 1.0f64.to_radians() + 1e-12, "{sep}");
    }
    for (i, (r, c)) in sim.calibration.iter().zip(&clean.calibration).enumerate() {
        if !is_bad[i] {
            assert_eq!(r, c);
        }
    }
    assert_eq!(t.misidentified_lines().len(), bad.len());
}

#[test]
fn truth_round_trips_through_json() {
    let mut s = Scenario::paper();
    s.images = 20;
    s.check.images = 3;
    s.wrong_star_fraction = 0.2;
    let sim = simulate(&s, catalog()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("truth.json");
    sim.truth.write(&path).unwrap();
    let back = Truth::read(&path).unwrap();
    assert_eq!(back, sim.truth);
    let err = Truth::from_json_str("{\"true_camera\": 1}", "t.json")
        .unwrap_err()
        .to_string();
    assert!(err.contains("t.json"), "{err}");
    // The ground camera is a docs/spec.md §9 camera file.
    let cam = dir.path().join("camera.toml");
    back.ground.camera_file().write(&cam).unwrap();
    let file = navcal_io::camera_file::read_camera(&cam).unwrap();
    assert_eq!(file.mounting, back.ground.mounting());
    assert_eq!(file.internal.kind(), "pinhole");
}

#[test]
fn catalog_cone_returns_the_field_stars() {
    // Sanity of the cone radius the simulation uses: it covers the detector corners.
    let sim = paper();
    let cam = &sim.truth.true_camera;
    let corner = cam.line_of_sight(0.0, 0.0);
    let r = sim.truth.cone_radius_deg.to_radians();
    assert!(angle_between(&corner, &Vector3::z()) < r);
    assert!(r < 0.25f64.to_radians(), "{}", sim.truth.cone_radius_deg);
    assert_eq!(catalog().len(), 2_500_000);
}

// ---------------------------------------------------------------------------------------
// Evaluation.

#[test]
fn focal_plane_map_of_the_truth_is_zero_and_of_a_one_arcsec_tilt_is_one_arcsec() {
    let truth = StrictCamera::paper_truth();
    let m = Mounting::from_degrees(30.004, 20.005, 14.997);
    let ifov = nominal_ifov_rad(0.021, 2100.0);
    let map = focal_plane_map(&truth, &m, &truth, &m, ifov, 8).unwrap();
    assert_eq!(map.samples.len(), 65);
    assert_eq!(map.lines.len(), 65);
    assert_eq!(map.samples[64], 511.0);
    assert_eq!(map.lines[63], 504.0);
    assert_eq!(map.error_arcsec.len(), 65 * 65);
    assert!(map.error_arcsec.iter().all(|&e| e == 0.0));
    assert_eq!(map.stats.max_arcsec, 0.0);
    assert_relative_eq!(map.stats.ifov_arcsec, 2.062_648, epsilon = 1e-6);

    // Tilt the camera by 1" about its own x axis (perpendicular to the boresight).
    let tilted =
        Mounting::from_matrix(&(exp_so3(&Vector3::new(ARCSEC, 0.0, 0.0)) * m.matrix())).unwrap();
    let map = focal_plane_map(&truth, &tilted, &truth, &m, ifov, 8).unwrap();
    for &e in &map.error_arcsec {
        // |(R − I) u| for u within 0.21° of the boresight: 1" · sin(≥ 89.79°).
        assert!((e - 1.0).abs() < 1e-5, "{e}");
    }
    assert_relative_eq!(map.stats.mean_arcsec, 1.0, epsilon = 1e-5);
    assert_relative_eq!(map.stats.max_px, 1.0 / 2.062_648, epsilon = 1e-5);
    // The error is along the camera's y axis: a rotation about x moves the boresight in y.
    for (&dx, &dy) in map.dx_arcsec.iter().zip(&map.dy_arcsec) {
        assert!(
            dx.abs() < 1e-2 && (dy.abs() - 1.0).abs() < 1e-4,
            "{dx} {dy}"
        );
    }

    // A model on another detector is refused.
    let mut small = truth.clone();
    small.detector.width = 256;
    assert!(focal_plane_map(&small, &m, &truth, &m, ifov, 8).is_err());
    assert!(focal_plane_map(&truth, &m, &truth, &m, 0.0, 8).is_err());
}

#[test]
fn focal_plane_map_of_the_ground_camera_and_its_csv() {
    // Ground pinhole vs truth: f differs by 5 mm (0.24 %), so the edge error is
    // ≈ 0.0024 · 256 px ≈ 0.6 px plus the principal-point offset of √13 px ≈ 3.6 px.
    let truth = StrictCamera::paper_truth();
    let m = Mounting::from_degrees(30.004, 20.005, 14.997);
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let ifov = nominal_ifov_rad(0.021, 2100.0);
    let map = focal_plane_map(&ground, &m, &truth, &m, ifov, 8).unwrap();
    assert!(
        map.stats.max_px > 3.0 && map.stats.max_px < 5.5,
        "{:?}",
        map.stats
    );
    let n = map.error_arcsec.len() as f64;
    assert_relative_eq!(
        map.stats.rms_arcsec,
        (map.error_arcsec.iter().map(|e| e * e).sum::<f64>() / n).sqrt(),
        max_relative = 1e-12
    );
    assert!(
        map.stats.mean_arcsec <= map.stats.rms_arcsec
            && map.stats.rms_arcsec <= map.stats.max_arcsec
    );
    // Each node's error is the angle of the two ADCS lines of sight.
    let (i, j) = (3, 40);
    let (s, l) = (map.samples[i], map.lines[j]);
    let mt = m.matrix().transpose();
    let e = angle_between(
        &(mt * truth.line_of_sight(s, l)),
        &(mt * ground.line_of_sight(s, l)),
    );
    assert_relative_eq!(map.at(i, j), e * ARCSEC_PER_RAD, max_relative = 1e-12);

    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("map.csv");
    map.write_csv_file(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "s,l,error_arcsec,error_px,dx_arcsec,dy_arcsec"
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 65 * 65);
    let k = j * 65 + i;
    assert_eq!((rows[k][0], rows[k][1]), (s, l));
    assert_relative_eq!(rows[k][2], map.at(i, j), max_relative = 1e-8);
    assert_relative_eq!(
        rows[k][3],
        map.at(i, j) / map.stats.ifov_arcsec,
        max_relative = 1e-8
    );
}

#[test]
fn check_stars_of_the_truth_are_exact_and_of_a_tilt_are_the_tilt() {
    let sim = paper();
    let t = &sim.truth;
    let check = sim.check_observations();
    assert!(check.len() > 300);
    let stats = check_stars(&t.true_camera, &t.true_mounting(), &check).unwrap();
    eprintln!("check stars of the truth: {stats:?}");
    assert_eq!(stats.stars, check.len());
    assert!(stats.max_arcsec < 1e-6, "{stats:?}");

    let m = t.true_mounting();
    let tilted =
        Mounting::from_matrix(&(exp_so3(&Vector3::new(0.0, 2.0 * ARCSEC, 0.0)) * m.matrix()))
            .unwrap();
    let stats = check_stars(&t.true_camera, &tilted, &check).unwrap();
    assert!((stats.mean_arcsec - 2.0).abs() < 1e-4, "{stats:?}");
    assert!((stats.max_arcsec - 2.0).abs() < 1e-4, "{stats:?}");
    assert!(stats.mean_arcsec <= stats.rms_arcsec + 1e-15 && stats.rms_arcsec <= stats.max_arcsec);
    let e = check_star_errors(&t.true_camera, &tilted, &check);
    assert_eq!(e.len(), check.len());

    // The calibration rows, with noise, are off by the noise: centroid 0.3 px ≈ 0.6" per
    // axis plus attitude 3" per axis, so a few arcseconds on average.
    let cal = check_stars(&t.true_camera, &m, &sim.calibration_observations()).unwrap();
    assert!(cal.mean_arcsec > 1.0 && cal.mean_arcsec < 10.0, "{cal:?}");
    assert!(check_stars(&t.true_camera, &m, &[]).is_err());
}

#[test]
fn accuracy_points_and_image_counts() {
    assert_eq!(
        accuracy_image_counts(1000),
        vec![1, 2, 5, 10, 20, 50, 100, 200, 500, 1000]
    );
    assert_eq!(
        accuracy_image_counts(300),
        vec![1, 2, 5, 10, 20, 50, 100, 200, 300]
    );
    assert_eq!(accuracy_image_counts(1), vec![1]);
    assert_eq!(accuracy_image_counts(3), vec![1, 2, 3]);
    assert!(accuracy_image_counts(0).is_empty());
    let big = accuracy_image_counts(usize::MAX);
    assert_eq!(*big.last().unwrap(), usize::MAX);
    assert!(big.windows(2).all(|w| w[0] < w[1]));

    let truth = StrictCamera::paper_truth();
    let m = Mounting::from_degrees(30.004, 20.005, 14.997);
    let ground = Pinhole::new(paper_detector(), 2100.0, 0.0, 0.0);
    let map = focal_plane_map(&ground, &m, &truth, &m, nominal_ifov_rad(0.021, 2100.0), 8).unwrap();
    let check = paper().check_observations();
    let cs = check_stars(&ground, &m, &check).unwrap();
    let p = AccuracyPoint::new(10, &map.stats, &cs);
    assert_eq!(p.images, 10);
    assert_eq!(p.map_max_arcsec, map.stats.max_arcsec);
    assert_eq!(p.check_mean_arcsec, cs.mean_arcsec);
    let mut buf = Vec::new();
    write_accuracy_csv(&[p, p], &mut buf).unwrap();
    let text = String::from_utf8(buf).unwrap();
    assert_eq!(text.lines().count(), 3);
    assert!(text.starts_with("images,map_max_arcsec,"));
    let json = serde_json::to_string(&p).unwrap();
    assert_eq!(serde_json::from_str::<AccuracyPoint>(&json).unwrap(), p);
}

#[test]
fn a_camera_that_cannot_be_inverted_is_an_error_not_a_skipped_star() {
    // A radial "correction" so strong that the pixel → tangent map folds over inside the
    // field: the inverse has no solution near the border and projection must fail.
    let mut s = noise_free(30);
    s.camera.truth.k1 = 1e-5;
    match simulate(&s, catalog()) {
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains("cannot be projected"), "{msg}");
        }
        Ok(sim) => panic!(
            "expected a projection failure, got {} rows",
            sim.calibration.len()
        ),
    }
}
