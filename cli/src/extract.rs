//! `navcal extract` (docs/spec.md §14.3): star images in, `STARS.csv` out. Parses the flags,
//! lists the images (files, or the image files of a directory in name order) and hands them
//! to `navcal_images::batch::extract_batch`, which reads each (any format of docs/spec.md
//! §14.1, in the camera's readout orientation), extracts it and writes the rows; a bad image
//! is reported and skipped, the batch goes on.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use navcal_images::batch::{extract_batch, list_images, Skipped};

use crate::progress::Progress;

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
    #[command(flatten)]
    pub flags: ExtractFlags,
}

/// The extraction flags, shared by `navcal extract` and `navcal calibrate --images`: the
/// images crate's one schema (`navcal_images::extract::request`), which Python reads too.
pub use navcal_images::extract::ExtractRequest as ExtractFlags;

pub fn extract_cmd(a: ExtractArgs) -> Result<()> {
    run_files(&a)?;
    let camera = crate::camera::read_camera(&a.camera)?;
    let opts = a.flags.options();
    opts.validate().map_err(|e| anyhow::anyhow!("--{e}"))?;
    let images = list_images(&a.inputs)?;
    let progress = Progress::bar(images.len() as u64, "extracting");
    let summary = extract_batch(
        &camera,
        &images,
        &opts,
        &a.out,
        &mut |s| progress.println(&skip_line(s)),
        &mut |done, _| progress.set(done as u64),
    )?;
    drop(progress);
    let skipped = summary.skipped.len();
    eprintln!(
        "navcal: extracted {} stars from {} image(s){} -> {}",
        summary.stars,
        summary.extracted,
        if skipped > 0 {
            format!(", {skipped} skipped")
        } else {
            String::new()
        },
        a.out.display()
    );
    if a.flags.gain.is_none() && summary.stars > 0 {
        // Without the gain the pixels' σ is the noise map's (sky and read noise): the star's
        // own photon noise, which dominates its core pixels, is missing, and the PSF fit's σ
        // is low by a factor that grows with the SNR (`reported_sigma_without_a_gain_against_
        // the_scatter` in adapters/images/tests/centroid_accuracy.rs measures it).
        eprintln!(
            "navcal: note: no --gain: sigma_s, sigma_l exclude the stars' photon noise and are low for bright stars (0.86x the actual scatter at SNR 20, 0.59x at SNR 100, 0.50x at SNR 300); give --gain (e-/ADU) for σ that match the scatter"
        );
    }
    Ok(())
}

/// The stderr line of a skipped image (docs/spec.md §14.3).
pub fn skip_line(s: &Skipped) -> String {
    format!("navcal: skipped image {}: {}", s.image, s.reason)
}

/// The files `extract` reads and writes.
fn run_files(a: &ExtractArgs) -> Result<()> {
    navcal_io::run_files::RunFiles::new()
        .input("--camera", &a.camera)
        .inputs("IMAGE_OR_DIR", crate::run_files::images(&a.inputs))
        .output("--out", &a.out)
        .check()?;
    Ok(())
}
