//! The checkpoint file (`calibrate --checkpoint DIR`'s `state.json`, docs/spec.md §9): read as
//! a resumed run reads it, then resumed — the paper's default calibration of a 30-row
//! observation seed continued from the saved stage, iterate and solver state. The file is
//! checked twice: as given, and resealed with the run's own fingerprint, so that what lies
//! behind the fingerprint check (the scheme and solver state a resume trusts) is reached
//! too, as `lis_db_sealed` recomputes the database's checksum.

use navcal_io::camera_file::CameraFile;
use navcal_io::checkpoint::CheckpointDir;
use navcal_io::observations::arrow::ObservationInput;
use navcal_models::frames::paper_detector;
use navcal_pipeline::request::CalibrationRequest;

use crate::{scratch, Outcome};

/// The run the checkpoint is resumed into: the simulation seeds' camera and observations.
const CAMERA: &str = include_str!("../../seeds/camera_toml/sim-camera.toml");
const OBSERVATIONS: &[u8] = include_bytes!("../../seeds/obs_csv/sim-30-rows.csv");

/// The fingerprint of that run in this target (any fixed string: the target stamps it).
pub const FINGERPRINT: &str = "fuzz-checkpoint-run";

/// A checkpoint's `state.json`.
pub fn checkpoint(data: &[u8]) -> Outcome {
    let as_given = resume(data);
    // Resealed: the same JSON with this run's fingerprint, when it is a JSON object at all.
    let resealed = match serde_json::from_slice::<serde_json::Value>(data) {
        Ok(serde_json::Value::Object(mut map)) => {
            map.insert("fingerprint".into(), FINGERPRINT.into());
            Some(resume(
                &serde_json::to_vec(&map).map_err(|e| e.to_string())?,
            ))
        }
        _ => None,
    };
    resealed.unwrap_or(as_given)
}

/// Opens a checkpoint directory holding `state` and resumes the run from it.
fn resume(state: &[u8]) -> Outcome {
    let obs = scratch::file("obs.csv", OBSERVATIONS);
    let dir = obs
        .parent()
        .expect("a scratch directory")
        .join("checkpoint");
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    std::fs::write(dir.join("state.json"), state).map_err(|e| e.to_string())?;
    let (_, saved) = CheckpointDir::open(&dir, FINGERPRINT.into()).map_err(|e| e.to_string())?;
    let camera = CameraFile::parse(CAMERA, "camera.toml").map_err(|e| e.to_string())?;
    let prepared = CalibrationRequest::default()
        .prepare(&camera, None)
        .map_err(|e| e.to_string())?;
    let mut file = ObservationInput::open(&obs, paper_detector()).map_err(|e| e.to_string())?;
    file.scan(true, Some(&dir)).map_err(|e| e.to_string())?;
    prepared
        .run(file, saved, &mut |_| Ok(()), None)
        .map(|_| ())
        .map_err(|e| e.to_string())
}
