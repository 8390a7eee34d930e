//! `navcal export` as one request, shared by the CLI and the Python package: read a
//! calibration, write it in the target format, and report what was written and how far the
//! written model is from navcal's, in pixels.

use std::path::PathBuf;

use navcal_io::calib_file::Calibration;
use navcal_models::frames::Attitude;
use serde::Serialize;

use crate::error::InteropError;
use crate::opencv::{self, OpenCvReport};
use crate::spice::{self, SpiceNames};
use crate::wcs::fit::{self as sip, SipOptions, SipReport};

/// A format navcal exports to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Target {
    Spice,
    FitsWcs,
    OpenCv,
}

impl std::str::FromStr for Target {
    type Err = InteropError;
    fn from_str(s: &str) -> Result<Self, InteropError> {
        match s {
            "spice" => Ok(Self::Spice),
            "fits-wcs" => Ok(Self::FitsWcs),
            "opencv" => Ok(Self::OpenCv),
            o => Err(InteropError::Usage(format!(
                "unknown export format {o:?}: spice, fits-wcs or opencv"
            ))),
        }
    }
}

/// Everything an export may need; the fields a target does not use are ignored.
#[derive(Clone, Debug)]
pub struct ExportRequest {
    pub calib: PathBuf,
    pub target: Target,
    pub out: PathBuf,
    /// The image's attitude (fits-wcs), scalar first, inertial → ADCS.
    pub attitude: Option<[f64; 4]>,
    /// Forced SIP order (fits-wcs).
    pub sip_order: Option<u32>,
    /// Tolerance, px: fits-wcs defaults to 0.01, opencv to 0.05.
    pub max_error_px: Option<f64>,
    /// Write an OpenCV model beyond the tolerance anyway.
    pub allow_residual: bool,
    pub spice: SpiceNames,
}

/// What was written.
#[derive(Clone, Debug, Serialize)]
pub struct ExportReport {
    pub format: &'static str,
    pub files: Vec<PathBuf>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sip: Option<SipReport>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub opencv: Option<OpenCvReport>,
    /// The model exported, as `navcal-calibration` names it.
    pub model: String,
}

/// Parses `Q0,Q1,Q2,Q3`; the norm must be within 1e-3 of 1, as in observation files.
pub fn parse_quaternion(text: &str) -> Result<[f64; 4], InteropError> {
    let v: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            InteropError::Usage(format!(
                "--attitude {text:?}: expected four numbers Q0,Q1,Q2,Q3"
            ))
        })?;
    check_quaternion(&v)
}

/// A unit quaternion (within 1e-3), scalar first.
pub fn check_quaternion(v: &[f64]) -> Result<[f64; 4], InteropError> {
    if v.len() != 4 || !v.iter().all(|x| x.is_finite()) {
        return Err(InteropError::Usage(format!(
            "attitude {v:?}: expected four finite numbers Q0,Q1,Q2,Q3 (scalar first)"
        )));
    }
    let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
    if (n - 1.0).abs() > 1e-3 {
        return Err(InteropError::Usage(format!(
            "attitude {v:?}: quaternion norm {n:.6} differs from 1 by more than 1e-3"
        )));
    }
    Ok([v[0], v[1], v[2], v[3]])
}

/// Runs one export.
pub fn export(req: &ExportRequest) -> Result<ExportReport, InteropError> {
    let calib = Calibration::read(&req.calib)?;
    if calib.dependence.is_some() {
        return Err(InteropError::Usage(format!(
            "{}: this calibration depends on temperature or time (docs/spec.md §15); the foreign formats hold one constant camera",
            req.calib.display()
        )));
    }
    let source = req.calib.display().to_string();
    let model = calib.internal.kind().to_string();
    let tol = |default: f64| -> Result<f64, InteropError> {
        match req.max_error_px {
            Some(t) if !(t.is_finite() && t > 0.0) => Err(InteropError::Usage(format!(
                "--max-error-px {t}: must be a positive number of pixels"
            ))),
            Some(t) => Ok(t),
            None => Ok(default),
        }
    };
    match req.target {
        Target::Spice => {
            let k = spice::kernels(&calib, &req.spice, &source)?;
            let files = spice::write(&req.out, &k, &req.spice)?;
            Ok(ExportReport {
                format: "spice",
                files: files.to_vec(),
                sip: None,
                opencv: None,
                model,
            })
        }
        Target::FitsWcs => {
            let q = req.attitude.ok_or_else(|| {
                InteropError::Usage("--to fits-wcs needs the image's attitude: --attitude Q0,Q1,Q2,Q3 (scalar first, inertial → ADCS)".into())
            })?;
            let opts = SipOptions {
                order: req.sip_order,
                max_error_px: tol(0.01)?,
            };
            let (wcs, report) = sip::fit(&calib, &Attitude::new(q), opts)?;
            let comments = vec![
                format!("navcal: {source}, attitude q = {q:?}"),
                format!(
                    "navcal: SIP order {} (inverse {}), {} check points",
                    report.order, report.inverse_order, report.check_points
                ),
                format!(
                    "navcal: max {:.2e} px, rms {:.2e} px (inverse max {:.2e} px)",
                    report.max_px, report.rms_px, report.inverse_max_px
                ),
            ];
            wcs.write(&req.out, &comments)?;
            Ok(ExportReport {
                format: "fits-wcs",
                files: vec![req.out.clone()],
                sip: Some(report),
                opencv: None,
                model,
            })
        }
        Target::OpenCv => {
            let (cam, report) =
                opencv::fit(calib.internal.as_ref(), tol(0.05)?, req.allow_residual)?;
            cam.write(&req.out, &report, &source)?;
            Ok(ExportReport {
                format: "opencv",
                files: vec![req.out.clone()],
                sip: None,
                opencv: Some(report),
                model,
            })
        }
    }
}

/// A one-line summary for people.
pub fn summary(r: &ExportReport) -> String {
    let files = r
        .files
        .iter()
        .map(|p| p.display().to_string())
        .collect::<Vec<_>>()
        .join(", ");
    match (&r.sip, &r.opencv) {
        (Some(s), _) => format!(
            "wrote {files}: TAN-SIP order {} (inverse {}), max {:.2e} px, rms {:.2e} px from the {} model over the detector",
            s.order, s.inverse_order, s.max_px, s.rms_px, r.model
        ),
        (_, Some(o)) => format!(
            "wrote {files}: OpenCV (k1, k2, p1, p2, k3), max {:.2e} px, rms {:.2e} px from the {} model (undistortion max {:.2e} px)",
            o.max_px, o.rms_px, r.model, o.undistort_max_px
        ),
        _ => format!("wrote {files}: the {} model, exactly", r.model),
    }
}
