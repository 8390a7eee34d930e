//! `experiment thermal --quick` (docs/time-varying.md): 720 images (8 orbits) of the drifting
//! scenario of `adapters/lab/configs/thermal.toml` (200 µm/K over ±10 K, 20″/15″/10″ once
//! per orbit), 6 Monte Carlo seeds, λ = 0.8, 0.9, 0.95, calibrations on 1, 2, 4, 8 orbits.
//! The numbers in the comments were measured on this configuration (seeds 1–6).

use navcal_lab::thermal_experiment::{
    run_thermal, thermal_markdown, write_thermal_report, ThermalConfig,
};

#[test]
fn the_quick_thermal_experiment() {
    let cfg = ThermalConfig::parse(ThermalConfig::DEFAULT_TOML, "thermal.toml")
        .unwrap()
        .quick();
    let catalog = cfg.scenario.catalog.build().unwrap();
    let r = run_thermal(&cfg, true, &catalog, &|_| {}).unwrap();
    eprintln!("{}", thermal_markdown(&r));
    let dir = tempfile::tempdir().unwrap();
    let files = write_thermal_report(&r, dir.path()).unwrap();
    let names: Vec<String> = files
        .iter()
        .map(|f| f.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    for want in [
        "report.md",
        "results.json",
        "error-vs-time.csv",
        "thermal-error.svg",
        "thermal-mc.svg",
        "thermal-track.svg",
        "thermal-orbits.svg",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} not in {names:?}");
    }

    // 1. The constant calibration's error is the drift itself (15.5″ RMS over time: the
    // mounting's 20/15/10″ terms), the time-varying one's the noise (0.15″): 100 times less.
    let c = &r.comparison;
    assert!(
        (12.0..19.0).contains(&c.constant_rms),
        "constant {}",
        c.constant_rms
    );
    assert!(c.varying_rms < 0.3, "time-varying {}", c.varying_rms);
    assert!(c.varying_rms * 30.0 < c.constant_rms);
    assert!(
        c.recovered.iter().all(|k| k.z.abs() < 3.0),
        "{:?}",
        c.recovered
    );

    // 2. Monte Carlo / Cramér–Rao bound of the augmented model: 0.970 ± 0.107 (6 seeds); the
    // band is ±2.3 standard errors about 1. Per coefficient 0.84–0.95 (each ±29 % with 6
    // seeds).
    let m = &r.monte_carlo;
    assert_eq!(m.per_seed_rms.len(), 6);
    assert!((0.75..1.25).contains(&m.ratio), "MC / CRB {}", m.ratio);
    for k in &m.coefficients {
        assert!(
            (0.6..1.4).contains(&k.ratio),
            "{}: MC / CRB {}",
            k.name,
            k.ratio
        );
    }
    // The mounting terms' formal σ exceed the bound by the external stage's √σ0² (its
    // residuals carry the ground internal model's error); the focal slope's (internal stage)
    // does not.
    let vf_external = c.variance_factors[0].1;
    for k in &m.coefficients {
        let over = k.formal_sigma / k.crb_sigma;
        let want = if k.name.starts_with("f.") {
            1.0
        } else {
            vf_external.sqrt()
        };
        assert!(
            (over / want - 1.0).abs() < 0.1,
            "{}: formal / CRB {over}, expected {want}",
            k.name
        );
    }

    // 3. Tracker: noise falls and delay grows as λ → 1; each within 30 % of the exponential
    // filter's theory (noise 0.77–0.86 of it, gain 0.96–0.97).
    let t = &r.tracking.rows;
    assert_eq!(t.len(), 3);
    for w in t.windows(2) {
        assert!(w[1].noise_arcsec < w[0].noise_arcsec, "{w:?}");
        assert!(w[1].delay_min > w[0].delay_min, "{w:?}");
        assert!(w[1].gain < w[0].gain, "{w:?}");
    }
    for k in t {
        assert!(
            (0.7..1.3).contains(&(k.noise_arcsec / k.noise_theory_arcsec)),
            "{k:?}"
        );
        assert!((0.8..1.2).contains(&(k.gain / k.gain_theory)), "{k:?}");
    }

    // 4. The σ of the orbit terms falls as 1/√orbits (8 orbits: 0.37 of 1 orbit's, √(1/8) =
    // 0.354), and the attitude term explains a fifth of their variance (ρ 0.41–0.45).
    let s = &r.separation;
    assert_eq!(
        s.rows.iter().map(|r| r.orbits).collect::<Vec<_>>(),
        [1, 2, 4, 8]
    );
    let sd = |row: usize| s.rows[row].coefficients[0].crb_sigma_arcsec;
    assert!(
        (0.3..0.42).contains(&(sd(3) / sd(0))),
        "{} / {}",
        sd(3),
        sd(0)
    );
    for row in &s.rows {
        for k in &row.coefficients {
            assert!((0.3..0.6).contains(&k.attitude_correlation), "{k:?}");
        }
    }
    assert_eq!(s.detected_at[0], Some(4));
}
