//! A drifting camera end to end (docs/spec.md §15): a scenario with 200 µm/K of focal length
//! over ±10 K (0.04 px/K at the field edge of the paper's 2100 mm camera: 5 µm/K would be
//! below its noise) and an orbit-periodic mounting (20″, 15″, 10″ once per orbit) over 1500
//! images (17 orbits) is simulated,
//! its rows carry `t` and `temp_c`, the truth records the coefficients, and `calibrate`
//! with the camera file's dependence (the request path of `navcal calibrate`) recovers
//! every coefficient within 3 formal σ.

use std::sync::OnceLock;

use navcal_catalogs::SyntheticCatalog;
use navcal_estimator::SliceSource;
use navcal_io::calib_file::InputInfo;
use navcal_pipeline::request::{self, CalibrationRequest};
use navcal_sim::drift::DriftSection;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{simulate, Simulation};

fn catalog() -> &'static SyntheticCatalog {
    static C: OnceLock<SyntheticCatalog> = OnceLock::new();
    C.get_or_init(|| Scenario::paper().catalog.build().unwrap())
}

fn drifting(images: usize) -> Scenario {
    let mut s = Scenario::paper();
    s.images = images;
    s.check.images = 0;
    s.drift = Some(DriftSection {
        temp_amplitude_k: 10.0,
        focal_um_per_k: 200.0,
        mounting_amplitude_arcsec: [20.0, 15.0, 10.0],
        mounting_phase_deg: [30.0, -60.0, 120.0],
        ..DriftSection::default()
    });
    s
}

fn simulation() -> &'static Simulation {
    static S: OnceLock<Simulation> = OnceLock::new();
    S.get_or_init(|| simulate(&drifting(1500), catalog()).unwrap())
}

#[test]
fn the_simulation_writes_conditions_and_the_truth_its_coefficients() {
    let sim = simulation();
    let rows = &sim.calibration;
    // Image k at t = 60 k s; the temperature swings ±10 K about 20 °C.
    assert!(rows.iter().all(|r| r.t == Some(60.0 * r.image as f64)));
    let temps: Vec<f64> = rows.iter().map(|r| r.temp_c.unwrap()).collect();
    let (lo, hi) = temps
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &t| (a.min(t), b.max(t)));
    assert!(
        lo > 9.999 && lo < 10.1 && hi > 29.9 && hi < 30.001,
        "{lo} {hi}"
    );
    let truth = sim.truth.drift.as_ref().unwrap();
    let names: Vec<&str> = truth.coefficients.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "pitch.cos1",
            "pitch.sin1",
            "roll.cos1",
            "roll.sin1",
            "yaw.cos1",
            "yaw.sin1",
            "f.temp1"
        ]
    );
    // 20″ at phase 30°: cos term 20 cos 30°, sin term −20 sin 30°.
    let arcsec = |v: f64| v.to_degrees() * 3600.0;
    assert!((arcsec(truth.coefficients[0].1) - 20.0 * 30f64.to_radians().cos()).abs() < 1e-9);
    assert!((arcsec(truth.coefficients[1].1) + 10.0).abs() < 1e-9);
    assert_eq!(truth.coefficients[6].1, 0.2);
    // The truth file keeps it.
    let back =
        navcal_sim::simulate::Truth::from_json_str(&sim.truth.to_json_string(), "t").unwrap();
    assert_eq!(back.drift, sim.truth.drift);
}

#[test]
fn calibrating_with_the_dependence_recovers_every_coefficient_within_3_sigma() {
    let sim = simulation();
    let truth = sim.truth.drift.as_ref().unwrap();
    let mut camera = sim.truth.ground.camera_file();
    camera.dependence = truth.terms.clone();
    let obs = sim.calibration_observations();
    let req = CalibrationRequest {
        model: "strict".into(),
        scheme: "stepwise".into(),
        centroid_sigma_px: Some(0.3),
        attitude_sigma_arcsec: Some(3.0),
        threads: 1,
        ..CalibrationRequest::default()
    };
    let input = InputInfo {
        obs_file: "<drift>".into(),
        rows: obs.len() as u64,
        images: 1500,
        ..InputInfo::default()
    };
    let (calib, run) = request::run(&req, &camera, None, SliceSource::new(&obs), input).unwrap();
    let params = run.problem().parameters_owned();
    let sigma = navcal_pipeline::formal_std_devs(&run);
    let x = run.x();
    for (name, want) in &truth.coefficients {
        let i = params.iter().position(|p| &p.name == name).unwrap();
        let sd = sigma[i].unwrap_or_else(|| panic!("{name} has no σ"));
        let z = (x[i] - want) / sd;
        eprintln!("{name}: {:e} vs {want:e}, σ {sd:e}, z {z:+.2}", x[i]);
        assert!(z.abs() < 3.0, "{name}: {:e} vs {want:e} is {z:+.2} σ", x[i]);
        // And the data see the term: the pitch harmonics and the focal slope are each more
        // than 4 σ from zero, so a calibration that dropped them would fail above.
        if name.starts_with("pitch") || name == "f.temp1" {
            assert!(
                want.abs() > 4.0 * sd,
                "{name}: truth {want:e} is within 4 σ {sd:e} of 0"
            );
        }
    }
    // The JSON carries them, and evaluates the model there.
    let dep = calib.dependence.as_ref().unwrap();
    assert_eq!(dep.coefficients.len(), truth.coefficients.len());
    let text = calib.to_json_string().unwrap();
    let back = navcal_io::calib_file::Calibration::parse(&text, "calib.json").unwrap();
    assert_eq!(back.dependence, calib.dependence);
}

/// The tracker follows an orbit-periodic pitch (20″ once per orbit, the only drift) when
/// the attitude is known (no attitude noise, 0.05 px centroids): after one orbit of
/// start-up, over the remaining 16 orbits, its pitch is within 2.5″ RMS of the truth (an
/// eighth of the amplitude; 1.08″ measured), where the constant mounting is 14″ off (RMS of
/// a 20″ cosine).
#[test]
fn the_tracker_follows_an_orbit_periodic_mounting() {
    let mut s = drifting(1500);
    let d = s.drift.as_mut().unwrap();
    d.focal_um_per_k = 0.0;
    d.mounting_amplitude_arcsec = [20.0, 0.0, 0.0];
    s.noise.attitude_sigma_arcsec = 0.0;
    s.noise.centroid_sigma_px = 0.05;
    let sim = simulate(&s, catalog()).unwrap();
    let obs = sim.calibration_observations();
    let drift = s.drift.unwrap();
    let cfg = navcal_pipeline::track::TrackConfig {
        // Memory ≈ 2 images (2 min): the lag of an exponential filter on a once-per-orbit
        // term is about ωτ = 0.14 of its amplitude.
        lambda: 0.5,
        batch_images: 1,
        free: vec!["pitch".into()],
        centroid_sigma_px: Some(0.05),
        attitude_sigma_arcsec: None,
        ..Default::default()
    };
    let truth = sim.truth.true_mounting();
    let mut err2 = Vec::new();
    let units =
        navcal_pipeline::track::track(&truth, &sim.truth.true_camera, &obs, &cfg, &mut |p| {
            if p.t > drift.orbit_period_s {
                let at = navcal_models::dependence::Conditions {
                    t: Some(p.t),
                    temp_c: Some(drift.temperature(p.t)),
                };
                let want = drift.mounting(&truth, at).pitch.to_degrees();
                err2.push(((p.values[0] - want) * 3600.0).powi(2));
            }
            Ok(())
        })
        .unwrap();
    assert_eq!(units[0].field, "pitch_deg");
    let rms = (err2.iter().sum::<f64>() / err2.len() as f64).sqrt();
    eprintln!(
        "tracked pitch RMS error {rms:.3}\" over {} batches",
        err2.len()
    );
    assert!(err2.len() > 1250, "{}", err2.len());
    assert!(rms < 2.5, "tracked pitch RMS error {rms}\"");
}
