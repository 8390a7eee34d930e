//! Rendering (docs/spec.md §14.2): flux conservation and centroid of a noiseless star,
//! Poisson statistics of a flat field, saturation at the bit depth and the full well,
//! determinism of a whole rendering by seed, and the files it writes.

use std::path::Path;

use navcal_images::formats::{fits, read_raw, Format};
use navcal_sim::render::{render_image, render_scenario, Psf, Sensor, Spot};
use navcal_sim::render_section::{PsfKind, RenderSection};
use navcal_sim::scenario::Scenario;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// A noiseless sensor: no photon or read noise, no dark current; bias 100 ADU, 0.5 ADU/e⁻.
fn noiseless() -> RenderSection {
    RenderSection {
        photon_noise: false,
        read_noise_e: 0.0,
        dark_e_per_s: 0.0,
        bias_adu: 100.0,
        gain_adu_per_e: 0.5,
        full_well_e: 1.0e9,
        bit_depth: 16,
        ..RenderSection::default()
    }
}

fn rng() -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(7)
}

fn one_star(r: &RenderSection, psf: &Psf, x: f64, y: f64, e: f64) -> (Vec<f32>, bool) {
    let (w, h) = (64, 48);
    let sensor = Sensor::new(r, w, h, 0.0, &mut rng());
    let spot = Spot {
        path: vec![(x, y)],
        electrons: e,
    };
    let (img, truth) = render_image(w, h, psf, &sensor, &[spot], &[], &mut rng());
    (img.into_pixels(), truth[0].saturated)
}

#[test]
fn a_noiseless_star_conserves_its_flux_and_centroid() {
    let r = noiseless();
    let (x, y) = (31.37, 20.81);
    let e = 1.0e5;
    for (name, psf) in [
        ("gaussian σ 1", Psf::gaussian(1.0)),
        ("gaussian σ 1.6", Psf::gaussian(1.6)),
        ("defocused σ 1 R 2.5", Psf::defocused(1.0, 2.5)),
    ] {
        let (px, saturated) = one_star(&r, &psf, x, y, e);
        assert!(!saturated);
        let (mut sum, mut ms, mut ml) = (0.0f64, 0.0f64, 0.0f64);
        for (i, &v) in px.iter().enumerate() {
            let v = v as f64 - r.bias_adu;
            sum += v;
            ms += (i % 64) as f64 * v;
            ml += (i / 64) as f64 * v;
        }
        let expected = e * r.gain_adu_per_e;
        let rel = (sum - expected).abs() / expected;
        assert!(rel < 1e-3, "{name}: sum {sum} vs {expected} ({rel:.2e})");
        let (cs, cl) = (ms / sum, ml / sum);
        assert!(
            (cs - x).abs() < 0.01 && (cl - y).abs() < 0.01,
            "{name}: centroid ({cs}, {cl}) vs ({x}, {y})"
        );
        eprintln!(
            "{name}: flux error {rel:.2e}, centroid error ({:.1e}, {:.1e}) px",
            cs - x,
            cl - y
        );
    }
}

#[test]
fn a_flat_field_has_poisson_variance() {
    let (w, h) = (128, 128);
    for read_noise in [0.0, 5.0] {
        let r = RenderSection {
            photon_noise: true,
            read_noise_e: read_noise,
            dark_e_per_s: 0.0,
            bias_adu: 0.0,
            gain_adu_per_e: 1.0,
            ..RenderSection::default()
        };
        let mean_e = 1000.0;
        let sensor = Sensor::new(&r, w, h, mean_e, &mut rng());
        let (img, _) = render_image(w, h, &Psf::gaussian(1.0), &sensor, &[], &[], &mut rng());
        let px = img.pixels();
        let n = px.len() as f64;
        let mean = px.iter().map(|&v| v as f64).sum::<f64>() / n;
        let var = px.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / (n - 1.0);
        // Rounding to whole ADU adds 1/12.
        let expected = mean_e + read_noise * read_noise + 1.0 / 12.0;
        // The sample variance of 16384 pixels has a relative σ of √(2/n) = 1.1 %: 4 % is
        // 3.6 σ.
        assert!((mean - mean_e).abs() < 1.0, "mean {mean}");
        assert!(
            (var / expected - 1.0).abs() < 0.04,
            "read noise {read_noise}: variance {var} vs {expected}"
        );
        eprintln!(
            "read noise {read_noise}: mean {mean:.2}, variance {var:.1} (expected {expected:.1})"
        );
    }
}

#[test]
fn saturation_clips_at_the_bit_depth_and_the_full_well() {
    let psf = Psf::gaussian(1.0);
    // 12-bit ADC: a bright star's core reads 4095.
    let r12 = RenderSection {
        bit_depth: 12,
        ..noiseless()
    };
    let (px, saturated) = one_star(&r12, &psf, 30.0, 20.0, 1.0e6);
    assert!(saturated);
    let max = px.iter().cloned().fold(0.0, f32::max);
    assert_eq!(max, 4095.0);
    assert!(px.iter().all(|&v| v <= 4095.0));
    let (px, saturated) = one_star(&r12, &psf, 30.0, 20.0, 1.0e3);
    assert!(!saturated);
    assert!(px.iter().cloned().fold(0.0, f32::max) < 4095.0);
    // Full well first: 0.01 ADU/e⁻ with a 50 000 e⁻ well tops out at 100 + 500 ADU.
    let rfw = RenderSection {
        gain_adu_per_e: 0.01,
        full_well_e: 50_000.0,
        ..noiseless()
    };
    let (px, saturated) = one_star(&rfw, &psf, 30.0, 20.0, 1.0e7);
    assert!(saturated);
    assert_eq!(px.iter().cloned().fold(0.0, f32::max), 600.0);
}

/// A small scenario: the paper's camera, 3 images, hot pixels and cosmic rays on.
fn small_scenario(seed: u64) -> Scenario {
    let mut s = Scenario::paper();
    s.seed = seed;
    s.images = 3;
    s.render.hot_pixel_fraction = 1e-4;
    s.render.cosmic_rays_per_image = 2.0;
    s
}

fn files_of(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let p = e.unwrap().path();
            (
                p.file_name().unwrap().to_string_lossy().to_string(),
                std::fs::read(&p).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_rendering_is_deterministic_by_seed_and_writes_its_files() {
    let sc = small_scenario(5);
    let catalog = sc.catalog.build().unwrap();
    let dirs: Vec<_> = (0..3).map(|_| tempfile::tempdir().unwrap()).collect();
    let mut calls = 0;
    let sum = render_scenario(&sc, &catalog, dirs[0].path(), Format::Fits, &mut |_, _| {
        calls += 1
    })
    .unwrap();
    assert_eq!(calls, 3);
    render_scenario(&sc, &catalog, dirs[1].path(), Format::Fits, &mut |_, _| {}).unwrap();
    let a = files_of(dirs[0].path());
    let b = files_of(dirs[1].path());
    let names: Vec<&str> = a.iter().map(|(n, _)| n.as_str()).collect();
    assert_eq!(
        names,
        [
            "attitude.csv",
            "camera.toml",
            "defects.csv",
            "image_00000.fits",
            "image_00001.fits",
            "image_00002.fits",
            "scenario.toml",
            "stars_truth.csv",
            "truth.json"
        ]
    );
    assert_eq!(a, b, "same seed, same bytes");
    let other = small_scenario(6);
    render_scenario(
        &other,
        &catalog,
        dirs[2].path(),
        Format::Fits,
        &mut |_, _| {},
    )
    .unwrap();
    let c = files_of(dirs[2].path());
    assert_ne!(a[3].1, c[3].1, "another seed, other noise");

    // stars_truth.csv: one row per rendered star, inside the detector.
    let truth = std::fs::read_to_string(dirs[0].path().join("stars_truth.csv")).unwrap();
    let rows: Vec<Vec<&str>> = truth
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), sum.stars);
    assert!(sum.stars > 0);
    for r in &rows {
        let (s, l): (f64, f64) = (r[3].parse().unwrap(), r[4].parse().unwrap());
        assert!(
            (-0.5..511.5).contains(&s) && (-0.5..511.5).contains(&l),
            "{r:?}"
        );
    }
    // defects.csv: the same hot pixels (26 of 512² at 1e-4) in every image, plus cosmic rays.
    let defects = std::fs::read_to_string(dirs[0].path().join("defects.csv")).unwrap();
    let hot = defects.lines().filter(|l| l.contains(",hot,")).count();
    assert_eq!(hot, 3 * 26);

    // The FITS header carries the exposure, the time and the reported attitude of
    // attitude.csv.
    let att = std::fs::read_to_string(dirs[0].path().join("attitude.csv")).unwrap();
    let line1: Vec<&str> = att.lines().nth(2).unwrap().split(',').collect();
    assert_eq!(line1[..2], ["1", "image_00001.fits"]);
    let bytes = std::fs::read(dirs[0].path().join("image_00001.fits")).unwrap();
    let h = fits::header_values(&bytes);
    let get = |k: &str| -> f64 {
        h.iter()
            .find(|(key, _)| key == k)
            .map(|(_, v)| v.parse().unwrap())
            .unwrap_or_else(|| panic!("no {k}"))
    };
    assert_eq!(get("EXPTIME"), sc.render.exposure_s);
    assert_eq!(get("OBSTIME"), line1[6].parse::<f64>().unwrap());
    for i in 0..4 {
        assert_eq!(
            get(&format!("ATT_Q{i}")),
            line1[2 + i].parse::<f64>().unwrap()
        );
    }
    let img = read_raw(dirs[0].path().join("image_00001.fits")).unwrap();
    assert_eq!((img.width(), img.height()), (512, 512));
}

#[test]
fn every_format_renders_and_a_smeared_star_stays_centred() {
    let mut sc = small_scenario(9);
    sc.images = 1;
    sc.render.smear = true;
    sc.render.psf = PsfKind::Defocused;
    sc.render.photon_noise = false;
    sc.render.read_noise_e = 0.0;
    sc.render.dark_e_per_s = 0.0;
    sc.render.sky_mag_arcsec2 = 40.0;
    sc.render.hot_pixel_fraction = 0.0;
    sc.render.cosmic_rays_per_image = 0.0;
    // 0.001° per 1 s step at the paper's 2.06″ IFOV: 1.75 px/s, 3.5 px over a 2 s exposure.
    sc.attitude.boresight_step_deg = 0.001;
    sc.render.exposure_s = 2.0;
    let catalog = sc.catalog.build().unwrap();
    let bias = sc.render.bias_adu as f32;
    let mut checked = 0;
    for f in Format::ALL {
        let dir = tempfile::tempdir().unwrap();
        render_scenario(&sc, &catalog, dir.path(), f, &mut |_, _| {}).unwrap();
        let img = read_raw(dir.path().join(format!("image_00000.{}", f.extension()))).unwrap();
        assert_eq!((img.width(), img.height()), (512, 512), "{f:?}");
        let truth = std::fs::read_to_string(dir.path().join("stars_truth.csv")).unwrap();
        let stars: Vec<(f64, f64)> = truth
            .lines()
            .skip(1)
            .map(|l| {
                let c: Vec<&str> = l.split(',').collect();
                (c[3].parse().unwrap(), c[4].parse().unwrap())
            })
            .collect();
        let half = 11.0;
        for &(s, l) in &stars {
            let alone = stars.iter().all(|&(a, b)| {
                (a, b) == (s, l) || (a - s).abs() > 2.0 * half || (b - l).abs() > 2.0 * half
            });
            if !alone || s < half || l < half || s > 511.0 - half || l > 511.0 - half {
                continue;
            }
            let (mut m0, mut ms, mut ml) = (0.0f64, 0.0f64, 0.0f64);
            for j in (l - half).round() as usize..=(l + half).round() as usize {
                for i in (s - half).round() as usize..=(s + half).round() as usize {
                    let v = (img.get(i, j).unwrap() - bias) as f64;
                    m0 += v;
                    ms += i as f64 * v;
                    ml += j as f64 * v;
                }
            }
            let (cs, cl) = (ms / m0, ml / m0);
            assert!(
                (cs - s).abs() < 0.05 && (cl - l).abs() < 0.05,
                "{f:?}: smeared centroid ({cs}, {cl}) vs ({s}, {l})"
            );
            checked += 1;
        }
    }
    assert!(checked > 0, "no isolated star to check");
}
