//! `navcal experiment images` (docs/images.md "End to end"): the paper's
//! scenario rendered as star images, the whole front half run on them (extract, identify),
//! and the calibration from the images set beside the calibration from the simulation's
//! star list with the same centroid errors — the same images, attitudes and stars, each
//! centroid the truth plus noise of the σ measured on the images. Per setting (a PSF and
//! photometry), three calibrations with navcal's weighting (stepwise, per-image attitude
//! term): from the images with one σ for every star, from the images with each star's own σ
//! (`centroid_sigma_from_file`), and from the star list with one σ. It writes `report.md`,
//! `results.json` and the figures of docs/images.md (an extracted image with its
//! identities, centroid error against SNR with the Cramér–Rao bound, the images
//! calibration's focal-plane map).

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use navcal_catalogs::Catalog;
use navcal_estimator::{RobustLoss, Solver};
use navcal_images::extract::accuracy::{measure, Accuracy, AccuracySettings};
use navcal_images::extract::Centroider;
use navcal_images::formats::read_raw;
use navcal_models::Observation;
use navcal_pipeline::{starting_camera, CalibrateConfig, ModelChoice};
use navcal_sim::render::rendered_scenario;
use navcal_sim::render_section::RenderSection;
use navcal_sim::scenario::Scenario;
use navcal_sim::simulate::simulate;
use serde::{Deserialize, Serialize};

use crate::experiment::{calibrate_and_evaluate, clone_serde, Evaluated, ExperimentError};
use crate::images::{run_front_half, ExtractSection, ImagesSection};
use crate::judge::Judge;
use crate::plots::{
    plot_centroid_accuracy, plot_detections, plot_focal_plane_map, Crop, Mark, PlotError,
};
use navcal_images::identify::IdentifyRequest;

/// One rendering of the scenario: a name and its `[render]` table.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setting {
    pub name: String,
    /// What the setting shows, for the report.
    #[serde(default)]
    pub about: String,
    pub render: RenderSection,
    /// The scenario's attitude noise for this setting, arcsec (and the weighting's σ);
    /// default the config's `attitude_sigma_arcsec`.
    #[serde(default)]
    pub attitude_sigma_arcsec: Option<f64>,
}

/// The `experiment images` config (`adapters/lab/configs/images.toml`).
#[derive(Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImagesConfig {
    #[serde(default)]
    pub scenario: Scenario,
    #[serde(rename = "setting")]
    pub settings: Vec<Setting>,
    #[serde(default)]
    pub extract: ExtractSection,
    #[serde(default)]
    pub identify: IdentifyRequest,
    /// Polynomial degree of the internal model.
    pub degree: u32,
    /// Per-image attitude noise of the scenario and σ of the weighting, arcsec.
    pub attitude_sigma_arcsec: f64,
    pub solver: Box<dyn Solver>,
    /// SNRs of the centroid-accuracy figure (empty: no figure).
    #[serde(default)]
    pub accuracy_snrs: Vec<f64>,
    /// Frames per SNR of that figure (64 stars a frame).
    #[serde(default = "five")]
    pub accuracy_frames: usize,
}

fn five() -> usize {
    5
}

impl ImagesConfig {
    /// The shipped config.
    pub const DEFAULT_TOML: &'static str = include_str!("../configs/images.toml");

    pub fn parse(text: &str, origin: &str) -> Result<Self, ExperimentError> {
        toml::from_str(text).map_err(|e| ExperimentError::Config {
            path: origin.into(),
            message: navcal_io::toml_error::one_line(&e, text),
        })
    }
}

/// The centroid errors of the identified stars, against the rendered truth.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct CentroidErrors {
    /// RMS per axis of (extracted − true), px, over the correctly identified stars.
    pub rms_px: f64,
    /// RMS of the PSF fit's reported σ per axis, px.
    pub reported_sigma_px: f64,
    /// RMS of (error / reported σ): 1 when the reported σ describe the errors.
    pub whitened_rms: f64,
    /// Median expected SNR of the identified stars.
    pub median_snr: f64,
    pub identified: usize,
    /// Identified as a catalog star that was not rendered in that image.
    pub wrong: usize,
    /// Stars rendered on the detector.
    pub rendered: usize,
}

/// One setting's outcome.
#[derive(Debug, Serialize, Deserialize)]
pub struct SettingResult {
    pub name: String,
    pub about: String,
    pub render: RenderSection,
    pub attitude_sigma_arcsec: f64,
    pub images: usize,
    pub detections: u64,
    pub images_identified: usize,
    pub centroid: CentroidErrors,
    /// From the images, one σ (the measured RMS) for every star.
    pub from_images: Evaluated,
    /// From the images, each star by its own reported σ.
    pub from_images_per_star: Evaluated,
    /// From the star list: the same stars, truth + noise of the measured σ.
    pub from_star_list: Evaluated,
    /// `from_images` / `from_star_list`, focal-plane RMS.
    pub ratio: f64,
    /// `from_images_per_star` / `from_images`, focal-plane RMS.
    pub per_star_gain: f64,
}

/// Everything `experiment images` computed.
#[derive(Debug, Serialize, Deserialize)]
pub struct ImagesReport {
    pub scenario: Scenario,
    pub settings: Vec<SettingResult>,
    /// Centroid error against SNR (the figure's data), PSF fit and weighted centroid.
    pub accuracy_psf: Vec<AccuracyRow>,
    pub accuracy_weighted: Vec<AccuracyRow>,
    pub seconds: f64,
}

/// [`Accuracy`] as data.
#[derive(Debug, Clone, Copy, Serialize, Deserialize)]
pub struct AccuracyRow {
    pub snr: f64,
    pub rms_px: f64,
    pub bound_px: f64,
    pub reported_sigma_px: f64,
    pub stars: usize,
}

impl From<Accuracy> for AccuracyRow {
    fn from(a: Accuracy) -> Self {
        Self {
            snr: a.snr,
            rms_px: a.rms,
            bound_px: a.bound_4,
            reported_sigma_px: a.mean_sigma,
            stars: a.n,
        }
    }
}

fn images_err(e: impl std::fmt::Display) -> ExperimentError {
    ExperimentError::Images(e.to_string())
}

/// One identified row of the observation file: image, star id, centroid and its σ.
struct IdRow {
    image: u64,
    star_id: u64,
    s: f64,
    l: f64,
    sigma: [f64; 2],
}

/// The identified rows of `identify`'s observation file, by the column names it writes.
fn read_identified(path: &Path) -> Result<Vec<IdRow>, ExperimentError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| images_err(format!("{}: {e}", path.display())))?;
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or("").split(',').collect();
    let col = |n: &str| {
        header
            .iter()
            .position(|h| *h == n)
            .ok_or_else(|| images_err(format!("{}: no column {n}", path.display())))
    };
    let (ci, cid, cs, cl, css, csl) = (
        col("image")?,
        col("star_id")?,
        col("s")?,
        col("l")?,
        col("sigma_s")?,
        col("sigma_l")?,
    );
    lines
        .enumerate()
        .map(|(k, line)| {
            let f: Vec<&str> = line.split(',').collect();
            let num = |c: usize| {
                f.get(c).and_then(|v| v.parse::<f64>().ok()).ok_or_else(|| {
                    images_err(format!("{}:{}: bad field {}", path.display(), k + 2, c + 1))
                })
            };
            Ok(IdRow {
                image: num(ci)? as u64,
                star_id: num(cid)? as u64,
                s: num(cs)?,
                l: num(cl)?,
                sigma: [num(css)?, num(csl)?],
            })
        })
        .collect()
}

fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Runs `experiment images` into `out` (the images of each setting under
/// `out/SETTING/images/`, its stars, observation and report files beside them).
pub fn run_images_experiment(
    cfg: &ImagesConfig,
    catalog: &dyn Catalog,
    out: &Path,
    progress: crate::images::StepProgress<'_>,
) -> Result<ImagesReport, ExperimentError> {
    let t0 = Instant::now();
    let mut settings = Vec::new();
    for set in &cfg.settings {
        settings.push(run_setting(cfg, set, catalog, out, progress)?);
    }
    let (accuracy_psf, accuracy_weighted) = centroid_accuracy(cfg, progress);
    Ok(ImagesReport {
        scenario: cfg.scenario,
        settings,
        accuracy_psf,
        accuracy_weighted,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// One setting: the front half on its rendered images, their centroid errors, and the three
/// calibrations.
fn run_setting(
    cfg: &ImagesConfig,
    set: &Setting,
    catalog: &dyn Catalog,
    out: &Path,
    progress: crate::images::StepProgress<'_>,
) -> Result<SettingResult, ExperimentError> {
    let mut scenario = cfg.scenario;
    scenario.render = set.render;
    let attitude_sigma = set
        .attitude_sigma_arcsec
        .unwrap_or(cfg.attitude_sigma_arcsec);
    scenario.noise.attitude_sigma_arcsec = attitude_sigma;
    let dir = out.join(&set.name);
    let section = ImagesSection {
        extract: cfg.extract.clone(),
        identify: cfg.identify.clone(),
        ..ImagesSection::default()
    };
    let front = run_front_half(&section, &scenario, catalog, &dir, progress)?;
    progress(&format!("{}: calibrating", set.name), 0, 3);
    let measured = measure_centroids(&scenario, catalog, &front)?;
    let sigma = measured.errors.rms_px;

    // The star list: the same stars, truth + noise of the measured σ (the simulation's
    // own centroid noise; attitudes and their noise are the rendered ones, same seeds).
    let mut noisy = scenario;
    noisy.noise.centroid_sigma_px = sigma;
    let sim = simulate(&noisy, catalog)?;
    let star_list = measured.star_list(&sim);
    let calibrations = Calibrations {
        cfg,
        name: &set.name,
        sim: &sim,
        centroid_sigma_px: sigma,
        attitude_sigma_arcsec: attitude_sigma,
    };
    let [from_images, from_images_per_star, from_star_list] =
        calibrations.run(&front.observations, &star_list, progress)?;
    let ratio = from_images.map.rms_arcsec / from_star_list.map.rms_arcsec;
    let per_star_gain = from_images_per_star.map.rms_arcsec / from_images.map.rms_arcsec;
    Ok(SettingResult {
        name: set.name.clone(),
        about: set.about.clone(),
        render: set.render,
        attitude_sigma_arcsec: attitude_sigma,
        images: front.summary.images,
        detections: front.summary.detections,
        images_identified: front.summary.images_identified,
        centroid: measured.errors,
        from_images,
        from_images_per_star,
        from_star_list,
        ratio,
        per_star_gain,
    })
}

/// The identified rows of a setting's observation file against the truth of every rendered
/// star.
struct MeasuredCentroids {
    ident: Vec<IdRow>,
    /// Per row of `ident`: whether it is a star rendered in that image.
    good: Vec<bool>,
    errors: CentroidErrors,
}

impl MeasuredCentroids {
    /// The observations of `sim` (the star list) of the correctly identified stars.
    fn star_list(&self, sim: &navcal_sim::simulate::Simulation) -> Vec<Observation> {
        let identified: std::collections::HashSet<(u64, u64)> = self
            .ident
            .iter()
            .zip(&self.good)
            .filter(|(_, g)| **g)
            .map(|(r, _)| (r.image, r.star_id))
            .collect();
        sim.calibration
            .iter()
            .zip(sim.calibration_observations())
            .filter(|(r, _)| identified.contains(&(r.image, r.star_id)))
            .map(|(_, o)| o)
            .collect()
    }
}

/// The expected SNR of a star of magnitude `mag` in the scenario's rendering.
fn expected_snr(scenario: &Scenario, mag: f64) -> f64 {
    let r = &scenario.render;
    let cam = scenario.true_camera();
    let ifov = (cam.detector.pixel_pitch_mm / cam.focal_mm).to_degrees() * 3600.0;
    let n = navcal_sim::render::photometry::star_electrons(r, mag);
    let b = navcal_sim::render::photometry::sky_electrons(r, ifov) + r.dark_e_per_s * r.exposure_s;
    let var = navcal_sim::render::psf::Psf::from_section(r).variance();
    navcal_sim::render::photometry::expected_snr(r, n, var, b)
}

/// The truth of every rendered star, and the errors of the identified ones.
fn measure_centroids(
    scenario: &Scenario,
    catalog: &dyn Catalog,
    front: &crate::images::FrontHalf,
) -> Result<MeasuredCentroids, ExperimentError> {
    let truth_sim = simulate(&rendered_scenario(scenario), catalog)?;
    let truth: HashMap<(u64, u64), (f64, f64, f64)> = truth_sim
        .calibration
        .iter()
        .map(|r| ((r.image, r.star_id), (r.s, r.l, r.mag)))
        .collect();
    let ident = read_identified(&front.summary.observations)?;
    if ident.len() != front.observations.len() {
        return Err(images_err("observation file rows and observations differ"));
    }
    let (mut se, mut ss, mut sw, mut n, mut wrong) = (0.0, 0.0, 0.0, 0usize, 0usize);
    let mut snrs = Vec::new();
    let mut good = Vec::with_capacity(ident.len());
    for row in &ident {
        match truth.get(&(row.image, row.star_id)) {
            Some(&(s, l, mag)) => {
                let (es, el) = (row.s - s, row.l - l);
                se += es * es + el * el;
                ss += row.sigma[0].powi(2) + row.sigma[1].powi(2);
                sw += (es / row.sigma[0]).powi(2) + (el / row.sigma[1]).powi(2);
                n += 1;
                snrs.push(expected_snr(scenario, mag));
                good.push(true);
            }
            _ => {
                wrong += 1;
                good.push(false);
            }
        }
    }
    let per_axis = |v: f64| (v / (2 * n.max(1)) as f64).sqrt();
    let errors = CentroidErrors {
        rms_px: per_axis(se),
        reported_sigma_px: per_axis(ss),
        whitened_rms: per_axis(sw),
        median_snr: median(snrs),
        identified: n,
        wrong,
        rendered: truth.len(),
    };
    Ok(MeasuredCentroids {
        ident,
        good,
        errors,
    })
}

/// What a setting's three calibrations share: navcal's weighting (stepwise, per-image
/// attitude term) at the measured centroid σ, judged against the star list's truth.
struct Calibrations<'a> {
    cfg: &'a ImagesConfig,
    name: &'a str,
    sim: &'a navcal_sim::simulate::Simulation,
    centroid_sigma_px: f64,
    attitude_sigma_arcsec: f64,
}

impl Calibrations<'_> {
    /// From the images with one σ, from the images with each star's σ, from the star list.
    fn run(
        &self,
        images: &[Observation],
        star_list: &[Observation],
        progress: crate::images::StepProgress<'_>,
    ) -> Result<[Evaluated; 3], ExperimentError> {
        let model = ModelChoice::polynomial(self.cfg.degree);
        let sim = self.sim;
        let check = sim.check_observations();
        let ground = sim.truth.ground;
        let truth_cam = sim.truth.true_camera.clone();
        let judge = Judge {
            camera: &truth_cam,
            mounting: sim.truth.true_mounting(),
            check: &check,
            ifov_rad: ground.ifov_rad(),
        };
        let camera0 = starting_camera(ground.model().as_ref(), model).map_err(|source| {
            ExperimentError::Calibration {
                id: self.name.to_string(),
                source,
            }
        })?;
        let config = |per_star: bool| CalibrateConfig {
            scheme: navcal_models::schemes::stepwise(1),
            model,
            solver: clone_serde(&self.cfg.solver),
            centroid_sigma_px: Some(self.centroid_sigma_px),
            centroid_sigma_from_file: per_star,
            attitude_sigma_arcsec: Some(self.attitude_sigma_arcsec),
            robust: RobustLoss::None,
            screen: false,
            dependence: Default::default(),
        };
        let m0 = ground.mounting();
        let run = |id: &str, title: &str, obs: &[Observation], per_star: bool| {
            calibrate_and_evaluate(
                id,
                title,
                obs,
                &m0,
                camera0.as_ref(),
                &config(per_star),
                &judge,
                false,
            )
            .map(|(e, _)| e)
        };
        let step = format!("{}: calibrating", self.name);
        let from_images = run("images", "from images, one σ", images, false)?;
        progress(&step, 1, 3);
        let from_images_per_star = run(
            "images-per-star",
            "from images, each star's σ",
            images,
            true,
        )?;
        progress(&step, 2, 3);
        let from_star_list = run("star-list", "from the star list", star_list, false)?;
        progress(&step, 3, 3);
        Ok([from_images, from_images_per_star, from_star_list])
    }
}

/// Centroid error against SNR (the figure's data), PSF fit and weighted centroid.
fn centroid_accuracy(
    cfg: &ImagesConfig,
    progress: crate::images::StepProgress<'_>,
) -> (Vec<AccuracyRow>, Vec<AccuracyRow>) {
    let acc = AccuracySettings {
        frames: cfg.accuracy_frames,
        ..AccuracySettings::default()
    };
    let mut accuracy_psf = Vec::new();
    let mut accuracy_weighted = Vec::new();
    for (k, &snr) in cfg.accuracy_snrs.iter().enumerate() {
        progress("centroid accuracy", k, cfg.accuracy_snrs.len());
        let seed = 100 + k as u64;
        accuracy_psf.push(measure(snr, Centroider::Psf, seed, &acc).into());
        accuracy_weighted.push(measure(snr, Centroider::Weighted, seed, &acc).into());
    }
    (accuracy_psf, accuracy_weighted)
}

fn to_accuracy(r: &AccuracyRow) -> Accuracy {
    Accuracy {
        snr: r.snr,
        rms: r.rms_px,
        bound_4: r.bound_px,
        bound_5: r.bound_px,
        mean_sigma: r.reported_sigma_px,
        n: r.stars,
        missed: 0,
    }
}

fn write(path: &Path, text: &str) -> Result<(), ExperimentError> {
    navcal_io::atomic::write_atomic(path, text)
        .map_err(|e| images_err(format!("writing {}: {e}", path.display())))
}

fn plot_err(e: PlotError) -> ExperimentError {
    images_err(e)
}

/// Most cells of the detections figure along an axis: the image is binned to fit, which
/// keeps the SVG (one rectangle a cell) well under 1 MB.
const MAX_CELLS: usize = 96;

/// The detections figure: the first setting's first image with identified stars, binned to
/// at most [`MAX_CELLS`] cells an axis, every detection circled and labelled with its
/// catalog id.
fn detections_figure(out: &Path, set: &SettingResult, path: &Path) -> Result<(), ExperimentError> {
    let dir = out.join(&set.name);
    let ident = read_identified(&dir.join("obs.csv"))?;
    let stars = navcal_images::extract::read_stars(dir.join("stars.csv")).map_err(images_err)?;
    let Some(first) = ident.first() else {
        return Ok(());
    };
    let image = first.image;
    let file = stars
        .iter()
        .find(|r| r.image == image)
        .map(|r| PathBuf::from(&r.file))
        .ok_or_else(|| images_err(format!("image {image} has no stars row")))?;
    let img = read_raw(&file).map_err(images_err)?;
    let (w, h) = (img.width(), img.height());
    let bin = w.max(h).div_ceil(MAX_CELLS).max(1);
    let (cw, ch) = (w / bin, h / bin);
    let (s0, l0) = (0usize, 0usize);
    let mut pixels = vec![0f32; cw * ch];
    for (r, row) in pixels.chunks_mut(cw).enumerate() {
        for l in r * bin..(r + 1) * bin {
            let line = img.row(l);
            for (c, v) in row.iter_mut().enumerate() {
                *v += line[c * bin..(c + 1) * bin].iter().sum::<f32>();
            }
        }
    }
    let n = (bin * bin) as f32;
    pixels.iter_mut().for_each(|v| *v /= n);
    let (cw, ch) = (cw * bin, ch * bin);
    let inside = |s: f64, l: f64| {
        s >= s0 as f64 - 0.5
            && s < (s0 + cw) as f64 - 0.5
            && l >= l0 as f64 - 0.5
            && l < (l0 + ch) as f64 - 0.5
    };
    let marks: Vec<Mark> = stars
        .iter()
        .filter(|r| r.image == image && inside(r.star.s, r.star.l))
        .map(|r| Mark {
            s: r.star.s,
            l: r.star.l,
            label: ident
                .iter()
                .find(|i| i.image == image && (i.s - r.star.s).hypot(i.l - r.star.l) < 1e-9)
                .map(|i| format!("{}", i.star_id))
                .unwrap_or_default(),
        })
        .collect();
    plot_detections(
        &Crop {
            pixels: &pixels,
            width: cw / bin,
            s0,
            l0,
            bin,
        },
        &marks,
        &format!(
            "{}: image {image} ({bin} x {bin} binned); detections circled, catalog ids",
            set.name
        ),
        path,
    )
    .map_err(plot_err)
}

/// Writes `report.md`, `results.json` and the figures into `out`; returns the files.
pub fn write_images_report(r: &ImagesReport, out: &Path) -> Result<Vec<PathBuf>, ExperimentError> {
    std::fs::create_dir_all(out).map_err(|e| images_err(format!("{}: {e}", out.display())))?;
    let mut files = Vec::new();
    let json = navcal_io::nonfinite::to_string_pretty(r)
        .unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"));
    write(&out.join("results.json"), &json)?;
    files.push(out.join("results.json"));
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# Calibration from star images (`navcal experiment images`)\n"
    );
    let _ = writeln!(
        md,
        "The paper's scenario ({} images, seed {}), rendered per setting, extracted, identified and \
         calibrated (stepwise, polynomial of degree 3, per-image attitude term), beside the \
         calibration from the simulation's star list of the same stars with the same centroid σ \
         (the measured RMS). Focal-plane RMS in arcsec (docs/spec.md §6). {:.0} s.\n",
        r.scenario.images,
        r.scenario.seed,
        r.seconds
    );
    let _ = writeln!(
        md,
        "| setting | PSF σ px | attitude σ \" | median SNR | identified / rendered | wrong | centroid RMS px | reported σ px | error/σ | map RMS images \" | per-star σ \" | star list \" | images / star list | per-star / images |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for s in &r.settings {
        let c = &s.centroid;
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.1} | {} / {} | {} | {:.3} | {:.3} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
            s.name,
            s.render.psf_sigma_px,
            s.attitude_sigma_arcsec,
            c.median_snr,
            c.identified,
            c.rendered,
            c.wrong,
            c.rms_px,
            c.reported_sigma_px,
            c.whitened_rms,
            s.from_images.map.rms_arcsec,
            s.from_images_per_star.map.rms_arcsec,
            s.from_star_list.map.rms_arcsec,
            s.ratio,
            s.per_star_gain
        );
    }
    for s in &r.settings {
        if !s.about.is_empty() {
            let _ = writeln!(md, "\n**{}**: {}", s.name, s.about);
        }
    }
    if let Some(first) = r.settings.first() {
        let p = out.join("detections.svg");
        detections_figure(out, first, &p)?;
        files.push(p);
        let p = out.join("map-images.svg");
        if let Some(map) = &first.from_images.focal_plane {
            plot_focal_plane_map(
                map,
                &format!("{}: calibrated from images, focal-plane error", first.name),
                &p,
            )
            .map_err(plot_err)?;
            files.push(p);
        }
        let _ = writeln!(
            md,
            "\n![detections](detections.svg)\n\n![focal-plane map](map-images.svg)"
        );
    }
    if !r.accuracy_psf.is_empty() {
        let p = out.join("centroid-snr.svg");
        let psf: Vec<Accuracy> = r.accuracy_psf.iter().map(to_accuracy).collect();
        let wc: Vec<Accuracy> = r.accuracy_weighted.iter().map(to_accuracy).collect();
        plot_centroid_accuracy(
            &psf,
            &wc,
            "Centroid error vs SNR (σ = 1 px, sky 100 e-, read 5 e-)",
            &p,
        )
        .map_err(plot_err)?;
        files.push(p);
        let _ = writeln!(md, "\n![centroid error vs SNR](centroid-snr.svg)\n");
        let _ = writeln!(md, "| SNR | PSF fit RMS px | bound px | weighted RMS px |");
        let _ = writeln!(md, "|---|---|---|---|");
        for (a, b) in r.accuracy_psf.iter().zip(&r.accuracy_weighted) {
            let _ = writeln!(
                md,
                "| {} | {:.4} | {:.4} | {:.4} |",
                a.snr, a.rms_px, a.bound_px, b.rms_px
            );
        }
    }
    write(&out.join("report.md"), &md)?;
    files.push(out.join("report.md"));
    Ok(files)
}
