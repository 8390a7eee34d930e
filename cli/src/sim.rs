//! `simulate`, `evaluate`, `run` and `experiment`: the commands that reproduce the paper.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clap::Args;

use navcal_io::calib_file::Calibration;
use navcal_io::observations::csv::read_all;
use navcal_io::observations::writer::write_observations;
use navcal_lab::experiment::{run_config, run_images, run_paper, PaperConfig, RunConfig};
use navcal_lab::images_experiment::{run_images_experiment, write_images_report, ImagesConfig};
use navcal_lab::report::{bound_table, paper_table, write_paper_report};
use navcal_sim::evaluate::{check_stars, focal_plane_map};
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::{obs_rows, simulate, Truth};

pub use crate::progress::Progress;

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  navcal simulate --out sim/                       # the paper's setup (docs/spec.md §7)
  navcal simulate sim/scenario.toml --out sim-again/   # a scenario file (here the one simulate wrote)
Writes sim/obs.csv (calibration observations), sim/check.csv (noise-free check images),
sim/camera.toml (the ground camera to calibrate from), sim/truth.json and sim/scenario.toml.")]
pub struct SimulateArgs {
    /// Scenario (TOML); without it the paper's setup.
    pub scenario: Option<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

fn read_scenario(path: &Option<PathBuf>) -> Result<Scenario> {
    Ok(match path {
        Some(p) => Scenario::read(p)?,
        None => Scenario::paper(),
    })
}

pub fn simulate_cmd(a: SimulateArgs) -> Result<()> {
    let scenario = read_scenario(&a.scenario)?;
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = scenario.catalog.build()?;
    progress.say("simulating images");
    let sim = simulate(&scenario, &catalog)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    write_observations(a.out.join("obs.csv"), &obs_rows(&sim.calibration))?;
    write_observations(a.out.join("check.csv"), &obs_rows(&sim.check))?;
    sim.truth.write(&a.out.join("truth.json"))?;
    let mut camera = sim.truth.ground.camera_file();
    // A drifting camera is calibrated with the dependence that describes it (docs/spec.md §15).
    if let Some(d) = &sim.truth.drift {
        camera.dependence = d.terms.clone();
    }
    camera.write(a.out.join("camera.toml"))?;
    scenario.write(&a.out.join("scenario.toml"))?;
    drop(progress);
    // Rows are grouped by image, so a change of image number starts a new image.
    let with_stars = sim
        .calibration
        .windows(2)
        .filter(|w| w[0].image != w[1].image)
        .count()
        + usize::from(!sim.calibration.is_empty());
    eprintln!(
        "navcal: {} calibration rows from {} images ({} of them with identified stars), {} check rows, written to {}",
        sim.calibration.len(),
        scenario.images,
        with_stars,
        sim.check.len(),
        a.out.display()
    );
    Ok(())
}

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal evaluate --calib calib.json --truth sim/truth.json --check sim/check.csv")]
pub struct EvaluateArgs {
    /// Calibration result (JSON).
    #[arg(long)]
    pub calib: PathBuf,
    /// Truth written by `simulate`.
    #[arg(long)]
    pub truth: PathBuf,
    /// Noise-free check observations (CSV).
    #[arg(long)]
    pub check: PathBuf,
    /// Also write the focal-plane map as CSV.
    #[arg(long)]
    pub map_csv: Option<PathBuf>,
    /// Print JSON instead of the default CSV (columns metric,mean,rms,max,unit).
    #[arg(long)]
    pub json: bool,
}

pub fn evaluate_cmd(a: EvaluateArgs) -> Result<()> {
    evaluate_files(&a)?;
    let calib = Calibration::read(&a.calib)?;
    let truth = Truth::read(&a.truth)?;
    let check = read_all(&a.check, truth.true_camera.detector)?;
    let m = calib.mounting();
    let map = focal_plane_map(
        calib.internal.as_ref(),
        &m,
        &truth.true_camera,
        &truth.true_mounting(),
        truth.ground.ifov_rad(),
        8,
    )?;
    let cs = check_stars(calib.internal.as_ref(), &m, &check)?;
    warn_far_check_rows(&a.check, calib.internal.as_ref(), &m, &check);
    if let Some(p) = &a.map_csv {
        let mut f = navcal_io::atomic::AtomicFile::create(p)
            .with_context(|| format!("creating {}", p.display()))?;
        map.write_csv(&mut f)
            .and_then(|_| f.commit())
            .with_context(|| format!("writing {}", p.display()))?;
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&serde_json::json!({ "map": map.stats, "check": cs }))?
        );
    } else {
        println!("metric,mean,rms,max,unit");
        println!(
            "check_stars,{:.6},{:.6},{:.6},arcsec",
            cs.mean_arcsec, cs.rms_arcsec, cs.max_arcsec
        );
        println!(
            "focal_plane,{:.6},{:.6},{:.6},arcsec",
            map.stats.mean_arcsec, map.stats.rms_arcsec, map.stats.max_arcsec
        );
        println!(
            "focal_plane,{:.6},{:.6},{:.6},px",
            map.stats.mean_px, map.stats.rms_px, map.stats.max_px
        );
    }
    Ok(())
}

/// A line for each check row beyond [`navcal_estimator::FAR_Z`] robust σ of the check-star
/// errors, as calibrate warns of far observation rows: a misidentified or mistyped check star
/// inflates the rms and max printed, and nothing else would say which row it is.
fn warn_far_check_rows(
    path: &std::path::Path,
    model: &dyn navcal_models::camera::CameraModel,
    m: &navcal_models::Mounting,
    check: &[navcal_models::Observation],
) {
    let errors = navcal_sim::evaluate::check_star_errors(model, m, check);
    let k = navcal_estimator::FAR_Z;
    let (sigma, far) = navcal_sim::evaluate::far_check_rows(&errors, check, k);
    if far.is_empty() {
        return;
    }
    eprintln!(
        "navcal: warning: {} of {} check rows of {} sit beyond {k} robust σ of the check-star errors (robust σ {sigma:.3}″ per axis); they dominate the rms and max (misidentified check stars?):",
        far.len(),
        check.len(),
        path.display()
    );
    for (line, e, z) in far {
        eprintln!(
            "navcal:   {}:{line}: error {e:.2}″ ({z:.0} σ)",
            path.display()
        );
    }
}

#[derive(Args, Debug)]
#[command(after_help = "Examples:
  navcal run docs/experiments/run-stepwise.toml     # into out/run/run-stepwise/
  navcal run docs/experiments/run-images.toml --out out/run-images
With an [images] section (docs/spec.md §14.6) the run calibrates from star images: rendered from
the scenario's [render] table into OUT/images/ (or the files and attitude file it names), extracted
into OUT/stars.csv, identified into OUT/obs.csv and OUT/identify.csv, then calibrated and evaluated;
OUT/front_half.json says where each file is.")]
pub struct RunArgs {
    /// Experiment config (TOML): [scenario] and [calibration] (scheme, model, solver by kind),
    /// optionally [images].
    pub config: PathBuf,
    /// Output directory for results.json and the map (default out/run/CONFIG, CONFIG the
    /// config file's name without .toml, relative to the current directory: each config its
    /// own folder, so an images run never mixes its files into a star-list run's).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

pub fn run_cmd(a: RunArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.config)
        .with_context(|| format!("reading {}", a.config.display()))?;
    let cfg = RunConfig::parse(&text, &a.config.display().to_string())?;
    let out_dir = crate::default_out(&a.out, "run", &a.config);
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = cfg.scenario.catalog.build()?;
    let (r, front) = if cfg.images.is_some() {
        let out = run_images(&cfg, &catalog, &out_dir, &|step, done, total| {
            progress.step(step, done as u64, total as u64)
        })?;
        (out.result, Some(out.front_half))
    } else {
        progress.say("simulate → calibrate → evaluate");
        (run_config(&cfg, &catalog)?.result, None)
    };
    drop(progress);
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    if let Some(f) = &front {
        for s in &f.skipped {
            eprintln!("{}", crate::extract::skip_line(s));
        }
        let s = &f.summary;
        let path = out_dir.join("front_half.json");
        navcal_io::atomic::write_atomic(&path, serde_json::to_string_pretty(s)?)
            .with_context(|| format!("writing {}", path.display()))?;
        if let Some(d) = &s.images_dir {
            eprintln!("navcal: images: {} ({} rendered)", d.display(), s.images);
        }
        eprintln!(
            "navcal: extract: {} stars from {} images ({} skipped) -> {}",
            s.detections,
            s.images - s.images_skipped,
            s.images_skipped,
            s.stars.display()
        );
        eprintln!(
            "navcal: identify: {} stars in {} images -> {} (report {})",
            s.identified,
            s.images_identified,
            s.observations.display(),
            s.report.display()
        );
        eprintln!(
            "navcal: attitude {}, camera {}; summary {}",
            s.attitude.display(),
            s.camera.display(),
            path.display()
        );
    }
    let r = &r;
    navcal_io::atomic::write_atomic(
        out_dir.join("results.json"),
        serde_json::to_string_pretty(r)?,
    )
    .with_context(|| format!("writing {}", out_dir.join("results.json").display()))?;
    if let Some(map) = &r.focal_plane {
        navcal_lab::plots::plot_focal_plane_map(map, &cfg.name, &out_dir.join("map.svg"))?;
    }
    println!("| run | pitch ° | roll ° | yaw ° | map max \" | map RMS \" | check mean \" |");
    println!("|---|---|---|---|---|---|---|");
    println!(
        "| {} | {:.6} | {:.6} | {:.6} | {:.3} | {:.3} | {:.3} |",
        cfg.name,
        r.mounting_deg[0],
        r.mounting_deg[1],
        r.mounting_deg[2],
        r.map.max_arcsec,
        r.map.rms_arcsec,
        r.check.mean_arcsec
    );
    if !r.coefficients.is_empty() {
        // The dependence's coefficients against the scenario's drift (docs/spec.md §15).
        println!();
        println!("| coefficient | unit | estimate | σ | truth | z |");
        println!("|---|---|---:|---:|---:|---:|");
        let opt = |v: Option<f64>, f: &dyn Fn(f64) -> String| v.map_or("-".into(), f);
        for c in &r.coefficients {
            println!(
                "| {} | {} | {:.6e} | {} | {} | {} |",
                c.name,
                c.unit,
                c.value,
                opt(c.sigma, &|v| format!("{v:.3e}")),
                opt(c.truth, &|v| format!("{v:.6e}")),
                opt(c.z(), &|v| format!("{v:+.2}")),
            );
        }
    }
    for p in &r.curve {
        println!(
            "images {:>5}: map max {:.3}\" rms {:.3}\"",
            p.images, p.map_max_arcsec, p.map_rms_arcsec
        );
    }
    eprintln!(
        "navcal: results.json{} written to {}",
        if r.focal_plane.is_some() {
            " and map.svg"
        } else {
            ""
        },
        out_dir.display()
    );
    Ok(())
}

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal experiment paper                  # E1, E2, E3 of docs/spec.md §7, report in out/paper/
  navcal experiment paper --out report/ --config docs/experiments/paper.toml
  navcal experiment images --config docs/experiments/images-small.toml --out out/images-small
  navcal experiment thermal --quick --out out/thermal-quick   # docs/time-varying.md (full: no --quick)
`experiment images` (docs/images.md \"End to end\"): the paper's scenario rendered as star images,
extracted, identified and calibrated, beside the calibration from the star list with the same
centroid errors; its report, results.json and figures in OUT (default out/images; the shipped
config docs/experiments/images.toml renders 300 images per setting).")]
pub struct ExperimentArgs {
    /// Which experiment: `paper`, `images` or `thermal`.
    pub name: String,
    /// Config (TOML); default: the shipped docs/experiments/paper.toml (images: images.toml,
    /// thermal: thermal.toml).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Report directory (default out/paper, out/images, out/thermal).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// `images` and `thermal`: also copy the report's figures (SVG) into this directory
    /// (docs/images.md's pictures: `--figures docs/img/images`).
    #[arg(long, value_name = "DIR")]
    pub figures: Option<PathBuf>,
    /// `thermal` only: Monte Carlo runs (default: the config's, 30).
    #[arg(long, value_parser = crate::at_least(1))]
    pub runs: Option<usize>,
    /// `thermal` only: the config's `[quick]` size (720 images, 6 runs, three λ).
    #[arg(long)]
    pub quick: bool,
}

pub(crate) fn read_config(p: &Option<PathBuf>) -> Result<Option<(String, String)>> {
    Ok(match p {
        Some(p) => Some((
            std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?,
            p.display().to_string(),
        )),
        None => None,
    })
}

/// Copies the SVG figures among an experiment's written `files` into `dir` (`--figures`).
pub(crate) fn copy_figures(files: &[PathBuf], dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for f in files
        .iter()
        .filter(|f| f.extension().is_some_and(|e| e == "svg"))
    {
        let to = dir.join(f.file_name().expect("a file name"));
        std::fs::copy(f, &to).with_context(|| format!("copying to {}", to.display()))?;
    }
    Ok(())
}

fn experiment_images(a: ExperimentArgs) -> Result<()> {
    if a.runs.is_some() || a.quick {
        bail!("--runs and --quick are for `experiment thermal`");
    }
    let cfg = match read_config(&a.config)? {
        Some((text, origin)) => ImagesConfig::parse(&text, &origin)?,
        None => ImagesConfig::parse(ImagesConfig::DEFAULT_TOML, "docs/experiments/images.toml")?,
    };
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out/images"));
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = cfg.scenario.catalog.build()?;
    let report = run_images_experiment(&cfg, &catalog, &out, &|step, done, total| {
        progress.step(step, done as u64, total as u64)
    })?;
    progress.say("writing the report");
    let files = write_images_report(&report, &out)?;
    drop(progress);
    if let Some(dir) = &a.figures {
        copy_figures(&files, dir)?;
    }
    println!(
        "| setting | centroid RMS px | identified | map RMS images \" | per-star σ \" | star list \" | images / star list | per-star / images |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for s in &report.settings {
        println!(
            "| {} | {:.3} | {} / {} ({} wrong) | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            s.name,
            s.centroid.rms_px,
            s.centroid.identified,
            s.centroid.rendered,
            s.centroid.wrong,
            s.from_images.map.rms_arcsec,
            s.from_images_per_star.map.rms_arcsec,
            s.from_star_list.map.rms_arcsec,
            s.ratio,
            s.per_star_gain
        );
    }
    eprintln!(
        "navcal: report written to {} ({} files)",
        out.join("report.md").display(),
        files.len()
    );
    Ok(())
}

pub fn experiment_cmd(a: ExperimentArgs) -> Result<()> {
    match a.name.as_str() {
        "paper" => {}
        "images" => return experiment_images(a),
        "thermal" => return experiment_thermal(a),
        other => bail!("unknown experiment `{other}` (available: paper, images, thermal)"),
    }
    if a.runs.is_some() || a.quick {
        bail!("--runs and --quick are for `experiment thermal`");
    }
    if a.figures.is_some() {
        bail!("--figures is for `experiment images` and `experiment thermal`");
    }
    let out = a.out.clone().unwrap_or_else(|| PathBuf::from("out/paper"));
    let cfg = match &a.config {
        Some(p) => {
            let text =
                std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?;
            PaperConfig::parse(&text, &p.display().to_string())?
        }
        None => PaperConfig::parse(PaperConfig::DEFAULT_TOML, "docs/experiments/paper.toml")?,
    };
    let progress = Progress::new();
    progress.say("building the synthetic catalog (2.5 million stars)");
    let catalog = cfg.scenario.catalog.build()?;
    let report = run_paper(&cfg, &catalog, &|m| progress.say(m))?;
    progress.say("writing the report");
    let files = write_paper_report(&report, &out)?;
    drop(progress);
    println!("{}", paper_table(&report));
    println!("{}", bound_table(&report));
    eprintln!(
        "navcal: report written to {} ({} files)",
        out.join("report.md").display(),
        files.len()
    );
    Ok(())
}

/// The files `evaluate` reads and writes.
fn evaluate_files(a: &EvaluateArgs) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input("--calib", &a.calib)
        .input("--truth", &a.truth)
        .input("--check", &a.check)
        .output_opt("--map-csv", a.map_csv.as_ref())
        .check()?;
    Ok(())
}

/// `navcal experiment thermal` (docs/time-varying.md): the drifting scenario's four results
/// from `navcal_lab::thermal_experiment`; report, CSV and figures in OUT.
fn experiment_thermal(a: ExperimentArgs) -> Result<()> {
    use navcal_lab::thermal_experiment::{
        run_thermal, thermal_markdown, write_thermal_report, ThermalConfig,
    };
    let mut cfg = match read_config(&a.config)? {
        Some((text, origin)) => ThermalConfig::parse(&text, &origin)?,
        None => ThermalConfig::parse(ThermalConfig::DEFAULT_TOML, "docs/experiments/thermal.toml")?,
    };
    if a.quick {
        cfg = cfg.quick();
    }
    if let Some(n) = a.runs {
        cfg.runs = n;
    }
    let out = a
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("out/thermal"));
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = cfg.scenario.catalog.build()?;
    let report = run_thermal(&cfg, a.quick, &catalog, &|m| progress.say(m))?;
    progress.say("writing the report");
    let files = write_thermal_report(&report, &out)?;
    drop(progress);
    if let Some(dir) = &a.figures {
        copy_figures(&files, dir)?;
    }
    println!("{}", thermal_markdown(&report));
    eprintln!(
        "navcal: report written to {} ({} files)",
        out.join("report.md").display(),
        files.len()
    );
    Ok(())
}
