//! The `[images]` section of a run config (docs/spec.md §14.6) and the front half it drives:
//! images (rendered from the scenario's `[render]` table, or files with an attitude file) →
//! `stars.csv` (extract) → `obs.csv` and its report (identify), every file written into the
//! run's output directory so each step can be rerun or inspected. The work is navcal-images'
//! (`render::render_scenario`, `batch::extract_batch`, `batch::identify_files`); this module
//! only turns the config into their options and says where the files went.

use std::path::{Path, PathBuf};

use navcal_catalogs::Catalog;
use navcal_images::batch::{extract_batch, identify_files, list_images, Skipped};
use navcal_images::extract::{Centroider, ExtractOptions};
use navcal_images::formats::Format;
use navcal_images::identify::catalog_choice::open_catalog;
use navcal_images::identify::IdentifyRequest;
use navcal_io::camera_file::CameraFile;
use navcal_models::Observation;
use navcal_sim::render::render_scenario;
use navcal_sim::scenario::Scenario;
use serde::{Deserialize, Serialize};

use crate::error::ExperimentError;

/// `[images]`: where the images come from, and the extraction and identification settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImagesSection {
    /// Image files or directories (read in name order). Absent: the scenario's calibration
    /// images are rendered from its `[render]` table into `OUT/images/`.
    #[serde(default)]
    pub files: Vec<PathBuf>,
    /// The telemetry attitudes of `files` (`image,file,q0,q1,q2,q3[,t]`); required with them.
    #[serde(default)]
    pub attitude: Option<PathBuf>,
    /// The prior camera of `files` (default: the scenario's ground camera).
    #[serde(default)]
    pub camera: Option<PathBuf>,
    /// Rendered image format: fits (default), tiff or png.
    #[serde(default)]
    pub format: Option<String>,
    /// Catalog to identify against, as `navcal identify --catalog` (default: the scenario's).
    #[serde(default)]
    pub catalog: Option<String>,
    #[serde(default)]
    pub extract: ExtractSection,
    #[serde(default)]
    /// `[images.identify]`: the `navcal identify` flags (docs/spec.md §14.4), their one
    /// schema; absent keys take the flags' defaults.
    pub identify: IdentifyRequest,
}

/// `[images.extract]`: the `navcal extract` flags (docs/spec.md §14.3); absent keys take
/// their defaults, except `psf_sigma_px`, which defaults to the rendered PSF's σ when the
/// images are rendered.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExtractSection {
    pub threshold_sigma: Option<f64>,
    pub min_area: Option<usize>,
    pub psf_sigma_px: Option<f64>,
    /// `psf` or `weighted`.
    pub centroider: Option<String>,
    pub saturation: Option<f64>,
    pub gain: Option<f64>,
    pub background_tile: Option<usize>,
}

fn config(message: String) -> ExperimentError {
    ExperimentError::Config {
        path: "[images]".into(),
        message,
    }
}

impl ExtractSection {
    /// The extraction options, `psf_sigma_px` defaulting to `psf_default`.
    pub fn options(&self, psf_default: f64) -> Result<ExtractOptions, ExperimentError> {
        let d = ExtractOptions::default();
        let centroider = match &self.centroider {
            Some(c) => c.parse::<Centroider>().map_err(config)?,
            None => d.centroider,
        };
        let o = ExtractOptions {
            threshold_sigma: self.threshold_sigma.unwrap_or(d.threshold_sigma),
            min_area: self.min_area.unwrap_or(d.min_area),
            psf_sigma_px: self.psf_sigma_px.unwrap_or(psf_default),
            centroider,
            saturation: self.saturation,
            gain: self.gain,
            tile: self.background_tile.unwrap_or(d.tile),
            ..d
        };
        o.validate().map_err(|e| config(format!("extract: {e}")))?;
        Ok(o)
    }
}

/// Where the front half wrote its files, and what it found.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct FrontHalfSummary {
    /// The images (`OUT/images/` when rendered; the given files otherwise).
    pub images_dir: Option<PathBuf>,
    pub attitude: PathBuf,
    pub camera: PathBuf,
    pub stars: PathBuf,
    pub observations: PathBuf,
    pub report: PathBuf,
    pub images: usize,
    pub images_skipped: usize,
    pub detections: u64,
    pub images_identified: usize,
    pub identified: usize,
}

/// The front half's outcome: its files and the identified observations.
#[derive(Debug)]
pub struct FrontHalf {
    pub summary: FrontHalfSummary,
    pub observations: Vec<Observation>,
    /// The images skipped by the extraction.
    pub skipped: Vec<Skipped>,
}

/// A batch step's progress: `(step, done, total)`.
pub type StepProgress<'a> = &'a (dyn Fn(&str, usize, usize) + Sync);

/// Runs images → extract → identify for `scenario` into `out` (docs/spec.md §14.6).
/// `catalog` is the scenario's, used unless the section names another.
pub fn run_front_half(
    section: &ImagesSection,
    scenario: &Scenario,
    catalog: &dyn Catalog,
    out: &Path,
    progress: StepProgress<'_>,
) -> Result<FrontHalf, ExperimentError> {
    std::fs::create_dir_all(out).map_err(|e| config(format!("creating {}: {e}", out.display())))?;
    let images_err = |e: &dyn std::fmt::Display| ExperimentError::Images(e.to_string());
    let (files, attitude, camera_path, images_dir, psf_default) = if section.files.is_empty() {
        if section.attitude.is_some() || section.camera.is_some() {
            return Err(config(
                "`attitude` and `camera` go with `files`; rendered images bring their own".into(),
            ));
        }
        let format = match &section.format {
            Some(f) => Format::from_name(f)
                .ok_or_else(|| config(format!("format {f:?}: expected fits, tiff or png")))?,
            None => Format::Fits,
        };
        let dir = out.join("images");
        render_scenario(scenario, catalog, &dir, format, &mut |d, t| {
            progress("rendering", d, t)
        })
        .map_err(|e| images_err(&e))?;
        let files = list_images(std::slice::from_ref(&dir)).map_err(|e| images_err(&e))?;
        (
            files,
            dir.join("attitude.csv"),
            dir.join("camera.toml"),
            Some(dir),
            scenario.render.psf_sigma_px,
        )
    } else {
        let attitude = section
            .attitude
            .clone()
            .ok_or_else(|| config("`files` needs `attitude`, the telemetry attitudes".into()))?;
        let camera_path = match &section.camera {
            Some(c) => c.clone(),
            None => {
                let p = out.join("camera.toml");
                scenario
                    .ground_camera()
                    .camera_file()
                    .write(&p)
                    .map_err(|e| images_err(&e))?;
                p
            }
        };
        let files = list_images(&section.files).map_err(|e| images_err(&e))?;
        (
            files,
            attitude,
            camera_path,
            None,
            ExtractOptions::default().psf_sigma_px,
        )
    };
    let camera = CameraFile::read(&camera_path).map_err(|e| images_err(&e))?;
    let ex_opts = section.extract.options(psf_default)?;
    let stars = out.join("stars.csv");
    let mut skipped_now = Vec::new();
    let ex = extract_batch(
        &camera,
        &files,
        &ex_opts,
        &stars,
        &mut |s| skipped_now.push(s.clone()),
        &mut |d, t| progress("extracting", d, t),
    )
    .map_err(|e| images_err(&e))?;
    let opened;
    let cat: &dyn Catalog = match &section.catalog {
        Some(spec) => {
            opened = open_catalog(spec, None).map_err(|e| images_err(&e))?;
            opened.as_ref()
        }
        None => catalog,
    };
    let obs_path = out.join("obs.csv");
    let report = out.join("identify.csv");
    let id_opts = section
        .identify
        .checked()
        .map_err(|e| config(format!("identify: {e}")))?;
    let id = identify_files(
        &camera,
        &stars,
        &attitude,
        cat,
        &id_opts,
        &obs_path,
        &report,
        &|d, t| progress("identifying", d, t),
    )
    .map_err(|e| images_err(&e))?;
    let observations = navcal_io::observations::csv::read_all(&obs_path, camera.detector)
        .map_err(|e| images_err(&e))?;
    Ok(FrontHalf {
        summary: FrontHalfSummary {
            images_dir,
            attitude,
            camera: camera_path,
            stars,
            observations: obs_path,
            report,
            images: ex.images,
            images_skipped: ex.skipped.len(),
            detections: ex.stars,
            images_identified: id.identification.identified_images(),
            identified: id.rows,
        },
        observations,
        skipped: ex.skipped,
    })
}
