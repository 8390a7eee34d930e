//! The front half as batches of files (docs/spec.md §14.3–§14.6): the image list of a set of
//! files and directories, extraction of a whole batch into one `STARS.csv` (a bad image is
//! reported and skipped, the batch goes on), and identification from the stars, attitude
//! and camera files into the observation file and its per-image report. `navcal extract`,
//! `navcal identify`, `navcal calibrate --images` and `navcal run` with an `[images]`
//! section all call these, so there is one extraction driver and one identification driver.

use std::path::{Path, PathBuf};

use navcal_catalogs::Catalog;
use navcal_io::camera_file::CameraFile;
use navcal_io::FileError;

use crate::extract::{extract, ExtractError, ExtractOptions, StarRow, StarsWriter};
use crate::formats::read_image_for;
use crate::identify::attitude_input::read_attitudes;
use crate::identify::output::{observation_rows, write_observation_file, write_report};
use crate::identify::stars_input::read_stars;
use crate::identify::{
    identify_with_progress, join_inputs_named, Identification, IdentifyError, IdentifyOptions,
};

/// File extensions taken from a directory (what is read is still decided by the magic bytes).
pub const IMAGE_EXTENSIONS: [&str; 9] = [
    "fits", "fit", "fts", "tif", "tiff", "png", "jpg", "jpeg", "bmp",
];

/// Errors of a batch that stop it (a bad image does not: it is skipped).
#[derive(Debug, thiserror::Error)]
pub enum BatchError {
    #[error("cannot list {}: {source}", path.display())]
    List {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: no image files ({}) in this directory", path.display(), IMAGE_EXTENSIONS.join(", "))]
    EmptyDirectory { path: PathBuf },
    #[error("--{0}")]
    Option(#[from] ExtractError),
    #[error(transparent)]
    File(#[from] FileError),
    #[error("no image could be read ({given} given, all skipped); {} not written", out.display())]
    NoImage { given: usize, out: PathBuf },
    #[error(transparent)]
    Identify(#[from] IdentifyError),
    #[error("no star was identified in the {images} images, so {} is not written; each image's reason is in {}", out.display(), report.display())]
    NoStar {
        images: usize,
        out: PathBuf,
        report: PathBuf,
    },
}

/// The image files of `inputs`: a file is taken as given, a directory gives its image files
/// (by extension, any case) in name order.
pub fn list_images(inputs: &[PathBuf]) -> Result<Vec<PathBuf>, BatchError> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|source| BatchError::List {
                    path: p.clone(),
                    source,
                })?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.is_file()
                        && f.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                            IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                        })
                })
                .collect();
            files.sort();
            if files.is_empty() {
                return Err(BatchError::EmptyDirectory { path: p.clone() });
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

/// An image the batch skipped.
#[derive(Clone, Debug, PartialEq)]
pub struct Skipped {
    pub image: usize,
    pub file: PathBuf,
    pub reason: String,
}

/// What an extraction batch did.
#[derive(Clone, Debug, PartialEq)]
pub struct ExtractSummary {
    pub images: usize,
    pub extracted: usize,
    pub skipped: Vec<Skipped>,
    pub stars: u64,
}

/// Extracts every image of `images` (numbered from 0 in this order, skipped ones included)
/// with the camera's detector size and readout orientation, writing one `STARS.csv` at
/// `out`. `on_skip` hears each bad image as it is skipped; `progress(done, total)` is called
/// after each image. No readable image at all is an error and nothing is written.
pub fn extract_batch(
    camera: &CameraFile,
    images: &[PathBuf],
    opts: &ExtractOptions,
    out: &Path,
    on_skip: &mut dyn FnMut(&Skipped),
    progress: &mut dyn FnMut(usize, usize),
) -> Result<ExtractSummary, BatchError> {
    opts.validate()?;
    let d = camera.detector;
    let mut writer = StarsWriter::create(out)?;
    let mut skipped = Vec::new();
    let mut extracted = 0usize;
    for (i, path) in images.iter().enumerate() {
        let result = read_image_for(path, camera.readout, d.width as usize, d.height as usize)
            .map_err(|e| e.to_string())
            .and_then(|img| {
                extract(&img, opts).map_err(|e| format!("image `{}`: {e}", path.display()))
            });
        match result {
            Ok(ex) => {
                for star in ex.stars {
                    writer.write(&StarRow {
                        image: i as u64,
                        file: path.display().to_string(),
                        star,
                    })?;
                }
                extracted += 1;
            }
            Err(reason) => {
                let s = Skipped {
                    image: i,
                    file: path.clone(),
                    reason,
                };
                on_skip(&s);
                skipped.push(s);
            }
        }
        progress(i + 1, images.len());
    }
    if extracted == 0 {
        return Err(BatchError::NoImage {
            given: images.len(),
            out: out.to_path_buf(),
        });
    }
    let stars = writer.rows();
    writer.finish()?;
    Ok(ExtractSummary {
        images: images.len(),
        extracted,
        skipped,
        stars,
    })
}

/// The identification report's default path beside `out` (the observation file of
/// `identify`, the calibration of `calibrate --images`): OUT's stem and `.identify.csv`
/// (`ident.csv` → `ident.identify.csv`, `calib.json` → `calib.identify.csv`).
pub fn default_report_path(out: &Path) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "identify".into());
    out.with_file_name(format!("{stem}.identify.csv"))
}

/// What an identification batch found and wrote.
#[derive(Debug)]
pub struct IdentifySummary {
    pub identification: Identification,
    /// Rows of the observation file.
    pub rows: usize,
    /// Detections in the stars file.
    pub detections: usize,
}

/// Identifies the stars of the stars file `stars` with the attitudes of `attitude`
/// (docs/spec.md §14.4) and writes the observation file `out` and the report `report`.
/// `progress(done, total)` counts the images solved on their own (the longest phase).
#[allow(clippy::too_many_arguments)]
pub fn identify_files(
    camera: &CameraFile,
    stars: &Path,
    attitude: &Path,
    catalog: &dyn Catalog,
    opts: &IdentifyOptions,
    out: &Path,
    report: &Path,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<IdentifySummary, BatchError> {
    let file = read_stars(stars)?;
    file.check_detector(stars, &camera.detector)?;
    let attitudes = read_attitudes(attitude)?;
    let images = join_inputs_named(&file, stars, &attitudes, attitude)?;
    let id = identify_with_progress(camera, catalog, &images, opts, progress)?;
    // The report first: when nothing is identified it is what says why, image by image.
    write_report(report, &id)?;
    if observation_rows(&images, &id).is_empty() {
        return Err(BatchError::NoStar {
            images: images.len(),
            out: out.to_path_buf(),
            report: report.to_path_buf(),
        });
    }
    let rows = write_observation_file(out, &images, &id)?;
    Ok(IdentifySummary {
        identification: id,
        rows,
        detections: file.detections.len(),
    })
}
