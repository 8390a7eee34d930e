//! What an import hands to navcal: a mounting and an internal model read or fitted from
//! another tool's file, written as a calibration JSON (docs/spec.md §8.4, `scheme`
//! `imported`, no stages: nothing was solved) that `navcal los`, `evaluate` and
//! `calibrate --from` read, or, for a pinhole or strict model, as a camera TOML (§8.3) that
//! `calibrate --camera` starts from.

use std::path::Path;

use navcal_io::calib_file::{
    Calibration, CalibrationOptions, ExternalAngles, InputInfo, CALIBRATION_FORMAT,
    CALIBRATION_VERSION,
};
use navcal_io::camera_file::CameraFile;
use navcal_models::frames::Mounting;
use navcal_models::CameraModel;

use crate::error::InteropError;

/// The `scheme` of an imported calibration.
pub const IMPORTED_SCHEME: &str = "imported";

/// A calibration holding `mounting` and `internal`, read from `source`.
pub fn calibration(
    mounting: &Mounting,
    internal: Box<dyn CameraModel>,
    source: &str,
) -> Calibration {
    Calibration {
        format: CALIBRATION_FORMAT.into(),
        version: CALIBRATION_VERSION,
        external: ExternalAngles::from_mounting(mounting),
        model: internal.kind().into(),
        internal,
        scheme: IMPORTED_SCHEME.into(),
        solver: serde_json::Value::Null,
        options: CalibrationOptions {
            centroid_sigma_px: None,
            centroid_sigma_from_file: false,
            attitude_sigma_arcsec: None,
            robust: "none".into(),
            robust_k: 0.0,
        },
        input: InputInfo {
            obs_file: source.into(),
            ..InputInfo::default()
        },
        stages: Vec::new(),
        flagged: Vec::new(),
        formal: None,
        verdict: None,
        screening: None,
        dependence: None,
        created_by: Calibration::creator(),
    }
}

/// Writes `calib` to `out`: a camera TOML when `out` ends in `.toml` (pinhole and strict
/// models only), else calibration JSON. Atomic either way.
pub fn write(out: &Path, calib: &Calibration) -> Result<(), InteropError> {
    if out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("toml"))
    {
        let file = CameraFile {
            detector: *calib.internal.detector(),
            mounting: calib.mounting(),
            internal: calib.internal.clone(),
            readout: Default::default(),
            dependence: Default::default(),
        };
        if !navcal_models::camera::registry::kind(calib.internal.kind())?.camera_file {
            return Err(InteropError::Usage(format!(
                "{}: a camera file cannot hold a {} model (docs/spec.md §8.3); write a calibration `.json` instead",
                out.display(),
                calib.internal.kind()
            )));
        }
        file.write(out)?;
    } else {
        calib.write(out)?;
    }
    Ok(())
}
