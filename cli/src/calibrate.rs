//! `calibrate` and `los`, exactly as docs/spec.md §9 fixes their flags.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;

use navcal_estimator::EstimationError;
use navcal_images::batch::{extract_batch, list_images};
use navcal_images::identify::catalog_choice::open_catalog;
use navcal_io::attitude_file::AttitudeWriter;
use navcal_io::calib_file::{Calibration, InputInfo, SKIPPED_ROWS_IN_JSON};
use navcal_io::camera_file::CameraFile;
use navcal_io::checkpoint::{CheckpointDir, Fingerprint};
use navcal_io::observations::arrow::ObservationInput;
use navcal_io::observations::csv::{near_miss, ScanStats};
use navcal_io::observations::skipped::{BadRows, SkippedRows};
use navcal_io::pixels::{run_los_with, Frame};
use navcal_models::problems::AttitudeCorrection;
use navcal_pipeline::request::CalibrationRequest;
use navcal_pipeline::{self as pipeline};

use crate::progress::Progress;

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  navcal calibrate --camera camera.toml --obs obs.csv --out calib.json
  navcal calibrate --camera camera.toml --obs obs.csv --out calib.json --scheme joint --model strict --solver lm
  navcal calibrate --camera camera.toml --obs obs2.csv --out calib2.json --scheme external-only --from calib.json
  navcal calibrate --camera camera.toml --obs obs.csv --out calib.json --attitude-sigma-arcsec 3 --centroid-sigma-px 0.3
  navcal calibrate --camera camera.toml --obs obs.csv --out calib.json --attitude-sigma-arcsec 3 --centroid-sigma-px 0.3 --attitude-out attitude.csv
  navcal calibrate --camera camera.toml --obs obs.csv --out calib.json --centroid-sigma-from-file --centroid-sigma-px 0.3
  navcal calibrate --camera camera.toml --obs obs.csv --out calib.json --engine onboard
From star images (docs/spec.md §14.6; after `navcal render adapters/images/configs/render-small.toml --out render/`):
  navcal calibrate --camera render/camera.toml --images render/ --attitude render/attitude.csv --catalog synthetic --out calib.json --model pinhole --scheme external-only
  (writes calib.stars.csv, calib.obs.csv and calib.identify.csv beside calib.json)")]
#[command(group(clap::ArgGroup::new("input").args(["obs", "images"]).required(true)))]
pub struct CalibrateArgs {
    /// Camera description (TOML, docs/spec.md §8.3): detector, initial external and internal parameters.
    #[arg(long)]
    pub camera: PathBuf,
    /// Observations (CSV, docs/spec.md §8; or an Arrow IPC or Parquet file with the same
    /// columns, recognised by its magic bytes — see `navcal convert`).
    #[arg(long)]
    pub obs: Option<PathBuf>,
    /// Calibration result to write (JSON).
    #[arg(long)]
    pub out: PathBuf,
    /// How to calibrate: the options every front end shares (scheme, model, solver, weights,
    /// robust loss, --fix/--free, threads, iteration cap).
    #[command(flatten)]
    pub request: CalibrationRequest,
    /// Earlier calibration whose internal model and external angles are the starting point.
    #[arg(long)]
    pub from: Option<PathBuf>,
    /// Write each image's estimated attitude correction (corrected quaternion, correction
    /// per ADCS axis and its 1-σ, arcsec; CSV, docs/spec.md §8.7). Needs
    /// --attitude-sigma-arcsec.
    #[arg(long, value_name = "FILE")]
    pub attitude_out: Option<PathBuf>,
    /// Directory to save the run's state in, and resume from.
    #[arg(long)]
    pub checkpoint: Option<PathBuf>,
    /// Re-read the observation file on every solver pass instead of spilling the validated
    /// observations once to a binary scratch file (120 bytes a row, in $TMPDIR or
    /// --scratch-dir). Either way memory stays constant in the number of rows.
    #[arg(long)]
    pub no_spill: bool,
    /// Directory for the scratch file (default: the system temporary directory).
    #[arg(long, value_name = "DIR")]
    pub scratch_dir: Option<PathBuf>,
    /// Write the calibration and exit 0 even when a stage stopped at its iteration cap (the
    /// JSON's `verdict` says so); for experiments. Without it that is exit status 3.
    #[arg(long)]
    pub allow_unconverged: bool,
    /// Skip every bad observation row (unparsable or non-finite field, wrong field count,
    /// centroid off the detector, quaternion not unit or disagreeing with its image's…)
    /// instead of stopping at the first; each is listed on stderr as FILE:LINE:COLUMN: reason
    /// and counted in the JSON (`input.skipped_rows`, docs/spec.md §8.4).
    #[arg(long)]
    pub skip_bad_rows: bool,
    /// host (navcal's estimator) | onboard (the no_std flight core of docs/onboard.md: the
    /// stepwise, internal-only or external-only scheme, the polynomial model, Gauss-Newton,
    /// optionally --attitude-sigma-arcsec; any other option is an error naming it).
    #[arg(long, default_value = "host", value_parser = ["host", "onboard"])]
    pub engine: String,
    /// Star images instead of --obs (files, or directories of image files in name order;
    /// docs/spec.md §14.6): extracted and identified with the defaults of `navcal extract`
    /// and `navcal identify`, writing OUT's stem `.stars.csv`, `.obs.csv` and `.identify.csv`
    /// beside --out, then calibrated from that observation file. Needs --attitude and --catalog.
    #[arg(long, value_name = "IMAGE_OR_DIR", num_args = 1.., requires_all = ["attitude", "catalog"], help_heading = IMAGES)]
    pub images: Vec<PathBuf>,
    /// With --images: the telemetry attitudes (`image,file,q0,q1,q2,q3[,t]`, docs/spec.md §14.4).
    #[arg(long, requires = "images", conflicts_with = "obs", help_heading = IMAGES)]
    pub attitude: Option<PathBuf>,
    /// With --images: the catalog to identify against (as `navcal identify --catalog`).
    #[arg(long, requires = "images", conflicts_with = "obs", help_heading = IMAGES)]
    pub catalog: Option<String>,
    /// With --images: the catalog file's format (tycho2 | hip2 | gaia | csv; detected when omitted).
    #[arg(long, requires = "catalog", conflicts_with = "obs", help_heading = IMAGES)]
    pub catalog_format: Option<String>,
    /// With --images: how the stars are extracted (as `navcal extract`).
    #[command(flatten)]
    pub extract: crate::extract::ExtractFlags,
    /// With --images: how they are identified (as `navcal identify`).
    #[command(flatten)]
    pub identify: crate::identify::IdentifyFlags,
}

/// The help heading of `--images` and the flags that only go with it.
const IMAGES: &str = "From images (instead of --obs)";

/// A solve that stopped at its iteration cap (exit status 3, docs/spec.md §10).
#[derive(Debug)]
pub struct Unconverged(pub String);

impl std::fmt::Display for Unconverged {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for Unconverged {}

pub fn calibrate(a: CalibrateArgs) -> Result<()> {
    let request = &a.request;
    // The request checks the flags again in `prepare`; checking first keeps a bad flag
    // reported before any file is looked at.
    request.checked()?;
    images_flags(&a)?;
    run_files(&a)?;
    if a.attitude_out.is_some() && request.attitude_sigma_arcsec.is_none() {
        bail!("--attitude-out needs --attitude-sigma-arcsec: the per-image attitude corrections are estimated only when the attitude error is modelled (give its σ per axis in arcseconds)");
    }
    let camera = crate::camera::read_camera(&a.camera)?;
    let obs = match &a.obs {
        Some(p) => p.clone(),
        None => front_half(&a, &camera)?,
    };
    let from = match &a.from {
        Some(p) => Some((p.as_path(), Calibration::read(p)?)),
        None => None,
    };
    if let Some(w) = from
        .as_ref()
        .and_then(|(p, c)| pipeline::determination::from_warning(&camera, p, c))
    {
        eprintln!("navcal: warning: {w}");
    }
    let prepared = request.prepare(&camera, from.as_ref().map(|(p, c)| (*p, c)))?;
    let cfg = &prepared.cfg;
    if a.engine == "onboard" {
        onboard_flags(&a)?;
        navcal_onboard::host::plan(prepared.start.as_ref(), cfg)?;
    }
    let (file, stats) = open_observations(&a, &obs, &camera, cfg)?;
    prepared.check_rows(&obs.display().to_string(), stats.rows)?;
    for w in prepared.warnings(&obs.display().to_string(), stats.rows) {
        eprintln!("navcal: warning: {w}");
    }
    let mut attitude_file = match &a.attitude_out {
        Some(p) => Some(AttitudeWriter::create(p)?),
        None => None,
    };
    let mut write_attitude = |c: &AttitudeCorrection| -> Result<(), EstimationError> {
        match attitude_file.as_mut() {
            Some(w) => w.write(c).map_err(|e| EstimationError::Source(Box::new(e))),
            None => Ok(()),
        }
    };
    let attitudes: Option<&mut pipeline::AttitudeSink<'_>> = match a.attitude_out {
        Some(_) => Some(&mut write_attitude),
        None => None,
    };
    let run = match &a.checkpoint {
        None if a.engine == "onboard" => {
            let mut file = file;
            navcal_onboard::host::calibrate(
                &prepared.mounting0,
                prepared.start.as_ref(),
                &mut file,
                cfg,
            )
        }
        None => prepared.run(file, None, &mut |_| Ok(()), attitudes),
        Some(dir) => {
            let fp = fingerprint(&a, &obs, &prepared)?;
            let (mut store, resume) = CheckpointDir::open(dir, fp.finish())?;
            if resume.is_some() {
                eprintln!("navcal: resuming from {}", dir.join("state.json").display());
            }
            prepared.run(file, resume, &mut |st| store.save(st), attitudes)
        }
    }
    .map_err(|e| implausible_camera(e, &a.camera, &camera))
    .with_context(|| format!("calibrating from {}", obs.display()))?;
    let calib = prepared.finish(&run, input_info(&obs, &stats));
    let verdict = calib
        .verdict
        .clone()
        .expect("to_calibration gives a verdict");
    if verdict.status != "converged" && !a.allow_unconverged {
        return Err(Unconverged(format!(
            "{}; no calibration written (--allow-unconverged writes it anyway)",
            verdict.message.unwrap_or_default()
        ))
        .into());
    }
    calib.write(&a.out)?;
    if let (Some(w), Some(p)) = (attitude_file, &a.attitude_out) {
        let images = w.rows();
        w.commit()?;
        eprintln!(
            "navcal: wrote the attitude corrections of {images} images to {}",
            p.display()
        );
    }
    report_written(&a, &calib, &verdict);
    crate::report::print_outcome(&run, cfg, prepared.start.focal_px());
    if let Some(w) = pipeline::determination::whitened_warning(&run, cfg, prepared.start.focal_px())
    {
        eprintln!("navcal: warning: {w}");
    }
    if let Some(w) = pipeline::determination::mounting_prior_warning(
        &run,
        cfg,
        prepared.start.focal_px(),
        stats.images,
    ) {
        eprintln!("navcal: warning: {w}");
    }
    if !calib.flagged.is_empty() {
        eprintln!(
            "navcal: robust loss flagged {} of {} rows (listed in {})",
            calib.flagged.len(),
            stats.rows,
            a.out.display()
        );
    }
    Ok(())
}

/// The observation file opened, scanned (and spilled) once, grouped by image under the
/// attitude term; its skipped rows and near-miss column names reported.
fn open_observations(
    a: &CalibrateArgs,
    obs: &std::path::Path,
    camera: &CameraFile,
    cfg: &pipeline::CalibrateConfig,
) -> Result<(ObservationInput, ScanStats)> {
    let mut file = ObservationInput::open(obs, camera.detector)?
        .with_bad_rows(bad_rows_policy(a.skip_bad_rows));
    let stats = file.scan(!a.no_spill, a.scratch_dir.as_deref())?;
    report_skipped(obs, &stats.skipped);
    if cfg.attitude_sigma_arcsec.is_some() {
        file.group_by_image()?;
        if let Some(r) = stats.first_reappearance {
            eprintln!(
                "navcal: {}:{}: image {} reappears after rows of other images; its rows are \
grouped by image through the scratch file for the per-image attitude term",
                obs.display(),
                r.line,
                r.image
            );
        }
    }
    for c in &stats.ignored_columns {
        if let Some(known) = near_miss(c) {
            eprintln!(
                "navcal: warning: {}: column `{c}` is not used; did you mean `{known}`? (docs/spec.md §8.1)",
                obs.display()
            );
        }
    }
    Ok((file, stats))
}

/// What a checkpoint must have been started with to be resumed: the input files and every
/// option that changes the answer (the thread count included: it changes the rounding).
fn fingerprint(
    a: &CalibrateArgs,
    obs: &std::path::Path,
    prepared: &pipeline::request::Prepared,
) -> Result<Fingerprint> {
    let request = &a.request;
    let (degree, robust_k) = (prepared.degree, prepared.robust_k);
    let mut fp = Fingerprint::new();
    fp.file(obs)?;
    fp.file(&a.camera)?;
    if let Some(f) = &a.from {
        fp.file(f)?;
    }
    fp.text(&format!(
        "{}|{}|{}|{}|{:?}{}|{:?}|{}|{}{}",
        request.scheme,
        request.model,
        degree,
        request.solver,
        request.centroid_sigma_px,
        if request.centroid_sigma_from_file {
            "|per-row"
        } else {
            ""
        },
        request.attitude_sigma_arcsec,
        request.robust,
        robust_k,
        if request.fix.is_empty() && request.free.is_empty() {
            String::new()
        } else {
            format!("|fix={:?}|free={:?}", request.fix, request.free)
        }
    ));
    // The thread count changes the rounding of the merged sums; a resumed run must
    // use the one it started with to give the identical result.
    let resolved = match request.threads {
        0 => rayon::current_num_threads(),
        n => n,
    };
    if resolved != 1 {
        fp.text(&format!("threads={resolved}"));
    }
    Ok(fp)
}

/// The observations as the calibration file describes them (docs/spec.md §8.4).
fn input_info(obs: &std::path::Path, stats: &ScanStats) -> InputInfo {
    InputInfo {
        obs_file: obs.display().to_string(),
        rows: stats.rows,
        images: stats.images,
        skipped_rows: stats.skipped.count,
        skipped: stats
            .skipped
            .listed
            .iter()
            .take(SKIPPED_ROWS_IN_JSON)
            .cloned()
            .collect(),
    }
}

/// The warnings a written calibration comes with: an unconverged one written anyway, the
/// screening's, and the rows excluded as unevaluable.
fn report_written(
    a: &CalibrateArgs,
    calib: &Calibration,
    verdict: &navcal_io::calib_file::Verdict,
) {
    if let Some(m) = &verdict.message {
        eprintln!(
            "navcal: warning: {m}; written to {} anyway (--allow-unconverged)",
            a.out.display()
        );
    }
    if let Some(w) = calib.screening.as_ref().and_then(|s| s.warning.as_ref()) {
        eprintln!("navcal: warning: {w}");
    }
    let excluded = calib.flagged.iter().filter(|f| f.reason.is_some());
    let lines: Vec<String> = excluded.map(|f| f.line.to_string()).collect();
    if !lines.is_empty() {
        eprintln!(
            "navcal: excluded {} rows that cannot be evaluated at the solution (lines {}; listed in {})",
            lines.len(),
            lines.join(", "),
            a.out.display()
        );
    }
}

/// The flags `--engine onboard` cannot honour (the core keeps no checkpoint, does not
/// recover attitudes, folds on one thread).
fn onboard_flags(a: &CalibrateArgs) -> Result<()> {
    for (given, flag) in [
        (a.checkpoint.is_some(), "--checkpoint"),
        (a.attitude_out.is_some(), "--attitude-out"),
        (a.request.threads > 1, "--threads above 1"),
    ] {
        if given {
            bail!("--engine onboard does not support {flag} (docs/onboard.md); use --engine host");
        }
    }
    Ok(())
}

/// A row the models cannot evaluate, when the camera file already looked wrong: the camera
/// file, not a misidentified star, is the likely cause, and `--robust` would only hide rows.
fn implausible_camera(
    e: pipeline::PipelineError,
    path: &std::path::Path,
    camera: &CameraFile,
) -> anyhow::Error {
    let warnings = camera.plausibility();
    match (&e, warnings.first()) {
        // The warning itself was printed when the camera file was read: named, not repeated.
        (pipeline::PipelineError::Unevaluable { line, reason }, Some(_)) => anyhow::anyhow!(
            "line {line}: {reason}: the row cannot be evaluated, and {} looks wrong (the warning above): fix the camera file first (a robust loss would only hide the rows it cannot fit)",
            path.display()
        ),
        _ => e.into(),
    }
}

/// The extraction and identification flags: checked before any file is read with
/// `--images`, and refused with `--obs`, where there is nothing to extract (a `--psf-sigma-px`
/// that silently does nothing makes a user believe it was used).
fn images_flags(a: &CalibrateArgs) -> Result<()> {
    if a.obs.is_none() {
        a.extract
            .options()
            .validate()
            .map_err(|e| anyhow::anyhow!("--{e}"))?;
        a.identify.checked()?;
        return Ok(());
    }
    let mut given = changed_keys(&a.extract, &crate::extract::ExtractFlags::default());
    given.extend(changed_keys(
        &a.identify,
        &crate::identify::IdentifyFlags::default(),
    ));
    if !given.is_empty() {
        let flags: Vec<String> = given
            .iter()
            .map(|k| format!("--{}", k.replace('_', "-")))
            .collect();
        bail!(
            "{} only go{} with --images (they set how stars are extracted and identified); with --obs the stars are already measured: drop {}",
            flags.join(", "),
            if flags.len() == 1 { "es" } else { "" },
            if flags.len() == 1 { "it" } else { "them" }
        );
    }
    Ok(())
}

/// The keys of `value`'s JSON object that differ from `default`'s (the flags a user set).
fn changed_keys<T: serde::Serialize>(value: &T, default: &T) -> Vec<String> {
    let (Ok(serde_json::Value::Object(v)), Ok(serde_json::Value::Object(d))) =
        (serde_json::to_value(value), serde_json::to_value(default))
    else {
        return Vec::new();
    };
    v.into_iter()
        .filter(|(k, x)| d.get(k) != Some(x))
        .map(|(k, _)| k)
        .collect()
}

/// `--images`: extract and identify with the extraction and identification flags (those of
/// `navcal extract` and `navcal identify`, the same defaults), writing the stars, observation and report files beside `--out`; returns the
/// observation file to calibrate from.
fn front_half(a: &CalibrateArgs, camera: &CameraFile) -> Result<PathBuf> {
    let [(_, stars), (_, obs), (_, report)] = beside_out(&a.out);
    let extract = a.extract.options();
    let images = list_images(&a.images)?;
    let progress = Progress::bar(images.len() as u64, "extracting");
    let ex = extract_batch(
        camera,
        &images,
        &extract,
        &stars,
        &mut |s| progress.println(&crate::extract::skip_line(s)),
        &mut |done, _| progress.set(done as u64),
    )?;
    drop(progress);
    eprintln!(
        "navcal: extracted {} stars from {} of {} images -> {}",
        ex.stars,
        ex.extracted,
        ex.images,
        stars.display()
    );
    let spec = a.catalog.as_deref().expect("clap requires --catalog");
    let catalog = open_catalog(spec, a.catalog_format.as_deref())
        .with_context(|| format!("catalog {spec}"))?;
    let opts = a.identify.options();
    let id = crate::identify::identify_with_bar(
        camera,
        &stars,
        a.attitude.as_deref().expect("clap requires --attitude"),
        catalog.as_ref(),
        &opts,
        &obs,
        &report,
    )?;
    crate::identify::print_identification(&id, &opts, &report);
    eprintln!("navcal: calibrating from {}", obs.display());
    Ok(obs)
}

/// The stars, observation and identification files `--images` writes beside `--out`:
/// OUT's stem with `.stars.csv`, `.obs.csv` and `.identify.csv`.
pub(crate) fn beside_out(out: &std::path::Path) -> [(&'static str, PathBuf); 3] {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "calib".into());
    let [stars, obs] =
        [".stars.csv", ".obs.csv"].map(|suffix| out.with_file_name(format!("{stem}{suffix}")));
    [
        ("stars", stars),
        ("observation", obs),
        (
            "identification",
            navcal_images::batch::default_report_path(out),
        ),
    ]
}

pub(crate) fn bad_rows_policy(skip: bool) -> BadRows {
    if skip {
        BadRows::Skip
    } else {
        BadRows::Fail
    }
}

/// The `--skip-bad-rows` listing on stderr: a count, then one `FILE:LINE:COLUMN: reason`
/// line per row up to the listing cap and `… and N more`.
pub(crate) fn report_skipped(path: &std::path::Path, skipped: &SkippedRows) {
    if skipped.count == 0 {
        return;
    }
    eprintln!(
        "navcal: skipped {} bad row{} of {} (--skip-bad-rows):",
        skipped.count,
        if skipped.count == 1 { "" } else { "s" },
        path.display()
    );
    for line in skipped.report_lines(path) {
        eprintln!("{line}");
    }
}

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  navcal los --calib calib.json --pixels pixels.csv               # s,l -> ADCS frame
  navcal los --calib calib.json --pixels pixq.csv --frame inertial  # s,l,q0,q1,q2,q3 -> inertial
  navcal los --calib calib.json --pixels pixels.csv --frame-column # s,l,x,y,z,frame (names it)")]
pub struct LosArgs {
    /// Calibration result (JSON).
    #[arg(long)]
    pub calib: PathBuf,
    /// Pixels (CSV with header `s,l` or `s,l,q0,q1,q2,q3`).
    #[arg(long)]
    pub pixels: PathBuf,
    /// adcs | inertial
    #[arg(long, default_value = "adcs")]
    pub frame: String,
    /// Time (s) to evaluate a calibration with a time or orbit dependence at, for rows
    /// without a `t` column (docs/spec.md §15).
    #[arg(long = "t", value_name = "SECONDS")]
    pub t: Option<f64>,
    /// Temperature (°C) to evaluate a calibration with a temperature dependence at, for
    /// rows without a `temp_c` column (docs/spec.md §15).
    #[arg(long = "temp-c", value_name = "CELSIUS", allow_negative_numbers = true)]
    pub temp_c: Option<f64>,
    /// Add a trailing `frame` column (`adcs` or `inertial` on every row): the output names
    /// its frame. Without it the header stays `s,l,x,y,z` (docs/spec.md §8.5).
    #[arg(long)]
    pub frame_column: bool,
}

/// Whether a pixels file's header has the attitude columns (its first line, as the reader
/// reads it; an unreadable file is left to the reader's error).
fn pixels_have_attitudes(path: &std::path::Path) -> bool {
    use std::io::BufRead;
    let Ok(f) = std::fs::File::open(path) else {
        return false;
    };
    let mut line = String::new();
    if std::io::BufReader::new(f).read_line(&mut line).is_err() {
        return false;
    }
    navcal_io::fields::header_names(line.trim_end().as_bytes())
        .iter()
        .any(|c| c == "q0")
}

pub fn los(a: LosArgs) -> Result<()> {
    let calib = Calibration::read(&a.calib)?;
    let frame: Frame = a.frame.parse().map_err(|e| anyhow::anyhow!("{e}"))?;
    for (flag, v) in [("--t", a.t), ("--temp-c", a.temp_c)] {
        if v.is_some_and(|v| !v.is_finite()) {
            anyhow::bail!("{flag} must be a finite number");
        }
    }
    // A camera's temperature, in °C: nothing is below absolute zero, and a figure in the
    // thousands is a unit slip (K, mK), not a temperature to extrapolate a fit to.
    if let Some(c) = a.temp_c.filter(|c| !(-273.15..=1000.0).contains(c)) {
        anyhow::bail!("--temp-c {c}: must be a temperature from -273.15 to 1000 °C");
    }
    // A flag with no effect is refused (as --robust-k without --robust): a user who gives a
    // time expects the answer to depend on it.
    let uses = calib
        .dependence
        .as_ref()
        .map(|d| d.terms.uses())
        .unwrap_or_default();
    for (flag, given, used, what) in [
        (
            "--t",
            a.t.is_some(),
            uses.t.is_some(),
            "time (a time polynomial or an orbit series)",
        ),
        (
            "--temp-c",
            a.temp_c.is_some(),
            uses.temp_c.is_some(),
            "temperature",
        ),
    ] {
        if given && !used {
            anyhow::bail!(
                "{flag}: {} has no {what} dependence, so its lines of sight do not depend on it; drop {flag} (docs/spec.md §15)",
                a.calib.display()
            );
        }
    }
    let at = navcal_models::dependence::Conditions {
        t: a.t,
        temp_c: a.temp_c,
    };
    if frame == Frame::Adcs && pixels_have_attitudes(&a.pixels) {
        eprintln!(
            "navcal: warning: {} has q0..q3 columns, which only --frame inertial uses: these lines of sight are in the ADCS frame",
            a.pixels.display()
        );
    }
    let stdout = std::io::stdout();
    let mut lock = stdout.lock();
    run_los_with(&calib, &a.pixels, frame, at, a.frame_column, &mut lock)?;
    Ok(())
}

/// The files `calibrate` reads and writes (docs/spec.md §10: no output over an input).
fn run_files(a: &CalibrateArgs) -> Result<()> {
    let mut files = navcal_io::run_files::RunFiles::new()
        .input("--camera", &a.camera)
        .input_opt("--obs", a.obs.as_ref())
        .input_opt("--from", a.from.as_ref())
        .input_opt("--attitude", a.attitude.as_ref())
        .input_opt(
            "--catalog",
            a.catalog
                .as_deref()
                .and_then(crate::run_files::catalog_file),
        )
        .inputs("--images", crate::run_files::images(&a.images))
        .output("--out", &a.out)
        .output_opt("--attitude-out", a.attitude_out.as_ref());
    if !a.images.is_empty() {
        for (what, path) in beside_out(&a.out) {
            files = files.output(&format!("--images' {what} file"), path);
        }
    }
    files.check()?;
    Ok(())
}
