//! The small text files: camera TOML, calibration JSON, pixels CSV (docs/spec.md §8.5, §9),
//! attitude corrections, the scenario and the experiment configs, the simulation's truth.
//! Each is parsed by its library reader, then taken as far as the CLI takes it before any
//! long work: the camera to the starting model of `calibrate`, a calibration to lines of
//! sight, a pixels file through `los`.

use navcal_io::calib_file::Calibration;
use navcal_io::camera_file::CameraFile;
use navcal_io::pixels::{run_los_at, Frame};
use navcal_lab::compare::CompareConfig;
use navcal_lab::experiment::{PaperConfig, RunConfig};
use navcal_lab::images_experiment::ImagesConfig;
use navcal_lab::thermal_experiment::ThermalConfig;
use navcal_models::dependence::Conditions;
use navcal_pipeline::request::CalibrationRequest;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::Truth;

use crate::{scratch, Outcome};

/// The text of a file, as `std::fs::read_to_string` gives it to the readers (a file that is
/// not UTF-8 is an I/O error there, before any parser).
fn text(data: &[u8]) -> Result<&str, String> {
    std::str::from_utf8(data).map_err(|e| format!("not UTF-8: {e}"))
}

fn message(e: impl std::fmt::Display) -> String {
    e.to_string()
}

/// Pixels queried on a camera or calibration: centre, corners, outside, non-finite.
const PIXELS: [(f64, f64); 6] = [
    (0.0, 0.0),
    (511.5, 511.5),
    (1023.0, 0.0),
    (-1.0e6, 3.0e6),
    (f64::MAX, f64::MIN_POSITIVE),
    (f64::NAN, f64::INFINITY),
];

/// A camera file, read as `calibrate` reads it and prepared with the default request (the
/// cubic polynomial started from the file's model, stepwise, Gauss-Newton).
pub fn camera_toml(data: &[u8]) -> Outcome {
    let camera = CameraFile::parse(text(data)?, "camera.toml").map_err(message)?;
    for (s, l) in PIXELS {
        let _ = camera.internal.line_of_sight(s, l);
    }
    let _ = camera.to_toml_string();
    // The default model, and the file's own (a `[dependence]` may name its parameters only).
    for model in ["polynomial", camera.internal.kind()] {
        let request = CalibrationRequest {
            model: model.to_string(),
            ..CalibrationRequest::default()
        };
        let _ = request.prepare(&camera, None);
    }
    Ok(())
}

/// A calibration file, read as `los` reads it, and lines of sight from it at conditions.
pub fn calibration_json(data: &[u8]) -> Outcome {
    let calib = Calibration::parse(text(data)?, "calib.json").map_err(message)?;
    for (s, l) in PIXELS {
        let _ = calib.line_of_sight_adcs(s, l);
    }
    for at in [
        Conditions::default(),
        Conditions {
            t: Some(3600.0),
            temp_c: Some(-20.0),
        },
    ] {
        if let Ok((_, camera)) = calib.at(at) {
            let _ = camera.line_of_sight(511.5, 511.5);
        }
    }
    calib.to_json_string().map(|_| ()).map_err(message)
}

/// The calibration the pixels target answers queries with (written by `navcal calibrate` on
/// the paper scenario), and one with a temperature and time dependence.
const CALIBRATIONS: [&str; 2] = [
    include_str!("../data/calib.json"),
    include_str!("../data/calib-thermal.json"),
];

/// A pixels file, answered by `los` in both frames, with and without a dependence.
pub fn pixels_csv(data: &[u8]) -> Outcome {
    let path = scratch::file("pixels.csv", data);
    let mut outcomes = Vec::new();
    for text in CALIBRATIONS {
        let calib = Calibration::parse(text, "calib.json").expect("the built-in calibration");
        for frame in [Frame::Adcs, Frame::Inertial] {
            let mut out = Vec::new();
            let r = run_los_at(&calib, &path, frame, Conditions::default(), &mut out);
            outcomes.push(r.map(|_| ()).map_err(message));
        }
    }
    // The query without a dependence in the ADCS frame decides: the others need columns
    // (`q0..q3`, `t`, `temp_c`) a valid pixels file may leave out.
    outcomes.swap_remove(0)
}

/// An attitude-corrections file (`calibrate --attitude-out`, read back by `track` and tools).
pub fn attitude_corrections(data: &[u8]) -> Outcome {
    let path = scratch::file("attitude_corrections.csv", data);
    navcal_io::attitude_file::read(&path)
        .map(|_| ())
        .map_err(message)
}

/// A scenario (`simulate --scenario`, `render`, `study`), and its TOML written back.
pub fn scenario_toml(data: &[u8]) -> Outcome {
    let s = Scenario::from_toml_str(text(data)?, "scenario.toml").map_err(message)?;
    let _ = s.to_toml_string();
    Ok(())
}

/// The experiment configs: `navcal run` (RunConfig), `experiment paper`, `experiment images`,
/// `experiment thermal`, `compare`; every parser gets every input, as a user may hand any
/// of these files to any of these commands.
pub fn experiment_configs(data: &[u8]) -> Outcome {
    let text = text(data)?;
    let origin = "config.toml";
    let results = [
        RunConfig::parse(text, origin).map(|_| ()).map_err(message),
        PaperConfig::parse(text, origin)
            .map(|_| ())
            .map_err(message),
        ImagesConfig::parse(text, origin)
            .map(|_| ())
            .map_err(message),
        ThermalConfig::parse(text, origin)
            .map(|_| ())
            .map_err(message),
        CompareConfig::parse(text, origin)
            .map(|_| ())
            .map_err(message),
    ];
    // Read when any of them reads it; else the first refusal.
    match results.iter().find(|r| r.is_ok()) {
        Some(_) => Ok(()),
        None => results.into_iter().next().expect("five results"),
    }
}

/// The truth a simulation writes (`evaluate --truth`, `track --truth`).
pub fn truth_json(data: &[u8]) -> Outcome {
    let t = Truth::from_json_str(text(data)?, "truth.json").map_err(message)?;
    let _ = t.ifov_arcsec();
    let _ = t.reported_attitude(0);
    let _ = t.to_json_string();
    Ok(())
}
