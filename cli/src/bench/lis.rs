//! `navcal bench lis` (docs/benchmarks.md, "Lost in space"): navcal's lost-in-space solve
//! side by side with cedar-solve on the same centroids. Star fields of the 11.4° test camera
//! (1024 × 768 px, the real images' lens) are projected from Hipparcos at seeded random
//! attitudes, to magnitude 8 (cedar's default database's limit), with 0.5 px noise, 10 % of
//! the stars missing and two false stars; both solvers get the field of view only as their
//! database's range (10–30° for cedar's default database, and navcal's built for the same
//! range and magnitude from the same catalog). The peer is checked before anything is built.

use std::path::{Path, PathBuf};
use std::process::Command;

use anyhow::{bail, Context, Result};
use clap::Args;
use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, StandardNormal};

use navcal_images::identify::catalog_choice::open_catalog;
use navcal_images::identify::lost_in_space::nominal_field;
use navcal_io::camera_file::CameraFile;
use navcal_lis::{build_database, solve, BuildParams, SolveParams};

#[derive(Args, Debug)]
pub struct BenchLisOptions {
    /// `bench lis`: Hipparcos `hip2.dat` (cedar's default database is Hipparcos).
    #[arg(long)]
    pub catalog: Option<String>,
    /// `bench lis`: star fields solved.
    #[arg(long, default_value_t = 200)]
    pub images: usize,
    /// `bench lis`: Python of the cedar-solve venv.
    #[arg(long, default_value = "target/cedar-venv/bin/python")]
    pub cedar_python: PathBuf,
    /// `bench lis`: the peer script.
    #[arg(long, default_value = "docs/bench/lis_peer.py")]
    pub lis_peer: PathBuf,
}

const WIDTH: f64 = 1024.0;
const HEIGHT: f64 = 768.0;
const FOV_DEG: f64 = 11.4;

fn check_cedar(python: &Path, peer: &Path) -> Result<()> {
    let how = "python3 -m venv target/cedar-venv && target/cedar-venv/bin/pip install cedar-solve \
               (it pins numpy 1.26, hence its own venv), or --cedar-python PATH";
    if !python.exists() {
        bail!(
            "the cedar-solve venv is missing ({} not found): {how}",
            python.display()
        );
    }
    let o = Command::new(python)
        .args(["-c", "import tetra3, numpy"])
        .output()
        .with_context(|| format!("running {}", python.display()))?;
    if !o.status.success() {
        bail!(
            "{} cannot import cedar-solve's tetra3: {}; {how}",
            python.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        );
    }
    if !peer.exists() {
        bail!(
            "the peer script {} is missing (run from the repository root)",
            peer.display()
        );
    }
    Ok(())
}

/// A field's true inertial → camera matrix and its centroids `(s, l)`, brightest first.
type Field = (Matrix3<f64>, Vec<(f64, f64)>);

fn random_attitude(rng: &mut ChaCha8Rng) -> Matrix3<f64> {
    let q: [f64; 4] = std::array::from_fn(|_| StandardNormal.sample(rng));
    UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]))
        .to_rotation_matrix()
        .into_inner()
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

pub fn bench_lis(a: &BenchLisOptions, seed: u64) -> Result<()> {
    check_cedar(&a.cedar_python, &a.lis_peer)?;
    let Some(spec) = &a.catalog else {
        bail!("navcal bench lis needs --catalog hip2.dat (eval \"$(bash scripts/fetch-test-catalogs.sh)\" gives $NAVCAL_HIP2_FILE)");
    };
    let catalog = open_catalog(spec, None).with_context(|| format!("catalog {spec}"))?;
    let focal_mm = 0.5 * WIDTH * 0.0069 / (0.5 * FOV_DEG.to_radians()).tan();
    let camera = CameraFile::parse(
        &format!(
            "[detector]\nwidth = 1024\nheight = 768\npixel_pitch_mm = 0.0069\n\
             [external]\npitch_deg = 0.0\nroll_deg = 0.0\nyaw_deg = 0.0\n\
             [internal]\nmodel = \"pinhole\"\nfocal_mm = {focal_mm}\nx0_px = 0.0\ny0_px = 0.0\n"
        ),
        "<bench camera>",
    )?;
    let model = camera.internal.as_ref();
    let t = std::time::Instant::now();
    let db = build_database(
        catalog.as_ref(),
        &BuildParams {
            fov_min_deg: 10.0,
            fov_max_deg: 30.0,
            mag_limit: 8.0,
            ..BuildParams::default()
        },
    )?;
    let build_s = t.elapsed().as_secs_f64();
    let fields = make_fields(a, seed, catalog.as_ref(), model);
    let navcal = solve_navcal(&db, &fields, model);
    let cedar = solve_cedar(a, &fields)?;
    print_table(&fields, &navcal, cedar, (&db, build_s));
    Ok(())
}

/// How one solver did on the fields.
struct Outcome {
    ok: usize,
    wrong: usize,
    /// Solve times, ms.
    solve_ms: Vec<f64>,
    /// Wall time per call, ms (cedar-solve's, around its call).
    wall_ms: Vec<f64>,
    /// The worst field-of-view error of a correct solution, degrees.
    fov_err: f64,
}

/// The fields: centroids (s, l), brightest first, and the truth.
fn make_fields(
    a: &BenchLisOptions,
    seed: u64,
    catalog: &dyn navcal_catalogs::Catalog,
    model: &dyn navcal_models::camera::CameraModel,
) -> Vec<Field> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let noise = Normal::new(0.0, 0.5).unwrap();
    let radius = (0.5 * WIDTH).hypot(0.5 * HEIGHT) / model.focal_px();
    let mut fields: Vec<Field> = Vec::with_capacity(a.images);
    for _ in 0..a.images {
        let c = random_attitude(&mut rng);
        let bore = c.transpose() * Vector3::z();
        let mut det: Vec<(f64, f64, f64)> = Vec::new();
        for st in catalog.cone(&bore, radius.atan() + 0.01, 8.0, 2024.0) {
            if rng.gen::<f64>() < 0.1 {
                continue;
            }
            let Ok(p) = model.project(&(c * st.direction)) else {
                continue;
            };
            let (s, l) = (p.x + noise.sample(&mut rng), p.y + noise.sample(&mut rng));
            if (0.0..WIDTH - 1.0).contains(&s) && (0.0..HEIGHT - 1.0).contains(&l) {
                det.push((st.mag + 0.2 * noise.sample(&mut rng), s, l));
            }
        }
        for _ in 0..2 {
            det.push((
                rng.gen_range(2.0..8.0),
                rng.gen_range(0.0..WIDTH - 1.0),
                rng.gen_range(0.0..HEIGHT - 1.0),
            ));
        }
        det.sort_by(|x, y| x.0.total_cmp(&y.0));
        fields.push((c, det.iter().map(|d| (d.1, d.2)).collect()));
    }

    fields
}

/// navcal's `solve` on each field's lines of sight.
fn solve_navcal(
    db: &navcal_lis::Database,
    fields: &[Field],
    model: &dyn navcal_models::camera::CameraModel,
) -> Outcome {
    let footprint = nominal_field(model);
    let params = SolveParams::for_range(10.0, 30.0, 3.0 / model.focal_px());
    let (mut ok, mut wrong) = (0usize, 0usize);
    let mut times = Vec::new();
    let mut fov_err: f64 = 0.0;
    for (c, cents) in fields {
        let dirs: Vec<Vector3<f64>> = cents
            .iter()
            .map(|&(s, l)| model.line_of_sight(s, l))
            .collect();
        let out = solve(db, &dirs, &footprint, &params);
        times.push(out.elapsed.as_secs_f64() * 1e3);
        if let Ok(sol) = out.result {
            let e = Rotation3::from_matrix_unchecked(sol.rotation * c.transpose()).scaled_axis();
            if e.xy().norm().to_degrees() > 0.1 {
                wrong += 1;
            } else {
                ok += 1;
                fov_err = fov_err.max((sol.fov_deg - FOV_DEG).abs());
            }
        }
    }

    Outcome {
        ok,
        wrong,
        solve_ms: times,
        wall_ms: Vec::new(),
        fov_err,
    }
}

/// cedar-solve on the same centroids, (y, x) = (l, s).
fn solve_cedar(a: &BenchLisOptions, fields: &[Field]) -> Result<Outcome> {
    let dir = tempfile::tempdir()?;
    let json = dir.path().join("centroids.json");
    let images: Vec<serde_json::Value> = fields
        .iter()
        .map(|(_, cents)| {
            serde_json::json!({"centroids": cents.iter().map(|&(s, l)| [l, s]).collect::<Vec<_>>()})
        })
        .collect();
    std::fs::write(
        &json,
        serde_json::to_string(&serde_json::json!({
            "width": WIDTH, "height": HEIGHT, "fov_estimate": null, "images": images
        }))?,
    )?;
    let o = Command::new(&a.cedar_python)
        .arg(&a.lis_peer)
        .arg(&json)
        .output()
        .context("running the cedar-solve peer")?;
    if !o.status.success() {
        bail!(
            "the cedar-solve peer failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
    }
    let (mut c_ok, mut c_wrong) = (0usize, 0usize);
    let (mut c_solve, mut c_wall) = (Vec::new(), Vec::new());
    for (line, (c, _)) in String::from_utf8_lossy(&o.stdout).lines().zip(fields) {
        let v: serde_json::Value = serde_json::from_str(line).context("a peer line")?;
        c_wall.push(v["wall_ms"].as_f64().unwrap_or(f64::NAN));
        if let Some(t) = v["t_solve_ms"].as_f64() {
            c_solve.push(t);
        }
        if v["solved"].as_bool() == Some(true) {
            let (ra, dec) = (
                v["ra"].as_f64().unwrap_or(0.0).to_radians(),
                v["dec"].as_f64().unwrap_or(0.0).to_radians(),
            );
            let b = Vector3::new(dec.cos() * ra.cos(), dec.cos() * ra.sin(), dec.sin());
            let truth = c.transpose() * Vector3::z();
            if b.angle(&truth).to_degrees() > 0.1 {
                c_wrong += 1;
            } else {
                c_ok += 1;
            }
        }
    }
    Ok(Outcome {
        ok: c_ok,
        wrong: c_wrong,
        solve_ms: c_solve,
        wall_ms: c_wall,
        fov_err: f64::NAN,
    })
}

/// The side-by-side table.
fn print_table(
    fields: &[Field],
    navcal: &Outcome,
    mut cedar: Outcome,
    (db, build_s): (&navcal_lis::Database, f64),
) {
    let (ok, wrong, fov_err) = (navcal.ok, navcal.wrong, navcal.fov_err);
    let mut times = navcal.solve_ms.clone();
    let (c_ok, c_wrong) = (cedar.ok, cedar.wrong);
    let c_solve = &mut cedar.solve_ms;
    let c_wall = &mut cedar.wall_ms;
    let n = fields.len() as f64;
    println!("\n### Lost in space: navcal against cedar-solve (same centroids)\n");
    println!("| measure | navcal | cedar-solve | unit | note |");
    println!("|---|---|---|---|---|");
    println!(
        "| solved | {:.1} | {:.1} | % | {} fields of 11.4°, Hipparcos ≤ 8, 0.5 px, 10 % missing, 2 false stars |",
        100.0 * ok as f64 / n,
        100.0 * c_ok as f64 / n,
        fields.len()
    );
    println!("| wrong accepted | {wrong} | {c_wrong} | images | boresight > 0.1° from the truth |");
    println!(
        "| median solve time | {:.3} | {:.3} | ms | navcal: `solve` alone; cedar: its T_solve |",
        percentile(&mut times.clone(), 0.5),
        percentile(c_solve, 0.5)
    );
    println!(
        "| 90th percentile solve time | {:.3} | {:.3} | ms | |",
        percentile(&mut times, 0.9),
        percentile(&mut c_solve.clone(), 0.9)
    );
    println!(
        "| median wall time per call | | {:.3} | ms | cedar: around solve_from_centroids |",
        percentile(c_wall, 0.5)
    );
    println!("| worst FOV error | {fov_err:.4} | | deg | navcal, solved from 10–30° |");
    println!(
        "| database | {:.1} MB, {} patterns, built in {build_s:.1} s | 712 068 patterns (shipped) | | both 10–30°, mag 8 |",
        db.bytes().len() as f64 / 1e6,
        db.header().pattern_count
    );
}
