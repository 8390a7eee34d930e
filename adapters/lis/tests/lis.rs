//! navcal-lis on projected star fields of the synthetic catalog (seeded): the database file's
//! round trip and its errors, and solves with false stars (hot pixels, a planet), missing
//! stars and 0.5 px centroid noise, with the field of view known only within a range.

use std::collections::HashMap;
use std::sync::OnceLock;

use nalgebra::{Matrix3, Rotation3, Vector3};
use navcal_catalogs::Catalog;
use navcal_catalogs::SyntheticCatalog;
use navcal_lis::{build_database, solve, BuildParams, Database, Field, Region, SolveParams};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, UnitSphere};

const WIDTH: f64 = 1024.0;
const HEIGHT: f64 = 768.0;

/// The synthetic catalog to magnitude 9 with the density of the 2.5-million-star default
/// (2.5e6 · 10^(0.45·(9 − 12)) ≈ 112 000 stars).
fn catalog() -> &'static SyntheticCatalog {
    static C: OnceLock<SyntheticCatalog> = OnceLock::new();
    C.get_or_init(|| SyntheticCatalog::new(2016, 112_000, 9.0).unwrap())
}

/// One projected image: nominal directions brightest first, and the truth.
struct Scene {
    dirs: Vec<Vector3<f64>>,
    field: Field,
    truth: Matrix3<f64>,
}

struct SceneSpec {
    fov_deg: f64,
    /// The nominal focal length is the true one times this.
    focal_error: f64,
    mag_limit: f64,
    false_stars: usize,
    planet: bool,
    missing: f64,
    noise_px: f64,
}

fn random_rotation(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let axis: [f64; 3] = UnitSphere.sample(rng);
    let angle = rng.gen_range(0.0..std::f64::consts::PI);
    Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(Vector3::from(axis)), angle)
        .into_inner()
}

fn scene(
    cat: &dyn Catalog,
    rng: &mut ChaCha8Rng,
    spec: &SceneSpec,
    region: Option<&Region>,
) -> Scene {
    let truth = match region {
        None => random_rotation(rng),
        Some(r) => {
            // A boresight within the region, then a random roll.
            let c = r.center();
            let off = rng.gen_range(0.0..(r.radius_deg * 0.5).to_radians());
            let perp = c.cross(&Vector3::new(0.3, 0.5, 0.8)).normalize();
            let roll = rng.gen_range(0.0..std::f64::consts::TAU);
            let perp = Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(c), roll) * perp;
            let bore = (c * off.cos() + perp * off.sin()).normalize();
            let x = bore.cross(&Vector3::z()).normalize();
            let y = bore.cross(&x);
            // Rows: camera axes in inertial components.
            Matrix3::from_rows(&[x.transpose(), y.transpose(), bore.transpose()])
        }
    };
    let f_true = 0.5 * WIDTH / (0.5 * spec.fov_deg.to_radians()).tan();
    let f_nom = f_true * spec.focal_error;
    let bore = truth.transpose() * Vector3::z();
    let half_diag = ((0.5 * WIDTH).hypot(0.5 * HEIGHT) / f_true).atan();
    let stars = cat.cone(&bore, half_diag, spec.mag_limit, 2016.0);
    let noise = Normal::new(0.0, spec.noise_px).unwrap();
    // (brightness key: magnitude, pixel)
    let mut det: Vec<(f64, f64, f64, bool)> = Vec::new();
    for s in &stars {
        let u = truth * s.direction;
        let (x, y) = (f_true * u.x / u.z, f_true * u.y / u.z);
        if x.abs() > 0.5 * WIDTH || y.abs() > 0.5 * HEIGHT || rng.gen::<f64>() < spec.missing {
            continue;
        }
        let m = s.mag + Normal::new(0.0, 0.2).unwrap().sample(rng);
        det.push((m, x + noise.sample(rng), y + noise.sample(rng), true));
    }
    for k in 0..spec.false_stars + usize::from(spec.planet) {
        let mag = if k == 0 && spec.planet {
            -2.0
        } else {
            rng.gen_range(2.0..spec.mag_limit)
        };
        det.push((
            mag,
            rng.gen_range(-0.5 * WIDTH..0.5 * WIDTH),
            rng.gen_range(-0.5 * HEIGHT..0.5 * HEIGHT),
            false,
        ));
    }
    det.sort_by(|a, b| a.0.total_cmp(&b.0));
    let dirs = det
        .iter()
        .map(|d| Vector3::new(d.1 / f_nom, d.2 / f_nom, 1.0).normalize())
        .collect();
    Scene {
        dirs,
        field: Field {
            x_min: -0.5 * WIDTH / f_nom,
            x_max: 0.5 * WIDTH / f_nom,
            y_min: -0.5 * HEIGHT / f_nom,
            y_max: 0.5 * HEIGHT / f_nom,
        },
        truth,
    }
}

/// The error of a solution `a` against the truth `b` (both inertial → camera): the tilt of
/// the boresight and the roll about it, rad.
fn tilt_roll(a: &Matrix3<f64>, b: &Matrix3<f64>) -> (f64, f64) {
    let e = Rotation3::from_matrix_unchecked(a * b.transpose()).scaled_axis();
    (e.xy().norm(), e.z.abs())
}

fn params(fov: (f64, f64), spec: &SceneSpec) -> SolveParams {
    let f_nom = 0.5 * WIDTH / (0.5 * spec.fov_deg.to_radians()).tan() * spec.focal_error;
    SolveParams::for_range(fov.0, fov.1, 3.0 / f_nom)
}

/// Solve rate and wrong accepted solutions over `n` scenes.
struct Tally {
    solved: usize,
    wrong: usize,
    /// Right stars, but a star at the field's corner more than 3 px off.
    imprecise: usize,
    n: usize,
    worst_fov_error: f64,
    times_ms: Vec<f64>,
}

fn run(
    cat: &dyn Catalog,
    db: &Database,
    n: usize,
    seed: u64,
    fov_range: (f64, f64),
    spec_of: impl Fn(&mut ChaCha8Rng) -> SceneSpec,
    region: Option<&Region>,
) -> Tally {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut t = Tally {
        solved: 0,
        wrong: 0,
        imprecise: 0,
        n,
        worst_fov_error: 0.0,
        times_ms: Vec::new(),
    };
    for _ in 0..n {
        let spec = spec_of(&mut rng);
        let sc = scene(cat, &mut rng, &spec, region);
        let out = solve(db, &sc.dirs, &sc.field, &params(fov_range, &spec));
        t.times_ms.push(out.elapsed.as_secs_f64() * 1e3);
        if let Ok(sol) = out.result {
            let (tilt, roll) = tilt_roll(&sol.rotation, &sc.truth);
            let f_true = 0.5 * WIDTH / (0.5 * spec.fov_deg.to_radians()).tan();
            let corner_px = (tilt + roll * (0.5 * spec.fov_deg.to_radians()) * 1.25) * f_true;
            // Misidentified: the boresight off by more than a tenth of the field, or the
            // roll by more than a degree.
            if tilt > 0.1 * spec.fov_deg.to_radians() || roll > 1f64.to_radians() {
                t.wrong += 1;
                eprintln!(
                    "wrong: fov {:.2} tilt {:.4} roll {:.4} deg, p {:.1e}, {} matches of {} predicted",
                    spec.fov_deg,
                    tilt.to_degrees(),
                    roll.to_degrees(),
                    sol.false_match_probability,
                    sol.matches.len(),
                    sol.predicted
                );
            } else {
                t.solved += 1;
                if corner_px > 3.0 {
                    t.imprecise += 1;
                    eprintln!(
                        "imprecise: fov {:.2} corner {corner_px:.1} px, k {:.5} vs {:.5}, {} matches of {}",
                        spec.fov_deg, sol.scale, spec.focal_error, sol.matches.len(), sol.predicted
                    );
                }
                t.worst_fov_error = t
                    .worst_fov_error
                    .max((sol.fov_deg - spec.fov_deg).abs() / spec.fov_deg);
            }
        }
    }
    t.times_ms.sort_by(f64::total_cmp);
    t
}

fn median(v: &[f64]) -> f64 {
    v[v.len() / 2]
}

fn db_8_16() -> &'static Database {
    static D: OnceLock<Database> = OnceLock::new();
    D.get_or_init(|| {
        build_database(
            catalog(),
            &BuildParams {
                fov_min_deg: 8.0,
                fov_max_deg: 16.0,
                mag_limit: 7.0,
                ..BuildParams::default()
            },
        )
        .unwrap()
    })
}

fn noisy(fov_deg: f64, focal_error: f64) -> SceneSpec {
    SceneSpec {
        fov_deg,
        focal_error,
        mag_limit: 8.0,
        false_stars: 3,
        planet: true,
        missing: 0.1,
        noise_px: 0.5,
    }
}

#[test]
fn database_round_trip_through_its_file() {
    let db = db_8_16();
    let h = db.header();
    assert_eq!(h.version, navcal_lis::FORMAT_VERSION);
    assert_eq!(
        (h.fov_min_deg, h.fov_max_deg, h.mag_limit),
        (8.0, 16.0, 7.0)
    );
    assert_eq!(h.catalog_star_count, 112_000);
    assert!(
        h.pattern_count > 1000 && h.slot_count > 2 * h.pattern_count,
        "{h:?}"
    );
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.lis");
    db.write(&path).unwrap();
    let back = Database::open(&path).unwrap();
    assert_eq!(back.header(), h);
    assert_eq!(back.bytes(), db.bytes());
    let (v, mag, id) = back.star_entry(7);
    assert_eq!((v, mag, id), db.star_entry(7));
    approx::assert_abs_diff_eq!(v.norm(), 1.0, epsilon = 1e-12);
}

#[test]
fn corrupt_truncated_and_wrong_version_databases_are_clear_errors() {
    let db = db_8_16();
    let dir = tempfile::tempdir().unwrap();
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        p
    };
    let good = db.bytes().to_vec();
    let err = |p: &std::path::Path| Database::open(p).unwrap_err().to_string();

    let mut flipped = good.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x40;
    let p = write("corrupt.lis", &flipped);
    let e = err(&p);
    assert!(e.contains("corrupt.lis") && e.contains("checksum"), "{e}");

    let p = write("short.lis", &good[..good.len() - 100]);
    let e = err(&p);
    assert!(e.contains("short.lis") && e.contains("truncated"), "{e}");

    let mut v2 = good.clone();
    v2[8..12].copy_from_slice(&2u32.to_le_bytes());
    let p = write("v2.lis", &v2);
    let e = err(&p);
    assert!(e.contains("v2.lis") && e.contains("version 2"), "{e}");

    let p = write("stars.csv", b"image,s,l\n0,1,2\n");
    let e = err(&p);
    assert!(e.contains("stars.csv") && e.contains("magic"), "{e}");

    let e = err(&dir.path().join("missing.lis"));
    assert!(e.contains("missing.lis"), "{e}");
}

/// Files with the right checksum (`seal`) whose header or tables cannot be right: each is a
/// clear error at open, never an overflow, a huge allocation or a look-up out of the file.
#[test]
fn sealed_databases_with_impossible_tables_are_clear_errors() {
    let good = db_8_16().bytes().to_vec();
    let u32_at = |b: &[u8], at: usize| u32::from_le_bytes(b[at..at + 4].try_into().unwrap());
    let u64_at = |b: &[u8], at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
    let a8 = |x: usize| x.div_ceil(8) * 8;
    let hsize = u32_at(&good, 12) as usize;
    let (stars, bands, cells, slots) = (
        u64_at(&good, 88) as usize,
        u32_at(&good, 96) as usize,
        u64_at(&good, 104) as usize,
        u64_at(&good, 112) as usize,
    );
    let bands_at = hsize + 40 * stars;
    let cells_at = a8(bands_at + 4 * (bands + 1));
    let slots_at = a8(cells_at + 4 * (cells + 1));
    let first_slot = (0..slots)
        .map(|k| slots_at + 28 * k)
        .find(|&at| u32_at(&good, at) != u32::MAX)
        .unwrap();
    let edits: [(&str, usize, Vec<u8>, &str); 6] = [
        (
            "star count 2^61 (the section sizes overflow)",
            88,
            (1u64 << 61).to_le_bytes().to_vec(),
            "do not fit",
        ),
        (
            "slot count u64::MAX",
            112,
            u64::MAX.to_le_bytes().to_vec(),
            "do not fit",
        ),
        (
            "cell size 1e-300 deg (billions of bands)",
            72,
            1e-300f64.to_le_bytes().to_vec(),
            "invalid build parameters",
        ),
        (
            "pattern bins u32::MAX",
            80,
            u32::MAX.to_le_bytes().to_vec(),
            "invalid build parameters",
        ),
        (
            "the second band starting past the cells",
            bands_at + 4,
            (cells as u32 + 7).to_le_bytes().to_vec(),
            "band index",
        ),
        (
            "a pattern naming star u32::MAX - 1",
            first_slot + 4,
            (u32::MAX - 1).to_le_bytes().to_vec(),
            "beyond",
        ),
    ];
    for (what, at, bytes, expected) in edits {
        let mut v = good.clone();
        v[at..at + bytes.len()].copy_from_slice(&bytes);
        navcal_lis::seal(&mut v);
        let e = Database::from_bytes(v, "edited.lis")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("edited.lis") && e.contains(expected),
            "{what}: {e}"
        );
    }
    let mut resealed = good.clone();
    navcal_lis::seal(&mut resealed);
    assert_eq!(resealed, good, "seal writes the checksum the builder wrote");
}

#[test]
fn solves_noisy_fields_with_false_and_missing_stars_and_a_rough_fov() {
    let db = db_8_16();
    // Fields 8–16°, nominal focal length off by up to ±8 %: the FOV comes from the range.
    let t = run(
        catalog(),
        db,
        200,
        7,
        (8.0, 16.0),
        |rng| noisy(rng.gen_range(8.5..15.0), rng.gen_range(0.92..1.08)),
        None,
    );
    eprintln!(
        "8-16 deg: solved {} of {}, wrong {}, worst FOV error {:.4} %, median {:.2} ms",
        t.solved,
        t.n,
        t.wrong,
        100.0 * t.worst_fov_error,
        median(&t.times_ms)
    );
    assert_eq!((t.wrong, t.imprecise), (0, 0));
    assert!(t.solved >= 198, "{} of {}", t.solved, t.n);
    assert!(t.worst_fov_error < 0.003, "{}", t.worst_fov_error);
}

/// The target: fields 5–20°, false stars, missing stars, 0.5 px noise, a rough
/// focal length; ≥ 99 % solved and no wrong solution accepted in 10 000 images (the
/// release-scale run of scripts/test.sh's --ignored pass; NAVCAL_LIS_IMAGES overrides the
/// count).
#[test]
#[ignore = "10 000 images: run by scripts/test.sh's --ignored pass"]
fn ten_thousand_fields_5_to_20_deg() {
    let n: usize = std::env::var("NAVCAL_LIS_IMAGES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(10_000);
    let t0 = std::time::Instant::now();
    let db = build_database(
        catalog(),
        &BuildParams {
            fov_min_deg: 5.0,
            fov_max_deg: 20.0,
            mag_limit: 8.0,
            ..BuildParams::default()
        },
    )
    .unwrap();
    eprintln!(
        "database 5-20 deg, mag 8: {} patterns, {} stars, {:.1} MB, built in {:.1} s",
        db.header().pattern_count,
        db.header().star_count,
        db.bytes().len() as f64 / 1e6,
        t0.elapsed().as_secs_f64()
    );
    let t = run(
        catalog(),
        &db,
        n,
        2026,
        (5.0, 20.0),
        |rng| {
            let fov = rng.gen_range(5.0..20.0);
            SceneSpec {
                mag_limit: 8.5,
                ..noisy(fov, rng.gen_range(0.95..1.05))
            }
        },
        None,
    );
    eprintln!(
        "5-20 deg: solved {} of {} ({:.2} %), wrong {}, imprecise {}, worst FOV error {:.4} %, median {:.2} ms, p90 {:.2} ms",
        t.solved,
        t.n,
        100.0 * t.solved as f64 / t.n as f64,
        t.wrong,
        t.imprecise,
        100.0 * t.worst_fov_error,
        median(&t.times_ms),
        t.times_ms[t.n * 9 / 10]
    );
    assert_eq!(t.wrong, 0);
    assert_eq!(t.imprecise, 0);
    assert!(t.solved * 100 >= 99 * t.n, "{} of {}", t.solved, t.n);
}

/// Where lost in space stops working: the solve rate against the field of view and the
/// magnitude limit (of the detections and of the database alike), on the 2.5-million-star
/// synthetic catalog (Tycho-2-like, ~60 stars per square degree to magnitude 12), 0.5 px
/// noise, 10 % of the stars missing, one hot pixel; databases over a cap of the sky (region)
/// for fields within ±10 % of the nominal one. Prints the table of docs/images.md.
#[test]
#[ignore = "builds 15 databases on the 2.5-million-star catalog: scripts/test.sh's --ignored pass"]
fn narrow_field_solve_rate_against_fov_and_magnitude() {
    let full = SyntheticCatalog::new(2016, 2_500_000, 12.0).unwrap();
    let fovs: [f64; 5] = [0.29, 0.5, 1.0, 2.0, 4.0];
    let mags = [10.0, 11.0, 12.0];
    let n = 100;
    let mut rate = HashMap::new();
    println!("| FOV (deg) | mag ≤ 10 | mag ≤ 11 | mag ≤ 12 | stars per image at 12 |");
    println!("|---|---|---|---|---|");
    for &fov in &fovs {
        let mut cells = Vec::new();
        let mut stars_at_12 = 0.0;
        for &mag in &mags {
            let region = Region {
                ra_deg: 30.0,
                dec_deg: 40.0,
                radius_deg: (8.0 * fov).max(3.0),
            };
            let db = match build_database(
                &full,
                &BuildParams {
                    fov_min_deg: 0.9 * fov,
                    fov_max_deg: 1.1 * fov,
                    mag_limit: mag,
                    region: Some(region),
                    ..BuildParams::default()
                },
            ) {
                Ok(db) => db,
                // Too few stars for a single 4-star pattern in a field.
                Err(navcal_lis::LisError::Parameter(m)) if m.contains("no pattern") => {
                    rate.insert((fov.to_bits(), mag as i32), 0.0);
                    cells.push("0 % (no pattern)".to_string());
                    continue;
                }
                Err(e) => panic!("{e}"),
            };
            let spec = |rng: &mut ChaCha8Rng| SceneSpec {
                fov_deg: fov * rng.gen_range(0.95..1.05),
                focal_error: 1.0,
                mag_limit: mag,
                false_stars: 1,
                planet: false,
                missing: 0.1,
                noise_px: 0.5,
            };
            let t = run(
                &full,
                &db,
                n,
                99,
                (0.9 * fov, 1.1 * fov),
                spec,
                Some(&region),
            );
            assert_eq!(t.wrong, 0, "fov {fov} mag {mag}");
            if mag == 12.0 {
                let mut rng = ChaCha8Rng::seed_from_u64(99);
                stars_at_12 = (0..20)
                    .map(|_| {
                        scene(
                            &full,
                            &mut rng,
                            &spec(&mut ChaCha8Rng::seed_from_u64(1)),
                            Some(&region),
                        )
                        .dirs
                        .len() as f64
                            - 1.0
                    })
                    .sum::<f64>()
                    / 20.0;
            }
            rate.insert((fov.to_bits(), mag as i32), t.solved as f64 / n as f64);
            cells.push(format!("{:.0} %", 100.0 * t.solved as f64 / n as f64));
        }
        println!("| {fov} | {} | {:.1} |", cells.join(" | "), stars_at_12);
    }
    // Measured (docs/images.md): the paper's 0.29° field with ~5 stars to magnitude 12 is
    // rarely solved; a few degrees are.
    assert!(rate[&(0.29f64.to_bits(), 12)] < 0.5);
    assert!(rate[&(4.0f64.to_bits(), 12)] >= 0.95);
}
