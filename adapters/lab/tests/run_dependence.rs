//! `navcal run` on a drifting scenario (docs/spec.md §15): with no `dependence` in its
//! `[calibration]` the run calibrates the dependence that describes the scenario's `[drift]`
//! (as `simulate` writes it into `camera.toml`) and reports each coefficient against its
//! truth; `dependence = {}` calibrates constants, which the check stars (taken at t = 0,
//! where the once-per-orbit mounting is at its phase) show to be off by the drift.

use navcal_lab::experiment::{run_config, RunConfig};

const CONFIG: &str = r#"
name = "drift"
curve = false

[scenario]
images = 600

[scenario.check]
images = 40

[scenario.drift]
temp_amplitude_k = 10.0
focal_um_per_k = 200.0
mounting_amplitude_arcsec = [20.0, 0.0, 0.0]
mounting_phase_deg = [30.0, 0.0, 0.0]

[calibration]
model = { kind = "strict" }
centroid_sigma_px = 0.3
attitude_sigma_arcsec = 3.0
"#;

#[test]
fn run_calibrates_the_drift_dependence_and_reports_the_coefficients_against_the_truth() {
    let cfg = RunConfig::parse(CONFIG, "drift.toml").unwrap();
    let catalog = cfg.scenario.catalog.build().unwrap();
    let out = run_config(&cfg, &catalog).unwrap();
    let r = &out.result;
    let names: Vec<&str> = r.coefficients.iter().map(|c| c.name.as_str()).collect();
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
    for c in &r.coefficients {
        let z = c.z().unwrap_or_else(|| panic!("{}: no σ or truth", c.name));
        eprintln!(
            "{}: {:.3} ± {:.3} {} (truth {:.3}, z {z:+.2})",
            c.name,
            c.value,
            c.sigma.unwrap(),
            c.unit,
            c.truth.unwrap()
        );
        assert!(z.abs() < 3.0, "{}: z = {z}", c.name);
    }
    // Units: the mounting's in arcsec (20″ cos 30° = 17.32″), the focal slope in mm/K.
    let pitch_cos = &r.coefficients[0];
    assert_eq!(pitch_cos.unit, "arcsec");
    assert!((pitch_cos.truth.unwrap() - 20.0 * 30f64.to_radians().cos()).abs() < 1e-9);
    assert!(pitch_cos.truth.unwrap() > 3.0 * pitch_cos.sigma.unwrap());
    let f = &r.coefficients[6];
    assert_eq!((f.unit.as_str(), f.truth), ("mm/K", Some(0.2)));

    // Constants on the same drift: the check stars at t = 0 see the 17″ pitch offset.
    let text = CONFIG.replace(
        "attitude_sigma_arcsec = 3.0\n",
        "attitude_sigma_arcsec = 3.0\ndependence = {}\n",
    );
    let constant = RunConfig::parse(&text, "drift-constant.toml").unwrap();
    let c = run_config(&constant, &catalog).unwrap().result;
    assert!(c.coefficients.is_empty());
    eprintln!(
        "check mean: time-varying {:.3}\", constant {:.3}\"",
        r.check.mean_arcsec, c.check.mean_arcsec
    );
    assert!(r.check.mean_arcsec < 3.0, "{}", r.check.mean_arcsec);
    assert!(c.check.mean_arcsec > 10.0, "{}", c.check.mean_arcsec);
}
