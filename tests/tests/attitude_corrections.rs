//! The per-image attitude corrections recovered after a calibration with the attitude term
//! (docs/spec.md §11.1, §8.7) against the simulation's true attitude errors: their formal σ
//! describe their scatter about the truth, and they follow the truth closely when the
//! attitude noise dominates the centroid noise.

use nalgebra::Vector3;
use navcal_estimator::SliceSource;
use navcal_models::problems::AttitudeCorrection;
use navcal_pipeline::{self as pipeline, starting_camera, CalibrateConfig};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn recovered_attitude_corrections_match_the_true_attitude_errors() {
    // The paper's scenario: 0.3 px of centroid noise (0.62") against 3" of attitude noise
    // per axis and image.
    let mut sc = Scenario::paper();
    sc.images = 500;
    sc.catalog.count = 600_000;
    sc.check.images = 5;
    let cat = sc.catalog.build().unwrap();
    let sim = simulate(&sc, &cat).unwrap();
    let truth = &sim.truth;
    let obs = sim.calibration_observations();

    let mut cfg = CalibrateConfig::paper();
    cfg.centroid_sigma_px = Some(sc.noise.centroid_sigma_px);
    cfg.attitude_sigma_arcsec = Some(sc.noise.attitude_sigma_arcsec);
    let start = starting_camera(truth.ground.model().as_ref(), cfg.model).unwrap();
    let mut got: Vec<AttitudeCorrection> = Vec::new();
    let mut sink = |c: &AttitudeCorrection| {
        got.push(*c);
        Ok(())
    };
    let run = pipeline::calibrate_resumable_threads(
        &truth.ground.mounting(),
        start.as_ref(),
        SliceSource::new(&obs),
        &cfg,
        1,
        None,
        &mut |_| Ok(()),
        Some(&mut sink),
    )
    .unwrap();
    assert!(run.summary.failure().is_none());

    // One correction per image that has stars, in order, with its rows.
    let images: std::collections::BTreeSet<u64> = obs.iter().map(|o| o.image).collect();
    assert_eq!(got.len(), images.len());
    assert!(got.len() >= 300, "{} images", got.len());
    assert_eq!(got.iter().map(|c| c.rows).sum::<u64>(), obs.len() as u64);
    assert!(got.windows(2).all(|w| w[0].image < w[1].image));

    // A narrow field sees rotations across the boresight well and the roll about it hardly
    // at all (its posterior σ stays near the prior's 3"): judge those apart too.
    let boresight = truth.true_mounting().matrix().transpose() * Vector3::z();
    let mut z2 = 0.0;
    let (mut est, mut tru) = (Vec::new(), Vec::new());
    let (mut est_across, mut tru_across) = (Vec::new(), Vec::new());
    let (mut before, mut after) = (0.0, 0.0);
    for c in &got {
        let t = truth.attitude_errors_arcsec[c.image as usize];
        for ((&e, &sd), &tk) in c.correction_arcsec.iter().zip(&c.sigma_arcsec).zip(&t) {
            assert!(sd > 0.0 && sd <= 3.0 + 1e-9);
            z2 += ((e - tk) / sd).powi(2);
            est.push(e);
            tru.push(tk);
        }
        let across = |v: [f64; 3]| {
            let v = Vector3::from(v);
            v - boresight * boresight.dot(&v)
        };
        let (e, t) = (across(c.correction_arcsec), across(t));
        est_across.extend(e.iter());
        tru_across.extend(t.iter());
        // The corrected attitude is closer to the true one than the reported one was.
        let a_true = truth.true_attitude(c.image).unwrap();
        let reported = obs.iter().find(|o| o.image == c.image).unwrap().attitude;
        before += reported.angle_to(&a_true).powi(2);
        after += c.corrected.angle_to(&a_true).powi(2);
        let norm: f64 = c.corrected.q.iter().map(|v| v * v).sum();
        assert!((norm - 1.0).abs() < 1e-12);
        // Same sign as the reported quaternion.
        let dot: f64 = (0..4).map(|k| c.corrected.q[k] * reported.q[k]).sum();
        assert!(dot > 0.0);
    }
    let n = est.len() as f64;
    let rms_z = (z2 / n).sqrt();
    let r = correlation(&est, &tru);
    let r_across = correlation(&est_across, &tru_across);
    let arcsec = 180.0 * 3600.0 / std::f64::consts::PI;
    let (rms_before, rms_after) = (
        (before / got.len() as f64).sqrt() * arcsec,
        (after / got.len() as f64).sqrt() * arcsec,
    );
    eprintln!(
        "attitude corrections: {} images, RMS of (est − true)/σ {rms_z:.3}, correlation {r:.3} (across the boresight {r_across:.3}), attitude error RMS {rms_before:.3}\" → {rms_after:.3}\"",
        got.len()
    );
    assert!((0.8..1.25).contains(&rms_z), "normalised error RMS {rms_z}");
    assert!(
        r > 0.75,
        "correlation of estimated and true corrections {r}"
    );
    assert!(
        r_across > 0.95,
        "correlation across the boresight {r_across}"
    );
    // What is left is mostly the roll about the boresight (≈ 3", one axis of the prior).
    assert!(rms_after < 0.7 * rms_before, "{rms_before} → {rms_after}");
}
