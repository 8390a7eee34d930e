//! `navcal.export` and `navcal.import_solution`: navcal-interop's export and import requests
//! (the flags of `navcal export` / `navcal import`, docs/interop.md) from Python, returning the
//! same report the CLI prints as JSON; errors are the CLI's messages as navcal exceptions.

use std::path::PathBuf;

use pyo3::prelude::*;

use navcal_interop::error::InteropError;
use navcal_interop::export::{self, ExportRequest, Target};
use navcal_interop::import::{self, ImportRequest, Source};
use navcal_interop::spice::SpiceNames;

use crate::errors::raise;

fn interop_error(e: InteropError) -> PyErr {
    let kind = match &e {
        InteropError::Usage(_) => "ConfigError",
        InteropError::NotRepresentable { .. } => "NotRepresentable",
        _ => "InputError",
    };
    raise(kind, e.to_string())
}

fn report<T: serde::Serialize>(r: &T) -> PyResult<String> {
    serde_json::to_string(r).map_err(|e| raise("InputError", e.to_string()))
}

/// Exports a calibration file (`navcal export`); returns the report as JSON text.
#[pyfunction]
#[pyo3(signature = (calib, to, out, attitude=None, sip_order=None, max_error_px=None, allow_residual=false, frame_name=None, naif_id=None, spacecraft_frame=None, spacecraft_id=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn export_calibration(
    calib: PathBuf,
    to: &str,
    out: PathBuf,
    attitude: Option<Vec<f64>>,
    sip_order: Option<u32>,
    max_error_px: Option<f64>,
    allow_residual: bool,
    frame_name: Option<String>,
    naif_id: Option<i64>,
    spacecraft_frame: Option<String>,
    spacecraft_id: Option<i64>,
) -> PyResult<String> {
    let target: Target = to.parse().map_err(interop_error)?;
    let d = SpiceNames::default();
    let req = ExportRequest {
        calib,
        target,
        out,
        attitude: attitude
            .as_deref()
            .map(export::check_quaternion)
            .transpose()
            .map_err(interop_error)?,
        sip_order,
        max_error_px,
        allow_residual,
        spice: SpiceNames {
            camera_frame: frame_name.unwrap_or(d.camera_frame),
            camera_id: naif_id.unwrap_or(d.camera_id),
            define_spacecraft_frame: spacecraft_frame.is_none(),
            spacecraft_frame: spacecraft_frame.unwrap_or(d.spacecraft_frame),
            spacecraft_id: spacecraft_id.unwrap_or(d.spacecraft_id),
        },
    };
    report(&export::export(&req).map_err(interop_error)?)
}

/// Imports another tool's solution (`navcal import`); returns the report as JSON text.
#[pyfunction]
#[pyo3(signature = (source, inputs, out, camera=None, width=None, height=None, pixel_pitch_mm=None, attitude=None, wcs=None, degree=None, max_error_px=None, instrument_id=None, spacecraft_frame=None))]
#[allow(clippy::too_many_arguments)]
pub(crate) fn import_solution(
    source: &str,
    inputs: Vec<PathBuf>,
    out: PathBuf,
    camera: Option<PathBuf>,
    width: Option<u32>,
    height: Option<u32>,
    pixel_pitch_mm: Option<f64>,
    attitude: Option<Vec<f64>>,
    wcs: Option<Vec<PathBuf>>,
    degree: Option<u32>,
    max_error_px: Option<f64>,
    instrument_id: Option<i64>,
    spacecraft_frame: Option<String>,
) -> PyResult<String> {
    let source: Source = source.parse().map_err(interop_error)?;
    let req = ImportRequest {
        inputs,
        out,
        camera,
        width,
        height,
        pixel_pitch_mm,
        attitude: attitude
            .as_deref()
            .map(export::check_quaternion)
            .transpose()
            .map_err(interop_error)?,
        wcs: wcs.unwrap_or_default(),
        degree,
        max_error_px,
        instrument_id,
        spacecraft_frame,
    };
    report(&import::import(source, &req).map_err(interop_error)?)
}
