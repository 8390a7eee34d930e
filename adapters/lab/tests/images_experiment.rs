//! `experiment images` in a small form (docs/images.md "End to end"): the paper's scenario,
//! 40 images per setting, the whole front half, and the calibration from the images beside
//! the one from the star list with the same centroid errors.

use navcal_lab::images_experiment::{run_images_experiment, write_images_report, ImagesConfig};

#[test]
fn calibration_from_images_is_within_1_2x_of_the_star_list() {
    let text = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../docs/experiments/images-small.toml"),
    )
    .unwrap();
    let cfg = ImagesConfig::parse(&text, "images-small.toml").unwrap();
    let catalog = cfg.scenario.catalog.build().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let r = run_images_experiment(&cfg, &catalog, dir.path(), &|_, _, _| {}).unwrap();
    let files = write_images_report(&r, dir.path()).unwrap();
    for f in &files {
        let size = std::fs::metadata(f).unwrap().len();
        assert!(size < 1_000_000, "{} is {size} bytes", f.display());
    }
    for s in &r.settings {
        eprintln!(
            "{}: centroid RMS {:.3} px (reported σ {:.3}, error/σ {:.2}), {} of {} identified, {} wrong; \
             map RMS images {:.4}\", per-star σ {:.4}\", star list {:.4}\"; ratio {:.3}, per-star gain {:.3}",
            s.name,
            s.centroid.rms_px,
            s.centroid.reported_sigma_px,
            s.centroid.whitened_rms,
            s.centroid.identified,
            s.centroid.rendered,
            s.centroid.wrong,
            s.from_images.map.rms_arcsec,
            s.from_images_per_star.map.rms_arcsec,
            s.from_star_list.map.rms_arcsec,
            s.ratio,
            s.per_star_gain
        );
        // The front half loses nothing beyond its own centroid noise: the target is 1.2x;
        // 40 images leave the RMS of either calibration uncertain by about ±15 %.
        assert!(
            s.ratio <= 1.2,
            "{}: images / star list = {}",
            s.name,
            s.ratio
        );
        assert_eq!(s.centroid.wrong, 0, "{}: wrong identities", s.name);
        assert!(
            s.centroid.identified as f64 >= 0.95 * s.centroid.rendered as f64,
            "{}: {} of {} identified",
            s.name,
            s.centroid.identified,
            s.centroid.rendered
        );
    }
    let paper = &r.settings[0];
    // "About the paper's 0.3 px": within 0.2–0.45 px.
    assert!(
        (0.2..=0.45).contains(&paper.centroid.rms_px),
        "paper setting centroid RMS {}",
        paper.centroid.rms_px
    );
    // At high SNR each star by its own σ beats one σ for all (the σ span magnitudes 7–12
    // and nothing else limits the map): measured 0.962 here. (In the paper setting, 40
    // images leave the comparison to chance: 1.07 here, 0.96 with 300 images.)
    let high = &r.settings[1];
    assert!(
        high.per_star_gain < 1.0,
        "{}: per-star / one σ = {}",
        high.name,
        high.per_star_gain
    );
    // The PSF fit's reported σ describes its errors within 30 % (faint stars, a wide PSF).
    assert!(
        (paper.centroid.whitened_rms - 1.0).abs() < 0.3,
        "error / reported σ = {}",
        paper.centroid.whitened_rms
    );
}
