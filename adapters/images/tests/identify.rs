//! Star identification on a seeded synthetic batch (docs/spec.md §14.4), no images needed:
//! the paper's scenario (0.29° field, ~5 stars an image, the synthetic Tycho-2-like catalog),
//! detections from the simulation's true projection with its 0.3 px centroid noise and 3"
//! attitude noise, 3 % of the stars missing and a false detection in ~30 % of the images.
//!
//! (a) the camera file's mounting 0.5° off: ≥ 99.5 % of the detections with SNR ≥ 10
//! identified correctly, ≤ 0.1 % wrong; (b) each image's attitude 0.5° off: ≥ 99 % in the
//! images with ≥ 4 such detections, ≤ 0.1 % wrong, every image with fewer reported
//! unidentified; (c) the common rotation found within a stated tolerance of the true one.

use std::sync::OnceLock;

use nalgebra::{Matrix3, Rotation3, Vector3};
use navcal_catalogs::SyntheticCatalog;
use navcal_images::identify::output::{write_observation_file, write_report, REPORT_HEADER};
use navcal_images::identify::{
    identify, CorrectionSource, Detection, Identification, IdentifyOptions, ImageInput,
    ImageStatus, PriorMode,
};
use navcal_io::camera_file::CameraFile;
use navcal_io::observations::csv::ObservationFile;
use navcal_models::frames::{exp_so3, Attitude};
use navcal_models::Mounting;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{simulate, Simulation};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);
const IMAGES: usize = 600;

fn catalog() -> &'static SyntheticCatalog {
    static C: OnceLock<SyntheticCatalog> = OnceLock::new();
    C.get_or_init(|| Scenario::default().catalog.build().unwrap())
}

fn simulation() -> &'static Simulation {
    static S: OnceLock<Simulation> = OnceLock::new();
    S.get_or_init(|| {
        let sc = Scenario {
            images: IMAGES,
            check: navcal_sim::scenario::CheckSection { images: 1 },
            ..Scenario::default()
        };
        simulate(&sc, catalog()).unwrap()
    })
}

/// Instrumental flux of a star of magnitude `mag` (zero point 20), 5 % scatter.
fn flux_of(mag: f64, rng: &mut ChaCha8Rng) -> f64 {
    let n: f64 = rng.sample(StandardNormal);
    10f64.powf(-0.4 * (mag - 20.0)) * (0.05 * n).exp()
}

/// SNR of a star of magnitude `mag`: 12 at the catalog limit, ×2.5^(½) per magnitude.
fn snr_of(mag: f64) -> f64 {
    12.0 * 10f64.powf(-0.2 * (mag - 12.0))
}

/// The batch: per image its telemetry attitude and detections, and each detection's true
/// star (None for a false detection).
struct Batch {
    images: Vec<ImageInput>,
    truth: Vec<Vec<Option<u64>>>,
}

fn batch(seed: u64) -> Batch {
    let sim = simulation();
    let d = sim.truth.ground.detector;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut images = Vec::with_capacity(IMAGES);
    let mut truth = Vec::with_capacity(IMAGES);
    for k in 0..IMAGES {
        let a_true = Attitude::new(sim.truth.calibration_attitudes[k]).matrix();
        let eps = Vector3::from(sim.truth.attitude_errors_arcsec[k]) * ARCSEC;
        let q = Attitude::from_matrix(&(exp_so3(&(-eps)) * a_true)).q;
        let mut dets = Vec::new();
        let mut ids = Vec::new();
        for r in sim.calibration.iter().filter(|r| r.image == k as u64) {
            if rng.gen::<f64>() < 0.03 {
                continue;
            }
            dets.push(Detection {
                image: k as u64,
                s: r.s,
                l: r.l,
                sigma_s: 0.3,
                sigma_l: 0.3,
                flux: flux_of(r.mag, &mut rng),
                snr: snr_of(r.mag),
                flags: 0,
            });
            ids.push(Some(r.star_id));
        }
        if rng.gen::<f64>() < 0.3 {
            dets.push(Detection {
                image: k as u64,
                s: rng.gen_range(0.0..(d.width - 1) as f64),
                l: rng.gen_range(0.0..(d.height - 1) as f64),
                sigma_s: 0.5,
                sigma_l: 0.5,
                flux: flux_of(12.5, &mut rng),
                snr: 6.0,
                flags: 0,
            });
            ids.push(None);
        }
        images.push(ImageInput {
            image: k as u64,
            file: format!("img{k:04}.fits"),
            q,
            detections: dets,
        });
        truth.push(ids);
    }
    Batch { images, truth }
}

/// Correct / wrong counts over detections with SNR ≥ 10 in the images `count_image` selects,
/// and wrong identities over every pairing.
struct Rates {
    eligible: usize,
    correct: usize,
    wrong: usize,
    identified: usize,
}

fn rates(b: &Batch, id: &Identification, count_image: impl Fn(usize) -> bool) -> Rates {
    let mut r = Rates {
        eligible: 0,
        correct: 0,
        wrong: 0,
        identified: 0,
    };
    for (k, res) in id.images.iter().enumerate() {
        let identified = matches!(res.status, ImageStatus::Identified(_));
        let star_of = |i: usize| {
            identified
                .then(|| res.pairings.iter().find(|p| p.detection == i))
                .flatten()
                .map(|p| p.star.id)
        };
        for (i, det) in b.images[k].detections.iter().enumerate() {
            let got = star_of(i);
            if got.is_some() {
                r.identified += 1;
                if got != b.truth[k][i] {
                    r.wrong += 1;
                }
            }
            if det.snr >= 10.0 && b.truth[k][i].is_some() && count_image(k) {
                r.eligible += 1;
                if got == b.truth[k][i] {
                    r.correct += 1;
                }
            }
        }
    }
    r
}

fn rotation_angle(r: &Matrix3<f64>) -> f64 {
    Rotation3::from_matrix_unchecked(*r).angle()
}

/// Tilt (about camera x, y) and roll (about the boresight z) of the rotation `a bᵀ`, arcsec.
fn tilt_roll(a: &Matrix3<f64>, b: &Matrix3<f64>) -> (f64, f64) {
    let e = Rotation3::from_matrix_unchecked(a * b.transpose()).scaled_axis() / ARCSEC;
    (e.xy().norm(), e.z.abs())
}

/// The ground camera with its mounting turned by 0.5° about a fixed oblique axis; returns
/// the camera and the true camera-frame correction `M_true M_badᵀ`.
fn camera_off(internal_truth: bool) -> (CameraFile, Matrix3<f64>) {
    let sim = simulation();
    let mut cam = sim.truth.ground.camera_file();
    if internal_truth {
        cam.internal = Box::new(sim.truth.true_camera.clone());
    }
    let axis = Vector3::new(1.0, -0.7, 0.3).normalize();
    let bad = exp_so3(&(axis * 0.5f64.to_radians())) * cam.mounting.matrix();
    cam.mounting = Mounting::from_matrix(&bad).unwrap();
    let r_true = sim.truth.true_mounting().matrix() * cam.mounting.matrix().transpose();
    (cam, r_true)
}

#[test]
fn mounting_half_a_degree_off_is_found_and_every_image_identified() {
    let b = batch(11);
    let (cam, r_true) = camera_off(false);
    let t = std::time::Instant::now();
    let id = identify(&cam, catalog(), &b.images, &IdentifyOptions::default()).unwrap();
    let elapsed = t.elapsed();
    let common = id
        .common
        .as_ref()
        .expect("auto finds the common correction");
    let (tilt, roll) = tilt_roll(&common.rotation, &r_true);
    let r = rates(&b, &id, |_| true);
    let correct = r.correct as f64 / r.eligible as f64;
    let wrong = r.wrong as f64 / r.identified as f64;
    let per_image = id
        .images
        .iter()
        .filter(|x| x.status == ImageStatus::Identified(CorrectionSource::PerImage))
        .count();
    eprintln!(
        "common: tilt {tilt:.2}\", roll {roll:.2}\" off the true rotation ({} of {} solved images agree); \
correct {}/{} = {:.4}, wrong {}/{} = {:.5}; {} images per-image; zero point {:?}, {} rejected by \
magnitude; {elapsed:?}",
        common.images_agreeing,
        common.images_solved,
        r.correct,
        r.eligible,
        correct,
        r.wrong,
        r.identified,
        wrong,
        per_image,
        id.zero_point,
        id.rejected_by_magnitude
    );
    // The tilt found absorbs the ground model's principal point error, (−3, 2) px = 7.4",
    // and the mean attitude noise; the roll about the boresight is fixed by ~3000 stars of
    // 0.3 px noise at ~210 px from the centre: σ ≈ 0.3/(210·√3000) rad ≈ 5".
    assert!(tilt < 12.0, "common tilt {tilt}\" from the truth");
    assert!(roll < 16.0, "common roll {roll}\" from the truth");
    assert!(correct >= 0.995, "correct {correct}");
    assert!(wrong <= 0.001, "wrong {wrong}");
    // Images with one or two stars are identified too.
    let small = id
        .images
        .iter()
        .zip(&b.images)
        .filter(|(x, i)| {
            (1..=2).contains(&i.detections.len()) && matches!(x.status, ImageStatus::Identified(_))
        })
        .count();
    let small_all = b
        .images
        .iter()
        .filter(|i| (1..=2).contains(&i.detections.len()))
        .count();
    eprintln!("images with 1–2 detections: {small} of {small_all} identified");
    assert!(small > 20, "{small} images with 1–2 detections identified");
}

#[test]
fn common_rotation_matches_the_true_mounting_error() {
    // With the true internal model the only difference between prediction and observation
    // is the mounting error (and the 3" attitude noise, averaged over the batch).
    let b = batch(12);
    let (cam, r_true) = camera_off(true);
    let opts = IdentifyOptions {
        mode: PriorMode::Common,
        ..IdentifyOptions::default()
    };
    let id = identify(&cam, catalog(), &b.images, &opts).unwrap();
    let common = id.common.as_ref().unwrap();
    let (tilt, roll) = tilt_roll(&common.rotation, &r_true);
    let total = rotation_angle(&r_true) / ARCSEC;
    eprintln!("true correction {total:.1}\", found within tilt {tilt:.3}\", roll {roll:.3}\"");
    assert!((total - 1800.0).abs() < 60.0, "{total}");
    // Tilt: the mean attitude noise, 3"/√440 per axis; roll: σ ≈ 5" as above (3σ).
    assert!(tilt < 1.0, "common tilt {tilt}\" from the truth");
    assert!(roll < 16.0, "common roll {roll}\" from the truth");
}

#[test]
fn attitudes_half_a_degree_off_are_corrected_image_by_image() {
    let mut b = batch(13);
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    for img in &mut b.images {
        let axis = Vector3::new(
            rng.sample::<f64, _>(StandardNormal),
            rng.sample(StandardNormal),
            rng.sample(StandardNormal),
        )
        .normalize();
        let delta = axis * 0.5f64.to_radians();
        let a = Attitude::new(img.q).matrix();
        img.q = Attitude::from_matrix(&(exp_so3(&delta) * a)).q;
    }
    let cam = simulation().truth.ground.camera_file();
    for mode in [PriorMode::PerImage, PriorMode::Auto] {
        let opts = IdentifyOptions {
            mode,
            ..IdentifyOptions::default()
        };
        let id = identify(&cam, catalog(), &b.images, &opts).unwrap();
        assert!(id.common.is_none(), "{mode:?}: no common correction");
        let rich = |k: usize| {
            b.images[k]
                .detections
                .iter()
                .zip(&b.truth[k])
                .filter(|(d, t)| d.snr >= 10.0 && t.is_some())
                .count()
                >= 4
        };
        let r = rates(&b, &id, rich);
        let correct = r.correct as f64 / r.eligible as f64;
        let wrong = r.wrong as f64 / r.identified.max(1) as f64;
        // Every image with fewer than four detections is unidentified, never guessed.
        let guessed = id
            .images
            .iter()
            .zip(&b.images)
            .filter(|(x, i)| {
                i.detections.len() < 4 && matches!(x.status, ImageStatus::Identified(_))
            })
            .count();
        let few = b.images.iter().filter(|i| i.detections.len() < 4).count();
        // The correction found is the rotation from the prior to the truth, in the camera
        // frame `M_true A_true A_priorᵀ M_groundᵀ` (the 0.5° and the ground mounting's 20");
        // its tilt is fixed to arcseconds (principal point error 7.4" included), its roll about
        // the boresight only weakly in a 0.29° field.
        let sim = simulation();
        let m = cam.mounting.matrix();
        let mut tilt_err: Vec<f64> = id
            .images
            .iter()
            .enumerate()
            .filter(|(_, x)| matches!(x.status, ImageStatus::Identified(_)))
            .map(|(k, x)| {
                let a_true = Attitude::new(sim.truth.calibration_attitudes[k]).matrix();
                let a_prior = Attitude::new(b.images[k].q).matrix();
                let expect = sim.truth.true_mounting().matrix()
                    * a_true
                    * a_prior.transpose()
                    * m.transpose();
                let found = m * exp_so3(&x.correction.unwrap()) * m.transpose();
                tilt_roll(&found, &expect).0
            })
            .collect();
        tilt_err.sort_by(f64::total_cmp);
        let median_tilt = tilt_err[tilt_err.len() / 2];
        eprintln!(
            "{mode:?}: correct {}/{} = {:.4} in images with >= 4 stars, wrong {}/{} = {:.5}; \
{} identified images, {few} with < 4 detections, {guessed} of them identified; \
median tilt error of the correction {median_tilt:.2}\"",
            r.correct,
            r.eligible,
            correct,
            r.wrong,
            r.identified,
            wrong,
            id.identified_images()
        );
        assert!(correct >= 0.99, "{mode:?}: correct {correct}");
        assert!(wrong <= 0.001, "{mode:?}: wrong {wrong}");
        assert_eq!(guessed, 0, "{mode:?}");
        assert!(few > 50, "the batch has images with too few stars ({few})");
        assert!(
            median_tilt < 12.0,
            "{mode:?}: median tilt error {median_tilt}\""
        );
    }
}

#[test]
fn outputs_round_trip_through_the_observation_reader() {
    let b = batch(14);
    let (cam, _) = camera_off(false);
    let images = &b.images[..120];
    let id = identify(&cam, catalog(), images, &IdentifyOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let obs = dir.path().join("obs.csv");
    let report = dir.path().join("report.csv");
    let n = write_observation_file(&obs, images, &id).unwrap();
    write_report(&report, &id).unwrap();
    assert_eq!(n, id.matched());
    let rows = ObservationFile::open(&obs, cam.detector)
        .unwrap()
        .read_rows()
        .unwrap();
    assert_eq!(rows.len(), n);
    for row in &rows {
        let img = images.iter().find(|i| i.image == row.image).unwrap();
        // The telemetry attitude as given, the detection's centroid and σ.
        assert_eq!(row.q, img.q);
        let det = img
            .detections
            .iter()
            .find(|d| d.s == row.s && d.l == row.l)
            .unwrap();
        assert_eq!(row.centroid_sigma_px, Some([det.sigma_s, det.sigma_l]));
        assert!(row.star_id.is_some() && row.mag.is_some());
    }
    let text = std::fs::read_to_string(&report).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(REPORT_HEADER));
    let body: Vec<&str> = lines.collect();
    assert_eq!(body.len(), images.len());
    for (line, r) in body.iter().zip(&id.images) {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 14, "{line}");
        assert_eq!(f[3].parse::<usize>().unwrap(), r.matched());
        let identified = matches!(r.status, ImageStatus::Identified(_));
        assert_eq!(
            f[12],
            if identified {
                "identified"
            } else {
                "unidentified"
            }
        );
        if identified {
            // The correction as found, in arcsec to 3 decimals; about the 0.5° common error
            // (each image's tilt refitted to its own stars: its attitude noise, arcseconds).
            let total: f64 = f[9].parse().unwrap();
            let expect = r.correction.unwrap().norm() / ARCSEC;
            assert!((total - expect).abs() <= 5e-4, "{line}");
            assert!((total - 1800.0).abs() < 60.0, "{line}");
        }
    }
}
