//! Through the binary: `calibrate --attitude-out` writes the per-image attitude corrections
//! (docs/spec.md §8.7) and needs `--attitude-sigma-arcsec`; the parameter table shows each
//! parameter in the unit the calibration file holds it in (the strict model's φ, ω, κ in
//! degrees).

mod common;
use common::{exits_with, s, stderr};

use std::path::{Path, PathBuf};

/// A noisy simulation of `images` images (seeded) in `dir/sim`.
fn simulate(dir: &Path, images: usize) -> PathBuf {
    let sc = dir.join("scenario.toml");
    std::fs::write(
        &sc,
        format!("seed = 5\nimages = {images}\n[catalog]\ncount = 400000\n[noise]\ncentroid_sigma_px = 0.3\nattitude_sigma_arcsec = 3.0\n[check]\nimages = 5\n"),
    )
    .unwrap();
    let out = dir.join("sim");
    exits_with(&["simulate", s(&sc), "--out", s(&out)], 0, &[]);
    out
}

/// The number after `key` in `line`.
fn number_after(line: &str, key: &str) -> f64 {
    let rest = &line[line
        .find(key)
        .unwrap_or_else(|| panic!("{key:?} in {line}"))
        + key.len()..];
    rest.split_whitespace()
        .next()
        .and_then(|w| w.trim_end_matches([',', ';']).parse().ok())
        .unwrap_or_else(|| panic!("no number after {key:?} in {line}"))
}

/// The parameter line of `name` in the stderr of `calibrate`.
fn parameter_line<'a>(err: &'a str, name: &str) -> &'a str {
    err.lines()
        .find(|l| {
            l.trim_start_matches("navcal:")
                .trim_start()
                .starts_with(&format!("{name} ("))
        })
        .unwrap_or_else(|| panic!("no {name} line:\n{err}"))
}

fn correlation(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let cov: f64 = a.iter().zip(b).map(|(x, y)| (x - ma) * (y - mb)).sum();
    let va: f64 = a.iter().map(|x| (x - ma).powi(2)).sum();
    let vb: f64 = b.iter().map(|y| (y - mb).powi(2)).sum();
    cov / (va * vb).sqrt()
}

#[test]
fn attitude_out_writes_the_corrections_and_needs_the_attitude_sigma() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 200);
    let att = tmp.path().join("attitude.csv");
    let calib = tmp.path().join("calib.json");
    let (camera, obs) = (sim.join("camera.toml"), sim.join("obs.csv"));
    let base = [
        "calibrate",
        "--camera",
        s(&camera),
        "--obs",
        s(&obs),
        "--out",
        s(&calib),
        "--attitude-out",
        s(&att),
    ];
    exits_with(&base, 1, &["--attitude-out needs --attitude-sigma-arcsec"]);
    assert!(!att.exists() && !calib.exists());

    let mut args = base.to_vec();
    args.extend(["--centroid-sigma-px", "0.3", "--attitude-sigma-arcsec", "3"]);
    let err = stderr(&exits_with(
        &args,
        0,
        &["wrote the attitude corrections of "],
    ));
    let text = std::fs::read_to_string(&att).unwrap();
    assert!(text.starts_with("image,q0,q1,q2,q3,dx_arcsec,dy_arcsec,dz_arcsec,sigma_x_arcsec,sigma_y_arcsec,sigma_z_arcsec,rows\n"));
    let rows = navcal_io::attitude_file::read(&att).unwrap();
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&calib).unwrap()).unwrap();
    assert_eq!(
        rows.len() as u64,
        json["input"]["images"].as_u64().unwrap(),
        "one row per image"
    );
    assert_eq!(
        rows.iter().map(|r| r.rows).sum::<u64>(),
        json["input"]["rows"].as_u64().unwrap()
    );
    let line = err
        .lines()
        .find(|l| l.contains("wrote the attitude corrections of "))
        .unwrap();
    assert_eq!(
        number_after(line, "corrections of") as usize,
        rows.len(),
        "{line}"
    );
    // Against the simulation's true per-image attitude errors.
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(sim.join("truth.json")).unwrap()).unwrap();
    let errors = truth["attitude_errors_arcsec"].as_array().unwrap();
    let (mut est, mut tru, mut z2) = (Vec::new(), Vec::new(), 0.0);
    for r in &rows {
        let t = errors[r.image as usize].as_array().unwrap();
        for k in 0..3 {
            let t = t[k].as_f64().unwrap();
            est.push(r.correction_arcsec[k]);
            tru.push(t);
            z2 += ((r.correction_arcsec[k] - t) / r.sigma_arcsec[k]).powi(2);
        }
    }
    let rms_z = (z2 / est.len() as f64).sqrt();
    let corr = correlation(&est, &tru);
    assert!((0.8..1.25).contains(&rms_z), "normalised error RMS {rms_z}");
    // Pooled over the three ADCS axes, the roll about the boresight (which a narrow field
    // hardly sees) included: 0.77 measured for this seed.
    assert!(corr > 0.7, "correlation {corr}");
}

#[test]
fn strict_parameters_are_printed_in_the_calibration_files_degrees() {
    let tmp = tempfile::tempdir().unwrap();
    let sim = simulate(tmp.path(), 200);
    let calib = tmp.path().join("strict.json");
    let err = stderr(&exits_with(
        &[
            "calibrate",
            "--camera",
            s(&sim.join("camera.toml")),
            "--obs",
            s(&sim.join("obs.csv")),
            "--out",
            s(&calib),
            "--model",
            "strict",
        ],
        0,
        &["parameters (value ± formal 1-σ):"],
    ));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&calib).unwrap()).unwrap();
    let formal = json["formal"]["parameters"].as_array().unwrap();
    for (name, field) in [
        ("phi", "phi_deg"),
        ("omega", "omega_deg"),
        ("kappa", "kappa_deg"),
    ] {
        let line = parameter_line(&err, name);
        assert!(line.contains(&format!("{name} ({field})")), "{line}");
        let value = number_after(line, "=");
        let filed = json["internal"][field].as_f64().unwrap();
        // Printed with 10 significant digits.
        assert!(
            (value - filed).abs() <= 1e-9 * filed.abs().max(1e-12),
            "{line} vs {field} = {filed}"
        );
        assert!(line.contains(" deg "), "{line}");
        // The formal σ in the same unit: the file's `formal` σ (radians) in degrees.
        match formal.iter().find(|f| f["name"] == name) {
            Some(f) => {
                assert_eq!(f["unit"], "rad");
                let sd = number_after(line, "±");
                let file_sd = f["std_dev"].as_f64().unwrap().to_degrees();
                assert!(
                    (sd - file_sd).abs() < 1e-3 * file_sd,
                    "{line} vs {file_sd} deg"
                );
                assert!(line.ends_with(" deg"), "{line}");
            }
            // φ and ω are held at their start by default (docs/spec.md §3.2).
            None => assert!(line.ends_with("(held fixed)"), "{line}"),
        }
    }
    // κ is free by default and is estimated.
    assert!(parameter_line(&err, "kappa").contains('±'));
    let f = parameter_line(&err, "f");
    assert!(f.contains("f (focal_mm) ") && f.ends_with(" mm"), "{f}");
    let x0 = parameter_line(&err, "x0");
    assert!(x0.contains("x0 (x0_px) ") && x0.ends_with(" px"), "{x0}");
}
