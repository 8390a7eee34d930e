//! `navcal import` as one request, shared by the CLI and the Python package: another tool's
//! solution read into navcal's files — observation rows (docs/spec.md §8.1) from
//! astrometry.net match lists or tetra3 solutions, a calibration (§8.4) or camera file (§8.3)
//! from a FITS WCS or SPICE kernels — with a report of what was read and, for a fit, its
//! residual in pixels.

use std::path::{Path, PathBuf};

use navcal_io::camera_file::CameraFile;
use navcal_io::observations::writer::write_observations;
use navcal_models::frames::{Attitude, Detector, Mounting};
use serde::Serialize;

use crate::error::InteropError;
use crate::wcs::import::WcsImportReport;
use crate::wcs::{camera_attitude, TanSip};
use crate::{astrometry_net, imported, spice, tetra3};

/// A format navcal imports from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Source {
    /// A FITS WCS header → calibration.
    Wcs,
    /// astrometry.net `.corr` match lists → observations.
    Corr,
    /// tetra3 / cedar-solve solution JSON → observations.
    Tetra3,
    /// SPICE FK/IK → camera file or calibration.
    Spice,
}

impl std::str::FromStr for Source {
    type Err = InteropError;
    fn from_str(s: &str) -> Result<Self, InteropError> {
        match s {
            "wcs" => Ok(Self::Wcs),
            "corr" => Ok(Self::Corr),
            "tetra3" => Ok(Self::Tetra3),
            "spice" => Ok(Self::Spice),
            o => Err(InteropError::Usage(format!(
                "unknown import format {o:?}: wcs, corr, tetra3 or spice"
            ))),
        }
    }
}

/// Everything an import may need; the fields a source does not use are ignored.
#[derive(Clone, Debug, Default)]
pub struct ImportRequest {
    pub inputs: Vec<PathBuf>,
    pub out: PathBuf,
    /// A camera file: detector, pixel pitch, and the mounting a WCS is split with.
    pub camera: Option<PathBuf>,
    /// The detector without a camera file.
    pub width: Option<u32>,
    pub height: Option<u32>,
    pub pixel_pitch_mm: Option<f64>,
    /// The image's attitude for a WCS (default: the frame the WCS itself implies).
    pub attitude: Option<[f64; 4]>,
    /// The `.wcs` of each `.corr` (default: beside it, same stem).
    pub wcs: Vec<PathBuf>,
    /// Polynomial degree for a WCS (default: the lowest within the tolerance).
    pub degree: Option<u32>,
    pub max_error_px: Option<f64>,
    pub instrument_id: Option<i64>,
    pub spacecraft_frame: Option<String>,
}

/// What was read and written.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ImportReport {
    pub format: String,
    pub out: PathBuf,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rows: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub images: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub wcs: Option<WcsImportReport>,
    /// The attitude used for each image (scalar first, inertial → ADCS).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub attitudes: Vec<[f64; 4]>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// The camera file, or the detector the flags give (mounting zero), or `None`.
fn camera(
    req: &ImportRequest,
    size_from_file: Option<(u32, u32)>,
) -> Result<Option<(Detector, Mounting)>, InteropError> {
    let found = camera_given(req, size_from_file)?;
    // The file's own image size (IMAGEW, IMAGEH) is the detector's: a camera or flags of
    // another size would fit the solution to pixels it never had.
    if let (Some((d, _)), Some((w, h))) = (&found, size_from_file) {
        if (d.width, d.height) != (w, h) {
            return Err(InteropError::Usage(format!(
                "the solution is of a {w} x {h} px image (IMAGEW, IMAGEH), the detector given is {} x {} px: give the camera of that image",
                d.width, d.height
            )));
        }
    }
    Ok(found)
}

fn camera_given(
    req: &ImportRequest,
    size_from_file: Option<(u32, u32)>,
) -> Result<Option<(Detector, Mounting)>, InteropError> {
    if let Some(p) = &req.camera {
        if req.width.is_some() || req.height.is_some() || req.pixel_pitch_mm.is_some() {
            return Err(InteropError::Usage(
                "--width, --height and --pixel-pitch-mm go without --camera (the camera file gives the detector)".into(),
            ));
        }
        let c = CameraFile::read(p)?;
        return Ok(Some((c.detector, c.mounting)));
    }
    let size = match (req.width, req.height) {
        (Some(w), Some(h)) => Some((w, h)),
        (None, None) => size_from_file,
        _ => return Err(InteropError::Usage("give both --width and --height".into())),
    };
    match (size, req.pixel_pitch_mm) {
        // Real sensors' pixels are 0.5–100 µm: a value above 0.1 mm is µm typed as mm.
        (Some(_), Some(p)) if p > 0.1 && p.is_finite() => Err(InteropError::Usage(format!(
            "--pixel-pitch-mm {p} is {:.0} µm, outside the 0.5–100 µm of real sensors: the value is in millimetres ({:.5} for {p} µm pixels)",
            p * 1000.0,
            p / 1000.0
        ))),
        (Some((w, h)), Some(p)) if w > 0 && h > 0 && p.is_finite() && p > 0.0 => Ok(Some((
            Detector {
                width: w,
                height: h,
                pixel_pitch_mm: p,
            },
            Mounting::default(),
        ))),
        (Some(_), Some(p)) => Err(InteropError::Usage(format!(
            "--pixel-pitch-mm {p}: must be > 0 (and the detector non-empty)"
        ))),
        (Some((w, h)), None) => Ok(Some((
            Detector {
                width: w,
                height: h,
                pixel_pitch_mm: f64::NAN,
            },
            Mounting::default(),
        ))),
        _ => Ok(None),
    }
}

fn one_input<'a>(req: &'a ImportRequest, what: &str) -> Result<&'a Path, InteropError> {
    match req.inputs.as_slice() {
        [one] => Ok(one),
        other => Err(InteropError::Usage(format!(
            "import {what} reads one file, got {}",
            other.len()
        ))),
    }
}

/// Runs one import.
pub fn import(source: Source, req: &ImportRequest) -> Result<ImportReport, InteropError> {
    match source {
        Source::Wcs => import_wcs(req),
        Source::Corr => import_corr(req),
        Source::Tetra3 => import_tetra3(req),
        Source::Spice => import_spice(req),
    }
}

fn import_wcs(req: &ImportRequest) -> Result<ImportReport, InteropError> {
    let path = one_input(req, "wcs")?;
    let wcs = TanSip::read(path)?;
    let (det, mounting) = camera(req, wcs.size)?.ok_or_else(|| {
        InteropError::missing(
            path,
            "IMAGEW",
            "the detector size: give --camera, or --width and --height",
        )
    })?;
    if !det.pixel_pitch_mm.is_finite() {
        return Err(InteropError::Usage(format!(
            "{}: a WCS has no pixel pitch: give --camera CAMERA.toml or --pixel-pitch-mm",
            path.display()
        )));
    }
    // Without an attitude, the body attitude that the WCS implies through the camera file's
    // mounting: camera = M·A(body), so A(body) = Mᵀ·A(camera). (Taking the camera frame as
    // the body frame while a non-zero mounting is applied would rotate the field twice and
    // fit the polynomial to a field 30° off the boresight.)
    let attitude = match req.attitude {
        Some(q) => Attitude::new(q),
        None => {
            let cam = camera_attitude(&wcs, det.width, det.height);
            Attitude::from_matrix(&(mounting.matrix().transpose() * cam.matrix()))
        }
    };
    let tol = positive(req.max_error_px, 0.01)?;
    let (calib, report) = crate::wcs::import::calibration(
        &wcs,
        det,
        &attitude,
        &mounting,
        req.degree,
        tol,
        &path.display().to_string(),
    )?;
    imported::write(&req.out, &calib)?;
    Ok(ImportReport {
        format: "wcs".into(),
        out: req.out.clone(),
        model: Some(format!("polynomial degree {}", report.degree)),
        wcs: Some(report),
        attitudes: vec![attitude.q],
        ..ImportReport::default()
    })
}

fn positive(v: Option<f64>, default: f64) -> Result<f64, InteropError> {
    match v {
        Some(t) if !(t.is_finite() && t > 0.0) => Err(InteropError::Usage(format!(
            "--max-error-px {t}: must be a positive number of pixels"
        ))),
        Some(t) => Ok(t),
        None => Ok(default),
    }
}

fn import_corr(req: &ImportRequest) -> Result<ImportReport, InteropError> {
    if req.inputs.is_empty() {
        return Err(InteropError::Usage(
            "import corr: no .corr file given".into(),
        ));
    }
    if !req.wcs.is_empty() && req.wcs.len() != req.inputs.len() {
        return Err(InteropError::Usage(format!(
            "{} .corr files but {} --wcs files: give one .wcs per .corr, or none",
            req.inputs.len(),
            req.wcs.len()
        )));
    }
    let mut rows = Vec::new();
    let mut attitudes = Vec::new();
    for (k, corr) in req.inputs.iter().enumerate() {
        let wcs_path = req
            .wcs
            .get(k)
            .cloned()
            .unwrap_or_else(|| corr.with_extension("wcs"));
        let wcs = TanSip::read(&wcs_path)?;
        let (w, h) = match camera(req, wcs.size)? {
            Some((d, _)) => (d.width, d.height),
            None => {
                return Err(InteropError::missing(
                    &wcs_path,
                    "IMAGEW",
                    "the detector size: give --camera, or --width and --height",
                ))
            }
        };
        let det = Detector {
            width: w,
            height: h,
            pixel_pitch_mm: 1.0,
        };
        let att = camera_attitude(&wcs, w, h);
        rows.extend(astrometry_net::read_corr(corr, k as u64, &att, Some(&det))?);
        attitudes.push(att.q);
    }
    write_observations(&req.out, &rows)?;
    Ok(ImportReport {
        format: "corr".into(),
        out: req.out.clone(),
        rows: Some(rows.len()),
        images: Some(req.inputs.len()),
        attitudes,
        ..ImportReport::default()
    })
}

fn import_tetra3(req: &ImportRequest) -> Result<ImportReport, InteropError> {
    let (det, _) = camera(req, None)?.ok_or_else(|| {
        InteropError::Usage(
            "import tetra3 needs the detector: --camera CAMERA.toml, or --width and --height"
                .into(),
        )
    })?;
    let mut rows = Vec::new();
    for p in &req.inputs {
        let first = rows
            .last()
            .map_or(0, |r: &navcal_io::observations::row::ObsRow| r.image + 1);
        rows.extend(tetra3::read_solutions(p, first, &det)?);
    }
    if rows.is_empty() {
        return Err(InteropError::Usage(
            "import tetra3: no solution file given".into(),
        ));
    }
    write_observations(&req.out, &rows)?;
    let images = rows.last().map_or(0, |r| r.image as usize + 1);
    Ok(ImportReport {
        format: "tetra3".into(),
        out: req.out.clone(),
        rows: Some(rows.len()),
        images: Some(images),
        ..ImportReport::default()
    })
}

fn import_spice(req: &ImportRequest) -> Result<ImportReport, InteropError> {
    let cam = spice::read(
        &req.inputs,
        req.instrument_id,
        req.spacecraft_frame.as_deref(),
    )?;
    let source = req
        .inputs
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    let model = cam.internal.kind().to_string();
    let calib = imported::calibration(&cam.mounting, cam.internal, &source);
    imported::write(&req.out, &calib)?;
    let mut notes = cam.notes;
    notes.push(format!(
        "mounting relative to the frame {}",
        cam.spacecraft_frame
    ));
    Ok(ImportReport {
        format: "spice".into(),
        out: req.out.clone(),
        model: Some(model),
        notes,
        ..ImportReport::default()
    })
}

/// A one-line summary for people.
pub fn summary(r: &ImportReport) -> String {
    let out = r.out.display();
    match (&r.wcs, r.rows) {
        (Some(w), _) => format!(
            "wrote {out}: a degree-{} polynomial, max {:.2e} px, rms {:.2e} px from the WCS over the detector",
            w.degree, w.max_px, w.rms_px
        ),
        (_, Some(n)) => format!("wrote {out}: {n} observation rows of {} image(s)", r.images.unwrap_or(0)),
        _ => format!("wrote {out}: the {} camera", r.model.as_deref().unwrap_or("imported")),
    }
}
