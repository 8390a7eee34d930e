//! The camera file as every command reads it (docs/spec.md §8.3): parsed, and what in it is
//! implausible (a pixel pitch or a field that looks like a unit slip) said as warnings.

use anyhow::Result;
use navcal_io::camera_file::CameraFile;

/// Reads a camera file and prints what in it is implausible (a unit slip) as warnings.
pub(crate) fn read_camera(path: &std::path::Path) -> Result<CameraFile> {
    let camera = CameraFile::read(path)?;
    for w in camera.plausibility() {
        eprintln!("navcal: warning: {}: {w}", path.display());
    }
    Ok(camera)
}
