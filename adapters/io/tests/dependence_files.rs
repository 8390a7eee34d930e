//! The files of docs/spec.md §15: the camera file's `[dependence]` table (round trip, bad
//! keys and values located), the calibration JSON's `dependence` (round trip, coefficients
//! that do not fit their terms), and `los` evaluated at each pixel's `t`/`temp_c` or at
//! the defaults, with a missing condition an error at its line.

use navcal_io::calib_file::{
    Calibration, CalibrationOptions, CoefficientValue, DependenceResult, ExternalAngles, InputInfo,
    CALIBRATION_FORMAT, CALIBRATION_VERSION,
};
use navcal_io::camera_file::CameraFile;
use navcal_io::pixels::{run_los_at, Frame};
use navcal_models::dependence::Conditions;

const CAMERA: &str = r#"[detector]
width = 512
height = 512
pixel_pitch_mm = 0.021

[external]
pitch_deg = 30.0
roll_deg = 20.0
yaw_deg = 15.0

[internal]
model = "pinhole"
focal_mm = 2100.0
x0_px = 0.0
y0_px = 0.0

[dependence]
focal_mm = { temperature = { t0_c = 20.0, degree = 1 } }
mounting = { orbit = { period_s = 5400.0, harmonics = 1 } }
x0 = { time = { degree = 2 }, orbit = { period_s = 5400.0, harmonics = 2, t0_s = 100.5 } }
"#;

fn error(text: &str) -> String {
    CameraFile::parse(text, "camera.toml")
        .expect_err("should be rejected")
        .to_string()
}

#[test]
fn the_dependence_table_round_trips() {
    let c = CameraFile::parse(CAMERA, "camera.toml").unwrap();
    assert_eq!(c.dependence.terms.len(), 3);
    let f = c.dependence.terms["focal_mm"].temperature.unwrap();
    assert_eq!((f.t0_c, f.degree), (20.0, 1));
    let x0 = c.dependence.terms["x0"];
    assert_eq!(x0.time.unwrap().degree, 2);
    assert_eq!(x0.orbit.unwrap().t0_s, 100.5);
    let text = c.to_toml_string().unwrap();
    let again = CameraFile::parse(&text, "again.toml").unwrap();
    assert_eq!(again.dependence, c.dependence);
}

/// Table headers and dotted keys are the same TOML as the inline tables (toml 0.8 cannot
/// deserialise a spanned key from them, which once rejected these files).
#[test]
fn the_dependence_table_may_be_written_with_headers_or_dotted_keys() {
    let inline = CameraFile::parse(CAMERA, "camera.toml").unwrap();
    let head = CAMERA.split("[dependence]").next().unwrap();
    let headers = format!(
        "{head}[dependence.focal_mm.temperature]\nt0_c = 20.0\ndegree = 1\n\n\
         [dependence.mounting.orbit]\nperiod_s = 5400.0\nharmonics = 1\n\n\
         [dependence.x0]\ntime = {{ degree = 2 }}\n\
         orbit = {{ period_s = 5400.0, harmonics = 2, t0_s = 100.5 }}\n"
    );
    let c = CameraFile::parse(&headers, "headers.toml").unwrap();
    assert_eq!(c.dependence, inline.dependence);
    let dotted = format!(
        "{head}[dependence]\nfocal_mm.temperature = {{ t0_c = 20.0, degree = 1 }}\n\
         mounting.orbit.period_s = 5400.0\nmounting.orbit.harmonics = 1\n\
         x0.time.degree = 2\nx0.orbit = {{ period_s = 5400.0, harmonics = 2, t0_s = 100.5 }}\n"
    );
    let c = CameraFile::parse(&dotted, "dotted.toml").unwrap();
    assert_eq!(c.dependence, inline.dependence);
    // A bad key in header form is still an error on its table's line.
    let e = error(&headers.replace("[dependence.focal_mm.", "[dependence.focal."));
    assert!(e.contains("`focal`: not a parameter"), "{e}");
    let line: usize = e["camera.toml:".len()..]
        .split(':')
        .next()
        .unwrap()
        .parse()
        .unwrap();
    assert!((17..=19).contains(&line), "{e}");
}

#[test]
fn bad_dependences_are_located() {
    // An unknown key inside a basis: toml's own span, line 18.
    let e = error(&CAMERA.replace("t0_c = 20.0", "t0 = 20.0"));
    assert!(e.starts_with("camera.toml:18:"), "{e}");
    assert!(e.contains("unknown field `t0`"), "{e}");
    // A key that names no parameter of the model: at the key.
    let e = error(&CAMERA.replace("focal_mm = { temp", "focal = { temp"));
    assert!(e.starts_with("camera.toml:18:1"), "{e}");
    assert!(e.contains("`focal`: not a parameter"), "{e}");
    // A degree out of range: at the value.
    let e = error(&CAMERA.replace("degree = 2", "degree = 9"));
    assert!(e.starts_with("camera.toml:20:"), "{e}");
    assert!(e.contains("must be in 1..=8, got 9"), "{e}");
    let e = error(&CAMERA.replace(
        "period_s = 5400.0, harmonics = 1",
        "period_s = -1.0, harmonics = 1",
    ));
    assert!(e.starts_with("camera.toml:19:"), "{e}");
    assert!(e.contains("`period_s` must be > 0"), "{e}");
    // `mounting` and one of its angles at once.
    let e = error(&format!("{CAMERA}pitch = {{ time = {{ degree = 1 }} }}\n"));
    assert!(e.contains("`pitch` already has one"), "{e}");
}

/// A calibration of the camera with coefficients: 5 µm/K of focal length, 20″ of pitch
/// cosine, the rest zero.
fn calibration() -> Calibration {
    let c = CameraFile::parse(CAMERA, "camera.toml").unwrap();
    let problem = navcal_models::problems::CalibrationProblem::new(c.internal.as_ref(), 1.0)
        .with_dependence(&c.dependence)
        .unwrap();
    let params = &problem.parameters_owned()[problem.n_base()..];
    let coefficients = params
        .iter()
        .map(|p| CoefficientValue {
            name: p.name.clone(),
            unit: p.unit.clone(),
            value: match p.name.as_str() {
                "f.temp1" => 5e-3,
                "pitch.cos1" => (20.0f64 / 3600.0).to_radians(),
                _ => 0.0,
            },
            std_dev: None,
        })
        .collect();
    Calibration {
        format: CALIBRATION_FORMAT.into(),
        version: CALIBRATION_VERSION,
        external: ExternalAngles::from_mounting(&c.mounting),
        model: "pinhole".into(),
        internal: c.internal.clone(),
        scheme: "joint".into(),
        solver: serde_json::Value::Null,
        options: CalibrationOptions {
            centroid_sigma_px: None,
            centroid_sigma_from_file: false,
            attitude_sigma_arcsec: None,
            robust: "none".into(),
            robust_k: 0.0,
        },
        input: InputInfo::default(),
        stages: Vec::new(),
        flagged: Vec::new(),
        formal: None,
        verdict: None,
        screening: None,
        dependence: Some(DependenceResult {
            terms: c.dependence.clone(),
            coefficients,
        }),
        created_by: Calibration::creator(),
    }
}

#[test]
fn the_calibration_keeps_its_coefficients_and_evaluates_at_the_conditions() {
    let calib = calibration();
    let text = calib.to_json_string().unwrap();
    let back = Calibration::parse(&text, "calib.json").unwrap();
    assert_eq!(back.dependence, calib.dependence);
    // At T = 30 °C the focal length is 2100 + 10 K · 5 µm/K; at t = 0 the pitch is +20″.
    let at = Conditions {
        t: Some(0.0),
        temp_c: Some(30.0),
    };
    let (m, cam) = back.at(at).unwrap();
    assert!(
        (cam.values()[2] - 2100.05).abs() < 1e-12,
        "{:?}",
        cam.values()
    );
    let dp = (m.pitch - calib.mounting().pitch).to_degrees() * 3600.0;
    assert!((dp - 20.0).abs() < 1e-9, "{dp}");
    // A quarter orbit later the cosine term is zero.
    let (m, _) = back
        .at(Conditions {
            t: Some(1350.0),
            temp_c: Some(20.0),
        })
        .unwrap();
    assert!((m.pitch - calib.mounting().pitch).abs() < 1e-15);
    assert!(back.at(Conditions::default()).is_err());

    // Coefficients that do not fit the terms are refused.
    let mut bad = calib.clone();
    bad.dependence.as_mut().unwrap().coefficients.pop();
    let e = Calibration::parse(&bad.to_json_string().unwrap(), "bad.json").unwrap_err();
    assert!(e.to_string().contains("are not those of its terms"), "{e}");
}

fn los(calib: &Calibration, pixels: &str, at: Conditions) -> Result<Vec<[f64; 3]>, String> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("pixels.csv");
    std::fs::write(&p, pixels).unwrap();
    let mut out = Vec::new();
    run_los_at(calib, &p, Frame::Adcs, at, &mut out).map_err(|e| e.to_string())?;
    Ok(String::from_utf8(out)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').skip(2).map(|x| x.parse().unwrap()).collect();
            [v[0], v[1], v[2]]
        })
        .collect())
}

#[test]
fn los_evaluates_each_pixel_at_its_conditions_or_the_defaults() {
    let calib = calibration();
    let want = |t: f64, temp: f64| {
        let (m, cam) = calib
            .at(Conditions {
                t: Some(t),
                temp_c: Some(temp),
            })
            .unwrap();
        let u = m.matrix().transpose() * cam.line_of_sight(100.0, 200.0);
        [u.x, u.y, u.z]
    };
    let rows = los(
        &calib,
        "s,l,t,temp_c\n100,200,0,30\n100,200,2700,10\n",
        Conditions::default(),
    )
    .unwrap();
    assert_eq!(rows, vec![want(0.0, 30.0), want(2700.0, 10.0)]);
    // The two answers differ by the 2 × 20″ of the pitch term and the focal change.
    let d = Vector::angle(rows[0], rows[1]);
    assert!(d > 30.0 && d < 50.0, "{d} arcsec");
    // Defaults for what the file lacks.
    let rows = los(
        &calib,
        "s,l\n100,200\n",
        Conditions {
            t: Some(2700.0),
            temp_c: Some(10.0),
        },
    )
    .unwrap();
    assert_eq!(rows, vec![want(2700.0, 10.0)]);
    let e = los(&calib, "s,l,t\n100,200,0\n", Conditions::default()).unwrap_err();
    assert!(
        e.starts_with("pixels.csv:2:") || e.contains("pixels.csv:2"),
        "{e}"
    );
    assert!(e.contains("no `temp_c`") && e.contains("--temp-c"), "{e}");
}

struct Vector;
impl Vector {
    /// Angle between two unit vectors, arcsec.
    fn angle(a: [f64; 3], b: [f64; 3]) -> f64 {
        let a = nalgebra::Vector3::from(a);
        let b = nalgebra::Vector3::from(b);
        a.cross(&b).norm().atan2(a.dot(&b)).to_degrees() * 3600.0
    }
}

#[test]
fn a_constant_calibration_is_evaluated_as_before() {
    let mut calib = calibration();
    calib.dependence = None;
    let rows = los(&calib, "s,l\n100,200\n", Conditions::default()).unwrap();
    let u = calib.line_of_sight_adcs(100.0, 200.0);
    assert_eq!(rows, vec![[u.x, u.y, u.z]]);
}
