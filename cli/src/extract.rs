//! `navcal extract` (docs/spec.md §14.3): star images in, `STARS.csv` out. Parses the flags,
//! lists the images (files, or the image files of a directory in name order), reads each,
//! (any format of docs/spec.md §14.1, in the camera's readout orientation), hands it to
//! `navcal_images::extract` and writes the rows; a bad image is reported and
//! skipped, the batch goes on.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Args;
use navcal_images::extract::{extract, Centroider, ExtractOptions, StarRow, StarsWriter};
use navcal_images::formats::read_image_for;

#[derive(Args, Debug)]
#[command(
    after_help = "Examples (on the images of `navcal render adapters/images/configs/render-small.toml --out render/`):
  navcal extract --camera render/camera.toml --out stars.csv render/
  navcal extract --camera render/camera.toml --out stars.csv render/image_00000.fits render/image_00001.fits --psf-sigma-px 1.2
  navcal extract --camera render/camera.toml --out stars.csv render/ --centroider weighted --saturation 4095 --gain 2.1"
)]
pub struct ExtractArgs {
    /// Camera file (docs/spec.md §8.3): every image must have its detector's size.
    #[arg(long)]
    pub camera: PathBuf,
    /// Output stars file (docs/spec.md §14.3).
    #[arg(long)]
    pub out: PathBuf,
    /// Image files, or directories whose image files (by extension) are read in name order.
    #[arg(required = true, value_name = "IMAGE_OR_DIR")]
    pub inputs: Vec<PathBuf>,
    /// Detection threshold in σ of the matched-filtered noise.
    #[arg(long, default_value_t = 5.0)]
    pub threshold_sigma: f64,
    /// Minimum footprint (filtered pixels above the threshold) of a star.
    #[arg(long, default_value_t = 5)]
    pub min_area: usize,
    /// PSF σ in pixels: the matched filter, the sharpness test and the fit's start.
    #[arg(long, default_value_t = 1.0)]
    pub psf_sigma_px: f64,
    /// `psf` (Gaussian PSF fit by Levenberg–Marquardt) or `weighted` (intensity-weighted).
    #[arg(long, default_value = "psf", value_parser = parse_centroider)]
    pub centroider: Centroider,
    /// Raw pixel value at and above which a pixel is saturated (left out of the fit, star
    /// flagged).
    #[arg(long)]
    pub saturation: Option<f64>,
    /// Detector gain, e⁻/ADU: adds each star's photon noise to its pixels' σ.
    #[arg(long)]
    pub gain: Option<f64>,
    /// Background tile size, px.
    #[arg(long, default_value_t = 64)]
    pub background_tile: usize,
}

fn parse_centroider(s: &str) -> Result<Centroider, String> {
    s.parse()
}

/// File extensions taken from a directory.
const IMAGE_EXTENSIONS: [&str; 6] = ["fits", "fit", "fts", "tif", "tiff", "png"];

fn list_images(inputs: &[PathBuf]) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for p in inputs {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot list {}", p.display()))?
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
                bail!(
                    "{}: no image files ({}) in this directory",
                    p.display(),
                    IMAGE_EXTENSIONS.join(", ")
                );
            }
            out.extend(files);
        } else {
            out.push(p.clone());
        }
    }
    Ok(out)
}

pub fn extract_cmd(a: ExtractArgs) -> Result<()> {
    let camera = navcal_io::camera_file::read_camera(&a.camera)?;
    let opts = ExtractOptions {
        threshold_sigma: a.threshold_sigma,
        min_area: a.min_area,
        psf_sigma_px: a.psf_sigma_px,
        centroider: a.centroider,
        saturation: a.saturation,
        gain: a.gain,
        tile: a.background_tile,
        ..ExtractOptions::default()
    };
    opts.validate().map_err(|e| anyhow::anyhow!("--{e}"))?;
    let images = list_images(&a.inputs)?;
    let d = camera.detector;
    let mut writer = StarsWriter::create(&a.out)?;
    let (mut done, mut skipped) = (0usize, 0usize);
    for (i, path) in images.iter().enumerate() {
        let result = read_image_for(path, camera.readout, d.width as usize, d.height as usize)
            .map_err(anyhow::Error::from)
            .and_then(|img| Ok(extract(&img, &opts)?));
        match result {
            Ok(ex) => {
                for star in ex.stars {
                    writer.write(&StarRow {
                        image: i as u64,
                        file: path.display().to_string(),
                        star,
                    })?;
                }
                done += 1;
            }
            Err(e) => {
                eprintln!("navcal: skipped image {i}: {e:#}");
                skipped += 1;
            }
        }
    }
    if done == 0 {
        bail!(
            "no image could be read ({} given, all skipped); {} not written",
            images.len(),
            a.out.display()
        );
    }
    let rows = writer.rows();
    writer.finish()?;
    println!(
        "extracted {rows} stars from {done} image(s){} -> {}",
        if skipped > 0 {
            format!(", {skipped} skipped")
        } else {
            String::new()
        },
        a.out.display()
    );
    Ok(())
}
