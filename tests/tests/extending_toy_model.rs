//! docs/extending.md made true: a camera model defined in one file with one registration
//! line (`toy/radial_pinhole.rs`) is a model like the built-in ones — the registry lists it,
//! `--model`/compare names parse to it, the camera file reads and writes it, the pipeline
//! calibrates it on simulated data, and its calibration JSON round-trips.

#[path = "toy/radial_pinhole.rs"]
mod radial_pinhole;

use navcal_estimator::{GaussNewton, SliceSource};
use navcal_io::calib_file::{Calibration, InputInfo};
use navcal_io::camera_file::CameraFile;
use navcal_lab::compare::model_by_name;
use navcal_models::camera::registry;
use navcal_models::CameraModel;
use navcal_pipeline::{calibrate, starting_camera, to_calibration, CalibrateConfig, ModelChoice};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;
use radial_pinhole::RadialPinhole;

const TOML: &str = r#"[detector]
width = 512
height = 512
pixel_pitch_mm = 0.021

[external]
pitch_deg = 30.0
roll_deg = 20.0
yaw_deg = 15.0

[internal]
model = "radial-pinhole"
focal_mm = 2100.0
x0_px = 0.5
y0_px = -0.25
k1 = 6e-8
"#;

#[test]
fn the_registry_and_the_names_know_the_toy_model() {
    let names: Vec<&str> = registry::kinds().iter().map(|k| k.name).collect();
    assert_eq!(names, ["pinhole", "polynomial", "radial-pinhole", "strict"]);
    let c = ModelChoice::from_cli("radial-pinhole", 3).unwrap();
    assert_eq!((c.name(), c.degree()), ("radial-pinhole", None));
    assert_eq!(model_by_name("radial-pinhole").unwrap(), c);
    assert_eq!(c.to_string(), "radial-pinhole");
    assert_eq!(
        registry::kind("radial-pinhole").unwrap().fields(),
        ["focal_mm", "x0_px", "y0_px", "k1"]
    );
}

#[test]
fn the_camera_file_reads_and_writes_the_toy_model() {
    let cam = CameraFile::parse(TOML, "camera.toml").unwrap();
    assert_eq!(cam.internal.kind(), "radial-pinhole");
    assert_eq!(cam.internal.values(), vec![0.5, -0.25, 2100.0, 6e-8]);
    let text = cam.to_toml_string().unwrap();
    assert!(
        text.ends_with(
            "[internal]\nmodel = \"radial-pinhole\"\nfocal_mm = 2100.0\nx0_px = 0.5\ny0_px = -0.25\nk1 = 6e-8\n"
        ),
        "{text}"
    );
    let back = CameraFile::parse(&text, "camera.toml").unwrap();
    assert_eq!(back.internal.values(), cam.internal.values());
    // Its keys are checked like a built-in model's.
    let e = CameraFile::parse(&TOML.replace("k1 =", "k2 ="), "camera.toml").unwrap_err();
    assert!(e.to_string().contains("unknown field `k2`"), "{e}");
    let e = CameraFile::parse(&TOML.replace("k1 = 6e-8\n", ""), "camera.toml").unwrap_err();
    assert!(e.to_string().contains("needs key `k1`"), "{e}");
}

#[test]
fn the_pipeline_calibrates_the_toy_model_and_its_json_round_trips() {
    // A strict truth the toy represents exactly: no rotation, unit scale, no tangential terms.
    let mut sc = Scenario::paper();
    sc.images = 60;
    sc.catalog.count = 600_000;
    sc.check.images = 2;
    sc.noise.centroid_sigma_px = 0.0;
    sc.noise.attitude_sigma_arcsec = 0.0;
    let t = &mut sc.camera.truth;
    (t.phi_deg, t.omega_deg, t.kappa_deg, t.scale, t.p1, t.p2) = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
    let truth = (t.x0_px, t.y0_px, t.focal_mm, t.k1);
    let cat = sc.catalog.build().unwrap();
    let sim = simulate(&sc, &cat).unwrap();
    let obs = sim.calibration_observations();

    let choice = ModelChoice::parse("radial-pinhole").unwrap();
    // Started from the ground pinhole (2100 mm, principal point at the centre) by the
    // toy's own rule: k1 = 0.
    let cam0 = starting_camera(sim.truth.ground.model().as_ref(), choice).unwrap();
    assert_eq!(cam0.values(), vec![0.0, 0.0, 2100.0, 0.0]);
    let mut cfg = CalibrateConfig::paper();
    cfg.model = choice;
    cfg.scheme = navcal_models::schemes::internal_only();
    cfg.solver = Box::new(GaussNewton {
        max_iterations: 50,
        step_tolerance: 1e-12,
        cost_tolerance: 1e-15,
    });
    let m = sim.truth.true_mounting();
    let run = calibrate(&m, cam0.as_ref(), SliceSource::new(&obs), &cfg).unwrap();
    for (stage, s) in &run.summary.stages {
        assert!(s.termination.is_converged(), "{stage}: {:?}", s.termination);
    }
    let got = run.internal.values();
    // Noiseless data: the truth to rounding of the simulation (stated tolerances: 1e-6 px,
    // 1e-6 mm, 1e-13 px⁻² against a k1 of 6e-8).
    assert!(
        (got[0] - truth.0).abs() < 1e-6,
        "x0 {} vs {}",
        got[0],
        truth.0
    );
    assert!(
        (got[1] - truth.1).abs() < 1e-6,
        "y0 {} vs {}",
        got[1],
        truth.1
    );
    assert!(
        (got[2] - truth.2).abs() < 1e-6,
        "f {} vs {}",
        got[2],
        truth.2
    );
    assert!(
        (got[3] - truth.3).abs() < 1e-13,
        "k1 {:e} vs {:e}",
        got[3],
        truth.3
    );

    let info = InputInfo {
        obs_file: "simulated".into(),
        rows: obs.len() as u64,
        images: sc.images as u64,
        ..Default::default()
    };
    let calib = to_calibration(&run, &cfg, info);
    let json = calib.to_json_string().unwrap();
    assert!(json.contains("\"model\": \"radial-pinhole\""), "{json}");
    let back = Calibration::parse(&json, "calib.json").unwrap();
    let toy = back
        .internal
        .as_any()
        .downcast_ref::<RadialPinhole>()
        .unwrap();
    let bits = |v: Vec<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(toy.values()), bits(run.internal.values()));
    assert_eq!(back.to_json_string().unwrap(), json);
}
