//! `render`: a scenario's sky as star images (docs/spec.md §14.2).

use std::path::PathBuf;

use anyhow::{anyhow, Result};
use clap::Args;

use navcal_images::formats::Format;
use navcal_sim::render::render_scenario;
use navcal_sim::scenario::Scenario;

use crate::progress::Progress;

#[derive(Args, Debug)]
#[command(after_help = "Example:
  navcal render adapters/images/configs/render-small.toml --out render/ --format fits
Writes render/image_00000.fits … (one image per attitude), render/attitude.csv (image,file,
q0,q1,q2,q3,t: the reported attitude, with the simulation's attitude noise),
render/stars_truth.csv (each rendered star's true centroid, id, magnitude, electrons, expected
SNR, saturated), render/defects.csv (hot pixels, cosmic rays), render/camera.toml (the ground
camera), render/truth.json and render/scenario.toml. The scenario's [render] table sets the
photometry, PSF and sensor (docs/spec.md §14.2).")]
pub struct RenderArgs {
    /// Scenario (TOML, docs/spec.md §7 with the [render] table of §14.2).
    pub scenario: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Image file format: fits, tiff or png.
    #[arg(long, default_value = "fits")]
    pub format: String,
}

pub fn render_cmd(a: RenderArgs) -> Result<()> {
    let format = Format::from_name(&a.format)
        .ok_or_else(|| anyhow!("--format {:?}: expected fits, tiff or png", a.format))?;
    let scenario = Scenario::read(&a.scenario)?;
    let progress = Progress::new();
    progress.say("building the synthetic catalog");
    let catalog = scenario.catalog.build()?;
    let summary = render_scenario(&scenario, &catalog, &a.out, format, &mut |done, total| {
        progress.step("rendering", done as u64, total as u64)
    })?;
    drop(progress);
    eprintln!(
        "navcal: {} images with {} stars ({} saturated) written to {}",
        summary.images,
        summary.stars,
        summary.saturated,
        summary.out.display()
    );
    Ok(())
}
