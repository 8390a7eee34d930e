//! Which flags of each command name a file it reads and which a file it writes, handed to
//! `navcal_io::run_files` so that no output overwrites an input of the same run, nor
//! another output (docs/spec.md §10). Each command calls its function first, before any
//! file is read or written; the rule lives in one place and every command's list here.

use std::path::{Path, PathBuf};

use anyhow::Result;
use navcal_io::run_files::RunFiles;

use crate::calibrate::{CalibrateArgs, ConvertArgs};
use crate::extract::ExtractArgs;
use crate::identify::IdentifyArgs;
use crate::interop::ExportArgs;
use crate::lis_db::BuildArgs;
use crate::sim::EvaluateArgs;
use crate::track::TrackArgs;

/// A `--catalog` that names a file (not `synthetic…`).
fn catalog_file(spec: &str) -> Option<&Path> {
    let p = Path::new(spec);
    p.is_file().then_some(p)
}

/// The image files of IMAGE_OR_DIR arguments as the batch will read them (a directory that
/// cannot be listed is left to the batch to report).
fn images(inputs: &[PathBuf]) -> Vec<PathBuf> {
    navcal_images::batch::list_images(inputs).unwrap_or_else(|_| inputs.to_vec())
}

pub fn calibrate(a: &CalibrateArgs) -> Result<()> {
    let mut files = RunFiles::new()
        .input("--camera", &a.camera)
        .input_opt("--obs", a.obs.as_ref())
        .input_opt("--from", a.from.as_ref())
        .input_opt("--attitude", a.attitude.as_ref())
        .input_opt("--catalog", a.catalog.as_deref().and_then(catalog_file))
        .inputs("--images", images(&a.images))
        .output("--out", &a.out)
        .output_opt("--attitude-out", a.attitude_out.as_ref());
    if !a.images.is_empty() {
        for (what, path) in crate::calibrate::beside_out(&a.out) {
            files = files.output(&format!("--images' {what} file"), path);
        }
    }
    files.check()?;
    Ok(())
}

pub fn convert(a: &ConvertArgs) -> Result<()> {
    RunFiles::new()
        .input("INPUT", &a.input)
        .input_opt("--camera", a.camera.as_ref())
        .output("OUTPUT", &a.output)
        .check()?;
    Ok(())
}

pub fn extract(a: &ExtractArgs) -> Result<()> {
    RunFiles::new()
        .input("--camera", &a.camera)
        .inputs("IMAGE_OR_DIR", images(&a.inputs))
        .output("--out", &a.out)
        .check()?;
    Ok(())
}

/// `report`: the report path the command writes (its default included).
pub fn identify(a: &IdentifyArgs, report: &Path) -> Result<()> {
    RunFiles::new()
        .input("--camera", &a.camera)
        .input("--stars", &a.stars)
        .input_opt("--attitude", a.attitude.as_ref())
        .input_opt("--lis-db", a.lis_db.as_ref())
        .input_opt("--catalog", catalog_file(&a.catalog))
        .output("--out", &a.out)
        .output("--report", report)
        .check()?;
    Ok(())
}

pub fn track(a: &TrackArgs) -> Result<()> {
    RunFiles::new()
        .input("--camera", &a.camera)
        .input_opt("--start", a.start.as_ref())
        .input("--obs", &a.obs)
        .input_opt("--truth", a.truth.as_ref())
        .output("--out", &a.out)
        .output_opt("--plot", a.plot.as_ref())
        .check()?;
    Ok(())
}

pub fn lis_db_build(a: &BuildArgs) -> Result<()> {
    RunFiles::new()
        .input_opt("--catalog", catalog_file(&a.catalog))
        .output("--out", &a.out)
        .check()?;
    Ok(())
}

pub fn evaluate(a: &EvaluateArgs) -> Result<()> {
    RunFiles::new()
        .input("--calib", &a.calib)
        .input("--truth", &a.truth)
        .input("--check", &a.check)
        .output_opt("--map-csv", a.map_csv.as_ref())
        .check()?;
    Ok(())
}

pub fn export(a: &ExportArgs) -> Result<()> {
    RunFiles::new()
        .input("--calib", &a.calib)
        .output("--out", &a.out)
        .check()?;
    Ok(())
}

/// `navcal import`: the files it reads (the solutions or kernels, each `.corr`'s `.wcs`, the
/// camera file) against the one it writes.
pub fn import(req: &navcal_interop::import::ImportRequest) -> Result<()> {
    RunFiles::new()
        .inputs("FILES", &req.inputs)
        .inputs("--wcs", &req.wcs)
        .input_opt("--camera", req.camera.as_ref())
        .output("--out", &req.out)
        .check()?;
    Ok(())
}
