//! `navcal track`: parses, wires `navcal_pipeline::track::track_source` to the observation
//! file read as it comes, writes the CSV as the points come (docs/spec.md §15 "Tracking").

use std::io::{BufWriter, Write};
use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use navcal_io::atomic::AtomicFile;
use navcal_io::calib_file::Calibration;
use navcal_io::observations::arrow::ObservationInput;
use navcal_lab::plots::{plot_track, TrackedSeries};
use navcal_models::dependence::Conditions;
use navcal_models::problems::CalibrationProblem;
use navcal_pipeline::track::{track_source, TrackConfig};
use navcal_sim::simulate::Truth;

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal track --camera sim/camera.toml --obs sim/obs.csv --out track.csv --truth sim/truth.json")]
pub struct TrackArgs {
    /// Camera description (TOML): the starting mounting and internal model.
    #[arg(long)]
    pub camera: PathBuf,
    /// Start from an earlier calibration (JSON) instead of the camera file's values.
    #[arg(long)]
    pub start: Option<PathBuf>,
    /// Observations (CSV, Arrow or Parquet), rows of an image together, images in time
    /// order; read as the batches come, never held whole.
    #[arg(long)]
    pub obs: PathBuf,
    /// Output CSV: t, images, then each tracked parameter and its σ (display units).
    #[arg(long)]
    pub out: PathBuf,
    /// Forgetting factor per batch, in (0, 1]: memory about 1/(1 − λ) batches.
    #[arg(long, default_value_t = 0.98)]
    pub lambda: f64,
    /// Images per batch (one Gauss-Newton update each).
    #[arg(long, default_value_t = 10, value_parser = crate::at_least(1))]
    pub batch_images: usize,
    /// Tracked parameters: groups or names, comma-separated (as --free of calibrate).
    #[arg(long, value_delimiter = ',', default_value = "external")]
    pub free: Vec<String>,
    /// Centroid noise σ per axis, px: with the attitude prior it sets the weights (as
    /// `calibrate --centroid-sigma-px`).
    #[arg(long, default_value_t = 0.3)]
    pub centroid_sigma_px: f64,
    /// Per-image attitude error prior (0: none).
    #[arg(long, default_value_t = 3.0)]
    pub attitude_sigma_arcsec: f64,
    /// Also draw the track (SVG): one panel per tracked parameter against time, its ±σ band
    /// and, with --truth, its true value.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// A simulation's truth.json: adds each parameter's true value at the batch's time
    /// (columns NAME_truth; the drift of a `[drift]` scenario included).
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

pub fn track_cmd(a: TrackArgs) -> Result<()> {
    check_flags(&a)?;
    run_files(&a)?;
    let camera = crate::camera::read_camera(&a.camera)?;
    let (mounting0, internal0) = start_of(&a, &camera)?;
    let mut obs = ObservationInput::open(&a.obs, camera.detector)?;
    let truth = a.truth.as_ref().map(|p| Truth::read(p)).transpose()?;
    let cfg = TrackConfig {
        lambda: a.lambda,
        batch_images: a.batch_images,
        free: a.free.clone(),
        centroid_sigma_px: Some(a.centroid_sigma_px),
        attitude_sigma_arcsec: (a.attitude_sigma_arcsec > 0.0).then_some(a.attitude_sigma_arcsec),
        ..TrackConfig::default()
    };
    // The truth's full vector at a time, in the tracked model's parameters when it is the
    // truth's kind (strict), else only the mounting.
    let problem = CalibrationProblem::new(internal0.as_ref(), 1.0);
    let units = problem.display_units();
    let strict = internal0.kind() == "strict";
    let truth_at = |t: f64| truth.as_ref().map(|tr| truth_vector(tr, strict, t));
    let names: Vec<usize>;
    {
        let params = problem.parameters_owned();
        let mask = navcal_estimator::Mask::from_selectors(&params, &a.free)
            .map_err(|e| anyhow::anyhow!("--free: {e}"))?;
        names = (0..params.len()).filter(|&i| mask.is_free(i)).collect();
    }
    let out =
        AtomicFile::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut out = BufWriter::new(out);
    let header = csv_header(&names, &units, truth.is_some());
    let write_err = |e: std::io::Error| {
        navcal_pipeline::PipelineError::Config(format!("writing {}: {e}", a.out.display()))
    };
    writeln!(out, "{}", header.join(",")).map_err(write_err)?;
    // The plot's series (a few numbers per batch), kept only when a plot is asked for.
    let mut times = Vec::new();
    let mut series = empty_series(&names, &units, truth.is_some());
    let summary = track_source(&mounting0, internal0.as_ref(), &mut obs, &cfg, &mut |p| {
        let tx = truth_at(p.t);
        let mut row = vec![format!("{}", p.t), p.images.to_string()];
        for (k, &i) in names.iter().enumerate() {
            row.push(format!("{:.12e}", p.values[k]));
            row.push(format!("{:.6e}", p.sigmas[k]));
            if let Some(tx) = &tx {
                row.push(
                    tx.get(i)
                        .map_or(String::new(), |v| format!("{:.12e}", units[i].show(*v))),
                );
            }
        }
        if a.plot.is_some() {
            times.push(p.t);
            for (k, (s, &i)) in series.iter_mut().zip(&names).enumerate() {
                s.values.push(p.values[k]);
                s.sigmas.push(p.sigmas[k]);
                if let (Some(st), Some(tx)) = (s.truth.as_mut(), &tx) {
                    st.push(tx.get(i).map_or(f64::NAN, |v| units[i].show(*v)));
                }
            }
        }
        writeln!(out, "{}", row.join(",")).map_err(write_err)
    })
    .with_context(|| format!("tracking over {}", a.obs.display()))?;
    // The plot first: a track whose plot fails leaves no CSV either.
    if let Some(plot) = &a.plot {
        let title = format!(
            "{}: λ = {}, {} images a batch",
            a.obs.display(),
            a.lambda,
            a.batch_images
        );
        plot_track(&times, &series, "t (s)", &title, plot)?;
    }
    out.into_inner()
        .map_err(|e| e.into_error())
        .and_then(AtomicFile::commit)
        .with_context(|| format!("writing {}", a.out.display()))?;
    eprintln!(
        "navcal: tracked {} parameters over {} rows in {} batches (at most {} rows held), written to {}",
        summary.units.len(),
        summary.rows,
        summary.batches,
        summary.held_rows_max,
        a.out.display()
    );
    Ok(())
}

/// The truth's full vector at time `t`: the mounting, and the camera's values when the
/// tracked model is the truth's kind (`strict`); a `[drift]` scenario moved to `t`.
fn truth_vector(truth: &Truth, strict: bool, t: f64) -> Vec<f64> {
    let mut cam = truth.true_camera.clone();
    let mut m = truth.true_mounting();
    if let Some(d) = &truth.scenario.drift {
        let at = Conditions {
            t: Some(t),
            temp_c: Some(d.temperature(t)),
        };
        cam = d.camera(&cam, at);
        m = d.mounting(&m, at);
    }
    let mut x = m.as_array().to_vec();
    if strict {
        x.extend(navcal_models::CameraModel::values(&cam));
    }
    x
}

/// The track CSV's header: `t, images`, then each tracked parameter's value and σ (and
/// truth).
fn csv_header(
    names: &[usize],
    units: &[navcal_models::camera::DisplayUnit],
    with_truth: bool,
) -> Vec<String> {
    let mut header = vec!["t".to_string(), "images".to_string()];
    for &i in names {
        let f = &units[i].field;
        header.push(f.clone());
        header.push(format!("{f}_sigma"));
        if with_truth {
            header.push(format!("{f}_truth"));
        }
    }
    header
}

/// The plot's series of the tracked parameters, empty.
fn empty_series(
    names: &[usize],
    units: &[navcal_models::camera::DisplayUnit],
    with_truth: bool,
) -> Vec<TrackedSeries> {
    names
        .iter()
        .map(|&i| TrackedSeries {
            field: units[i].field.clone(),
            unit: units[i].unit.clone(),
            values: Vec::new(),
            sigmas: Vec::new(),
            truth: with_truth.then(Vec::new),
        })
        .collect()
}

/// The files `track` reads and writes.
fn run_files(a: &TrackArgs) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input("--camera", &a.camera)
        .input_opt("--start", a.start.as_ref())
        .input("--obs", &a.obs)
        .input_opt("--truth", a.truth.as_ref())
        .output("--out", &a.out)
        .output_opt("--plot", a.plot.as_ref())
        .check()?;
    Ok(())
}

/// The flags checked before any file is read.
fn check_flags(a: &TrackArgs) -> Result<()> {
    // Named as the flag, before any file is read (the tracker's own check blamed the
    // observation file).
    if !(a.lambda > 0.0 && a.lambda <= 1.0) {
        anyhow::bail!(
            "--lambda {}: must be in (0, 1] (the forgetting factor per batch)",
            a.lambda
        );
    }
    // As calibrate's σ flags (docs/spec.md §9): a σ out of range is refused, not read as
    // "none".
    if !(a.centroid_sigma_px.is_finite() && a.centroid_sigma_px > 0.0) {
        anyhow::bail!(
            "--centroid-sigma-px {}: must be a positive number of pixels",
            a.centroid_sigma_px
        );
    }
    if !(a.attitude_sigma_arcsec.is_finite() && a.attitude_sigma_arcsec >= 0.0) {
        anyhow::bail!(
            "--attitude-sigma-arcsec {}: must be a positive number of arcseconds, or 0 for no \
             attitude term",
            a.attitude_sigma_arcsec
        );
    }
    Ok(())
}

/// The starting mounting and internal model: `--start`'s calibration (of this camera's
/// detector) or the camera file's.
fn start_of(
    a: &TrackArgs,
    camera: &navcal_io::camera_file::CameraFile,
) -> Result<(
    navcal_models::frames::Mounting,
    Box<dyn navcal_models::CameraModel>,
)> {
    Ok(match &a.start {
        Some(p) => {
            let c = Calibration::read(p)?;
            // As `calibrate --from`: a start of another camera tracks garbage.
            if c.internal.detector() != &camera.detector {
                anyhow::bail!(
                    "--start {}: its detector ({}) differs from the camera file's ({})",
                    p.display(),
                    c.internal.detector(),
                    camera.detector
                );
            }
            if let Some(w) = navcal_pipeline::determination::from_warning(camera, p, &c) {
                eprintln!("navcal: warning: {w}");
            }
            (c.mounting(), c.internal.clone())
        }
        None => (camera.mounting, camera.internal.clone()),
    })
}
