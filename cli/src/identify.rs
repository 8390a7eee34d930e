//! `navcal identify` (docs/spec.md §14.4): reads the camera, stars and attitude files and a
//! catalog, identifies the stars and writes the observation file and the per-image report
//! (both through `navcal_images::batch::identify_files`).

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::Args;

use navcal_catalogs::Catalog;
use navcal_images::batch::{default_report_path, identify_files, IdentifySummary};
use navcal_images::identify::catalog_choice::open_catalog;
use navcal_images::identify::inputs_from_stars;
use navcal_images::identify::lost_in_space::{identify_lost_in_space, LisOptions};
use navcal_images::identify::output::{write_lis_report, write_observation_file};
use navcal_images::identify::stars_input::{read_stars, StarsFile};
use navcal_images::identify::IdentifyOptions;
use navcal_io::camera_file::CameraFile;
use navcal_lis::{build_database, BuildParams, Database};

use crate::progress::Progress;

const ARCSEC: f64 = std::f64::consts::PI / (180.0 * 3600.0);

#[derive(Args, Debug)]
#[command(
    after_help = "Examples (on the stars of `navcal extract --camera render/camera.toml --out stars.csv render/`,
after `navcal render adapters/images/configs/render-small.toml --out render/`):
  navcal identify --camera render/camera.toml --stars stars.csv --attitude render/attitude.csv --catalog synthetic --out ident.csv
  navcal identify --camera render/camera.toml --stars stars.csv --attitude render/attitude.csv --catalog synthetic --prior per-image --out ident.csv --report ident-report.csv
With a catalog file: --catalog hip2.dat --mag-limit 7 (Tycho-2, Hipparcos, Gaia or CSV; --catalog-format when
the kind is not detected).

--prior common: the batch shares one error (the mounting is off): each image with enough stars is
solved on its own, the solutions vote, and the agreed rotation is applied to every image, even one
with a single star. --prior per-image: each image's attitude is off on its own; an image with fewer
than --min-stars matched stars is reported unidentified. --prior auto (default): common when at
least half of the solved images agree, and per image for an image that disagrees; per image when
they do not agree. The observation file keeps the telemetry attitude; the report gives the
correction (docs/spec.md §14.4).

Without --attitude (or with --lost-in-space) each image is solved with no prior (docs/spec.md §14.5),
against a database built by `lis-db build` (--lis-db DB), or built in memory with --fov-deg MIN..MAX
and --lis-mag-limit M: e.g. --catalog hip2.dat --lis-db hip.lis in place of --attitude. The camera file's field of view need only be within --fov-deg (default the database's range); the
observation file's attitude columns then hold the solved attitude, and the report adds
lis_status, fov_deg, false_match_probability, solve_ms, lis_matched and q0..q3."
)]
pub struct IdentifyArgs {
    /// Camera description (TOML, docs/spec.md §8.3): detector, mounting and internal model of the prior.
    #[arg(long)]
    pub camera: PathBuf,
    /// Detected stars (`image,file,s,l,sigma_s,sigma_l,flux,snr,...,flags`, docs/spec.md §14.3).
    #[arg(long)]
    pub stars: PathBuf,
    /// Telemetry attitudes (`image,file,q0,q1,q2,q3[,t]`, scalar first, inertial → ADCS).
    /// Without it each image is solved lost in space (docs/spec.md §14.5).
    #[arg(long)]
    pub attitude: Option<PathBuf>,
    /// Solve each image with no attitude prior (the default without --attitude).
    #[arg(long, conflicts_with = "attitude")]
    pub lost_in_space: bool,
    /// Lost-in-space pattern database (`navcal lis-db build`); without it one is built in
    /// memory from --catalog for --fov-deg and --lis-mag-limit.
    #[arg(long, conflicts_with = "attitude")]
    pub lis_db: Option<PathBuf>,
    /// Lost in space: range of the horizontal field of view, degrees, `MIN..MAX` (or one
    /// value); default the database's range.
    #[arg(long, value_parser = crate::lis_db::parse_fov_range, conflicts_with = "attitude")]
    pub fov_deg: Option<(f64, f64)>,
    /// Lost in space: faintest magnitude of the database built in memory (not with
    /// --lis-db, whose magnitude limit is its own).
    #[arg(long, default_value_t = 7.0, allow_negative_numbers = true, conflicts_with_all = ["attitude", "lis_db"])]
    pub lis_mag_limit: f64,
    /// Lost in space: largest probability that an accepted solution is a chance match.
    #[arg(long, default_value_t = 1e-9, conflicts_with = "attitude")]
    pub false_match_threshold: f64,
    /// `synthetic[:SEED[:COUNT[:MAG_LIMIT]]]` (the simulation's catalog; `synthetic` is the
    /// scenario default) or a catalog file: Tycho-2 `tyc2.dat`, Hipparcos `hip2.dat`, Gaia
    /// `GDR3` binary, or CSV `ra_deg,dec_deg,mag`.
    #[arg(long)]
    pub catalog: String,
    /// Format of the catalog file (tycho2 | hip2 | gaia | csv; detected when omitted).
    #[arg(long)]
    pub catalog_format: Option<String>,
    /// Observation file to write (CSV, docs/spec.md §8.1, with star_id, mag, sigma_s, sigma_l).
    #[arg(long)]
    pub out: PathBuf,
    /// Per-image report CSV (default: OUT's stem and `.identify.csv` beside it, as
    /// `calibrate --images` names it: `--out ident.csv` → `ident.identify.csv`).
    #[arg(long)]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub flags: IdentifyFlags,
}

/// The identification flags, shared by `navcal identify` and `navcal calibrate --images`:
/// the one schema of `navcal_images::identify::request` (the CLI's name for it).
pub type IdentifyFlags = navcal_images::identify::IdentifyRequest;

impl IdentifyArgs {
    /// The identification settings of the flags.
    pub fn options(&self) -> IdentifyOptions {
        self.flags.options()
    }
}

pub fn identify_cmd(a: IdentifyArgs) -> Result<()> {
    // The flags are checked before any file is looked at.
    a.flags.checked()?;
    run_files(
        &a,
        &a.report
            .clone()
            .unwrap_or_else(|| default_report_path(&a.out)),
    )?;
    let camera = crate::camera::read_camera(&a.camera)?;
    let catalog = open_catalog(&a.catalog, a.catalog_format.as_deref())
        .with_context(|| format!("catalog {}", a.catalog))?;
    let Some(attitude) = a.attitude.clone() else {
        let stars = read_stars(&a.stars)?;
        stars.check_detector(&a.stars, &camera.detector)?;
        return lost_in_space(a, &camera, &stars, catalog.as_ref());
    };
    let opts = a.options();
    let report = a
        .report
        .clone()
        .unwrap_or_else(|| default_report_path(&a.out));
    let summary = identify_with_bar(
        &camera,
        &a.stars,
        &attitude,
        catalog.as_ref(),
        &opts,
        &a.out,
        &report,
    )?;
    print_identification(&summary, &opts, &report);
    Ok(())
}

/// [`identify_files`] with a progress bar over the images.
pub fn identify_with_bar(
    camera: &CameraFile,
    stars: &Path,
    attitude: &Path,
    catalog: &dyn Catalog,
    opts: &IdentifyOptions,
    out: &Path,
    report: &Path,
) -> Result<IdentifySummary> {
    let progress = Progress::new();
    progress.say("identifying");
    let summary = identify_files(
        camera,
        stars,
        attitude,
        catalog,
        opts,
        out,
        report,
        &|done, total| progress.step("identifying", done as u64, total as u64),
    )?;
    Ok(summary)
}

/// The identification's summary on stderr: counts, the common correction and the mounting
/// it implies, the magnitude zero point.
pub fn print_identification(summary: &IdentifySummary, opts: &IdentifyOptions, report: &Path) {
    let id = &summary.identification;
    eprintln!(
        "navcal: identified {} of {} images, {} stars of {} detections (prior {}); report {}",
        id.identified_images(),
        id.images.len(),
        summary.rows,
        summary.detections,
        opts.mode.name(),
        report.display()
    );
    match &id.common {
        Some(c) => {
            let v = c.rotation_vector() / ARCSEC;
            eprintln!(
                "navcal: common correction {:.1}\" (camera axes {:.1}, {:.1}, {:.1} arcsec), agreed by {} of {} solved images",
                v.norm(),
                v.x,
                v.y,
                v.z,
                c.images_agreeing,
                c.images_solved
            );
            if let Some(m) = c.mounting {
                let [p, r, y] = m.degrees();
                eprintln!("navcal: mounting implied: pitch {p:.6} roll {r:.6} yaw {y:.6} deg");
            }
        }
        None => eprintln!("navcal: no common correction; images corrected one by one"),
    }
    if let Some(zp) = id.zero_point {
        eprintln!(
            "navcal: magnitude zero point {zp:.3}; {} matches rejected beyond {} mag",
            id.rejected_by_magnitude, opts.max_mag_diff
        );
    }
}

/// `identify` with no attitude prior (docs/spec.md §14.5).
fn lost_in_space(
    a: IdentifyArgs,
    camera: &CameraFile,
    stars: &StarsFile,
    catalog: &dyn Catalog,
) -> Result<()> {
    let db = match &a.lis_db {
        Some(p) => Database::open(p)?,
        None => {
            let Some((lo, hi)) = a.fov_deg else {
                anyhow::bail!(
                    "lost in space (no --attitude) needs a pattern database: --lis-db DB \
                     (built by `navcal lis-db build`), or --fov-deg MIN..MAX to build one in memory"
                );
            };
            let t = std::time::Instant::now();
            let db = build_database(
                catalog,
                &BuildParams {
                    fov_min_deg: lo,
                    fov_max_deg: hi,
                    mag_limit: a.lis_mag_limit,
                    epoch_jyear: a.flags.epoch,
                    ..BuildParams::default()
                },
            )?;
            eprintln!(
                "navcal: built a lost-in-space database in memory ({} patterns, {lo}..{hi} deg, magnitude {}) in {:.1} s",
                db.header().pattern_count,
                a.lis_mag_limit,
                t.elapsed().as_secs_f64()
            );
            db
        }
    };
    let field = field_check(camera, &db, &a);
    if let Some(w) = &field {
        eprintln!("navcal: warning: {w}");
    }
    let images = inputs_from_stars(stars);
    let lis = LisOptions {
        fov_range_deg: a.fov_deg,
        false_match_threshold: a.false_match_threshold,
        ..LisOptions::default()
    };
    let found = identify_lost_in_space(camera, catalog, &db, &images, &a.options(), &lis)?;
    let report = a
        .report
        .clone()
        .unwrap_or_else(|| default_report_path(&a.out));
    let id = &found.identification;
    // The report first: when nothing is identified it is what says why, image by image.
    write_lis_report(&report, &found)?;
    let solved = found.solves.iter().filter(|s| s.q.is_some()).count();
    if solved == 0 {
        anyhow::bail!(
            "lost in space solved none of the {} images, so no star was identified and {} is not written (each image's reason is in {}){}",
            images.len(),
            a.out.display(),
            report.display(),
            if field.is_some() {
                "; the camera's field is outside the database's (the warning above)"
            } else {
                ""
            }
        );
    }
    let rows = write_observation_file(&a.out, &found.images, id)?;
    let mut ms: Vec<f64> = found.solves.iter().map(|s| s.solve_ms).collect();
    ms.sort_by(f64::total_cmp);
    eprintln!(
        "navcal: lost in space: solved {solved} of {} images (median solve {:.2} ms), identified {}, {rows} stars of {} detections; report {}",
        images.len(),
        ms.get(ms.len() / 2).copied().unwrap_or(0.0),
        id.identified_images(),
        stars.detections.len(),
        report.display()
    );
    if let Some(fov) = found.fov_deg {
        eprintln!(
            "navcal: field of view {fov:.4} deg (median over the solved images); focal length {:.2} px used for the assignment",
            found.focal_px
        );
    }
    Ok(())
}

/// The camera file's horizontal field against the database's range, when no --fov-deg
/// says otherwise: a field outside it cannot be solved (the database has no patterns at that
/// scale), which is worth saying before the solves fail one by one.
fn field_check(camera: &CameraFile, db: &Database, a: &IdentifyArgs) -> Option<String> {
    if a.fov_deg.is_some() {
        return None;
    }
    let half = camera.detector.width as f64 / 2.0;
    let fov = 2.0 * (half / camera.internal.focal_px()).atan().to_degrees();
    let h = db.header();
    // The solver searches the database's range; a camera file's focal length may be rough,
    // but not by a factor of 1.5.
    if fov >= h.fov_min_deg / 1.5 && fov <= h.fov_max_deg * 1.5 {
        return None;
    }
    Some(format!(
        "{}'s horizontal field is {fov:.3}°, outside the database's {}..{}°: build one for this camera (`navcal lis-db build --fov-deg {:.2}..{:.2}`) or give --fov-deg if the camera file's focal length is wrong",
        a.camera.display(),
        h.fov_min_deg,
        h.fov_max_deg,
        fov / 1.2,
        fov * 1.2
    ))
}

/// `report`: the report path the command writes (its default included).
fn run_files(a: &IdentifyArgs, report: &Path) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input("--camera", &a.camera)
        .input("--stars", &a.stars)
        .input_opt("--attitude", a.attitude.as_ref())
        .input_opt("--lis-db", a.lis_db.as_ref())
        .input_opt("--catalog", crate::run_files::catalog_file(&a.catalog))
        .output("--out", &a.out)
        .output("--report", report)
        .check()?;
    Ok(())
}
